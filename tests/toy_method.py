"""A sixth method for the registry test (tests/test_pipeline.py copies it to nodeil/methods/nearest.py
in a scratch copy of the repo): nearest-neighbour action replay.

For a state in skill k, act as the train demos did at their nearest state of skill k (Euclidean
distance in the split's standardised state space), the TCP target taken relative to the current
TCP as NODE-IL and BC take it. It needs no training beyond storing the pairs, so it tests the
plumbing (registration, params section, baseline matrix, evaluate, sweep, report) in seconds; its
module and its params section are all it adds.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from nodeil.config import option
from nodeil.data.demos import Demo
from nodeil.methods.base import FitResult, Method, method_dir
from nodeil.methods.bc import from_target, step_skills, to_target
from nodeil.pipeline.io import atomic_path
from nodeil.tasks.base import Task
from nodeil.train.loop import History

FILE = "nearest.npz"


@dataclass(frozen=True)
class NearestConfig:
    neighbours: int = option(1, "train pairs whose targets are averaged (the nearest ones)", lo=1)


def _pairs(task: Task, demos: list[Demo], bounds, indices: list[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    xs, ys, ks = [], [], []
    for i in indices:
        d = demos[i]
        x = d.states[:-1]
        xs.append(x)
        ys.append(to_target(task, x, d.actions, True))
        ks.append(step_skills(bounds[i], len(d.actions)))
    return np.concatenate(xs), np.concatenate(ys), np.concatenate(ks)


def _fit(task: Task, demos: list[Demo], bounds, splits, p: Any, seed: int, out: Path) -> FitResult:
    t0 = time.time()
    arrays: dict[str, np.ndarray] = {"splits": np.array([s["split"] for s in splits]),
                                     "neighbours": np.array(p.nearest.neighbours)}
    errors = []
    for s in splits:
        x, y, k = _pairs(task, demos, bounds, s["train"])
        std = np.maximum(x.std(axis=0), 1e-6)
        arrays.update({f"x{s['split']}": x / std, f"y{s['split']}": y, f"k{s['split']}": k, f"std{s['split']}": std})
        # leave-one-out error of the replayed target on the split's own train pairs (the loss curve's one point)
        z = x / std
        dist = ((z[:, None] - z[None]) ** 2).sum(-1) + np.where(k[:, None] == k[None], 0.0, np.inf)
        np.fill_diagonal(dist, np.inf)
        errors.append(float(((y[dist.argmin(axis=1)] - y) ** 2).mean()))
    with atomic_path(out / FILE) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)
    loss = float(np.mean(errors))
    hist = History(iteration=[0], train_loss=[loss], val_loss=[loss], lr=[0.0])
    return FitResult({"nearest": out}, {"loo_target_mse": loss, "train_seconds": time.time() - t0}, hist)


class NearestPolicy:
    def __init__(self, task: Task, path: Path, split: int):
        with np.load(path) as f:
            if split not in f["splits"]:
                raise ValueError(f"{path} holds splits {f['splits'].tolist()}, not split {split}")
            self.x, self.y, self.k, self.std = (f[f"{n}{split}"] for n in ("x", "y", "k", "std"))
            self.neighbours = int(f["neighbours"])
        self.task = task

    def act(self, x: np.ndarray, skill: int) -> np.ndarray:
        rows = np.flatnonzero(self.k == skill)
        if not len(rows):  # a skill the split's demos never reached: the nearest pair of any skill
            rows = np.arange(len(self.k))
        dist = (((x / self.std) - self.x[rows]) ** 2).sum(axis=1)
        nearest = rows[np.argsort(dist, kind="stable")[: self.neighbours]]
        u = from_target(self.task, x[None], self.y[nearest].mean(axis=0)[None], True)[0]
        u[3:7] /= max(float(np.linalg.norm(u[3:7])), 1e-9)
        return u

    def plan(self, x: np.ndarray, skill: int) -> np.ndarray:
        return self.act(x, skill)[None]

    def state_std(self, skill: int) -> np.ndarray:
        return self.std.copy()


def _load(artifacts: dict[str, Path], task: Task, split: int) -> NearestPolicy:
    return NearestPolicy(task, method_dir(artifacts, "nearest") / FILE, split)


METHOD = Method("nearest", "1-NN", _fit, _load, config=NearestConfig)
