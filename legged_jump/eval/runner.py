"""Run evaluation trials in batches on the jump task: one world per trial, every trial its own scene.

Why one MuJoCo model per trial: a trial's planks sit at their own jittered positions and its ground has its own
friction, and both backends take one model variant per world (``mujoco.rollout`` one model per world, MuJoCo Warp
the differing fields per world). So a whole cell (and usually several cells) runs as one batch of the ordinary
:class:`JumpEnv`, on the backend and device the run names (:func:`legged_jump.sim.make_backend`: ``sim.backend``
of its config), with the env told not to touch model variants (``domain_rand.randomize_friction = False``).

The env is run exactly as in training (same observations, same PD, same reference clock) except that nothing
ends an episode early: base collisions are recorded for the scorer instead of resetting the robot, and the
episode is long enough for the whole protocol (trigger, jump, 1 s to stabilise, a hold after that).

The parts apart: a trial's scene (its planks, platform, board and friction on the task's robot) is built in
:mod:`legged_jump.eval.scene`, the policy a batch runs is loaded in :mod:`legged_jump.eval.policies`; this module
puts the scenes into one env on the run's backend and rolls the batch out.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
import torch

from legged_jump.eval.policies import Policy
from legged_jump.eval.scenarios import FEET, Trial
from legged_jump.eval.scene import trial_boxes, trial_model
from legged_jump.eval.scoring import Thresholds, TrialTrace
from legged_jump.sim import Terrain, make_backend
from legged_jump.task import JumpTask, JumpTaskConfig
from legged_jump.utils.math import spring_pull

__all__ = [
    "BandCfg",
    "BatchTrace",
    "actuator_torque_limit",
    "elastic_band_force",
    "episode_steps",
    "eval_env_cfg",
    "make_eval_env",
    "reset_trials",
    "rollout_batch",
]

@dataclass(frozen=True)
class BandCfg:
    """The elastic band of the paper's disturbance experiment (Sec. III-B-4), as a linear spring that only pulls.

    One end is tied to ``body`` (the hind-left foot), the other to a fixed ``anchor`` given in the robot's start
    frame (x forward, y left, z up from the ground under the start trunk): the default is 1 m to the robot's
    right, half way along the jump. The force k * max(0, L - L0) along the band is recomputed from the foot
    position before every policy step and held over its physics substeps.
    """

    stiffness: float = 40.0  # N/m
    rest_length: float = 0.8  # m
    anchor: tuple[float, float, float] = (0.4, -1.0, 0.1)  # m, start frame
    body: str = "RL_foot"

    def __post_init__(self) -> None:
        if not (self.stiffness >= 0 and self.rest_length >= 0):
            raise ValueError(f"band stiffness and rest length must be non-negative, got {self}")
        if len(self.anchor) != 3:
            raise ValueError(f"band anchor must be (x, y, z), got {self.anchor}")
        if self.body not in {f"{f}_foot" for f in FEET}:
            raise ValueError(f"band body must be a foot ({', '.join(f + '_foot' for f in FEET)}), got {self.body!r}")


def elastic_band_force(foot_pos: torch.Tensor, anchor: torch.Tensor, band: BandCfg,
                       stiffness: torch.Tensor | None = None) -> torch.Tensor:
    """Spring force (N, 3) on the foot, pulling it toward ``anchor`` (N, 3) when the band is longer than rest;
    ``stiffness`` (N, 1) per world instead of the band's (a sweep of stiffnesses in one batch)."""
    return spring_pull(foot_pos, anchor, band.stiffness if stiffness is None else stiffness, band.rest_length)


def episode_steps(reference, step_dt: float, latest_trigger: float, th: Thresholds) -> int:
    """Policy steps a trial needs: the latest trigger, the planned touch-down, a margin for a late touch-down,
    the settle time and the hold (see :class:`Thresholds`)."""
    seconds = latest_trigger + float(reference.t_touchdown) + th.late_touchdown_margin + th.settle_time + th.hold_time
    return int(math.ceil(seconds / step_dt)) + 1


def eval_env_cfg(env_cfg: JumpTaskConfig, num_envs: int, num_steps: int, sim_dt: float | None = None
                 ) -> JumpTaskConfig:
    """The task config's evaluation form (:meth:`~legged_jump.task.JumpTaskConfig.evaluation`: its deployment form,
    as play runs it, plus no env-owned randomisation and no early ends) for ``num_envs`` worlds and episodes a step
    longer than ``num_steps`` (never a time-out inside a trial).

    ``sim_dt`` changes the physics step and keeps the policy period (sim-to-sim: dt 1 ms, decimation 20); refused
    here when it does not divide the period.
    """
    policy_dt = env_cfg.sim.dt * env_cfg.sim.decimation
    dec = None
    if sim_dt is not None:
        if not (math.isfinite(sim_dt) and sim_dt > 0):
            raise ValueError(f"sim_dt must be a positive number of seconds (e.g. 0.001), got {sim_dt}")
        dec = int(round(policy_dt / sim_dt))
        if dec < 1 or abs(dec * sim_dt - policy_dt) > 1e-9:
            raise ValueError(f"sim_dt {sim_dt} does not divide the policy period {policy_dt} s")
        sim_dt = float(sim_dt)
    return env_cfg.evaluation(int(num_envs), (num_steps + 2) * policy_dt, physics_dt=sim_dt, decimation=dec)


