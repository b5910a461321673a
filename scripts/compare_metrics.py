"""Compare two runs' metrics/ folders, ignoring timings: what a refactor must leave unchanged.

    python scripts/compare_metrics.py RUN_A/metrics RUN_B/metrics

Every JSON value (and CSV cell) present in both folders is compared exactly, except keys that
are timings (``nodeil.pipeline.timings.is_timing``: ``*seconds*``, ``*_ms``, ``*per_second``, ``wall_*``, ``*_s``; a
run since timings left metrics/ has none, an older one does). Files only one side has are
listed, not compared. Exit status 1 if any compared value differs.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pandas as pd

from nodeil.pipeline.timings import is_timing as _is_timing  # the rule that keeps timings out of metrics/


def _flatten(v, prefix: str = "") -> dict:
    if isinstance(v, dict):
        out = {}
        for k, w in v.items():
            out.update(_flatten(w, f"{prefix}.{k}" if prefix else str(k)))
        return out
    if isinstance(v, list):
        out = {}
        for i, w in enumerate(v):
            out.update(_flatten(w, f"{prefix}[{i}]"))
        return out
    return {prefix: v}


def compare(a: Path, b: Path) -> list[str]:
    diffs = []
    files_a = {p.relative_to(a) for p in a.rglob("*") if p.suffix in (".json", ".csv")}
    files_b = {p.relative_to(b) for p in b.rglob("*") if p.suffix in (".json", ".csv")}
    for rel in sorted(files_a ^ files_b):
        print(f"only in {'A' if rel in files_a else 'B'}: {rel}")
    for rel in sorted(files_a & files_b):
        if rel.suffix == ".json":
            fa, fb = _flatten(json.loads((a / rel).read_text())), _flatten(json.loads((b / rel).read_text()))
        else:
            da, db = pd.read_csv(a / rel), pd.read_csv(b / rel)
            fa = {f"{i}.{c}": v for i, row in da.iterrows() for c, v in row.items()}
            fb = {f"{i}.{c}": v for i, row in db.iterrows() for c, v in row.items()}
        for key in sorted(set(fa) | set(fb)):
            if _is_timing(key):
                continue
            va, vb = fa.get(key, "<missing>"), fb.get(key, "<missing>")
            same = va == vb or (isinstance(va, float) and isinstance(vb, float) and va != va and vb != vb)  # NaN == NaN
            if not same:
                diffs.append(f"{rel}: {key}: {va!r} != {vb!r}")
    return diffs


if __name__ == "__main__":
    if len(sys.argv) != 3:
        raise SystemExit(__doc__)
    found = compare(Path(sys.argv[1]), Path(sys.argv[2]))
    print("\n".join(found[:50]) + (f"\n... {len(found) - 50} more" if len(found) > 50 else ""))
    print(f"{len(found)} differing values (timings ignored)")
    raise SystemExit(1 if found else 0)
