"""Left-right mirror of a quadruped's state, read from its compiled MuJoCo model.

Mirroring the world in the trunk's sagittal (x-z) plane turns a jump straight ahead into the same jump with the
left and right legs swapped. PPO can use that (rsl-rl's ``Symmetry`` extension): every sample it collects also
teaches the mirrored sample, so a policy cannot drift into a one-sided habit such as yawing every jump to the left.

What maps to what is not written by hand: the partner of each joint is the joint whose name has the other side's
letter (``FR_hip_joint`` <-> ``FL_hip_joint``), and its sign comes from the two hinge axes at the model's
reference pose, so the MJCF stays the one source of the robot's geometry.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

__all__ = [
    "mirror_axial",
    "mirror_joint_map",
    "mirror_leg_order",
    "mirror_polar",
    "mirror_quat",
    "symmetric_robot_spec",
]

_SWAP = {"L": "R", "R": "L"}


def mirror_leg_order(legs: Sequence[str]) -> np.ndarray:
    """Index of each leg's partner, for legs named front/rear then side (``FR``, ``FL``, ``RR``, ``RL``)."""
    legs = list(legs)
    partners = [_partner_name(leg, leg) for leg in legs]
    missing = [f"{leg} -> {p}" for leg, p in zip(legs, partners, strict=True) if p not in legs]
    if missing:
        raise ValueError(f"legs without a mirror partner: {', '.join(missing)} (names must be like FR, FL, RR, RL)")
    return np.array([legs.index(p) for p in partners])


def mirror_joint_map(model: mujoco.MjModel, legs: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """For the actuated joints in actuator order: ``(perm, sign)`` so that the mirrored joint vector is
    ``sign * q[perm]``.

    A joint's partner has the same name with the leg's side letter swapped. Reflecting a hinge axis ``a`` in the
    x-z plane gives ``(a_x, -a_y, a_z)`` and reverses the sense of rotation, so the partner turns by
    ``-(a_reflected . b) * angle`` about its own axis ``b``: abduction joints (axis along x) change sign, thigh and
    calf joints (axis along y) keep it. Raises ValueError when the model is not left-right symmetric.
    """
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    joints = [int(model.actuator_trnid[i, 0]) for i in range(model.nu)]
    names = [model.joint(j).name for j in joints]
    perm = np.empty(model.nu, dtype=int)
    sign = np.empty(model.nu)
    for i, (j, name) in enumerate(zip(joints, names, strict=True)):
        leg = next((leg for leg in legs if name.startswith(leg)), None)
        if leg is None:
            raise ValueError(f"joint '{name}' belongs to none of the legs {list(legs)}")
        partner = _partner_name(name, leg)
        if partner not in names:
            raise ValueError(f"joint '{name}' has no mirror partner '{partner}' among the actuated joints")
        k = names.index(partner)
        a = data.xaxis[j] * np.array([1.0, -1.0, 1.0])
        dot = float(a @ data.xaxis[joints[k]])
        if abs(abs(dot) - 1.0) > 1e-6:
            raise ValueError(f"joints '{name}' and '{partner}' are not mirror images (reflected axes' dot {dot:.3f})")
        perm[i], sign[i] = k, -np.sign(dot)
    return perm, sign


def _partner_name(name: str, leg: str) -> str | None:
    """``name`` (which starts with ``leg``) with the leg's side letter swapped; None if it has no L/R side."""
    if len(leg) < 2 or leg[1] not in _SWAP:
        return None
    return leg[0] + _SWAP[leg[1]] + leg[2:] + name[len(leg):]


def _times(v, signs: tuple[float, ...]):
    """``v * signs`` along the last axis, for a numpy array or a torch tensor alike."""
    if isinstance(v, np.ndarray):
        return v * np.asarray(signs, dtype=v.dtype)
    return v * v.new_tensor(signs)


def mirror_polar(v):
    """A vector (position, velocity, force) reflected in the x-z plane: y changes sign (numpy or torch, last axis 3)."""
    return _times(v, (1.0, -1.0, 1.0))


def mirror_axial(w):
    """An axial vector (angular velocity, torque) under the same reflection: x and z change sign."""
    return _times(w, (-1.0, 1.0, -1.0))


def mirror_quat(q):
    """An orientation (w, x, y, z) under the reflection: ``M R M`` with ``M = diag(1, -1, 1)`` is (w, -x, y, -z)."""
    return _times(q, (1.0, -1.0, 1.0, -1.0))


def symmetric_robot_spec(spec: mujoco.MjSpec, legs: Sequence[str]) -> mujoco.MjSpec:
    """The robot of ``spec`` made exactly left-right symmetric in its mass distribution, in place (and returned).

    A body on the sagittal plane (``trunk``) gets its centre of mass on the plane and no x-y / y-z products of
    inertia; a body of a side (``FR_thigh``) and its partner (``FL_thigh``) get the mean of the one and the other's
    mirror image. For experiments only: the A1's MJCF puts the trunk's centre of mass 2.2 mm to the left, so its
    planned jumps and its policies are slightly one-sided, and a symmetric twin separates what that offset causes
    from what the learning does by itself (docs/training.md, session 9). Bodies with a diagonal inertia must have
    an identity ``iquat`` (their principal axes along the body's).
    """
    flip = np.array([1.0, -1.0, 1.0])
    flip_inertia = np.array([1.0, 1.0, 1.0, -1.0, 1.0, -1.0])  # ixx iyy izz ixy ixz iyz under y -> -y
    bodies = {b.name: b for b in spec.bodies if b.name and b.name != "world"}
    done: set[str] = set()
    for name, body in bodies.items():
        if name in done or not body.explicitinertial:
            continue
        leg = next((leg for leg in legs if name.startswith(leg)), None)
        partner = bodies.get(_partner_name(name, leg)) if leg is not None else None
        full = np.asarray(body.fullinertia, dtype=float)
        if np.isnan(full).any() and not np.allclose(body.iquat, [1.0, 0.0, 0.0, 0.0]):
            raise ValueError(f"body '{name}': a diagonal inertia with a rotated frame (iquat) is not supported")
        if partner is None:
            body.ipos = np.asarray(body.ipos) * np.array([1.0, 0.0, 1.0])
            if not np.isnan(full).any():
                body.fullinertia = full * np.array([1.0, 1.0, 1.0, 0.0, 1.0, 0.0])
            done.add(name)
            continue
        body.mass = partner.mass = 0.5 * (body.mass + partner.mass)
        ipos = 0.5 * (np.asarray(body.ipos) + flip * np.asarray(partner.ipos))
        body.ipos, partner.ipos = ipos, flip * ipos
        other = np.asarray(partner.fullinertia, dtype=float)
        if not (np.isnan(full).any() or np.isnan(other).any()):
            mean = 0.5 * (full + flip_inertia * other)
            body.fullinertia, partner.fullinertia = mean, flip_inertia * mean
        else:
            mean = 0.5 * (np.asarray(body.inertia) + np.asarray(partner.inertia))
            body.inertia = partner.inertia = mean
        done.update({name, partner.name})
    return spec