def make_eval_env(env_class: type[JumpTask], env_cfg: JumpTaskConfig, reference, trials: Sequence[Trial], nthread: int | None = None,
                  seed: int = 0, num_boxes: int | None = None, device: str = "cpu") -> JumpTask:
    """A JumpEnv with one world per trial, each on its own model, placed and triggered as the trial says.

    All robots share the start frame's xy (every world is its own scene), standing at ``trial.origin_z``.
    ``num_boxes`` (default: the most any trial has) pads every scene to the same size; passing the maximum over
    all batches makes every batch's models identical in size, so results do not depend on the batching.
    The backend is the one ``env_cfg.sim.backend`` names, on ``device`` (the env's tensors live there too; the
    rollout backend simulates on the CPU only: :func:`legged_jump.sim.env_device` refuses anything else).
    """
    if num_boxes is None:
        num_boxes = max(len(trial_boxes(t)) for t in trials)
    models = [trial_model(env_cfg, t, num_boxes) for t in trials]
    # nthread None: one rollout thread per core (evaluate.py's --nthread default), not the count the run trained with
    backend = make_backend(env_cfg.sim, models, num_worlds=len(trials), device=device,
                           nthread=0 if nthread is None else nthread)
    ids = torch.arange(len(trials), device=device)
    backend.set_model_index(ids, ids)
    # observations as a plain dict: the rollout reads obs["policy"] only, and a TensorDict would import tensordict
    # (1-2 s of start-up); a runner built on this env later (policy "init") turns them into one
    env = env_class(env_cfg, reference, device=device, seed=seed, backend=backend, terrain=Terrain.flat(),
                    tensordict_obs=False)
    env.env_origins[:] = 0.0
    env.env_origins[:, 2] = torch.tensor([t.origin_z for t in trials], dtype=torch.float, device=env.device)
    env.friction[:] = torch.tensor([t.friction for t in trials], dtype=torch.float, device=env.device)
    return env


def reset_trials(env: JumpTask, trials: Sequence[Trial]) -> Any:
    """Reset every robot and set each trial's trigger step (the env's own draw is overwritten)."""
    obs, _ = env.reset()
    steps = [max(1, int(round(t.trigger_time / env.step_dt))) for t in trials]
    env.trigger_step[:] = torch.tensor(steps, dtype=torch.long, device=env.device)
    return obs


@dataclass
class BatchTrace:
    """Everything recorded of a batch: policy-step arrays (T, N, ...) and substep arrays (T * dec, N, 12)."""

    dt: float
    physics_dt: float
    trigger_time: np.ndarray  # (N,)
    origins: np.ndarray  # (N, 3)
    arrays: dict[str, np.ndarray] = field(default_factory=dict)

    def trial(self, i: int) -> TrialTrace:
        """The trace of world ``i`` as the scorer's input."""
        a = {k: v[:, i] for k, v in self.arrays.items() if k != "t"}
        return TrialTrace(
            dt=self.dt, physics_dt=self.physics_dt, trigger_time=float(self.trigger_time[i]), t=self.arrays["t"],
            base_pos=a["base_pos"], base_quat=a["base_quat"], base_lin_vel=a["base_lin_vel"],
            base_ang_vel=a["base_ang_vel"], foot_pos=a["foot_pos"], foot_contact=a["foot_contact"],
            trunk_contact=a["trunk_contact"], substep_torque=a["substep_torque"],
            substep_joint_vel=a["substep_joint_vel"], joint_pos=a["joint_pos"], joint_target=a["joint_target"],
            ref_joint_pos=a["ref_joint_pos"], finite=a["finite"], band_force=a.get("band_force"),
            leg_contact=a["leg_contact"],
            origin=self.origins[i],
        )


_STEP_FIELDS = ("base_pos", "base_quat", "base_lin_vel", "base_ang_vel", "joint_pos", "foot_pos", "foot_contact",
                "trunk_contact", "leg_contact")


