"""Joint energy per leg, integrated at the physics rate (the paper's Fig. 8).

The paper compares the energy the front-left and front-right legs consumed through take-off and landing
recovery. A motor spends energy whether it does positive work (pushing off) or negative work (absorbing a
landing): an A1 has no regeneration worth counting. So the default measure integrates |tau * qdot|; the
positive-work-only variant is kept for comparison. The integral uses the torque and velocity of every physics
substep (the PD runs at the physics rate), not the 50 Hz policy samples, which would miss impact spikes.
"""

from __future__ import annotations

import numpy as np

from legged_jump.eval.scenarios import FEET

__all__ = ["LEG_JOINTS", "cumulative_energy", "energy_between", "joint_power", "leg_energy"]

LEG_JOINTS = {foot: slice(3 * i, 3 * i + 3) for i, foot in enumerate(FEET)}  # hip, thigh, calf of each leg


def joint_power(torque: np.ndarray, joint_vel: np.ndarray, mode: str = "abs") -> np.ndarray:
    """Mechanical power (..., 12) per joint: |tau qdot| ("abs") or max(tau qdot, 0) ("positive")."""
    p = np.asarray(torque, dtype=float) * np.asarray(joint_vel, dtype=float)
    if mode == "abs":
        return np.abs(p)
    if mode == "positive":
        return np.maximum(p, 0.0)
    raise ValueError(f"unknown energy mode '{mode}': use 'abs' or 'positive'")


def leg_energy(torque: np.ndarray, joint_vel: np.ndarray, dt: float, mode: str = "abs") -> np.ndarray:
    """Per-substep energy (S, 4) of each leg (FR, FL, RR, RL): the sum over its joints of power * dt."""
    p = joint_power(torque, joint_vel, mode)
    return np.stack([p[..., s].sum(axis=-1) for s in LEG_JOINTS.values()], axis=-1) * dt


def cumulative_energy(torque: np.ndarray, joint_vel: np.ndarray, dt: float, mode: str = "abs",
                      start: int = 0) -> np.ndarray:
    """Cumulative energy (S, 4) per leg from substep ``start`` on (zero before it), J.

    A rectangle rule on the substep samples: the PD torque is held over each physics step, so the step's
    energy is tau(k) qdot(k) dt with qdot at the end of the step (MuJoCo's semi-implicit integration).
    """
    e = leg_energy(torque, joint_vel, dt, mode)
    e[:start] = 0.0
    return np.cumsum(e, axis=0)


def energy_between(torque: np.ndarray, joint_vel: np.ndarray, dt: float, t0: float, t1: float,
                   time: np.ndarray, mode: str = "abs") -> np.ndarray:
    """Energy (4,) per leg consumed by the substeps ending in (t0, t1] (``time``: their end times)."""
    sel = (np.asarray(time) > t0 + 1e-12) & (np.asarray(time) <= t1 + 1e-12)
    return leg_energy(np.asarray(torque)[sel], np.asarray(joint_vel)[sel], dt, mode).sum(axis=0)
