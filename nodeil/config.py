"""The one typed schema of ``params.yaml``.

Every section is a frozen dataclass. ``load_params`` rejects unknown keys, wrong types and
out-of-range values *before any work starts*, naming the dotted key, the bad value and what is
allowed; ``nodeil.registries.check_names`` then checks the task and method names against the
registries (every stage runs both in ``nodeil.pipeline.stage.begin``). This module imports nothing else
of nodeil: every other module may import it. Field docstrings live in ``metadata["help"]`` so the
schema documents itself (``python -m nodeil.registries`` prints it, method sections included).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, get_args, get_origin, get_type_hints


class ParamsError(ValueError):
    """A params.yaml problem, with the dotted key path in the message."""


def option(default: Any, help: str, *, lo: float | None = None, hi: float | None = None,
           lo_open: bool = False, hi_open: bool = False, follows: str | None = None) -> Any:
    """A params key: its default, its help (the schema docs) and its range (a mapping's values are
    checked one by one). ``follows``: not a key of its own but a copy of the named key ("inputs.goal"),
    filled in when the params are loaded, for a config object a fit stores whole (NODE-IL's
    checkpoints keep ``control.goal`` in their config); params.yaml may not set it."""
    meta = {"help": help, "lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open, "follows": follows}
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: default.copy(), metadata=meta)
    return field(default=default, metadata=meta)


_f = option  # the schema's shorthand; method modules import ``option`` for their sections


def replace_path(obj: Any, dotted: str, value: Any) -> Any:
    """Frozen dataclass ``obj`` with the field at ``dotted`` (e.g. ``optim.iterations``) set to ``value``."""
    head, _, rest = dotted.partition(".")
    return dataclasses.replace(obj, **{head: replace_path(getattr(obj, head), rest, value) if rest else value})


def with_task_entries(cfg: Any, task_name: str, tables: dict[str, str]) -> Any:
    """``cfg`` with each ``<table>`` that names ``task_name`` ({task: value}, e.g. ``action_weight_per_task``)
    applied to the field it stands for (``tables``: table name -> dotted field path)."""
    for table, field_path in tables.items():
        entries = getattr(cfg, table)
        if task_name in entries:
            cfg = replace_path(cfg, field_path, entries[task_name])
    return cfg


SolverName = Literal["dopri5", "rk4", "euler", "midpoint", "bosh3"]


@dataclass(frozen=True)
class SolverConfig:
    method: SolverName = _f("midpoint", "ODE solver (torchdiffeq name). Paper: dopri5. Default: the fastest within "
                            "10 % of dopri5's held-out error (benchmarks/bench_node.py)")
    steps_per_interval: int = _f(1, "fixed-step solvers: steps per control interval", lo=1)
    rtol: float = _f(1e-3, "adaptive solvers: relative tolerance (paper 1e-3)", lo=0, lo_open=True)
    atol: float = _f(1e-3, "adaptive solvers: absolute tolerance (paper 1e-3)", lo=0, lo_open=True)
    adjoint: bool = _f(False, "backpropagate with the adjoint method (paper: true)")
    max_num_steps: int = _f(2000, "adaptive solvers: step budget per solve before the stage fails", lo=1)
    dtype: Literal["float32", "float64"] = _f("float32", "the model's weights and ODE state (inputs are cast in, "
                                              "outputs back); float64: ~2x slower here (benchmarks/bench_node.py)")


@dataclass(frozen=True)
class OptimConfig:
    optimizer: Literal["rmsprop", "adam"] = _f("rmsprop", "optimizer (Table I: RMSProp)")
    lr: float = _f(1e-3, "learning rate (Table I: 1e-3)", lo=0, lo_open=True)
    lr_schedule: Literal["step", "cosine", "constant"] = _f("step", "step = Table I's x0.1 per lr_decay_every "
                                                            "iterations")
    lr_decay_every: int = _f(1000, "step schedule: iterations between decays (Table I: 100 epochs)", lo=1)
    lr_decay_factor: float = _f(0.1, "step schedule: decay factor (Table I: 0.1)", lo=0, hi=1, lo_open=True)
    weight_decay: float = _f(1e-4, "weight decay (Table I: 1e-4)", lo=0)
    batch_size: int = _f(16, "windows per model per iteration (Table I: 16)", lo=1)
    iterations: int = _f(10000, "training iterations (Table I: 10k)", lo=1)
    grad_clip: float = _f(0.0, "global gradient-norm clip; 0 disables", lo=0)
    val_every: int = _f(100, "iterations between validation passes (best checkpoint kept)", lo=1)


@dataclass(frozen=True)
class BaseConfig:
    profile: str = _f("default", "name of the params profile (reported beside every number)")
    # numpy and torch both take it
    seed: int = _f(0, "master seed: splits, training, evaluation noise", lo=0, hi=2**31 - 1)
    tasks: list[str] = _f(["peg_insertion"], "tasks to run (see nodeil.tasks.task_names())")
    n_splits: int = _f(5, "random train/test splits (paper: 5)", lo=1)
    train_fraction: float = _f(0.7, "train share of the demos in each split (paper: 0.7)", lo=0, hi=1, lo_open=True,
                               hi_open=True)
    val_fraction: float = _f(0.15, "share of each split's *train* demos held out for checkpoint selection", lo=0, hi=1,
                             hi_open=True)
    torch_threads: int = _f(1, "torch intra-op threads per process (1 is fastest for these sizes here)", lo=1)


@dataclass(frozen=True)
class RLConfig:
    algo: Literal["sac", "ppo"] = _f("sac", "stable-baselines3 algorithm")
    total_timesteps: int = _f(20000, "environment steps of RL training", lo=1)
    control_mode: Literal["pd_ee_delta_pose", "pd_joint_delta_pos"] = _f("pd_ee_delta_pose", "RL action space")
    max_episode_steps: int = _f(100, "RL episode length", lo=1)
    learning_starts: int = _f(1000, "SAC: steps before updates start", lo=0)


@dataclass(frozen=True)
class ExpertConfig:
    source: Literal["feedback", "planner", "rl"] = _f("feedback", "feedback = the task's state-feedback expert (u a "
                                                      "function of x, run in pd_ee_pose; nodeil.experts.feedback); "
                                                      "planner = the time-scripted privileged planner; rl = SB3 policy")
    check_episodes: int = _f(10, "episodes the expert stage runs to measure the expert's success rate", lo=1)
    min_success_rate: float = _f(0.3, "demos fail loudly if the expert's measured success is below this", lo=0, hi=1)
    rl: RLConfig = field(default_factory=RLConfig, metadata={"help": "the SB3 RL expert"})


@dataclass(frozen=True)
class DemosConfig:
    n_demos: int = _f(100, "successful demonstrations per task (paper: 100)", lo=2)
    max_attempts: int = _f(400, "expert episodes tried at most before the stage fails", lo=1)
    max_episode_steps: int = _f(600, "step limit of one expert episode", lo=1)
    action_noise: float = _f(0.0, "feedback expert: std (m) of Gaussian noise on the executed TCP target while the "
                             "recorded action stays the expert's (DART: demos show how to steer back); 0 = paper", lo=0)
    action_noise_per_task: dict[str, float] = _f({}, "action_noise for the named tasks instead of the common one "
                                                 "(task: std in m)")
    rotation_noise: float = _f(0.0, "feedback expert: std (degrees, per axis of a world-frame rotation vector) of "
                               "Gaussian noise on the executed TCP target's orientation, the recorded action again "
                               "the expert's (DART for orientation); 0 = paper", lo=0)
    rotation_noise_per_task: dict[str, float] = _f({}, "rotation_noise for the named tasks instead of the common one "
                                                   "(task: std in degrees)")
    tail_steps: int = _f(8, "feedback expert, tasks whose last skill is a release (Kits Assembling): steps recorded "
                         "past the first success, so the release skill is shown (it would be one step long)", lo=0)
    workers: int = _f(1, "feedback expert: processes collecting episodes side by side (reruns with the same value are "
                      "identical)", lo=1)

    def for_task(self, task_name: str) -> DemosConfig:
        """This config with the task's own entries (action_noise_per_task, rotation_noise_per_task) applied."""
        return with_task_entries(self, task_name, {"action_noise_per_task": "action_noise",
                                                   "rotation_noise_per_task": "rotation_noise"})