def rollout_batch(env: JumpTask, policy: Policy, trials: Sequence[Trial], num_steps: int, band: BandCfg | None = None,
                  band_mask: np.ndarray | None = None, band_stiffness: np.ndarray | None = None,
                  action_noise: float = 0.0, noise_seed: int = 0) -> BatchTrace:
    """Reset, run ``num_steps`` policy steps on every world and record what scoring, energy and plots need.

    The record is kept on the env's device while the batch runs and copied to the host once at the end, as the
    numpy arrays the scorer reads: on a GPU (MuJoCo Warp) a read back every step would stall the device each time.
    The band force is computed from the foot position at the start of each policy step and held over its
    substeps (``set_external_wrench`` persists until changed).

    Args:
        band: the elastic band; applied to the worlds where ``band_mask`` (N,) is True (all when None).
        band_stiffness: (N,) N/m per world in place of ``band.stiffness`` (None: the band's everywhere).
        action_noise: std of Gaussian noise added to every action (action units, as PPO's exploration std), drawn
            on the CPU from a generator seeded with ``noise_seed`` (the same draws on every device): the jump a
            policy makes while it is being trained.
    """
    n, dec, dev = env.num_envs, env.sim.decimation, env.device
    obs = reset_trials(env, trials)
    if hasattr(policy, "bind"):
        policy.bind(env)
    st = env.state

    def buffer(*shape: int, flag: bool = False) -> torch.Tensor:
        return torch.zeros(shape, dtype=torch.bool if flag else torch.float32, device=dev)

    rec: dict[str, torch.Tensor] = {k: buffer(num_steps, *getattr(st, k).shape,
                                              flag=getattr(st, k).dtype == torch.bool) for k in _STEP_FIELDS}
    nj = env.num_actions
    rec["joint_target"] = buffer(num_steps, n, nj)
    rec["ref_joint_pos"] = buffer(num_steps, n, nj)
    rec["finite"] = buffer(num_steps, n, flag=True)
    rec["substep_torque"] = buffer(num_steps * dec, n, nj)
    rec["substep_joint_vel"] = buffer(num_steps * dec, n, nj)
    anchor = mask = None
    if band is not None:
        rec["band_force"] = buffer(num_steps, n)
        anchor = env.env_origins.clone()
        anchor[:, :2] += torch.tensor(band.anchor[:2], dtype=torch.float, device=dev)
        anchor[:, 2] = float(band.anchor[2])  # above the ground, not the platform
        mask = (torch.ones(n, 1, device=dev) if band_mask is None
                else torch.as_tensor(band_mask, dtype=torch.float).reshape(n, 1).to(dev))
        stiffness = (None if band_stiffness is None
                     else torch.as_tensor(band_stiffness, dtype=torch.float).reshape(n, 1).to(dev))
        no_torque = torch.zeros(n, 3, device=dev)
    noise_gen = torch.Generator().manual_seed(int(noise_seed)) if action_noise > 0 else None
    for k in range(num_steps):
        if band is not None:
            foot = st.foot_pos[:, FEET.index(band.body.split("_")[0])].float()
            force = elastic_band_force(foot, anchor, band, stiffness) * mask
            env.sim.set_external_wrench(band.body, torch.cat([force, no_torque], dim=-1))
            rec["band_force"][k] = torch.linalg.norm(force, dim=-1)
        with torch.inference_mode():
            actions = policy(obs)
        if noise_gen is not None:
            actions = actions + action_noise * torch.randn(actions.shape, generator=noise_gen).to(actions.device)
        obs, _, _, _ = env.step(actions)
        for name in _STEP_FIELDS:
            rec[name][k] = getattr(st, name)
        rec["joint_target"][k] = env.joint_setpoint()  # the residual around the plan, as the PD ran it
        rec["ref_joint_pos"][k] = env.ref_joint_pos[env.ref_step]
        # With every termination off, the env resets a world only when its physics diverged (NaN): the state
        # seen after such a step is the reset one, so the step is marked non-finite for the scorer.
        was_reset = env.episode_length_buf != k + 1
        rec["finite"][k] = torch.isfinite(st.qpos).all(-1) & torch.isfinite(st.qvel).all(-1) & ~was_reset
        rec["substep_torque"][k * dec:(k + 1) * dec] = st.substep_joint_torque.transpose(0, 1)
        rec["substep_joint_vel"][k * dec:(k + 1) * dec] = st.substep_joint_vel.transpose(0, 1)
    arrays = {k: v.cpu().numpy() for k, v in rec.items()}  # the batch's one trip to the host
    arrays["t"] = np.arange(1, num_steps + 1) * env.step_dt
    trig = env.trigger_step.cpu().numpy() * env.step_dt
    return BatchTrace(float(env.step_dt), float(env.sim.dt), trig, env.env_origins.cpu().numpy().copy(), arrays)


def actuator_torque_limit(model: mujoco.MjModel) -> float:
    """The smallest actuator force limit of the model (33.5 N m for the A1): the torque limit the scorer uses."""
    limited = model.actuator_forcelimited.astype(bool)
    if not limited.any():
        raise ValueError("the model's actuators have no force limit; set Thresholds.torque_limit explicitly")
    return float(np.min(np.abs(model.actuator_forcerange[limited])))
