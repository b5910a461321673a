"""Demo files: save/load round trip, and clear errors for every kind of bad demo file."""

import json

import h5py
import numpy as np
import pytest
import torch

from nodeil.data.demos import DemoFileError, load_demos, save_demos
from nodeil.data.features import EnsembleFeatures, MemberStats, action_offset
from nodeil.pipeline.io import atomic_path
from nodeil.tasks.base import Episode


def _episodes(peg, n=3, T=6):
    rng = np.random.default_rng(0)
    return [Episode(seed=100 + i, states=rng.normal(size=(T + 1, peg.state_dim)), actions=rng.normal(size=(T, 8)),
                    success=True, metrics={"success": 1.0}) for i in range(n)]


def test_round_trip(tmp_path, peg):
    eps = _episodes(peg)
    save_demos(tmp_path / "d", peg, eps, peg.env_id, 100, "planner")
    demos = load_demos(tmp_path / "d", peg)
    assert [d.seed for d in demos] == [100, 101, 102]
    for d, e in zip(demos, eps):
        np.testing.assert_allclose(d.states, e.states, rtol=1e-6, atol=1e-6)  # stored as float32
        np.testing.assert_allclose(d.actions, e.actions, rtol=1e-6, atol=1e-6)
    meta = json.loads((tmp_path / "d" / "trajectory.json").read_text())
    assert meta["env_info"]["env_kwargs"]["control_mode"] == "pd_ee_pose"
    assert meta["episodes"][1]["reset_kwargs"] == {"seed": 101}


def test_missing_demo_file_names_it(tmp_path, peg):
    with pytest.raises(DemoFileError, match="trajectory.json is missing"):
        load_demos(tmp_path / "nowhere", peg)
    save_demos(tmp_path / "d", peg, _episodes(peg), peg.env_id, 100, "planner")
    (tmp_path / "d" / "trajectory.h5").unlink()
    with pytest.raises(DemoFileError, match="trajectory.h5 is missing"):
        load_demos(tmp_path / "d", peg)


def test_truncated_or_corrupt_h5_names_the_file(tmp_path, peg):
    save_demos(tmp_path / "d", peg, _episodes(peg), peg.env_id, 100, "planner")
    h5 = tmp_path / "d" / "trajectory.h5"
    h5.write_bytes(h5.read_bytes()[:300])
    with pytest.raises(DemoFileError, match=r"trajectory.h5 is unreadable \(truncated or corrupt"):
        load_demos(tmp_path / "d", peg)


def test_other_control_mode_or_layout_is_refused(tmp_path, peg):
    save_demos(tmp_path / "d", peg, _episodes(peg), peg.env_id, 100, "planner")
    jp = tmp_path / "d" / "trajectory.json"
    meta = json.loads(jp.read_text())
    meta["env_info"]["env_kwargs"]["control_mode"] = "pd_joint_pos"
    jp.write_text(json.dumps(meta))
    with pytest.raises(DemoFileError, match="recorded with control mode 'pd_joint_pos'"):
        load_demos(tmp_path / "d", peg)
    meta["env_info"]["env_kwargs"]["control_mode"] = "pd_ee_pose"
    meta["nodeil"]["state_layout"] = meta["nodeil"]["state_layout"][:-1]
    jp.write_text(json.dumps(meta))
    with pytest.raises(DemoFileError, match="state layout"):
        load_demos(tmp_path / "d", peg)


def test_wrong_shapes_and_nans_are_refused(tmp_path, peg):
    save_demos(tmp_path / "d", peg, _episodes(peg), peg.env_id, 100, "planner")
    with h5py.File(tmp_path / "d" / "trajectory.h5", "a") as f:
        f["traj_1/actions"][0, 0] = np.nan
    with pytest.raises(DemoFileError, match="traj_1: contains NaN"):
        load_demos(tmp_path / "d", peg)


def test_atomic_path_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "out.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half-writ")
            raise RuntimeError("killed")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]


