"""The SB3 RL expert path really trains, saves, reloads, acts, and is refused when too weak."""

import dataclasses

import numpy as np
import pytest

from nodeil.experts.collect import ExpertTooWeakError, collect
from nodeil.experts.measure import prepare_expert
from nodeil.pipeline.profile import load_profile


def test_rl_expert_trains_saves_and_feeds_the_demos_stage(tmp_path, peg):
    p = load_profile("smoke")
    p = dataclasses.replace(p, expert=dataclasses.replace(p.expert, source="rl", check_episodes=2))
    summary, curve = prepare_expert(peg, p, tmp_path)
    assert (tmp_path / "rl_policy.pt").exists()
    assert summary["source"] == "rl" and 0.0 <= summary["success_rate"] <= 1.0
    assert len(curve["returns"]) >= 5 and len(curve["steps"]) == len(curve["returns"])  # a learning curve
    # a 200-step SAC cannot insert a peg: the demos stage must refuse it loudly, naming the fix
    with pytest.raises(ExpertTooWeakError, match=r"succeeded in 0/\d+ episodes .* expert.min_success_rate"):
        collect(peg, "rl", n_demos=2, max_attempts=3, max_episode_steps=20, seed_base=0,
                rl_model_path=tmp_path / "rl_policy.pt", min_success_rate=0.5)


def _same_episodes(a, b) -> bool:
    return [e.seed for e in a] == [e.seed for e in b] and all(
        np.array_equal(x.states, y.states) and np.array_equal(x.actions, y.actions) for x, y in zip(a, b))


def test_a_feedback_demo_depends_on_its_seed_alone():
    # regression: a worker's reused env carried simulator state into the next episode, so a demo
    # changed with which episodes its worker had run before it (and so with the pool's scheduling)
    from nodeil.experts.collect import feedback_episodes

    after_two = feedback_episodes("kits_assembling", [1007, 1008, 1002], 600, 0.0025, 8)
    alone = feedback_episodes("kits_assembling", [1002], 600, 0.0025, 8)
    assert _same_episodes(after_two[2:], alone)


@pytest.mark.pipeline  # a pool of worker processes
def test_feedback_demos_are_identical_at_any_worker_count_and_chunk():
    from nodeil.experts.collect import _collect_feedback
    from nodeil.tasks import get_task

    task = get_task("hanging")
    kw = dict(n_demos=5, max_attempts=8, max_episode_steps=400, seed_base=2000, min_success_rate=0.0,
              action_noise=0.0025, tail_steps=0)
    one, stats_one = _collect_feedback(task, **kw, workers=1, chunk=5)
    two, stats_two = _collect_feedback(task, **kw, workers=2, chunk=2)
    assert len(one) == 5 and stats_one["attempts"] == stats_two["attempts"]
    assert _same_episodes(one, two)


def test_rotation_noise_perturbs_the_executed_orientation_and_records_the_experts_action(monkeypatch):
    # DART for orientation: the env executes a turned target, the demo records the expert's own
    # action for the state it saw; with the noise at 0 the episode is the one collected without it
    from nodeil.experts import feedback
    from nodeil.tasks import get_task
    from nodeil.tasks.geometry import quat_angle_deg

    task = get_task("peg_insertion")
    executed = []
    env_action = task.env_action

    def spy(env, u):
        executed.append(np.array(u))
        return env_action(env, u)

    env = feedback.make_feedback_env(task, 40)
    try:
        plain = feedback.run_feedback_episode(task, env, 1003, 30, 0.0025, 0)
        zero = feedback.run_feedback_episode(task, env, 1003, 30, 0.0025, 0, rotation_noise=0.0)
        monkeypatch.setattr(task, "env_action", spy)
        turned = feedback.run_feedback_episode(task, env, 1003, 30, 0.0025, 0, rotation_noise=3.0)
    finally:
        env.close()
    assert _same_episodes([plain], [zero])
    assert not np.array_equal(plain.states, turned.states)
    for x, u in zip(turned.states[:-1], turned.actions):  # the labels: the expert's action on the visited state
        np.testing.assert_array_equal(u, feedback.expert_action(task, x))
    angles = quat_angle_deg(np.stack(executed)[:, 3:7], turned.actions[:, 3:7])
    assert 0.5 < float(np.median(angles)) < 10.0  # a few degrees: std 3 per axis


@pytest.mark.parametrize("algo", ["sac", "ppo"])
def test_the_rl_policy_round_trips_as_plain_data(tmp_path, algo):
    """save_rl_policy / load_rl_model: the rebuilt policy acts exactly as the trained model does."""
    import gymnasium as gym
    from stable_baselines3 import PPO, SAC

    from nodeil.experts.rl import load_rl_model, save_rl_policy

    env = gym.make("Pendulum-v1")
    model = (SAC if algo == "sac" else PPO)("MlpPolicy", env, seed=0, device="cpu")
    save_rl_policy(model, algo, tmp_path / "rl_policy.pt")
    policy = load_rl_model(tmp_path / "rl_policy.pt")
    obs = np.random.default_rng(0).uniform(-1, 1, (16, 3)).astype(np.float32)
    assert np.array_equal(policy.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


def _crafted_sb3_zip(path, marker) -> None:
    """An SB3-format zip whose ``data`` entry holds a cloudpickled object that runs ``touch marker``
    when SB3 deserialises it (what SB3's own loader does before it can tell it is not a model)."""
    import base64
    import json
    import os
    import zipfile

    import cloudpickle

    class RunsCode:
        def __reduce__(self):
            return os.system, (f"touch {marker}",)

    blob = base64.b64encode(cloudpickle.dumps(RunsCode())).decode()
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("data", json.dumps({"policy_class": {":type:": "<class 'x'>", ":serialized:": blob}}))
        z.writestr("_stable_baselines3_version", "2.9.2")


def test_a_crafted_sb3_zip_is_refused_without_running_its_code(tmp_path):
    from stable_baselines3 import SAC

    from nodeil.experts.rl import load_rl_model

    # the payload is live: SB3's loader runs it (this is why the expert stage no longer writes SB3 zips)
    live = tmp_path / "sb3_ran_it"
    _crafted_sb3_zip(tmp_path / "live.zip", live)
    with pytest.raises(Exception):  # noqa: B017  (SB3 fails after the payload ran)
        SAC.load(str(tmp_path / "live.zip"), device="cpu")
    assert live.exists()
    marker = tmp_path / "we_ran_it"
    _crafted_sb3_zip(tmp_path / "rl_policy.pt", marker)
    with pytest.raises(ValueError, match="is not one the expert stage wrote"):
        load_rl_model(tmp_path / "rl_policy.pt")
    assert not marker.exists()
