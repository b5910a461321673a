"""Profiles as overlays (issue 30): profiles/default.yaml is the one complete file, every other
profile holds only what differs, and params.yaml is the merge of the profile it names. The oracles
are values known from the profiles' protocols (the smoke profile's 2 splits, the reproduction's 5)
and exact texts for the splice of nodeil.pipeline.overlay."""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

import pytest

from nodeil.config import ParamsError, option, parse_yaml, read_yaml
from nodeil.experiments.ladder import RUNGS
from nodeil.pipeline.overlay import UnknownKey, apply, leaves
from nodeil.pipeline.profile import _section_paths, load_profile, merged, names, profile_data
from nodeil.registries import schema

ROOT = Path(__file__).resolve().parents[1]
PROFILES = ["default", "paper", "reproduction", "smoke"]
OVERLAYS = [n for n in PROFILES if n != "default"]


@pytest.fixture
def root(tmp_path):
    shutil.copytree(ROOT / "profiles", tmp_path / "profiles")
    return tmp_path


def test_params_yaml_is_the_merge_of_the_profile_it_names():
    """The committed params.yaml never drifts from the profile files: an edit of params.yaml alone
    fails here (edit profiles/default.yaml or the overlay, then `python -m nodeil.pipeline.profile NAME`)."""
    assert names(ROOT) == PROFILES
    name = read_yaml(ROOT / "params.yaml")["base"]["profile"]
    assert (ROOT / "params.yaml").read_bytes() == merged(name, ROOT).encode("utf-8")
    assert merged("default", ROOT) == (ROOT / "profiles/default.yaml").read_text()  # the default: no overlay


def test_merged_profiles_hold_their_own_values_and_the_defaults():
    p = {n: load_profile(n, ROOT) for n in PROFILES}
    assert {n: q.base.profile for n, q in p.items()} == {n: n for n in PROFILES}
    assert (p["default"].base.n_splits, p["smoke"].base.n_splits, p["reproduction"].base.n_splits,
            p["paper"].base.n_splits) == (3, 2, 5, 5)
    assert ((p["smoke"].base.tasks, p["smoke"].demos.n_demos, p["smoke"].control.optim.iterations)
            == (["peg_insertion"], 4, 6))
    # every rung but the paper's solver (hours per task on 2 cores)
    assert p["reproduction"].base.torch_threads == 2
    assert sorted(p["reproduction"].ladder.rungs) == sorted(set(RUNGS) - {"solver_paper"})
    assert p["paper"].control.goal == "paper" and p["default"].control.goal == "derived"
    assert p["reproduction"].budgets.factor_per_task == {"excavating": {"bco": 4.0, "gail": 8.0}}
    # what an overlay does not set is the default's
    assert p["reproduction"].control == p["default"].control and p["reproduction"].bc == p["default"].bc
    assert (p["smoke"].demos.max_episode_steps, p["smoke"].control.optim.lr_schedule) == (600, "cosine")


def test_sections_merge_while_lists_and_value_mappings_replace():
    paper, default = load_profile("paper", ROOT), load_profile("default", ROOT)
    assert default.control.action_weight_per_task == {"hanging": 100.0}
    assert paper.control.action_weight_per_task == {}  # a value mapping: replaced, so it can be emptied
    assert ((paper.dynamics.solver.method, paper.dynamics.solver.rtol, paper.dynamics.solver.dtype)
            == ("dopri5", 1e-3, "float32"))
    assert load_profile("smoke", ROOT).fresh.methods == ["node_il", "bc"]


def test_overlays_hold_only_differences():
    """A key an overlay sets to the default's own value would pin it: a later change of the default
    would not reach that profile."""
    sections = _section_paths(schema()).__contains__
    default = read_yaml(ROOT / "profiles/default.yaml")
    for name in OVERLAYS:
        over = read_yaml(ROOT / f"profiles/{name}.yaml")
        same = []
        for path in leaves(default, over, sections):
            a, b = default, over
            for k in path:
                a, b = a[k], b[k]
            if a == b and type(a) is type(b):
                same.append(".".join(path))
        assert not same, f"profiles/{name}.yaml sets the default's own value: {same}"


def test_merged_text_keeps_the_defaults_layout_and_comments():
    default, paper = (ROOT / "profiles/default.yaml").read_text(), merged("paper", ROOT)
    assert "  hidden: 320            # Table I\n" in default and "  hidden: 320            # Table I\n" in paper
    assert "  n_splits: 3            # paper: 5 (budget)\n" in default
    assert "  n_splits: 5            # paper: 5\n" in paper  # the overlay's comment, at the default's column
    assert "  hidden: 640\n" in paper and "# paper: 640" not in paper  # the default's comment explained 256
    assert "profile: paper\n" in paper and paper.startswith("# Paper profile:")
    assert len(paper.splitlines()) == len(default.splitlines()) - 3 + 4 + 2  # header: the overlay's 4 lines + 2
    repro = merged("reproduction", ROOT)
    assert ("  # succeed most) gets 8x and its curve runs to 32x (24576 steps per split). Every other cell is 1x.\n"
            "  factor_per_task: {excavating: {bco: 4.0, gail: 8.0}}\n") in repro  # full-line comments go along


