"""Method registry: every imitation method the evaluate stage can run, behind one interface.

A method provides ``load_policy(artifacts: dict[str, Path], task, split) -> Policy`` where a
Policy has ``act(x, skill) -> u`` (raw TCP-pose action) and ``state_std(skill)`` (the
standardisation scale the noise ablation uses). ``artifacts`` maps "control"/"dynamics" to
NODE-IL's checkpoint files and every other method name to its directory
``artifacts/<task>/<method>/``; each loader knows its own file names.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any


def _node_il(artifacts: dict[str, Path], task: Any, split: int) -> Any:
    from nodeil.methods.node_il import NodeILPolicy

    return NodeILPolicy(task, artifacts["control"], split)


def _artifact_dir(artifacts: dict[str, Path], method: str) -> Path:
    if method not in artifacts:
        raise KeyError(f"no artifact directory for method {method!r} (got {sorted(artifacts)}); the evaluate stage "
                       f"passes artifacts/<task>/<method>/ for every method in evaluate.methods")
    return Path(artifacts[method])


def _bc(artifacts: dict[str, Path], task: Any, split: int) -> Any:
    from nodeil.methods.bc import CHECKPOINT, MLPPolicy

    return MLPPolicy(task, _artifact_dir(artifacts, "bc") / CHECKPOINT, split)


def _bco(artifacts: dict[str, Path], task: Any, split: int) -> Any:
    from nodeil.methods.bco import CHECKPOINT, load_bco_policy

    return load_bco_policy(task, _artifact_dir(artifacts, "bco") / CHECKPOINT, split)


def _gail(artifacts: dict[str, Path], task: Any, split: int) -> Any:
    from nodeil.methods.gail import CHECKPOINT, GAILPolicy

    return GAILPolicy(task, _artifact_dir(artifacts, "gail") / CHECKPOINT, split)


def _gp_il(artifacts: dict[str, Path], task: Any, split: int) -> Any:
    from nodeil.methods.gp_il import load_gp_il_policy

    return load_gp_il_policy(task, _artifact_dir(artifacts, "gp_il"), split)


_REGISTRY = {"node_il": _node_il, "bc": _bc, "bco": _bco, "gail": _gail, "gp_il": _gp_il}


def method_names() -> list[str]:
    return sorted(_REGISTRY)


def load_policy(method: str, artifacts: dict[str, Path], task: Any, split: int) -> Any:
    if method not in _REGISTRY:
        raise KeyError(f"unknown method {method!r}; allowed: {', '.join(method_names())}")
    return _REGISTRY[method](artifacts, task, split)
