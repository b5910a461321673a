"""The params profiles. ``python -m nodeil.pipeline.profile NAME`` writes params.yaml for profile NAME
(``default``, ``paper``, ``reproduction``, ``smoke``: the files in ``profiles/``).

``profiles/default.yaml`` is the complete default, the one file holding every key: a new method's
section goes there and nowhere else. Every other ``profiles/<name>.yaml`` is an overlay holding only
what differs from it (``nodeil.pipeline.overlay``: sections merge key by key, lists, scalars and value
mappings replace, and a key the default lacks is an error naming the key and the file, so a typo
cannot add a key). params.yaml is the default with the active profile's overlay written into its
text and ``base.profile`` set to the profile's name; for the default it is profiles/default.yaml byte
for byte. tests/test_profile.py checks that the committed params.yaml is the merge of the profile it
names, so an edit of params.yaml alone (not of the profile files) fails there.
"""

from __future__ import annotations

import dataclasses
import re
import sys
import typing
from pathlib import Path
from typing import Any

from nodeil.config import Params, ParamsError, parse_yaml
from nodeil.pipeline.io import atomic_path
from nodeil.pipeline.overlay import Path_, UnknownKey, apply, header
from nodeil.registries import checked_from_dict, schema

DEFAULT = "default"


def names(root: Path = Path(".")) -> list[str]:
    """The profiles there are: the stems of ``profiles/*.yaml``."""
    return sorted(p.stem for p in (root / "profiles").glob("*.yaml"))


def _section_paths(cls: type, prefix: Path_ = ()) -> set[Path_]:
    """The schema's sections (dataclasses) by path: these merge key by key, every other value replaces."""
    out: set[Path_] = set()
    for name, tp in typing.get_type_hints(cls).items():
        if dataclasses.is_dataclass(tp):
            out |= {(*prefix, name)} | _section_paths(typing.cast(type, tp), (*prefix, name))
    return out


def _text(path: Path) -> str:
    return path.read_bytes().decode("utf-8")  # bytes: no newline translation, the default stays byte-exact


def merged(name: str, root: Path = Path(".")) -> str:
    """params.yaml's text for profile ``name``: the default's text with the overlay written in,
    checked (schema and registries) before it is returned."""
    if name not in names(root):
        raise SystemExit(f"usage: python -m nodeil.pipeline.profile NAME; NAME one of: {', '.join(names(root))}")
    default = f"profiles/{DEFAULT}.yaml"
    text, where = _text(root / default), default
    if name != DEFAULT:
        text, where = _overlaid(text, name, root), f"profiles/{name}.yaml over {default}"
    data = parse_yaml(text, where)
    try:
        checked_from_dict(data)
    except ParamsError as e:
        raise ParamsError(f"{where}: {e}") from None
    return text


def _overlaid(default_text: str, name: str, root: Path) -> str:
    """The default's text with ``profiles/<name>.yaml`` written in and ``base.profile: <name>``."""
    default, overlay = f"profiles/{DEFAULT}.yaml", f"profiles/{name}.yaml"
    if not re.fullmatch(r"[a-z0-9_]+", name):  # it is written into the YAML as a plain scalar
        raise ParamsError(f"{overlay}: a profile's name is lower-case letters, digits and _")
    over = _text(root / overlay)
    data = parse_yaml(over, overlay)
    base = data.get("base") if isinstance(data, dict) else None
    named = base.get("profile") if isinstance(base, dict) else None
    if named not in (None, name):
        raise ParamsError(f"{overlay}: base.profile is {named!r}; a profile's name is its file's ({name!r})")
    sections = _section_paths(schema()).__contains__
    head = (header(over) + f"# params.yaml of this profile: {default} with {overlay} over it, written by\n"
            f"# `python -m nodeil.pipeline.profile {name}`; edit those two files, not this one.\n")
    try:
        text = apply(default_text, over, sections, head, (default, overlay))
    except UnknownKey as e:
        raise ParamsError(f"{overlay}: unknown key {str(e)!r}: {default} has no such key (an overlay changes "
                          f"keys the default sets; a new key goes into {default})") from None
    if named is None:
        text = apply(text, f"base: {{profile: {name}}}\n", sections, None, (overlay, "base.profile"))
    return text


def apply_overlay(text: str, overlay: str) -> str:
    """A params text with ``overlay``'s values written in, as a profile's are (not checked: a
    test's edit of params.yaml may name a method this checkout does not have yet)."""
    return apply(text, overlay, _section_paths(schema()).__contains__)


def profile_data(name: str, root: Path = Path(".")) -> dict[str, Any]:
    """Profile ``name``'s params as plain data, as DVC reads the written file (YAML 1.2)."""
    return parse_yaml(merged(name, root), f"profile {name}")


def load_profile(name: str, root: Path = Path(".")) -> Params:
    """Profile ``name``'s params, checked (schema and registries), without writing params.yaml."""
    return checked_from_dict(profile_data(name, root))


def switch(name: str, root: Path = Path(".")) -> Path:
    """Write params.yaml for profile ``name`` once it is checked; the profile's file back."""
    text = merged(name, root)  # raises before params.yaml is touched
    with atomic_path(root / "params.yaml") as tmp:  # never a half-written params.yaml
        tmp.write_bytes(text.encode("utf-8"))
    return root / "profiles" / f"{name}.yaml"


def main(argv: list[str]) -> None:
    if len(argv) != 1:
        raise SystemExit("usage: python -m nodeil.pipeline.profile NAME (a file in profiles/, without .yaml)")
    src = switch(argv[0])
    print(f"params.yaml <- {src}" + ("" if argv[0] == DEFAULT else f" over profiles/{DEFAULT}.yaml"))


if __name__ == "__main__":  # importing the module must not rewrite params.yaml
    main(sys.argv[1:])
