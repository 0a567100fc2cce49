"""The trained policy shipped in resources/policies/: it loads through play's path, its exported files match the
checkpoint's actor, and it really jumps and lands (a small repeat of the 100-robot measurement in docs/training.md)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

import envs  # noqa: F401
from legged_jump import ROOT_DIR
from legged_jump.eval.scenarios import RandomisationCfg
from legged_jump.eval.scoring import Thresholds
from legged_jump.rl.export import load_exported_policy
from legged_jump.rl.playback import deployment_cfg, load_run, policy_from_checkpoint, rollout_jump
from legged_jump.utils.task_registry import task_registry

POLICIES_DIR = ROOT_DIR / "resources" / "policies"
POLICY_DIR = POLICIES_DIR / "a1_jump_flat"
#: every shipped policy: a folder laid out as a run folder, named after its task
SHIPPED = sorted(d.name for d in POLICIES_DIR.iterdir() if (d / "run.yaml").is_file()) if POLICIES_DIR.is_dir() else []
pytestmark = pytest.mark.skipif(not SHIPPED, reason="no shipped policy")


def _load(task: str, num_envs: int = 16, still_start: bool = False, friction: float | None = None):
    """The shipped policy of ``task`` in its deployment form, on flat ground (where its footholds are measured);
    ``still_start``: no start-posture noise and the evaluation's friction range, as evaluate.py's trials start;
    ``friction``: every world on that ground friction instead."""
    run = load_run(task, str(POLICIES_DIR / task))
    cfg = deployment_cfg(run.env_cfg)
    cfg.env.num_envs = num_envs
    if still_start:
        cfg.init_state.joint_noise = 0.0
        # the evaluation's ground friction range (a fixed model variant would be the range's lowest, mu 0.5: with
        # randomize_friction off every world keeps variant 0 of the friction bank)
        cfg.domain_rand.friction_range = list(RandomisationCfg().friction_range)
        cfg.domain_rand.num_friction_variants = 4
    if friction is not None:
        cfg.domain_rand.friction_range = [friction, friction]
        cfg.domain_rand.num_friction_variants = 1
    cfg.sim.nthread = 1
    cfg.terrain.kind = "flat"
    env, _ = task_registry.make_env(task, env_cfg=cfg, reference=run.reference)
    policy, _ = policy_from_checkpoint(env, run.train_cfg, run.checkpoint)
    return run, env, policy


@pytest.fixture(scope="module")
def shipped():
    return _load("a1_jump_flat")


def _touchdown_errors(env, policy):
    """Roll the jump out; each foot's xy distance (N, 4) from its planned foothold where it first touches down
    after the flight (NaN for a foot that never does), and the rollout's metrics. The flight is what the
    evaluation calls one (Thresholds.min_flight_time with no foot down): the carried-stance policies lift all four
    feet for a single step in the push, which is not the jump."""
    ref = env.reference
    planned = torch.as_tensor(ref.at(ref.t_touchdown)["foot_pos"][:, :2], dtype=torch.float)
    touched = torch.full((env.num_envs, 4, 2), float("nan"))
    flown = torch.zeros(env.num_envs, dtype=torch.bool)
    airborne = torch.zeros(env.num_envs, dtype=torch.long)
    min_steps = max(1, round(Thresholds().min_flight_time / env.step_dt))

    def record(e) -> None:
        contact = e.state.foot_contact
        up = ~contact.any(dim=-1) & (e.episode_length_buf > e.trigger_step)
        airborne.copy_(torch.where(up, airborne + 1, torch.zeros_like(airborne)))
        flown.logical_or_(airborne >= min_steps)
        new = contact & flown.unsqueeze(-1) & torch.isnan(touched[..., 0])
        xy = e.state.foot_pos[..., :2] - e.env_origins[:, None, :2]
        touched[new] = xy[new]

    m = rollout_jump(env, policy, on_step=record)
    return torch.linalg.norm(touched - planned, dim=-1), m


def test_shipped_policy_jumps_and_lands_on_the_footholds(shipped):
    """Issue 11: the jump the robot makes is the jump that was planned. 16 robots (the 100-trial numbers are in
    metrics.json): no trunk contact or tilt, the planned distance within 10 cm, and the feet touching down on their
    planned footholds (mean error <= 6 cm; evaluate.py measures 2.6 cm over 100 trials)."""
    _, env, policy = shipped
    err, m = _touchdown_errors(env, policy)
    assert m.trunk_clear.mean() >= 0.9, m.summary()
    assert abs(float(np.mean(m.distance)) - 0.8) < 0.1, m.summary()
    assert torch.isfinite(err).float().mean() >= 0.9
    assert float(np.nanmean(err.numpy())) <= 0.06, err


@pytest.mark.parametrize("task", SHIPPED)
def test_shipped_exports_match_the_checkpoint(task):
    """Every shipped policy: its task is the folder's name, and the TorchScript and ONNX files are its actor."""
    run, env, policy = _load(task, num_envs=4)
    assert run.task == task  # load_run refuses a folder whose run.yaml names another task
    obs = env.get_observations()
    with torch.inference_mode():
        expected = policy(obs)
    for name in ("policy.pt", "policy.onnx"):
        exported = load_exported_policy(run.run_dir / "exported" / name)
        np.testing.assert_allclose(np.asarray(exported(obs["policy"])), expected.numpy(), atol=1e-5)


