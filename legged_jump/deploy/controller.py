"""The jump controller a robot runs: state estimate in, joint commands out, one call per motor tick.

It reproduces, from the deployment config alone, what ``JumpEnv`` feeds the policy and the PD (envs/base/jump_env.py
``_compute_observations``, ``substep_offsets``; docs/training.md "The control law since issue 11"):

* every ``policy_dt`` (50 Hz) the observation is built from the latest state, the previous action, the plan's
  joint angles at the reference clock and the trigger bit, and the policy gives a new action, held until the next;
* at every tick (the loop's own ``dt``: 200 Hz as trained, 1 kHz on a robot) the command is
  ``q* = q_plan(t) + action_scale a``, ``dq* = (q_plan(t + dt) - q_plan(t)) / dt``, ``tau_ff = mean of the plan's
  torque over [t, t + dt]``, with gains ``kp``, ``kd``: the motor's law ``tau = tau_ff + kp (q* - q) + kd (dq* - dq)``,
  where ``t`` is the time since the trigger. Before the trigger: the plan's first row (standing), no speed.

Nothing here imports the simulator or the training code: numpy, the plan (:class:`legged_jump.planning.JumpReference`)
and a policy callable (:mod:`legged_jump.deploy.policy`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from legged_jump.conventions import LEGS, roll_pitch
from legged_jump.deploy.config import DeployConfig

__all__ = ["JointCommand", "JumpController", "RobotState", "gravity_in_body", "plan_torques"]

PolicyFn = Callable[[np.ndarray], np.ndarray]


@dataclass
class RobotState:
    """What the state estimator gives the controller at a tick (a robot: IMU + joint encoders)."""

    base_quat: np.ndarray  # (4,) wxyz, trunk orientation in the world
    base_ang_vel: np.ndarray  # (3,) rad/s, trunk angular velocity in the trunk frame (the gyro)
    joint_pos: np.ndarray  # (12,) rad, MJCF joint order (FR, FL, RR, RL; hip, thigh, calf)
    joint_vel: np.ndarray  # (12,) rad/s


@dataclass
class JointCommand:
    """One tick's motor command in the form a Unitree SDK takes (``q, dq, Kp, Kd, tau`` per joint)."""

    q: np.ndarray
    dq: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    tau: np.ndarray

    def position_target(self) -> np.ndarray:
        """The single set-point of a position servo ``kp (target - q) - kd dq`` (MuJoCo's, the env's actuator) that
        gives the same torque: ``q* + (tau + kd dq*) / kp``."""
        return self.q + (self.tau + self.kd * self.dq) / self.kp

    def torque(self, q: np.ndarray, dq: np.ndarray, limit: np.ndarray | None = None) -> np.ndarray:
        """The motor torque this command asks for at joint state ``(q, dq)``, clipped to ``limit`` if given."""
        tau = self.tau + self.kp * (self.q - q) + self.kd * (self.dq - dq)
        return tau if limit is None else np.clip(tau, -limit, limit)


def gravity_in_body(quat_wxyz: np.ndarray) -> np.ndarray:
    """The world's down direction (0, 0, -1) in the trunk frame (the policy's "gravity" term)."""
    w, x, y, z = (float(v) for v in quat_wxyz)
    # R^T @ (0, 0, -1) = minus the third row of R
    return -np.array([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)])


def plan_torques(reference, model: str, robot_mjcf: str | Path) -> np.ndarray:
    """The plan's feedforward joint torques per sample (T, 12), as ``JumpEnv._plan_torques`` computes them.

    ``inverse_dynamics``: the plan's ``joint_tau`` (``mj_inverse`` along it, stored in the file); a file without it gets
    it computed on the MJCF. ``quasi_static``: -J(q*)^T f* at the foot centres, the standing forces after touch-down.
    """
    if model == "inverse_dynamics" and reference.joint_tau is not None:
        return np.asarray(reference.joint_tau, dtype=float)
    from legged_jump.planning import robot_from_file

    robot = robot_from_file(robot_mjcf)
    if model == "inverse_dynamics":
        tau, _ = robot.inverse_dynamics(reference.t, reference.base_pos, reference.joint_pos, reference.grf,
                                        (reference.t_takeoff, reference.t_touchdown))
        return np.asarray(tau, dtype=float)
    forces = np.array(reference.grf, dtype=float)
    forces[np.asarray(reference.t) >= reference.t_touchdown] = forces[0]
    return np.stack([robot.torques(q, f) for q, f in zip(reference.joint_pos, forces, strict=True)])


