"""One trial next to its plan: trunk x / z, pitch, joint angles and torques against the plan over time.

Why: a score says *that* a jump failed; this figure says *where* the execution leaves the plan (late take-off, too
little height, a pitch that builds up in flight, a calf at its torque limit on landing). Time is measured from the
jump trigger, so plan and execution share one axis; the planned take-off and touch-down are marked.

Sources: :class:`TrialRecorder` (an ``on_step`` callback of :func:`legged_jump.rl.playback.rollout_jump`, used by
``play.py --plot``) or :func:`series_from_trace` (a kept evaluation trace, ``evaluate.py``'s ``traces.npz``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["TrialRecorder", "TrialSeries", "pitch_of", "plot_trial_vs_plan", "series_from_trace"]

LEGS = ("FR", "FL", "RR", "RL")
JOINTS = ("hip", "thigh", "calf")
_LEG_COLOURS = ("tab:red", "tab:orange", "tab:blue", "tab:green")


def pitch_of(quat: np.ndarray) -> np.ndarray:
    """Pitch (rad, nose down positive about +y) of wxyz quaternions (..., 4)."""
    w, x, y, z = np.moveaxis(np.asarray(quat, dtype=float), -1, 0)
    return np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))


@dataclass
class TrialSeries:
    """Executed and planned signals of one robot, time from the jump trigger (s), positions in its start frame."""

    t: np.ndarray  # (T,) executed
    base_pos: np.ndarray  # (T, 3)
    pitch: np.ndarray  # (T,)
    joint_pos: np.ndarray  # (T, 12)
    joint_tau: np.ndarray  # (T, 12) applied torque (mean over the policy step's substeps where known)
    plan_t: np.ndarray  # (P,)
    plan_base_pos: np.ndarray  # (P, 3)
    plan_pitch: np.ndarray  # (P,)
    plan_joint_pos: np.ndarray  # (P, 12)
    plan_joint_tau: np.ndarray | None  # (P, 12) the plan's feedforward torques, None where unknown
    t_takeoff: float
    t_touchdown: float
    torque_limit: float = 33.5


class TrialRecorder:
    """Records world ``index`` of an env at every policy step until its episode ends (a reset starts over)."""

    def __init__(self, index: int = 0) -> None:
        self.index = index
        self.rows: dict[str, list[np.ndarray]] = {k: [] for k in ("t", "base_pos", "quat", "joint_pos", "tau")}
        self.plan: dict[str, Any] | None = None
        self.done = False
        self._last_len = -1

    def __call__(self, env: Any) -> None:
        i = self.index
        length = int(env.episode_length_buf[i])
        if self.done or length <= self._last_len:  # the episode ended and the world was reset: stop here
            self.done = self._last_len >= 0
            return
        self._last_len = length
        if self.plan is None:
            self.plan = {
                "dt": float(env.step_dt),
                "base_pos": env.ref_base_pos.cpu().numpy().copy(),
                "quat": env.ref_base_quat.cpu().numpy().copy(),
                "joint_pos": env.ref_joint_pos.cpu().numpy().copy(),
                "tau": (env.ref_joint_tau.cpu().numpy().copy() if getattr(env.cfg.control, "feedforward", False)
                        and hasattr(env, "ref_joint_tau") else None),
                "t_takeoff": float(env.reference.t_takeoff),
                "t_touchdown": float(env.reference.t_touchdown),
            }
        st = env.state
        trigger = float(env.trigger_step[i]) * float(env.step_dt)
        self.rows["t"].append(np.array(length * float(env.step_dt) - trigger))
        self.rows["base_pos"].append((st.base_pos[i] - env.env_origins[i]).cpu().numpy().copy())
        self.rows["quat"].append(st.base_quat[i].cpu().numpy().copy())
        self.rows["joint_pos"].append(st.joint_pos[i].cpu().numpy().copy())
        self.rows["tau"].append(st.substep_joint_torque[i].mean(0).cpu().numpy().copy())

    def series(self) -> TrialSeries:
        if self.plan is None or not self.rows["t"]:
            raise ValueError("TrialRecorder recorded nothing: pass it as on_step to the rollout")
        r = {k: np.stack(v) for k, v in self.rows.items()}
        p = self.plan
        plan_t = np.arange(len(p["base_pos"])) * p["dt"]
        return TrialSeries(r["t"], r["base_pos"], pitch_of(r["quat"]), r["joint_pos"], r["tau"], plan_t,
                           p["base_pos"], pitch_of(p["quat"]), p["joint_pos"], p["tau"], p["t_takeoff"],
                           p["t_touchdown"])


def series_from_trace(trace: Any, reference: Any, torque_limit: float = 33.5) -> TrialSeries:
    """A kept evaluation trace (:class:`legged_jump.eval.scoring.TrialTrace`) with its plan as a TrialSeries."""
    ref = reference.resample(float(trace.dt))
    origin = np.asarray(trace.origin, dtype=float)
    dec = max(1, int(round(trace.dt / trace.physics_dt)))
    tau = np.asarray(trace.substep_torque, dtype=float).reshape(-1, dec, 12).mean(1)
    plan_tau = getattr(ref, "joint_tau", None)
    return TrialSeries(
        np.asarray(trace.t) - float(trace.trigger_time), np.asarray(trace.base_pos) - origin, pitch_of(trace.base_quat),
        np.asarray(trace.joint_pos), tau, np.asarray(ref.t), np.asarray(ref.base_pos), pitch_of(ref.base_quat),
        np.asarray(ref.joint_pos), None if plan_tau is None else np.asarray(plan_tau), float(reference.t_takeoff),
        float(reference.t_touchdown), float(torque_limit))


def plot_trial_vs_plan(s: TrialSeries, path: str | Path, title: str = "") -> Path:
    """A 3 x 3 figure: trunk x, z, pitch; hip / thigh / calf angles; hip / thigh / calf torques (all four legs).

    Solid lines: this trial; dashed: the plan (planned torques are the feedforward the PD was given, shown only
    when the controller used one). Written atomically as PNG.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ValueError(f"plot file must end in .png, got {path.name}")
    fig, axes = plt.subplots(3, 3, figsize=(13, 9), sharex=True)
    t_max = max(float(s.t[-1]), float(s.plan_t[-1]))
    t_min = min(float(s.t[0]), 0.0)

    def plan_line(ax: Any, y: np.ndarray, colour: str = "k", label: str | None = "plan") -> None:
        ax.plot(s.plan_t, y, "--", color=colour, lw=1.2, alpha=0.8, label=label)

    for j, (k, name) in enumerate(((0, "trunk x (m)"), (2, "trunk z (m)"))):
        ax = axes[0, j]
        ax.plot(s.t, s.base_pos[:, k], color="tab:purple", lw=1.8, label="trial")
        plan_line(ax, s.plan_base_pos[:, k])
        ax.set_ylabel(name)
    ax = axes[0, 2]
    ax.plot(s.t, np.rad2deg(s.pitch), color="tab:purple", lw=1.8, label="trial")
    plan_line(ax, np.rad2deg(s.plan_pitch))
    ax.set_ylabel("pitch (deg)")
    for j, joint in enumerate(JOINTS):
        for leg, (name, colour) in enumerate(zip(LEGS, _LEG_COLOURS, strict=True)):
            c = 3 * leg + j
            axes[1, j].plot(s.t, s.joint_pos[:, c], color=colour, lw=1.4, label=name)
            plan_line(axes[1, j], s.plan_joint_pos[:, c], colour, None)
            axes[2, j].plot(s.t, s.joint_tau[:, c], color=colour, lw=1.2, label=name)
            if s.plan_joint_tau is not None:
                plan_line(axes[2, j], s.plan_joint_tau[:, c], colour, None)
        axes[1, j].set_ylabel(f"{joint} angle (rad)")
        axes[2, j].set_ylabel(f"{joint} torque (N m)")
        for lim in (-s.torque_limit, s.torque_limit):
            axes[2, j].axhline(lim, color="0.5", lw=0.8, ls=":")
        axes[2, j].set_xlabel("time from the jump trigger (s)")
    for ax in axes.ravel():
        ax.axvspan(s.t_takeoff, s.t_touchdown, color="0.85", alpha=0.5, lw=0)  # planned flight
        ax.set_xlim(t_min, t_max)
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="best", fontsize=8)
    axes[1, 0].legend(loc="best", fontsize=8, ncol=2, title="solid: trial, dashed: plan", title_fontsize=8)
    fig.suptitle((title + "\n" if title else "") + "grey band: the plan's flight (take-off to touch-down)", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp.png")
    try:
        fig.savefig(tmp, dpi=90)
        tmp.replace(path)
    finally:
        plt.close(fig)
        if tmp.exists():
            tmp.unlink()
    return path
