"""Pictures of a jump: visual assets leave the physics alone, overlays and planks are really drawn, files are whole.

The pixel tests render a few frames headless (EGL) of the shipped plan, with and without an element, and check the
pixels that change are where and what they should be; they skip where no off-screen GL context can be made.
"""

from __future__ import annotations

import numpy as np
import pytest

from legged_jump import RESOURCES_DIR
from legged_jump.planning import JumpReference
from legged_jump.sim.model import PLANK_RGBA, build_model
from legged_jump.sim.render import (
    FOOTHOLD_RGBA,
    JumpOverlay,
    JumpRenderer,
    RenderCfg,
    egl_available,
    qpos_from_trace,
    save_frames,
)
from legged_jump.sim.terrain import Box, Terrain

REFERENCE = RESOURCES_DIR / "policies" / "a1_jump_flat" / "reference.npz"
needs_gl = pytest.mark.skipif(not egl_available(), reason="no off-screen OpenGL (MUJOCO_GL=egl) on this machine")


@pytest.fixture(scope="module")
def reference() -> JumpReference:
    return JumpReference.load(REFERENCE)


def _landing_planks(reference: JumpReference) -> list[Box]:
    from legged_jump.eval.scenarios import make_planks, parse_scenario, planned_touchdown_feet

    return make_planks(parse_scenario("front"), 0.10, planned_touchdown_feet(reference))


def _rollout(model, steps: int = 300) -> np.ndarray:
    """qpos, qvel and sensors of a PD-driven drop from 0.45 m with noisy targets: contacts with floor and box."""
    import mujoco

    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    data.qpos[2] = 0.45
    rng = np.random.default_rng(0)
    out = []
    for _ in range(steps):
        data.ctrl[:] = model.key("home").qpos[7:] + rng.normal(0.0, 0.3, model.nu)
        mujoco.mj_step(model, data)
        out.append(np.concatenate([data.qpos, data.qvel, data.sensordata]))
    return np.array(out)


@pytest.mark.parametrize("terrain", ["flat", "rough"])
def test_visual_assets_leave_the_physics_bit_identical(terrain):
    """Checker floor, sky, shadow light and plank colour are render-only: the same rollout to the last bit."""
    ground = Terrain.flat() if terrain == "flat" else Terrain.discrete_obstacles(seed=1, size=(6.0, 6.0),
                                                                                 num_obstacles=40)
    boxes = [Box.on_ground(0.15, 0.0, 0.1, 0.2, 0.05)]
    with_visuals = build_model(terrain=ground, boxes=boxes, visuals=True)
    without = build_model(terrain=ground, boxes=boxes, visuals=False)
    assert with_visuals.ntex == 2 and without.ntex == 0  # the assets are really there in one of them
    a, b = _rollout(with_visuals), _rollout(without)
    assert np.isfinite(a).all() and np.abs(a[:, 2]).max() > 0  # it moved
    assert np.array_equal(a, b)


@needs_gl
def test_footholds_overlay_is_drawn_in_its_colour(reference):
    model = build_model()
    ref = reference.resample(0.02)
    k = 0
    qpos = qpos_from_trace(ref.base_pos[k], ref.base_quat[k], ref.joint_pos[k])
    overlay = JumpOverlay.from_reference(reference)
    plain = JumpRenderer(model, RenderCfg(width=320, height=200, footholds=False, plan_path=False, ghost=False),
                         overlay)
    marked = JumpRenderer(model, RenderCfg(width=320, height=200, plan_path=False, ghost=False), overlay)
    a, b = plain.frame(qpos, k).astype(int), marked.frame(qpos, k).astype(int)
    changed = np.abs(a - b).sum(-1) > 30
    assert 20 < changed.sum() < 0.05 * changed.size  # four small discs, not the whole picture
    target = np.array(FOOTHOLD_RGBA[:3]) * 255
    near = np.linalg.norm(b[changed] - target, axis=-1) < 110  # shaded magenta: red and blue high, green low
    assert near.mean() > 0.5
    # they lie where the plan lands: right of the standing robot in the side view (the jump goes to +x, left->right)
    cols = np.flatnonzero(changed.any(0))
    robot_cols = np.flatnonzero((np.abs(a - plain.frame(qpos_from_trace(ref.base_pos[k] + [0, 0, 5.0],
                                                                          ref.base_quat[k], ref.joint_pos[k]),
                                                          k).astype(int)).sum(-1) > 30).any(0))
    assert cols.mean() > robot_cols.mean()
    plain.close()
    marked.close()


@needs_gl
def test_plan_path_and_ghost_are_drawn(reference):
    model = build_model()
    ref = reference.resample(0.02)
    k = int(round(reference.t_takeoff / 0.02))
    standing = qpos_from_trace(ref.base_pos[0], ref.base_quat[0], ref.joint_pos[0])  # the robot is elsewhere
    overlay = JumpOverlay.from_reference(reference)
    cfg = dict(width=320, height=200, footholds=False)
    none = JumpRenderer(model, RenderCfg(plan_path=False, ghost=False, **cfg), overlay).frame(standing, k)
    path = JumpRenderer(model, RenderCfg(ghost=False, **cfg), overlay).frame(standing, k)
    ghost = JumpRenderer(model, RenderCfg(plan_path=False, **cfg), overlay).frame(standing, k)
    for img in (path, ghost):
        changed = np.abs(none.astype(int) - img.astype(int)).sum(-1) > 20
        assert changed.sum() > 20
        diff = img.astype(int)[changed] - none.astype(int)[changed]
        assert (diff[:, 2] - diff[:, 0]).mean() > 0  # both are blue: blue rises more than red where they are