@dataclass(frozen=True)
class ManiSkillConfig:
    replay_check: int = _f(3, "demos the maniskill stage replays with ManiSkill's own replay tool, by actions and by "
                              "env states, and reports in its metrics; 0 = none", lo=0)
    max_demos: int = _f(0, "demos the maniskill stage exports, the first ones (0 = all): it re-runs every exported "
                           "episode, about as long as collecting it", lo=0)


@dataclass(frozen=True)
class SegmentConfig:
    gripper_settle_tol: float = _f(2e-4, "gripper rule: a grasp ends when the finger opening moves less than this "
                                   "(m/step)", lo=0, lo_open=True)
    distance_threshold: float = _f(0.02, "distance rule: a skill ends within this TCP-to-target distance (m)", lo=0,
                                   lo_open=True)
    min_segment_steps: int = _f(2, "segments shorter than this are an error (bad demo)", lo=1)


@dataclass(frozen=True)
class InputsConfig:
    """What every method's policy is conditioned on, declared once for all of them (issue 28: the same
    inputs for every method). Every method's record reads this section: its fit takes the task with
    this goal (``nodeil.methods.method_inputs``) and its model records the goal it was fit on."""

    goal: Literal["derived", "paper"] = _f("derived", "the skill goal g every policy sees: derived = the TCP target "
                                           "the task derives from its object and target (Task.goal); paper = the "
                                           "object's or target's own pose (Task.paper_goal_parts)")


