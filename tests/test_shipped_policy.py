"""The trained policy shipped in resources/policies/: it loads through play's path, its exported files match the
checkpoint's actor, and it really jumps and lands (a small repeat of the 100-robot measurement in docs/training.md)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

import envs  # noqa: F401
from legged_jump import ROOT_DIR
from legged_jump.rl.export import load_exported_policy
from legged_jump.rl.playback import load_run, policy_from_checkpoint, rollout_jump
from legged_jump.utils.task_registry import task_registry

POLICY_DIR = ROOT_DIR / "resources" / "policies" / "a1_jump_flat"
pytestmark = pytest.mark.skipif(not POLICY_DIR.is_dir(), reason="no shipped policy")


@pytest.fixture(scope="module")
def shipped():
    run = load_run("a1_jump_flat", str(POLICY_DIR))
    cfg = run.env_cfg
    cfg.env.num_envs = 16
    cfg.sim.nthread = 1
    cfg.observations.add_noise = False
    cfg.init_state.reference_init_prob = 0.0
    cfg.termination.max_base_pos_error = 0.0
    env, _ = task_registry.make_env("a1_jump_flat", env_cfg=cfg, reference=run.reference)
    policy, _ = policy_from_checkpoint(env, run.train_cfg, run.checkpoint)
    return run, env, policy


def test_shipped_policy_jumps_and_lands_on_the_footholds(shipped):
    """Issue 11: the jump the robot makes is the jump that was planned. 16 robots (the 100-trial numbers are in
    metrics.json): no trunk contact or tilt, the planned distance within 10 cm, and the feet touching down on their
    planned footholds (mean error <= 6 cm; evaluate.py measures 3.5 cm over 100 trials)."""
    _, env, policy = shipped
    ref = env.reference
    planned = torch.as_tensor(ref.at(ref.t_touchdown)["foot_pos"][:, :2], dtype=torch.float)
    touched = torch.full((env.num_envs, 4, 2), float("nan"))
    flown = torch.zeros(env.num_envs, dtype=torch.bool)

    def record(e) -> None:
        contact = e.state.foot_contact
        flown.logical_or_(~contact.any(dim=-1) & (e.episode_length_buf > e.trigger_step))
        new = contact & flown.unsqueeze(-1) & torch.isnan(touched[..., 0])
        xy = e.state.foot_pos[..., :2] - e.env_origins[:, None, :2]
        touched[new] = xy[new]

    m = rollout_jump(env, policy, on_step=record)
    assert m.trunk_clear.mean() >= 0.9, m.summary()
    assert abs(float(np.mean(m.distance)) - 0.8) < 0.1, m.summary()
    err = torch.linalg.norm(touched - planned, dim=-1)
    assert torch.isfinite(err).float().mean() >= 0.9
    assert float(np.nanmean(err.numpy())) <= 0.06, err


def test_shipped_exports_match_the_checkpoint(shipped):
    run, env, policy = shipped
    obs = env.get_observations()
    with torch.inference_mode():
        expected = policy(obs)
    for name in ("policy.pt", "policy.onnx"):
        exported = load_exported_policy(run.run_dir / "exported" / name)
        np.testing.assert_allclose(np.asarray(exported(obs["policy"])), expected.numpy(), atol=1e-5)


def test_shipped_metrics_are_the_claim():
    """Issue 11's claim, measured by evaluate.py --suite flat over 100 trials (metrics.json)."""
    metrics = json.loads((POLICY_DIR / "metrics.json").read_text())
    ev = metrics["evaluate_flat"]
    assert ev["num_trials"] == 100 and ev["S"] >= 95
    assert ev["foot_error_touchdown_mean"] <= 0.05 and ev["feet_within_8cm"] >= 0.9
    assert metrics["trunk_clear_rate"] >= 0.95  # play.py, 100 robots
