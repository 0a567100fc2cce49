"""Batched quaternion helpers (wxyz, MuJoCo's order) on torch tensors."""

from __future__ import annotations

import torch


def quat_conj(q: torch.Tensor) -> torch.Tensor:
    """Conjugate (= inverse for unit quaternions)."""
    return torch.cat([q[..., :1], -q[..., 1:]], dim=-1)


def quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product a * b."""
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        dim=-1,
    )


def quat_rotate_inverse(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate world vectors ``v`` into the frame whose orientation is ``q`` (R(q)^T v)."""
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * torch.cross(u, v, dim=-1)
    return v - w * t + torch.cross(u, t, dim=-1)


def quat_rotate(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate body vectors ``v`` into the world (R(q) v)."""
    return quat_rotate_inverse(quat_conj(q), v)


def quat_error(q_ref: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
    """The quaternion difference q_ref (-) q as the vector part of q^-1 * q_ref, with w >= 0.

    Its norm is sin(theta / 2) for a rotation error theta: about theta / 2 for small errors, and it is
    smooth and bounded, which is what an exp(-||e / sigma||^2) tracking reward needs.
    """
    d = quat_mul(quat_conj(q), q_ref)
    sign = torch.where(d[..., :1] < 0, -1.0, 1.0)
    return d[..., 1:] * sign


def quat_to_euler_xyz(q: torch.Tensor) -> torch.Tensor:
    """Roll, pitch, yaw (rad) of wxyz quaternions."""
    w, x, y, z = q.unbind(-1)
    roll = torch.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = torch.asin(torch.clamp(2 * (w * y - z * x), -1.0, 1.0))
    yaw = torch.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return torch.stack([roll, pitch, yaw], dim=-1)


def spring_pull(point: torch.Tensor, anchor: torch.Tensor, stiffness: float | torch.Tensor,
                rest_length: float) -> torch.Tensor:
    """Force (N, 3) of a spring that only pulls (a band), on ``point`` (N, 3) toward ``anchor`` (N, 3):
    k * max(0, L - L0) along the band; ``stiffness`` a number or (N, 1). The evaluation's elastic band and the
    training's foot pull both use it."""
    vec = anchor - point
    length = torch.linalg.vector_norm(vec, dim=-1, keepdim=True)
    stretch = torch.clamp(length - rest_length, min=0.0)
    return stiffness * stretch * vec / torch.clamp(length, min=1e-9)