@dataclass(frozen=True)
class EvaluateConfig:
    methods: list[str] = _f(["node_il"], "methods to evaluate (registry names)")
    max_steps_factor: float = _f(1.5, "episode step limit = this x the longest demo", lo=1)
    video_episodes: int = _f(1, "rollout videos rendered per task (split 0's first test episodes)", lo=0)
    workers: int = _f(2, "parallel evaluation processes (one torch thread each)", lo=1)
    switch_signal: Literal["first_action", "plan_majority"] = _f("first_action", "reach hands over to grasp when u_0 "
                                                                 "closes the gripper (first_action, paper) or when "
                                                                 "most of the plan's N commands close it "
                                                                 "(plan_majority: u_0's close is a 1-step event the "
                                                                 "regression blurs)")
    switch_patience: int = _f(1, "closed-gripper commands in a row before the policy hands reach over to grasp "
                              "(1 = paper's rule)", lo=1)
    stall_steps: int = _f(0, "end an episode as failed once the TCP and fingers have moved < 1 mm for this many steps "
                          "(a deterministic rollout at rest stays at rest); 0 = run to the step limit", lo=0)
    max_tcp_step: float = _f(0.0, "safety clamp: a commanded TCP target at most this far (m) from the current TCP; "
                             "0 = off (paper)", lo=0)
    episodes_per_split: int = _f(0, "test episodes evaluated per split (the first of each split's test list; 0 = all, "
                                 "the paper's protocol); evaluate and ablate", lo=0)


@dataclass(frozen=True)
class VideosConfig:
    """Rollout videos of every method (stage videos, nodeil.experiments.videos): per method, a success and a
    failure of the evaluate stage's test episodes where it had both, and a contact sheet."""

    methods: list[str] = _f(["node_il"], "methods filmed (a subset of evaluate.methods)")
    max_frames: int = _f(120, "frames per video at most: the rollout is filmed every ceil(step limit / max_frames) "
                         "env steps, plus its last state, so an episode that runs to the limit still fits", lo=2)
    sheet_frames: int = _f(6, "frames of each video on the task's contact sheet (metrics/<task>/videos.png)", lo=1)


@dataclass(frozen=True)
class AblateConfig:
    tasks: list[str] = _f(["peg_insertion", "kits_assembling"], "tasks ablated (a subset of base.tasks; paper Table V: "
                          "Peg Insertion, Kits Assembling)")
    noise_sigmas: list[float] = _f([0.1, 0.2, 0.3, 0.4, 0.5], "std of Gaussian noise on the standardised observed "
                                   "state (paper: 0.1..0.5)")
    splits: int = _f(5, "ablate on the first this-many splits", lo=1)
    without_dynamics: bool = _f(True, "also train/evaluate NODE-IL without Dynamic-NODE")
    episodes_per_split: int = _f(0, "test episodes per ablated split (the first of evaluate's); "
                                 "0 = evaluate.episodes_per_split", lo=0)


