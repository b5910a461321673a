"""Package structure: the task adapters (and what the simulator-free stages import with them) must
not import mani_skill or SAPIEN; only nodeil.envs (imported by ``Task.make_env``) does.

Why: importing ManiSkill costs each stage ~3 s, and most stages (segment, dynamics, control, the
baselines that do not simulate, report) never make an env. A top-level import in a task module, in
nodeil.tasks.geometry or in a state-feedback expert would bring that cost back silently."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

_WITHOUT_SIMULATOR = """
import sys
import nodeil.tasks as t
tasks = [t.get_task(n) for n in t.task_names()]
for task in tasks:
    task.state_dim, task.goal_dim  # goal() on a state, no env
import nodeil.data.demos, nodeil.data.features, nodeil.data.segment, nodeil.data.windows
import nodeil.experts.collect, nodeil.experts.feedback, nodeil.experts.recording
from nodeil.experts.feedback import feedback_expert, feedback_tasks
for task in tasks:
    if task.name in feedback_tasks():
        feedback_expert(task)  # the state-feedback expert's module
bad = sorted(m for m in sys.modules if m.split(".")[0] in ("mani_skill", "sapien") or m.startswith("nodeil.envs"))
def origin(v):
    name = v.__name__ if isinstance(v, type(sys)) else getattr(v, "__module__", None)
    return name.split(".")[0] if isinstance(name, str) else ""
# the likely culprits: nodeil modules holding a simulator module, class, function or object at top level
holders = sorted(name for name, mod in list(sys.modules.items()) if name.startswith("nodeil")
                 and any(origin(v) in ("mani_skill", "sapien") for v in vars(mod).values()))
assert not bad, (f"nodeil modules holding simulator names at top level: {holders}; imported without "
                 f"making an env ({len(bad)} modules): {', '.join(bad[:20])}{' ...' if len(bad) > 20 else ''}")
"""


def test_tasks_and_data_import_without_the_simulator():
    r = subprocess.run([sys.executable, "-c", _WITHOUT_SIMULATOR], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]


def test_envs_register_every_tasks_env_id():
    """nodeil.envs registers the env id of every task (what make_env passes to gym.make)."""
    code = """
import gymnasium as gym
import nodeil.envs
from nodeil.tasks import get_task, task_names
missing = [get_task(n).env_id for n in task_names() if get_task(n).env_id not in gym.registry]
assert not missing, missing
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]


def test_every_stage_declares_params_by_key_and_they_resolve():
    """A per-task stage never declares the whole base section (nor base.tasks / torch_threads /
    profile): adding a task or changing the thread count must not rerun the other tasks' stages.
    Every declared key exists in the schema, so begin() logs and hashes exactly what DVC tracks."""
    import yaml

    from nodeil.pipeline.stage import declared_params, select_params
    from nodeil.registries import load_params

    stages = yaml.safe_load(open("dvc.yaml"))["stages"]
    p = load_params("params.yaml")
    for name, body in stages.items():
        if name == "params_check":  # tracks the whole file: it checks every key (test_params_check_comes_first)
            continue
        # a matrix stage (baseline: task x method) declares its method's section as ${item.method}
        items = [{"method": m} for m in p.baseline.methods] if "matrix" in body else [None]
        for item in items:
            keys = declared_params(name, item=item)
            assert keys, name
            values = select_params(p, keys)  # raises AttributeError on a key the schema lacks
            assert set(values) == set(keys)
            if "foreach" in body or "matrix" in body:  # per-task
                assert not {"base", "base.tasks", "base.torch_threads", "base.profile"} & set(keys), (name, keys)
    with pytest.raises(KeyError, match=r"\$\{item.method\}"):  # a matrix stage's keys need its item
        declared_params("baseline")


