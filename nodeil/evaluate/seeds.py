"""Which initial states each kind of rollout starts from: one home for every seed range.

A reviewer's first question of a closed-loop number is "on which episodes?". Four kinds of
episode exist, and only one of them may ever inform a choice:

============  ==============================================  =============================  ===========
kind          seeds                                            read by                        choices?
============  ==============================================  =============================  ===========
test          each split's test demos (the demos stage's      evaluate, ablate, sweep,       never
              ``1000 + 100000 * base.seed + attempt``)        skill_eval, videos, report
validation    each split's validation demos, plus fresh       validate                       yes: every
              seeds from ``VALIDATE_SEED_BASE`` the expert                                   departure
              solves (in no split, no demo)
curves        fresh seeds from ``CURVE_SEED_BASE`` the        curves                         baselines'
              expert solves                                                                   budgets
fresh test    fresh seeds from ``FRESH_SEED_BASE`` the        fresh, report                  never
              expert solves, in no other range
============  ==============================================  =============================  ===========

(BCO explores from its own range, ``nodeil.methods.bco.FRESH_SEED_BASE``.) Every fresh range is
kept where the task's state-feedback expert succeeds, as the demos are: the test demos are
expert-solved seeds too, so all kinds come from one distribution.
"""

from __future__ import annotations

from typing import Any

#: the curves stage's validation seeds (the baselines' budgets are chosen on them)
CURVE_SEED_BASE = 60_000_000
#: the validate stage's fresh seeds (NODE-IL's departures are chosen on them and the validation demos)
VALIDATE_SEED_BASE = 70_000_000
#: the fresh stage's held-out seeds: reported beside Table II, never used for a choice
FRESH_SEED_BASE = 80_000_000
#: seeds per ``base.seed`` within a range: far more than any stage searches
RANGE_WIDTH = 10_000
#: the distance between two ranges' starts
RANGES_APART = 10_000_000


def candidate_seeds(range_base: int, base_seed: int, n: int) -> list[int]:
    """The first ``n`` seeds of the range that starts at ``range_base``, for ``base.seed``."""
    if n > RANGE_WIDTH:
        raise ValueError(f"{n} seeds exceed a range's {RANGE_WIDTH} per base.seed")
    if not 0 <= base_seed < RANGES_APART // RANGE_WIDTH:  # past it, one range's seeds run into the next's
        raise ValueError(f"base.seed={base_seed}: fresh seed ranges hold base.seed in [0, "
                         f"{RANGES_APART // RANGE_WIDTH})")
    return [range_base + RANGE_WIDTH * base_seed + i for i in range(n)]


def expert_solved(task_name: str, seeds: list[int], max_episode_steps: int, tail_steps: int) -> list[bool]:
    """One job: whether the task's feedback expert succeeds from each of ``seeds``, on an env of its
    own (a reused env carries simulator state between episodes: the answer would then depend on
    which worker ran the job before)."""
    from nodeil.experts.feedback import make_feedback_env, run_feedback_episode
    from nodeil.tasks import get_task

    task = get_task(task_name)
    env = make_feedback_env(task, max_episode_steps + tail_steps + 1)
    try:
        return [bool(run_feedback_episode(task, env, s, max_episode_steps, 0.0, tail_steps).success) for s in seeds]
    finally:
        env.close()


def solved_seeds(pool: Any, task_name: str, range_base: int, p: Any, n: int, label: str,
                 exclude: frozenset[int] | set[int] = frozenset()) -> list[int]:
    """The first ``n`` seeds of a range that the expert solves, in order (each batch of candidates
    checked as one job per worker of ``pool``, a nodeil.pipeline.pool.JobPool). ``exclude``: seeds that must
    not appear (the demos'); one that does fails loudly, naming the range."""
    tried = 0
    found: list[int] = []
    while len(found) < n:
        if tried >= 4 * n + 8:
            raise SystemExit(f"[{label}:{task_name}] the feedback expert solved {len(found)} of {tried} fresh seeds "
                             f"(needed {n}): check the expert (the demos stage's expert_success_rate)")
        batch = candidate_seeds(range_base, p.base.seed, tried + 2 * (n - len(found)))[tried:]
        clash = exclude.intersection(batch)
        if clash:
            raise SystemExit(f"[{label}:{task_name}] fresh seeds {sorted(clash)[:3]} are demo seeds: move the range "
                             f"{range_base} in nodeil/evaluate/seeds.py")
        workers = max(1, pool.workers)
        parts = [part for part in (batch[i::workers] for i in range(workers)) if part]
        jobs = [pool.submit(expert_solved, task_name, part, p.demos.max_episode_steps, p.demos.tail_steps)
                for part in parts]
        verdict = {s: ok for part, job in zip(parts, jobs) for s, ok in zip(part, job.result())}
        found += [s for s in batch if verdict[s]]
        tried += len(batch)
    return found[:n]
