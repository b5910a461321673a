"""A YAML overlay written into its base's text: the params profiles (``nodeil.pipeline.profile``).

``apply(base, overlay, is_section)`` is the base text with each value the overlay sets spliced in
where the base has it, so everything else stays byte for byte, comments and line breaks included.
(ruamel's round-trip dump would not do: it re-wraps a 120-column ``optim: {...}`` over three lines
and moves its comment.) The parser's marks give every key's and value's span in both texts.

Semantics: a section (``is_section(path)``: a dataclass of the schema) merges key by key; anything
else (a scalar, a list, a value mapping such as ``control.action_weight_per_task``) is replaced
whole, so an overlay can empty a mapping; a key the base lacks is an ``UnknownKey``.

Comments follow their values. A changed value loses the base's end-of-line comment (it explains
the base's value) and takes the overlay's, if the overlay gives one; a block section's header
comment describes the section and stays unless the overlay gives its own; full-line comments above
an overlay key go above the base's key. Values inside a flow mapping have no line of their own, so
no comment is moved there. The result is parsed back and compared with the merge of the two parsed
texts, so a splice that would change any other value raises instead of writing it.
"""

from __future__ import annotations

import copy
import io
import re
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from nodeil.config import parse_yaml

Path_ = tuple[str, ...]

_COMMENT = re.compile(r"([ \t]*)(#[^\n]*)?(?=\n|$)")  # what may follow a value on its line
_COLON = re.compile(r"[ \t]*:")


class UnknownKey(ValueError):
    """An overlay key the base does not have (``path``: the key's path)."""

    def __init__(self, path: Path_):
        super().__init__(".".join(path))
        self.path = path


@dataclass
class _Node:
    key_start: int
    key_end: int
    start: int     # the value's span in the text
    end: int
    block: bool    # a block collection: its lines below the key, its comment on the key's line
    in_flow: bool  # a key inside a flow mapping: no line, so no comment, of its own


@dataclass
class _Frame:
    path: Path_ | None  # None inside a sequence: lists are values, their insides have no path
    is_map: bool
    flow: bool
    node: _Node | None
    key: Any = None     # the pending key's event


def _nodes(text: str) -> dict[Path_, _Node]:
    """Every mapping key's node, by path, from the parser's events (their marks are text offsets)."""
    from ruamel.yaml import YAML
    from ruamel.yaml.events import (
        CollectionEndEvent,
        CollectionStartEvent,
        MappingStartEvent,
        NodeEvent,
        ScalarEvent,
    )

    nodes: dict[Path_, _Node] = {}
    stack: list[_Frame] = []
    last = 0  # where the last node seen ends: a block collection ends with its last entry
    for ev in YAML(typ="safe", pure=True).parse(text):
        if isinstance(ev, CollectionEndEvent):
            frame = stack.pop()
            if frame.flow:
                last = ev.end_mark.index
            if frame.node is not None:
                frame.node.end = last
            continue
        if not isinstance(ev, NodeEvent):
            continue
        parent = stack[-1] if stack else None
        node: _Node | None = None
        path: Path_ | None = () if parent is None else None  # the document's top mapping: the root
        if parent is not None and parent.is_map:
            if parent.key is None:
                if not isinstance(ev, ScalarEvent):
                    raise ValueError(f"a params file has scalar keys only (offset {ev.start_mark.index})")
                parent.key, last = ev, ev.end_mark.index
                continue
            key, parent.key = parent.key, None
            if parent.path is not None:
                path = (*parent.path, str(key.value))
                node = nodes[path] = _Node(key.start_mark.index, key.end_mark.index, ev.start_mark.index,
                                           ev.end_mark.index,
                                           isinstance(ev, CollectionStartEvent) and not ev.flow_style, parent.flow)
        if isinstance(ev, CollectionStartEvent):
            stack.append(_Frame(path, isinstance(ev, MappingStartEvent), bool(ev.flow_style), node))
        else:
            last = ev.end_mark.index
    return nodes


def leaves(base: dict, over: dict, is_section: Callable[[Path_], bool], prefix: Path_ = ()) -> list[Path_]:
    """The paths ``over`` replaces in ``base``, in the overlay's order; UnknownKey for a key ``base`` lacks."""
    out: list[Path_] = []
    for key, value in over.items():
        path = (*prefix, str(key))
        if key not in base:
            raise UnknownKey(path)
        if is_section(path) and isinstance(value, dict) and isinstance(base[key], dict):
            out += leaves(base[key], value, is_section, path)
        else:
            out.append(path)
    return out


def merge(base: dict, over: dict, is_section: Callable[[Path_], bool]) -> dict:
    """``base`` with each of ``over``'s leaves set (both parsed; neither is changed)."""
    out = copy.deepcopy(base)
    for path in leaves(base, over, is_section):
        target, source = out, over
        for key in path[:-1]:
            target, source = target[key], source[key]
        target[path[-1]] = copy.deepcopy(source[path[-1]])
    return out


def header(text: str) -> str:
    """A file's leading comment lines (its header), with their newlines."""
    m = re.match(r"(?:#[^\n]*(?:\n|$))*", text)
    return m.group(0) if m else ""


def _column(text: str, i: int) -> int:
    return i - (text.rfind("\n", 0, i) + 1)


