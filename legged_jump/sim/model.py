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

from legged_jump import A1_XML, ROOT_DIR
from legged_jump.sim.terrain import Box, Terrain

__all__ = [
    "ACTUATOR_FORCE_SENSORS",
    "MAX_FRICTION",
    "build_model",
    "environment_geoms",
    "friction_bank",
    "home_posture",
    "load_robot_spec",
    "robot_file",
    "set_pd_gains",
]

MAX_FRICTION = 5.0
TERRAIN_GEOM = "terrain"
ENV_PRIORITY = 1
# Names of the actuator-force sensors added at load time: the backend reads applied torques per substep from them.
ACTUATOR_FORCE_SENSORS = "{}_torque"


def robot_file(path: str | Path) -> Path:
    """A task's robot MJCF (``cfg.asset.file``) as a path: relative names are taken from the repository root, so a
    run folder's config means the same file whatever directory a script runs in."""
    if not str(path).strip():
        raise ValueError("asset.file is empty: name the robot's MJCF (e.g. resources/robots/a1/a1.xml)")
    path = Path(path)
    return path if path.is_absolute() else ROOT_DIR / path


#: The keyframe of a robot's MJCF that holds its start (homing) posture.
HOME_KEY = "home"


def home_posture(model: mujoco.MjModel) -> tuple[list[float], float]:
    """(joint angles ``qpos[7:]``, trunk height ``qpos[2]``) of the model's keyframe ``home``: the one source of a
    task's start posture (the task config may override it: ``init_state.default_joint_angles`` / ``base_height``).

    Raises ValueError when the robot has no such keyframe, naming the overrides that would stand in for it.
    """
    kid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, HOME_KEY)
    if kid < 0:
        raise ValueError(f"the robot model has no keyframe {HOME_KEY!r} (its start posture): add one to its MJCF, or "
                         "set init_state.default_joint_angles and init_state.base_height in the task config")
    qpos = model.key_qpos[kid]
    return [float(v) for v in qpos[7:]], float(qpos[2])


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
    visuals: bool = True,
    cone: str | None = None,
    impratio: float | None = None,
) -> mujoco.MjModel:
    """Compile the A1 on ``terrain`` (flat by default) with ``boxes`` and PD gains ``kp``/``kd`` (scalar or 12).

    The PD law lives in MuJoCo's actuators (tau = clip(kp (q* - q) - kd qdot, forcerange)) so it runs at every
    physics substep inside the threaded rollout, with no Python in the loop. Actuator-force sensors are appended
    so the backend can report the applied torque of each substep from sensordata. ``cone`` ("pyramidal" |
    "elliptic") and ``impratio`` override the MJCF's contact model (None keeps it): MuJoCo's soft pyramidal cone
    lets a loaded foot creep, the elliptic cone with a high impratio holds it (docs/benchmarks.md).

    ``visuals`` adds render-only assets (checker floor, skybox, shadow-casting sun, plank colour, off-screen buffer
    size); they never enter the physics (``tests/test_render.py`` checks a rollout is bit-identical without them).
    """
    _check_friction(friction)
    if not timestep > 0:
        raise ValueError(f"timestep must be positive, got {timestep}")
    if cone not in (None, "pyramidal", "elliptic"):
        raise ValueError(f"cone must be 'pyramidal' or 'elliptic', got {cone!r}")
    if impratio is not None and not (np.isfinite(impratio) and impratio >= 1.0):
        raise ValueError(f"impratio must be finite and >= 1, got {impratio}")
    spec = load_robot_spec(xml_path)
    if cone is not None:
        spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC if cone == "elliptic" else mujoco.mjtCone.mjCONE_PYRAMIDAL
    if impratio is not None:
        spec.option.impratio = float(impratio)
    spec.option.timestep = timestep
    if visuals:
        _add_visual_assets(spec)
    _add_terrain(spec, terrain if terrain is not None else Terrain.flat(), friction, visuals)
    for i, box in enumerate(boxes):
        _add_box(spec, f"box_{i}", box, friction, visuals)
    _add_actuator_force_sensors(spec)
    _add_light(spec, visuals)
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


