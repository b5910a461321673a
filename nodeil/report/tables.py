"""Tables II, III, V and Figures 4, 6 from the metrics files alone, ours beside the paper's."""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import yaml

from nodeil.io import atomic_path
from nodeil.methods import labels as method_labels

METHOD_LABELS = method_labels()  # {name: label} from the method registry, in the paper's column order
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


#: the mark on a Table II cell whose learning curve (stage curves) still rose past the profile's budget
BUDGET_MARK = " †"


def budget_limited(metrics: dict, task: str, method: str) -> bool | None:
    """Whether ``method``'s budget on ``task`` was budget-limited (None: no curve measured)."""
    rec = metrics.get(task, {}).get("curves", {}).get("methods", {}).get(method)
    return None if rec is None else bool(rec["budget_limited"])


def budget_note(metrics: dict, tasks: list[str]) -> str:
    """The sentence under Table II that says what † means, which cells carry it and why, and which
    tasks had no curve."""
    curves = {t: metrics.get(t, {}).get("curves") for t in tasks}
    have = {t: c for t, c in curves.items() if c}
    if not have:
        return "No baseline learning curve was measured (stage curves): no cell says whether its budget sufficed."
    tol = max(c["rise_tolerance"] for c in have.values())
    eps = sorted({c["episodes"] for c in have.values()})
    by_verdict: dict[str, list[str]] = {}
    for t, c in have.items():
        for m, r in c["methods"].items():
            by_verdict.setdefault(r["verdict"], []).append(f"{METHOD_LABELS.get(m, m)} on {TASK_LABELS.get(t, t)}")
    text = (f"{BUDGET_MARK.strip()} budget-limited: the baseline's learning curve (stage curves; "
            f"`reports/fig_curves.png`; {'/'.join(map(str, eps))} validation episodes per point, fresh seeds, never a "
            f"test seed) does not show that this profile's budget sufficed, so part of its gap to the best method "
            f"may be budget. Still rising (a larger budget gained more than {tol:g}): "
            f"{', '.join(by_verdict.get('rising', [])) or 'none'}. No success at any budget tried (the curve had "
            f"not started): {', '.join(by_verdict.get('no success', [])) or 'none'}. No budget above the profile's "
            f"tried: {', '.join(by_verdict.get('untested', [])) or 'none'}. Flat at the profile's budget (not "
            f"marked): {', '.join(by_verdict.get('flat', [])) or 'none'}.")
    missing = [TASK_LABELS.get(t, t) for t, c in curves.items() if not c]
    if missing:
        text += f" No curve measured on: {', '.join(missing)}."
    return text


def curve_rows(metrics: dict, tasks: list[str]) -> pd.DataFrame:
    """The baselines' learning curves as a table: per (task, method), validation success at each budget."""
    rows = []
    for t in tasks:
        c = metrics.get(t, {}).get("curves")
        if not c:
            continue
        for m, r in c["methods"].items():
            rows.append({"Task": TASK_LABELS.get(t, t), "Method": METHOD_LABELS.get(m, m), "budget": r["unit"],
                         "success at budget (validation)": " · ".join(
                             f"{q['budget']}{'*' if q['factor'] == 1 else ''}: {q['success_rate']:.2f}" for q in r["points"]),
                         "verdict": r["verdict"]})
    return pd.DataFrame(rows)


CURVES_NOTE = ("Each point retrains the method on one split's train demos (`curves.split`) at that budget and rolls it out from the same "
               "validation initial states (fresh seeds the state-feedback expert solves; no split tests on them). "
               "`*` is this profile's budget, the one Table II uses. Verdicts: flat (no larger budget gained more "
               "than the tolerance), rising, no success (the curve had not started), untested (no larger budget "
               "tried); all but flat mark the Table II cell †.")


def table_rows(metrics: dict, key: str, paper_key: str, tasks: list[str], digits: int,
               mark_budget: bool = False) -> pd.DataFrame:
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
            if ev and mark_budget and budget_limited(metrics, t, m):
                ours[TASK_LABELS.get(t, t)] += BUDGET_MARK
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


#: pipeline order for the timing table; stages not listed (new ones) sort after these
STAGE_ORDER = ("expert", "demos", "segment", "dynamics", "control", "baseline", "bc", "bco", "gail", "gp_il",
               "evaluate", "ablate", "curves", "sweep")


def _stage_rank(name: str) -> tuple[int, str]:
    return (STAGE_ORDER.index(name) if name in STAGE_ORDER else len(STAGE_ORDER), name)


