"""Figures 4, 5 and 6 and the baselines' learning curves as PNGs.

Each paper figure has a ``*_data`` function that returns exactly what it draws, as a DataFrame, so
tests check the figures' content (tests/test_figures.py) without reading pixels."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from nodeil.experiments.sweep import WITHOUT_DYNAMICS  # noqa: E402
from nodeil.pipeline.io import atomic_path  # noqa: E402
from nodeil.report.intervals import wilson_interval  # noqa: E402

#: Figure 4's quantities: (column in the episodes CSV, axis label)
FIG4_QUANTITIES = (("translation_error_m", "translation error (m)"), ("rotation_error_deg", "rotation error (deg)"))
#: errors of exactly 0 are drawn here on the log axis
FIG4_FLOOR = 1e-4


def fig4_data(episodes: dict[str, pd.DataFrame], method_labels: dict[str, str] | None = None) -> pd.DataFrame:
    """What Figure 4 draws: one row per (task, method, quantity, episode), ``value`` clipped at
    FIG4_FLOOR, methods in ``method_labels`` order (others after, sorted)."""
    method_labels = method_labels or {}
    rows = []
    for task, df in episodes.items():
        order = [m for m in method_labels if m in set(df["method"])] + sorted(set(df["method"]) - set(method_labels))
        for col, _ in FIG4_QUANTITIES:
            for m in order:
                for v in df.loc[df["method"] == m, col].clip(lower=FIG4_FLOOR).values:
                    rows.append({"task": task, "method": m, "label": method_labels.get(m, m), "quantity": col,
                                 "value": float(v)})
    return pd.DataFrame(rows, columns=["task", "method", "label", "quantity", "value"])


def fig4_errors(episodes: dict[str, pd.DataFrame], path: Path, labels: dict[str, str] | None = None,
                method_labels: dict[str, str] | None = None) -> None:
    """Figure 4 as the paper's: per-episode translation (top) and rotation (bottom) errors at
    episode end, one column per high-precision task (the caller passes those), methods side by side."""
    labels = labels or {}
    data = fig4_data(episodes, method_labels)
    tasks = list(episodes)
    fig, axes = plt.subplots(2, max(1, len(tasks)), figsize=(3.6 * max(1, len(tasks)), 5.4), squeeze=False)
    for j, task in enumerate(tasks):
        for i, (col, label) in enumerate(FIG4_QUANTITIES):
            ax = axes[i][j]
            d = data[(data.task == task) & (data.quantity == col)]
            order = list(dict.fromkeys(d["method"]))
            ax.boxplot([d.loc[d.method == m, "value"].values for m in order],
                       tick_labels=[d.loc[d.method == m, "label"].iloc[0] for m in order])
            ax.set_yscale("log")
            ax.tick_params(axis="x", labelsize=8, rotation=30)
            if j == 0:
                ax.set_ylabel(label)
            if i == 0:
                ax.set_title(labels.get(task, task))
    fig.suptitle("Figure 4 — errors at episode end, every test episode of every split (log scale; 0 drawn at "
                 f"{FIG4_FLOOR:g})")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)


def fig6_data(ablate: dict[str, dict], base: dict[str, dict], paper: dict) -> pd.DataFrame:
    """What Figure 6 draws: rows (task, source "ours" / "paper", sigma, success, std).

    Ours: NODE-IL at sigma 0 (``base``; the report passes it on the ablate stage's episodes, Table
    V's "NODE-IL (same episodes)"), then the ablate stage's noise points; a task without noise points
    has no rows at all (no lone sigma-0 point). The paper's: its Table II
    NODE-IL number at sigma 0 and its Table V noise rows, for the tasks it reports."""
    sigmas = sorted(float(k.split("=")[1]) for k in paper if k.startswith("noise sigma="))
    rows = []
    for task, ab in ablate.items():
        pts = sorted((v["noise_sigma"], v["success_rate_mean"], v["success_rate_std"]) for k, v in ab.items()
                     if k.startswith("noise") and isinstance(v, dict))
        if not pts:
            continue
        if task in base:
            pts = [(0.0, base[task]["success_rate_mean"], base[task]["success_rate_std"])] + pts
        rows += [{"task": task, "source": "ours", "sigma": float(x), "success": float(y), "std": float(e)}
                 for x, y, e in pts]
        pv = [(0.0, paper["NODE-IL"].get(task, {}).get("R_S"))] + [
            (s, paper.get(f"noise sigma={s:g}", {}).get(task, {}).get("R_S")) for s in sigmas]
        rows += [{"task": task, "source": "paper", "sigma": float(x), "success": float(v[0]), "std": float("nan")}
                 for x, v in pv if v]
    return pd.DataFrame(rows, columns=["task", "source", "sigma", "success", "std"])


def fig6_noise(ablate: dict[str, dict], base: dict[str, dict], paper: dict, path: Path,
               labels: dict[str, str] | None = None) -> None:
    """Figure 6: success against observation noise, ours (solid, error bars) beside the paper's
    (dashed, squares) in the same colour per task."""
    labels = labels or {}
    data = fig6_data(ablate, base, paper)
    fig, ax = plt.subplots(figsize=(5, 3.6))
    for i, task in enumerate(dict.fromkeys(data["task"])):
        color, name = f"C{i}", labels.get(task, task)
        ours = data[(data.task == task) & (data.source == "ours")]
        ax.errorbar(ours.sigma, ours.success, yerr=ours["std"], marker="o", capsize=3, color=color,
                    label=f"{name} (ours)")
        theirs = data[(data.task == task) & (data.source == "paper")]
        if len(theirs):
            ax.plot(theirs.sigma, theirs.success, ls="--", marker="s", color=color, alpha=0.7, label=f"{name} (paper)")
    ax.set_xlabel("observation noise σ (standardised state units)")
    ax.set_ylabel("success rate")
    ax.set_ylim(-0.05, 1.05)
    ax.legend(fontsize=7)
    ax.set_title("Figure 6 — success vs noise")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)


#: the sweep's NODE-IL w/o Dynamic-NODE (nodeil.experiments.sweep.WITHOUT_DYNAMICS): its label, and its full-train
#: point (the ablate stage's variant of that name, on the ablate stage's splits and episodes)
WITHOUT_DYNAMICS_LABEL, ABLATE_VARIANT = "NODE-IL w/o Dynamic-NODE", "w/o Dynamic-NODE"
FIG5_COLUMNS = ["task", "method", "source", "n_train", "success", "std", "k", "n", "lo", "hi"]


def _point_row(task: str, method: str, source: str, n_train: int, summary: dict) -> dict:
    """A Figure 5 point from a rollout summary (nodeil.evaluate.run.summarize): mean ± std over splits,
    and the 95 % Wilson interval over all its episodes where the summary says how many (k is exact:
    every split of a point has the same number of episodes)."""
    row = {"task": task, "method": method, "source": source, "n_train": int(n_train),
           "success": summary["success_rate_mean"], "std": summary["success_rate_std"],
           "k": float("nan"), "n": float("nan"), "lo": float("nan"), "hi": float("nan")}
    n = int(summary.get("n_splits", 0)) * int(summary.get("episodes_per_split", 0))
    if n:
        k = int(round(summary["success_rate_mean"] * n))
        row.update(k=k, n=n, **dict(zip(("lo", "hi"), wilson_interval(k, n))))
    return row


def fig5_data(metrics: dict[str, dict], tasks: list[str], method_labels: dict[str, str] | None = None,
              paper: dict | None = None) -> pd.DataFrame:
    """What Figure 5 draws: rows (task, method, source, n_train, success, std, k, n, lo, hi), ``source``
    one of "sweep" (metrics/<task>/sweep.json), "evaluate" (the full train set: all splits and test
    episodes; for NODE-IL w/o Dynamic-NODE the ablate stage's) and "paper" (its Table II number, drawn
    at our full train set; ``paper`` keyed by label). [lo, hi] is the 95 % Wilson interval over the
    point's k of n episodes."""
    method_labels, paper = method_labels or {}, paper or {}
    rows = []
    for task in tasks:
        sweep = metrics.get(task, {}).get("sweep", {})
        full_n = sweep.get("full_train")
        for method, pts in sorted(sweep.get("points", {}).items()):
            rows += [_point_row(task, method, "sweep", int(n), pts[n]) for n in pts]
            if method == WITHOUT_DYNAMICS:
                full = metrics.get(task, {}).get("ablate", {}).get(ABLATE_VARIANT)
            else:
                full = metrics.get(task, {}).get("evaluate", {}).get(method)
            if full and full_n:
                rows.append(_point_row(task, method, "evaluate", int(full_n), full))
            pv = (paper.get(method_labels.get(method, method)) or {}).get(task)
            if pv and full_n:
                # no std, count or interval: the DataFrame fills the missing columns with NaN
                rows.append({"task": task, "method": method, "source": "paper", "n_train": int(full_n),
                             "success": float(pv[0])})
    return pd.DataFrame(rows, columns=FIG5_COLUMNS)


def fig5_data_efficiency(metrics: dict[str, dict], tasks: list[str], labels: dict[str, str], path: Path,
                         method_labels: dict[str, str] | None = None, paper: dict | None = None) -> None:
    """Success rate vs number of training demos, one panel per task: each point's rate over all its
    episodes with its 95 % Wilson interval (``fig5_data``; mean ± std over splits where a point does
    not say its episode count); a star in the method's colour is the paper's Table II number."""
    method_labels = {**(method_labels or {}), WITHOUT_DYNAMICS: WITHOUT_DYNAMICS_LABEL}
    data = fig5_data(metrics, tasks, method_labels, paper)
    # at least 6 in wide: a one-task figure (a reproduction piece) still fits its title
    fig, axes = plt.subplots(1, len(tasks), figsize=(max(3.4 * len(tasks), 6.0), 3.5), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        d = data[data.task == task]
        for i, method in enumerate(dict.fromkeys(d["method"])):
            ours = d[(d.method == method) & (d.source != "paper")].sort_values("n_train", kind="stable")
            known = ours["n"].notna().to_numpy()
            yerr = np.where(known, [ours.success - ours.lo, ours.hi - ours.success], ours["std"].to_numpy())
            # w/o Dynamic-NODE dashed in NODE-IL's hue family; points nudged apart so intervals stay legible
            line = ax.errorbar(ours.n_train + (i - 2) * 0.4, ours.success, yerr=yerr, marker="o", capsize=3,
                               ls="--" if method == WITHOUT_DYNAMICS else "-", label=method_labels.get(method, method))
            theirs = d[(d.method == method) & (d.source == "paper")]
            if len(theirs):  # the paper's Table II number (70 train demos) beside our full train set
                ax.plot(theirs.n_train, theirs.success, marker="*", ms=11, ls="none", color=line[0].get_color(),
                        alpha=0.8)
        ax.set_title(labels.get(task, task))
        ax.set_xlabel("training demos per split")
        ax.set_ylim(-0.05, 1.05)
    axes[0][0].set_ylabel("success rate")
    axes[0][-1].legend(fontsize=7)
    fig.suptitle("Figure 5 — data efficiency\n(rate over all episodes, 95 % Wilson interval; "
                 "★ the paper's Table II, 70 train demos)", fontsize=10)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)


def fig5_table(data: pd.DataFrame, task_labels: dict[str, str], method_labels: dict[str, str]) -> pd.DataFrame:
    """Figure 5 as a table: one row per (method, train demos), one column per task, each cell
    "rate [lo, hi] n=…" (ours) — the paper gives no numbers for its Fig. 5, only Table II's 70-demo point."""
    method_labels = {**method_labels, WITHOUT_DYNAMICS: WITHOUT_DYNAMICS_LABEL}
    ours = data[data.source != "paper"]
    order = list(method_labels)
    rows = []
    for (method, n_train), g in sorted(ours.groupby(["method", "n_train"]),
                                       key=lambda kv: (order.index(kv[0][0]) if kv[0][0] in order else 99, kv[0][1])):
        row = {"Method": method_labels.get(method, method), "train demos": int(n_train)}
        for _, r in g.iterrows():
            row[task_labels.get(r.task, r.task)] = (f"{r.success:.2f} [{r.lo:.2f}, {r.hi:.2f}] n={int(r.n)}"
                                                    if r.n == r.n else f"{r.success:.2f} ± {r['std']:.2f}")
        rows.append(row)
    # a (method, demos) point some task has and another lacks (w/o Dynamic-NODE's full-train point exists
    # only where the ablate stage ran) says so, instead of a blank
    return pd.DataFrame(rows).fillna("not run")


def fig_curves(curves: dict[str, dict], labels: dict[str, str], method_labels: dict[str, str], path: Path) -> None:
    """The baselines' learning curves (stage curves): validation success against budget, one panel
    per (task, method); the dotted line is the profile's budget, a † title a budget-limited one."""
    tasks = [t for t, c in curves.items() if c]
    methods = sorted({m for t in tasks for m in curves[t]["methods"]}, key=lambda m: list(method_labels).index(m)
                     if m in method_labels else 99)
    if not tasks:
        fig, ax = plt.subplots(figsize=(5, 2))
        ax.text(0.5, 0.5, "no learning curve measured (stage curves)", ha="center", va="center")
        ax.axis("off")
    else:
        fig, axes = plt.subplots(len(tasks), len(methods), figsize=(2.8 * len(methods), 2.2 * len(tasks)),
                                 squeeze=False, sharey=True)
        for i, t in enumerate(tasks):
            for j, m in enumerate(methods):
                ax = axes[i][j]
                rec = curves[t]["methods"].get(m)
                if rec is None:
                    ax.axis("off")
                    continue
                pts = rec["points"]
                ax.plot([q["budget"] for q in pts], [q["success_rate"] for q in pts], "o-", color="C0")
                # the training objective beside success: a flat-zero success curve is explained (or not)
                # by it, e.g. GAIL's discriminator loss falling from ln 2 = the discriminator winning
                obj = [q.get("objective", float("nan")) for q in pts]
                if any(np.isfinite(obj)):
                    ax2 = ax.twinx()
                    ax2.plot([q["budget"] for q in pts], obj, "s--", color="grey", ms=3, lw=1)
                    ax2.tick_params(labelsize=6, colors="grey")
                    ax2.set_ylabel(rec.get("objective", "objective"), fontsize=6, color="grey")
                ax.axvline(rec["profile_budget"], color="grey", ls=":", lw=1)
                ax.set_xscale("log")
                ax.minorticks_off()  # label the budgets tried, not log decades (they overlapped)
                ax.set_xticks([q["budget"] for q in pts], [str(q["budget"]) for q in pts])
                ax.set_ylim(-0.05, 1.05)
                ax.set_title(f"{labels.get(t, t)} — {method_labels.get(m, m)}{' †' if rec['budget_limited'] else ''}",
                             fontsize=8)
                ax.tick_params(labelsize=7)
                if i == len(tasks) - 1:
                    ax.set_xlabel(rec["unit"], fontsize=7)
                if j == 0:
                    ax.set_ylabel("validation success", fontsize=7)
        fig.suptitle("Baselines' learning curves: validation success (blue, left) and training objective (grey, "
                     "right); dotted: the profile's budget; †: budget-limited",
                     fontsize=9)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)


