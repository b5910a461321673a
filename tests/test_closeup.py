"""nodeil.experiments.closeup: the videos stage's second camera frames each task's target, on the real render env.

Oracles: SAPIEN's own camera matrices (the target projects onto the image centre, in front of the
camera, nearer than the overview's), the renderer's per-actor segmentation (the target's actor
covers far more of the close-up than of the overview) and the rendered pixels (the close-up is an
image, not a blank). One env and two renders per task: SAPIEN's CPU renderer is slow.
"""

import numpy as np
import pytest

from nodeil.experiments.closeup import CAMERA, FRAMINGS, OVERVIEW, CloseupTask, views
from nodeil.tasks import get_task
from nodeil.tasks.base import POLICY_CONTROL_MODE

#: the env attribute holding each task's target, the thing the close-up frames
TARGET_ACTOR = {"peg_insertion": "box", "kits_assembling": "board", "beaker_filling": "beaker",
                "excavating": "pool", "hanging": "rod"}


def _project(camera, point: np.ndarray) -> tuple[float, float, float]:
    """(u, v, depth) of a world point in a ManiSkill camera: pixel column and row (OpenCV
    convention, from the camera's intrinsic and extrinsic matrices) and its depth (m) along the view."""
    params = camera.get_params()
    k, e = (np.asarray(params[n][0], float) for n in ("intrinsic_cv", "extrinsic_cv"))
    p = e @ np.append(point, 1.0)
    u, v, w = k @ p
    return u / w, v / w, float(p[2])


def _coverage(camera, actor) -> float:
    """The fraction of ``camera``'s last picture that shows ``actor`` (its segmentation id)."""
    seg = camera.get_obs(rgb=False, depth=False, position=False, segmentation=True)["segmentation"]
    return float(np.isin(seg.cpu().numpy(), actor.per_scene_id.cpu().numpy()).mean())


def _frame(env) -> np.ndarray:
    f = env.render()
    return np.asarray(f.cpu().numpy() if hasattr(f, "cpu") else f)[0]


def test_framings_cover_every_task():
    from nodeil.tasks import task_names

    assert set(FRAMINGS) == set(task_names()) == set(TARGET_ACTOR)


@pytest.mark.parametrize("name", sorted(TARGET_ACTOR))
def test_closeup_camera_frames_the_target(name):
    task = get_task(name)
    env = CloseupTask(task).make_env(POLICY_CONTROL_MODE, 10, render=True)
    try:
        for seed in (0, 1):  # the second reset re-aims the camera (or adds it to the rebuilt scene: peg)
            env.reset(seed=seed)
            cameras = env.unwrapped.scene.human_render_cameras
            assert list(cameras) == [OVERVIEW, CAMERA]
            close, overview = cameras[CAMERA], cameras[OVERVIEW]
            target = FRAMINGS[name].target(task, task.state(env))
            u, v, depth = _project(close, target)
            w, h = close.config.width, close.config.height
            assert abs(u - w / 2) < 0.02 * w and abs(v - h / 2) < 0.02 * h, (seed, u, v)
            assert 0.15 < depth < 0.7 * _project(overview, target)[2], (seed, depth)  # nearer than the overview
        frame = _frame(env)
        actor = getattr(env.unwrapped, TARGET_ACTOR[name])
        near, far = _coverage(close, actor), _coverage(overview, actor)
    finally:
        env.close()
    # ManiSkill tiles the two views side by side, the overview on the left
    assert frame.shape == (h, 2 * w, 3) and frame.dtype == np.uint8
    left, right = views(frame)
    assert right.std() > 20 and np.abs(right.astype(int) - left).mean() > 20  # not blank, not the overview
    assert near > 0.05 and near > 3 * far, (near, far)


def test_closeup_shows_the_inserted_peg():
    """The success Peg Insertion is about: the peg at its goal pose (head at the hole centre) is in
    the close-up, beside the hole, not hidden by the box or off the image."""
    task = get_task("peg_insertion")
    env = CloseupTask(task).make_env(POLICY_CONTROL_MODE, 10, render=True)
    try:
        env.reset(seed=0)
        base = env.unwrapped
        base.peg.set_pose(base.goal_pose)
        assert bool(base.has_peg_inserted()[0][0])
        _frame(env)
        seen = _coverage(base.scene.human_render_cameras[CAMERA], base.peg)
    finally:
        env.close()
    assert seen > 0.01, seen


def test_views_cut_a_frame_into_equal_panes():
    frame = np.arange(4 * 6 * 3, dtype=np.uint8).reshape(4, 6, 3)
    left, right = views(frame)
    assert left.shape == right.shape == (4, 3, 3)
    assert np.array_equal(np.concatenate([left, right], axis=1), frame)
