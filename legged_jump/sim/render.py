"""Off-screen pictures of a jump that a person can read: a side camera over the whole jump, the plan drawn in.

Why this module exists: a camera glued to the trunk over a plain floor shows neither height, flight nor distance.
Here the default camera looks at the robot from its right side and frames the planned jump from take-off to
landing (``camera="side"``), or slides along with the trunk at a fixed height (``"track"``); ``"follow"`` is the
old close trunk-tracking view. The compiled model carries the floor checker (0.2 m squares), sky and shadows
(visual assets of :func:`legged_jump.sim.model.build_model`); on top of MuJoCo's scene this module draws
overlays as extra geoms in the ``mjvScene`` (``mjv_initGeom`` / ``mjv_connector``, ``scene.ngeom``), so nothing
here touches ``MjModel`` physics or the simulated ``MjData``:

* the plan's touch-down footholds as magenta discs on the ground (on the plank top where a plank lies there);
* the plan's trunk path as a thin blue line, and a faint blue ghost trunk at the plan's pose of the moment;
* planks come from the model in their own colour (:data:`legged_jump.sim.model.PLANK_RGBA`).

Rendering is only ever built when a picture is asked for (``play.py`` without ``--no_video``, ``evaluate.py
--video``, ``docs/media/make_media.py``); the training path never imports this module. Headless machines need
``MUJOCO_GL=egl`` (set here by default when no display is present).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "CAMERAS",
    "FOOTHOLD_RGBA",
    "GHOST_RGBA",
    "PATH_RGBA",
    "JumpOverlay",
    "JumpRenderer",
    "PLATFORM_RGBA",
    "RenderCfg",
    "colour_platform",
    "egl_available",
    "qpos_from_trace",
    "render_trace",
    "save_frames",
]

CAMERAS = ("side", "track", "follow")
FOOTHOLD_RGBA = (1.0, 0.05, 0.75, 0.9)
PATH_RGBA = (0.1, 0.35, 1.0, 0.55)
GHOST_RGBA = (0.2, 0.45, 1.0, 0.22)
PLATFORM_RGBA = (0.45, 0.42, 0.4, 1.0)  # the start platform of hind-foot scenarios: grey-brown, not a plank
#: The A1 trunk box half sizes (resources/robots/a1/a1.xml, geom "trunk"), for the ghost.
TRUNK_HALF = (0.1335, 0.097, 0.057)


@dataclass
class RenderCfg:
    """What the pictures look like. Defaults: a 640x400 side view over the whole planned jump, all overlays on."""

    width: int = 640
    height: int = 400
    camera: str = "side"  # one of CAMERAS
    footholds: bool = True  # the plan's touch-down footholds on the ground
    plan_path: bool = True  # the plan's trunk path as a line
    ghost: bool = True  # the plan's trunk at the current plan time, faint
    shadows: bool | None = None  # None: on, except on a large heightfield (see JumpRenderer.shadows)
    azimuth: float | None = None  # degrees; None: 90 (side, track: looks along +y, the robot jumps left to right),
    #                               120 (follow)
    elevation: float | None = None  # degrees, negative looks down; None: -14 (side, track), -15 (follow)
    distance: float | None = None  # m; None: frame the planned jump (side), or 2.0 m (track), 1.6 m (follow)

    def __post_init__(self) -> None:
        if self.camera not in CAMERAS:
            raise ValueError(f"camera must be one of {', '.join(CAMERAS)}, got {self.camera!r}")
        if not (16 <= int(self.width) <= 1280 and 16 <= int(self.height) <= 960):
            raise ValueError(f"video size must lie within 16x16 and 1280x960 pixels, got {self.width}x{self.height}")
        if self.distance is not None and not (np.isfinite(self.distance) and self.distance > 0):
            raise ValueError(f"camera distance must be a positive number of metres, got {self.distance}")


@dataclass
class JumpOverlay:
    """The plan in world coordinates, for drawing: footholds (4, 3), trunk path (T, 3) and poses (T, 3) + (T, 4).

    ``dt`` is the plan's sample period; plan sample ``k`` belongs to ``k * dt`` after the jump trigger.
    """

    footholds: np.ndarray
    base_pos: np.ndarray
    base_quat: np.ndarray
    dt: float
    start_xy: np.ndarray = field(default_factory=lambda: np.zeros(2))

    @classmethod
    def from_reference(cls, reference: Any, origin: Sequence[float] = (0.0, 0.0, 0.0), boxes: Sequence[Any] = (),
                       dt: float = 0.02, ground: Callable[[np.ndarray], np.ndarray] | None = None) -> JumpOverlay:
        """The plan of ``reference`` placed at ``origin`` (the robot's reference frame in the world).

        Footholds are the planned foot centres at the planned touch-down, laid on whatever is under them: the top
        of a plank of ``boxes``, else ``ground(xy)`` (a terrain's ``height_at``), else the floor z = 0.
        """
        from legged_jump.sim.terrain import boxes_height_at

        origin = np.asarray(origin, dtype=float)
        ref = reference.resample(dt)
        t_td = float(reference.t_touchdown)
        feet = np.asarray(reference.at(t_td)["foot_pos"], dtype=float).reshape(4, 3) + origin
        floor = np.asarray(ground(feet[:, :2]), dtype=float) if ground is not None else np.zeros(4)
        feet[:, 2] = boxes_height_at(feet[:, :2], list(boxes), floor)
        base = np.asarray(ref.base_pos, dtype=float) + origin
        return cls(feet, base, np.asarray(ref.base_quat, dtype=float), float(dt), origin[:2].copy())

    def step_at(self, t_since_trigger: float) -> int:
        """Plan sample index at a time after the trigger (clamped to the plan)."""
        return int(np.clip(round(t_since_trigger / self.dt), 0, len(self.base_pos) - 1))


def egl_available() -> bool:
    """True if an off-screen OpenGL context can be made here (``MUJOCO_GL=egl`` by default when headless)."""
    _default_gl()
    try:
        import mujoco

        ctx = mujoco.GLContext(16, 16)
        ctx.make_current()
        ctx.free()
        return True
    except Exception:  # noqa: BLE001  (any failure to make a context means: no rendering here)
        return False


def _default_gl() -> None:
    """Headless Linux: EGL unless the user chose a backend. mujoco picks its GL backend when it is first imported
    (GLFW by default, which needs a display), usually long before a video is asked for; where it picked that
    default, its context class is switched to EGL's so that ``MUJOCO_GL`` need not be set by hand."""
    if os.environ.get("DISPLAY") or sys.platform != "linux":
        return
    os.environ.setdefault("MUJOCO_GL", "egl")
    gl = sys.modules.get("mujoco.rendering.classic.gl_context")
    if gl is None or getattr(gl, "_MUJOCO_GL", None) != "":  # not imported yet (it will read MUJOCO_GL), or chosen
        return
    try:
        from mujoco.egl import GLContext
    except Exception:  # noqa: BLE001  (no EGL library: leave mujoco as it is; egl_available() reports False)
        return
    gl.GLContext = GLContext
    gl._MUJOCO_GL = "egl"


class JumpRenderer:
    """Frames of one world of a model: camera mode, overlays; ``frame(qpos, plan_step)`` returns (H, W, 3) uint8.

    Uses its own ``MjData`` (``mj_forward`` on the given qpos only), so rendering never changes a simulation.
    """

    def __init__(self, model: Any, cfg: RenderCfg | None = None, overlay: JumpOverlay | None = None) -> None:
        _default_gl()
        import mujoco

        self._mj = mujoco
        self.cfg = cfg or RenderCfg()
        self.model = model
        self.overlay = overlay
        self.data = mujoco.MjData(model)
        width = min(int(self.cfg.width), int(model.vis.global_.offwidth))
        height = min(int(self.cfg.height), int(model.vis.global_.offheight))
        self.renderer = mujoco.Renderer(model, height=height, width=width)
        self.option = mujoco.MjvOption()
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._aspect = width / height
        self.shadows = bool(self.cfg.shadows) if self.cfg.shadows is not None else self._shadows_by_default(model)
        self._set_camera_defaults()

    @staticmethod
    def _shadows_by_default(model: Any) -> bool:
        """Shadows, unless the scene has a large heightfield: the rough terrain's 801x801 grid in software GL took
        1.6 s per 640x400 frame with shadows and 0.7 s without (flat ground: 0.1-0.2 s with shadows), measured on
        this project's 2-core machine under load; pass ``RenderCfg(shadows=True)`` to have them anyway."""
        vertices = int((model.hfield_nrow * model.hfield_ncol).sum()) if model.nhfield else 0
        return vertices < 100_000

    def set_overlay(self, overlay: JumpOverlay | None) -> None:
        """Draw ``overlay`` from now on (and frame the side camera on its jump)."""
        self.overlay = overlay
        self._set_camera_defaults()

    # ------------------------------------------------------------------ camera
    def _set_camera_defaults(self) -> None:
        c, cam = self.cfg, self.camera
        follow = c.camera == "follow"
        cam.azimuth = c.azimuth if c.azimuth is not None else (120.0 if follow else 90.0)
        cam.elevation = c.elevation if c.elevation is not None else (-15.0 if follow else -14.0)
        if follow:
            cam.distance = c.distance or 1.6
            return
        cam.distance = c.distance or 2.0
        if c.camera == "side":
            lo, hi = self._jump_extent()
            span = hi - lo
            fovy = np.deg2rad(float(self.model.vis.global_.fovy))
            # the horizontal field of view covers the span; the vertical one at least 0.95 m (a standing robot and
            # its 0.45 m apex with room): whichever needs the larger distance
            d_w = span / (2 * np.tan(fovy / 2) * self._aspect)
            d_h = 0.95 / (2 * np.tan(fovy / 2))
            cam.distance = c.distance or float(max(d_w, d_h))
            cam.lookat[:] = [(lo + hi) / 2, self._ground_y(), 0.22]

    def _jump_extent(self) -> tuple[float, float]:
        """x range the side camera must show: the plan from its start to its landing, plus a robot length."""
        if self.overlay is None:
            return -0.6, 1.4
        xs = np.concatenate([self.overlay.base_pos[:, 0], self.overlay.footholds[:, 0]])
        return float(xs.min()) - 0.45, float(xs.max()) + 0.45

    def _ground_y(self) -> float:
        return float(self.overlay.base_pos[0, 1]) if self.overlay is not None else 0.0

    def _update_camera(self) -> None:
        c, cam, q = self.cfg.camera, self.camera, self.data.qpos
        if c == "follow":
            cam.lookat[:] = q[:3]
        elif c == "track":
            cam.lookat[:] = [q[0], self._ground_y(), 0.22]

    # ------------------------------------------------------------------ frames
    def frame(self, qpos: np.ndarray, plan_step: int | None = None) -> np.ndarray:
        """Render ``qpos`` (model nq) with the overlays at plan sample ``plan_step`` (None: no ghost)."""
        mj = self._mj
        self.data.qpos[:] = np.asarray(qpos, dtype=float)
        mj.mj_forward(self.model, self.data)
        self._update_camera()
        self.renderer.update_scene(self.data, self.camera, self.option)
        scene = self.renderer.scene
        scene.flags[mj.mjtRndFlag.mjRND_SHADOW] = self.shadows
        if self.overlay is not None:
            self._draw_overlay(scene, plan_step)
        return self.renderer.render().copy()

    def _draw_overlay(self, scene: Any, plan_step: int | None) -> None:
        ov, c = self.overlay, self.cfg
        assert ov is not None
        if c.footholds:
            for p in ov.footholds:
                self._add(scene, self._mj.mjtGeom.mjGEOM_CYLINDER, [0.032, 0.0015, 0.0], p + [0, 0, 0.0016],
                          FOOTHOLD_RGBA)
        if c.plan_path:
            pts = ov.base_pos[:: max(1, int(round(0.02 / ov.dt)))]
            for a, b in zip(pts[:-1], pts[1:], strict=True):
                if np.linalg.norm(b - a) > 1e-6:
                    self._connect(scene, a, b, 3.0, PATH_RGBA)
        if c.ghost and plan_step is not None:
            k = int(np.clip(plan_step, 0, len(ov.base_pos) - 1))
            mat = np.zeros(9)
            self._mj.mju_quat2Mat(mat, ov.base_quat[k])
            self._add(scene, self._mj.mjtGeom.mjGEOM_BOX, TRUNK_HALF, ov.base_pos[k], GHOST_RGBA, mat)

    def _slot(self, scene: Any) -> Any | None:
        if scene.ngeom >= scene.maxgeom:
            return None  # a full scene drops overlays rather than failing the video
        g = scene.geoms[scene.ngeom]
        scene.ngeom += 1
        return g

    def _add(self, scene: Any, kind: Any, size: Sequence[float], pos: Sequence[float], rgba: Sequence[float],
             mat: np.ndarray | None = None) -> None:
        g = self._slot(scene)
        if g is None:
            return
        mat = np.eye(3).ravel() if mat is None else mat
        self._mj.mjv_initGeom(g, kind, np.asarray(size, float), np.asarray(pos, float), np.asarray(mat, float),
                              np.asarray(rgba, np.float32))
        g.category = self._mj.mjtCatBit.mjCAT_DECOR

    def _connect(self, scene: Any, a: np.ndarray, b: np.ndarray, width: float, rgba: Sequence[float]) -> None:
        g = self._slot(scene)
        if g is None:
            return
        mj = self._mj
        mj.mjv_initGeom(g, mj.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), np.eye(3).ravel(),
                        np.asarray(rgba, np.float32))
        mj.mjv_connector(g, mj.mjtGeom.mjGEOM_LINE, width, np.asarray(a, float), np.asarray(b, float))
        g.category = mj.mjtCatBit.mjCAT_DECOR

    def close(self) -> None:
        self.renderer.close()


def colour_platform(model: Any, num_planks: int) -> Any:
    """Give the boxes after the first ``num_planks`` (an evaluation trial's start platform, parked slots) the start
    platform's colour, on a render-only model: the planks stay the only orange boxes in the picture."""
    import mujoco

    for i in range(num_planks, model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i)
        if name is not None and name.startswith("box_") and int(name[4:]) >= num_planks:
            model.geom_rgba[i] = PLATFORM_RGBA
    return model


def qpos_from_trace(base_pos: np.ndarray, base_quat: np.ndarray, joint_pos: np.ndarray) -> np.ndarray:
    """(T, 19) qpos (free joint, then the 12 joints in MJCF order) from a recorded trace's arrays."""
    return np.concatenate([np.asarray(base_pos), np.asarray(base_quat), np.asarray(joint_pos)], axis=-1)


def save_frames(frames: Sequence[np.ndarray], path: str | Path, fps: float, colors: int = 128) -> Path:
    """Write ``frames`` as MP4 (H.264 via imageio-ffmpeg) or GIF (by the suffix), whole or not at all.

    GIFs use one shared palette of ``colors`` colours without dithering (a dithered checker floor costs several
    times the bytes) and loop forever.
    """
    path = Path(path)
    if not frames:
        raise ValueError(f"no frames to write to {path}")
    suffix = path.suffix.lower()
    if suffix not in (".mp4", ".gif"):
        raise ValueError(f"video file must end in .mp4 or .gif, got {path.name}")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.tmp{suffix}")
    try:
        if suffix == ".mp4":
            import imageio.v2 as imageio

            imageio.mimwrite(str(tmp), list(frames), fps=fps, macro_block_size=1)
        else:
            _write_gif(frames, tmp, fps, colors)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def _write_gif(frames: Sequence[np.ndarray], path: Path, fps: float, colors: int) -> None:
    from PIL import Image

    from legged_jump.sim.model import PLANK_RGBA

    # one palette for the whole clip, from a strip of frames: colours stay put from frame to frame; the overlay and
    # plank colours (a few pixels each) get swatches of their shades, or the quantiser would merge them into greys
    sample = np.concatenate([frames[i] for i in np.linspace(0, len(frames) - 1, 8).astype(int)], axis=0)
    h, w = max(4, sample.shape[0] // 40), sample.shape[1]
    shades = np.linspace(0.45, 1.0, w)[None, :, None]
    swatches = [np.broadcast_to(np.asarray(c[:3])[None, None] * shades * 255, (h, w, 3))
                for c in (FOOTHOLD_RGBA, PATH_RGBA, PLANK_RGBA)]
    sample = np.concatenate([sample, *[s.astype(np.uint8) for s in swatches]], axis=0)
    palette = Image.fromarray(sample).quantize(colors=colors, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    images = [Image.fromarray(f).quantize(palette=palette, dither=Image.Dither.NONE) for f in frames]
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=int(round(1000 / fps)),
                   loop=0, optimize=True, disposal=1)


def render_trace(model: Any, trace: Any, overlay: JumpOverlay | None = None, cfg: RenderCfg | None = None,
                 every: int = 1, start: float | None = None) -> list[np.ndarray]:
    """Frames of a recorded trace (an evaluation ``TrialTrace``: ``t``, ``base_pos``, ``base_quat``, ``joint_pos``,
    ``trigger_time``), one per ``every`` policy steps, from ``start`` seconds after the episode start (default:
    0.3 s before the jump trigger, so a clip does not open on a long wait)."""
    t = np.asarray(trace.t, dtype=float)
    t0 = max(0.0, float(trace.trigger_time) - 0.3) if start is None else float(start)
    qpos = qpos_from_trace(trace.base_pos, trace.base_quat, trace.joint_pos)
    renderer = JumpRenderer(model, cfg, overlay)
    try:
        frames = []
        for k in np.flatnonzero(t >= t0 - 1e-9)[:: max(1, int(every))]:
            if not np.isfinite(qpos[k]).all():
                break  # the physics diverged here: the clip ends at the last good state
            step = overlay.step_at(t[k] - float(trace.trigger_time)) if overlay is not None else None
            frames.append(renderer.frame(qpos[k], step))
        return frames
    finally:
        renderer.close()
