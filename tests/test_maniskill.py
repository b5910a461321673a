"""The demos as ManiSkill trajectories: ManiSkill's own replay tool replays them with success."""

import h5py
import numpy as np
import pytest

from nodeil.data.demos import load_demos, save_demos
from nodeil.experiments.maniskill import TCP_ACTIONS_KEY, TRAJECTORY, ExportMismatchError, export_demos, main, replay
from nodeil.experts.collect import _collect_feedback
from nodeil.tasks import get_task

NOISE, STEPS = 0.0025, 600


def _demos(tmp_path, task_name, n=3):
    task = get_task(task_name)
    tail = 8 if task.has_release_skill else 0
    episodes, _ = _collect_feedback(task, n_demos=n, max_attempts=n + 3, max_episode_steps=STEPS, seed_base=1000,
                                    min_success_rate=0.0, action_noise=NOISE, tail_steps=tail)
    save_demos(tmp_path / "demos", task, episodes, task.env_id, STEPS, "feedback")
    return task, tail


# Peg Insertion and one of our custom tasks (its env exists only once nodeil.envs registers it)
@pytest.mark.pipeline  # the export stage's job and ManiSkill's replay tool, whole
@pytest.mark.parametrize("task_name", ["peg_insertion", "kits_assembling"])
def test_maniskills_replay_tool_replays_the_exported_demos(tmp_path, task_name):
    task, tail = _demos(tmp_path, task_name)
    summary = export_demos(task, tmp_path / "demos", tmp_path / "ms", STEPS, NOISE, tail)
    assert summary["exported"] == 3
    demos = load_demos(tmp_path / "demos", task)
    with h5py.File(tmp_path / "ms" / TRAJECTORY) as f:
        for i, d in enumerate(demos):
            g = f[f"traj_{i}"]
            assert g["actions"].shape == (len(d.actions), 7)  # the env's own pd_ee_pose action space
            assert np.array_equal(g[TCP_ACTIONS_KEY][()], d.actions.astype(np.float32))  # our labels kept
            assert "actors" in g["env_states"] and bool(g["success"][-1])
    assert replay(tmp_path / "ms" / TRAJECTORY, 3, []) == (3, 3)  # open loop from the seeds
    assert replay(tmp_path / "ms" / TRAJECTORY, 3, ["--use-env-states"]) == (3, 3)
    assert main(["replay", "--traj-path", str(tmp_path / "ms" / TRAJECTORY), "--count", "1"]) == 0


def test_an_atomic_temporary_whose_name_holds_h5_still_exports_both_files(tmp_path, monkeypatch):
    """Seen in CI: atomic_path's temporary ".ms.h5jmaoi7.tmp" (random part starting "h5") made ManiSkill's
    RecordEpisode write its .json sidecar to ".ms.jsonjmaoi7.tmp", which does not exist. Every temporary
    made here now starts its random part with "h5": the export must still write trajectory.{h5,json}."""
    import json
    import tempfile

    made = []

    def h5_first(prefix=None, suffix=None, dir=None):
        made.append(path := real(prefix=(prefix or "") + "h5", suffix=suffix, dir=dir))
        return path

    real = tempfile.mkdtemp
    task, tail = _demos(tmp_path, "hanging", n=1)
    monkeypatch.setattr(tempfile, "mkdtemp", h5_first)
    export_demos(task, tmp_path / "demos", tmp_path / "ms", STEPS, NOISE, tail)
    assert any(".ms.h5" in p for p in made)  # the case that failed: atomic_path's own temporary
    assert len(json.loads((tmp_path / "ms" / "trajectory.json").read_text())["episodes"]) == 1
    with h5py.File(tmp_path / "ms" / TRAJECTORY) as f:
        assert list(f) == ["traj_0"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["demos", "ms"]  # no temporary left behind


def test_a_demo_that_does_not_reproduce_from_its_seed_is_not_exported(tmp_path):
    task, tail = _demos(tmp_path, "hanging", n=2)
    with h5py.File(tmp_path / "demos" / "trajectory.h5", "a") as f:
        f["traj_1/obs"][5, 0] += 1e-3  # as if collected by other code or other params
    with pytest.raises(ExportMismatchError, match=r"traj_1 \(seed \d+\) did not reproduce .*dvc repro demos@hanging"):
        export_demos(task, tmp_path / "demos", tmp_path / "ms", STEPS, NOISE, tail)
    assert not (tmp_path / "ms").exists()  # nothing half-written


def test_the_replay_command_names_the_tasks_and_the_missing_file(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["replay", "--task", "no_such_task"])
    assert "peg_insertion" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["replay", "--traj-path", str(tmp_path / "none.h5")])
    assert "run the export stage first" in capsys.readouterr().err


@pytest.mark.parametrize("count", [999, -2, 0])
def test_a_count_outside_the_files_episodes_is_refused(tmp_path, capsys, count):
    """ManiSkill's tool slices episodes[:count]: 999 of 4 replayed 4 without a word, -2 replayed 2."""
    import json

    (tmp_path / "t.h5").write_bytes(b"")
    (tmp_path / "t.json").write_text(json.dumps({"episodes": [{}, {}, {}, {}]}))
    with pytest.raises(SystemExit):
        main(["replay", "--traj-path", str(tmp_path / "t.h5"), "--count", str(count)])
    assert f"--count {count}: {tmp_path / 't.h5'} holds 4 episodes; allowed: 1 to 4" in capsys.readouterr().err
