"""Packaging: every third-party import is a declared dependency, and the lock pins the whole
installed environment (what scripts/setup.sh made from it)."""

import ast
import re
import sys
import tomllib
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _lock() -> dict[str, str]:
    pins = {}
    for line in (ROOT / "requirements.lock").read_text().splitlines():
        line = line.split("#")[0].strip()
        if line:
            name, _, version = line.partition("==")
            assert version, f"requirements.lock: {line!r} is not pinned with =="
            pins[_canonical(name)] = version
    return pins


def _third_party_imports(folders: list[str]) -> dict[str, str]:
    """{top-level module: a file importing it} over every import (function-level ones too)."""
    found = {}
    for folder in folders:
        for path in sorted((ROOT / folder).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                names = []
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    names = [node.module]
                for n in names:
                    top = n.split(".")[0]
                    if top not in sys.stdlib_module_names and top not in ("nodeil", "stages", "tests"):
                        found.setdefault(top, str(path.relative_to(ROOT)))
    return found


def test_every_import_of_the_package_and_stages_is_a_declared_dependency():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    declared = {_canonical(re.split(r"[<>=!~;\[ ]", d)[0]) for d in project["dependencies"]}
    providers = metadata.packages_distributions()
    missing = {}
    for module, where in _third_party_imports(["nodeil", "stages"]).items():
        dists = {_canonical(d) for d in providers.get(module, [])}
        assert dists, f"{where} imports {module!r}, which no installed distribution provides"
        if not dists & declared:
            missing[module] = (sorted(dists), where)
    assert not missing, f"imported but not in pyproject.toml's dependencies: {missing}"


def test_the_lock_pins_every_installed_package_at_its_installed_version():
    pins = _lock()
    installed = {_canonical(d.metadata["Name"]): d.version for d in metadata.distributions()}
    unpinned = sorted(n for n in installed if n not in pins and n not in ("nodeil", "pip"))
    assert not unpinned, f"installed but not in requirements.lock: {unpinned} (re-lock: see its header)"
    # torch's CPU build is 2.13.0+cpu; `==2.13.0` matches it (PEP 440 local versions)
    wrong = {n: (pins[n], v) for n, v in installed.items() if n in pins and v.split("+")[0] != pins[n]}
    assert not wrong, f"requirements.lock pins other versions than installed (lock, installed): {wrong}"
