"""Tables II, III, V and Figures 4, 6 from the metrics files alone, ours beside the paper's.

Every success rate of ours carries its 95 % Wilson interval over all the episodes it pools, and
its n: 30 test episodes cannot tell 0.93 from 1.00, and a reader should see that in the table
rather than take a difference of printed means for a result."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import yaml

from nodeil.methods import labels as method_labels
from nodeil.methods import studied
from nodeil.pipeline.io import atomic_path
from nodeil.report.intervals import wilson_interval

METHOD_LABELS = method_labels()  # {name: label} from the method registry, in the paper's column order
TASK_LABELS = {"peg_insertion": "Peg Insertion", "kits_assembling": "Kits Assembling",
               "beaker_filling": "Beaker Filling", "excavating": "Excavating", "hanging": "Hanging"}
PM = "mean ± std over splits (std: population std of the per-split means)"
WILSON_DEF = "95 % Wilson interval over all n episodes (every split's, pooled)"
WILSON = f"[ ]: {WILSON_DEF}"
#: resamples of the percentile bootstrap behind the error intervals (fixed seed: same metrics, same report)
BOOTSTRAP_RESAMPLES = 10_000
BOOTSTRAP = (f"[ ]: 95 % percentile bootstrap interval of the mean over all n episodes (every split's, pooled; "
             f"{BOOTSTRAP_RESAMPLES:,} resamples of the episodes with replacement, seed 0)")
#: rollout stages whose per-episode records (metrics/<task>/<stage>_episodes.csv) the report reads
EPISODE_STAGES = ("evaluate", "ablate", "fresh", "validate", "ladder")


def paper_tables() -> dict:
    return yaml.safe_load((Path(__file__).parent / "paper_tables.yaml").read_text())


def _fmt(mean: float | None, std: float | None, digits: int = 2) -> str:
    if mean is None:
        return "—"
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def load_metrics(metrics_dir: Path) -> dict[str, dict[str, Any]]:
    """``{task: {stem: metrics JSON}}``, plus each rollout stage's per-episode records as a DataFrame
    under ``"<stage>_episodes"``: the intervals pool episodes, which the JSON summaries (means and
    stds over splits) no longer hold."""
    out: dict[str, dict[str, Any]] = {}
    for f in sorted(metrics_dir.glob("*/*.json")):
        out.setdefault(f.parent.name, {})[f.stem] = json.loads(f.read_text())
    for stage in EPISODE_STAGES:
        for f in sorted(metrics_dir.glob(f"*/{stage}_episodes.csv")):
            try:
                episodes = pd.read_csv(f)
            except pd.errors.EmptyDataError:  # a stage with nothing to roll out (e.g. ladder.rungs: []) wrote no row
                continue
            out.setdefault(f.parent.name, {})[f.stem] = episodes
    return out


def bootstrap_mean_interval(values: np.ndarray, resamples: int = BOOTSTRAP_RESAMPLES,
                            seed: int = 0) -> tuple[float, float]:
    """95 % percentile bootstrap interval of the mean of ``values`` (shape ``(n,)``, one per episode).

    End-of-episode errors are skewed (a few failures sit orders of magnitude above the rest, Figure
    4), so mean ± 1.96·sem would reach below 0; the fixed seed keeps the report byte-identical."""
    if not len(values):
        raise ValueError("an interval of the mean needs episodes: none given")
    means = np.random.default_rng(seed).choice(values, size=(resamples, len(values))).mean(axis=1)
    lo, hi = np.quantile(means, [0.025, 0.975])
    return float(lo), float(hi)


@dataclass(frozen=True)
class Successes:
    """``k`` successes in ``n`` episodes: a success rate and its Wilson interval."""

    k: int
    n: int

    @property
    def rate(self) -> float:
        return self.k / self.n

    @property
    def interval(self) -> tuple[float, float]:
        return wilson_interval(self.k, self.n)

    def cell(self) -> str:
        """``0.93 [0.79, 0.98] n=30``: a table cell."""
        lo, hi = self.interval
        return f"{self.rate:.2f} [{lo:.2f}, {hi:.2f}] n={self.n}"

    def fraction(self) -> str:
        """``0.93 [0.79, 0.98] (28/30)``: the form of a sentence, which names the count."""
        lo, hi = self.interval
        return f"{self.rate:.2f} [{lo:.2f}, {hi:.2f}] ({self.k}/{self.n})"


def successes(episodes: pd.DataFrame) -> Successes:
    """The successes among per-episode records (a ``success`` column of 0 / 1)."""
    return Successes(int((episodes["success"] >= 0.5).sum()), len(episodes))


def _episodes(metrics: dict, task: str, stage: str, method: str) -> pd.DataFrame | None:
    """``method``'s rows of ``stage``'s per-episode records on ``task`` (None: the stage wrote none,
    as in hand-built metrics)."""
    df = metrics.get(task, {}).get(f"{stage}_episodes")
    rows = None if df is None else df[df["method"] == method]
    return rows if rows is not None and len(rows) else None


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
                             f"{q['budget']}{'*' if q['factor'] == 1 else ''}: {q['success_rate']:.2f}"
                             for q in r["points"]),
                         "verdict": r["verdict"]})
    return pd.DataFrame(rows)


CURVES_NOTE = ("Each point retrains the method on one split's train demos (`curves.split`) at that budget and rolls it "
               "out from the same validation initial states (fresh seeds the state-feedback expert solves; no split "
               "tests on them). `*` is this profile's budget, the one Table II uses. Verdicts: flat (no larger budget "
               "gained more than the tolerance), rising, no success (the curve had not started), untested (no larger "
               "budget tried); all but flat mark the Table II cell †.")


def _methods(metrics: dict, tasks: list[str], stages: tuple[str, ...] = ("evaluate",)) -> list[str]:
    """The methods ``stages`` report on any of ``tasks`` (NODE-IL always), in the paper's column order:
    the entries with a success rate (fresh.json's "seeds" is a dict too)."""
    found = {m for t in tasks for st in stages for m, v in metrics.get(t, {}).get(st, {}).items()
             if isinstance(v, dict) and "success_rate_mean" in v}
    return sorted(found | {studied().name}, key=lambda m: list(METHOD_LABELS).index(m) if m in METHOD_LABELS else 99)


def _interval_text(episodes: pd.DataFrame, key: str, digits: int) -> str:
    """`` [lo, hi] n=N`` over every episode: the Wilson interval of a success rate, the bootstrap
    interval of the mean of an error (episodes with no error, NaN, left out of n)."""
    if key == "success_rate":
        s = successes(episodes)
        (lo, hi), n = s.interval, s.n
    else:
        values = episodes[key].dropna().to_numpy()
        (lo, hi), n = bootstrap_mean_interval(values), len(values)
    return f" [{lo:.{digits}f}, {hi:.{digits}f}] n={n}"


def table_rows(metrics: dict, key: str, paper_key: str, tasks: list[str], digits: int,
               mark_budget: bool = False) -> pd.DataFrame:
    """Table II (``key`` success_rate) or III (translation_error_m): per method, our row (mean ± std
    over splits, then the 95 % interval over every episode and its n) above the paper's."""
    paper = paper_tables()[paper_key]
    rows = []
    for m in _methods(metrics, tasks):
        label = METHOD_LABELS.get(m, m)
        ours = {"Model": f"{label} (ours)"}
        theirs = {"Model": f"{label} (paper)"}
        for t in tasks:
            ev = metrics.get(t, {}).get("evaluate", {}).get(m)
            cell = _fmt(ev[f"{key}_mean"], ev[f"{key}_std"], digits) if ev else "not run"
            eps = _episodes(metrics, t, "evaluate", m)
            if ev and eps is not None:
                cell += _interval_text(eps, key, digits)
            if ev and mark_budget and budget_limited(metrics, t, m):
                cell += BUDGET_MARK
            ours[TASK_LABELS.get(t, t)] = cell
            pv = (paper.get(label) or {}).get(t)
            theirs[TASK_LABELS.get(t, t)] = _fmt(pv[0], pv[1], digits) if pv else "—"
        rows += [ours, theirs]
    return pd.DataFrame(rows)


def _rate_cell(metrics: dict, task: str, stage: str, method: str) -> str:
    """``method``'s success on ``task`` in ``stage`` as ``0.93 [0.79, 0.98] n=30`` ("not run": the
    stage did not run it there; the mean alone: no per-episode records)."""
    v = metrics.get(task, {}).get(stage, {}).get(method)
    if not isinstance(v, dict):
        return "not run"
    eps = _episodes(metrics, task, stage, method)
    return f"{v['success_rate_mean']:.2f}" if eps is None else successes(eps).cell()


def fresh_rows(metrics: dict, tasks: list[str]) -> pd.DataFrame:
    """Table II beyond the demo seeds: per method, our Table II success (each split's test demos)
    above the same policies' success on fresh expert-solved initial states that are in no split and
    no demo (stage fresh), each with its Wilson interval and n; "not run" where a task has no fresh
    stage (a profile may run it on fewer tasks)."""
    rows = []
    for m in _methods(metrics, tasks, ("evaluate", "fresh")):
        label = METHOD_LABELS.get(m, m)
        rows += [{"Model": f"{label} ({name})",
                  **{TASK_LABELS.get(t, t): _rate_cell(metrics, t, stage, m) for t in tasks}}
                 for stage, name in (("evaluate", "test seeds, Table II"), ("fresh", "fresh seeds"))]
    return pd.DataFrame(rows)


def fresh_note(metrics: dict, tasks: list[str]) -> str:
    """What Table II on fresh seeds compares, with each task's fresh seeds per split."""
    counts = []
    for t in tasks:
        seeds = metrics.get(t, {}).get("fresh", {}).get("seeds")
        if seeds:
            sizes = sorted({len(s) for s in seeds.values()})
            counts.append(f"{TASK_LABELS.get(t, t)} {len(seeds)} splits × {'/'.join(map(str, sizes))}")
    return ("Test seeds: Table II's episodes (each split's test demos). Fresh seeds: each split's policy rolled out "
            "from initial states the task's expert solves that are in no split and no demo (stage fresh, "
            "`metrics/<task>/fresh.json`; nothing is chosen on them), so the gap between the two rows is how far "
            f"Table II carries beyond the 100 demo seeds. {WILSON}. Fresh seeds per split: "
            f"{', '.join(counts) or 'none (stage fresh not run)'}.")


#: the validate stage's episode sources (its CSV's ``source`` column), as the table names them
VALIDATION_SOURCES = {"val_demo": "validation demos", "fresh_val": "fresh validation seeds"}


def validation_rows(metrics: dict, tasks: list[str]) -> pd.DataFrame:
    """The validate stage's rollouts (what chose NODE-IL's departures from the paper), per task and
    method: success over every validation episode and per source, with Wilson intervals; a task
    without the stage says "not run". Non-method entries of validate.json (its seeds) are skipped."""
    rows = []
    for t in tasks:
        val = metrics.get(t, {}).get("validate")
        if not val:
            rows.append({"Task": TASK_LABELS.get(t, t), "Method": "—", "all validation episodes": "not run"})
            continue
        for m in (m for m, v in val.items() if isinstance(v, dict) and m in METHOD_LABELS):
            row = {"Task": TASK_LABELS.get(t, t), "Method": METHOD_LABELS[m],
                   "all validation episodes": _rate_cell(metrics, t, "validate", m)}
            eps = _episodes(metrics, t, "validate", m)
            for src, g in ([] if eps is None else sorted(eps.groupby("source"), key=lambda kv: str(kv[0]))):
                row[VALIDATION_SOURCES.get(src, src)] = successes(g).cell()
            rows.append(row)
    return pd.DataFrame(rows).fillna("—")


VALIDATION_NOTE = ("Stage validate: every choice that departs from the paper's setup was made on these episodes, "
                   "never on a test seed. Validation demos: each split's validation demos' initial states; fresh "
                   "validation seeds: initial states the expert solves, in no split and no demo (and not the fresh "
                   f"stage's). {WILSON}.")


#: the ladder's first row: the default profile's NODE-IL (the validate stage's own episodes)
DEFAULT_RUNG = "default"


def ladder_successes(metrics: dict, task: str) -> dict[str, Successes]:
    """{rung: successes} of the task's ladder stage, the default first (its validate episodes on the
    ladder's splits and seeds); {} where the task has no ladder."""
    lad, eps = metrics.get(task, {}).get("ladder"), metrics.get(task, {}).get("ladder_episodes")
    if not lad or eps is None:
        return {}
    seeds = {(int(k), int(s)) for k, v in lad["seeds"].items() for s in v}
    val = _episodes(metrics, task, "validate", studied().name)
    if val is None:
        raise ValueError(f"{task}: metrics/{task}/ladder.json exists but validate_episodes.csv has no NODE-IL rows")
    default = val[[(int(k), int(s)) in seeds for k, s in zip(val["split"], val["seed"])]]
    out = {DEFAULT_RUNG: successes(default)}
    for rung, g in eps.groupby("rung", sort=False):
        if len(g) != len(default):
            raise ValueError(f"{task}: ladder rung {rung!r} has {len(g)} episodes, the default {len(default)}: "
                             f"rerun the ladder stage")
        out[str(rung)] = successes(g)
    return out


#: rungs of nodeil.experiments.ladder.RUNGS that a profile may leave out for their cost, and that cost as
#: measured: the ladder table keeps their row ("not run" where no task ran them), so that a reader sees the
#: departure untested rather than absent. Measured 2026-12-25 on this project's 2-core machine.
COSTLY_RUNGS = {"solver_paper": "dopri5 + adjoint fits are 33x / 75x slower per Dynamic- / Control-NODE iteration "
                                "than the default's solver, about 7 h of single-threaded fits per task at the "
                                "ladder's budgets (Excavating, 3 splits: `python benchmarks/bench_solver_rung.py`, "
                                "docs/speed.md); not run on 2 cores. solver_dopri5 is the same solver with direct "
                                "backprop (the same gradients within 0.2 %), 14x cheaper"}


def _unrun_rungs(per_task: dict[str, dict[str, Successes]]) -> list[str]:
    """The rungs of nodeil.experiments.ladder.RUNGS that no task's ladder ran (a rung that is the default's
    own policy on one task is still to run on the others)."""
    from nodeil.experiments.ladder import RUNGS

    return [r for r in RUNGS if not any(r in by_rung for by_rung in per_task.values())]


#: not_run entries that ladder runs on older code recorded, and the rung that runs the departure since: the
#: table shows that rung's row (measured, or "= default" where it changes nothing) instead of the stale reason
SUPERSEDED_NOT_RUN = {"extra state-rule skills": "segmentation_paper"}


def _same_as_default(rung: str, task: str) -> bool:
    """True when ``rung`` on ``task`` refits nothing and rolls out nothing differently: the ladder stage would
    roll the default's own policy out again on the same seeds (segmentation_paper on a task without state-rule
    skills: the paper's segmentation is the task's own; Excavating's and Hanging's reruns of it match the
    default episode for episode)."""
    from nodeil.experiments.ladder import RUNGS
    from nodeil.tasks import get_task

    if rung not in RUNGS:
        return False
    on = RUNGS[rung].on(get_task(task))
    return not (on.refits_control or on.refits_dynamics or on.evaluate)


def _default_by_construction(per_task: dict[str, dict[str, Successes]], rung: str, task: str) -> bool:
    """The task's ladder ran and did not roll ``rung`` out, which changes nothing there: its cell is the
    default's. ``per_task``: {task: ladder_successes}."""
    return bool(per_task[task]) and rung not in per_task[task] and _same_as_default(rung, task)


def ladder_rows(metrics: dict, tasks: list[str]) -> pd.DataFrame:
    """The departure ladder (stage ladder): a row per rung, a column per task, each cell the rung's
    validation success with its Wilson interval and an arrow where its interval is apart from the
    default's (↓ below, ↑ above); departures no rung runs, with why, are in the note."""
    per_task = {t: ladder_successes(metrics, t) for t in tasks}
    rungs: list[str] = []
    for by_rung in per_task.values():
        rungs += [r for r in by_rung if r not in rungs]
    rungs += [r for r in _unrun_rungs(per_task) if r in COSTLY_RUNGS]  # a row of "not run": why is in the note
    rows = []
    for r in rungs:
        row = {"Rung (back to the paper's value)": r}
        for t in tasks:
            cell = per_task[t].get(r)
            if cell is None:
                # a rung that is the default's own policy on this task has the default's outcomes (not rerun)
                same = _default_by_construction(per_task, r, t)
                row[TASK_LABELS.get(t, t)] = per_task[t][DEFAULT_RUNG].cell() + " (= default)" if same else "not run"
                continue
            rel = _compare(cell.interval, per_task[t][DEFAULT_RUNG].interval) if r != DEFAULT_RUNG else 0
            row[TASK_LABELS.get(t, t)] = cell.cell() + {-1: " ↓", 0: "", 1: " ↑"}[rel]
        rows.append(row)
    return pd.DataFrame(rows)


def _per_task(values: dict[str, dict[str, str]], tasks: list[str]) -> dict[str, str]:
    """{key: {task: text}} -> {key: text}: the text where every task has the same, else each distinct
    text once, labelled with the tasks that have it (tasks' ladders run on different code can differ)."""
    out = {}
    for k, by in values.items():
        if len(set(by.values())) == 1 and len(by) == len(tasks):
            out[k] = next(iter(by.values()))
            continue
        groups: dict[str, list[str]] = {}
        for t, v in by.items():
            groups.setdefault(v, []).append(TASK_LABELS.get(t, t))
        out[k] = " / ".join(f"{', '.join(names)}: {v}" for v, names in groups.items())
    return out


def ladder_note(metrics: dict, tasks: list[str]) -> str:
    changes_by: dict[str, dict[str, str]] = {}
    not_run_by: dict[str, dict[str, str]] = {}
    per_task = {t: ladder_successes(metrics, t) for t in tasks}
    for t in tasks:
        lad = metrics.get(t, {}).get("ladder") or {}
        for r, v in lad.items():
            if isinstance(v, dict) and "changes" in v:
                changes_by.setdefault(r, {})[t] = ", ".join(f"{k}={x}" for k, x in v["changes"].items())
        for k, why in lad.get("not_run", {}).items():
            # a reason recorded before a rung ran the departure: stale once the task's row has that rung
            if not (k in SUPERSEDED_NOT_RUN and (SUPERSEDED_NOT_RUN[k] in per_task[t]
                                                 or _default_by_construction(per_task, SUPERSEDED_NOT_RUN[k], t))):
                not_run_by.setdefault(k, {})[t] = why
    changes, not_run = _per_task(changes_by, tasks), _per_task(not_run_by, tasks)
    unrun = _unrun_rungs(per_task)
    not_run.update({r: COSTLY_RUNGS[r] for r in unrun if r in COSTLY_RUNGS})
    elsewhere = [r for r in unrun if r not in COSTLY_RUNGS]
    if elsewhere:
        not_run[", ".join(elsewhere)] = ("no task's ladder ran them here: `bash scripts/reproduce.sh --only ladder "
                                         "--set 'ladder.rungs=[<rung>]' --tag <name> <task>` runs one at the "
                                         "reproduction protocol")
    what = "; ".join(f"{r}: {c}" for r, c in changes.items())
    rungs = [r for by_rung in per_task.values() for r in by_rung]
    same = {r: [TASK_LABELS.get(t, t) for t in tasks if _default_by_construction(per_task, r, t)]
            for r in dict.fromkeys(rungs)}
    same_text = "".join(f" {r} on {', '.join(ts)}: = default (on these tasks the rung refits nothing and rolls out "
                        "nothing differently, so its episodes are the default's; not rerun)." for r, ts in same.items()
                        if ts)
    return (f"Stage ladder: each rung refits NODE-IL with one departure set back to the paper's value and rolls it "
            f"out on the validate stage's seeds (each split's validation demos and fresh validation seeds; never a "
            f"test seed); `default` is the validate stage's NODE-IL on the same splits and seeds. {WILSON}; ↓ / ↑: "
            f"interval below / above the default's. Rungs: {what or 'none'}. Not run: "
            + ("; ".join(f"{k} ({v})" for k, v in not_run.items()) or "nothing") + "." + same_text)


def dynamics_claim(metrics: dict, tasks: list[str], ablated: list[str]) -> str:
    """The report's one sentence on the paper's method claim (Table V: NODE-IL without the Dynamic-NODE
    is worse), with intervals: pooled over the tasks, on validation rollouts (ladder rung
    ``without_dynamics`` against the default) and on Table V's test episodes (same episodes)."""
    def pooled(pairs: list[tuple[Successes, Successes]]) -> tuple[Successes, Successes]:
        return (Successes(sum(a.k for a, _ in pairs), sum(a.n for a, _ in pairs)),
                Successes(sum(b.k for _, b in pairs), sum(b.n for _, b in pairs)))

    val = [(s[DEFAULT_RUNG], s["without_dynamics"]) for t in tasks
           if "without_dynamics" in (s := ladder_successes(metrics, t))]
    test = [(successes(same_episodes(metrics, t)), successes(eps)) for t in ablated
            for name, _, eps in _ablate_variants(metrics, t) if name.startswith("w/o")]
    parts = []
    for label, pairs, where in (("validation rollouts", val, "ladder"), ("Table V's test episodes", test, "ablate")):
        if pairs:
            with_dyn, without = pooled(pairs)
            rel = _compare(without.interval, with_dyn.interval)
            word = {-1: "below", 0: "tied with", 1: "above"}[rel]
            parts.append((rel, f"on {label} ({len(pairs)} task(s), stage {where}) NODE-IL without the Dynamic-NODE "
                               f"scores {without.fraction()}, {word} NODE-IL's {with_dyn.fraction()}"))
    if not parts:
        return ("The paper's Dynamic-NODE claim is not tested in this profile (no ladder and no w/o Dynamic-NODE "
                "ablation).")
    rels = {rel for rel, _ in parts}
    if rels == {-1}:
        verdict = "holds here"
    elif 1 in rels:
        verdict = "is contradicted here: NODE-IL does better without the Dynamic-NODE"
    else:
        verdict = ("is not borne out here: training the Control-NODE through the learned dynamics makes no "
                   "measurable difference against training it on the demonstrated actions")
    return ("The paper's Dynamic-NODE claim (Table V: without it, success drops; 0.84 < 0.88 on Peg "
            f"Insertion) {verdict}: "
            + "; ".join(text for _, text in parts) + f" (pooled over tasks; {WILSON_DEF}).")


def dynamics_by_demos_sentence(fig5: pd.DataFrame) -> str:
    """Figure 5's Dynamic-NODE sentence: at each number of train demos where the sweep ran both, NODE-IL
    against NODE-IL w/o Dynamic-NODE, pooled over tasks (k of n episodes, Wilson intervals), "tied" where
    the intervals overlap. ``fig5``: ``nodeil.report.figures.fig5_data``."""
    # sweep points only: the same subsets and test episodes for both (the full-train point of w/o
    # Dynamic-NODE is the ablate stage's subset of evaluate's episodes; the claim sentence compares those)
    ours = fig5[(fig5.source == "sweep") & fig5["n"].notna()]
    parts = []
    for n_train in sorted(set(ours.n_train)):
        pair = _with_and_without_dynamics(ours[ours.n_train == n_train])
        if pair is None:
            continue
        a, b, both = pair
        word = {-1: "below", 0: "tied with", 1: "above"}[_compare(b.interval, a.interval)]
        parts.append(f"at {int(n_train)} train demos ({len(both)} task(s)) w/o Dynamic-NODE {b.fraction()} is {word} "
                     f"NODE-IL's {a.fraction()}")
    if not parts:
        return "The sweep ran no NODE-IL w/o Dynamic-NODE point (sweep.without_dynamics) in this profile."
    return "Pooled over tasks: " + "; ".join(parts) + "." + _dynamics_by_task(ours)


def _with_and_without_dynamics(at: pd.DataFrame) -> tuple[Successes, Successes, list[str]] | None:
    """Figure 5 rows of one number of train demos: NODE-IL's and NODE-IL w/o Dynamic-NODE's successes pooled
    over the tasks that ran both, and those tasks; None where no task ran both."""
    from nodeil.experiments.sweep import WITHOUT_DYNAMICS

    with_dyn, without = at[at.method == studied().name], at[at.method == WITHOUT_DYNAMICS]
    both = sorted(set(with_dyn.task) & set(without.task))
    if not both:
        return None
    a, b = with_dyn[with_dyn.task.isin(both)], without[without.task.isin(both)]
    return Successes(int(a.k.sum()), int(a.n.sum())), Successes(int(b.k.sum()), int(b.n.sum())), both


def _dynamics_by_task(ours: pd.DataFrame) -> str:
    """Task by task, the sweep points where w/o Dynamic-NODE's interval is apart from NODE-IL's (a pool over
    tasks can hide one task that goes against the others); "" for a single task (the pooled sentence is it)."""
    tasks = list(dict.fromkeys(ours.task))
    if len(tasks) < 2:
        return ""
    texts, tied = [], []
    for task in tasks:
        t = ours[ours.task == task]
        apart: dict[int, list[str]] = {-1: [], 1: []}
        for n_train in sorted(set(t.n_train)):
            pair = _with_and_without_dynamics(t[t.n_train == n_train])
            if pair is not None and (rel := _compare(pair[1].interval, pair[0].interval)):
                apart[rel].append(str(int(n_train)))
        label = TASK_LABELS.get(task, task)
        if not apart[1] and not apart[-1]:
            tied.append(label)
        texts += [f"{label}: w/o Dynamic-NODE {word} NODE-IL at {', '.join(ns)} train demos"
                  for rel, word in ((1, "above"), (-1, "below")) if (ns := apart[rel])]
    if tied:
        texts.append(f"tied at every point on {', '.join(tied)}")
    return " Task by task (intervals apart): " + "; ".join(texts) + "."


def split_mean_std(episodes: pd.DataFrame, column: str) -> tuple[float, float]:
    """Mean ± population std over splits of each split's mean of ``column``: the evaluate stage's
    summary (nodeil.evaluate.run.summarize), recomputed on a subset of its episodes."""
    per_split = episodes.groupby("split")[column].mean()
    return float(per_split.mean()), float(per_split.std(ddof=0))


def same_episodes(metrics: dict, task: str) -> pd.DataFrame:
    """The evaluate stage's NODE-IL episodes on exactly the ablate stage's (split, seed) pairs: the
    ablation variants run on a subset of the test episodes, and a row that pooled all of them would
    differ from the variants by which episodes it drew as well as by the variant.

    Raises ValueError where either stage has no episodes, the variants' episodes differ, or NODE-IL's
    evaluate episodes lack one of them."""
    ab = metrics[task]["ablate_episodes"]
    pairs = {v: set(zip(g["split"], g["seed"])) for v, g in ab.groupby("variant")}
    want = set().union(*pairs.values())
    if any(p != want for p in pairs.values()):
        raise ValueError(f"{task}: the ablation variants ran on different episodes; Table V compares rows on one set")
    ev = _episodes(metrics, task, "evaluate", studied().name)
    if ev is None or not want:
        raise ValueError(f"{task}: Table V needs NODE-IL's evaluate episodes and the ablate stage's, and one is empty")
    missing = sorted(want - set(zip(ev["split"], ev["seed"])))
    if missing:
        raise ValueError(f"{task}: the evaluate stage has no NODE-IL episode for the ablation's (split, seed) "
                         f"{missing[:5]}{' ...' if len(missing) > 5 else ''}; Table V needs NODE-IL on the same "
                         "episodes")
    return ev[[pair in want for pair in zip(ev["split"], ev["seed"])]]


def same_episodes_success(metrics: dict, task: str) -> dict[str, float]:
    """NODE-IL's success on the ablation's episodes as a summary (``success_rate_mean`` / ``_std``):
    Figure 6's σ = 0 point, drawn on the same episodes as its noise points."""
    mean, std = split_mean_std(same_episodes(metrics, task), "success")
    return {"success_rate_mean": mean, "success_rate_std": std}


#: Table V's label for the NODE-IL row
SAME_EPISODES = "NODE-IL (same episodes)"


def _variant(name: str, v: dict) -> tuple[str, str, str]:
    """An ablation variant's (paper Table V key, phrase for a sentence, the paper's finding it tests)."""
    if name.startswith("w/o"):
        return "w/o Dynamic-NODE", "without the Dynamic-NODE", "the Dynamic-NODE helps"
    s = f"{v['noise_sigma']:g}"
    return f"noise sigma={s}", f"with observation noise σ={s}", f"observation noise σ={s} lowers success"


def _ablate_variants(metrics: dict, task: str) -> list[tuple[str, dict, pd.DataFrame]]:
    """Each variant of ``task``'s ablate.json: (name, its record, its episodes)."""
    ab = metrics[task]["ablate_episodes"]
    return [(name, v, ab[ab["variant"] == name]) for name, v in metrics[task]["ablate"].items() if isinstance(v, dict)]


def ablation_rows(metrics: dict, tasks: list[str]) -> pd.DataFrame:
    """Table V: per task, NODE-IL and every ablation variant on the same episodes (one n per task)."""
    paper = paper_tables()["table5_ablation"]
    rows = []
    for t in tasks:
        variants = [(SAME_EPISODES, same_episodes(metrics, t), "NODE-IL")] + [
            (name, eps, _variant(name, v)[0]) for name, v, eps in _ablate_variants(metrics, t)]
        for name, eps, pkey in variants:
            pv = (paper.get(pkey) or {}).get(t)
            lo, hi = successes(eps).interval
            rows.append({"Task": TASK_LABELS.get(t, t), "Method": name,
                         "E_T (m) ours": _fmt(*split_mean_std(eps, "translation_error_m"), 3),
                         "E_R (deg) ours": _fmt(*split_mean_std(eps, "rotation_error_deg"), 1),
                         "R_S ours": f"{_fmt(*split_mean_std(eps, 'success'))} [{lo:.2f}, {hi:.2f}]",
                         "n": len(eps), "R_S paper": _fmt(*pv["R_S"]) if pv else "—",
                         "splits": eps["split"].nunique()})
    return pd.DataFrame(rows)


ABLATION_NOTE = (f"{PM}; R_S ours: then [ ], the {WILSON_DEF}. n: episodes, the same (split, test seed) "
                 f"pairs in every row of a task: the ablate stage's. {SAME_EPISODES} is the evaluate stage's NODE-IL "
                 "on exactly those episodes, so it can differ from Table II's NODE-IL (every evaluated episode).")


def _compare(a: tuple[float, float], b: tuple[float, float]) -> int:
    """1 where interval ``a`` lies wholly above ``b``, -1 wholly below, 0 where they overlap or touch
    (tied). A point is an interval of zero width."""
    return 1 if a[0] > b[1] else -1 if a[1] < b[0] else 0


#: our order of a variant against NODE-IL (``_compare``), as a sentence says it
_RELATION = {0: "tied (95 % Wilson intervals overlap)", 1: "above it (intervals apart)",
             -1: "below it (intervals apart)"}


def ablation_contradictions(metrics: dict, tasks: list[str]) -> list[str]:
    """One sentence per Table V variant whose order against NODE-IL (on the same episodes) goes
    against the paper's: ours compared by Wilson intervals (overlap: tied), the paper's values as
    points (its std over 5 splits is small)."""
    paper = paper_tables()["table5_ablation"]
    notes = []
    for t in tasks:
        node = successes(same_episodes(metrics, t))
        pn = (paper.get("NODE-IL") or {}).get(t)
        for name, v, eps in _ablate_variants(metrics, t):
            pkey, phrase, finding = _variant(name, v)
            pv = (paper.get(pkey) or {}).get(t)
            if not (pn and pv):
                continue
            ours = successes(eps)
            rel = _compare(ours.interval, node.interval)
            prel = _compare((pv["R_S"][0],) * 2, (pn["R_S"][0],) * 2)
            if rel == prel:
                continue
            note = (f"{TASK_LABELS.get(t, t)}: {phrase}, {ours.fraction()} against NODE-IL's {node.fraction()} on the "
                    f"same episodes — {_RELATION[rel]}, where the paper has {pv['R_S'][0]:.2f} "
                    f"{'<' if prel < 0 else '>' if prel > 0 else '='} {pn['R_S'][0]:.2f}")
            if prel < 0:
                note += (f": our run does not show that {finding}" if rel == 0 else
                         f": our run shows the reverse of the paper's finding that {finding}")
            notes.append(note + ".")
    return notes


def _paper_chain(scores: dict[str, float]) -> str:
    """The paper's ranking as printed: ``NODE-IL 0.88 > GP-IL 0.47 > BCO = GAIL 0.01`` (equal values tie)."""
    groups: dict[float, list[str]] = {}
    for m, v in scores.items():
        groups.setdefault(round(v, 2), []).append(m)
    return " > ".join(" = ".join(METHOD_LABELS.get(m, m) for m in sorted(groups[v])) + f" {v:.2f}"
                      for v in sorted(groups, reverse=True))


def _our_success(metrics: dict, task: str, method: str) -> tuple[float, tuple[float, float], str]:
    """(rate, interval, text) of our Table II success: the Wilson interval over the method's
    evaluate episodes; a method without per-episode records (hand-built metrics) is a point at its mean."""
    eps = _episodes(metrics, task, "evaluate", method)
    if eps is None:
        mean = float(metrics[task]["evaluate"][method]["success_rate_mean"])
        return mean, (mean, mean), f"{mean:.2f}"
    s = successes(eps)
    return s.rate, s.interval, s.fraction()


#: episodes behind one of the paper's Table II cells: 5 splits x 30 test demos
PAPER_EPISODES = 150


def _paper_interval(rate: float) -> tuple[float, float]:
    """The 95 % Wilson interval of a paper cell, read as round(rate x PAPER_EPISODES) successes."""
    return wilson_interval(int(round(rate * PAPER_EPISODES)), PAPER_EPISODES)


def ranking_notes(metrics: dict, tasks: list[str]) -> list[str]:
    """One sentence per task where our success-rate ranking of the methods, ties counted, differs
    from the paper's.

    The rule: one of our methods ranks below another only where its 95 % Wilson interval's upper
    bound is below the other's lower bound; intervals that overlap (or touch) tie. That is a
    relation between pairs, not a split into tiers (a can tie b and b tie c while a ranks below c),
    so the rankings are compared pair by pair. The paper's cells are read the same way, as k of
    PAPER_EPISODES episodes (its 5 splits x 30 test episodes): a pair the paper separates by less
    than its own interval (0.01 against 0.00) is a tie there too. A task gets a sentence
    where any pair differs, naming each such pair: reversed (apart both ways, in opposite orders),
    tied by us where the paper orders it, or apart for us where the paper ties it. Compared over the
    methods both report for the task (the paper's "—" entries left out); deterministic: methods in
    the order of our rate, then of name."""
    table = paper_tables()["table2_success"]
    notes = []
    for t in tasks:
        ev = metrics.get(t, {}).get("evaluate", {})
        paper = {m: float(v[0]) for m in ev if isinstance(ev[m], dict) and "success_rate_mean" in ev[m]
                 and (v := (table.get(METHOD_LABELS.get(m, m)) or {}).get(t))}
        if len(paper) < 2:
            continue
        ours = {m: _our_success(metrics, t, m) for m in paper}
        order = sorted(ours, key=lambda m: (-ours[m][0], METHOD_LABELS.get(m, m)))
        found: dict[str, list[str]] = {"reversed": [], "tied": [], "apart": []}
        for i, a in enumerate(order):
            for b in order[i + 1:]:
                rel, prel = _compare(ours[a][1], ours[b][1]), _compare(_paper_interval(paper[a]),
                                                                       _paper_interval(paper[b]))
                if rel == prel:
                    continue
                kind = "tied" if rel == 0 else "apart" if prel == 0 else "reversed"
                hi, lo = (a, b) if (prel if kind == "tied" else rel) > 0 else (b, a)
                found[kind].append(f"{METHOD_LABELS.get(hi, hi)} > {METHOD_LABELS.get(lo, lo)}")
        if not any(found.values()):
            continue
        note = (f"{TASK_LABELS.get(t, t)}: ours {', '.join(f'{METHOD_LABELS.get(m, m)} {ours[m][2]}' for m in order)}; "
                f"paper {_paper_chain(paper)}.")
        for kind, text in (("reversed", "Reversed (our intervals apart, the paper's order the other way)"),
                           ("tied", "Tied by our intervals where the paper ranks"),
                           ("apart", "Apart by our intervals where the paper ties")):
            if found[kind]:
                note += f" {text}: {', '.join(found[kind])}."
        short = [METHOD_LABELS.get(m, m) for m in sorted(ours) if budget_limited(metrics, t, m)
                 and any(_compare(ours[o][1], ours[m][1]) > 0 for o in ours)]
        if short:
            note += f" Budget-limited ({BUDGET_MARK.strip()}), so their gap may be budget: {', '.join(short)}."
        notes.append(note)
    return notes


def contradiction_section(metrics: dict, tasks: list[str], ablated: list[str]) -> str:
    """reports/README.md's section "Where our results contradict the paper": one sentence, with
    numbers and intervals, for every Table II ranking (ties counted, ranking_notes) and every Table V
    variant against NODE-IL (ablation_contradictions, tasks ``ablated``) that goes against the paper's."""
    parts = [("Table II: our success ranking (methods whose intervals overlap tie) against the paper's",
              ranking_notes(metrics, tasks)),
             ("Table V: an ablation variant against NODE-IL on the same episodes, against the paper's order",
              ablation_contradictions(metrics, ablated))]
    return ("## Where our results contradict the paper\n\n"
            f"{dynamics_claim(metrics, tasks, ablated)}\n\n"
            f"Every place where our result goes against the paper's; [ ]: the {WILSON_DEF}, (k/n): successes of "
            f"episodes; the paper's cells are read as k of its {PAPER_EPISODES} episodes (5 splits x 30), "
            "with the same interval.\n\n"
            + "\n".join(f"{title}:\n\n" + ("\n".join(f"- {n}" for n in notes) or "- nowhere") + "\n"
                        for title, notes in parts))


#: pipeline order for the timing table; stages not listed (new ones) sort after these
STAGE_ORDER = ("expert", "demos", "segment", "dynamics", "control", "baseline", "bc", "bco", "gail", "gp_il",
               "evaluate", "ablate", "curves", "sweep")


def _stage_rank(name: str) -> tuple[int, str]:
    return (STAGE_ORDER.index(name) if name in STAGE_ORDER else len(STAGE_ORDER), name)


def timing_rows(timings: dict, tasks: list[str]) -> pd.DataFrame:
    """Per-stage wall times from ``nodeil.pipeline.timings.load()`` (``{task: {stage: {"wall_seconds": s}}}``)."""
    rows = []
    for t in tasks:
        for stage, m in sorted(timings.get(t, {}).items(), key=lambda kv: _stage_rank(kv[0])):
            if isinstance(m, dict) and "wall_seconds" in m:
                rows.append({"task": t, "stage": stage, "wall_seconds": round(m["wall_seconds"], 1)})
    df = pd.DataFrame(rows)
    if len(df):
        df = pd.concat([df, pd.DataFrame([{"task": "all", "stage": "total",
                                           "wall_seconds": round(df.wall_seconds.sum(), 1)}])])
    return df


def table4_rows(metrics: dict, tasks: list[str], with_times: bool = False) -> pd.DataFrame:
    """Table IV: Dynamic-NODE (NODE-IL) vs the GP dynamics model (GP-IL).

    Open-loop columns: each dynamics model rolls the recorded actions of the test demos over
    8-step windows (metrics/<task>/table4.json, both models timed in one process). Closed-loop
    columns: the evaluate stage's end-of-episode errors and success of the method built on it —
    which is what the paper's Table IV reports (its NODE row equals its closed-loop Table V row).
    ``with_times``: the training and per-step times too (nodeil.pipeline.timings merges them in from timings/)."""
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
                "open-loop E_T (mm)": _fmt(1000 * t4[f"{key}.E_translation_m_mean"],
                                           1000 * t4[f"{key}.E_translation_m_std"], 2),
                "open-loop E_R (deg)": _fmt(t4[f"{key}.E_rotation_deg_mean"], t4[f"{key}.E_rotation_deg_std"], 2),
                "closed-loop E_T (m)": (_fmt(ev["translation_error_m_mean"], ev["translation_error_m_std"], 3) if ev
                                        else "not run"),
                "closed-loop E_R (deg)": (_fmt(ev["rotation_error_deg_mean"], ev["rotation_error_deg_std"], 1) if ev
                                          else "not run"),
                "R_S": _fmt(ev["success_rate_mean"], ev["success_rate_std"]) if ev else "not run",
                "paper E_T / E_R / R_S": (f"{pv['E_T'][0]:.3f} / {pv['E_R'][0]:.1f} / {pv['R_S'][0]:.2f}" if pv
                                          else "—"),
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
                "grasp held": (f"{v['grasp_held_mean']:.2f}" if "grasp_held_mean" in v
                               and metrics[t].get("segment", {}).get("grasp_steps_mean") is not None else "—"),
                "skills entered / completed": " · ".join(
                    f"{k}: {v[f'entered_skill{k}_rate']:.2f}/{v.get(f'completed_skill{k}_rate', float('nan')):.2f}"
                    for k in skills),
            })
    return pd.DataFrame(rows)


FAILURE_NOTE = ("Outcomes count every test episode of every split. Grasping tasks: never_grasped (the gripper never "
                "closed), grasped_air (it closed, but the object was never held for 5 consecutive steps, read from the "
                "finger opening and the object's pose), dropped (held, then lost), held_not_placed (held at the end "
                "but not placed / inserted); _stalled: the episode ended at rest (evaluate.stall_steps). Other "
                "tasks: stalled_in_<skill> / timed_out_in_<skill>, the skill the episode ended in. 'grasp held': "
                "share of episodes with the object held for >= 5 consecutive steps. Skills entered / completed: "
                "share of episodes whose skill tracker entered skill k / went past it (the last skill: the task "
                "succeeded, so it can exceed the share that entered it where a task succeeds with the tracker still "
                "in an earlier skill: a Hanging strip let go early that falls onto the rod); an empty grasp sends "
                "the tracker back to the reach skill.")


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