def test_feature_maps_invert(peg):
    rng = np.random.default_rng(1)
    x = rng.normal(size=(50, peg.state_dim)) * 0.1
    u = rng.normal(size=(50, 8)) * 0.1
    feat = EnsembleFeatures(peg, [MemberStats.fit(peg, 0, x, u, True), MemberStats.fit(peg, 2, x, u, True)], True)
    xt = torch.tensor(x[:8], dtype=torch.float32).reshape(2, 4, -1)
    ut = torch.tensor(u[:8], dtype=torch.float32).reshape(2, 4, 1, 8)
    assert torch.allclose(feat.state_inv(feat.state(xt)), xt, atol=1e-6)
    assert torch.allclose(feat.control_to_action(feat.action_to_control(ut, xt), xt), ut, atol=1e-6)
    # relative frame: an action at the current TCP has zero position offset before standardisation
    at_tcp = torch.zeros(2, 4, 1, 8)
    at_tcp[..., :3] = torch.tensor(peg.normalize_pos(x[:8, :3]), dtype=torch.float32).reshape(2, 4, 1, 3)
    cf = feat.action_to_control(at_tcp, xt)
    expect = -feat.mean_d[..., :3].unsqueeze(2) / feat.std_d[..., :3].unsqueeze(2)
    assert torch.allclose(cf[..., :3], expect.expand_as(cf[..., :3]), atol=1e-5)


def _buffers(feat):
    return dict(feat.state_dict())


def _walk(peg):
    from synthetic_demos import random_walk_demos

    return random_walk_demos(peg, 6, 12, (4, 6, 9))


@pytest.mark.parametrize("horizon", [1, 3])
def test_from_demos_member_equals_the_features_of_that_members_demos_alone(peg, horizon):
    demos, bounds, splits = _walk(peg)
    members = [(s, k) for s in range(2) for k in range(len(peg.skills))]
    feat = EnsembleFeatures.from_demos(peg, demos, bounds, splits, members, True, horizon)
    assert feat.mean_x.shape == (len(members), 1, peg.state_dim)
    for e, (split, skill) in enumerate(members):
        # the oracle: that member's train demos only, handed over as a fresh list
        ids = splits[split]["train"]
        alone = EnsembleFeatures.from_demos(peg, [demos[i] for i in ids], [bounds[i] for i in ids],
                                            [{"train": list(range(len(ids)))}], [(0, skill)], True, horizon)
        one = feat.member(e)
        for k, v in _buffers(alone).items():
            assert torch.equal(_buffers(one)[k], v), k
            if k in alone.stats[0].__dict__:  # a member's row (the workspace buffers are shared)
                assert torch.equal(getattr(feat, k)[e:e + 1], v), k
        for k, v in alone.stats[0].__dict__.items():
            np.testing.assert_array_equal(one.stats[0].__dict__[k], v)


