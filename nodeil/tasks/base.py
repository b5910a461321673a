"""The task interface every task adapter implements, and the registry the stages use.

A task adapter owns everything task-specific: making its ManiSkill3 env, the state vector x
(named parts in a fixed order), the goal g of each skill, the action u = (p, q, psi) and its
conversion to the env's controller, the success / error metrics, and the state rules that
segmentation and rollouts read (grasp checks, skill entry / exit rules: pure functions of x, in
the task's module, which its state-feedback expert in nodeil.experts imports; a task never
imports its expert). Stages never contain task-specific code; they look a task up here by name.
The env classes themselves are in nodeil.envs, imported only when an env is made (``make_env``):
a task is usable without the simulator, which most stages never start.
"""

from __future__ import annotations

import copy
import functools
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from nodeil.tasks.geometry import align_quat_sign, quat_to_euler_xyz


def env_numpy(t: Any) -> np.ndarray:
    """A ManiSkill tensor of the (single) env as a numpy array: its first row; numpy input as is."""
    import torch

    return t.detach().cpu().numpy()[0] if isinstance(t, torch.Tensor) else np.asarray(t)

#: Action layout shared by every task: TCP target position (3, normalised to [-1, 1] by the task's
#: workspace box), TCP target orientation as a wxyz quaternion (4, sign-aligned), gripper flag psi
#: (+1 open, -1 closed). The controller receives Euler "XYZ" angles, converted only at env.step.
ACTION_DIM = 8
#: the control mode of every demo, rollout and policy: the env takes TCP-pose targets (position in the
#: robot-root frame, Euler XYZ, gripper); ``Task.env_action`` converts an action u into one. Experts that
#: act in another mode (the planner, RL) are relabelled and replayed in it (nodeil.experts.recording).
POLICY_CONTROL_MODE = "pd_ee_pose"


@dataclass
class Episode:
    """One recorded episode of a task, as the experts produce it and the demos file stores it."""

    seed: int
    states: np.ndarray  # (T + 1, state_dim)
    actions: np.ndarray  # (T, ACTION_DIM)
    env_states: list[dict] = field(default_factory=list)
    success: bool = False
    metrics: dict[str, float] = field(default_factory=dict)


#: a state rule: ``rule(task, x) -> bool`` for one state x (state_dim,); a pure function of x, defined
#: in the task's module (Task.entry_rules / exit_rules; a grasping task's holding / empty_grasp)
Rule = Callable[[Any, np.ndarray], bool]


def _pose_goal(slices: list[slice], x: Any, skill: int) -> Any:
    """The paper's goal of ``skill`` at x: the pose of its named state part (``Task.with_goal``)."""
    return x[..., slices[skill]]


@dataclass(frozen=True)
class StatePart:
    name: str
    dim: int
    kind: str  # "pose" (position + wxyz quaternion), "pos", "twist" (linear + angular velocity), "scalar"