@needs_gl
def test_planks_are_drawn_in_their_own_colour(reference):
    planks = _landing_planks(reference)
    ref = reference.resample(0.02)
    qpos = qpos_from_trace(ref.base_pos[0], ref.base_quat[0], ref.joint_pos[0])
    cfg = RenderCfg(width=320, height=200, footholds=False, plan_path=False, ghost=False)
    overlay = JumpOverlay.from_reference(reference, boxes=planks)
    floor = JumpRenderer(build_model(), cfg, overlay).frame(qpos).astype(int)
    plank = JumpRenderer(build_model(boxes=planks), cfg, overlay).frame(qpos).astype(int)
    changed = np.abs(floor - plank).sum(-1) > 30
    assert changed.sum() > 100
    px = plank[changed]
    orange = (px[:, 0] > px[:, 1] + 40) & (px[:, 1] > px[:, 2] + 40)  # PLANK_RGBA: red > green > blue
    assert orange.mean() > 0.6
    floor_orange = (floor[..., 0] > floor[..., 1] + 40) & (floor[..., 1] > floor[..., 2] + 40)
    assert floor_orange.sum() == 0  # the floor and sky never show that colour
    assert PLANK_RGBA[0] > PLANK_RGBA[1] > PLANK_RGBA[2]


def test_footholds_sit_on_the_plank_top(reference):
    planks = _landing_planks(reference)
    overlay = JumpOverlay.from_reference(reference, boxes=planks)
    front, hind = overlay.footholds[:2, 2], overlay.footholds[2:, 2]
    np.testing.assert_allclose(front, planks[0].top)
    np.testing.assert_allclose(hind, 0.0)


@needs_gl
@pytest.mark.parametrize("camera", ["side", "track", "follow"])
def test_every_camera_keeps_the_robot_in_view(reference, camera):
    """From take-off to landing the robot is in the picture (its pixels differ from the empty scene)."""
    model = build_model()
    ref = reference.resample(0.02)
    overlay = JumpOverlay.from_reference(reference)
    r = JumpRenderer(model, RenderCfg(width=160, height=100, camera=camera, footholds=False, plan_path=False,
                                      ghost=False), overlay)
    away = qpos_from_trace(ref.base_pos[0] + [0, 0, 50.0], ref.base_quat[0], ref.joint_pos[0])
    for k in (int(reference.t_takeoff / 0.02), len(ref.t) - 1):
        q = qpos_from_trace(ref.base_pos[k], ref.base_quat[k], ref.joint_pos[k])
        img = r.frame(q).astype(int)
        empty = r.frame(away).astype(int) if camera == "side" else None
        if empty is not None:
            assert (np.abs(img - empty).sum(-1) > 30).sum() > 100
        else:
            assert img.std() > 5


def test_render_cfg_refuses_bad_values():
    with pytest.raises(ValueError, match="camera"):
        RenderCfg(camera="top")
    with pytest.raises(ValueError, match="video size"):
        RenderCfg(width=4000)
    with pytest.raises(ValueError, match="distance"):
        RenderCfg(distance=-1.0)


def test_save_frames_gif_and_mp4_whole_or_nothing(tmp_path):
    frames = [np.full((40, 64, 3), i * 20, np.uint8) for i in range(6)]
    gif = save_frames(frames, tmp_path / "a.gif", fps=25)
    mp4 = save_frames(frames, tmp_path / "a.mp4", fps=25)
    from PIL import Image

    with Image.open(gif) as im:
        assert im.n_frames == 6 and im.size == (64, 40)
    assert mp4.stat().st_size > 100
    with pytest.raises(ValueError, match=".mp4 or .gif"):
        save_frames(frames, tmp_path / "a.avi", fps=25)
    with pytest.raises(ValueError, match="no frames"):
        save_frames([], tmp_path / "b.gif", fps=25)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif", "a.mp4"]  # no temporary left over


SHIPPED = RESOURCES_DIR / "policies" / "a1_jump_flat"


