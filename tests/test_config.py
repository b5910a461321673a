"""The params schema: defaults load; every kind of bad input names the dotted key and what is allowed."""

import copy
from pathlib import Path

import pytest
import yaml

from nodeil.config import ParamsError, describe
from nodeil.pipeline.profile import load_profile, merged, profile_data
from nodeil.registries import check_names, load_params, params_from_dict


@pytest.fixture
def base():
    return yaml.safe_load(open("params.yaml"))


def test_params_yaml_loads():
    assert check_names(load_params("params.yaml")).base.tasks


def test_paper_profile_is_the_papers_protocol():
    """The paper's values, those its overlay sets and those it shares with the default (which only
    profiles/default.yaml holds: a change of such a default value must fail here, not move the paper's)."""
    p = load_profile("paper")
    assert (p.demos.n_demos, p.base.n_splits, p.base.train_fraction) == (100, 5, 0.7)
    for model in (p.dynamics, p.control):
        assert ((model.solver.method, model.solver.adjoint, model.solver.rtol, model.solver.atol)
                == ("dopri5", True, 1e-3, 1e-3))
        assert (model.optim.optimizer, model.optim.lr, model.optim.weight_decay) == ("rmsprop", 1e-3, 1e-4)
        assert (model.optim.batch_size, model.optim.iterations, model.layers) == (16, 10000, 3)
    assert (p.dynamics.hidden, p.control.hidden, p.control.alpha, p.control.beta) == (320, 640, 500, 100)
    assert p.ablate.noise_sigmas == [0.1, 0.2, 0.3, 0.4, 0.5]
    assert (p.dynamics.augment_dim, p.control.layers, p.evaluate.max_steps_factor) == (8, 3, 1.5)
    assert (p.control.first_state_weight, p.control.action_weight, p.control.hidden_state_parts) == (0.0, 0.0, [])
    assert (p.control.action_frame, p.evaluate.switch_signal, p.sweep.train_demos) == ("absolute", "first_action",
                                                                                       [10, 20, 30, 50, 70])


def _mutate(d, path, value):
    d = copy.deepcopy(d)
    cur = d
    keys = path.split(".")
    for k in keys[:-1]:
        cur = cur[k]
    if value is KeyError:
        del cur[keys[-1]]
    else:
        cur[keys[-1]] = value
    return d