class JumpController:
    """The policy and the feedforward PD law of one jump, ticking at ``dt``.

    Args:
        cfg: the deployment config (``deploy.json``).
        policy: observation (1, num_obs) float32 -> action (1, num_actions).
        reference: the plan the policy was trained on (``reference.npz`` of the same export).
        dt: the motor loop's period (the physics step in simulation); must divide ``cfg.policy_dt``.
        trigger_step: the policy step at which the jump starts (None: wait for :meth:`trigger`).
        robot_mjcf: the robot file for the feedforward when the plan carries no torques (default: the config's).
    """

    def __init__(self, cfg: DeployConfig, policy: PolicyFn, reference, dt: float, trigger_step: int | None = None,
                 robot_mjcf: str | Path | None = None) -> None:
        self.cfg = cfg
        self.policy = policy
        self.dt = float(dt)
        self.decimation = cfg.decimation(self.dt)
        self.default_q = np.asarray(cfg.default_joint_pos, dtype=float)
        self.kp = np.asarray(cfg.kp, dtype=float)
        self.kd = np.asarray(cfg.kd, dtype=float)
        self.torque_limit = np.asarray(cfg.torque_limit, dtype=float)
        n = cfg.num_actions
        if reference.joint_pos.shape[1] != n:
            raise ValueError(f"the plan has {reference.joint_pos.shape[1]} joints, the deployment config {n}")
        # the policy's view of the plan: one sample per policy step (JumpEnv.ref_joint_pos)
        self.ref_obs_q = np.asarray(reference.resample(cfg.policy_dt).joint_pos, dtype=float)
        self._init_law(reference, robot_mjcf)
        self._init_reflex(reference)
        self.trigger_step = trigger_step
        self.reset()

    def _init_reflex(self, reference) -> None:
        """The landing reflex's constants (``JumpEnv.landing_reflex``): the planned touch-down's policy step, the
        plan's pitch per policy step, and each leg's hip-corner signs from its joint names."""
        self.reflex_gain = float(self.cfg.landing_reflex.get("gain", 0.0))
        if not self.reflex_gain:
            return
        self.touchdown_step = int(round(reference.t_touchdown / self.cfg.policy_dt))
        self.ref_pitch = roll_pitch(np.asarray(reference.resample(self.cfg.policy_dt).base_quat, dtype=float))[:, 1]
        legs = [name[:2] for name in self.cfg.joint_names[::3]]
        if sorted(legs) != sorted(LEGS):
            raise ValueError(f"the landing reflex needs the legs {LEGS} (joint names starting with them), got {legs}")
        self.corner = np.array([[1.0 if leg[0] == "F" else -1.0, 1.0 if leg[1] == "L" else -1.0] for leg in legs])

    def reflex(self, state: RobotState, step: int) -> np.ndarray:
        """The reflex's joint offsets (12,) at policy step ``step``: zero before the planned touch-down."""
        out = np.zeros(self.cfg.num_actions)
        if not self.reflex_gain or self.trigger_step is None or step < self.trigger_step:
            return out
        k = min(step - self.trigger_step, len(self.ref_pitch) - 1)
        if k < self.touchdown_step:
            return out
        lead = float(self.cfg.landing_reflex.get("lead", 0.0))
        pw = float(self.cfg.landing_reflex.get("pitch_weight", 0.0))
        roll, pitch = roll_pitch(np.asarray(state.base_quat, dtype=float)[None])[0]
        w = np.asarray(state.base_ang_vel, dtype=float)
        r, p = roll + lead * w[0], (pitch - self.ref_pitch[k]) + lead * w[1]
        drop = -(self.corner[:, 1] * r - pw * self.corner[:, 0] * p)
        retract = float(self.cfg.landing_reflex.get("retract", 0.0))  # files before session 15 have none: 0
        rpw = float(self.cfg.landing_reflex.get("retract_pitch_weight", pw))  # files before session 16: pitch_weight
        raised = -(self.corner[:, 1] * r - rpw * self.corner[:, 0] * p)
        ext = self.reflex_gain * (np.clip(drop, 0.0, None) - retract * np.clip(-raised, 0.0, None))
        out[1::3], out[2::3] = -0.5 * ext, ext  # thigh back by half, calf straighter
        return out

    def _init_law(self, reference, robot_mjcf: str | Path | None) -> None:
        """Per-tick tables of the plan at the loop's rate: row 0 standing, row i + 1 the i-th tick after the trigger
        (``physics_rate`` sampling of ``JumpEnv._init_control_tables`` at this ``dt``)."""
        cfg, dt, dec = self.cfg, self.dt, self.decimation
        n_sub = int(np.ceil(reference.duration / dt)) + dec
        ts = np.arange(n_sub) * dt
        q0 = reference.at(ts)["joint_pos"]
        q1 = reference.at(ts + dt)["joint_pos"]
        stand = reference.at(0.0)["joint_pos"][None]
        self.law_q = np.concatenate([stand, q0])
        self.law_dq = np.concatenate([np.zeros((1, q0.shape[1])), (q1 - q0) / dt])
        self.law_tau = np.zeros_like(self.law_q)
        if cfg.action_offset == "reference" and cfg.feedforward:
            mjcf = robot_mjcf if robot_mjcf is not None else _robot_path(cfg.robot_mjcf)
            torque_ref = replace(reference, joint_tau=plan_torques(reference, cfg.feedforward_model, mjcf))
            tau = torque_ref.interval_mean("joint_tau", ts, dt)
            self.law_tau = np.concatenate([torque_ref.joint_tau[:1], tau])
        else:
            self.law_dq = np.zeros_like(self.law_q)  # the PD's target speed is zero without the feedforward

    # ------------------------------------------------------------------ the loop
    def reset(self) -> None:
        """Back to the start: no tick done, zero previous action, the trigger as given at construction."""
        self.tick_count = 0
        self.action = np.zeros(self.cfg.num_actions)
        self.reflex_offset = np.zeros(self.cfg.num_actions)
        self.last_obs: np.ndarray | None = None

    def trigger(self) -> None:
        """Start the jump at the next policy step (an operator's command on a robot)."""
        if self.trigger_step is None:
            self.trigger_step = -(-self.tick_count // self.decimation)

    @property
    def policy_step(self) -> int:
        """Policy steps begun so far minus one (the index of the action being held)."""
        return (self.tick_count - 1) // self.decimation

    def observation(self, state: RobotState, step: int) -> np.ndarray:
        """The policy's observation at policy step ``step`` (``JumpEnv._compute_observations``, no noise)."""
        triggered = self.trigger_step is not None and step >= self.trigger_step
        k = 0 if not triggered else min(step - self.trigger_step, len(self.ref_obs_q) - 1)
        values = {
            "ang_vel": np.asarray(state.base_ang_vel, dtype=float),
            "gravity": gravity_in_body(state.base_quat),
            "joint_pos": np.asarray(state.joint_pos, dtype=float),
            "joint_vel": np.asarray(state.joint_vel, dtype=float),
            "actions": self.action,
            "ref_joint_pos": self.ref_obs_q[k],
            "trigger": np.array([1.0 if triggered else 0.0]),
        }
        parts = []
        for term in self.cfg.obs_terms:
            v = values[term.name] - self.default_q if term.minus_default else values[term.name]
            parts.append(v * term.scale)
        return np.concatenate(parts).astype(np.float32)

    def step(self, state: RobotState) -> JointCommand:
        """One motor tick: a new action every ``decimation`` ticks, then this tick's joint command."""
        if self.tick_count % self.decimation == 0:
            step = self.tick_count // self.decimation
            obs = self.observation(state, step)
            out = np.asarray(self.policy(obs[None]), dtype=float).reshape(-1)
            if out.shape != (self.cfg.num_actions,) or not np.isfinite(out).all():
                raise ValueError(f"the policy returned {out.shape} actions (finite: {bool(np.isfinite(out).all())}), "
                                 f"the robot needs {self.cfg.num_actions} finite ones")
            self.action = np.clip(out, -self.cfg.action_clip, self.cfg.action_clip)
            self.reflex_offset = self.reflex(state, step)
            self.last_obs = obs
        cmd = self.command(self.tick_count)
        self.tick_count += 1
        return cmd

    def command(self, tick: int) -> JointCommand:
        """The joint command of ``tick`` for the action being held (the feedforward PD law)."""
        scaled = self.cfg.action_scale * self.action + self.reflex_offset
        if self.cfg.action_offset != "reference":
            q = self.default_q + scaled
            return JointCommand(q, np.zeros_like(q), self.kp, self.kd, np.zeros_like(q))
        if self.trigger_step is None:
            row = 0
        else:
            row = int(np.clip(tick - self.trigger_step * self.decimation + 1, 0, len(self.law_q) - 1))
        return JointCommand(self.law_q[row] + scaled, self.law_dq[row], self.kp, self.kd, self.law_tau[row])


def _robot_path(mjcf: str) -> Path:
    """A config's robot file: relative names are taken from the repository root (as the task's asset.file)."""
    from legged_jump import ROOT_DIR

    p = Path(mjcf)
    return p if p.is_absolute() else ROOT_DIR / p
