"""Batched A1 physics behind a narrow interface: N independent worlds, one PD target per world per step.

``SimBackend`` (:mod:`legged_jump.sim.interface`) is what the jump task talks to; ``MujocoBackend`` implements it
on ``mujoco.rollout.Rollout``, whose C++ thread pool steps every world ``decimation`` substeps per call with the GIL
released. ``WarpBackend`` (:mod:`legged_jump.sim.warp_backend`) implements the same interface on MuJoCo Warp;
:func:`legged_jump.sim.factory.make_backend` picks one. The task never sees MuJoCo data structures.

Where each state field comes from (all vectorised, no per-world Python on ``step``):

* qpos / qvel and everything derived from them (base pose, base velocities, joint angles / rates) come from the
  rollout's *post-step* state. Free-joint qvel is (world linear velocity of the trunk origin, body-frame angular
  velocity), exactly the two base velocities the task wants.
* foot positions are the forward kinematics of that post-step qpos, computed in numpy from the model's own body
  offsets. (A ``framepos`` sensor would lag one physics step: MuJoCo evaluates sensors before integrating.)
* contacts, contact forces and actuator torques come from sensordata of each substep, i.e. what acted *during*
  that substep, which is the meaningful definition for forces.

On the CPU the state tensors share memory with numpy buffers that the backend writes (no torch ops on the hot
path); on another device they are copied from those buffers after each step.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import mujoco
import numpy as np
import torch
from mujoco import rollout as mj_rollout

from legged_jump.conventions import LEGS, quat_to_mat
from legged_jump.sim.interface import BOOL_FIELDS, SensorLayout, SimBackend, SimState, backend_models
from legged_jump.utils.helpers import available_cores

__all__ = ["LEGS", "MujocoBackend", "SimBackend", "SimState"]  # the last two re-exported from legged_jump.sim.interface

_STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
_CTRL_SPEC = mujoco.mjtState.mjSTATE_CTRL.value
_CTRL_XFRC_SPEC = _CTRL_SPEC | mujoco.mjtState.mjSTATE_XFRC_APPLIED.value
_MEMORY_FRACTION = 0.8  # refuse batches whose buffers would take more than this share of the available memory


def _allocate_state(shapes: dict[str, tuple[int, ...]], dtype: torch.dtype,
                    device: torch.device) -> tuple[SimState, dict[str, np.ndarray], bool]:
    """State tensors plus host numpy arrays the backend writes into.

    On the CPU the tensors *share memory* with the numpy arrays (``torch.from_numpy``), so publishing a step is pure
    numpy: no torch intra-op thread pool wakes up next to the rollout threads. On another device the host arrays
    are a staging area copied over after each write. Tensors are created outside inference mode so they stay
    writable both inside and outside it.
    """
    np_dtype = torch.empty(0, dtype=dtype).numpy().dtype
    host = {k: np.zeros(s, dtype=bool if k in BOOL_FIELDS else np_dtype) for k, s in shapes.items()}
    shared = device.type == "cpu"
    with torch.inference_mode(False):
        if shared:
            tensors = {k: torch.from_numpy(v) for k, v in host.items()}
        else:
            tensors = {k: torch.zeros(s, dtype=torch.bool if k in BOOL_FIELDS else dtype, device=device)
                       for k, s in shapes.items()}
    return SimState(**tensors), host, shared


class MujocoBackend(SimBackend):
    """``SimBackend`` on ``mujoco.rollout`` with a persistent thread pool (one thread per available core).

    Physics is deterministic: each world starts every call from its own stored state with a zeroed solver warm
    start, so results do not depend on the thread count or on how worlds are chunked across threads. (Zeroing the
    warm start changes trajectories by ~1e-13 relative to one long ``mj_step`` run, see the tests.) The physics
    draws no random numbers, so a backend takes no seed: randomness (start noise, friction draws) is the task's.
    """

    def __init__(self, models: mujoco.MjModel | Sequence[mujoco.MjModel], num_worlds: int, decimation: int = 4,
                 nthread: int | None = None, device: str | torch.device = "cpu",
                 dtype: torch.dtype = torch.float32) -> None:
        self.models = backend_models(models, num_worlds, decimation)
        m = self.models[0]
        self.num_worlds, self.decimation = int(num_worlds), int(decimation)
        self.device, self.dtype = torch.device(device), dtype
        self._nstate = mujoco.mj_stateSize(m, _STATE_SPEC)
        self._ncontrol_xfrc = mujoco.mj_stateSize(m, _CTRL_XFRC_SPEC)
        _check_memory(self.num_worlds, self._bytes_per_world(m))

        self.nthread = _default_nthread() if nthread is None else int(nthread)
        if self.nthread < 1:
            raise ValueError(f"nthread must be at least 1, got {nthread}")
        self._pool = mj_rollout.Rollout(nthread=self.nthread if self.nthread > 1 else 0)
        self._datas = [mujoco.MjData(m) for _ in range(self.nthread)]
        self._scratch = mujoco.MjData(m)  # for resets (mj_forward on the reset worlds only)
        self.diverged_count = 0  # worlds found blown up since construction (each reset by MuJoCo, then by the task)

        self.model_index = np.zeros(self.num_worlds, dtype=np.int64)
        self._world_models = [m] * self.num_worlds
        self._layout = SensorLayout(m)
        self._kin = _FootKinematics(m)
        self._alloc_buffers(m)
        shapes = SimState.shapes(self.num_worlds, m.nq, m.nv, m.nu, self.decimation)
        self.state, self._host, self._shared = _allocate_state(shapes, dtype, self.device)
        self._reset_all_to_home(m)

    # ------------------------------------------------------------------ hot path
    def step(self, targets: torch.Tensor) -> None:
        """Targets (N, 12) are held for all ``decimation`` substeps; (N, decimation, 12) gives each substep its own
        (the plan's targets and feedforward at the physics rate, while the policy acts once per step)."""
        nu = self.model.nu
        per_substep = tuple(targets.shape) == (self.num_worlds, self.decimation, nu)
        shape = (self.num_worlds, self.decimation, nu) if per_substep else (self.num_worlds, nu)
        target_np = _as_numpy(targets, shape, "targets")
        if not np.isfinite(target_np).all():
            raise ValueError("targets contain NaN or inf")
        sub = target_np if per_substep else target_np[:, None, :]
        if self._xfrc_active:
            spec, control = _CTRL_XFRC_SPEC, self._control
            control[:, :, :nu] = sub
        else:
            spec, control = _CTRL_SPEC, self._control_ctrl
            control[:] = sub
        self._pool.rollout(self._world_models, self._datas, self._state0, control, control_spec=spec,
                           skip_checks=True, nstep=self.decimation, state=self._state_out,
                           sensordata=self._sens_out)
        self._detect_divergence()
        self._state0[:] = self._state_out[:, -1]
        self._publish(None, self._state_out, self._sens_out)

    def _detect_divergence(self) -> None:
        """Flag worlds whose physics blew up during this step.

        When an acceleration, velocity or position exceeds MuJoCo's bounds (the "huge value in QACC" warning),
        ``mj_step`` silently resets that world's data to ``qpos0``, which also sets its clock back to 0. The rollout's
        per-thread data cannot tell which world it was, but the clock can: every world must end the step exactly
        ``decimation`` timesteps after it began. A NaN/inf that slipped through is flagged as well.
        """
        expected = self._state0[:, 0] + self.decimation * self.dt
        end = self._state_out[:, -1]
        bad = np.abs(end[:, 0] - expected) > 0.5 * self.dt
        bad |= ~np.isfinite(end).all(axis=1)
        self._host["diverged"][:] = bad
        self.diverged_count += int(bad.sum())

    # ------------------------------------------------------------------ resets and settings
    def reset(self, env_ids: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None:
        m = self.model
        ids = self._check_ids(env_ids)
        qpos_np = _as_numpy(qpos, (len(ids), m.nq), "qpos")
        qvel_np = _as_numpy(qvel, (len(ids), m.nv), "qvel")
        if not (np.isfinite(qpos_np).all() and np.isfinite(qvel_np).all()):
            raise ValueError("reset state contains NaN or inf")
        sens = np.empty((len(ids), m.nsensordata))
        d = self._scratch
        for row, world in enumerate(ids):  # reset worlds only; not the per-step hot path
            self._forward_world(self._world_models[world], d, qpos_np[row], qvel_np[row])
            mujoco.mj_getState(self._world_models[world], d, self._state0[world], _STATE_SPEC)
            sens[row] = d.sensordata
        sub_state = np.repeat(self._state0[ids][:, None, :], self.decimation, axis=1)
        sub_sens = np.repeat(sens[:, None, :], self.decimation, axis=1)
        sub_sens[..., self._layout.torque] = 0.0  # no torque has acted since the reset
        self._host["diverged"][ids] = False
        self._publish(ids, sub_state, sub_sens)

    def set_model_index(self, env_ids: torch.Tensor, idx: torch.Tensor) -> None:
        ids = self._check_ids(env_ids)
        idx_np = np.asarray(_as_numpy(idx, (len(ids),), "idx", dtype=np.int64))
        if idx_np.size and (idx_np.min() < 0 or idx_np.max() >= len(self.models)):
            raise ValueError(f"model index must lie in [0, {len(self.models)}), got range "
                             f"[{idx_np.min()}, {idx_np.max()}]")
        self.model_index[ids] = idx_np
        self._world_models = [self.models[i] for i in self.model_index]

    def set_external_wrench(self, body_name: str, wrench: torch.Tensor) -> None:
        m = self.model
        body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, body_name)
        if body < 0:
            raise ValueError(f"unknown body {body_name!r}")
        w = _as_numpy(wrench, (self.num_worlds, 6), "wrench")
        self._xfrc[:, body] = w
        # The wrench sits after ctrl in each control vector and is constant across substeps: write it once here.
        self._control[:, :, m.nu:] = self._xfrc.reshape(self.num_worlds, 1, -1)
        active = bool(np.any(self._xfrc))
        if self._xfrc_active and not active:
            for d in self._datas:  # the rollout leaves unspecified inputs as they are in its per-thread data
                d.xfrc_applied[:] = 0.0
        self._xfrc_active = active

    def close(self) -> None:
        """Stop the thread pool (also done at garbage collection)."""
        if getattr(self, "_pool", None) is not None:
            self._pool.close()
            self._pool = None

    def __del__(self) -> None:
        self.close()

    # ------------------------------------------------------------------ internals
    def _bytes_per_world(self, m: mujoco.MjModel) -> int:
        float_count = (self._nstate * (2 * self.decimation + 1) + m.nsensordata * 2 * self.decimation
                       + (self._ncontrol_xfrc + m.nu) * self.decimation + 6 * m.nbody)
        state_count = 3 * (m.nq + m.nv) + 12 * m.nu + 4 * self.decimation * m.nu + 60
        return 8 * float_count + 8 * state_count + 64

    def _alloc_buffers(self, m: mujoco.MjModel) -> None:
        n, dec = self.num_worlds, self.decimation
        self._state0 = np.zeros((n, self._nstate))
        self._state_out = np.zeros((n, dec, self._nstate))
        self._sens_out = np.zeros((n, dec, m.nsensordata))
        self._control_ctrl = np.zeros((n, dec, m.nu))
        self._control = np.zeros((n, dec, self._ncontrol_xfrc))
        self._xfrc = np.zeros((n, m.nbody, 6))
        self._xfrc_active = False
        self._packed = np.zeros((n, self._layout.width))  # per-world row of everything a task reads

    def _reset_all_to_home(self, m: mujoco.MjModel) -> None:
        """Start every world in the ``home`` keyframe (qpos0 if the model has none); one forward, then tiled."""
        key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home")
        qpos = m.key_qpos[key].copy() if key >= 0 else m.qpos0.copy()
        d = self._scratch
        self._forward_world(m, d, qpos, np.zeros(m.nv))
        mujoco.mj_getState(m, d, self._state0[0], _STATE_SPEC)
        self._state0[:] = self._state0[0]
        self._state_out[:] = self._state0[:, None, :]
        self._sens_out[:] = d.sensordata
        self._sens_out[..., self._layout.torque] = 0.0
        self._publish(None, self._state_out, self._sens_out)

    @staticmethod
    def _forward_world(m: mujoco.MjModel, d: mujoco.MjData, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Load one world's state into ``d`` and run mj_forward, with the same inputs a rollout step would see."""
        mujoco.mj_resetData(m, d)
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        d.ctrl[:] = qpos[-m.nu:]  # hold the current pose: contact forces at reset are those of a zero PD error
        mujoco.mj_forward(m, d)

    def _check_ids(self, env_ids: torch.Tensor) -> np.ndarray:
        ids = np.asarray(torch.as_tensor(env_ids).detach().cpu().numpy(), dtype=np.int64).reshape(-1)
        if torch.as_tensor(env_ids).dim() != 1:
            raise ValueError(f"env_ids must have shape (k,), got {tuple(torch.as_tensor(env_ids).shape)}")
        if ids.size and (ids.min() < 0 or ids.max() >= self.num_worlds):
            raise ValueError(f"env_ids must lie in [0, {self.num_worlds}), got range [{ids.min()}, {ids.max()}]")
        if np.unique(ids).size != ids.size:
            raise ValueError("env_ids contains duplicates")
        return ids

    def _publish(self, ids: np.ndarray | None, sub_state: np.ndarray, sub_sens: np.ndarray) -> None:
        """Write the state of worlds ``ids`` (all when None) from their substep states (k, dec, nstate) and
        sensordata (k, dec, nsens).

        Everything a task reads is first gathered into one packed float64 row per world (one numpy gather), then
        written into the state arrays by slices: a few dozen vectorised copies whatever the number of worlds.
        """
        lay, host = self._layout, self._host
        packed = self._packed if ids is None else np.empty((len(ids), lay.width))
        packed[:, :lay.n_state_cols] = sub_state[:, -1, lay.qpos.start:lay.qvel.stop]
        np.take(sub_sens[:, -1], lay.sens_cols, axis=1, out=packed[:, lay.n_state_cols:])
        qpos, qvel = packed[:, lay.p_qpos], packed[:, lay.p_qvel]
        floats = {
            "qpos": qpos, "qvel": qvel, "base_pos": qpos[:, 0:3], "base_quat": qpos[:, 3:7],
            "base_lin_vel": qvel[:, 0:3], "base_ang_vel": qvel[:, 3:6], "joint_pos": qpos[:, 7:],
            "joint_vel": qvel[:, 6:], "joint_torque": packed[:, lay.p_torque], "foot_pos": self._kin(qpos),
            # contact sensors report the force geom1 (the foot) exerts on the ground: negate for the force on it
            "foot_force": -packed[:, lay.p_foot_force].reshape(-1, 4, 3),
            "substep_joint_torque": sub_sens[:, :, lay.torque], "substep_joint_vel": sub_state[:, :, lay.joint_vel],
        }
        flags = {"foot_contact": packed[:, lay.p_foot_found], "trunk_contact": packed[:, lay.p_trunk],
                 "leg_contact": packed[:, lay.p_legs]}
        if ids is None:
            for name, value in floats.items():
                np.copyto(host[name], value, casting="unsafe")
            for name, value in flags.items():
                np.greater(value, 0.0, out=host[name])
        else:
            for name, value in floats.items():
                host[name][ids] = value
            for name, value in flags.items():
                host[name][ids] = value > 0.0
        if not self._shared:
            self._upload(ids)

    def _upload(self, ids: np.ndarray | None) -> None:
        """Copy the host arrays of worlds ``ids`` (all when None) to the state tensors on the device."""
        index = None if ids is None else torch.from_numpy(ids).to(self.device)
        for name, array in self._host.items():
            target = getattr(self.state, name)
            if index is None:
                target.copy_(torch.from_numpy(array))
            else:
                target.index_copy_(0, index, torch.from_numpy(array[ids]).to(self.device))


class _FootKinematics:
    """Batched forward kinematics trunk -> foot site for the four legs, from the compiled model's offsets.

    Why not a sensor: sensors are evaluated before MuJoCo integrates, so a framepos sensor would lag the returned
    qpos by one physics step; this keeps foot positions consistent with base pose and joint angles.
    Points are carried from the foot frame up to the world with Rodrigues' formula on vectors (elementwise ops on
    (N, 4, 3) tensors), which is far cheaper in torch than batches of tiny 3x3 matrix products.
    """

    def __init__(self, m: mujoco.MjModel) -> None:
        trunk = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "trunk")
        chains = [self._chain(m, f"{leg}_foot", trunk) for leg in LEGS]
        depth = len(chains[0][0])
        if any(len(c[0]) != depth for c in chains):
            raise ValueError("all legs must have the same number of bodies between trunk and foot")
        joints = np.array([c[1] for c in chains])  # (4, depth)
        if np.any((joints >= 0) != (joints[:1] >= 0)):
            raise ValueError("all legs must have their joints at the same depth")
        self.body_pos = np.array([[m.body_pos[b] for b in c[0]] for c in chains])  # (4, D, 3)
        self.body_rot = np.array([[quat_to_mat(m.body_quat[b]) for b in c[0]] for c in chains])  # (4, D, 3, 3)
        self.rotated = [not np.array_equal(self.body_rot[:, k], np.broadcast_to(np.eye(3), (4, 3, 3)))
                        for k in range(depth)]
        self.axis = np.array([[m.jnt_axis[j] if j >= 0 else np.zeros(3) for j in c[1]] for c in chains])
        self.anchor = np.array([[m.jnt_pos[j] if j >= 0 else np.zeros(3) for j in c[1]] for c in chains])
        self.qadr = [np.array([int(m.jnt_qposadr[j]) for j in joints[:, k]]) if joints[0, k] >= 0 else None
                     for k in range(depth)]
        self.site_pos = np.array([c[2] for c in chains])  # (4, 3)

    @staticmethod
    def _chain(m: mujoco.MjModel, site: str, trunk: int) -> tuple[list[int], list[int], np.ndarray]:
        sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, site)
        if sid < 0:
            raise ValueError(f"model lacks site {site!r}")
        bodies, joints = [], []
        b = int(m.site_bodyid[sid])
        while b != trunk:
            if b == 0:
                raise ValueError(f"site {site!r} is not below the trunk")
            if m.body_jntnum[b] > 1 or (m.body_jntnum[b] == 1
                                        and m.jnt_type[m.body_jntadr[b]] != mujoco.mjtJoint.mjJNT_HINGE):
                raise ValueError(f"body {m.body(b).name!r}: only one hinge joint per leg body is supported")
            bodies.append(b)
            joints.append(int(m.body_jntadr[b]) if m.body_jntnum[b] == 1 else -1)
            b = int(m.body_parentid[b])
        return bodies[::-1], joints[::-1], m.site_pos[sid].copy()

    def __call__(self, qpos: np.ndarray) -> np.ndarray:
        """World foot positions (k, 4, 3) for free-base qpos (k, nq), float64."""
        v = np.broadcast_to(self.site_pos, (qpos.shape[0], 4, 3))
        for k in reversed(range(self.body_pos.shape[1])):  # foot frame -> ... -> trunk frame
            if self.qadr[k] is not None:
                anchor = self.anchor[:, k]
                v = _rotate_about_axis(v - anchor, self.axis[:, k], qpos[:, self.qadr[k]]) + anchor
            if self.rotated[k]:
                v = np.einsum("lij,nlj->nli", self.body_rot[:, k], v)
            v = v + self.body_pos[:, k]
        return qpos[:, None, 0:3] + _quat_rotate(qpos[:, None, 3:7], v)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (np.cross is several times slower on small trailing dims)."""
    ax, ay, az = a[..., 0], a[..., 1], a[..., 2]
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    return np.stack((ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx), axis=-1)


def _rotate_about_axis(v: np.ndarray, axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rodrigues: rotate vectors v (N, L, 3) about unit axes (L, 3) by angles (N, L)."""
    c, s = np.cos(angle)[..., None], np.sin(angle)[..., None]
    axis = np.broadcast_to(axis, v.shape)
    return v * c + _cross(axis, v) * s + axis * ((axis * v).sum(-1, keepdims=True) * (1.0 - c))


