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
    paths.append(_terrain_figure(ref, prefix))
    return paths


def _terrain_figure(ref: JumpReference, prefix: Path) -> Path:
    """Top and side views: the start and landing grounds (footprints, heights), the footholds, feet and trunk paths.

    The grounds are the ones the plan was judged by (``checks.ground_violation``): each footprint is the rectangle
    under its four foot centres grown by the foot radius, at the height of its feet's bottoms.
    """
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    k = ref.knots
    radius = float(ref.meta["robot"]["foot_radius"])
    start, land = np.asarray(k["stance_contacts"]), np.asarray(k["landing_contacts"])
    grounds = [(start, "start ground", "tab:green"), (land, "landing ground", "tab:orange")]
    fig, (top, side) = plt.subplots(1, 2, figsize=(13, 4.8))
    for feet, label, color in grounds:
        lo, hi = feet[:, :2].min(axis=0) - radius, feet[:, :2].max(axis=0) + radius
        z = float(feet[:, 2].min()) - radius
        top.add_patch(Rectangle(lo, *(hi - lo), color=color, alpha=0.25, label=f"{label} (z = {z:.2f} m)"))
        side.plot([lo[0], hi[0]], [z, z], color=color, lw=4, alpha=0.6, label=label)
    for i, leg in enumerate(LEGS):
        line = top.plot(ref.foot_pos[:, i, 0], ref.foot_pos[:, i, 1], lw=0.8, label=f"{leg} foot")[0]
        side.plot(ref.foot_pos[:, i, 0], ref.foot_pos[:, i, 2] - radius, lw=0.8, color=line.get_color())
    top.scatter(start[:, 0], start[:, 1], marker="o", color="k", zorder=3, label="start footholds")
    top.scatter(land[:, 0], land[:, 1], marker="x", color="m", s=60, zorder=3, label="landing footholds")
    top.plot(ref.base_pos[:, 0], ref.base_pos[:, 1], "k--", lw=1, label="trunk")
    side.plot(ref.base_pos[:, 0], ref.base_pos[:, 2], "k--", lw=1, label="trunk origin")
    side.scatter(land[:, 0], land[:, 2] - radius, marker="x", color="m", s=60, zorder=3)
    t = ref.target
    top.set(xlabel="x [m]", ylabel="y [m]", aspect="equal", title="top view: footholds and grounds")
    side.set(
        xlabel="x [m]",
        ylabel="z [m]",
        title=f"side view (feet: sphere bottoms); target d={t['distance']:g} y={t['lateral']:g} z={t['height']:g}",
    )
    top.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=4)
    side.legend(fontsize=7, loc="best")
    top.grid(alpha=0.3)
    side.grid(alpha=0.3)
    return _save(fig, prefix, "terrain")


def _save(fig, prefix: Path, name: str) -> Path:
    import matplotlib.pyplot as plt

    path = prefix.with_name(f"{prefix.name}_{name}.png")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
