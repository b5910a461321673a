"""The SB3 RL expert path really trains, saves, reloads, acts, and is refused when too weak."""

import dataclasses

import pytest

from nodeil.config import load_params
from nodeil.experts.collect import ExpertTooWeakError, collect
from nodeil.experts.measure import prepare_expert


def test_rl_expert_trains_saves_and_feeds_the_demos_stage(tmp_path, peg):
    p = load_params("profiles/smoke.yaml")
    p = dataclasses.replace(p, expert=dataclasses.replace(p.expert, source="rl", check_episodes=2))
    summary, curve = prepare_expert(peg, p, tmp_path)
    assert (tmp_path / "rl_model.zip").exists()
    assert summary["source"] == "rl" and 0.0 <= summary["success_rate"] <= 1.0
    assert len(curve["returns"]) >= 5 and len(curve["steps"]) == len(curve["returns"])  # a learning curve
    # a 200-step SAC cannot insert a peg: the demos stage must refuse it loudly, naming the fix
    with pytest.raises(ExpertTooWeakError, match=r"succeeded in 0/\d+ episodes .* expert.min_success_rate"):
        collect(peg, "rl", n_demos=2, max_attempts=3, max_episode_steps=20, seed_base=0,
                rl_model_path=tmp_path / "rl_model.zip", min_success_rate=0.5)
