"""Rollout videos (MP4, SAPIEN's CPU renderer): ``film_rollout`` films one episode of a policy on a
fresh render env; the evaluate stage's video (``render_video_job``) and the videos stage's (``film_job``)
both go through it. The videos stage films every method, a success and a failure each, and lays
them out on the task's contact sheet.

The evaluate stage films one NODE-IL episode; a reader comparing methods wants to see how each
one fails, and that its successes are real. ``pick_episodes`` chooses, per method, the first
success and the first failure among the evaluate stage's test episodes (split 0 first, then the
others), ``film_job`` re-runs each chosen episode on a fresh env with that split's policy and
writes the MP4, and ``contact_sheet`` lays a few frames of every video out on one image.

A video is a re-run, not a recording of the evaluate stage's episode: evaluate runs a split's
episodes one after the other on one env, and an env carries simulator state from one episode
into the next, so the same seed on a fresh env can end differently. Each video is therefore
named and labelled by what it shows (``filmed_success``), beside what the evaluate stage recorded
(``evaluate_success``), and the metrics count where the two differ.

Every frame holds two views side by side: the task's overview camera and a close-up of the target
(``nodeil.experiments.closeup``), where the peg is large enough to tell an insertion from a near miss; the
contact sheet shows each video as two rows, the overview above its close-up.

SAPIEN's CPU renderer takes about 0.1 s a frame at any resolution (per camera), far more than an
env step, so the rollout is filmed every ``stride`` steps (``RenderEvery``),
plus its last state.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from nodeil.evaluate.rollout import EpisodeRecord, RolloutOptions, rollout
from nodeil.pipeline.io import atomic_path
from nodeil.tasks.base import POLICY_CONTROL_MODE

#: the placeholder frame RenderEvery returns on steps it does not film (dropped from the video)
_SKIPPED = np.zeros((0, 0, 3), np.uint8)
#: control steps per second of the envs (20 Hz): a video plays in real time at 20 / stride frames a second
CONTROL_HZ = 20.0


class RenderEvery(gym.Wrapper):
    """An env whose ``render()`` renders only every ``stride``-th call (the first included) and
    returns an empty placeholder otherwise; ``keep`` drops the placeholders from a frame list."""

    def __init__(self, env, stride: int):
        super().__init__(env)
        self.stride, self.calls = int(stride), 0

    def render(self):
        self.calls += 1
        if (self.calls - 1) % self.stride:
            return _SKIPPED
        return self.env.render()

    @staticmethod
    def keep(frames: list) -> list[np.ndarray]:
        return [np.asarray(f, np.uint8) for f in frames if np.asarray(f).size]


def film_rollout(task: Any, policy: Any, seed: int, opts: RolloutOptions, path: Path | Callable[[EpisodeRecord], Path],
                 stride: int = 1, last_state: bool = False) -> tuple[EpisodeRecord, list[np.ndarray], Path]:
    """Roll ``policy`` out from ``seed`` on a fresh render env, filmed every ``stride`` env steps
    (and its final state too with ``last_state``), and write the MP4 atomically, in real time, to
    ``path`` (or to ``path(record)``: a video named by how its episode ended). The episode's
    record, the frames ((H, W, 3) uint8) and the MP4's path back."""
    import imageio.v2 as imageio

    env = task.make_env(POLICY_CONTROL_MODE, opts.max_steps + 10, render=True)
    if stride > 1:
        env = RenderEvery(env, stride)
    try:
        frames: list = []
        rec = rollout(task, env, policy, seed, opts, frames=frames)
        if last_state:  # whatever the stride
            last: Any = env.unwrapped.render()
            frames.append(last.cpu().numpy() if hasattr(last, "cpu") else np.asarray(last))
    finally:
        env.close()
    frames = [f[0] if f.ndim == 4 else f for f in RenderEvery.keep(frames)]
    target = path(rec) if callable(path) else path
    with atomic_path(target) as tmp:
        imageio.mimwrite(tmp, frames, fps=max(1.0, CONTROL_HZ / stride), format="FFMPEG")
    return rec, frames, target


def render_video_job(task_name: str, method: str, artifacts: dict[str, str], seeds: list[int], opts: RolloutOptions,
                     out_dir: str) -> list[str]:
    """The evaluate stage's videos as a JobPool job (names and strings in, paths as strings out),
    so they render on a worker beside the evaluation instead of after it on one core: split 0's
    policy from each of ``seeds``, every step filmed."""
    from nodeil.methods import load_policy
    from nodeil.tasks import get_task

    task = get_task(task_name)
    policy = load_policy(method, {k: Path(v) for k, v in artifacts.items()}, task, 0)
    paths = []
    for seed in seeds:
        path = Path(out_dir) / f"rollout_split0_seed{seed}.mp4"
        rec, _, _ = film_rollout(task, policy, seed, opts, path)
        print(f"[video] seed {seed}: success={rec.success} -> {path}")
        paths.append(str(path))
    return paths



