"""The README's headline table, generated from the committed report (never typed):

    python scripts/readme_headline.py          # rewrite the block between the markers in README.md
    python scripts/readme_headline.py --check  # exit 1 if README.md's block is not what the report gives

From reports/table2_success.csv (Table II: test episodes) and reports/table2_fresh.csv (fresh seeds in no
split), per task: NODE-IL's success with its 95 % Wilson interval and n, the paper's NODE-IL, the best of
our baselines on the same test episodes, and NODE-IL on fresh seeds. tests/test_docs.py runs --check.
"""

from __future__ import annotations

import argparse
import csv
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BEGIN = "<!-- headline: scripts/readme_headline.py writes this table from reports/table2_*.csv; do not edit -->"
END = "<!-- /headline -->"
STUDIED = "NODE-IL"
#: "0.83 ± 0.09 [0.66, 0.93] n=30 †" -> rate, interval, n
_CELL = re.compile(r"^(?P<rate>\d\.\d\d)(?: ± \d\.\d\d)? \[(?P<lo>\d\.\d\d), (?P<hi>\d\.\d\d)\] n=(?P<n>\d+)")


def _rows(path: Path) -> dict[str, dict[str, str]]:
    with path.open(newline="", encoding="utf-8") as f:
        return {row["Model"]: row for row in csv.DictReader(f)}


def _cell(text: str) -> tuple[float, str]:
    m = _CELL.match(text.strip())
    if not m:
        raise SystemExit(f"readme_headline: cannot read a success cell {text!r}: has the report's format changed?")
    return float(m["rate"]), f"{m['rate']} [{m['lo']}, {m['hi']}] n={m['n']}"


def render(reports: Path = ROOT / "reports") -> str:
    """The block (markers included) for the report in ``reports``."""
    table2, fresh = _rows(reports / "table2_success.csv"), _rows(reports / "table2_fresh.csv")
    tasks = [k for k in table2[f"{STUDIED} (ours)"] if k != "Model"]
    baselines = [m[: -len(" (ours)")] for m in table2 if m.endswith(" (ours)") and m != f"{STUDIED} (ours)"]
    lines = [BEGIN, "",
             f"| task | {STUDIED} (ours, test) | {STUDIED} (paper) | best baseline (ours, test) | "
             f"{STUDIED} (ours, fresh seeds) |",
             "|---|---|---|---|---|"]
    for task in tasks:
        ours = _cell(table2[f"{STUDIED} (ours)"][task])[1]
        paper = table2[f"{STUDIED} (paper)"][task].strip()
        best = max(baselines, key=lambda b: _cell(table2[f"{b} (ours)"][task])[0])
        on_fresh = _cell(fresh[f"{STUDIED} (fresh seeds)"][task])[1]
        lines.append(f"| {task} | {ours} | {paper} | {best} {_cell(table2[f'{best} (ours)'][task])[1]} | {on_fresh} |")
    lines += ["", END]
    return "\n".join(lines)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args()
    readme = ROOT / "README.md"
    text = readme.read_text(encoding="utf-8")
    if BEGIN not in text or END not in text:
        raise SystemExit(f"{readme} has no headline markers ({BEGIN} ... {END})")
    head, rest = text.split(BEGIN, 1)
    new = head + render() + rest.split(END, 1)[1]
    if args.check:
        if new != text:
            print("README.md's headline table is not the report's: run python scripts/readme_headline.py",
                  file=sys.stderr)
            return 1
        return 0
    readme.write_text(new, encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