@dataclass(frozen=True)
class ValidateConfig:
    """Closed-loop validation (stage validate, nodeil.evaluate.seeds): each split's policies on its
    validation demos' initial states and on fresh expert-solved seeds in no split; never a test
    seed. Every tuned departure of the default profile is chosen on these rollouts."""

    methods: list[str] = _f(["node_il"], "methods validated (a subset of evaluate.methods; the baselines' budgets are "
                            "chosen by the curves stage)")
    val_demo_episodes: int = _f(0, "validation demos rolled out per split (the first of each split's val list; "
                                "0 = all)", lo=0)
    fresh_episodes: int = _f(5, "fresh expert-solved seeds (in no split) rolled out by every split's policy; "
                             "0 = none", lo=0)


@dataclass(frozen=True)
class FreshConfig:
    """Table II beyond the demo seeds (stage fresh): each split's policy on fresh expert-solved
    initial states that are in no split, no demo and neither the validate nor the curves stage's
    seeds; reported beside Table II, never used for a choice."""

    methods: list[str] = _f(["node_il"], "methods rolled out (a subset of evaluate.methods)")
    episodes_per_split: int = _f(10, "fresh seeds per split (distinct across splits: a task gets n_splits x this)",
                                 lo=1)


@dataclass(frozen=True)
class LadderConfig:
    """The departure ladder (stage ladder, nodeil.experiments.ladder): NODE-IL with one departure at a time set
    back to the paper's value, refit and rolled out on the validate stage's seeds (never a test seed)."""

    tasks: list[str] = _f([], "tasks laddered (a subset of base.tasks; [] = no ladder stage)")
    rungs: list[str] = _f(["without_dynamics"], "rungs run (nodeil.experiments.ladder.RUNGS: without_dynamics, "
                          "action_weight_0, ..., paper_pure)")
    splits: int = _f(3, "ladder the first this-many splits (3: the issue's protocol)", lo=1)


@dataclass(frozen=True)
class SweepConfig:
    """Data efficiency (paper Fig. 5): retrain every method on nested subsets of each split's train demos."""

    train_demos: list[int] = _f([10, 20, 30, 50, 70], "numbers of training demos per point (capped at the split's "
                                "train set; the full set is the evaluate stage's point)")
    methods: list[str] = _f(["node_il"], "methods swept (registry names)")
    splits: int = _f(5, "sweep on the first this-many splits", lo=1)
    episodes_per_split: int = _f(0, "test episodes per split per point (0 = the whole test split)", lo=0)
    without_dynamics: bool = _f(False, "also sweep NODE-IL w/o Dynamic-NODE (Table V's ablation: the same Control-NODE "
                                "fit on the demonstrated actions) at every point")


@dataclass(frozen=True)
class CurvesConfig:
    """The baselines' learning curves (nodeil.experiments.curves): success on validation episodes that no split
    tests on, against each method's budget scaled by ``factors``."""

    methods: list[str] = _f(["bc", "bco", "gail", "gp_il"], "methods whose budget curve is measured (those whose "
                            "registry record has a budget)")
    factors: list[float] = _f([0.5, 1.0, 2.0], "budgets as multiples of each method's profile budget; must hold 1.0 "
                              "(the profile's own) and one above it, which tells whether the curve flattened there")
    split: int = _f(0, "the split whose train demos every point fits on (its test demos are never used)", lo=0)
    episodes: int = _f(6, "validation episodes per point: fresh seeds, kept where the task's feedback expert "
                       "succeeds", lo=1)
    rise_tolerance: float = _f(0.1, "a profile budget is budget-limited when a larger budget gains more success than "
                               "this on the validation episodes", lo=0)


@dataclass(frozen=True)
class BudgetsConfig:
    """Per-task baseline budgets, chosen where the task's learning curve (the curves stage)
    flattens: the method's budget keys (its record's Budget, nodeil.methods) times a factor for that task.
    Every stage that fits the method (its own, curves, sweep) uses the scaled budget, and the
    curves stage's factors are multiples of it."""

    factor_per_task: dict[str, dict[str, float]] = _f({}, "{task: {method: factor}}, e.g. {excavating: {bco: 4.0}}; "
                                                      "{} = every method's section budget on every task")


@dataclass(frozen=True)
class BaselineConfig:
    """The baseline stage: a dvc matrix of task x method (``baseline@<task>-<method>``), each fitting
    one method's model for every split. A method listed here is fitted by that stage (methods whose
    record lists fit steps of their own stages are fitted there: ``Method.steps``)."""

    methods: list[str] = _f(["bc", "bco", "gail"], "methods the baseline stage fits (registry names of methods with "
                            "no fit steps of their own)")


