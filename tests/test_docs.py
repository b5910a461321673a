"""The README stays short and the docs stay reachable: README.md has at most 150 lines, every file in
docs/ is linked from it, and every relative link in README.md and docs/*.md points at a file or folder
of the repo (http(s) links and anchors aside). Generated outputs: no link goes into artifacts/ (DVC's
cache, absent from a clone) or into the untracked timings/ and logs/; a link into reports/ or metrics/
(the pipeline writes them) must name a file that exists now."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
MAX_README_LINES = 150
#: folders no doc may link into: generated and not in a clone (artifacts/: DVC's outputs; the other two untracked)
NO_LINKS_INTO = ("artifacts", "timings", "logs")

_FENCE = re.compile(r"^(```|~~~).*?^\1[^\n]*$", re.S | re.M)
_CODE_SPAN = re.compile(r"(`+)(?:(?!\1).)+?\1", re.S)
#: [text](target) and ![alt](target), an optional "title" after the target
_INLINE = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*<?([^)\s>]*)>?(?:\s+[\"'][^)]*[\"'])?\s*\)")
#: [label]: target (a reference definition)
_REFERENCE = re.compile(r"^ {0,3}\[[^\]]+\]:\s*<?(\S+?)>?(?:\s|$)", re.M)


def doc_files() -> list[Path]:
    return sorted(p for p in DOCS.rglob("*") if p.is_file())


def markdown_files() -> list[Path]:
    return [README, *sorted(DOCS.rglob("*.md"))]


def links(text: str) -> list[str]:
    """Every link target of a Markdown text, code blocks and code spans left out."""
    text = _CODE_SPAN.sub("", _FENCE.sub("", text))
    return [m.group(1) for rx in (_INLINE, _REFERENCE) for m in rx.finditer(text)]


def is_external(target: str) -> bool:
    return re.match(r"(?i)(https?|mailto):", target) is not None


def local_path(source: Path, target: str) -> Path | None:
    """The repo path a relative link of ``source`` names (its #anchor and ?query dropped); None for an
    external link or a bare anchor."""
    if is_external(target):
        return None
    path = re.split(r"[#?]", target, maxsplit=1)[0]
    if not path:
        return None
    return (ROOT / path.lstrip("/")) if path.startswith("/") else (source.parent / path)


def test_links_skip_code_external_and_anchors():
    text = ("[a](docs/a.md) ![img](b.png \"title\") [c](https://x.org/y) [d](#here) [e](f.md#part)\n"
            "`[g](not/a/link.md)`\n```\n[h](nor/this.md)\n```\n[ref]: ./ref.md\n")
    assert links(text) == ["docs/a.md", "b.png", "https://x.org/y", "#here", "f.md#part", "./ref.md"]
    assert local_path(README, "https://x.org/y") is None and local_path(README, "#here") is None
    assert local_path(DOCS / "x.md", "../reports/README.md#top") == DOCS / "../reports/README.md"


def test_readme_is_at_most_150_lines():
    n = len(README.read_text().splitlines())
    assert n <= MAX_README_LINES, (f"README.md has {n} lines (at most {MAX_README_LINES}): move detail into docs/ "
                                   "and link it")


def test_every_doc_is_linked_from_the_readme():
    assert doc_files(), "docs/ is empty"
    linked = {p.resolve() for t in links(README.read_text()) if (p := local_path(README, t)) is not None}
    missing = [str(p.relative_to(ROOT)) for p in doc_files() if p.resolve() not in linked]
    assert not missing, f"files in docs/ that README.md does not link: {missing}"


@pytest.mark.parametrize("source", markdown_files(), ids=lambda p: str(p.relative_to(ROOT)))
def test_every_relative_link_resolves(source: Path):
    bad = []
    for target in links(source.read_text()):
        path = local_path(source, target)
        if path is None:
            continue
        resolved = path.resolve()
        try:
            rel = resolved.relative_to(ROOT)
        except ValueError:
            bad.append(f"{target} (outside the repo)")
            continue
        if rel.parts and rel.parts[0] in NO_LINKS_INTO:
            bad.append(f"{target} (into {rel.parts[0]}/: generated, not in a clone; name it in `code` instead)")
        elif not resolved.exists():
            bad.append(f"{target} (no such file or folder: {rel})")
    assert not bad, f"{source.relative_to(ROOT)}: broken links: {bad}"


def test_a_documented_state_size_is_the_tasks_own():
    """"<Task>'s state x (N)" in docs/tasks.md is the task's state_dim (it said 28 after Peg Insertion's grew to 31)."""
    from nodeil.tasks import get_task, task_names

    found = re.findall(r"([A-Z][a-z]+(?: [A-Z][a-z]+)*)'s state x \((\d+)\)", (DOCS / "tasks.md").read_text())
    assert found, "docs/tasks.md names no task's state size"
    by_words = {t.replace("_", " ").title(): t for t in task_names()}
    for name, dim in found:
        task = by_words.get(name)
        assert task is not None, f"docs/tasks.md: {name!r} is no task ({', '.join(task_names())})"
        assert int(dim) == get_task(task).state_dim, (f"docs/tasks.md: {name}'s state x ({dim}), the code has "
                                                      f"{get_task(task).state_dim}")


def test_the_readme_headline_table_is_the_reports():
    """README.md's headline table is generated from reports/table2_*.csv (scripts/readme_headline.py),
    not typed: after a run that changes the report, the script must be rerun, or this fails."""
    import runpy

    headline = runpy.run_path(str(ROOT / "scripts" / "readme_headline.py"))
    block = headline["render"]()
    assert block in README.read_text(encoding="utf-8"), "run python scripts/readme_headline.py"
    assert block.count("\n| ") == 6  # the header and one row per task