@pytest.mark.parametrize("path,value,message", [
    ("control.optim.iterationz", 5, "unknown key control.optim.'iterationz'; allowed keys in control.optim: optimizer"),
    ("dynamics.hiden", 5, "unknown key dynamics.'hiden'"),
    ("control.optim.iterations", -3, "control.optim.iterations: -3 is out of range; allowed: [1, inf]"),
    ("control.optim.iterations", "many", "control.optim.iterations: expected an integer, got 'many'"),
    ("control.optim.lr", True, "control.optim.lr: expected a number"),
    ("base.train_fraction", 1.0, "base.train_fraction: 1.0 is out of range; allowed: (0, 1)"),
    ("base.train_fraction", 0, "base.train_fraction: 0.0 is out of range"),
    ("control.solver.method", "rk45", "control.solver.method: 'rk45' is not allowed; allowed values: 'dopri5', 'rk4'"),
    ("expert.source", "human", "expert.source: 'human' is not allowed; allowed values: 'feedback', 'planner', 'rl'"),
    ("base.tasks", [], "base.tasks: the task list is empty; allowed tasks: "),
    ("base.tasks", ["peg_insertion", "juggling"], "base.tasks[1]: unknown task 'juggling'; allowed tasks: "),
    ("evaluate.methods", ["node_il", "dagger"], "evaluate.methods[1]: unknown method 'dagger'; allowed: "),
    ("ablate.noise_sigmas", [0.1, -0.2], "ablate.noise_sigmas[1]: -0.2 is out of range; allowed: [0, inf)"),
    ("control.alpha", -1.0, "control.alpha: -1.0 is out of range"),
    ("dynamics", 3, "dynamics: expected a mapping"),
    ("ablate.splits", 99, "ablate.splits: 99 exceeds base.n_splits"),
    ("ablate.tasks", ["juggling"], "ablate.tasks[0]: 'juggling' is not in base.tasks; allowed: peg_insertion"),
    ("sweep.methods", ["node_il", "dagger"], "sweep.methods[1]: unknown method 'dagger'; allowed: "),
    ("videos.methods", ["node_il", "dagger"],
     "videos.methods[1]: 'dagger' is not evaluated; allowed (evaluate.methods): node_il, bc"),
    ("sweep.train_demos", [10, 0], "sweep.train_demos[1]: 0 is out of range; allowed: [1, inf)"),
    # a whole run with no sweep point failed in DVC after every other stage had run (no sweep output)
    ("sweep.train_demos", [], "sweep.train_demos: [] has no point below the full train set (60 demos per split"),
    ("sweep.train_demos", [60, 70], "give at least one number in [1, 59], e.g. [10]"),
    ("sweep.splits", 9, "sweep.splits: 9 exceeds base.n_splits"),
    ("control.action_weight_per_task", {"juggling": 5.0},
     "control.action_weight_per_task: unknown task 'juggling'; allowed tasks: "),
    ("control.action_weight_per_task", {"hanging": "big"},
     "control.action_weight_per_task.hanging: expected a number, got 'big'"),
    ("control.action_weight_per_task", {"hanging": -1.0},
     "control.action_weight_per_task.hanging: -1.0 is out of range"),
    ("control.action_weight_per_task", [1.0], "control.action_weight_per_task: expected a mapping of str to float"),
    ("control.iterations_per_task", {"juggling": 5},
     "control.iterations_per_task: unknown task 'juggling'; allowed tasks: "),
    ("control.iterations_per_task", {"hanging": 2.5},
     "control.iterations_per_task.hanging: expected an integer, got 2.5"),
    ("control.iterations_per_task", {"hanging": 0},
     "control.iterations_per_task.hanging: 0 is out of range; allowed: [1, inf)"),
    ("control.switch_oversample_per_task", {"juggling": 5},
     "control.switch_oversample_per_task: unknown task 'juggling'; allowed tasks: "),
    ("control.switch_oversample_per_task", {"hanging": 0},
     "control.switch_oversample_per_task.hanging: 0 is out of range; allowed: [1, inf)"),
    ("control.switch_oversample", 0, "control.switch_oversample: 0 is out of range"),
    ("control.optim.lr", float("nan"), "control.optim.lr: expected a finite number, got nan"),
    ("control.alpha", float("inf"), "control.alpha: expected a finite number, got inf"),
    ("evaluate.max_tcp_step", float("nan"), "evaluate.max_tcp_step: expected a finite number"),
    ("base.train_fraction", float("nan"), "base.train_fraction: expected a finite number"),
    ("ablate.noise_sigmas", [0.1, float("inf")], "ablate.noise_sigmas[1]: expected a finite number"),
    ("base.val_fraction", 0.995, "base.val_fraction=0.995 holds out 70 of the 70 train demos"),
    ("base.seed", 2**32, "base.seed: 4294967296 is out of range; allowed: [0, 2147483647]"),
    ("curves.methods", ["bc", "node_il"],
     "curves.methods[1]: 'node_il' has no learning-curve budget; allowed: bc, bco, gail, gp_il"),
    ("curves.methods", [], "curves.methods: the method list is empty; allowed: bc, bco, gail, gp_il"),
    ("curves.factors", [0.5, 2.0], "curves.factors: [0.5, 2.0] must hold 1.0 (the profile's own budget)"),
    ("curves.factors", [0.5, 1.0],
     "curves.factors: [0.5, 1.0] must hold 1.0 (the profile's own budget) and a factor above 1"),
    ("curves.factors", [-1.0, 1.0, 2.0], "curves.factors[0]: -1.0 is out of range; allowed: (0, inf)"),
    ("curves.split", 3, "curves.split: 3 is not a split; allowed: [0, 2]"),
    ("curves.episodes", 0, "curves.episodes: 0 is out of range; allowed: [1, inf]"),
])
def test_bad_params_name_the_key_and_the_allowed_values(base, path, value, message):
    with pytest.raises(ParamsError) as e:
        check_names(params_from_dict(_mutate(base, path, value)))  # schema, then names (as nodeil.pipeline.stage.begin)
    assert message in str(e.value)


