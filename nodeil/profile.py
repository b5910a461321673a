"""Switch params.yaml to a named profile: ``python -m nodeil.profile {default,paper,reproduction,smoke}``."""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

from nodeil.io import atomic_path
from nodeil.registries import load_checked


def switch(name: str, root: Path = Path(".")) -> Path:
    """Copy ``profiles/<name>.yaml`` over ``params.yaml`` once it validates; the profile's path back."""
    profiles = sorted(p.stem for p in (root / "profiles").glob("*.yaml"))
    if name not in profiles:
        raise SystemExit(f"usage: python -m nodeil.profile NAME; NAME one of: {', '.join(profiles)}")
    src = root / "profiles" / f"{name}.yaml"
    load_checked(src)  # validate before touching params.yaml
    with atomic_path(root / "params.yaml") as tmp:  # never a half-copied params.yaml
        shutil.copyfile(src, tmp)
    return src


def main(argv: list[str]) -> None:
    if len(argv) != 1:
        raise SystemExit("usage: python -m nodeil.profile NAME (a file in profiles/, without .yaml)")
    print(f"params.yaml <- {switch(argv[0])}")


if __name__ == "__main__":  # importing the module must not rewrite params.yaml
    main(sys.argv[1:])
