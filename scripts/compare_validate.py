"""Candidates against a base on the same validation rollouts, paired episode by episode.

    python scripts/compare_validate.py BASE_PIECE CANDIDATE_PIECE ... [--method node_il] [--out FILE.md]

Each piece is a directory holding ``metrics/validate_episodes.csv`` (a ``scripts/reproduce.sh
--only validate --tag NAME`` piece, or a ladder piece, whose metrics include the validate stage's).
A candidate's rollouts must be on the base's (split, seed) pairs: the same validation demos' seeds
and fresh seeds, never a test seed. Printed (and written to --out): each piece's success with its
95 % Wilson interval, and against the base the episodes it fixed and broke with the exact McNemar
p-value (a two-sided binomial test on the discordant pairs), which is what pairing buys over two
independent intervals.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import pandas as pd

from nodeil.report.intervals import wilson_interval


def mcnemar_exact(fixed: int, broke: int) -> float:
    """Two-sided exact McNemar p-value: twice the smaller tail of Binomial(fixed + broke, 1/2), at most 1."""
    n = fixed + broke
    tail = sum(math.comb(n, i) for i in range(min(fixed, broke) + 1)) / 2**n
    return min(1.0, 2 * tail)


def outcomes(piece: Path, method: str) -> pd.Series:
    path = piece / "metrics" / "validate_episodes.csv"
    if not path.is_file():
        raise SystemExit(f"{path} is missing: a piece of scripts/reproduce.sh --only validate (or ladder)")
    d = pd.read_csv(path)
    d = d[d.method == method]
    if d.empty:
        raise SystemExit(f"{path} has no {method!r} episodes")
    return d.set_index(["split", "seed"]).success.astype(int).sort_index()


def what_was_set(piece: Path) -> str:
    wall = piece / "wall_time.txt"
    text = wall.read_text() if wall.is_file() else ""
    return text.split(": dvc repro")[0].partition(" --set ")[2] or "(the profile as it is)"


def table(base: Path, candidates: list[Path], method: str) -> str:
    b = outcomes(base, method)
    rows = ["| piece | what it set | success [95 % Wilson] | fixed | broke | McNemar p |", "|---|---|---|---|---|---|"]
    for piece in [base, *candidates]:
        c = outcomes(piece, method)
        if not c.index.equals(b.index):
            raise SystemExit(f"{piece} was rolled out on other (split, seed) pairs than {base}: not comparable")
        k, n = int(c.sum()), len(c)
        lo, hi = wilson_interval(k, n)
        cells = [piece.name, what_was_set(piece), f"{k}/{n} = {k / n:.2f} [{lo:.2f}, {hi:.2f}]"]
        if piece == base:
            cells += ["base", "", ""]
        else:
            fixed, broke = int(((c == 1) & (b == 0)).sum()), int(((c == 0) & (b == 1)).sum())
            p = mcnemar_exact(fixed, broke)
            cells += [str(fixed), str(broke), f"{p:.3f}"]
        rows.append("| " + " | ".join(cells) + " |")
    return "\n".join(rows) + "\n"


def main(argv: list[str]) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("base", type=Path)
    ap.add_argument("candidates", type=Path, nargs="+")
    ap.add_argument("--method", default="node_il")
    ap.add_argument("--out", type=Path)
    a = ap.parse_args(argv)
    text = table(a.base, a.candidates, a.method)
    print(text, end="")
    if a.out:
        a.out.write_text(text)


if __name__ == "__main__":
    main(sys.argv[1:])