def test_per_task_action_weight_applies_to_the_named_task_only(base):
    p = params_from_dict(_mutate(base, "control.action_weight_per_task", {"beaker_filling": 7.0}))
    assert p.control.for_task("beaker_filling").action_weight == 7.0
    assert p.control.for_task("hanging").action_weight == p.control.action_weight
    assert p.control.for_task("excavating") is p.control  # no entry of its own: the common config


def test_per_task_demo_noise_applies_to_the_named_task_only(base):
    p = params_from_dict(_mutate(_mutate(base, "demos.action_noise_per_task", {"peg_insertion": 0.005}),
                                 "demos.rotation_noise_per_task", {"peg_insertion": 2.0}))
    peg = p.demos.for_task("peg_insertion")
    assert (peg.action_noise, peg.rotation_noise) == (0.005, 2.0)
    assert p.demos.for_task("hanging") is p.demos  # no entry of its own: the common config


def test_per_task_iterations_apply_to_the_named_task_only(base):
    p = params_from_dict(_mutate(base, "control.iterations_per_task", {"hanging": 77}))
    assert p.control.for_task("hanging").optim.iterations == 77
    assert p.control.for_task("hanging").optim.lr == p.control.optim.lr  # the rest of optim unchanged
    assert p.control.for_task("beaker_filling") is p.control


def test_per_task_switch_oversample_applies_to_the_named_task_only(base):
    p = params_from_dict(_mutate(base, "control.switch_oversample_per_task", {"hanging": 20}))
    assert p.control.for_task("hanging").switch_oversample == 20
    assert p.control.for_task("peg_insertion") is p.control and p.control.switch_oversample == 1


@pytest.mark.parametrize("path", ["control.first_state_weight", "base.seed", "control.optim.iterations", "evaluate"])
def test_a_missing_key_is_an_error_naming_it(base, path):
    """A key deleted from params.yaml used to take the schema's default silently (often the paper's
    value, not the profile's): the run was not what the file said."""
    with pytest.raises(ParamsError, match=f"missing key '{path}'"):
        params_from_dict(_mutate(base, path, KeyError))


def test_val_fraction_that_empties_the_train_split_is_refused():
    """The reported case: 4 demos, val_fraction 0.8 wrote "train": [] for every split and exited 0."""
    smoke = profile_data("smoke")
    with pytest.raises(ParamsError, match=r"base.val_fraction=0.8 holds out 2 of the 2 train demos"):
        params_from_dict(_mutate(smoke, "base.val_fraction", 0.8))


@pytest.mark.parametrize("profile", ["default", "paper", "reproduction", "smoke"])
def test_every_profile_merges_into_a_complete_file(profile):
    p = load_profile(profile)  # raises on any missing or unknown key and any unknown name
    assert p.base.profile == profile


