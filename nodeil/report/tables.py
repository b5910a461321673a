"""Tables II, III, V and Figures 4, 6 from the metrics files alone, ours beside the paper's."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import yaml

from nodeil.io import atomic_path

METHOD_LABELS = {"bc": "BC", "gail": "GAIL", "bco": "BCO", "gp_il": "GP-IL", "node_il": "NODE-IL"}
TASK_LABELS = {"peg_insertion": "Peg Insertion", "kits_assembling": "Kits Assembling",
               "beaker_filling": "Beaker Filling", "excavating": "Excavating", "hanging": "Hanging"}
PM = "mean ± std over splits (std: population std of the per-split means)"


def paper_tables() -> dict:
    return yaml.safe_load((Path(__file__).parent / "paper_tables.yaml").read_text())


def _fmt(mean: float | None, std: float | None, digits: int = 2) -> str:
    if mean is None:
        return "—"
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def load_metrics(metrics_dir: Path) -> dict[str, dict[str, dict]]:
    out: dict[str, dict[str, dict]] = {}
    for f in sorted(metrics_dir.glob("*/*.json")):
        out.setdefault(f.parent.name, {})[f.stem] = json.loads(f.read_text())
    return out


def _write(df: pd.DataFrame, out_dir: Path, name: str, title: str, note: str) -> str:
    with atomic_path(out_dir / f"{name}.csv") as tmp:
        df.to_csv(tmp, index=False)
    md = f"### {title}\n\n{df.to_markdown(index=False)}\n\n{note}\n"
    with atomic_path(out_dir / f"{name}.md") as tmp:
        tmp.write_text(md)
    return md


def table_rows(metrics: dict, key: str, paper_key: str, tasks: list[str], digits: int) -> pd.DataFrame:
    paper = paper_tables()[paper_key]
    methods = sorted({m for t in tasks for m, v in metrics.get(t, {}).get("evaluate", {}).items() if isinstance(v, dict)}
                     | {"node_il"},
                     key=lambda m: list(METHOD_LABELS).index(m) if m in METHOD_LABELS else 99)
    rows = []
    for m in methods:
        label = METHOD_LABELS.get(m, m)
        ours = {"Model": f"{label} (ours)"}
        theirs = {"Model": f"{label} (paper)"}
        for t in tasks:
            ev = metrics.get(t, {}).get("evaluate", {}).get(m)
            ours[TASK_LABELS.get(t, t)] = _fmt(ev[f"{key}_mean"], ev[f"{key}_std"], digits) if ev else "not run"
            pv = (paper.get(label) or {}).get(t)
            theirs[TASK_LABELS.get(t, t)] = _fmt(pv[0], pv[1], digits) if pv else "—"
        rows += [ours, theirs]
    return pd.DataFrame(rows)


def ablation_rows(metrics: dict, tasks: list[str]) -> pd.DataFrame:
    paper = paper_tables()["table5_ablation"]
    rows = []
    for t in tasks:
        ev = metrics.get(t, {}).get("evaluate", {}).get("node_il")
        ab = metrics.get(t, {}).get("ablate", {})
        variants = ([("NODE-IL", ev, "NODE-IL")] if ev else []) + [
            (name, v, "w/o Dynamic-NODE" if name.startswith("w/o") else f"noise sigma={v['noise_sigma']:g}")
            for name, v in ab.items() if isinstance(v, dict)]
        for name, v, pkey in variants:
            pv = (paper.get(pkey) or {}).get(t)
            rows.append({"Task": TASK_LABELS.get(t, t), "Method": name,
                         "E_T (m) ours": _fmt(v["translation_error_m_mean"], v["translation_error_m_std"], 3),
                         "E_R (deg) ours": _fmt(v["rotation_error_deg_mean"], v["rotation_error_deg_std"], 1),
                         "R_S ours": _fmt(v["success_rate_mean"], v["success_rate_std"]),
                         "R_S paper": _fmt(*pv["R_S"]) if pv else "—",
                         "splits": v["n_splits"]})
    return pd.DataFrame(rows)


def timing_rows(metrics: dict, tasks: list[str]) -> pd.DataFrame:
    rows = []
    for t in tasks:
        for stage in ("expert", "demos", "segment", "dynamics", "control", "evaluate", "ablate"):
            m = metrics.get(t, {}).get(stage, {})
            if "wall_seconds" in m:
                rows.append({"task": t, "stage": stage, "wall_seconds": round(m["wall_seconds"], 1)})
    df = pd.DataFrame(rows)
    if len(df):
        df = pd.concat([df, pd.DataFrame([{"task": "all", "stage": "total", "wall_seconds": round(df.wall_seconds.sum(), 1)}])])
    return df