def test_an_unknown_overlay_key_names_the_key_and_the_file(root):
    (root / "profiles/typo.yaml").write_text("control:\n  hiden: 5\n")
    with pytest.raises(ParamsError,
                       match=r"profiles/typo.yaml: unknown key 'control.hiden': profiles/default.yaml has no"):
        merged("typo", root)
    (root / "profiles/typo.yaml").write_text("dynamics: {optim: {iteratons: 5}}\n")
    with pytest.raises(ParamsError, match=r"profiles/typo.yaml: unknown key 'dynamics.optim.iteratons'"):
        merged("typo", root)
    (root / "profiles/typo.yaml").write_text("base: {profile: smoke}\n")
    with pytest.raises(ParamsError, match=r"profiles/typo.yaml: base.profile is 'smoke'"):
        merged("typo", root)
    (root / "profiles/typo.yaml").write_text("control: {horizon: 0}\n")  # the merge is checked by the schema
    with pytest.raises(ParamsError,
                       match=r"profiles/typo.yaml over profiles/default.yaml: control.horizon: 0 is out of range"):
        merged("typo", root)


@dataclass(frozen=True)
class DaggerConfig:
    beta: float = option(0.5, "mixing weight of the expert")


def test_a_new_section_in_the_default_reaches_every_profile(root, monkeypatch):
    """A new method's section goes into profiles/default.yaml only; an overlay may then change it."""
    import nodeil.registries

    sections = nodeil.registries.method_sections()
    monkeypatch.setattr(nodeil.registries, "method_sections", lambda: {**sections, "dagger": DaggerConfig})
    with open(root / "profiles/default.yaml", "a") as f:
        f.write("dagger:                  # a new method\n  beta: 0.5\n")
    for name in PROFILES:
        text = merged(name, root)
        assert text.endswith("dagger:                  # a new method\n  beta: 0.5\n"), name
        assert load_profile(name, root).dagger == DaggerConfig(0.5)
    with open(root / "profiles/smoke.yaml", "a") as f:
        f.write("dagger: {beta: 0.9}\n")
    assert profile_data("smoke", root)["dagger"] == {"beta": 0.9}


def test_dvc_reads_a_merged_profile_as_we_do(tmp_path):
    from dvc.repo import Repo  # noqa: F401  (DVC's own reader)
    from dvc.utils.serialize import load_yaml

    for name in OVERLAYS:
        path = tmp_path / f"{name}.yaml"
        path.write_text(merged(name, ROOT))
        assert load_yaml(path) == read_yaml(path) == profile_data(name, ROOT)


# ---- nodeil.pipeline.overlay on small texts: the exact output ----
BASE = ("# base header\n"
        "a:   # section a\n"
        "  b: 1   # about 1\n"
        "  c: {x: 1, y: [1, 2],\n"
        "      z: 3}  # about c\n"
        "  d: {k: 1}\n"
        "e: [1, 2]  # list\n")
SECTIONS = {("a",), ("a", "c")}.__contains__


def test_overlay_splices_values_into_the_base_text():
    over = "# over header\na:\n  b: 22   # about 22\n  c: {y: [3]}\n  # why empty\n  d: {}\ne: [3]\n"
    assert apply(BASE, over, SECTIONS, "# new header\n") == (
        "# new header\n"
        "a:   # section a\n"          # a block section's comment stays
        "  b: 22  # about 22\n"       # the overlay's comment, at the base's column
        "  c: {x: 1, y: [3],\n"       # a section in flow style merges key by key...
        "      z: 3}\n"               # ...and its comment (about the old value) goes
        "  # why empty\n"
        "  d: {}\n"                   # not a section: replaced whole
        "e: [3]\n")
    assert apply(BASE, "a: {b: 2}\n", SECTIONS) == BASE.replace("  b: 1   # about 1\n", "  b: 2\n")
    assert apply(BASE, "e:\n  - 3\n  - 4\n", SECTIONS) == BASE.replace("e: [1, 2]  # list", "e: [3, 4]")
    assert apply(BASE, "{}\n", SECTIONS) == BASE


def test_overlay_refuses_an_unknown_key_and_a_splice_that_changes_another_value(monkeypatch):
    with pytest.raises(UnknownKey) as e:
        apply(BASE, "a: {c: {w: 1}}\n", SECTIONS)
    assert e.value.path == ("a", "c", "w")
    import nodeil.pipeline.overlay

    monkeypatch.setattr(nodeil.pipeline.overlay, "_one_line", lambda value: "[9]")  # a broken splice
    with pytest.raises(RuntimeError, match="changed a value"):
        apply(BASE, "e:\n  - 3\n", SECTIONS)
    assert parse_yaml(BASE, "base")["a"]["c"] == {"x": 1, "y": [1, 2], "z": 3}