def _add_terrain(spec: mujoco.MjSpec, terrain: Terrain, friction: float, visuals: bool = True) -> None:
    if terrain.is_flat:
        geom = spec.worldbody.add_geom(name=TERRAIN_GEOM, type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05],
                                       rgba=[0.55, 0.6, 0.65, 1])
    else:
        assert terrain.heights is not None
        nrow, ncol = terrain.heights.shape
        lo, span = terrain.min_height, terrain.height_span  # heights below the take-off ground: the geom sits lower
        spec.add_hfield(name=TERRAIN_GEOM, nrow=nrow, ncol=ncol,
                        size=[terrain.size[0] / 2, terrain.size[1] / 2, span, 0.1],
                        userdata=((terrain.heights - lo) / span).astype(np.float32).ravel().tolist())
        geom = spec.worldbody.add_geom(name=TERRAIN_GEOM, type=mujoco.mjtGeom.mjGEOM_HFIELD, pos=[0, 0, lo],
                                       hfieldname=TERRAIN_GEOM, rgba=[0.55, 0.6, 0.65, 1])
    if visuals:
        geom.material = FLOOR_MATERIAL
        geom.rgba = [1, 1, 1, 1]  # the material's checker shows as drawn
    _env_geom_defaults(geom, friction)


def _add_box(spec: mujoco.MjSpec, name: str, box: Box, friction: float, visuals: bool = True) -> None:
    geom = spec.worldbody.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX, pos=list(box.pos),
                                   size=list(box.size), rgba=list(PLANK_RGBA) if visuals else [0.7, 0.5, 0.3, 1])
    _env_geom_defaults(geom, friction)


def _add_actuator_force_sensors(spec: mujoco.MjSpec) -> None:
    for actuator in spec.actuators:
        spec.add_sensor(name=ACTUATOR_FORCE_SENSORS.format(actuator.name), type=mujoco.mjtSensor.mjSENS_ACTUATORFRC,
                        objtype=mujoco.mjtObj.mjOBJ_ACTUATOR, objname=actuator.name)


def _add_light(spec: mujoco.MjSpec, visuals: bool = True) -> None:
    if not visuals:
        spec.worldbody.add_light(name="sun", pos=[0, 0, 5], dir=[0, 0, -1], castshadow=False)
        return
    # a directional sun from the front-left and above: shadows fall behind-right of the robot, so the gap between
    # a foot and its shadow shows how high it is; the headlight is dimmed so that the shadows keep their contrast
    spec.worldbody.add_light(name="sun", pos=[0.5, 1.5, 4.0], dir=[-0.1, -0.35, -1.0], castshadow=True,
                             type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM,
                             diffuse=[0.75, 0.75, 0.72],
                             specular=[0.15, 0.15, 0.15])
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.3, 0.3, 0.3]
    spec.visual.headlight.specular = [0.0, 0.0, 0.0]


#: Planks and the start platform: a saturated orange that the grey checker floor never shows.
PLANK_RGBA = (0.95, 0.55, 0.1, 1.0)
FLOOR_MATERIAL = "floor_checker"


def _add_visual_assets(spec: mujoco.MjSpec) -> None:
    """Render-only assets: a 0.2 m checker floor (distances can be counted in squares), a sky gradient with a
    horizon, shadow map settings and an off-screen buffer large enough for 1280x960 video. No physics field."""
    spec.add_texture(name="skybox", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=[0.55, 0.72, 0.9], rgb2=[0.95, 0.97, 1.0],
                     width=16, height=96)  # a gradient needs few texels; every model copy carries them
    spec.add_texture(name=FLOOR_MATERIAL, type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, rgb1=[0.78, 0.8, 0.82], rgb2=[0.58, 0.61, 0.65],
                     mark=mujoco.mjtMark.mjMARK_EDGE, markrgb=[0.35, 0.37, 0.4], width=64, height=64)
    mat = spec.add_material(name=FLOOR_MATERIAL, texuniform=True, texrepeat=[5, 5], reflectance=0.0)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = FLOOR_MATERIAL
    # the scene's visual size (shadow box, clip planes) fixed at the bare robot's, so that a plank does not change
    # the look of the rest of the picture; stat.extent and stat.center are read by rendering only
    spec.stat.extent = 0.6
    spec.stat.center = [0.4, 0.0, 0.15]
    spec.visual.quality.shadowsize = 2048
    spec.visual.map.shadowclip = 0.5  # a tight shadow box around the robot (the light tracks it): no far-field acne
    spec.visual.quality.offsamples = 0  # multisampling costs 2-3x per frame in software GL (EGL on llvmpipe)
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960
