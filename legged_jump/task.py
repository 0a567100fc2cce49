"""The task contract: what the library may read from a jump task and ask of its config.

rsl-rl's :class:`rsl_rl.env.VecEnv` declares what PPO reads from an env (``num_envs``, ``step``,
``get_observations``, ...). Evaluation (:mod:`legged_jump.eval`), playback (:mod:`legged_jump.rl.playback`) and
export (:mod:`legged_jump.rl.export`, :mod:`legged_jump.deploy.export`) read more: the plan's tables, the reference
clock, the trigger, the world origins, the PD's set-point. :class:`JumpTask` declares all of it, so that a second
task class is written against a list instead of against whatever ``envs/base/jump_env.py`` happens to hold, and the
library's functions are typed against the list rather than against one class they never import.

The task config is the task's own as well: the library never rewrites its fields by name. What it needs from a
config is asked of the config itself (:class:`JumpTaskConfig`): its deployment form (the training aids off), its
evaluation form (nothing random the trial does not define, no early ends), its planner request (target, planner
settings, robot) and the run-time sizes the command line gives (``--num_envs``, ``--threads``). The train config
likewise takes train.py's flags through :meth:`JumpTrainConfig.apply_flags`. Which fields each transform touches is
decided next to the fields (``envs/base/jump_config.py``), so a field added there is switched off there.

Reading fields is allowed (a scene needs ``asset.file``, a rollout ``sim.dt``): the contract is about who *writes*.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import torch

if TYPE_CHECKING:
    from tensordict import TensorDict

    from legged_jump.planning import JumpReference, JumpTarget, PlannerCfg
    from legged_jump.sim.interface import SimBackend, SimState
    from legged_jump.sim.terrain import Terrain

__all__ = ["JumpTask", "JumpTaskConfig", "JumpTrainConfig", "PlannerRequest"]


@dataclass(frozen=True)
class PlannerRequest:
    """What a task asks the planner for: a jump (``target``) under ``planner`` settings for the robot in
    ``robot_file``, or a plan already on disk (``file``, which then wins).

    The task config builds it (:meth:`JumpTaskConfig.planner_request`) because only the task knows which of its
    fields are planner settings; the library only solves it (:meth:`solve`), through the plan cache.
    """

    target: JumpTarget | None = None
    planner: PlannerCfg | None = None
    robot_file: Path | None = None
    file: str | Path | None = None

    def solve(self) -> JumpReference:
        """The plan: ``file`` loaded, else the (cached) solution of ``target`` for the robot of ``robot_file``."""
        from legged_jump.planning import JumpReference, plan_jump, robot_from_file

        if self.file:
            return JumpReference.load(self.file)
        if self.target is None:
            raise ValueError("a planner request needs a target or a reference file")
        robot = robot_from_file(self.robot_file) if self.robot_file is not None else None
        return plan_jump(self.target, self.planner, robot=robot)


@runtime_checkable
class JumpTaskConfig(Protocol):
    """A jump task's config as the library uses it: sections it reads, transforms it asks for.

    The sections are read by name (``sim``: dt, decimation, backend, nthread, cone, impratio; ``asset.file``;
    ``control``: action scale, offset, PD gains, feedforward; ``trigger.time_range``; ``observations.scales``;
    ``env.episode_length_s``; ``reference.file``); every change goes through a method, each returning or editing the
    config as the task defines it.
    """

    env: Any
    sim: Any
    asset: Any
    control: Any
    trigger: Any
    observations: Any

    def deployment(self) -> JumpTaskConfig:
        """A copy in deployment form: the training aids off, the task itself unchanged (play and evaluation)."""
        ...

    def evaluation(self, num_envs: int, episode_length_s: float, physics_dt: float | None = None,
                   decimation: int | None = None) -> JumpTaskConfig:
        """A copy in evaluation form: the deployment form with ``num_envs`` worlds, episodes of
        ``episode_length_s``, nothing random that a trial does not define, no early ends; ``physics_dt`` and
        ``decimation`` (given together) change the physics step and keep the policy period."""
        ...

    def planner_request(self) -> PlannerRequest:
        """The plan this task tracks, as a request to the planner."""
        ...

    def runtime(self, num_envs: int | None = None, nthread: int | None = None) -> None:
        """Set the run-time sizes of the command line in place (``--num_envs``, ``--threads``); None keeps a value."""
        ...


@runtime_checkable
class JumpTrainConfig(Protocol):
    """A task's PPO config as the library uses it: rsl-rl's sections (read by :func:`legged_jump.rl.runner.
    train_cfg_to_dict`), the seed of the run (the one seed: the env's draws and torch's weights), and train.py's
    flags applied through the config's own method."""

    seed: int
    device: str
    runner: Any

    def apply_flags(self, max_iterations: int | None = None, experiment_name: str | None = None,
                    run_name: str | None = None, seed: int | None = None, device: str | None = None) -> None:
        """train.py's flags in place; None keeps a field."""
        ...