@needs_gl
def test_play_writes_an_overlaid_gif_and_the_trial_vs_plan_plot(tmp_path, monkeypatch):
    """play.py on the shipped policy with --camera track --video_format gif --video_size 320x200 --plot: both files
    whole, the plot drawn from robot 0's own episode against the plan it tracked."""
    import argparse

    import play

    monkeypatch.setenv("LEGGED_JUMP_LOGS", str(tmp_path))
    args = argparse.Namespace(task="a1_jump_flat", num_envs=1, max_iterations=None, seed=0, headless=True,
                              resume=False, load_run=str(SHIPPED), checkpoint=None, experiment_name=None,
                              run_name=None, device="cpu", sim_device=None, overrides=[], no_video=False,
                              viewer=False, json="", min_distance=0.6, camera="track", no_overlays=False,
                              video_format="gif", video_size="320x200", plot=True)
    play.play(args)
    out = tmp_path / "play" / "a1_jump_flat"
    (checkpoint,) = SHIPPED.glob("model_*.pt")
    gif, png = out / "videos" / f"{checkpoint.stem}.gif", out / "plots" / f"{checkpoint.stem}_vs_plan.png"
    from PIL import Image

    with Image.open(gif) as im:
        assert im.n_frames > 100 and im.size == (320, 200)
    with Image.open(png) as im:
        assert im.size[0] > 800
    assert not list(out.rglob(".*tmp*"))


def test_trial_recorder_follows_robot_zero_against_the_plan():
    """The recorder's series starts at the jump trigger's clock, holds the plan the env tracks, and stops when
    the robot's episode ends (a reset does not splice a second episode in)."""
    import torch

    import envs  # noqa: F401
    from legged_jump.rl.playback import rollout_jump
    from legged_jump.rl.trial_plot import TrialRecorder
    from legged_jump.utils.task_registry import task_registry

    cfg, _ = task_registry.get_cfgs("a1_jump_flat")
    cfg.env.num_envs = 1
    cfg.init_state.reference_init_prob = 0.0  # as play.py: the robot starts standing and jumps on its trigger
    cfg.termination.max_base_pos_error = 0.0
    env, _ = task_registry.make_env("a1_jump_flat", env_cfg=cfg)
    rec = TrialRecorder(0)
    rollout_jump(env, lambda obs: torch.zeros(1, 12), num_steps=40, on_step=rec)
    s = rec.series()
    assert len(s.t) == 40 and np.all(np.diff(s.t) > 0)
    np.testing.assert_allclose(np.diff(s.t), env.step_dt, atol=1e-6)
    trigger = float(env.trigger_step[0]) * env.step_dt
    np.testing.assert_allclose(s.t[0], env.step_dt - trigger, atol=1e-6)
    np.testing.assert_allclose(s.plan_base_pos, env.ref_base_pos.numpy())
    assert s.t_takeoff < s.t_touchdown and np.isfinite(s.joint_tau).all()
    env.episode_length_buf[0] = 0  # as after a reset: the recording stops, nothing is appended
    rec(env)
    assert rec.done and len(rec.series().t) == 40


@needs_gl
def test_evaluate_video_writes_one_clip_per_cell(tmp_path):
    """evaluate.py --video: a clip per cell next to the results, rendered from the kept traces after scoring."""
    import envs  # noqa: F401  (registers the tasks, as evaluate.py does)
    from legged_jump.eval.cli import main

    out = tmp_path / "ev"
    paths = main(["--task=a1_jump_flat", "--policy", "zero", "--scenarios", "hind", "--heights", "0.05",
                  "--trials", "1", "--no_figures", "--video", "--out", str(out)])
    clips = sorted(p.name for p in (out / "videos").iterdir())
    assert clips == ["landing_hind_0.05.mp4"]
    assert all((out / "videos" / c).stat().st_size > 5000 for c in clips)
    assert paths["video_landing_hind_0.05"] == out / "videos" / "landing_hind_0.05.mp4"


def test_training_path_builds_no_renderer():
    """train.py and the env never import the rendering code (no GL context, no frames, in the training loop)."""
    import subprocess
    import sys

    code = ("import sys, envs, train\n"
            "from legged_jump.utils.task_registry import task_registry\n"
            "cfg, _ = task_registry.get_cfgs('a1_jump_flat'); cfg.env.num_envs = 2\n"
            "env, _ = task_registry.make_env('a1_jump_flat', env_cfg=cfg)\n"
            "bad = [m for m in ('legged_jump.sim.render', 'legged_jump.rl.trial_plot', 'matplotlib') if m in sys.modules]\n"
            "assert not bad, bad\n")
    root = RESOURCES_DIR.parent
    proc = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_start_platform_gets_its_own_colour():
    from legged_jump.sim.render import PLATFORM_RGBA, colour_platform

    planks = [Box.on_ground(0.8, 0.0, 0.1, 0.2, 0.1)]
    platform = Box.on_ground(0.0, 0.0, 0.3, 0.2, 0.1)
    model = colour_platform(build_model(boxes=planks + [platform]), num_planks=1)
    np.testing.assert_allclose(model.geom("box_0").rgba, PLANK_RGBA)
    np.testing.assert_allclose(model.geom("box_1").rgba, PLATFORM_RGBA)


def test_footholds_follow_the_terrain_height(reference):
    """On rough ground the discs lie on the terrain (``Terrain.height_at``), on a plank on its top."""
    overlay = JumpOverlay.from_reference(reference, origin=(1.0, 2.0, 0.0), ground=lambda xy: np.full(len(xy), 0.07))
    np.testing.assert_allclose(overlay.footholds[:, 2], 0.07)
    np.testing.assert_allclose(overlay.base_pos[0, :2], np.asarray(reference.base_pos[0][:2]) + [1.0, 2.0])
