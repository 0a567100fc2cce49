"""The conventions every part of legged_jump shares (docs/interfaces.md), defined once, below the planner and the
simulation that both use them.

* Leg order FR, FL, RR, RL: the MJCF's order of joints, foot sites and contact sensors (``<leg>_foot``), and the
  order of every per-leg array (feet, forces, contacts).
* Quaternions are wxyz (MuJoCo's order).
"""

from __future__ import annotations

import mujoco
import numpy as np

__all__ = ["LEGS", "quat_to_mat", "roll_pitch"]

LEGS: tuple[str, ...] = ("FR", "FL", "RR", "RL")


def quat_to_mat(quat: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a wxyz unit quaternion (numpy; for the MJCF's fixed body frames)."""
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=float))
    return mat.reshape(3, 3)


def roll_pitch(quat: np.ndarray) -> np.ndarray:
    """Roll and pitch (..., 2) of wxyz quaternions (ZYX Euler angles, as in the paper's figures)."""
    w, x, y, z = np.moveaxis(np.asarray(quat, dtype=float), -1, 0)
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    return np.stack([roll, pitch], axis=-1)
