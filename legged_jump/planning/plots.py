"""Figures of a planned jump (CoM path, ground forces, joint angles, joint torques) for quick inspection."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .reference import JumpReference
from .robot import JOINTS_PER_LEG, LEGS


def _phases(ax, ref: JumpReference) -> None:
    """Shade the flight phase so every panel shows take-off and touch-down."""
    ax.axvspan(ref.t_takeoff, ref.t_touchdown, color="0.9", zorder=0)
    ax.grid(alpha=0.3)


def plot_reference(ref: JumpReference, prefix: str | Path) -> list[Path]:
    """Write ``<prefix>_com.png``, ``_grf.png``, ``_joints.png``, ``_torques.png``; returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    prefix = Path(prefix)
    prefix.parent.mkdir(parents=True, exist_ok=True)
    paths = []

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    axes[0].plot(ref.com_pos[:, 0], ref.com_pos[:, 2], label="CoM")
    axes[0].plot(ref.base_pos[:, 0], ref.base_pos[:, 2], "--", label="trunk origin")
    axes[0].set(xlabel="x [m]", ylabel="z [m]", title="side view", aspect="equal")
    axes[0].legend()
    for j, lab in enumerate("xyz"):
        axes[1].plot(ref.t, ref.com_vel[:, j], label=f"v_{lab}")
    _phases(axes[1], ref)
    axes[1].set(xlabel="t [s]", ylabel="CoM velocity [m/s]")
    axes[1].legend()
    paths.append(_save(fig, prefix, "com"))

    k = ref.knots
    fig, axes = plt.subplots(1, 3, figsize=(14, 4), sharex=True)
    for c, lab in enumerate("xyz"):
        for i, leg in enumerate(LEGS):
            axes[c].plot(k["stance_t"], k["stance_grf"][:, i, c], label=leg)
        _phases(axes[c], ref)
        axes[c].set(xlabel="t [s]", ylabel=f"f_{lab} [N]")
    axes[0].legend()
    fig.suptitle("ground reaction forces (stance)")
    paths.append(_save(fig, prefix, "grf"))

    fig, axes = plt.subplots(1, 3, figsize=(14, 4), sharex=True)
    for c, joint in enumerate(JOINTS_PER_LEG):
        for i, leg in enumerate(LEGS):
            axes[c].plot(ref.t, ref.joint_pos[:, 3 * i + c], label=leg)
        _phases(axes[c], ref)
        axes[c].set(xlabel="t [s]", ylabel=f"{joint} [rad]")
    axes[0].legend()
    paths.append(_save(fig, prefix, "joints"))

    fig, axes = plt.subplots(1, 3, figsize=(14, 4), sharex=True)
    limit = float(np.min(ref.meta["robot"]["torque_limit"]))
    for c, joint in enumerate(JOINTS_PER_LEG):
        for i, leg in enumerate(LEGS):
            axes[c].plot(k["stance_t"], k["stance_tau"][:, 3 * i + c], label=leg)
        for s in (-1, 1):
            axes[c].axhline(s * limit, color="r", ls=":")
        _phases(axes[c], ref)
        axes[c].set(xlabel="t [s]", ylabel=f"{joint} torque [N m]")
    axes[0].legend()
    fig.suptitle("joint torques -J(q)^T f (stance)")
    paths.append(_save(fig, prefix, "torques"))
    return paths


def _save(fig, prefix: Path, name: str) -> Path:
    import matplotlib.pyplot as plt

    path = prefix.with_name(f"{prefix.name}_{name}.png")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
