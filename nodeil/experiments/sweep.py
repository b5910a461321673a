"""Data efficiency (paper Fig. 5): success rate against the number of training demonstrations.

Each point retrains a method on a nested subset of every swept split's train demos — the first n
of a seeded permutation of that split's train list, so the 10-demo set is inside the 20-demo set —
and evaluates it on the split's *unchanged* test episodes. Validation demos stay as they are.

Beside the registered methods the sweep can run ``WITHOUT_DYNAMICS``: the studied method's (NODE-IL's,
``nodeil.methods.studied``) Control-NODE fit on the demonstrated actions alone (its record's
``without_dynamics``: the ablate stage's "w/o Dynamic-NODE", Table V), at the same points,
on the same subsets and test episodes, so the Dynamic-NODE's contribution is measured where the paper
claims it matters most: few demos.
"""

from __future__ import annotations

import numpy as np

#: the sweep's name for NODE-IL w/o Dynamic-NODE (a variant of the studied method, not a registered
#: method; the key of its points in metrics/<task>/sweep.json)
WITHOUT_DYNAMICS = "node_il_wo_dynamics"


def subsample_train(splits: list[dict], n_train: int, n_splits: int, seed: int) -> list[dict]:
    """The first ``n_splits`` splits with train lists cut to ``n_train`` demos (nested across n)."""
    out = []
    for s in splits[:n_splits]:
        order = np.random.default_rng([seed, s["split"]]).permutation(len(s["train"]))
        keep = sorted(s["train"][i] for i in order[: min(n_train, len(s["train"]))])
        out.append({**s, "train": keep})
    return out


def points(train_demos: list[int], full_train: int) -> list[int]:
    """The swept sizes below the full train set (the full set is the evaluate stage's own point)."""
    return sorted({n for n in train_demos if n < full_train})


def train_and_evaluate(method: str, task_name: str, demos: list, bounds: list, splits: list[dict], p, seed: int,
                       out, test_seeds: dict[int, list[int]], opts, eval_seed: int) -> dict[int, list]:
    """One sweep point of one method, as one job: retrain on ``splits``, then evaluate every split in
    this process (EpisodeRecords per split). The sweep runs these jobs side by side, one per worker."""
    from nodeil.evaluate.run import evaluate_splits
    from nodeil.methods import fit_method
    from nodeil.tasks import get_task

    artifacts = fit_method(method, get_task(task_name), demos, bounds, splits, p, seed, out).artifacts
    return evaluate_splits(task_name, method, artifacts, test_seeds, opts, workers=1, seed=eval_seed)


def train_and_evaluate_without_dynamics(task_name: str, demos: list, bounds: list, splits: list[dict], p, seed: int,
                                        out, test_seeds: dict[int, list[int]], opts, eval_seed: int) -> dict[int, list]:
    """``train_and_evaluate`` for the studied method w/o its dynamics model (NODE-IL w/o Dynamic-NODE:
    the Control-NODE alone, no dynamics fit), the same sections and seed as its own point, rolled out as it."""
    from nodeil.evaluate.run import evaluate_splits
    from nodeil.methods import method_inputs, studied
    from nodeil.tasks import get_task

    method = studied()
    if method.without_dynamics is None:
        raise ValueError(f"sweep.without_dynamics: the studied method {method.name!r} has no such variant")
    out.mkdir(parents=True, exist_ok=True)
    task, view = method_inputs(p, get_task(task_name), method.without_dynamics_reads)
    artifacts = method.without_dynamics(task, demos, bounds, splits, view, seed, out / "control_wo_dynamics.pt")
    return evaluate_splits(task_name, method.name, artifacts, test_seeds, opts, workers=1, seed=eval_seed)
