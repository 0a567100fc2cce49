"""Build the simulated A1 scene with MjSpec: robot MJCF + terrain + boxes + PD gains, and friction variants.

Why MjSpec rather than XML strings: the robot file stays the single source of truth (the planner reads the same
file) and the scene is assembled programmatically, so terrain and gains never fork the robot description.

Contact friction is decided by the *environment* geoms: floor, heightfield and boxes get ``priority = 1`` (robot
geoms keep 0), and MuJoCo then takes the friction (and condim) of the higher-priority geom instead of the max of
both. That is what lets :func:`friction_bank` change the ground friction by editing only the world-body geoms.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from pathlib import Path

import mujoco
import numpy as np

from legged_jump import A1_XML
from legged_jump.sim.terrain import Box, Terrain

__all__ = [
    "ACTUATOR_FORCE_SENSORS",
    "MAX_FRICTION",
    "build_model",
    "environment_geoms",
    "friction_bank",
    "load_robot_spec",
    "set_pd_gains",
]

MAX_FRICTION = 5.0
TERRAIN_GEOM = "terrain"
ENV_PRIORITY = 1
# Names of the actuator-force sensors added at load time: the backend reads applied torques per substep from them.
ACTUATOR_FORCE_SENSORS = "{}_torque"


def load_robot_spec(xml_path: str | Path = A1_XML) -> mujoco.MjSpec:
    """Parse the robot MJCF into an editable spec; a missing file is reported with its full path."""
    path = Path(xml_path)
    if not path.is_file():
        raise FileNotFoundError(f"robot model file not found: {path.resolve()}")
    return mujoco.MjSpec.from_file(str(path))


def build_model(
    terrain: Terrain | None = None,
    boxes: Sequence[Box] = (),
    kp: float | Sequence[float] = 20.0,
    kd: float | Sequence[float] = 0.5,
    timestep: float = 0.005,
    friction: float = 1.0,
    xml_path: str | Path = A1_XML,
) -> mujoco.MjModel:
    """Compile the A1 on ``terrain`` (flat by default) with ``boxes`` and PD gains ``kp``/``kd`` (scalar or 12).

    The PD law lives in MuJoCo's actuators (tau = clip(kp (q* - q) - kd qdot, forcerange)) so it runs at every
    physics substep inside the threaded rollout, with no Python in the loop. Actuator-force sensors are appended
    so the backend can report the applied torque of each substep from sensordata.
    """
    _check_friction(friction)
    if not timestep > 0:
        raise ValueError(f"timestep must be positive, got {timestep}")
    spec = load_robot_spec(xml_path)
    spec.option.timestep = timestep
    _add_terrain(spec, terrain if terrain is not None else Terrain.flat(), friction)
    for i, box in enumerate(boxes):
        _add_box(spec, f"box_{i}", box, friction)
    _add_actuator_force_sensors(spec)
    _add_light(spec)
    model = spec.compile()
    set_pd_gains(model, kp, kd)
    return model


def set_pd_gains(model: mujoco.MjModel, kp: float | Sequence[float], kd: float | Sequence[float]) -> None:
    """Write PD gains into the compiled model's actuators, in place (gain kp, bias (0, -kp, -kd))."""
    kp_arr = _per_actuator(model, kp, "kp")
    kd_arr = _per_actuator(model, kd, "kd")
    model.actuator_gainprm[:, 0] = kp_arr
    model.actuator_biasprm[:, 0] = 0.0
    model.actuator_biasprm[:, 1] = -kp_arr
    model.actuator_biasprm[:, 2] = -kd_arr


def environment_geoms(model: mujoco.MjModel) -> np.ndarray:
    """Indices of the geoms attached to the world body: floor, heightfield, boxes (never the robot)."""
    return np.flatnonzero(model.geom_bodyid == 0)


def friction_bank(model: mujoco.MjModel, frictions: Sequence[float]) -> list[mujoco.MjModel]:
    """One model copy per sliding friction, differing only in the environment geoms' friction.

    Worlds pick a variant with ``MujocoBackend.set_model_index``; the rollout takes one model per world and the
    same object may repeat, so a bank of a few variants costs a few model copies, not one per world.
    """
    frictions = list(frictions)
    if not frictions:
        raise ValueError("friction_bank needs at least one friction value")
    env = environment_geoms(model)
    if env.size == 0:
        raise ValueError("model has no environment geoms (world-body geoms) whose friction could change")
    bank = []
    for mu in frictions:
        _check_friction(mu)
        variant = copy.copy(model)  # MjModel copies are deep
        variant.geom_friction[env, 0] = mu
        bank.append(variant)
    return bank


# ---------------------------------------------------------------------- helpers
def _check_friction(mu: float) -> None:
    if not (0.0 < float(mu) <= MAX_FRICTION) or not np.isfinite(mu):
        raise ValueError(f"friction must lie in (0, {MAX_FRICTION}], got {mu}")


def _per_actuator(model: mujoco.MjModel, value: float | Sequence[float], name: str) -> np.ndarray:
    arr = np.broadcast_to(np.asarray(value, dtype=float), (model.nu,)) if np.ndim(value) == 0 else np.asarray(
        value, dtype=float)
    if arr.shape != (model.nu,):
        raise ValueError(f"{name} must be a scalar or have shape ({model.nu},), got shape {arr.shape}")
    if np.any(arr < 0) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite and non-negative, got {value}")
    return arr


def _env_geom_defaults(geom: mujoco.MjsGeom, friction: float) -> None:
    """Make an environment geom collide with the robot and decide the contact parameters."""
    geom.contype = 1
    geom.conaffinity = 1
    geom.condim = 3
    geom.priority = ENV_PRIORITY
    geom.friction = [friction, 0.005, 0.0001]


def _add_terrain(spec: mujoco.MjSpec, terrain: Terrain, friction: float) -> None:
    if terrain.is_flat:
        geom = spec.worldbody.add_geom(name=TERRAIN_GEOM, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05],
                                       rgba=[0.55, 0.6, 0.65, 1])
    else:
        assert terrain.heights is not None
        nrow, ncol = terrain.heights.shape
        scale = terrain.max_height
        spec.add_hfield(name=TERRAIN_GEOM, nrow=nrow, ncol=ncol,
                        size=[terrain.size[0] / 2, terrain.size[1] / 2, scale, 0.1],
                        userdata=(terrain.heights / scale).astype(np.float32).ravel().tolist())
        geom = spec.worldbody.add_geom(name=TERRAIN_GEOM, type=mujoco.mjtGeom.mjGEOM_HFIELD,
                                       hfieldname=TERRAIN_GEOM, rgba=[0.55, 0.6, 0.65, 1])
    _env_geom_defaults(geom, friction)


def _add_box(spec: mujoco.MjSpec, name: str, box: Box, friction: float) -> None:
    geom = spec.worldbody.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, pos=list(box.pos),
                                   size=list(box.size), rgba=[0.7, 0.5, 0.3, 1])
    _env_geom_defaults(geom, friction)


def _add_actuator_force_sensors(spec: mujoco.MjSpec) -> None:
    for actuator in spec.actuators:
        spec.add_sensor(name=ACTUATOR_FORCE_SENSORS.format(actuator.name), type=mujoco.mjtSensor.mjSENS_ACTUATORFRC,
                        objtype=mujoco.mjtObj.mjOBJ_ACTUATOR, objname=actuator.name)


def _add_light(spec: mujoco.MjSpec) -> None:
    spec.worldbody.add_light(name="sun", pos=[0, 0, 5], dir=[0, 0, -1], castshadow=False)