def timing_rows(timings: dict, tasks: list[str]) -> pd.DataFrame:
    """Per-stage wall times from ``nodeil.timings.load()`` (``{task: {stage: {"wall_seconds": s}}}``)."""
    rows = []
    for t in tasks:
        for stage, m in sorted(timings.get(t, {}).items(), key=lambda kv: _stage_rank(kv[0])):
            if isinstance(m, dict) and "wall_seconds" in m:
                rows.append({"task": t, "stage": stage, "wall_seconds": round(m["wall_seconds"], 1)})
    df = pd.DataFrame(rows)
    if len(df):
        df = pd.concat([df, pd.DataFrame([{"task": "all", "stage": "total", "wall_seconds": round(df.wall_seconds.sum(), 1)}])])
    return df


def _ranked(scores: dict[str, float]) -> list[list[str]]:
    """Methods grouped by equal score (rounded as printed), best group first."""
    groups: dict[float, list[str]] = {}
    for m, v in scores.items():
        groups.setdefault(round(v, 2), []).append(m)
    return [sorted(groups[v]) for v in sorted(groups, reverse=True)]


def _ranking_text(scores: dict[str, float]) -> str:
    return " > ".join(" = ".join(METHOD_LABELS.get(m, m) for m in g) + f" {scores[g[0]]:.2f}" for g in _ranked(scores))


def ranking_notes(metrics: dict, tasks: list[str]) -> list[str]:
    """One sentence per task where our success-rate ranking of the methods differs from the paper's.

    Compared over the methods both report for the task (the paper's "—" entries are left out);
    methods with the same printed success rate tie."""
    table = paper_tables()["table2_success"]
    notes = []
    for t in tasks:
        ours_all = {m: float(v["success_rate_mean"]) for m, v in metrics.get(t, {}).get("evaluate", {}).items()
                    if isinstance(v, dict) and "success_rate_mean" in v}
        paper = {m: float(v[0]) for m in ours_all if (v := (table.get(METHOD_LABELS.get(m, m)) or {}).get(t))}
        ours = {m: ours_all[m] for m in paper}
        if len(paper) >= 2 and _ranked(ours) != _ranked(paper):
            note = f"{TASK_LABELS.get(t, t)}: ours {_ranking_text(ours)}; paper {_ranking_text(paper)}."
            best = max(ours.values())
            short = [METHOD_LABELS.get(m, m) for m, v in sorted(ours.items()) if round(v, 2) < round(best, 2)
                     and budget_limited(metrics, t, m)]
            if short:
                note += f" Budget-limited ({BUDGET_MARK.strip()}), so their gap may be budget: {', '.join(short)}."
            notes.append(note)
    return notes


def table4_rows(metrics: dict, tasks: list[str], with_times: bool = False) -> pd.DataFrame:
    """Table IV: Dynamic-NODE (NODE-IL) vs the GP dynamics model (GP-IL).

    Open-loop columns: each dynamics model rolls the recorded actions of the test demos over
    8-step windows (metrics/<task>/table4.json, both models timed in one process). Closed-loop
    columns: the evaluate stage's end-of-episode errors and success of the method built on it —
    which is what the paper's Table IV reports (its NODE row equals its closed-loop Table V row).
    ``with_times``: the training and per-step times too (nodeil.timings merges them in from timings/)."""
    paper = paper_tables()["table4_dynamics_models"]
    rows = []
    for t in tasks:
        t4 = metrics.get(t, {}).get("table4")
        if not t4:
            continue
        for key, method, label, plabel in (("dynamic_node", "node_il", "Dynamic-NODE (NODE-IL)", "NODE"),
                                           ("gp", "gp_il", "GP (GP-IL)", "GP-IL")):
            ev = metrics.get(t, {}).get("evaluate", {}).get(method)
            pv = (paper.get(plabel) or {}).get(t)
            row = {
                "Task": TASK_LABELS.get(t, t), "Dynamics": label,
                "open-loop E_T (mm)": _fmt(1000 * t4[f"{key}.E_translation_m_mean"], 1000 * t4[f"{key}.E_translation_m_std"], 2),
                "open-loop E_R (deg)": _fmt(t4[f"{key}.E_rotation_deg_mean"], t4[f"{key}.E_rotation_deg_std"], 2),
                "closed-loop E_T (m)": _fmt(ev["translation_error_m_mean"], ev["translation_error_m_std"], 3) if ev else "not run",
                "closed-loop E_R (deg)": _fmt(ev["rotation_error_deg_mean"], ev["rotation_error_deg_std"], 1) if ev else "not run",
                "R_S": _fmt(ev["success_rate_mean"], ev["success_rate_std"]) if ev else "not run",
                "paper E_T / E_R / R_S": (f"{pv['E_T'][0]:.3f} / {pv['E_R'][0]:.1f} / {pv['R_S'][0]:.2f}" if pv else "—"),
            }
            if with_times:
                row["train (s)"] = f"{t4[f'{key}.train_seconds']:.1f}"
                row["step (ms)"] = f"{t4[f'{key}.step_ms']:.2f}"
            rows.append(row)
    return pd.DataFrame(rows)


