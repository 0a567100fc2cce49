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


def test_shipped_policy_jumps_and_lands(shipped):
    _, env, policy = shipped
    m = rollout_jump(env, policy)
    assert m.survived.mean() >= 0.75, m.summary()  # landed upright; 100 robots: see metrics.json
    assert np.mean(m.distance) >= 0.55 and np.min(m.distance[m.survived]) >= 0.4, m.summary()


def test_shipped_exports_match_the_checkpoint(shipped):
    run, env, policy = shipped
    obs = env.get_observations()
    with torch.inference_mode():
        expected = policy(obs)
    for name in ("policy.pt", "policy.onnx"):
        exported = load_exported_policy(run.run_dir / "exported" / name)
        np.testing.assert_allclose(np.asarray(exported(obs["policy"])), expected.numpy(), atol=1e-5)


def test_shipped_metrics_are_the_claim():
    metrics = json.loads((POLICY_DIR / "metrics.json").read_text())
    assert metrics["num_trials"] == 100
    assert metrics["landed_beyond_rate"] >= 0.8 and metrics["min_distance"] == 0.6  # the jump-task issue's claim
    assert metrics["survival_rate"] >= 0.8 and metrics["distance_mean"] >= 0.6