def test_params_check_comes_first():
    """DVC deletes a stage's outputs before it runs its command: the params_check stage, which tracks
    the whole params file, is upstream of every other stage, so a bad key stops dvc repro before any
    output is gone (the pipeline test misspells a key and finds git status clean)."""
    import yaml

    stages = yaml.safe_load(open("dvc.yaml"))["stages"]
    assert stages["params_check"]["params"] == [{"params.yaml": None}]
    assert stages["params_check"]["outs"] == [{"artifacts/params_check.txt": {"persist": True}}]
    for name, stage in stages.items():
        if name != "params_check":
            assert "artifacts/params_check.txt" in stage.get("do", stage)["deps"], name


def test_only_register_and_report_lose_the_run_cache():
    """DVC keeps a stage's run in its run cache (and restores it without running when its deps and
    params come back) only if every output it does not cache is a metric or a plot. A git-tracked
    CSV or PNG declared as a plain ``outs:`` entry silently turned that off for demos, evaluate,
    videos, ablate, curves and sweep (a reverted edit reran them). Only register and report, which
    take seconds, may keep a plain uncached output, and only params_check (seconds) a persistent
    one (DVC keeps those out of the run cache too); the pipeline test checks the restore itself."""
    import yaml

    stages = yaml.safe_load(open("dvc.yaml"))["stages"]
    plain_uncached = {name: [path for out in body.get("outs", []) if isinstance(out, dict)
                             for path, spec in out.items() if spec and spec.get("cache") is False]
                      for name, stage in stages.items() for body in [stage.get("do", stage)]}
    assert {name for name, paths in plain_uncached.items() if paths} == {"register", "report"}, plain_uncached
    persistent = {name for name, stage in stages.items() for out in stage.get("do", stage).get("outs", [])
                  if isinstance(out, dict) and any(spec and spec.get("persist") for spec in out.values())}
    assert persistent == {"params_check"}, persistent


