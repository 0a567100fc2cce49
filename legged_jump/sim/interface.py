"""What every batched-physics backend shares: the state it publishes, the interface the task calls, and the
helpers both implementations use to read a compiled model (sensor columns, the checks on model variants).

Why a module of its own: the rollout backend (:mod:`legged_jump.sim.backend`) and the MuJoCo Warp backend
(:mod:`legged_jump.sim.warp_backend`) must agree on every field, shape and sensor column; defining these once here
keeps either from reaching into the other's internals. :func:`legged_jump.sim.factory.make_backend` picks one.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
import torch

from legged_jump.conventions import LEGS
from legged_jump.sim.model import ACTUATOR_FORCE_SENSORS

__all__ = ["BOOL_FIELDS", "LEGS", "SensorLayout", "SimBackend", "SimState", "backend_models", "check_models"]


@dataclass
class SimState:
    """Per-world state as tensors (leading dim N). Updated in place by the backend: never rebind the fields."""

    base_pos: torch.Tensor  # (N, 3) trunk origin, world
    base_quat: torch.Tensor  # (N, 4) wxyz
    base_lin_vel: torch.Tensor  # (N, 3) world frame
    base_ang_vel: torch.Tensor  # (N, 3) body frame
    joint_pos: torch.Tensor  # (N, 12)
    joint_vel: torch.Tensor  # (N, 12)
    joint_torque: torch.Tensor  # (N, 12) actuator force of the last substep
    foot_pos: torch.Tensor  # (N, 4, 3) foot-sphere centres, world
    foot_contact: torch.Tensor  # (N, 4) bool
    foot_force: torch.Tensor  # (N, 4, 3) contact force on each foot from the environment, world frame
    trunk_contact: torch.Tensor  # (N,) bool
    leg_contact: torch.Tensor  # (N, 8) bool: thighs FR FL RR RL, then calves FR FL RR RL
    qpos: torch.Tensor  # (N, nq)
    qvel: torch.Tensor  # (N, nv)
    substep_joint_torque: torch.Tensor  # (N, decimation, 12)
    substep_joint_vel: torch.Tensor  # (N, decimation, 12)
    diverged: torch.Tensor  # (N,) bool: the physics blew up during the last step (the task must reset the world)

    @staticmethod
    def shapes(num_worlds: int, nq: int, nv: int, nu: int, decimation: int) -> dict[str, tuple[int, ...]]:
        """Field shapes for ``num_worlds`` worlds."""
        n = num_worlds
        return {
            "base_pos": (n, 3), "base_quat": (n, 4), "base_lin_vel": (n, 3), "base_ang_vel": (n, 3),
            "joint_pos": (n, nu), "joint_vel": (n, nu), "joint_torque": (n, nu), "foot_pos": (n, 4, 3),
            "foot_contact": (n, 4), "foot_force": (n, 4, 3), "trunk_contact": (n,), "leg_contact": (n, 8),
            "qpos": (n, nq), "qvel": (n, nv), "substep_joint_torque": (n, decimation, nu),
            "substep_joint_vel": (n, decimation, nu), "diverged": (n,),
        }


#: The SimState fields that are bool (the rest are floats of the backend's dtype).
BOOL_FIELDS: tuple[str, ...] = ("foot_contact", "trunk_contact", "leg_contact", "diverged")


class SimBackend(ABC):
    """The batched-physics interface the jump task relies on: the CPU rollout and MuJoCo Warp implement it."""

    num_worlds: int
    decimation: int
    state: SimState
    models: list[mujoco.MjModel]  # the model variants worlds choose from (friction bank); all share one structure

    @property
    def model(self) -> mujoco.MjModel:
        """The first model (for name look-ups and rendering)."""
        return self.models[0]

    @property
    def dt(self) -> float:
        """Physics timestep in seconds."""
        return float(self.models[0].opt.timestep)

    @property
    def step_dt(self) -> float:
        """Time advanced by one ``step`` call (the policy period)."""
        return self.dt * self.decimation

    @abstractmethod
    def step(self, targets: torch.Tensor) -> None:
        """Hold the PD targets (N, 12) for ``decimation`` physics steps, then refresh ``state`` in place."""

    @abstractmethod
    def reset(self, env_ids: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None:
        """Put worlds ``env_ids`` (k,) in the given state (k, nq) / (k, nv); other worlds are untouched."""

    @abstractmethod
    def set_model_index(self, env_ids: torch.Tensor, idx: torch.Tensor) -> None:
        """Choose which model variant (e.g. friction-bank entry) each of ``env_ids`` uses from now on."""

    @abstractmethod
    def set_external_wrench(self, body_name: str, wrench: torch.Tensor) -> None:
        """Apply a persistent wrench (N, 6) = (force, torque), world frame, at the body's centre of mass."""

    #: True where the backend skips the checks that read device values on the host (GPU backends): a bad input
    #: then shows up as a diverged world instead of an error. The env's per-step reset path relies on it.
    sync_free: bool = False

    def reset_where(self, mask: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor) -> None:
        """Put the worlds where ``mask`` (N,) is True in rows of ``qpos`` (N, nq) / ``qvel`` (N, nv); the other
        worlds (and rows) are untouched.

        Why a mask: the ids of the worlds that ended are a host read of a device tensor (one sync per policy step);
        a GPU backend takes the mask as it is. This default goes through :meth:`reset` (that read included), which
        is what a host backend does anyway.
        """
        ids = torch.nonzero(mask).flatten()
        if len(ids):
            self.reset(ids, qpos[ids], qvel[ids])

    def set_model_index_where(self, mask: torch.Tensor, idx: torch.Tensor) -> None:
        """Move the worlds where ``mask`` (N,) is True to variant ``idx`` (N,) (rows elsewhere ignored): the mask
        form of :meth:`set_model_index`, as :meth:`reset_where` is of :meth:`reset`."""
        ids = torch.nonzero(mask).flatten()
        if len(ids):
            self.set_model_index(ids, idx[ids])


