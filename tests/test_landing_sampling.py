"""Where and how episodes start and end: a new spawn every reset, starts in the planned flight, an early end after a
settled landing, the fall term, and the landing classes a terrain shows (issues 22 and 24)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import envs  # noqa: F401
from envs.a1.a1_jump_config import A1JumpFlatCfg, A1JumpRoughCfg
from legged_jump import ROOT_DIR
from legged_jump.rl.playback import deployment_cfg, load_run, policy_from_checkpoint
from legged_jump.sim import Terrain
from legged_jump.sim.landings import classify, landing_classes
from legged_jump.utils.task_registry import task_registry
from tests.conftest import set_fields


def _env(cfg_cls, n: int = 8, task: str = "a1_jump_flat", **changes):
    cfg = cfg_cls()
    cfg.env.num_envs = n
    cfg.sim.nthread = 1
    cfg.observations.add_noise = False
    env, _ = task_registry.make_env(task, env_cfg=set_fields(cfg, changes))
    return env


@pytest.fixture(scope="module")
def rough():
    return _env(A1JumpRoughCfg, n=16, task="a1_jump_rough", init_state__reference_init_prob=0.0,
                init_state__landing_init_prob=0.0)


def test_every_reset_draws_a_new_spawn_on_a_level_pad(rough):
    before = rough.env_origins.clone()
    rough.reset()
    after = rough.env_origins.clone()
    assert (torch.linalg.norm(after - before, dim=-1) > 1e-3).all()
    for xyz in after.numpy():  # each spawn stands on a level pad at the ground's height there
        assert rough.terrain.pad_is_flat(xyz[:2])
        assert xyz[2] == pytest.approx(float(rough.terrain.height_at(xyz[:2])), abs=1e-6)
    np.testing.assert_allclose(rough.state.base_pos[:, :2].numpy(), after[:, :2].numpy(), atol=1e-6)


def test_spawn_kept_when_redraw_is_off():
    env = _env(A1JumpRoughCfg, n=4, task="a1_jump_rough", terrain__redraw_spawn=False)
    before = env.env_origins.clone()
    env.reset()
    torch.testing.assert_close(env.env_origins, before)


def test_landing_starts_begin_in_the_planned_flight():
    env = _env(A1JumpFlatCfg, n=64, init_state__landing_init_prob=1.0, init_state__landing_init_window=[0.04, 0.2])
    td = env.touchdown_step
    lo, hi = td - round(0.2 / env.step_dt), td - round(0.04 / env.step_dt)
    assert env.ref_step.min().item() >= lo and env.ref_step.max().item() <= hi
    assert len(set(env.ref_step.tolist())) > 3  # spread over the window
    assert (env.trigger_step == -env.ref_step).all()  # already triggered
    k = env.ref_step
    expected = env.ref_base_pos[k] + env.env_origins
    np.testing.assert_allclose(env.state.base_pos.numpy(), expected.numpy(), atol=1e-5)
    assert not env.state.foot_contact.any()  # in the air


def test_landing_share_mixes_with_reference_starts():
    env = _env(A1JumpFlatCfg, n=400, init_state__landing_init_prob=0.5, init_state__reference_init_prob=0.0)
    late = env.ref_step >= env.touchdown_step - round(0.3 / env.step_dt)
    standing = env.ref_step == 0
    assert 0.35 < late.float().mean().item() < 0.65
    assert (late | standing).all()


def test_bad_landing_window_is_refused():
    with pytest.raises(ValueError, match="landing_init_window"):
        _env(A1JumpFlatCfg, n=2, init_state__landing_init_window=[0.3, 0.1])


def _shipped_flat(n: int, **changes):
    run = load_run("a1_jump_flat", str(ROOT_DIR / "resources" / "policies" / "a1_jump_flat"))
    cfg = deployment_cfg(run.env_cfg)
    cfg.env.num_envs = n
    cfg.sim.nthread = 1
    env, _ = task_registry.make_env("a1_jump_flat", env_cfg=set_fields(cfg, changes), reference=run.reference)
    policy, _ = policy_from_checkpoint(env, run.train_cfg, run.checkpoint)
    return env, policy


@pytest.mark.parametrize("wait", [0.3, 1.2])  # 1.2 s: past the end of the plan, where the reference clock stops
def test_a_settled_landing_ends_the_episode_as_a_time_out(wait):
    """The shipped flat policy lands and stands: with end_after_landing every episode ends as a time-out that long
    after the planned touch-down, standing upright on its feet, before the 3 s episode."""
    env, policy = _shipped_flat(8, termination__end_after_landing=wait, init_state__joint_noise=0.0)
    assert env.touchdown_step + round(1.2 / env.step_dt) > env.ref_len  # the long wait outlasts the plan
    env.trigger_step[:] = 20
    ended_at = torch.full((env.num_envs,), -1)
    settled = torch.zeros(env.num_envs, dtype=torch.bool)
    obs = env.get_observations()
    with torch.inference_mode():
        for step in range(env.max_episode_length):
            obs, _, dones, extras = env.step(policy(obs))
            first = dones & (ended_at < 0)
            ended_at[first] = step + 1
            settled |= first & extras["time_outs"]
            if (ended_at >= 0).all():
                break
    after_td = ended_at - (20 + env.touchdown_step)
    assert settled.all(), "every robot lands, settles and ends as a time-out"
    assert (after_td >= round(wait / env.step_dt)).all() and (ended_at < env.max_episode_length).all()


def test_fall_term_pays_once_when_tilt_ends_the_episode():
    env = _env(A1JumpFlatCfg, n=4, termination__max_tilt=0.3, rewards__scales__fall=-10.0,
               init_state__reference_init_prob=0.0, termination__max_base_pos_error=0.0)
    qpos = torch.zeros(4, env.nq)
    qpos[:, :3] = torch.tensor([0.0, 0.0, 0.35])
    roll = torch.tensor([0.0, 0.5, 0.0, -0.5])  # worlds 1 and 3 start rolled past the limit, high above the ground
    qpos[:, 3] = torch.cos(roll / 2)
    qpos[:, 4] = torch.sin(roll / 2)
    qpos[:, 7:] = env.default_joint_pos
    env.sim.reset(torch.arange(4), qpos, torch.zeros(4, env.nv))
    env.step(torch.zeros(4, env.num_actions))
    assert env.fall_buf.tolist() == [False, True, False, True]
    assert env.extras["episode"]["fall_rate"].item() == pytest.approx(1.0)  # the two that reset both fell
    assert env.reward_scales["fall"] == pytest.approx(-10.0 * env.step_dt)  # base_collision's weight, per step


def test_landing_classes_on_hand_made_footholds():
    d = np.array([
        [0.0, 0.0, 0.0, 0.0],       # level
        [0.1, 0.1, 0.0, 0.0],       # front pair up
        [0.0, 0.0, 0.1, 0.1],       # hind pair up
        [0.1, 0.0, 0.1, 0.0],       # right side up
        [0.0, 0.1, 0.0, 0.0],       # one foot (FL)
        [-0.1, -0.1, -0.1, -0.1],   # lower than take-off
    ])
    got = classify(d, 0.08)
    assert got["level"].tolist() == [True, False, False, False, False, False]
    assert got["front_pair"].tolist() == [False, True, False, False, False, False]
    assert got["hind_pair"].tolist() == [False, False, True, False, False, False]
    assert got["one_side"].tolist() == [False, False, False, True, False, False]
    assert got["one_foot"].tolist() == [False, False, False, False, True, False]
    assert got["lower"].tolist() == [False, False, False, False, False, True]


def test_legged_gym_terrain_shows_the_grids_landings_and_the_old_one_does_not():
    footholds = np.array([[0.1805, -0.131], [0.1805, 0.131], [-0.1805, -0.131], [-0.1805, 0.131]]) + [0.8, 0.0]
    new = landing_classes(Terrain.discrete_obstacles(seed=0, spawn_jitter=(0.1, 0.1)), footholds, n=2000)
    old = landing_classes(Terrain.discrete_obstacles(seed=0, heights="uniform", pad_jitter=0.0), footholds, n=2000)
    for cls in ("front_pair", "hind_pair", "one_side", "one_foot"):
        assert new[0.1][cls] > 0.02, cls  # each of the grid's kinds of landing at 10 cm, in some % of landings
        assert old[0.1][cls] == 0.0, cls
    assert math.isclose(sum(old[0.1][c] for c in ("level",)), 1.0)


def test_curriculum_bands_grow_in_height_and_robots_move_between_them():
    t = Terrain.discrete_obstacles(seed=0, levels=4)
    ys = np.linspace(-20, 20, 801)
    for k in range(4):  # band k's blocks reach (k + 1) / 4 of the full height
        rows = (ys > -20 + 10 * k + 1) & (ys < -20 + 10 * (k + 1) - 1)
        assert np.abs(t.heights[rows]).max() == pytest.approx(0.1 * (k + 1) / 4, abs=1e-6)
    pts = t.spawn_points(200, np.random.default_rng(0), levels=np.full(200, 2))
    assert (t.pad_level[np.argmin(np.abs(pts[:, None, :2] - t.spawn_xy[None]).max(-1), axis=1)] == 2).all()

    env = _env(A1JumpRoughCfg, n=6, task="a1_jump_rough", terrain__curriculum=True, terrain__num_levels=4,
               terrain__max_init_level=1)
    assert env.terrain_level.max().item() <= 1
    env.terrain_level[:] = torch.tensor([0, 1, 2, 3, 3, 1])
    env.episode_length_buf[:] = torch.tensor([150, 150, 40, 40, 150, 40])  # time-outs (150 = 3 s) and falls
    env._update_terrain_levels(torch.arange(6))
    lv = env.terrain_level.tolist()
    assert lv[:4] == [1, 2, 1, 2] and lv[5] == 0 and 0 <= lv[4] <= 3  # the top band's success goes anywhere
    env.reset()
    for i, xy in enumerate(env.env_origins[:, :2].numpy()):  # each robot spawned on a pad of its band
        pad = np.argmin(np.abs(xy[None] - env.terrain.spawn_xy).max(-1))
        assert env.terrain.pad_level[pad] == env.terrain_level[i].item()


def test_deployment_form_starts_standing_and_watches_to_the_end():
    """Play and evaluation run a policy as a robot would: no flight starts, no early end after landing."""
    cfg = A1JumpRoughCfg()
    cfg.init_state.landing_init_prob = 0.3
    cfg.termination.end_after_landing = 0.5
    dep = deployment_cfg(cfg)
    assert dep.init_state.landing_init_prob == 0.0 and dep.termination.end_after_landing == 0.0
    assert cfg.init_state.landing_init_prob == 0.3  # the task's own config is left alone


def test_critic_sees_the_ground_under_the_planned_footholds():
    env = _env(A1JumpRoughCfg, n=6, task="a1_jump_rough", observations__critic_footholds=True)
    sl = env.privileged_obs_layout["foothold_height"]
    planned = env.ref_touchdown_feet_xy.numpy()
    for i, xyz in enumerate(env.env_origins.numpy()):  # after every reset: this episode's landing ground
        want = env.terrain.height_at(xyz[None, :2] + planned) - xyz[2]
        np.testing.assert_allclose(env.get_observations()["privileged"][i, sl].numpy(), want, atol=1e-6)
    without = _env(A1JumpRoughCfg, n=2, task="a1_jump_rough", observations__critic_footholds=False)
    assert env.num_privileged_obs == without.num_privileged_obs + 12