def _nodeil_imports() -> dict[str, set[str]]:
    """Every nodeil module and the nodeil modules it imports anywhere in its body (function-level
    imports included: a lazy import is still a dependency, and a circle through one is a layering
    error waiting for the day someone moves it to the top)."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    files = {}
    for f in (root / "nodeil").rglob("*.py"):
        parts = f.relative_to(root).with_suffix("").parts
        files[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = f

    def owner(name: str) -> str | None:  # the module (or package) that defines ``name``
        while name and name not in files:
            name = name.rpartition(".")[0]
        return name or None

    graph = {}
    for mod, f in files.items():
        package = mod if f.name == "__init__.py" else mod.rpartition(".")[0]
        deps = set()
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Import):
                deps |= {owner(a.name) for a in node.names if a.name.startswith("nodeil")}
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(up + ([node.module] if node.module else []))
                if base.startswith("nodeil"):
                    deps |= {owner(f"{base}.{a.name}") if f"{base}.{a.name}" in files else owner(base)
                             for a in node.names}
        graph[mod] = deps - {mod, None}
    return graph


def test_no_import_circles():
    """No nodeil module imports (at any depth, lazily or not) a module that imports it back."""
    graph = _nodeil_imports()
    assert {"nodeil.config", "nodeil.methods", "nodeil.tasks", "nodeil.tasks.base"} <= set(graph)
    assert "nodeil.methods" in graph["nodeil.pipeline.timings"]  # the walk sees function-level imports
    # the registry imports its method modules with importlib (invisible to this walk), so none of
    # them may import the registry: that would be a circle the walk cannot see
    back = sorted(m for m in graph if m.startswith("nodeil.methods.") and "nodeil.methods" in graph[m])
    assert not back, f"method modules importing the registry nodeil.methods: {back}"
    # likewise nodeil.experts.feedback imports the state-feedback experts (*_feedback) by scanning its
    # package: none of them may reach it, at any depth
    experts = sorted(m for m in graph if m.startswith("nodeil.experts.") and m.endswith("_feedback"))
    assert experts, "no state-feedback expert modules found"
    reach = {m: _reachable(graph, m) for m in experts}
    back = sorted(m for m in experts if "nodeil.experts.feedback" in reach[m])
    assert not back, f"state-feedback experts importing (at some depth) their registry nodeil.experts.feedback: {back}"

    def path(src: str, dst: str) -> list[str] | None:  # a shortest import chain src -> ... -> dst
        prev, frontier = {src: src}, [src]
        while frontier:
            nxt = []
            for v in frontier:
                for w in sorted(graph[v]):
                    if w not in prev:
                        prev[w] = v
                        nxt.append(w)
            frontier = nxt
            if dst in prev:
                chain = [dst]
                while chain[-1] != src:
                    chain.append(prev[chain[-1]])
                return chain[::-1]
        return None

    circles = [" -> ".join([m, *back]) for m in sorted(graph) for dep in sorted(graph[m])
               if (back := path(dep, m))]
    assert not circles, "import circles:\n" + "\n".join(circles[:10])


def test_layout_plumbing_in_pipeline_experiments_above_it():
    """nodeil's top level holds only the params schema and the registries' check; the plumbing
    (stage set-up, tracking, pools, lanes, timings, io, profiles) is nodeil.pipeline, the steps
    beyond one fit and one evaluation (curves, sweep, ladder, ManiSkill export, videos) are
    nodeil.experiments, and nothing below them imports an experiment directly: only the report (which
    reads their metrics), the registries' check (the ladder's rung names) and the experiments
    themselves (the plumbing reaches the rung names through the registries' check)."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "nodeil"
    assert sorted(f.name for f in root.glob("*.py")) == ["__init__.py", "config.py", "registries.py"]
    graph = _nodeil_imports()
    assert {"nodeil.pipeline.stage", "nodeil.pipeline.pool", "nodeil.experiments.videos"} <= set(graph)
    allowed = ("nodeil.experiments", "nodeil.report", "nodeil.registries")
    up = sorted(f"{m} -> {d}" for m in graph if not m.startswith(allowed)
                for d in graph[m] if d.startswith("nodeil.experiments"))
    assert not up, f"modules below the experiments importing one: {up}"
    videos = sorted(f.relative_to(root).as_posix() for f in root.rglob("*.py") if "video" in f.name)
    assert videos == ["experiments/videos.py"], videos  # one video module


def _reachable(graph: dict[str, set[str]], src: str) -> set[str]:
    """Every module ``src`` imports at some depth."""
    seen, todo = set(), [src]
    while todo:
        for dep in graph[todo.pop()]:
            if dep not in seen:
                seen.add(dep)
                todo.append(dep)
    return seen


def _task_modules() -> dict[str, ast.Module]:
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    return {".".join(f.relative_to(root).with_suffix("").parts): ast.parse(f.read_text())
            for f in sorted((root / "nodeil" / "tasks").glob("*.py"))}


def test_tasks_own_their_rules_and_import_no_expert():
    """The task layer sits below the experts and the envs: no module under nodeil/tasks imports
    nodeil.experts (at any depth, lazily or not) or nodeil.envs at top level, and none imports a
    module by a name string (only the package's own discovery of nodeil.tasks.<task>). The rules
    segmentation and rollouts read (grasp checks, skill entry / exit rules) are functions of the
    task's own module."""
    graph = _nodeil_imports()
    tasks = sorted(m for m in graph if m == "nodeil.tasks" or m.startswith("nodeil.tasks."))
    assert "nodeil.tasks.peg_insertion" in tasks
    for mod in tasks:
        up = sorted(d for d in _reachable(graph, mod) if d.startswith("nodeil.experts"))
        assert not up, f"{mod} imports (at some depth) {up}: tasks never import their experts"
    for mod, tree in _task_modules().items():
        top = [n for n in tree.body if isinstance(n, ast.Import | ast.ImportFrom)]
        names = [a.name for n in top if isinstance(n, ast.Import) for a in n.names]
        names += [n.module or "" for n in top if isinstance(n, ast.ImportFrom)]
        assert not [n for n in names if n.startswith("nodeil.envs")], f"{mod} imports nodeil.envs at top level"
        calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call)
                 and getattr(n.func, "attr", getattr(n.func, "id", None)) in ("import_module", "__import__")]
        if mod == "nodeil.tasks.__init__":  # the package finds its own task modules
            assert calls and all(isinstance(c.args[0], ast.JoinedStr) and c.args[0].values[0].value == "nodeil.tasks."
                                 for c in calls), ast.dump(calls[0]) if calls else mod
        else:
            assert not calls, f"{mod} imports a module by a name string"

    from nodeil.tasks import get_task, task_names
    from nodeil.tasks.base import Task

    for name in task_names():
        task = get_task(name)
        module = type(task).__module__
        rules = {**task.entry_rules, **task.exit_rules}
        assert set(rules) <= set(task.skills[3:]), (name, sorted(rules))  # skills after reach_target
        for skill, rule in rules.items():
            assert callable(rule) and rule.__module__ == module, (name, skill, rule)
        if task.segmentation_rule == "gripper":  # the grasp checks are the task's own
            for check in ("holding", "empty_grasp"):
                assert getattr(type(task), check) is not getattr(Task, check), (name, check)
                assert getattr(type(task), check).__module__ == module, (name, check)