def _quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors v (..., 3) by wxyz quaternions q (..., 4), normalised here as MuJoCo does."""
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, u = q[..., :1], np.broadcast_to(q[..., 1:], v.shape)
    t = 2.0 * _cross(u, v)
    return v + w * t + _cross(u, t)


def _as_numpy(x: torch.Tensor | np.ndarray, shape: tuple[int, ...], name: str,
              dtype: type = np.float64) -> np.ndarray:
    """Contiguous numpy copy/view of ``x`` with the expected ``shape``; a wrong shape raises ValueError."""
    if isinstance(x, torch.Tensor):
        x = x.detach().to("cpu")
        arr = x.numpy()
    else:
        arr = np.asarray(x)
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {arr.shape}")
    return np.ascontiguousarray(arr, dtype=dtype)


def _default_nthread() -> int:
    """One rollout thread per core this process may run on."""
    return available_cores()


def _available_memory() -> int | None:
    """Bytes of memory available to allocate (MemAvailable on Linux), or None when unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_AVPHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return None


def _check_memory(num_worlds: int, bytes_per_world: int) -> None:
    """Refuse, before allocating anything, a batch whose buffers would not fit in memory."""
    need = num_worlds * bytes_per_world
    available = _available_memory()
    if available is not None and need > _MEMORY_FRACTION * available:
        raise MemoryError(f"{num_worlds} worlds need about {need / 2**30:.2f} GiB of buffers "
                          f"({bytes_per_world} B per world) but only {available / 2**30:.2f} GiB is available "
                          f"(limit {_MEMORY_FRACTION:.0%}); use fewer worlds")
