"""``SimBackend`` on MuJoCo Warp: all worlds stepped by GPU kernels (or warp's CPU device), state kept on the device.

Why a second backend: the rollout backend is bound by CPU cores (docs/benchmarks.md); the paper's schedule needs a
GPU. This one takes the *same* compiled ``MjModel`` (``build_model``: MJCF, heightfield, boxes, PD actuators,
sensors) and the same friction bank, and fills the same :class:`~legged_jump.sim.interface.SimState`, so the task,
its configs and its rewards do not change.

How state meets torch: every ``SimState`` field is ``warp.to_torch`` of a warp array this backend owns, so the
tensors live on the simulation device and are written in place by warp kernels; nothing is copied to the host on
``step``. One ``step`` is a fixed sequence of kernels (``decimation`` × ``mujoco_warp.step``, a per-substep record
of torques and joint speeds, forward kinematics of the post-step ``qpos`` for the feet, one publish kernel); on a
CUDA device it is captured once in a CUDA graph and replayed. The reset of a subset of worlds is a mask-driven
graph as well: ``mujoco_warp.reset_data`` on the masked worlds, the requested state loaded, one ``forward`` (for
contacts and sensors at the reset state, as the rollout backend reports them), and a publish of the masked worlds.

Where each field comes from matches :class:`~legged_jump.sim.backend.MujocoBackend`: pose and velocities from the
post-step state; contacts, contact forces and actuator torques from the sensordata of the last substep; foot
positions from forward kinematics of the post-step ``qpos``.

Differences worth knowing (measured against the rollout backend in tests/test_warp_backend.py):

* float32 physics (the rollout backend is float64): trajectories agree to ~1e-4 m over a second of standing.
* MuJoCo (C) resets a world whose state blows up; warp does not. Here a world whose qpos/qvel is non-finite or
  beyond ``max_abs_state`` is *published as NaN* and flagged in :attr:`WarpBackend.diverged`, so the task's own
  NaN check ends that episode and the reset clears it.
* Contact and constraint buffers are fixed-size (``nconmax``, ``njmax`` per world). An overflow drops contacts,
  so it is checked every ``check_interval`` steps (one tiny device read): a warning by default (a long run goes
  on; the worlds concerned are mostly fallen robots about to be reset), an error with ``on_overflow="raise"``.
* Per-world model variants: the model fields the variants differ in (``geom_friction`` for a friction bank; box
  positions, sizes and bounds as well for the evaluation's one-scene-per-trial batches) are per-world model fields
  (``put_model(batch_sizes=...)``), and ``set_model_index`` writes the chosen variant's values into them. Variants
  may differ only in fields MuJoCo Warp batches this way (``_variant_tables`` refuses any other difference).
"""

from __future__ import annotations

import dataclasses
import os
import warnings
from collections.abc import Sequence

import mujoco
import numpy as np
import torch

from legged_jump.conventions import LEGS
from legged_jump.sim.interface import BOOL_FIELDS, SensorLayout, SimBackend, SimState, backend_models

__all__ = ["WarpBackend", "warp_available", "warp_device"]

# Overflows that mean contacts or constraints were dropped (solver iteration limits are not errors).
_BUFFER_OVERFLOWS = ("NEFC", "NJMAX_NNZ", "BROADPHASE", "NARROWPHASE", "CCD", "HFIELD")
_MAX_ABS_STATE = 1e10  # MuJoCo's mjMAXVAL: beyond this C MuJoCo declares the state unstable


def warp_available() -> str | None:
    """None when ``warp`` and ``mujoco_warp`` import and warp has a CPU device, else the reason they cannot run."""
    try:
        import mujoco_warp  # noqa: F401
        import warp as wp
    except ImportError as exc:
        return f"mujoco-warp is not installed ({exc}); pip install -e '.[warp]'"
    _quiet_init(wp)
    if wp.get_cuda_device_count() == 0 and not wp.is_cpu_available():
        return "warp has no CPU device on this machine (and no CUDA device)"
    return None


def warp_device(device: str | torch.device) -> str:
    """The warp device string for a torch device: ``cpu`` -> ``cpu``, ``cuda`` / ``cuda:1`` -> ``cuda:0`` / ``cuda:1``."""
    dev = torch.device(device)
    if dev.type == "cpu":
        return "cpu"
    if dev.type == "cuda":
        return f"cuda:{dev.index if dev.index is not None else torch.cuda.current_device()}"
    raise ValueError(f"the warp backend runs on 'cpu' or 'cuda[:N]', not {str(device)!r}")


def _quiet_init(wp) -> None:
    """Initialise warp without its per-module load lines (hundreds of them on the first step)."""
    if not os.environ.get("LEGGED_JUMP_WARP_VERBOSE"):
        wp.config.quiet = True
        wp.config.log_level = max(wp.config.log_level, wp.LOG_WARNING)
    wp.init()


