"""Which episodes each stage reads: the seed ranges are disjoint, and only the stages that report
test results read the test split (nodeil.evaluate.seeds). No fit and no choice of budget,
checkpoint or departure may see a test episode: this is the reviewer's first question."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
import yaml

from nodeil.evaluate.seeds import (
    CURVE_SEED_BASE,
    FRESH_SEED_BASE,
    RANGE_WIDTH,
    VALIDATE_SEED_BASE,
    candidate_seeds,
)
from nodeil.methods.bco import FRESH_SEED_BASE as BCO_SEED_BASE

ROOT = Path(__file__).resolve().parents[1]

#: (file, function) pairs that index a split's "test" list, and why each may
TEST_SPLIT_READERS = {
    ("stages/evaluate.py", "main"): "Table II / III: every method on the test episodes",
    ("stages/ablate.py", "main"): "Table V: the ablations on the test episodes",
    ("stages/sweep.py", "main"): "Fig. 5: the data-efficiency points on the test episodes",
    ("stages/skill_eval.py", "main"): "skill-only success from the expert's states of test episodes",
    ("stages/register.py", "check_frame"): "the registered model must act bit for bit as the policy (no choice)",
    ("nodeil/methods/gp_il.py", "table4"): "Table IV's open-loop errors on the test demos (reported only)",
}
#: stages that read the metrics of a test-split reader: they report, they never choose
TEST_METRICS_READERS = {"videos", "report"}


def _test_split_reads(path: Path) -> list[str]:
    """The functions of ``path`` that subscript ``["test"]``, call ``.get("test")`` or pass "test" as
    an argument (``_windows(demos, bounds, splits, members, N, "hold", "test")``: a split by name)."""
    tree = ast.parse(path.read_text())
    found = []
    for fn in (n for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))):
        for node in ast.walk(fn):
            key = None
            if isinstance(node, ast.Subscript) and isinstance(node.slice, ast.Constant):
                key = node.slice.value
            elif isinstance(node, ast.Call):
                key = next((a.value for a in node.args if isinstance(a, ast.Constant) and a.value == "test"), None)
            if key == "test":
                found.append(fn.name)
                break
    return found


def test_only_the_reporting_stages_read_the_test_split():
    """Every place in stages/ and nodeil/ that reads a split's test list is one of TEST_SPLIT_READERS
    (a new one fails here until someone says why it may), and each listed reader still does."""
    seen = {(str(p.relative_to(ROOT)), fn) for p in sorted([*ROOT.glob("stages/*.py"), *ROOT.glob("nodeil/**/*.py")])
            for fn in _test_split_reads(p)}
    # nested functions show as themselves and their enclosing function: keep the outermost listed one
    assert seen - set(TEST_SPLIT_READERS) == set(), ("new readers of the test split: "
                                                     + str(sorted(seen - set(TEST_SPLIT_READERS))))
    assert set(TEST_SPLIT_READERS) - seen == set(), ("listed readers that no longer read it: "
                                                     + str(sorted(set(TEST_SPLIT_READERS) - seen)))


def test_no_fit_or_choice_stage_depends_on_test_results():
    """The stages that fit models or choose (dynamics, control, baseline, gp_il's fit, curves' budgets,
    validate) never depend on a test-split reader's metrics; only videos and report read them."""
    stages = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    readers = {Path(f).stem for f, _ in TEST_SPLIT_READERS if f.startswith("stages/")}
    produced = {s: [k for entry in stages[s].get("do", stages[s]).get(kind, [])
                    for k in (entry if isinstance(entry, dict) else [entry])]
                for s in stages for kind in ("metrics", "plots")}
    test_metrics = {f for s in readers for f in produced.get(s, [])}
    dependents = set()
    for name, st in stages.items():
        deps = st.get("do", st).get("deps", [])
        if any(d in test_metrics or d == "metrics" for d in deps):
            dependents.add(name)
    assert dependents == TEST_METRICS_READERS, dependents
    for choosing in ("dynamics", "control", "baseline", "gp_il", "curves", "validate", "fresh"):
        assert choosing not in readers | dependents


def test_validate_and_fresh_read_no_test_seed():
    """The validate stage rolls out validation demos and its own fresh seeds; the fresh stage its own."""
    for stage in ("validate", "fresh", "curves"):
        assert _test_split_reads(ROOT / "stages" / f"{stage}.py") == []
    src = (ROOT / "stages" / "validate.py").read_text()
    assert 's["val"]' in src and "VALIDATE_SEED_BASE" in src
    assert "FRESH_SEED_BASE" in (ROOT / "stages" / "fresh.py").read_text()


@pytest.mark.parametrize("base_seed", [0, 1, 7, 999])
def test_seed_ranges_are_disjoint(base_seed):
    """Demos, BCO's exploration, the curves', validate's and fresh's seeds never meet for one base.seed."""
    demos = set(range(1000 + 100_000 * base_seed, 1000 + 100_000 * base_seed + 10_000))  # attempts << 10000
    ranges = {name: set(candidate_seeds(b, base_seed, RANGE_WIDTH)) for name, b in
              (("curves", CURVE_SEED_BASE), ("validate", VALIDATE_SEED_BASE), ("fresh", FRESH_SEED_BASE))}
    ranges["bco"] = {BCO_SEED_BASE + 10_000 * base_seed + i for i in range(RANGE_WIDTH)}
    ranges["demos"] = demos
    names = sorted(ranges)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            assert not ranges[a] & ranges[b], (a, b)


def test_a_base_seed_past_the_ranges_is_refused():
    with pytest.raises(ValueError, match="base.seed=1000"):
        candidate_seeds(VALIDATE_SEED_BASE, 1000, 1)