def failure_rows(metrics: dict, tasks: list[str]) -> pd.DataFrame:
    """Per task and method: how the test episodes ended (nodeil.evaluate.failures), the grasp-held
    rate (grasping tasks) and how far through the skill chain they got."""
    rows = []
    for t in tasks:
        for m, v in metrics.get(t, {}).get("evaluate", {}).items():
            if not isinstance(v, dict) or "success_rate_mean" not in v:
                continue
            outcomes = {k[len("outcome_"):]: int(n) for k, n in v.items() if k.startswith("outcome_")}
            n = sum(outcomes.values())
            if not n:
                continue
            skills = sorted(int(k[len("entered_skill"):-len("_rate")]) for k in v if k.startswith("entered_skill"))
            rows.append({
                "Task": TASK_LABELS.get(t, t), "Method": METHOD_LABELS.get(m, m), "episodes": n,
                "outcomes": ", ".join(f"{k} {c}" for k, c in sorted(outcomes.items(), key=lambda kv: -kv[1])),
                "grasp held": f"{v['grasp_held_mean']:.2f}" if "grasp_held_mean" in v and metrics[t].get("segment", {}).get(
                    "grasp_steps_mean") is not None else "—",
                "skills entered / completed": " · ".join(
                    f"{k}: {v[f'entered_skill{k}_rate']:.2f}/{v.get(f'completed_skill{k}_rate', float('nan')):.2f}" for k in skills),
            })
    return pd.DataFrame(rows)


FAILURE_NOTE = ("Outcomes count every test episode of every split. Grasping tasks: never_grasped (the gripper never "
                "closed), grasped_air (it closed, but the object was never held for 5 consecutive steps, read from the "
                "finger opening and the object's pose), dropped (held, then lost), held_not_placed (held at the end "
                "but not placed / inserted); _stalled: the episode ended at rest (evaluate.stall_steps). Other "
                "tasks: stalled_in_<skill> / timed_out_in_<skill>, the skill the episode ended in. 'grasp held': "
                "share of episodes with the object held for >= 5 consecutive steps. Skills entered / completed: "
                "share of episodes whose skill tracker entered skill k / went past it (the last skill: the task "
                "succeeded); an empty grasp sends the tracker back to the reach skill.")


def skill_rows(metrics: dict, tasks: list[str]) -> pd.DataFrame:
    """Skill-only success (stage skill_eval): each skill started from the expert's boundary state."""
    rows = []
    for t in tasks:
        se = metrics.get(t, {}).get("skill_eval")
        if not se:
            continue
        for m, v in se.items():
            if not isinstance(v, dict):
                continue
            row = {"Task": TASK_LABELS.get(t, t), "Method": METHOD_LABELS.get(m, m)}
            for k, name in enumerate(se["skills"]):  # skills differ per task: name them in the cell
                row[f"skill {k + 1}"] = f"{name}: {v[f'skill{k}_success']:.2f} (n={v[f'skill{k}_episodes']})"
            rows.append(row)
    return pd.DataFrame(rows).fillna("—")  # two-skill tasks have no third skill


SKILL_NOTE = ("Each skill is started from the state the task's state-feedback expert reaches at that skill's "
              "boundary (same skill tracker as a rollout) on split 0's evaluated test episodes; success = the "
              "tracker moves past the skill (the last skill: the task succeeds) within the rollout step limit. "
              "A broken skill shows here even when an earlier one already fails the chained episode.")


def short_task_name(task: str) -> str:
    """``peg_insertion`` -> ``peg``: the summary's keys, short so that ``dvc exp show`` columns fit."""
    return task.split("_")[0]


def summary_metrics(metrics: dict, tasks: list[str]) -> dict[str, dict[str, float]]:
    """``{task: {method: Table II success}}`` with short task names, the one metrics file of the
    report stage (``summary.json``): what ``dvc exp show``'s README recipes put side by side."""
    out: dict[str, dict[str, float]] = {}
    for t in tasks:
        ev = metrics.get(t, {}).get("evaluate", {})
        out[short_task_name(t)] = {m: round(float(v["success_rate_mean"]), 4) for m, v in ev.items()
                                   if isinstance(v, dict) and "success_rate_mean" in v}
    return out