def _kernels():
    """The backend's own warp kernels, defined on first use so that importing this module never needs warp."""
    import warp as wp

    @wp.kernel(enable_backward=False)
    def record_substep(k: int, qvel: wp.array2d(dtype=float), sensordata: wp.array2d(dtype=float),
                       torque_adr: int, vel_adr: int,
                       sub_tau: wp.array3d(dtype=float), sub_vel: wp.array3d(dtype=float)):
        w, j = wp.tid()
        sub_tau[w, k, j] = sensordata[w, torque_adr + j]
        sub_vel[w, k, j] = qvel[w, vel_adr + j]

    @wp.kernel(enable_backward=False)
    def set_ctrl(k: int, targets: wp.array3d(dtype=float), ctrl: wp.array2d(dtype=float)):
        w, j = wp.tid()
        ctrl[w, j] = targets[w, k, j]

    @wp.kernel(enable_backward=False)
    def load_state(mask: wp.array(dtype=wp.bool), qpos_in: wp.array2d(dtype=float), qvel_in: wp.array2d(dtype=float),
                   nq: int, nv: int, nu: int,
                   qpos: wp.array2d(dtype=float), qvel: wp.array2d(dtype=float), ctrl: wp.array2d(dtype=float)):
        w = wp.tid()
        if not mask[w]:
            return
        for i in range(nq):
            qpos[w, i] = qpos_in[w, i]
        for i in range(nv):
            qvel[w, i] = qvel_in[w, i]
        for i in range(nu):  # hold the current pose: contact forces at reset are those of a zero PD error
            ctrl[w, i] = qpos_in[w, nq - nu + i]

    @wp.kernel(enable_backward=False)
    def publish(use_mask: int, mask: wp.array(dtype=wp.bool), is_reset: int, max_abs: float,
                qpos: wp.array2d(dtype=float), qvel: wp.array2d(dtype=float),
                sensordata: wp.array2d(dtype=float), site_xpos: wp.array2d(dtype=wp.vec3),
                foot_site: wp.array(dtype=int), foot_found: wp.array(dtype=int), foot_force: wp.array(dtype=int),
                trunk_col: int, leg_cols: wp.array(dtype=int), torque_adr: int, nu: int, decimation: int,
                out_qpos: wp.array2d(dtype=float), out_qvel: wp.array2d(dtype=float),
                base_pos: wp.array2d(dtype=float), base_quat: wp.array2d(dtype=float),
                base_lin_vel: wp.array2d(dtype=float), base_ang_vel: wp.array2d(dtype=float),
                joint_pos: wp.array2d(dtype=float), joint_vel: wp.array2d(dtype=float),
                joint_torque: wp.array2d(dtype=float), foot_pos: wp.array3d(dtype=float),
                foot_contact: wp.array2d(dtype=wp.bool), foot_frc: wp.array3d(dtype=float),
                trunk_contact: wp.array(dtype=wp.bool), leg_contact: wp.array2d(dtype=wp.bool),
                sub_tau: wp.array3d(dtype=float), sub_vel: wp.array3d(dtype=float),
                diverged: wp.array(dtype=wp.bool)):
        w = wp.tid()
        if use_mask != 0:
            if not mask[w]:
                return
        nq = qpos.shape[1]
        nv = qvel.shape[1]
        bad = int(0)  # noqa: UP018 (warp needs int(0): a dynamic variable the loop may change)
        for i in range(nq):
            x = qpos[w, i]
            if not wp.isfinite(x) or wp.abs(x) > max_abs:
                bad = 1
        for i in range(nv):
            x = qvel[w, i]
            if not wp.isfinite(x) or wp.abs(x) > max_abs:
                bad = 1
        diverged[w] = bad != 0
        nan = wp.nan
        for i in range(nq):
            x = qpos[w, i]
            if bad != 0:
                x = nan
            out_qpos[w, i] = x
        for i in range(nv):
            x = qvel[w, i]
            if bad != 0:
                x = nan
            out_qvel[w, i] = x
        for i in range(3):
            base_pos[w, i] = out_qpos[w, i]
            base_lin_vel[w, i] = out_qvel[w, i]
            base_ang_vel[w, i] = out_qvel[w, 3 + i]
        for i in range(4):
            base_quat[w, i] = out_qpos[w, 3 + i]
        for j in range(nu):
            joint_pos[w, j] = out_qpos[w, nq - nu + j]
            joint_vel[w, j] = out_qvel[w, nv - nu + j]
            tau = sensordata[w, torque_adr + j]
            if is_reset != 0:
                tau = 0.0  # no torque has acted since the reset
            joint_torque[w, j] = tau
            if is_reset != 0:
                for k in range(decimation):
                    sub_tau[w, k, j] = 0.0
                    sub_vel[w, k, j] = out_qvel[w, nv - nu + j]
        for f in range(4):
            p = site_xpos[w, foot_site[f]]
            for i in range(3):
                foot_pos[w, f, i] = p[i]
                # contact sensors report the force the foot exerts on the ground: negate for the force on it
                foot_frc[w, f, i] = -sensordata[w, foot_force[f] + i]
            foot_contact[w, f] = sensordata[w, foot_found[f]] > 0.0
        trunk_contact[w] = sensordata[w, trunk_col] > 0.0
        for c in range(8):
            leg_contact[w, c] = sensordata[w, leg_cols[c]] > 0.0

    return set_ctrl, record_substep, load_state, publish


