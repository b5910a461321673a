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