def _anchor(text: str, node: _Node) -> int:
    """Where the node's end-of-line comment may start: after the key's colon for a block collection
    (its entries are on the lines below), else after the value."""
    if node.block:
        m = _COLON.match(text, node.key_end)
        assert m, text[node.key_end:node.key_end + 20]
        return m.end()
    return node.end


def _comment(text: str, node: _Node) -> tuple[int, int, str, str | None] | None:
    """The node's comment region (start, end, the blanks before it, the comment); None inside a flow mapping."""
    if node.in_flow:
        return None
    m = _COMMENT.match(text, _anchor(text, node))
    if m is None:
        return None
    return m.start(), m.end(), m.group(1), m.group(2)


def _comments_above(text: str, node: _Node) -> list[str]:
    """The full-line comments right above the node's key (none for the file's header)."""
    if node.in_flow:
        return []
    start = text.rfind("\n", 0, node.key_start) + 1
    if text[start:node.key_start].strip():
        return []
    lines = text[:start].split("\n")[:-1]
    above: list[str] = []
    while lines and lines[-1].lstrip().startswith("#"):
        above.insert(0, lines.pop().strip())
    return above if lines else []  # a block reaching the first line is the header


def _one_line(value: Any) -> str:
    """A value as one line of flow YAML (an overlay value the overlay spread over lines)."""
    from ruamel.yaml import YAML

    yaml = YAML(typ="safe", pure=True)
    yaml.default_flow_style, yaml.width = True, 1 << 20
    out = io.StringIO()
    yaml.dump({"v": value}, out)
    return out.getvalue().strip()[len("{v: "):-1]


def _strict(a: Any, b: Any) -> bool:
    """Equal with the same types and key order (5 and 5.0 hash differently in DVC's params)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, dict):
        return list(a) == list(b) and all(_strict(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_strict(x, y) for x, y in zip(a, b))
    return bool(a == b)


def apply(base: str, over: str, is_section: Callable[[Path_], bool], head: str | None = None,
          sources: tuple[str, str] = ("base", "overlay")) -> str:
    """``base`` (a YAML text) with ``over``'s values written in (module docstring); ``head``
    replaces the base's header comment (None: kept). ``sources`` name the two texts in errors."""
    base_data, over_data = parse_yaml(base, sources[0]), parse_yaml(over, sources[1])
    if not isinstance(over_data, dict):
        raise ValueError(f"{sources[1]}: an overlay is a mapping of sections, not {type(over_data).__name__}")
    paths = leaves(base_data, over_data, is_section)
    spelled = set(paths) | {p[:i] for p in paths for i in range(1, len(p))}
    b, o = _nodes(base), _nodes(over)
    edits: list[tuple[int, int, str]] = []
    if head is not None:
        edits.append((0, len(header(base)), head))
    for path in sorted(spelled):
        bn, on = b[path], o[path]
        here, there = _comment(base, bn), _comment(over, on)
        theirs = there[3] if there else None
        leaf = path in paths
        # a block section's header comment describes the section: kept unless the overlay has one;
        # any other changed value's comment explained the base's value: the overlay's, or none
        keep = not leaf and bn.block and theirs is None
        if leaf:
            value = over[on.start:on.end]
            if on.block or "\n" in value:  # block style, or flow over lines: one line of flow here
                value = _one_line(_get(over_data, path))
            if here and not bn.block:  # the value and its comment on one line: one edit
                edits.append((bn.start, here[1], value + (_gap(base, bn.start, value, here, there) + theirs
                                                          if theirs else "")))
                here = None
            else:
                edits.append((bn.start, bn.end, value))
        if here and not keep and (theirs or here[3]):
            gap = here[2] if here[3] else (there[2] if there else "") or " "
            edits.append((here[0], here[1], gap + theirs if theirs else ""))
        above = _comments_above(over, on)
        line = base.rfind("\n", 0, bn.key_start) + 1
        if above and not bn.in_flow and not base[line:bn.key_start].strip():
            indent = " " * (bn.key_start - line)
            edits.append((line, line, "".join(f"{indent}{c}\n" for c in above)))
    text = _splice(base, edits)
    want = merge(base_data, over_data, is_section)
    if not _strict(parse_yaml(text, f"{sources[1]} over {sources[0]}"), want):
        raise RuntimeError(f"nodeil.pipeline.overlay: writing {sources[1]} into {sources[0]} changed a value it does "
                           f"not set (a splice bug); nothing was written")
    return text


def _get(data: Any, path: Path_) -> Any:
    for key in path:
        data = data[key]
    return data


def _gap(base: str, start: int, value: str, here: tuple[int, int, str, str | None],
         there: tuple[int, int, str, str | None] | None) -> str:
    """The blanks before a replaced value's comment: the base's comment column kept where it fits."""
    if here[3] is None:
        return (there[2] if there else "") or " "
    room = _column(base, here[0]) + len(here[2]) - _column(base, start) - len(value)
    return " " * room if room >= 1 else (there[2] if there else "") or "  "


def _splice(text: str, edits: list[tuple[int, int, str]]) -> str:
    edits = sorted(edits, key=lambda e: (e[0], e[1]))
    for (s1, e1, _), (s2, _, _) in zip(edits, edits[1:]):
        assert e1 <= s2, f"overlapping edits at {s1}-{e1} and {s2}"
    for start, end, new in reversed(edits):
        text = text[:start] + new + text[end:]
    return text