class WarpBackend(SimBackend):
    """``SimBackend`` on ``mujoco_warp``: ``num_worlds`` worlds in one warp ``Data``, state as device tensors.

    Args:
        models: one compiled model, or variants of it: a friction bank (``friction_bank``), or one scene per world
            (the evaluation's trials: other box positions, sizes, frictions). Variants may differ only in fields
            MuJoCo Warp can hold per world. World i starts on variant 0; ``set_model_index`` moves it.
        num_worlds, decimation: as :class:`~legged_jump.sim.backend.MujocoBackend`.
        device: torch device of the state tensors, which is also where the physics runs: ``cuda[:N]`` or ``cpu``
            (warp's CPU device: slow, single-threaded kernels, for tests and laptops without a GPU).
        nconmax, njmax: contacts / constraint rows allocated per world. Defaults: MuJoCo Warp's heuristic for
            ``nconmax`` (48 on flat ground, 128 with a heightfield) and room for every one of those contacts
            plus friction-loss and limit rows for ``njmax`` (its own heuristic, 64 on flat ground, is overrun by
            a robot lying on the floor: 12 friction-loss rows plus 4 per contact).
        on_overflow: "warn" or "raise" when a check finds dropped contacts or constraints.
        graph: capture ``step`` and ``reset`` in CUDA graphs (default: on CUDA devices with a warp memory pool).
        check_interval: policy steps between overflow checks (each is one small device-to-host read).
        max_abs_state: |qpos| or |qvel| beyond this counts as diverged (MuJoCo's own limit by default).
    """

    def __init__(self, models: mujoco.MjModel | Sequence[mujoco.MjModel], num_worlds: int, decimation: int = 4,
                 device: str | torch.device = "cpu", dtype: torch.dtype = torch.float32,
                 nconmax: int | None = None, njmax: int | None = None, graph: bool | None = None,
                 check_interval: int = 50, max_abs_state: float = _MAX_ABS_STATE, on_overflow: str = "warn") -> None:
        reason = warp_available()
        if reason is not None:
            raise RuntimeError(f"sim.backend='warp' cannot run: {reason}")
        import mujoco_warp as mjw
        import warp as wp

        self.models = backend_models(models, num_worlds, decimation)
        if dtype != torch.float32:
            raise ValueError(f"the warp backend computes in float32; dtype {dtype} is not supported")
        if check_interval < 1:
            raise ValueError(f"check_interval must be at least 1, got {check_interval}")
        if on_overflow not in ("warn", "raise"):
            raise ValueError(f"on_overflow must be 'warn' or 'raise', got {on_overflow!r}")
        self.on_overflow = on_overflow
        m = self.models[0]
        if m.nq - 7 != m.nu or m.nv - 6 != m.nu:
            raise ValueError(f"expected a floating base plus one actuated hinge per joint, got nq {m.nq}, "
                             f"nv {m.nv}, nu {m.nu}")
        self._wp, self._mjw = wp, mjw
        self.num_worlds, self.decimation = int(num_worlds), int(decimation)
        self.device = torch.device(device)
        if self.device.type == "cuda" and self.device.index is None:
            self.device = torch.device("cuda", torch.cuda.current_device())
        self.dtype = dtype
        self.wp_device = wp.get_device(warp_device(self.device))
        self.check_interval, self.max_abs_state = int(check_interval), float(max_abs_state)
        self._variants = _variant_tables(self.models, mjw)  # field -> (B, ...) values of each variant
        self._layout = SensorLayout(m)
        self._set_ctrl, self._record_substep, self._load_state, self._publish_kernel = _kernels()

        with wp.ScopedDevice(self.wp_device):
            self._m = mjw.put_model(m, batch_sizes=dict.fromkeys(self._variants, self.num_worlds))
            if nconmax is None:
                nconmax = _default_nconmax(m, mjw)
            if njmax is None:
                njmax = _default_njmax(m, nconmax)
            self._d = mjw.make_data(m, nworld=self.num_worlds, nconmax=nconmax, njmax=njmax)
            self.nconmax, self.njmax = int(self._d.naconmax // self.num_worlds), int(self._d.njmax)
            self._alloc()
        with torch.inference_mode(False):  # writable inside and outside rsl-rl's inference mode
            self.model_index = torch.zeros(self.num_worlds, dtype=torch.long, device=self.device)
            # each varying field's per-world warp array (N, ...) and the variants' values (B, ...) in its layout
            self._per_world_t = {name: wp.to_torch(getattr(self._m, name)) for name in self._variants}
            self._bank_t = {}
            for name, table in self._variants.items():
                view = self._per_world_t[name]
                bank = torch.as_tensor(table).reshape(len(self.models), *view.shape[1:])
                self._bank_t[name] = bank.to(device=self.device, dtype=view.dtype)
                view[:] = self._bank_t[name][0]
            # MuJoCo Warp places the geoms fixed to the world (floor, boxes) once, in make_data, from model 0; where
            # the variants move them, each world's placement is written with its variant (set_model_index)
            self._static = _static_geom_poses(self.models, self._variants)
            if self._static is not None:
                geoms, xpos, xmat = self._static
                self._static = (torch.as_tensor(geoms, device=self.device),
                                torch.as_tensor(xpos, dtype=torch.float32, device=self.device),
                                torch.as_tensor(xmat, dtype=torch.float32, device=self.device))
                self._geom_xpos_t = wp.to_torch(self._d.geom_xpos)  # (N, ngeom, 3)
                self._geom_xmat_t = wp.to_torch(self._d.geom_xmat)  # (N, ngeom, 3, 3)

        # kernels run on torch's current stream, so torch's writes (targets, reset rows) and reads are ordered
        self._stream, self._wp_stream_key = None, None
        use_graph = (self.device.type == "cuda" and wp.is_mempool_enabled(self.wp_device)) if graph is None else graph
        if use_graph and self.device.type != "cuda":
            raise ValueError("graph=True needs a CUDA device (CUDA graphs)")
        self.uses_graph = bool(use_graph)
        # no host reads in step / reset_where on a GPU (see SimBackend.sync_free); tests set it on the CPU device
        self.sync_free = self.device.type == "cuda"
        self._step_graph = self._reset_graph = None
        self._steps_since_check = 0
        self.overflow_count = 0  # worlds found overflowing since construction
        self._reset_all_to_home(m)

    @property
    def diverged(self) -> torch.Tensor:
        """(N,) bool: worlds whose last published state was non-finite or beyond ``max_abs_state``."""
        return self._diverged_t

    # ------------------------------------------------------------------ hot path
    def step(self, targets: torch.Tensor) -> None:
        """Targets (N, 12) are held for all ``decimation`` substeps; (N, decimation, 12) gives each substep its own.

        On the CPU non-finite targets raise; on a GPU that check would cost a device sync per step, so there a
        non-finite target shows up as a diverged (NaN-published) world instead.
        """
        nu = self.model.nu
        t = torch.as_tensor(targets)
        if tuple(t.shape) == (self.num_worlds, self.decimation, nu):
            self._ctrl_sub_t.copy_(t)
        else:
            t = self._check_rows(t, nu, "targets")
            self._ctrl_sub_t.copy_(t.unsqueeze(1).expand(-1, self.decimation, -1))
        if not self.sync_free and not torch.isfinite(self._ctrl_sub_t).all():
            raise ValueError("targets contain NaN or inf")
        self._run("step")
        self._steps_since_check += 1
        if self._steps_since_check >= self.check_interval:
            self.check_overflow()

    # ------------------------------------------------------------------ resets and settings
    def reset(self, env_ids: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None:
        m = self.model
        ids = self._as_ids(env_ids)
        k = int(ids.numel())
        q = self._check_rows(qpos, m.nq, "qpos", k)
        v = self._check_rows(qvel, m.nv, "qvel", k)
        if k == 0:
            return
        self._validate(ids, extra={"reset state contains NaN or inf": ~(torch.isfinite(q).all()
                                                                           & torch.isfinite(v).all())})
        self._mask_t.zero_()
        self._mask_t[ids] = True
        self._qpos_in_t[ids] = q
        self._qvel_in_t[ids] = v
        self._run("reset")

    def reset_where(self, mask: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None:
        """The reset graph on ``mask`` as given: no ids, no host read where ``sync_free`` (a GPU; the CPU device
        still refuses non-finite rows). It runs even when no world is masked (finding out would be a host read);
        its kernels then change nothing that the next step reads (``_reset_kernels``)."""
        m = self.model
        q = self._check_rows(qpos, m.nq, "qpos")
        v = self._check_rows(qvel, m.nv, "qvel")
        mask = torch.as_tensor(mask).to(device=self.device, dtype=torch.bool)
        if mask.shape != (self.num_worlds,):
            raise ValueError(f"mask must have shape ({self.num_worlds},), got {tuple(mask.shape)}")
        if not self.sync_free:
            bad = mask & ~(torch.isfinite(q).all(dim=-1) & torch.isfinite(v).all(dim=-1))
            if bool(bad.any()):
                raise ValueError("reset state contains NaN or inf")
        self._mask_t.copy_(mask)
        self._qpos_in_t.copy_(q)  # load_state reads the masked rows only
        self._qvel_in_t.copy_(v)
        self._run("reset")

    def set_model_index_where(self, mask: torch.Tensor, idx: torch.Tensor) -> None:
        """Every world's variant rewritten from ``where(mask, idx, model_index)``: a gather over all worlds instead
        of an index write, so no ids are read on the host; out-of-range indices are clamped where ``sync_free``."""
        mask = torch.as_tensor(mask).to(device=self.device, dtype=torch.bool)
        idx_t = torch.as_tensor(idx).to(self.device).long()
        if mask.shape != (self.num_worlds,) or idx_t.shape != (self.num_worlds,):
            raise ValueError(f"mask and idx must have shape ({self.num_worlds},), got {tuple(mask.shape)} and "
                             f"{tuple(idx_t.shape)}")
        if not self.sync_free and bool((mask & ((idx_t < 0) | (idx_t >= len(self.models)))).any()):
            raise ValueError(f"model index must lie in [0, {len(self.models)})")
        chosen = torch.where(mask, idx_t.clamp(0, len(self.models) - 1), self.model_index)
        self.model_index.copy_(chosen)
        for name, view in self._per_world_t.items():
            view.copy_(self._bank_t[name][chosen])
        if self._static is not None:
            geoms, xpos, xmat = self._static
            self._geom_xpos_t[:, geoms] = xpos[chosen]
            self._geom_xmat_t[:, geoms] = xmat[chosen]

    def set_model_index(self, env_ids: torch.Tensor, idx: torch.Tensor) -> None:
        ids = self._as_ids(env_ids)
        idx_t = torch.as_tensor(idx).to(self.device)
        if idx_t.shape != (ids.numel(),):
            raise ValueError(f"idx must have shape ({ids.numel()},), got {tuple(idx_t.shape)}")
        idx_t = idx_t.long()
        if not ids.numel():
            return
        bad_idx = (idx_t.min() < 0) | (idx_t.max() >= len(self.models))
        self._validate(ids, extra={f"model index must lie in [0, {len(self.models)})": bad_idx})
        self.model_index[ids] = idx_t
        for name, view in self._per_world_t.items():
            view[ids] = self._bank_t[name][idx_t]
        if self._static is not None:
            geoms, xpos, xmat = self._static
            rows = ids[:, None]
            self._geom_xpos_t[rows, geoms] = xpos[idx_t]
            self._geom_xmat_t[rows, geoms] = xmat[idx_t]

    def set_external_wrench(self, body_name: str, wrench: torch.Tensor) -> None:
        body = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, body_name)
        if body < 0:
            raise ValueError(f"unknown body {body_name!r}")
        w = self._check_rows(wrench, 6, "wrench")
        self._xfrc_t[:, body] = w  # copied into the warp data at the start of every step (resets clear it there)

    def check_overflow(self, raise_error: bool | None = None) -> int:
        """Warn or raise (``on_overflow``, or ``raise_error`` when given) if any world overflowed its contact or
        constraint buffers since the last check; returns how many worlds did."""
        OverflowType = self._mjw.OverflowType  # noqa: N806 (public since mujoco-warp 4.0: mujoco_warp.OverflowType)
        self._steps_since_check = 0
        flags = self._overflow_t
        bits = 0
        for name in _BUFFER_OVERFLOWS:
            bits |= int(getattr(OverflowType, name, 0))
        hit = (flags & bits) != 0
        if bool(hit.any()):
            worlds = torch.nonzero(hit).flatten()
            mask = int(flags[worlds[0]])
            names = [n for n in _BUFFER_OVERFLOWS if mask & int(getattr(OverflowType, n, 0))]
            flags.zero_()
            msg = (f"MuJoCo Warp buffer overflow in {len(worlds)} world(s) (first: world {int(worlds[0])}: "
                   f"{', '.join(names)}); contacts or constraints were dropped. Raise nconmax (now {self.nconmax}) "
                   f"/ njmax (now {self.njmax}) of WarpBackend")
            self.overflow_count += len(worlds)
            if raise_error or (raise_error is None and self.on_overflow == "raise"):
                raise RuntimeError(msg)
            warnings.warn(msg, RuntimeWarning, stacklevel=2)
            return len(worlds)
        flags.zero_()
        return 0

    def synchronize(self) -> None:
        """Wait for the device (for timing)."""
        self._wp.synchronize_device(self.wp_device)

    def close(self) -> None:
        """Drop the captured graphs (device memory is freed with the arrays)."""
        self._step_graph = self._reset_graph = None

    # ------------------------------------------------------------------ internals
    def _alloc(self) -> None:
        wp, m, n, dec = self._wp, self.model, self.num_worlds, self.decimation
        shapes = SimState.shapes(n, m.nq, m.nv, m.nu, dec)
        self._out = {k: wp.zeros(s, dtype=wp.bool if k in BOOL_FIELDS else wp.float32) for k, s in shapes.items()}
        with torch.inference_mode(False):  # writable inside and outside rsl-rl's inference mode
            self.state = SimState(**{k: wp.to_torch(a) for k, a in self._out.items()})
        lay = self._layout
        cols = lay.sens_cols
        base = lay.n_state_cols

        def group(s: slice | int) -> np.ndarray:
            return cols[s - base] if isinstance(s, int) else cols[s.start - base:s.stop - base]

        found, force = group(lay.p_foot_found), group(lay.p_foot_force)
        self._foot_found = wp.array(found.astype(np.int32), dtype=int)
        self._foot_force = wp.array(force[0::3].astype(np.int32), dtype=int)
        if not np.array_equal(force.reshape(4, 3), force[0::3, None] + np.arange(3)):
            raise ValueError("foot contact-force sensor columns must be contiguous")
        self._trunk_col = int(group(lay.p_trunk))
        self._leg_cols = wp.array(group(lay.p_legs).astype(np.int32), dtype=int)
        self._torque_adr = int(lay.torque.start)
        sites = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{leg}_foot") for leg in LEGS]
        if min(sites) < 0:
            raise ValueError("model lacks the foot sites FR_foot ... RL_foot")
        self._foot_site = wp.array(np.array(sites, dtype=np.int32), dtype=int)
        self._mask = wp.zeros(n, dtype=wp.bool)
        self._qpos_in = wp.zeros((n, m.nq), dtype=wp.float32)
        self._qvel_in = wp.zeros((n, m.nv), dtype=wp.float32)
        self._xfrc = wp.zeros((n, m.nbody), dtype=wp.spatial_vector)
        self._ctrl_sub = wp.zeros((n, dec, m.nu), dtype=wp.float32)  # PD targets of each substep
        # the contract's own flag where SimState has one, else a backend attribute
        self._diverged = self._out["diverged"] if "diverged" in self._out else wp.zeros(n, dtype=wp.bool)
        with torch.inference_mode(False):
            self._mask_t = wp.to_torch(self._mask)
            self._qpos_in_t = wp.to_torch(self._qpos_in)
            self._qvel_in_t = wp.to_torch(self._qvel_in)
            self._xfrc_t = wp.to_torch(self._xfrc)  # (N, nbody, 6): force then torque, as MuJoCo's xfrc_applied
            self._ctrl_sub_t = wp.to_torch(self._ctrl_sub)
            self._overflow_t = wp.to_torch(self._d.overflow)
            self._diverged_t = wp.to_torch(self._diverged)

    def _publish(self, masked: bool, is_reset: bool) -> None:
        o, d = self._out, self._d
        self._wp.launch(
            self._publish_kernel, dim=self.num_worlds,
            inputs=[int(masked), self._mask, int(is_reset), self.max_abs_state, d.qpos, d.qvel, d.sensordata,
                    d.site_xpos, self._foot_site, self._foot_found, self._foot_force, self._trunk_col,
                    self._leg_cols, self._torque_adr, self.model.nu, self.decimation],
            outputs=[o["qpos"], o["qvel"], o["base_pos"], o["base_quat"], o["base_lin_vel"], o["base_ang_vel"],
                     o["joint_pos"], o["joint_vel"], o["joint_torque"], o["foot_pos"], o["foot_contact"],
                     o["foot_force"], o["trunk_contact"], o["leg_contact"], o["substep_joint_torque"],
                     o["substep_joint_vel"], self._diverged],
        )

    def _step_kernels(self) -> None:
        wp, mjw, m, d, o = self._wp, self._mjw, self._m, self._d, self._out
        wp.copy(d.xfrc_applied, self._xfrc)
        for k in range(self.decimation):
            wp.launch(self._set_ctrl, dim=(self.num_worlds, self.model.nu), inputs=[k, self._ctrl_sub],
                      outputs=[d.ctrl])
            mjw.step(m, d)
            wp.launch(self._record_substep, dim=(self.num_worlds, self.model.nu),
                      inputs=[k, d.qvel, d.sensordata, self._torque_adr, self.model.nv - self.model.nu],
                      outputs=[o["substep_joint_torque"], o["substep_joint_vel"]])
        mjw.kinematics(m, d)  # site positions of the post-step qpos (the step's own are pre-integration)
        self._publish(masked=False, is_reset=False)

    def _reset_kernels(self) -> None:
        wp, mjw, m, d, mm = self._wp, self._mjw, self._m, self._d, self.model
        mjw.reset_data(m, d, self._mask)
        wp.launch(self._load_state, dim=self.num_worlds,
                  inputs=[self._mask, self._qpos_in, self._qvel_in, mm.nq, mm.nv, mm.nu],
                  outputs=[d.qpos, d.qvel, d.ctrl])
        # forward runs on every world; only inputs of the next step (qpos, qvel, ctrl, warm start) matter there, and
        # forward changes none of them, so the unmasked worlds' physics and published state are unaffected
        mjw.forward(m, d)
        self._publish(masked=True, is_reset=True)

    def _run(self, which: str) -> None:
        """Run the step or reset sequence on torch's current stream: replay its CUDA graph, or launch the kernels.

        With graphs, the first call runs the kernels eagerly (that call's real work, and every module loaded), then
        records the same sequence into a graph without running it; later calls replay the graph. A capture that
        fails (an old driver, say) falls back to eager launches with one warning.
        """
        wp = self._wp
        fn = self._step_kernels if which == "step" else self._reset_kernels
        with wp.ScopedDevice(self.wp_device):
            stream = self._torch_stream()
            graph = self._step_graph if which == "step" else self._reset_graph
            if graph is not None:
                wp.capture_launch(graph, stream=stream)
                return
            with wp.ScopedStream(stream) if stream is not None else _nullcontext():
                fn()
            if not self.uses_graph:
                return
            try:
                with wp.ScopedCapture(device=self.wp_device, force_module_load=False) as capture:
                    fn()  # recorded only: the eager run above did this call's work
            except Exception as exc:  # noqa: BLE001 - any capture failure means: run eagerly from now on
                self.uses_graph = False
                self._step_graph = self._reset_graph = None
                warnings.warn(f"WarpBackend: CUDA graph capture failed ({exc}); launching kernels eagerly",
                              RuntimeWarning, stacklevel=3)
                return
            if which == "step":
                self._step_graph = capture.graph
            else:
                self._reset_graph = capture.graph

    def _torch_stream(self):
        """Warp's handle of torch's current CUDA stream (None on the CPU), rebuilt only when torch's changes."""
        if self.device.type != "cuda":
            return None
        current = torch.cuda.current_stream(self.device)
        if self._wp_stream_key != current.cuda_stream:
            self._stream = self._wp.stream_from_torch(current)
            self._wp_stream_key = current.cuda_stream
        return self._stream

    def _reset_all_to_home(self, m: mujoco.MjModel) -> None:
        """Start every world in the ``home`` keyframe (qpos0 if the model has none), through the reset path."""
        key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home")
        qpos = m.key_qpos[key].copy() if key >= 0 else m.qpos0.copy()
        n = self.num_worlds
        q = torch.as_tensor(np.tile(qpos, (n, 1)), dtype=torch.float32, device=self.device)
        self.reset(torch.arange(n, device=self.device), q, torch.zeros(n, m.nv, device=self.device))

    def _as_ids(self, env_ids: torch.Tensor) -> torch.Tensor:
        ids = torch.as_tensor(env_ids)
        if ids.dim() != 1:
            raise ValueError(f"env_ids must have shape (k,), got {tuple(ids.shape)}")
        return ids.to(self.device).long()

    def _validate(self, ids: torch.Tensor, extra: dict[str, torch.Tensor]) -> None:
        """Check non-empty ``ids`` (range, duplicates) and the ``extra`` failure flags with *one* device read.

        Why one: every read of a GPU value stalls the host until the device catches up, and resets happen every
        policy step; the checks are computed on the device and fetched together.
        """
        lo, hi = ids.min(), ids.max()
        in_range = (lo >= 0) & (hi < self.num_worlds)
        counts = torch.zeros(self.num_worlds + 1, dtype=torch.int32, device=self.device)
        counts.index_add_(0, ids.clamp(0, self.num_worlds), torch.ones_like(ids, dtype=torch.int32))
        checks = [~in_range, counts[: self.num_worlds].max() > 1, *extra.values()]
        flags = torch.stack([torch.as_tensor(c, device=self.device).reshape(()) for c in checks]).tolist()
        if flags[0]:
            raise ValueError(f"env_ids must lie in [0, {self.num_worlds}), got range [{int(lo)}, {int(hi)}]")
        if flags[1]:
            raise ValueError("env_ids contains duplicates")
        for message, bad in zip(extra, flags[2:], strict=True):
            if bad:
                raise ValueError(message)

    def _check_rows(self, x: torch.Tensor | np.ndarray, width: int, name: str, rows: int | None = None) -> torch.Tensor:
        t = torch.as_tensor(x)
        shape = (self.num_worlds if rows is None else rows, width)
        if tuple(t.shape) != shape:
            raise ValueError(f"{name} must have shape {shape}, got {tuple(t.shape)}")
        return t.to(device=self.device, dtype=torch.float32)


class _nullcontext:
    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc: object) -> None:
        return None


def _default_nconmax(m: mujoco.MjModel, mjw) -> int:
    """MuJoCo Warp's own default contacts per world for ``m`` (48 on flat ground, 128 with a heightfield).

    Why a probe: mujoco-warp exports no function for its heuristic (``mujoco_warp._src.io._default_nconmax`` is
    private), but ``make_data`` applies it when ``nconmax`` is left out and records the result as ``naconmax`` (all
    worlds' contacts: one world here). The probe's njmax is given so that its own heuristic is not run; it is freed
    at once (a few kB).
    """
    probe = mjw.make_data(m, nworld=1, njmax=1)
    return int(probe.naconmax)


def _default_njmax(m: mujoco.MjModel, nconmax: int) -> int:
    """Constraint rows for ``nconmax`` contacts of the model's widest contact plus one friction-loss and one limit
    row per dof: ``nconmax * rows + 2 nv`` (pyramidal cones take 2 (condim - 1) rows, elliptic condim)."""
    condim = int(m.geom_condim.max()) if m.ngeom else 3
    rows = condim if m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC else max(1, 2 * (condim - 1))
    return int(nconmax * rows + 2 * m.nv)


def _static_geom_poses(models: list[mujoco.MjModel],
                       variants: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(geom ids, world positions (B, G, 3), orientations (B, G, 3, 3)) of the geoms fixed to the world, per
    variant, where the variants place them differently; None where they all sit as in model 0.

    Why: MuJoCo Warp computes the pose of a static geom (welded to the world body, not under a mocap body) once,
    when its data is made, from the model it was given, and never again; a box moved in a variant would otherwise
    collide where model 0 has it (the evaluation's planks and start platforms, one scene per trial).
    """
    if not any(name in variants for name in ("geom_pos", "geom_quat", "body_pos", "body_quat")):
        return None
    m0 = models[0]
    body = m0.geom_bodyid
    static = (m0.body_weldid[body] == 0) & (m0.body_mocapid[m0.body_rootid[body]] == -1)
    geoms = np.flatnonzero(static)
    xpos, xmat = [], []
    for m in models:
        d = mujoco.MjData(m)
        mujoco.mj_kinematics(m, d)
        xpos.append(d.geom_xpos[geoms].copy())
        xmat.append(d.geom_xmat[geoms].reshape(-1, 3, 3).copy())
    return geoms, np.stack(xpos), np.stack(xmat)


#: C MuJoCo's own fields that MuJoCo Warp does not read: the midphase bounding-volume tree of each body's geoms
#: (warp runs its own broadphase on ``geom_aabb`` / ``geom_rbound``), which moves with the boxes of a scene.
_UNUSED_BY_WARP = ("bvh_aabb", "bvh_nodeid", "bvh_child", "bvh_depth")


def _variant_tables(models: list[mujoco.MjModel], mjw) -> dict[str, np.ndarray]:
    """For each model field the variants differ in, its values stacked over the variants (B, ...); always
    ``geom_friction`` (the friction bank's field, per world even for one model, as the task expects).

    Why the check: the warp model is built from ``models[0]`` with only these fields per world, so a variant that
    differed in a field MuJoCo Warp shares across worlds (a geom's type or priority, a joint's type) would silently
    run with model 0's value; such a difference is refused, naming the field.
    """
    spec = {f.name: tuple(getattr(f.type, "shape", None) or ()) for f in dataclasses.fields(mjw.Model)}
    m0 = models[0]
    fields = [name for name in dir(m0) if not name.startswith("_") and isinstance(getattr(m0, name, None), np.ndarray)]
    varying = ["geom_friction"]
    for i, m in enumerate(models[1:], start=1):
        for name in fields:
            if name in varying or name in _UNUSED_BY_WARP:
                continue
            a, b = getattr(m0, name), getattr(m, name)
            if a.shape == b.shape and np.array_equal(a, b, equal_nan=a.dtype.kind == "f"):
                continue
            if spec.get(name, ())[:1] != ("*",):
                raise ValueError(f"model {i} differs from model 0 in {name!r}, which MuJoCo Warp shares across worlds: "
                                 "the warp backend's variants may differ only in per-world fields (friction, box "
                                 "positions and sizes; build them with legged_jump.sim.friction_bank or build_model)")
            varying.append(name)
    return {name: np.stack([getattr(m, name) for m in models]) for name in varying}