@runtime_checkable
class JumpTask(Protocol):
    """What evaluation, playback and export read from a jump task, beyond rsl-rl's ``VecEnv``.

    Tensors are on ``device`` with a leading world axis ``(num_envs, ...)`` unless said otherwise; the plan's tables
    are indexed by reference step (``(T, ...)``, one sample per policy step).
    """

    # --- rsl-rl's VecEnv part the library uses
    num_envs: int
    num_actions: int
    num_obs: int
    max_episode_length: int
    episode_length_buf: torch.Tensor  # policy steps since each world's reset
    device: torch.device
    cfg: Any  # the task config (JumpTaskConfig)

    # observations: a TensorDict, or a plain dict of the same tensors (``tensordict_obs=False``, as the evaluation
    # builds its envs): ``obs["policy"]`` either way
    def get_observations(self) -> TensorDict | dict[str, torch.Tensor]: ...

    def reset(self) -> tuple[TensorDict | dict[str, torch.Tensor], dict]: ...

    def step(self, actions: torch.Tensor) -> tuple[TensorDict | dict[str, torch.Tensor], torch.Tensor, torch.Tensor,
                                                   dict]: ...

    # --- the simulation
    sim: SimBackend  # the batched backend: model, dt, decimation, external wrenches
    state: SimState  # its state tensors (base pose and velocity, joints, feet, contacts, substep torques)
    terrain: Terrain
    step_dt: float  # the policy period (s)
    env_origins: torch.Tensor  # (N, 3) each world's start point; the plan is relative to it
    friction: torch.Tensor  # (N,) each world's ground friction

    # --- the plan and its clock
    reference: JumpReference
    ref_base_pos: torch.Tensor  # (T, 3)
    ref_base_quat: torch.Tensor  # (T, 4) wxyz
    ref_joint_pos: torch.Tensor  # (T, J)
    ref_joint_tau: torch.Tensor  # (T, J) the feedforward torques the PD target carries (with control.feedforward)
    ref_step: torch.Tensor  # (N,) long: each world's reference step now
    trigger_step: torch.Tensor  # (N,) long: the policy step the jump starts at (writable: evaluation sets it)

    # --- the robot and its control
    home_joint_angles: list[float]  # the start posture the actions and observations are relative to (MJCF order)
    home_base_height: float  # trunk origin above the ground at the start (m)
    policy_obs_layout: dict[str, slice]  # the policy observation, term by term (what deploy.json describes)

    def action_offset(self) -> torch.Tensor:
        """(N, J) what an action of zero sets the PD target to now (the home posture or the plan)."""
        ...

    def joint_setpoint(self) -> torch.Tensor:
        """(N, J) the joint angles the PD steered to over the last step (the scaled action around the home posture
        or the plan; the feedforward's torque term left out): what the tracking figure plots."""
        ...

    def tilted(self, limit: float | None = None) -> torch.Tensor:
        """(N,) bool: |roll| or |pitch| above ``limit`` (rad)."""
        ...