def test_member_stats_from_demos_against_their_definition(peg):
    demos, bounds, splits = _walk(peg)
    ids, skill, H = splits[1]["train"], 2, 3
    x = np.concatenate([demos[i].states[slice(*bounds[i][skill])] for i in ids])
    u = np.concatenate([demos[i].actions[slice(*bounds[i][skill])] for i in ids])
    # horizon 1: the plan targets are the actions in the planning state's frame, MemberStats.fit's default
    one = MemberStats.from_demos(peg, demos, bounds, ids, skill, True, 1)
    for k, v in MemberStats.fit(peg, skill, x, u, True).__dict__.items():
        np.testing.assert_array_equal(one.__dict__[k], v, err_msg=k)
    # horizon H: every u_{t+k} - off(x_t), k < H, the index clamped at the demo's last action
    targets = []
    for i in ids:
        a, b = bounds[i][skill]
        for t in range(a, b):
            off = action_offset(peg, demos[i].states[t], True)
            targets += [demos[i].actions[min(t + k, len(demos[i].actions) - 1)] - off for k in range(H)]
    targets = np.array(targets)
    plan = MemberStats.from_demos(peg, demos, bounds, ids, skill, True, H)
    np.testing.assert_allclose(plan.mean_d[:-1], targets.mean(0)[:-1], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(plan.std_d[:-1], np.maximum(targets.std(0), 1e-2)[:-1], rtol=1e-10, atol=1e-12)
    assert (plan.mean_d[-1], plan.std_d[-1]) == (0.0, 1.0)  # psi unscaled
    np.testing.assert_array_equal(plan.mean_x, one.mean_x)  # the horizon moves the control targets only


def test_to_stats_round_trip(peg):
    demos, bounds, splits = _walk(peg)
    feat = EnsembleFeatures.from_demos(peg, demos, bounds, splits, [(0, 1), (1, 3)], False, 3)
    back = feat.to_stats()
    assert len(back) == 2 and all(v.dtype == np.float64 for v in back[0].__dict__.values())
    for s, exact in zip(back, feat.stats):  # the buffers' float32 rounding of the fitted float64 statistics
        for k, v in s.__dict__.items():
            np.testing.assert_array_equal(v, exact.__dict__[k].astype(np.float32).astype(np.float64), err_msg=k)
    again = EnsembleFeatures(peg, back, False)
    for k, v in _buffers(feat).items():
        assert torch.equal(_buffers(again)[k], v), k
    for s, t in zip(again.to_stats(), back):  # and stable from then on (a checkpoint loaded and saved again)
        assert s.to_dict() == t.to_dict() == MemberStats.from_dict(t.to_dict()).to_dict()


def test_switch_oversample_repeats_exactly_the_switch_windows():
    """The window starting at the demo's gripper switch (and only it) is repeated k times; every
    other window stays once and keeps its content, so k = 1 is the plain window set."""
    from nodeil.data.demos import Demo
    from nodeil.data.windows import member_windows

    T, D = 12, 3
    states = np.arange((T + 1) * D, dtype=float).reshape(T + 1, D)
    actions = np.zeros((T, 8))
    actions[:, -1] = -1.0
    actions[7:, -1] = 1.0  # one switch, at step 7 ("open")
    demo = Demo(seed=0, states=states, actions=actions)
    bounds = [[(0, 5), (5, T)]]
    plain = member_windows([demo], bounds, [0], 1, 4, "hold")
    over = member_windows([demo], bounds, [0], 1, 4, "hold", switch_oversample=5)
    assert len(plain[0]) == T - 5 and len(over[0]) == T - 5 + 4
    starts = over[0][:, 0, 0] / D  # each window's first state index
    assert (starts == 7).sum() == 5 and sorted(set(starts)) == list(range(5, T))
    np.testing.assert_array_equal(over[0][starts == 7][0], plain[0][2])
    # a skill without a switch in its windows' first steps is unchanged
    reach = member_windows([demo], bounds, [0], 0, 4, "hold", switch_oversample=5)
    np.testing.assert_array_equal(reach[0], member_windows([demo], bounds, [0], 0, 4, "hold")[0])


def test_h5_checked_against_its_json_record(tmp_path, peg):
    """A stale or swapped trajectory.h5 (another recording, another task) fails naming both files."""
    save_demos(tmp_path / "a", peg, _episodes(peg), peg.env_id, 100, "planner")
    save_demos(tmp_path / "b", peg, _episodes(peg)[:2], peg.env_id, 100, "planner")
    (tmp_path / "a" / "trajectory.h5").replace(tmp_path / "b" / "trajectory.h5")  # 3 episodes under a 2-episode json
    with pytest.raises(DemoFileError, match=r"holds 3 episodes .*lists 2"):
        load_demos(tmp_path / "b", peg)
    save_demos(tmp_path / "c", peg, _episodes(peg), peg.env_id, 100, "planner")
    with h5py.File(tmp_path / "c" / "trajectory.h5", "a") as f:
        f.attrs["nodeil_task"] = "kits_assembling"
    with pytest.raises(DemoFileError, match=r"holds task 'kits_assembling'.*trajectory.json"):
        load_demos(tmp_path / "c", peg)
    save_demos(tmp_path / "e", peg, _episodes(peg), peg.env_id, 100, "planner")
    jp = tmp_path / "e" / "trajectory.json"
    meta = json.loads(jp.read_text())
    meta["episodes"][0]["elapsed_steps"] += 1
    jp.write_text(json.dumps(meta))
    with pytest.raises(DemoFileError, match=r"traj_0 has \d+ steps, trajectory.json records"):
        load_demos(tmp_path / "e", peg)
    with h5py.File(tmp_path / "e" / "trajectory.h5", "a") as f:
        del f.attrs["nodeil_task"]
    with pytest.raises(DemoFileError, match="carries no record of its task"):
        load_demos(tmp_path / "e", peg)
