"""Figure 4 (translation / rotation errors) and Figure 6 (success vs observation noise) as PNGs."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from nodeil.io import atomic_path  # noqa: E402


def fig4_errors(episodes: dict[str, pd.DataFrame], path: Path) -> None:
    """Per-episode translation and rotation errors of every method, box plots per task."""
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
    for ax, col, label in ((axes[0], "translation_error_m", "translation error (m)"),
                           (axes[1], "rotation_error_deg", "rotation error (deg)")):
        data, names = [], []
        for task, df in episodes.items():
            for m, g in df.groupby("method"):
                data.append(g[col].values)
                names.append(f"{task}\n{m}")
        ax.boxplot(data, tick_labels=names)
        ax.set_ylabel(label)
        ax.set_yscale("log")
    fig.suptitle("Figure 4 — errors at episode end (all splits' test episodes)")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)


def fig6_noise(ablate: dict[str, dict], base: dict[str, dict], paper: dict, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(5, 3.6))
    for task, ab in ablate.items():
        pts = sorted((v["noise_sigma"], v["success_rate_mean"], v["success_rate_std"]) for k, v in ab.items()
                     if k.startswith("noise") and isinstance(v, dict))
        if task in base:
            pts = [(0.0, base[task]["success_rate_mean"], base[task]["success_rate_std"])] + pts
        if pts:
            xs, ys, es = zip(*pts)
            ax.errorbar(xs, ys, yerr=es, marker="o", capsize=3, label=f"{task} (ours)")
        pv = [(0.0, paper["NODE-IL"].get(task, {}).get("R_S"))] + [
            (s, paper.get(f"noise sigma={s}", {}).get(task, {}).get("R_S")) for s in (0.1, 0.2)]
        pv = [(s, v[0]) for s, v in pv if v]
        if pv:
            ax.plot(*zip(*pv), "k--", marker="s", alpha=0.6, label=f"{task} (paper)")
    ax.set_xlabel("observation noise σ (standardised state units)")
    ax.set_ylabel("success rate")
    ax.set_ylim(-0.05, 1.05)
    ax.legend(fontsize=7)
    ax.set_title("Figure 6 — success vs noise")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)


def fig5_data_efficiency(metrics: dict[str, dict], tasks: list[str], labels: dict[str, str], path: Path) -> None:
    """Success rate vs number of training demos, one panel per task, mean ± std over splits.

    Sweep points come from metrics/<task>/sweep.json; the rightmost point of each method is the
    evaluate stage's result on the full train set (all its splits and test episodes)."""
    fig, axes = plt.subplots(1, len(tasks), figsize=(3.4 * len(tasks), 3.2), squeeze=False)
    for ax, task in zip(axes[0], tasks):
        sweep = metrics.get(task, {}).get("sweep", {})
        full_n = sweep.get("full_train")
        for method, pts in sorted(sweep.get("points", {}).items()):
            xs = [int(n) for n in pts]
            ys = [pts[n]["success_rate_mean"] for n in pts]
            es = [pts[n]["success_rate_std"] for n in pts]
            ev = metrics.get(task, {}).get("evaluate", {}).get(method)
            if ev and full_n:
                xs, ys, es = xs + [full_n], ys + [ev["success_rate_mean"]], es + [ev["success_rate_std"]]
            order = sorted(range(len(xs)), key=xs.__getitem__)
            ax.errorbar([xs[i] for i in order], [ys[i] for i in order], yerr=[es[i] for i in order], marker="o",
                        capsize=3, label=method)
        ax.set_title(labels.get(task, task))
        ax.set_xlabel("training demos per split")
        ax.set_ylim(-0.05, 1.05)
    axes[0][0].set_ylabel("success rate")
    axes[0][-1].legend(fontsize=7)
    fig.suptitle("Figure 5 — data efficiency (mean ± std over splits)")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