def pick_episodes(episodes, methods: list[str]) -> list[dict[str, Any]]:
    """Per method (in ``methods`` order): its first success and its first failure in the evaluate
    stage's episode table (rows in evaluate's order; split 0 first, then the others)."""
    picks = []
    for method in methods:
        rows = episodes[episodes["method"] == method]
        rows = rows.sort_values("split", kind="stable")
        succeeded = rows["success"] >= 0.5
        for outcome, hit in (("success", rows[succeeded]), ("failure", rows[~succeeded])):
            if len(hit):
                r = hit.iloc[0]
                picks.append({"method": method, "outcome": outcome, "split": int(r["split"]), "seed": int(r["seed"]),
                              "evaluate_success": float(r["success"]), "evaluate_length": int(r["length"])})
    return picks


def stride_for(max_steps: int, max_frames: int) -> int:
    """Film every this-many env steps so that ``max_steps`` steps give at most ``max_frames`` frames
    (the last state is added on top)."""
    return max(1, -(-int(max_steps) // max(1, int(max_frames) - 1)))


#: the views of a filmed frame, left to right (the contact sheet's rows per video, top to bottom)
VIEWS = ("overview", "close-up")


def film_job(task_name: str, method: str, artifacts: dict[str, str], pick: dict[str, Any], opts, stride: int,
             sheet_frames: int, out_dir: str) -> dict[str, Any]:
    """One video as a JobPool job: re-run ``pick``'s episode on a fresh render env with the close-up
    camera, write the MP4 (named by what it shows; both views side by side), and return its record
    with ``sheet_frames`` frames for the sheet (``sheet``: per view, its frames)."""
    from nodeil.experiments.closeup import CloseupTask, views
    from nodeil.methods import load_policy
    from nodeil.tasks import get_task

    task = get_task(task_name)
    policy = load_policy(method, {k: Path(v) for k, v in artifacts.items()}, task, pick["split"])

    def named(rec) -> Path:  # by what it shows: the seed on a fresh env need not end as evaluate's episode did
        return Path(out_dir) / (f"{method}_{'success' if rec.success else 'failure'}_split{pick['split']}"
                                f"_seed{pick['seed']}.mp4")

    rec, frames, path = film_rollout(CloseupTask(task), policy, pick["seed"], opts, named, stride, last_state=True)
    idx = np.unique(np.linspace(0, len(frames) - 1, sheet_frames).round().astype(int))
    shots = [views(frames[i], len(VIEWS)) for i in idx]
    return {**pick, "video": path.name, "filmed_success": float(rec.success), "filmed_length": int(rec.length),
            "filmed_failure": rec.failure, "frames": len(frames),
            "sheet": [[shot[v][::4, ::4] for shot in shots] for v in range(len(VIEWS))]}


def contact_sheet(records: list[dict[str, Any]], title: str, path: Path, method_labels: dict[str, str]) -> None:
    """One row per video and view (``sheet``: per view, its frames; the overview above the
    close-up), its label on the left (method, what it shows, split, seed, steps; then the view's
    name), the sheet frames left to right, first to last."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt


    cols = max((len(row) for r in records for row in r["sheet"]), default=1)
    rows = max(1, sum(len(r["sheet"]) for r in records))
    # column 0 holds each row's label; the frames follow
    fig, axes = plt.subplots(rows, cols + 1, figsize=(1.6 * cols + 2.0, 1.6 * rows), squeeze=False,
                             gridspec_kw={"width_ratios": [1.25] + [1.0] * cols})
    for ax in axes.flat:
        ax.axis("off")
    i = 0
    for r in records:
        shown = "success" if r["filmed_success"] else f"failure:\n{r['filmed_failure']}"
        label = (f"{method_labels.get(r['method'], r['method'])}\n{shown}\nsplit {r['split']}, seed {r['seed']}\n"
                 f"{r['filmed_length']} steps")
        for v, row in enumerate(r["sheet"]):
            for j, frame in enumerate(row):
                axes[i][j + 1].imshow(frame)
            axes[i][0].text(1.0, 0.5, label if v == 0 else VIEWS[v],
                            transform=axes[i][0].transAxes, ha="right", va="center", fontsize=7)
            i += 1
    if not records:
        axes[0][0].text(0.5, 0.5, "no test episode to film", ha="center", va="center")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=90)
    plt.close(fig)


def summary(records: list[dict[str, Any]]) -> dict[str, Any]:
    """The stage's metrics: per method and outcome, what was filmed; and how many videos ended
    otherwise than the evaluate stage's episode of the same seed."""
    out: dict[str, Any] = {"videos": len(records),
                           "differs_from_evaluate": sum(r["filmed_success"] != r["evaluate_success"] for r in records)}
    for r in records:
        out.setdefault(r["method"], {})[r["outcome"]] = {k: r[k] for k in (
            "split", "seed", "video", "evaluate_success", "evaluate_length", "filmed_success", "filmed_length",
            "filmed_failure", "frames")}
    return out