@dataclass(frozen=True)
class Params:
    """The pipeline's sections. Each registered method adds the params sections its record declares
    (``Method.sections``: bc, bco, gail, gp_il, NODE-IL's dynamics and control, ...): ``params_type``
    builds that class from the method registry's sections (``nodeil.registries`` passes them), so
    this module needs no method by name."""

    base: BaseConfig = field(default_factory=BaseConfig)
    expert: ExpertConfig = field(default_factory=ExpertConfig)
    demos: DemosConfig = field(default_factory=DemosConfig)
    maniskill: ManiSkillConfig = field(default_factory=ManiSkillConfig)
    segment: SegmentConfig = field(default_factory=SegmentConfig)
    inputs: InputsConfig = field(default_factory=InputsConfig)
    evaluate: EvaluateConfig = field(default_factory=EvaluateConfig)
    validate: ValidateConfig = field(default_factory=ValidateConfig)
    fresh: FreshConfig = field(default_factory=FreshConfig)
    ladder: LadderConfig = field(default_factory=LadderConfig)
    videos: VideosConfig = field(default_factory=VideosConfig)
    ablate: AblateConfig = field(default_factory=AblateConfig)
    baseline: BaselineConfig = field(default_factory=BaselineConfig)
    sweep: SweepConfig = field(default_factory=SweepConfig)
    curves: CurvesConfig = field(default_factory=CurvesConfig)
    budgets: BudgetsConfig = field(default_factory=BudgetsConfig)

    if typing.TYPE_CHECKING:  # the method sections are fields of the class params_type builds
        def __getattr__(self, name: str) -> Any: ...

    def __reduce__(self) -> tuple:
        # the class params_type builds is not importable by name: pickle (the worker pools) rebuilds
        # it from the method sections' classes, which are
        extra = {f.name: (typing.cast(type, f.type).__module__, typing.cast(type, f.type).__qualname__)
                 for f in dataclasses.fields(self) if f.name not in _CORE_SECTIONS}
        return (_rebuild, (extra, to_dict(self)))


_CORE_SECTIONS = frozenset(f.name for f in dataclasses.fields(Params))


@functools.cache
def _params_class(sections: tuple[tuple[str, type], ...]) -> type[Params]:
    if not sections:
        return Params
    clash = [n for n, _ in sections if n in _CORE_SECTIONS]
    if clash:
        raise ValueError(f"method section {clash[0]!r} has the name of a pipeline section; rename the method")
    cls = dataclasses.make_dataclass("Params", [(n, c, field(default_factory=c)) for n, c in sections], bases=(Params,),
                                     frozen=True)
    cls.__module__ = __name__
    return cls


def params_type(method_sections: dict[str, type] | None = None) -> type[Params]:
    """``Params`` with one more section per entry of ``method_sections`` ({name: dataclass}; the
    registry's ``nodeil.methods.method_sections()``), the same class for the same sections."""
    return _params_class(tuple(sorted((method_sections or {}).items())))


def _rebuild(extra: dict[str, tuple[str, str]], data: dict) -> Params:
    import importlib

    sections = {name: getattr(importlib.import_module(mod), qual) for name, (mod, qual) in extra.items()}
    return _follow(_build(params_type(sections), data, ""), None)


# ---------------------------------------------------------------------------------------------
def _type_name(tp: Any) -> str:
    if get_origin(tp) is Literal:
        return "one of " + ", ".join(repr(a) for a in get_args(tp))
    if get_origin(tp) is list:
        return f"a list of {_type_name(get_args(tp)[0])}"
    if get_origin(tp) is dict:
        return f"a mapping of {_type_name(get_args(tp)[0])} to {_type_name(get_args(tp)[1])}"
    return getattr(tp, "__name__", str(tp))


