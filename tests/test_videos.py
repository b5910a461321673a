"""nodeil.experiments.videos: which episodes are filmed, how often a frame is taken, and the contact sheet."""

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest

from nodeil.experiments.videos import RenderEvery, contact_sheet, pick_episodes, stride_for, summary


def test_pick_episodes_takes_the_first_success_and_failure_split_0_first():
    ev = pd.DataFrame([  # evaluate's order: method by method, split by split, seed by seed
        {"method": "bc", "split": 1, "seed": 5, "success": 1.0, "length": 40},
        {"method": "bc", "split": 0, "seed": 7, "success": 0.0, "length": 90},
        {"method": "bc", "split": 0, "seed": 8, "success": 1.0, "length": 30},
        {"method": "gail", "split": 0, "seed": 7, "success": 0.0, "length": 90},
        {"method": "gail", "split": 0, "seed": 8, "success": 0.0, "length": 91},
        {"method": "node_il", "split": 2, "seed": 9, "success": 1.0, "length": 20},
    ])
    got = [(p["method"], p["outcome"], p["split"], p["seed"])
           for p in pick_episodes(ev, ["node_il", "bc", "gail", "bco"])]
    # node_il: only a success (split 2); bc: split 0's success before split 1's; gail: never succeeded;
    # bco: not evaluated
    assert got == [("node_il", "success", 2, 9), ("bc", "success", 0, 8), ("bc", "failure", 0, 7),
                   ("gail", "failure", 0, 7)]


@pytest.mark.parametrize("max_steps, max_frames", [(64, 50), (900, 50), (49, 50), (50, 50), (1, 2), (600, 300)])
def test_stride_keeps_a_rollout_to_the_step_limit_within_max_frames(max_steps, max_frames):
    stride = stride_for(max_steps, max_frames)
    filmed = len(range(0, max_steps, stride)) + 1  # every stride-th step from the first, plus the last state
    assert filmed <= max_frames
    assert stride == 1 or len(range(0, max_steps, stride - 1)) + 1 > max_frames  # the smallest stride that fits


class _CountingEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"]}
    render_mode = "rgb_array"

    def __init__(self):
        self.renders = 0

    def render(self):
        self.renders += 1
        return np.full((4, 4, 3), self.renders, np.uint8)


def test_render_every_renders_one_call_in_stride_and_keep_drops_the_rest():
    inner = _CountingEnv()
    env = RenderEvery(inner, 3)
    frames = [env.render() for _ in range(10)]
    assert inner.renders == 4  # calls 1, 4, 7, 10
    kept = RenderEvery.keep(frames)
    assert [int(f[0, 0, 0]) for f in kept] == [1, 2, 3, 4] and all(f.shape == (4, 4, 3) for f in kept)


def test_contact_sheet_and_summary(tmp_path):
    import matplotlib.image

    rec = {"method": "bc", "outcome": "failure", "split": 0, "seed": 7, "video": "bc_failure_split0_seed7.mp4",
           "evaluate_success": 0.0, "evaluate_length": 90, "filmed_success": 1.0, "filmed_length": 30,
           "filmed_failure": "success", "frames": 9,
           "sheet": [[np.zeros((8, 8, 3), np.uint8)] * 3, [np.full((8, 8, 3), 128, np.uint8)] * 3]}
    contact_sheet([rec, {**rec, "method": "gail"}], "t", tmp_path / "sheet.png", {"bc": "BC"})
    # a row per video and view (2 x 2) of 1.6 in, a 2 in label column and 3 frames of 1.6 in, at 90 dpi
    img = matplotlib.image.imread(tmp_path / "sheet.png")
    assert img.shape[:2] == (round(4 * 1.6 * 90), round((2.0 + 3 * 1.6) * 90))
    # each video's overview row (black frames) lies above its close-up row (grey): the first frame's
    # centre in each of the four rows
    band, first = img.shape[0] / 4, round((2.0 + 0.8) * 90)
    assert [round(float(img[int((i + 0.5) * band), first, 0]), 2) for i in range(4)] == [0.0, 0.5, 0.0, 0.5]
    s = summary([rec])
    assert s["videos"] == 1 and s["differs_from_evaluate"] == 1  # filmed a success where evaluate saw a failure
    assert s["bc"]["failure"]["filmed_success"] == 1.0 and "sheet" not in s["bc"]["failure"]