def test_state_feedback_experts_import_their_tasks_rules():
    """Every state-feedback expert (nodeil.experts.<name>_feedback) names its task (``TASK``), imports
    that task's module, and uses the task's rules and geometry as they are there (the same function
    objects, not copies), and the registry finds each of them."""
    import importlib
    import inspect
    from pathlib import Path

    from nodeil.experts.feedback import feedback_expert, feedback_tasks
    from nodeil.tasks import get_task, task_names

    graph = _nodeil_imports()
    root = Path(__file__).resolve().parents[1]
    found = sorted(f.stem for f in (root / "nodeil" / "experts").glob("*_feedback.py"))
    assert len(found) == len(feedback_tasks()) >= 5, (found, feedback_tasks())
    assert set(feedback_tasks()) <= set(task_names())
    for stem in found:
        expert = importlib.import_module(f"nodeil.experts.{stem}")
        task_module = importlib.import_module(expert.TASK.__module__)
        assert task_module.__name__ in graph[expert.__name__], f"{stem} does not import its task's module"
        assert feedback_expert(get_task(expert.TASK.name)) is expert
        shared = [name for name, f in vars(task_module).items()
                  if inspect.isfunction(f) and f.__module__ == task_module.__name__ and hasattr(expert, name)]
        for name in shared:
            assert getattr(expert, name) is getattr(task_module, name), f"{stem}.{name} shadows the task's own"
        for rule in {**expert.TASK.entry_rules, **expert.TASK.exit_rules}.values():
            assert rule.__module__ == task_module.__name__