def test_missing_or_invalid_params_file(tmp_path):
    with pytest.raises(ParamsError, match="params file not found"):
        load_params(tmp_path / "nope.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("base: [unclosed\n")
    with pytest.raises(ParamsError, match="not valid YAML"):
        load_params(bad)


def test_stage_exits_before_any_work_on_bad_params(tmp_path, base):
    import subprocess
    import sys

    bad = tmp_path / "params.yaml"
    bad.write_text(yaml.safe_dump(_mutate(base, "control.optim.iterations", -1)))
    r = subprocess.run([sys.executable, "-m", "stages.fit", "--task", "peg_insertion", "--step", "control", "--params",
                        str(bad)], capture_output=True, text=True)
    assert r.returncode == 2
    assert "control.optim.iterations: -1 is out of range" in r.stderr


def test_switching_profile_validates_first_and_importing_the_module_changes_nothing(tmp_path, monkeypatch):
    import importlib
    import shutil
    import sys

    root = tmp_path
    shutil.copytree("profiles", root / "profiles")
    (root / "params.yaml").write_text("untouched\n")
    monkeypatch.chdir(root)
    monkeypatch.setattr(sys, "argv", ["pytest", "smoke"])  # a profile name in argv must not act on import
    import nodeil.pipeline.profile as profile

    importlib.reload(profile)
    assert (root / "params.yaml").read_text() == "untouched\n"
    (root / "profiles" / "broken.yaml").write_text("base: {seed: -1}\n")
    with pytest.raises(Exception, match="missing key|out of range"):
        profile.switch("broken", root)
    assert (root / "params.yaml").read_text() == "untouched\n"  # a bad profile leaves params.yaml as it was
    with pytest.raises(SystemExit, match="one of: .*default"):
        profile.switch("nope", root)
    profile.switch("smoke", root)
    assert (root / "params.yaml").read_text() == merged("smoke")
    profile.switch("default", root)  # and back: the default file, byte for byte
    assert (root / "params.yaml").read_bytes() == (root / "profiles" / "default.yaml").read_bytes()


def test_method_sections_come_from_the_method_registry(base):
    """The schema's method part is the registry's: each registered method with a params section
    adds it (the pipeline's sections name no method), and a section of no method is refused."""
    import dataclasses

    from nodeil.config import Params, params_type
    from nodeil.methods import get_method, method_names, method_sections

    core = {f.name for f in dataclasses.fields(Params)}
    assert not core & set(method_names())  # config.py names no method
    assert not core & {"dynamics", "control"}  # NODE-IL's sections are its record's (nodeil/methods/node_il.py)
    sections = {s: n for n in method_names() for s in get_method(n).params_sections()}
    assert set(method_sections()) == set(sections) >= {"bc", "gail", "dynamics", "control"}
    assert sections["dynamics"] == sections["control"] == "node_il"
    p = load_params("params.yaml")
    for name, cls in method_sections().items():
        assert isinstance(getattr(p, name), cls)
    assert type(p) is params_type(method_sections())  # one class per set of sections
    with pytest.raises(ParamsError, match=r"unknown key 'dagger'; allowed keys: .*\bbc\b.*\bgp_il\b"):
        params_from_dict({**base, "dagger": {"beta": 0.5}})
    with pytest.raises(ParamsError, match=r"unknown key 'bc'"):  # the schema alone knows no method
        from nodeil.config import params_from_dict as core_params

        core_params(base)


def test_params_survive_pickling_for_the_worker_pools():
    """The pools send params to spawned workers: the class params_type builds is rebuilt there."""
    import pickle

    p = load_profile("smoke")
    q = pickle.loads(pickle.dumps(p))
    assert q == p and type(q) is type(p) and q.gail == p.gail


def test_baseline_methods_are_methods_the_baseline_stage_fits(base):
    with pytest.raises(ParamsError, match=r"baseline.methods\[0\]: 'node_il' is not a method the baseline stage "
                                          r"fits; allowed: bc, bco, gail"):
        check_names(params_from_dict(_mutate(base, "baseline.methods", ["node_il"])))
    with pytest.raises(ParamsError, match=r"evaluate.methods\[\d\]: 'gail' is not fitted: add it to baseline.methods"):
        check_names(params_from_dict(_mutate(base, "baseline.methods", ["bc", "bco"])))


# ---- one YAML reading (1.2, DVC's), duplicates refused, lists checked against what they depend on ----
def _variant(tmp_path, old: str, new: str, count: int = 1):
    text = Path("params.yaml").read_text()
    assert old in text, old
    path = tmp_path / "params.yaml"
    path.write_text(text.replace(old, new, count))
    return path


def test_yaml_1_2_reads_an_exponent_as_a_number_like_dvc(tmp_path):
    """PyYAML (YAML 1.1) reads 3e-4 as the string '3e-4', DVC (ruamel, YAML 1.2) as 0.0003."""
    path = _variant(tmp_path, "optim: {optimizer: rmsprop, lr: 0.001", "optim: {optimizer: rmsprop, lr: 3e-4")
    assert load_params(path).dynamics.optim.lr == 0.0003
    from dvc.repo import Repo  # noqa: F401  (DVC's own reader of the same text)
    from dvc.utils.serialize import load_yaml

    assert load_yaml(path)["dynamics"]["optim"]["lr"] == 0.0003


@pytest.mark.parametrize("old, new, key", [
    ("  seed: 0\n", "  seed: 0\n  seed: 1\n", '"seed"'),
    ("segment:\n", "segment: {}\nsegment:\n", '"segment"'),
])
def test_a_duplicate_key_or_section_is_refused_naming_it(tmp_path, old, new, key):
    with pytest.raises(ParamsError, match=f"duplicate key {key}.*line"):
        load_params(_variant(tmp_path, old, new))


@pytest.mark.parametrize("old, new, key", [
    ("  train_demos: [5]", "  train_demos: [5, 5]", "sweep.train_demos"),
    ("  noise_sigmas: [0.1, 0.2]", "  noise_sigmas: [0.1, 0.1]", "ablate.noise_sigmas"),
    ("  factors: [1.0, 2.0]", "  factors: [1.0, 2.0, 2.0]", "curves.factors"),
    ("  methods: [bc, bco, gail]", "  methods: [bc, bco, gail, bc]", "baseline.methods"),
    ("tasks: [peg_insertion, kits_assembling, beaker_filling, excavating, hanging]\n  n_splits",
     "tasks: [peg_insertion, kits_assembling, beaker_filling, excavating, hanging, hanging]\n  n_splits", "base.tasks"),
])
def test_a_list_entry_given_twice_is_refused(tmp_path, old, new, key):
    with pytest.raises(ParamsError, match=f"^{key}: .* listed more than once"):
        load_params(_variant(tmp_path, old, new))


def test_attempts_below_the_demos_wanted_and_a_misspelt_state_part_are_refused(tmp_path):
    with pytest.raises(ParamsError, match=r"demos.max_attempts: 50 is below demos.n_demos=100"):
        load_params(_variant(tmp_path, "  max_attempts: 150", "  max_attempts: 50"))
    from nodeil.registries import load_checked

    with pytest.raises(ParamsError, match=r"control.hidden_state_parts\[0\]: 'tcp_velocty' is not a state part of task "
                                          r"'peg_insertion'; allowed: tcp_pose, tcp_velocity"):
        load_checked(_variant(tmp_path, "  hidden_state_parts: [tcp_velocity]  # paper: []",
                              "  hidden_state_parts: [tcp_velocty]  # paper: []"))


def test_the_goal_variant_is_one_key_every_method_reads(base):
    """Issue 28: inputs.goal is the goal variant of every method; NODE-IL's Control-NODE config keeps a
    copy (its checkpoints store the config whole), which params.yaml may not set on its own."""
    from nodeil.registries import schema

    assert params_from_dict(base).control.goal == "derived"
    p = params_from_dict(_mutate(base, "inputs.goal", "paper"))
    assert p.inputs.goal == p.control.goal == "paper"
    with pytest.raises(ParamsError, match=r"control.goal is not a key of its own: it follows inputs.goal"):
        params_from_dict(_mutate(base, "control.goal", "paper"))
    docs = describe(schema())
    assert any(line.startswith("inputs.goal: one of 'derived', 'paper'") for line in docs)
    assert not any(line.startswith("control.goal") for line in docs)