@pytest.mark.parametrize("task", [t for t in SHIPPED if t != "a1_jump_flat"])
def test_shipped_fine_tunes_still_land_on_flat_ground(task):
    """The rough and landing-polygon policies, fine-tuned from the flat one, still jump onto their own planned
    footholds on flat ground: 8 robots, no trunk contact, mean touch-down foot error <= 10 cm (evaluate.py's flat
    suite's numbers are in metrics.json), started as the evaluation starts them (no start-posture noise, ground
    friction from the evaluation's range)."""
    _, env, policy = _load(task, num_envs=8, still_start=True)
    err, m = _touchdown_errors(env, policy)
    assert m.trunk_clear.mean() >= 0.85, m.summary()
    assert torch.isfinite(err).float().mean() >= 0.9
    assert float(np.nanmean(err.numpy())) <= 0.10, err


#: Shipped policies that do not land on their footholds at the bottom of the training friction range (mu 0.5;
#: docs/results.md "Low friction"), 8 robots each: the flat one slips in the push and jumps 0.59 m (feet 18 cm off),
#: narrow and wide land 22 / 45 cm off (narrow: slips, 0.59 m). The proposed one shipped before session 8 landed
#: and then sank until its trunk touched the ground (0/8 trunk clear); the session-8 proposed and ablation land.
#: The session-17 and -18 ablations land 10-17 cm off (mean 13.7 / 13.9 cm; their flat suite at mu 0.7-1.0: 3.1 /
#: 3.0 cm), the proposed ones land (8.3 / 8.0 cm). Strict: a fix shows.
LOW_FRICTION_FAILS = {"a1_jump_flat", "a1_jump_narrow", "a1_jump_wide", "a1_jump_rough_norelax"}


@pytest.mark.parametrize("task", [
    pytest.param(t, marks=pytest.mark.xfail(strict=True, reason="does not land at mu 0.5 (LOW_FRICTION_FAILS)"))
    if t in LOW_FRICTION_FAILS else t for t in SHIPPED])
def test_shipped_policies_land_at_the_lowest_trained_friction(task):
    """mu 0.5 is the low end of every task's training friction (domain_rand.friction_range) and below the plan's
    0.45 x cos(pi/8) margin only by the cone's shape: each shipped policy must still land there, 8 robots, no trunk
    contact, mean touch-down foot error <= 10 cm (the evaluation's trials draw mu from 0.7-1.0 instead)."""
    _, env, policy = _load(task, num_envs=8, still_start=True, friction=0.5)
    err, m = _touchdown_errors(env, policy)
    assert m.trunk_clear.mean() >= 0.85, m.summary()
    assert torch.isfinite(err).float().mean() >= 0.9
    assert float(np.nanmean(err.numpy())) <= 0.10, err


def _flat_claim(ev: dict) -> dict:
    """evaluate.py's flat-suite summary in metrics.json: flat keys, or (older files) the one cell's."""
    if "cells" in ev:
        cell = ev["cells"]["flat/flat"]
        return {"num_trials": cell["num_trials"], "S": cell["counts"]["S"], **cell}
    return ev


@pytest.mark.parametrize("task", [t for t in ("a1_jump_flat", "a1_jump_narrow", "a1_jump_wide") if t in SHIPPED])
def test_shipped_metrics_are_the_claim(task):
    """Issue 11's goals for the flat-ground policies, measured by evaluate.py --suite flat over 100 trials
    (metrics.json): >= 95/100 upright, mean touch-down foot error <= 5 cm, >= 90 % of the feet within 8 cm."""
    metrics = json.loads((POLICIES_DIR / task / "metrics.json").read_text())
    ev = _flat_claim(metrics["evaluate_flat"])
    assert ev["num_trials"] == 100 and ev["S"] >= 95
    assert ev["foot_error_touchdown_mean"] <= 0.05 and ev["feet_within_8cm"] >= 0.9
    assert metrics["trunk_clear_rate"] >= 0.95  # play.py, 100 robots