class SensorLayout:
    """Where the backend finds each quantity: state columns, sensordata columns (looked up by sensor name once),
    and the packed per-world row that the rollout backend's ``_publish`` gathers them into.

    Public because both backends read sensordata through it: the sensor names, dimensions and the contiguity of
    the torque columns are checked once, here, whichever backend runs."""

    def __init__(self, m: mujoco.MjModel) -> None:
        nstate_time = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_TIME.value)
        self.qpos = slice(nstate_time, nstate_time + m.nq)
        self.qvel = slice(nstate_time + m.nq, nstate_time + m.nq + m.nv)
        self.joint_vel = slice(self.qvel.stop - m.nu, self.qvel.stop)
        foot = [self._columns(m, f"{leg}_foot_contact", 4) for leg in LEGS]
        groups = {
            "torque": [c for i in range(m.nu)
                       for c in self._columns(m, ACTUATOR_FORCE_SENSORS.format(m.actuator(i).name), 1)],
            "foot_found": [c[0] for c in foot],
            "foot_force": [x for c in foot for x in c[1:4]],
            "trunk": self._columns(m, "trunk_contact", 1),
            "legs": [self._columns(m, f"{leg}_{part}_contact", 1)[0] for part in ("thigh", "calf") for leg in LEGS],
        }
        torque = groups["torque"]
        if torque != list(range(torque[0], torque[0] + m.nu)):
            raise ValueError("actuator-force sensors must be contiguous and in actuator order")
        self.torque = slice(torque[0], torque[0] + m.nu)
        self.n_state_cols = m.nq + m.nv
        self.p_qpos, self.p_qvel = slice(0, m.nq), slice(m.nq, m.nq + m.nv)
        start, cols = self.n_state_cols, []
        for name, group in groups.items():
            setattr(self, f"p_{name}", slice(start, start + len(group)) if name != "trunk" else start)
            start += len(group)
            cols += group
        self.sens_cols = np.array(cols, dtype=np.int64)
        self.width = start

    @staticmethod
    def _columns(m: mujoco.MjModel, name: str, dim: int) -> list[int]:
        sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, name)
        if sid < 0:
            raise ValueError(f"model lacks sensor {name!r} (build models with legged_jump.sim.build_model)")
        if m.sensor_dim[sid] != dim:
            raise ValueError(f"sensor {name!r} has dimension {m.sensor_dim[sid]}, expected {dim}")
        adr = int(m.sensor_adr[sid])
        return list(range(adr, adr + dim))


def backend_models(models: mujoco.MjModel | Sequence[mujoco.MjModel], num_worlds: int,
                    decimation: int) -> list[mujoco.MjModel]:
    """The arguments every backend takes, checked: ``models`` (one, or variants of one scene) as a list, a positive
    whole number of worlds and of physics substeps per step."""
    models = [models] if isinstance(models, mujoco.MjModel) else list(models)
    check_models(models)
    if not isinstance(num_worlds, (int, np.integer)) or num_worlds < 1:
        raise ValueError(f"num_worlds must be a positive integer, got {num_worlds}")
    if not isinstance(decimation, (int, np.integer)) or decimation < 1:
        raise ValueError(f"decimation must be a positive integer, got {decimation}")
    return models


def check_models(models: list[mujoco.MjModel]) -> None:
    """Refuse model variants one batch cannot step together (another structure or timestep, no free base)."""
    if not models:
        raise ValueError("need at least one MjModel")
    m0 = models[0]
    for i, m in enumerate(models[1:], start=1):
        # The rollout steps every world in per-thread MjData allocated for models[0]: a model with more geoms,
        # bodies or contacts than that would overrun its buffers. MuJoCo's structural signature catches any
        # difference in element counts while allowing different values (friction, box positions and sizes).
        if m.signature != m0.signature:
            raise ValueError(
                f"model {i} is structurally different from model 0 (ngeom {m.ngeom} vs {m0.ngeom}, nbody "
                f"{m.nbody} vs {m0.nbody}, nsensordata {m.nsensordata} vs {m0.nsensordata}): one backend needs "
                "variants of one scene, e.g. the same number of boxes (park unused ones out of reach)")
        if m.opt.timestep != m0.opt.timestep:
            raise ValueError(f"model {i} has timestep {m.opt.timestep}, model 0 has {m0.opt.timestep}")
    if m0.nq < 7 or m0.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE:
        raise ValueError("the first joint must be the floating base (free joint)")
