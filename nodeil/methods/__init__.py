"""Method registry: every imitation method the evaluate stage can run, behind one interface.

A method provides ``load_policy(artifacts: dict[str, Path], task, split) -> Policy`` where a
Policy has ``act(x, skill) -> u`` (raw TCP-pose action) and ``state_std(skill)`` (the
standardisation scale the noise ablation uses).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any


def _node_il(artifacts: dict[str, Path], task: Any, split: int) -> Any:
    from nodeil.methods.node_il import NodeILPolicy

    return NodeILPolicy(task, artifacts["control"], split)


_REGISTRY = {"node_il": _node_il}


def method_names() -> list[str]:
    return sorted(_REGISTRY)


def load_policy(method: str, artifacts: dict[str, Path], task: Any, split: int) -> Any:
    if method not in _REGISTRY:
        raise KeyError(f"unknown method {method!r}; allowed: {', '.join(method_names())}")
    return _REGISTRY[method](artifacts, task, split)