def fig_ladder(rows: dict[str, dict[str, tuple[float, float, float]]], labels: dict[str, str], path: Path) -> None:
    """The departure ladder: per task a panel, per rung its validation success with its 95 % interval
    (``rows``: {task: {rung: (rate, lo, hi)}}, the default first), the default's interval shaded."""
    tasks = [t for t in rows if rows[t]]
    fig, axes = plt.subplots(1, max(1, len(tasks)), figsize=(2.6 * max(1, len(tasks)) + 1.6, 3.6), sharey=True,
                             squeeze=False)
    for ax, t in zip(axes[0], tasks):
        rungs = list(rows[t])
        rate, lo, hi = (np.array([rows[t][r][i] for r in rungs]) for i in range(3))
        y = np.arange(len(rungs))[::-1]
        d = rows[t][rungs[0]]
        ax.axvspan(d[1], d[2], color="0.85", zorder=0)
        ax.errorbar(rate, y, xerr=[rate - lo, hi - rate], fmt="o", color="tab:blue", capsize=3)
        ax.set_yticks(y, rungs if ax is axes[0][0] else [""] * len(rungs), fontsize=8)
        ax.set_xlim(-0.05, 1.05)
        ax.set_title(labels.get(t, t), fontsize=9)
        ax.set_xlabel("validation success")
    fig.suptitle("Departure ladder: one departure back to the paper's value (grey: the default's 95 % interval)",
                 fontsize=9)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