def _coerce(value: Any, tp: Any, path: str) -> Any:
    origin = get_origin(tp)
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ParamsError(f"{path}: expected a mapping (section), got {value!r}")
        return _build(tp, value, path)
    if origin is Literal:
        if value not in get_args(tp):
            raise ParamsError(f"{path}: {value!r} is not allowed; allowed values: {', '.join(map(repr, get_args(tp)))}")
        return value
    if origin is list:
        if not isinstance(value, list):
            raise ParamsError(f"{path}: expected {_type_name(tp)}, got {value!r}")
        return [_coerce(v, get_args(tp)[0], f"{path}[{i}]") for i, v in enumerate(value)]
    if origin is dict:
        if not isinstance(value, dict):
            raise ParamsError(f"{path}: expected {_type_name(tp)}, got {value!r}")
        kt, vt = get_args(tp)
        return {_coerce(k, kt, path): _coerce(v, vt, f"{path}.{k}") for k, v in value.items()}
    if origin in (typing.Union, types.UnionType):
        for arg in get_args(tp):
            try:
                return _coerce(value, arg, path)
            except ParamsError:
                continue
        raise ParamsError(f"{path}: {value!r} matches none of {get_args(tp)}")
    if tp is bool:
        if not isinstance(value, bool):
            raise ParamsError(f"{path}: expected true/false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParamsError(f"{path}: expected an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParamsError(f"{path}: expected a number, got {value!r}")
        if not math.isfinite(value):  # NaN passes every range check (all comparisons are false)
            raise ParamsError(f"{path}: expected a finite number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ParamsError(f"{path}: expected a string, got {value!r}")
        return value
    return value


def _check_range(value: Any, meta: dict, path: str) -> None:
    if isinstance(value, dict):  # a per-task table: each value in the range
        for k, v in value.items():
            _check_range(v, meta, f"{path}.{k}")
        return
    lo, hi = meta.get("lo"), meta.get("hi")
    values = value if isinstance(value, list) else [value]
    for v in values:
        if not isinstance(v, (int, float)) or isinstance(v, bool):
            continue
        bad_lo = lo is not None and (v <= lo if meta.get("lo_open") else v < lo)
        bad_hi = hi is not None and (v >= hi if meta.get("hi_open") else v > hi)
        if bad_lo or bad_hi:
            lb = "(" if meta.get("lo_open") else "["
            rb = ")" if meta.get("hi_open") else "]"
            allowed = f"{lb}{'-inf' if lo is None else lo}, {'inf' if hi is None else hi}{rb}"
            raise ParamsError(f"{path}: {value!r} is out of range; allowed: {allowed}")


def _build(cls: type, data: dict, path: str) -> Any:
    hints = get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    copied = [n for n in data if n in fields and fields[n].metadata.get("follows")]
    if copied:
        where = f"{path}." if path else ""
        source = fields[copied[0]].metadata["follows"]
        raise ParamsError(f"{where}{copied[0]} is not a key of its own: it follows {source} (set that one; every "
                          "method reads it)")
    if unknown:
        where = f"{path}." if path else ""
        raise ParamsError(f"unknown key {where}{unknown[0]!r}; allowed keys{' in ' + path if path else ''}: "
                          f"{', '.join(fields)}")
    # every key must be given: a key deleted from params.yaml used to take the schema's default
    # silently (often the paper's value, not the profile's), so the run was not what the file said
    missing = [n for n, f in fields.items()
               if n not in data and not f.metadata.get("optional") and not f.metadata.get("follows")]
    if missing:
        where = f"{path}." if path else ""
        f = fields[missing[0]]
        default = f.default if f.default is not dataclasses.MISSING else "see the schema"
        raise ParamsError(f"missing key {where + missing[0]!r} ({f.metadata.get('help', 'a section')}; schema default: "
                          f"{default!r}); every key must be set: profiles/default.yaml holds them all, a profile "
                          "overlay takes the rest from it (the schema: python -m nodeil.registries)")
    kwargs = {}
    for name, value in data.items():
        sub = f"{path}.{name}" if path else name
        kwargs[name] = _coerce(value, hints[name], sub)
        _check_range(kwargs[name], dict(fields[name].metadata), sub)
    return cls(**kwargs)


#: list params whose entries must be distinct: DVC's foreach quietly de-duplicates a stage list
#: while the report and the lanes loop over every entry, and a repeated point is work done twice
DISTINCT_LISTS = ("base.tasks", "evaluate.methods", "validate.methods", "fresh.methods", "videos.methods",
                  "ablate.tasks", "ablate.noise_sigmas", "sweep.train_demos", "sweep.methods", "baseline.methods",
                  "curves.methods", "curves.factors", "ladder.tasks", "ladder.rungs")


def _lookup(p: Any, key: str) -> Any:
    for part in key.split("."):
        p = getattr(p, part)
    return p


def _validate_semantics(p: Params) -> None:
    """Cross-key checks that need no registry. Names (tasks, methods) are checked against the
    registries by ``nodeil.registries.check_names``, which every stage runs at its start: the
    registries import this module's sections, so importing them here would be an import circle."""
    for key in DISTINCT_LISTS:
        values = _lookup(p, key)
        repeated = sorted({repr(v) for i, v in enumerate(values) if v in values[:i]})
        if repeated:
            raise ParamsError(f"{key}: {', '.join(repeated)} listed more than once in {values}; list each once")
    if p.demos.max_attempts < p.demos.n_demos:
        raise ParamsError(f"demos.max_attempts: {p.demos.max_attempts} is below demos.n_demos={p.demos.n_demos}, "
                          f"so the demos stage can never collect them all; allowed: [{p.demos.n_demos}, inf)")
    for i, n in enumerate(p.sweep.train_demos):
        if n < 1:
            raise ParamsError(f"sweep.train_demos[{i}]: {n!r} is out of range; allowed: [1, inf)")
    for i, s in enumerate(p.ablate.noise_sigmas):
        if s < 0:
            raise ParamsError(f"ablate.noise_sigmas[{i}]: {s!r} is out of range; allowed: [0, inf)")
    n_train = int(round(p.demos.n_demos * p.base.train_fraction))
    if n_train < 2 or n_train >= p.demos.n_demos:
        raise ParamsError(f"demos.n_demos={p.demos.n_demos} with base.train_fraction={p.base.train_fraction} leaves "
                          f"{n_train} train / {p.demos.n_demos - n_train} test demos; need >= 2 train and >= 1 test")
    n_val = int(round(n_train * p.base.val_fraction))  # as nodeil.data.segment.make_splits cuts them
    if n_train - n_val < 1:
        raise ParamsError(f"base.val_fraction={p.base.val_fraction} holds out {n_val} of the {n_train} train demos "
                          f"(demos.n_demos={p.demos.n_demos} x base.train_fraction={p.base.train_fraction}), leaving "
                          "none to fit on; lower base.val_fraction or raise demos.n_demos")
    full_train = n_train - n_val
    # the sweep stage fits only below the full train set (that point is the evaluate stage's); with no
    # such point it would write no output and DVC would fail it at the end of a whole run, not here
    if not any(n < full_train for n in p.sweep.train_demos):
        example = max(1, full_train // 6)
        raise ParamsError(f"sweep.train_demos: {p.sweep.train_demos} has no point below the full train set "
                          f"({full_train} demos per split, the evaluate stage's point), so the sweep stage has nothing "
                          f"to fit; give at least one number in [1, {full_train - 1}], e.g. [{example}]")
    for t, per_method in p.budgets.factor_per_task.items():
        for m, f in per_method.items():
            if f <= 0:
                raise ParamsError(f"budgets.factor_per_task.{t}.{m}: {f!r} is out of range; allowed: (0, inf)")
    for i, f in enumerate(p.curves.factors):
        if f <= 0:
            raise ParamsError(f"curves.factors[{i}]: {f!r} is out of range; allowed: (0, inf)")
    if not any(math.isclose(f, 1.0) for f in p.curves.factors) or not any(f > 1.0 for f in p.curves.factors):
        raise ParamsError(f"curves.factors: {p.curves.factors} must hold 1.0 (the profile's own budget) and a factor "
                          f"above 1 (without one nothing tells whether the curve flattened), e.g. [0.5, 1.0, 2.0]")
    if p.curves.split >= p.base.n_splits:
        raise ParamsError(f"curves.split: {p.curves.split} is not a split; allowed: [0, {p.base.n_splits - 1}]")
    if n_val == 0 and p.validate.fresh_episodes == 0:
        raise ParamsError(f"validate.fresh_episodes: 0 with base.val_fraction={p.base.val_fraction} (no validation "
                          f"demos) leaves the validate stage no episode; allowed: [1, inf) here")
    for key, n in (("ablate.splits", p.ablate.splits), ("sweep.splits", p.sweep.splits),
                   ("ladder.splits", p.ladder.splits)):
        if n > p.base.n_splits:
            raise ParamsError(f"{key}: {n} exceeds base.n_splits={p.base.n_splits}; allowed: [1, {p.base.n_splits}]")


def params_from_dict(data: dict, method_sections: dict[str, type] | None = None) -> Params:
    """Params from a mapping of sections, checked (``method_sections``: as ``params_type``)."""
    if not isinstance(data, dict):
        raise ParamsError(f"params must be a mapping of sections, got {type(data).__name__}")
    p = _follow(_build(params_type(method_sections), data, ""), None)
    _validate_semantics(p)
    return p


def _follow(obj: Any, root: Any) -> Any:
    """``obj`` with every ``follows`` field set to the key it follows (``root``: the whole params)."""
    root = obj if root is None else root
    changes = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if f.metadata.get("follows"):
            changes[f.name] = _lookup(root, f.metadata["follows"])
        elif dataclasses.is_dataclass(value) and not isinstance(value, type):
            changes[f.name] = _follow(value, root)
    return dataclasses.replace(obj, **changes) if changes else obj


def _without_follows(cls: type, data: dict) -> dict:
    """``data`` (``to_dict`` of a ``cls``) without its ``follows`` keys, which ``_build`` refuses."""
    hints = get_type_hints(cls)
    out = {}
    for f in dataclasses.fields(cls):
        if f.name not in data or f.metadata.get("follows"):
            continue
        tp, value = hints[f.name], data[f.name]
        nested = isinstance(tp, type) and dataclasses.is_dataclass(tp) and isinstance(value, dict)
        out[f.name] = _without_follows(tp, value) if nested else value
    return out


def load_params(path: str | Path = "params.yaml", method_sections: dict[str, type] | None = None) -> Params:
    """params.yaml, checked against the schema (``method_sections``: as ``params_type``; a stage
    loads through ``nodeil.registries.load_checked``, which passes the registry's)."""
    return params_from_dict(read_yaml(path), method_sections)


def read_yaml(path: str | Path) -> Any:
    """A params file as DVC reads it: YAML 1.2 with ruamel.yaml, DVC's own loader, every duplicate
    key refused (naming it and its line). One reading for every reader: PyYAML reads YAML 1.1,
    where ``lr: 3e-4`` is the string '3e-4' while DVC hashes the float 0.0003, and it takes a
    duplicate key silently (the last one wins)."""
    path = Path(path)
    if not path.exists():
        raise ParamsError(f"{path}: params file not found")
    return parse_yaml(path.read_text(), str(path))


def parse_yaml(text: str, source: str) -> Any:
    """``read_yaml`` of a text (``source`` names it in every error): a merged profile is checked
    with the same reader before it is written (``nodeil.pipeline.profile``)."""
    from ruamel.yaml import YAML
    from ruamel.yaml.constructor import DuplicateKeyError
    from ruamel.yaml.error import YAMLError

    try:
        data = YAML(typ="safe", pure=True).load(text)
    except DuplicateKeyError as e:
        mark = e.problem_mark
        raise ParamsError(f"{source}: {e.problem} (line {mark.line + 1 if mark else '?'}): a key may appear once "
                          f"in a mapping; delete one of them") from None
    except YAMLError as e:
        raise ParamsError(f"{source}: not valid YAML: {e}") from None
    return data or {}


def to_dict(obj: Any) -> Any:
    """A params section (or the whole params) as params.yaml holds it: ``follows`` copies left out, so
    ``params_from_dict(to_dict(p)) == p``."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return _without_follows(type(obj), dataclasses.asdict(obj))
    return obj


def flatten(d: dict, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}.{k}" if prefix else k
        if isinstance(v, dict):
            out.update(flatten(v, key))
        else:
            out[key] = v
    return out


def params_hash(sections: dict[str, Any]) -> str:
    blob = json.dumps({k: to_dict(v) for k, v in sections.items()}, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:12]


def describe(cls: type = Params, prefix: str = "") -> list[str]:
    lines = []
    hints = get_type_hints(cls)
    for f in dataclasses.fields(cls):
        key = f"{prefix}.{f.name}" if prefix else f.name
        if f.metadata.get("follows"):  # a copy, not a key of its own
            continue
        if dataclasses.is_dataclass(hints[f.name]):
            lines += describe(hints[f.name], key)
        else:
            lines.append(f"{key}: {_type_name(hints[f.name])} — {f.metadata.get('help', '')}")
    return lines

