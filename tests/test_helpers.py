"""Finding runs and checkpoints, and quaternion helpers."""

from __future__ import annotations

import math

import pytest
import torch

from legged_jump.utils.helpers import get_load_path
from legged_jump.utils.math import quat_error, quat_mul, quat_rotate, quat_rotate_inverse, quat_to_euler_xyz


def test_missing_log_root_says_where(tmp_path):
    with pytest.raises(FileNotFoundError, match=str(tmp_path / "nope")):
        get_load_path(tmp_path / "nope")


def test_latest_run_and_checkpoint(tmp_path):
    for run in ["Dec01_10-00-00", "Dec02_10-00-00"]:
        (tmp_path / run).mkdir()
        for it in [0, 50, 100]:
            torch.save({"iter": it}, tmp_path / run / f"model_{it}.pt")
    assert get_load_path(tmp_path) == tmp_path / "Dec02_10-00-00" / "model_100.pt"
    assert get_load_path(tmp_path, "Dec01_10-00-00", 50) == tmp_path / "Dec01_10-00-00" / "model_50.pt"
    with pytest.raises(FileNotFoundError, match="iterations saved there: 0, 50, 100"):
        get_load_path(tmp_path, "Dec01_10-00-00", 75)
    with pytest.raises(FileNotFoundError, match="runs there"):
        get_load_path(tmp_path, "Jan01_00-00-00")


def _axis_angle(axis, angle):
    axis = torch.tensor(axis, dtype=torch.float64)
    axis = axis / axis.norm()
    return torch.cat([torch.tensor([math.cos(angle / 2)], dtype=torch.float64), axis * math.sin(angle / 2)])


def test_quaternion_rotation_matches_rotation_about_z():
    q = _axis_angle([0, 0, 1], math.pi / 2)
    v = torch.tensor([1.0, 0.0, 0.0], dtype=torch.float64)
    assert torch.allclose(quat_rotate(q, v), torch.tensor([0.0, 1.0, 0.0], dtype=torch.float64), atol=1e-12)
    assert torch.allclose(quat_rotate_inverse(q, quat_rotate(q, v)), v, atol=1e-12)


def test_quat_error_norm_is_sin_half_angle_and_sign_invariant():
    q_ref = _axis_angle([1, 2, 3], 0.3)
    q = _axis_angle([0, 0, 1], 0.0)
    err = quat_error(q_ref, q)
    assert err.norm().item() == pytest.approx(math.sin(0.15), abs=1e-12)
    assert torch.allclose(quat_error(-q_ref, q), err)
    assert torch.allclose(quat_error(q_ref, q_ref), torch.zeros(3, dtype=torch.float64), atol=1e-12)


def test_euler_of_composed_rotation():
    roll = _axis_angle([1, 0, 0], 0.2)
    pitch = _axis_angle([0, 1, 0], -0.1)
    rpy = quat_to_euler_xyz(quat_mul(pitch, roll))
    assert rpy[0].item() == pytest.approx(0.2, abs=1e-9) and rpy[1].item() == pytest.approx(-0.1, abs=1e-9)


def test_threads_follow_the_flag_then_the_rollout_then_omp(monkeypatch):
    """One count for torch and MuJoCo's rollout per process: two runs side by side do not oversubscribe the cores."""
    import torch

    from legged_jump.utils.helpers import available_cores, configure_threads

    before = torch.get_num_threads()
    try:
        monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
        assert configure_threads(1) == 1 and torch.get_num_threads() == 1
        assert configure_threads(None, sim_nthread=2) == 2 and torch.get_num_threads() == 2
        monkeypatch.setenv("OMP_NUM_THREADS", "1")
        assert configure_threads(None) == 1 and torch.get_num_threads() == 1
        monkeypatch.delenv("OMP_NUM_THREADS")
        assert configure_threads(None) == available_cores()
        with pytest.raises(ValueError, match="--threads"):
            configure_threads(0)
    finally:
        torch.set_num_threads(before)


def test_threads_flag_sets_the_rollout_and_torch(monkeypatch):
    import argparse

    import torch

    import envs  # noqa: F401
    from legged_jump.utils.task_registry import task_registry

    before = torch.get_num_threads()
    try:
        args = argparse.Namespace(task="a1_jump_flat", num_envs=2, overrides=[], seed=None, device=None,
                                  sim_device=None, threads=1)
        env, cfg = task_registry.make_env("a1_jump_flat", args)
        assert cfg.sim.nthread == 1 and env.sim.nthread == 1 and torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)