def test_a_stage_depends_on_the_experts_exactly_when_it_imports_them():
    """dvc.yaml lists nodeil/experts in a stage's deps if and only if the stage's script reaches a
    module of nodeil.experts (at any depth, function-level imports included): an expert edit reruns
    what runs an expert, and only that (the segment stage reads the tasks' rules, not the experts)."""
    import yaml

    graph = _nodeil_imports()
    stages = yaml.safe_load(open("dvc.yaml"))["stages"]
    wrong = {}
    for name, stage in stages.items():
        body = stage.get("do", stage)
        script = body["cmd"].split(" -m ")[1].split()[0]  # python -m stages.<name> ... / nodeil.<module>
        tree = ast.parse(open(script.replace(".", "/") + ".py").read())
        direct = {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
        direct |= {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
        reach = set()
        for mod in direct:
            while mod and mod not in graph:
                mod = mod.rpartition(".")[0]
            if mod.startswith("nodeil"):
                reach |= {mod} | _reachable(graph, mod)
        imports = any(m.startswith("nodeil.experts") for m in reach)
        if imports != ("nodeil/experts" in body["deps"]):
            wrong[name] = "imports nodeil.experts, not a dep" if imports else "lists nodeil/experts, never imports it"
    assert not wrong, wrong


def test_config_imports_no_other_nodeil_module():
    """The schema is the bottom layer: every module may import it, so it imports none of them."""
    assert _nodeil_imports()["nodeil.config"] == set()


def _declared(body: dict) -> list[str]:
    return [k if isinstance(k, str) else next(iter(k)) for k in body.get("params", [])]


def _covered(key: str, declared: set[str]) -> bool:
    """``key`` is tracked by ``declared``: itself or a section above it."""
    parts = key.split(".")
    return any(".".join(parts[:i]) in declared for i in range(1, len(parts) + 1))


def _minimal(keys: set[str]) -> set[str]:
    """``keys`` without those a section in it already covers."""
    return {k for k in keys if not _covered(k, keys - {k})}


def _method_keys(m, step=None) -> set[str]:
    """What a fit of record ``m`` reads (one step's, or its whole fit's), budgets.factor_per_task included."""
    keys = set(step.reads if step is not None else m.keys())
    return keys | ({"budgets"} if m.budget is not None else set())


def test_dvc_params_of_the_stages_that_fit_methods_follow_the_records():
    """A method's section edit reruns exactly the stages that fit it (DVC cannot read a params list
    from params.yaml, so dvc.yaml lists them and this test compares them with the records): each
    record's own fit steps (Method.steps: NODE-IL's dynamics and control, GP-IL's gp_il) declare
    base.seed and their step's reads, exactly; the task x method matrix (baseline) declares its
    method's section as ${item.method} and every other key a matrix method reads; the curves (every
    method with a budget), the sweep (every method, and the studied one w/o dynamics), ablate and
    ladder (the studied method) cover their methods' keys and declare no method section they do not fit."""
    import yaml

    from nodeil.methods import get_method, matrix_methods, method_names, method_sections, studied

    stages = yaml.safe_load(open("dvc.yaml"))["stages"]
    records = [get_method(n) for n in method_names()]
    problems = []
    for m in records:
        for step in m.fit_steps():
            if step.matrix:
                continue
            want = {"base.seed"} | _method_keys(m, step)
            got = set(_declared(stages.get(step.name, {}).get("do", {})))
            if got != want:
                problems.append(f"stage {step.name} (fit step of {m.name}) must declare params {sorted(want)}, "
                                f"declares {sorted(got)}")
    matrix = [get_method(n) for n in matrix_methods()]
    want = {"base.seed", "${item.method}"} | _minimal(set().union(*(_method_keys(m) - {m.name} for m in matrix)))
    got = set(_declared(stages["baseline"]))
    if got != want:
        problems.append(f"stage baseline must declare params {sorted(want)}, declares {sorted(got)}")
    method_like = set(method_sections()) | {"inputs", "budgets"}
    s = studied()
    fitted = {"curves": [(m, None) for m in records if m.budget is not None],
              "sweep": [(m, None) for m in records],
              "ablate": [], "ladder": [(s, None)]}
    extra = {"sweep": set(s.without_dynamics_reads), "ablate": set(s.without_dynamics_reads), "curves": set(),
             "ladder": set()}
    for name, methods in fitted.items():
        need = set().union(extra[name], *(_method_keys(m) for m, _ in methods))
        got = set(_declared(stages[name]["do"]))
        missing = sorted(k for k in need if not _covered(k, got))
        stale = sorted(k for k in got if k.split(".")[0] in method_like and not any(_covered(n, {k}) or _covered(k, {n})
                                                                                   for n in need))
        if missing or stale:
            problems.append(f"stage {name}: add params {missing} (read by the methods it fits), remove {stale} "
                            f"(no method it fits reads them)")
    for m in records:  # factor 1 of each curve is the fit stage's own model and metrics
        if m.budget is None:
            continue
        deps = set(stages["curves"]["do"]["deps"])
        for path in [*map(str, m.artifact_paths(Path("artifacts/${item}")).values()),
                     f"metrics/${{item}}/{m.fit_steps()[-1].name}.json"]:
            if path not in deps:
                problems.append(f"stage curves: add dep {path} ({m.name}'s model, its curve's factor 1)")
    assert not problems, "dvc.yaml and the method records disagree:\n" + "\n".join(problems)
