"""Check that every .py file changed since a git revision has the same AST there, docstrings aside.

    python scripts/ast_unchanged.py <git-rev>

For each .py file that differs between <git-rev> and the working tree (staged or not), both
versions are parsed and compared as ``ast.dump(ast.parse(src))`` after removing docstrings (the
first-statement string ``Expr`` of the module and of every class and function). Comments, line
wrapping and layout are not in the AST, and implicit string concatenation (``"a" "b"``) parses to
one constant, so a change that only re-wraps lines, edits comments or re-words docstrings leaves
the two dumps equal. That is what makes it honest to re-record a DVC stage's dependency hashes
(``dvc commit``) rather than rerun the stage: the code means the same.

Prints each file whose AST differs (or that was deleted, or that fails to parse) and exits 1;
otherwise prints ``N files changed, ASTs identical apart from docstrings`` and exits 0. Files new
since <git-rev> (tracked or untracked, not ignored) have nothing to compare with: they are listed
as new and do not make the check fail.
"""

from __future__ import annotations

import ast
import subprocess
import sys


def _git(*args: str) -> str:
    return subprocess.run(["git", *args], check=True, capture_output=True, text=True).stdout


def _strip_docstrings(tree: ast.AST) -> ast.AST:
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            body = node.body
            if (
                body
                and isinstance(body[0], ast.Expr)
                and isinstance(body[0].value, ast.Constant)
                and isinstance(body[0].value.value, str)
            ):
                node.body = body[1:]
    return tree


def _dump(src: str, name: str) -> str:
    return ast.dump(_strip_docstrings(ast.parse(src, filename=name)))


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python scripts/ast_unchanged.py <git-rev>", file=sys.stderr)
        return 2
    rev = argv[0]
    root = _git("rev-parse", "--show-toplevel").strip()
    # run git from the top of the work tree so that paths are repository-relative
    status = _git("-C", root, "diff", "--no-renames", "--name-status", rev, "--", "*.py")
    untracked = _git("-C", root, "ls-files", "--others", "--exclude-standard", "--", "*.py").split()
    changed: list[str] = []
    new: list[str] = list(untracked)
    bad: list[str] = []
    for line in status.splitlines():
        code, path = line.split("\t", 1)
        if code == "A":
            new.append(path)
        elif code == "D":
            bad.append(f"{path}: deleted")
        else:
            changed.append(path)
    for path in changed:
        try:
            old = _git("-C", root, "show", f"{rev}:{path}")
            with open(f"{root}/{path}", encoding="utf-8") as f:
                cur = f.read()
            if _dump(old, path) != _dump(cur, path):
                bad.append(f"{path}: AST differs")
        except (SyntaxError, subprocess.CalledProcessError, OSError) as e:
            bad.append(f"{path}: {type(e).__name__}: {e}")
    for path in sorted(new):
        print(f"{path}: new since {rev}, not compared")
    for msg in bad:
        print(msg)
    if bad:
        return 1
    print(f"{len(changed)} files changed, ASTs identical apart from docstrings")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