class Task(ABC):
    name: str
    env_id: str
    #: skills in execution order; segmentation yields exactly these
    skills: tuple[str, ...]
    #: "gripper" (tasks with grasping) or "distance" (tasks without): the paper's two rules
    segmentation_rule: str
    high_precision: bool
    state_parts: tuple[StatePart, ...]
    #: reference quaternions for sign alignment, by state part name (and "action")
    quat_refs: dict[str, np.ndarray]
    #: workspace box (world frame) that maps TCP positions onto [-1, 1]
    workspace_low: np.ndarray
    workspace_high: np.ndarray
    #: the control mode the privileged expert (``nodeil.experts.planners.run_planner``) acts in; its actions are
    #: relabelled to TCP-pose targets and replayed in pd_ee_pose either way (nodeil.experts.recording)
    planner_control_mode: str = "pd_joint_pos"

    # ---- layout --------------------------------------------------------------------------------
    @property
    def state_dim(self) -> int:
        return sum(p.dim for p in self.state_parts)

    def part_slice(self, name: str) -> slice:
        start = 0
        for p in self.state_parts:
            if p.name == name:
                return slice(start, start + p.dim)
            start += p.dim
        raise KeyError(f"task {self.name!r} has no state part {name!r}; parts: {[p.name for p in self.state_parts]}")

    def state_layout(self) -> list[list[Any]]:
        return [[p.name, p.dim, p.kind] for p in self.state_parts]

    # ---- env -----------------------------------------------------------------------------------
    @abstractmethod
    def env_kwargs(self) -> dict[str, Any]:
        """Keyword arguments (besides control mode) that define the task instance; stored in demos."""

    def make_env(self, control_mode: str, max_episode_steps: int, render: bool = False,
                 reward_mode: str = "none") -> gym.Env:
        """The task's env. No reward by default: nothing but RL reads it, and Peg Insertion's dense
        reward is half of a step's CPU time (10.8 against 5.1 ms per pd_ee_pose step, measured)."""
        import mani_skill.envs  # noqa: F401  (registers ManiSkill's envs)

        # registers ours; here, not at the top: see its docstring. The package, not the task's own env module:
        # that module imports this task's module for its constants, so importing it here would be a circle
        import nodeil.envs  # noqa: F401

        return gym.make(
            self.env_id,
            obs_mode="state_dict",
            control_mode=control_mode,
            sim_backend="cpu",
            render_backend="cpu" if render else "none",
            render_mode="rgb_array" if render else None,
            max_episode_steps=max_episode_steps,
            reward_mode=reward_mode,
            **self.env_kwargs(),
        )

    @abstractmethod
    def state(self, env: gym.Env) -> np.ndarray:
        """The state vector x (state_dim,) read from the simulator, in state_parts order."""

    @abstractmethod
    def goal(self, x: Any, skill: int) -> Any:
        """The goal condition g of ``skill`` given the state(s) x (..., state_dim) -> (..., goal_dim).

        Must be pure slicing/arithmetic so that it works on numpy arrays and torch tensors alike."""

    #: the paper's goal g per skill: the state part (a pose) of the object the skill acts on or of its
    #: target, where ``goal`` gives the TCP target the default derives from them (the ladder's
    #: goal_paper rung, control.goal = paper)
    paper_goal_parts: tuple[str, ...] = ()

    #: which goal ``goal`` gives (``with_goal``): every method's fit takes the task with ``inputs.goal``
    goal_variant: str = "derived"

    def with_goal(self, variant: str) -> Task:
        """This task with its goal ``variant``: "derived" (the task itself: ``goal``) or "paper" (a copy whose
        ``goal`` is the pose of ``paper_goal_parts[skill]``). Everything that reads goals, the
        feature statistics, goal_dim and ``policy_observation`` included, goes through ``goal``, so the
        copy needs nothing else."""
        if variant == self.goal_variant:
            return self
        if variant == "derived":
            return self._derived  # type: ignore[attr-defined]
        if variant != "paper":
            raise ValueError(f"goal variant {variant!r}: allowed: derived, paper")
        if len(self.paper_goal_parts) != len(self.skills):
            raise ValueError(f"task {self.name!r} names {len(self.paper_goal_parts)} paper goal parts for "
                             f"{len(self.skills)} skills {self.skills}")
        slices = [self.part_slice(name) for name in self.paper_goal_parts]
        view = copy.copy(self)
        view.goal = functools.partial(_pose_goal, slices)  # type: ignore[method-assign]  # picklable: pool jobs
        view.goal_variant, view._derived = variant, self  # type: ignore[attr-defined]
        return view

    @property
    def goal_dim(self) -> int:
        with np.errstate(all="ignore"):  # only the shape matters; an all-zero state divides by zero
            return int(self.goal(np.zeros(self.state_dim), 0).shape[-1])

    # ---- what a policy sees --------------------------------------------------------------------
    # Declared once, here, for every method: NODE-IL's Control-NODE is conditioned on (x, g), so
    # every baseline gets the same inputs, (x without its hidden parts, g, skill one-hot); a
    # baseline denied g would measure the input feature, not the method.
    def goal_in_frame(self, g: Any, x: Any, relative: bool) -> Any:
        """g (..., G) of the state(s) x (..., D) in a policy's frame -> (..., G).

        relative: g's position slots (the first 3: every task's goal starts with a position) minus
        x's TCP position, i.e. where to go as seen from the TCP (the frame of the relative action);
        otherwise g as is. Numpy and torch alike (NODE-IL's features call it on tensors)."""
        if not relative:
            return g
        tcp = x[..., self.part_slice("tcp_pose")][..., :3]
        return self._cat([g[..., :3] - tcp, g[..., 3:]])

    def policy_goal(self, x: Any, skill: int, relative: bool) -> Any:
        """The goal a policy of ``skill`` sees at x (..., D) -> (..., goal_dim): ``goal_in_frame(goal(x, skill))``."""
        return self.goal_in_frame(self.goal(x, skill), x, relative)

    def policy_dims(self, hidden_parts: list[str]) -> np.ndarray:
        """Indices (ascending) of the state dims a policy sees: ``hidden_parts`` dropped (e.g. the TCP
        velocity, which invites "keep moving as you move" causal confusion: node_il.input_mask)."""
        drop = np.zeros(self.state_dim, dtype=bool)
        for name in hidden_parts:
            drop[self.part_slice(name)] = True
        return np.flatnonzero(~drop)

    def policy_observation_dim(self, hidden_parts: list[str]) -> int:
        """Width of ``policy_observation``: kept state dims + goal_dim + n_skills."""
        return len(self.policy_dims(hidden_parts)) + self.goal_dim + len(self.skills)

    def policy_observation(self, x: np.ndarray, skills: np.ndarray, hidden_parts: list[str], relative: bool
                           ) -> np.ndarray:
        """What a policy sees: x (n, D), skills (n,) -> (n, len(policy_dims) + goal_dim + n_skills)
        float64, the columns [x with ``hidden_parts`` dropped, policy_goal(x, skill, relative), skill one-hot].

        ``goal`` takes one skill: rows are grouped by skill."""
        x = np.asarray(x, dtype=np.float64)
        skills = np.asarray(skills).astype(int, copy=False)
        if x.ndim != 2 or x.shape[1] != self.state_dim or skills.shape != (len(x),):
            raise ValueError(f"policy_observation needs x (n, {self.state_dim}) and skills (n,); got {x.shape}, "
                             f"{skills.shape}")
        if len(skills) and (skills.min() < 0 or skills.max() >= len(self.skills)):
            raise ValueError(f"skills must lie in 0..{len(self.skills) - 1} (task {self.name!r}); got "
                             f"{sorted(set(skills.tolist()))}")
        g = np.empty((len(x), self.goal_dim))
        for k in np.unique(skills):
            rows = skills == k
            g[rows] = self.policy_goal(x[rows], int(k), relative)
        return np.concatenate([x[:, self.policy_dims(hidden_parts)], g, np.eye(len(self.skills))[skills]], axis=1)

    @abstractmethod
    def metrics(self, env: gym.Env, info: dict | None = None) -> dict[str, float]:
        """success (0/1), translation_error_m, rotation_error_deg of the current simulator state.

        ``info``: what ``env.step`` just returned, i.e. the env's ``evaluate()`` of this very state;
        passing it saves evaluating it twice (a fifth of a Peg Insertion or Kits Assembling step).
        Without it (after a reset or a set_state) the env is evaluated afresh."""


    # ---- state rules: grasp checks, skill entry / exit ---------------------------------------
    # Pure functions of x, defined in the task's module beside its goals; segmentation (offline,
    # nodeil.data.segment) and the skill tracker online read them here, and the task's state-feedback
    # expert (nodeil.experts.<task>_feedback) imports the same functions from the task module.
    def holding(self, x: np.ndarray) -> bool:
        """Grasping tasks: True while the fingers hold the object (read from x). A grasping task
        (segmentation_rule "gripper") overrides this with its module's rule; without a grasp: False."""
        return False

    def empty_grasp(self, x: np.ndarray) -> bool:
        """Grasping tasks: True when the fingers are closed on nothing (finger opening ~ 0); overridden
        like ``holding``; without a grasp: False."""
        return False

    #: grasping tasks whose last skill is ``release`` (the object must be let go to succeed): the
    #: demos run on ``demos.tail_steps`` past the first success so that the release skill has steps
    #: to learn. Its entry rule is ``entry_rules["release"]``.
    has_release_skill: bool = False

    #: grasping tasks: skills after reach_target that a *state* rule enters, by skill name -> the
    #: rule (a ``Rule`` of the task's module). The skill tracker moves from the skill before into that
    #: skill once the rule holds (offline and online alike), e.g. Kits Assembling's place (the piece
    #: near the pocket) and release (it rests in the pocket).
    entry_rules: dict[str, Rule] = {}
    #: skills (entered by a state rule) that the tracker leaves again, back to the skill before,
    #: once the rule holds: the skill's precondition is lost (e.g. Peg Insertion's insert, once the
    #: head has moved well away from the hole's axis). The rule must never hold on a demo (the
    #: segment stage refuses a demo where it does): it is a recovery online, with a margin
    #: (hysteresis) beyond the entry rule so that the tracker does not chatter.
    exit_rules: dict[str, Rule] = {}

    def enters(self, skill: int, x: np.ndarray) -> bool:
        """True when the state rule of skill ``skill`` (see ``entry_rules``) holds at x."""
        return self._rule_holds(self.entry_rules, skill, x)

    def leaves(self, skill: int, x: np.ndarray) -> bool:
        """True when the exit rule of skill ``skill`` (see ``exit_rules``) holds at x."""
        return self._rule_holds(self.exit_rules, skill, x)

    def _rule_holds(self, rules: dict[str, Rule], skill: int, x: np.ndarray) -> bool:
        """The rule ``rules`` holds for skill ``skill``, at x (False if it has none)."""
        rule = rules.get(self.skills[skill]) if 0 <= skill < len(self.skills) else None
        return rule is not None and bool(rule(self, x))

    def release_ready(self, x: np.ndarray) -> bool:
        """Tasks with a release skill: True once the held object sits where it must be let go (read from x)."""
        return self.has_release_skill and self.enters(len(self.skills) - 1, x)

    @staticmethod
    def _cat(parts: list[Any]) -> Any:
        """Concatenate along the last axis, numpy or torch alike (goals must work on both)."""
        import torch

        if isinstance(parts[0], torch.Tensor):
            return torch.cat(parts, -1)
        return np.concatenate(parts, -1)

    # ---- actions -------------------------------------------------------------------------------
    def tcp_action_from_state(self, x_next: np.ndarray, gripper: float) -> np.ndarray:
        """Hindsight label: the TCP pose reached at t+1 (from x_{t+1}) plus the gripper command at t."""
        tcp = x_next[self.part_slice("tcp_pose")]
        return np.concatenate([self.normalize_pos(tcp[:3]), tcp[3:7], [gripper]])

    def normalize_pos(self, p: np.ndarray) -> np.ndarray:
        c = (self.workspace_high + self.workspace_low) / 2
        h = (self.workspace_high - self.workspace_low) / 2
        return (p - c) / h

    def denormalize_pos(self, p: np.ndarray) -> np.ndarray:
        c = (self.workspace_high + self.workspace_low) / 2
        h = (self.workspace_high - self.workspace_low) / 2
        return p * h + c

    def env_action(self, env: gym.Env, u: np.ndarray) -> np.ndarray:
        """u (8,) -> pd_ee_pose action (7,): position in the robot-root frame, Euler XYZ, gripper."""
        import sapien

        base: Any = env.unwrapped
        p_world = self.denormalize_pos(np.clip(u[:3], -1.0, 1.0))
        q = u[3:7] / max(np.linalg.norm(u[3:7]), 1e-9)
        root = base.agent.robot.pose.sp  # sapien.Pose of the robot root in the world
        target_root = root.inv() * sapien.Pose(p=p_world, q=q)
        euler = quat_to_euler_xyz(np.asarray(target_root.q))
        grip = 1.0 if u[7] >= 0 else -1.0
        return np.concatenate([np.asarray(target_root.p), euler, [grip]]).astype(np.float32)

    def _aligned(self, name: str, q: np.ndarray) -> np.ndarray:
        return align_quat_sign(q, self.quat_refs[name])


#: every registered task class by name (filled by @register_task; nodeil.tasks imports every task module)
TASK_CLASSES: dict[str, type[Task]] = {}


def register_task(cls: type[Task]) -> type[Task]:
    TASK_CLASSES[cls.name] = cls
    return cls
