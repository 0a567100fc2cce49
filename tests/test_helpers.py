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


def test_run_args_resolve_the_command_line_once():
    """The run's flags become one RunArgs: --set parsed (task and train parts), --device checked, absent flags None;
    a bad value fails when the object is made, before any run is opened."""
    import argparse

    from legged_jump.utils.helpers import RunArgs

    ns = argparse.Namespace(task="a1_jump_flat", load_run="r", checkpoint=3, experiment_name=None, num_envs=4,
                            seed=None, device=None, sim_device=None, threads=1, resume=False, max_iterations=None,
                            init_from=None, run_name=None, json="x.json",
                            overrides=["control.kd=0.5", "train.algorithm.entropy_coef=0.005"])
    run_args = RunArgs.from_namespace(ns)
    assert (run_args.task, run_args.load_run, run_args.checkpoint, run_args.num_envs) == ("a1_jump_flat", "r", 3, 4)
    assert run_args.env_overrides == {"control": {"kd": 0.5}}
    assert run_args.train_overrides == {"algorithm": {"entropy_coef": 0.005}}
    assert run_args.overrides == ("control.kd=0.5", "train.algorithm.entropy_coef=0.005")
    assert not hasattr(run_args, "json")  # script flags stay with the script
    assert RunArgs.of(run_args) is run_args and RunArgs.of(None) == RunArgs()
    assert RunArgs.from_namespace(argparse.Namespace()) == RunArgs()  # a partial namespace: the rest not given
    with pytest.raises(ValueError, match="--device 'gpu0' is not a torch device"):
        RunArgs(device="gpu0")
    with pytest.raises(ValueError, match="--set expects SECTION.FIELD=VALUE"):
        RunArgs(overrides=("control.kd",))


def test_configure_env_is_the_envs_command_line_handling(monkeypatch):
    """RunArgs.configure_env sizes the config, applies --set, sets the threads and the seed and picks the device,
    in that order (--set sim.nthread counts when --threads is absent)."""
    import torch

    import envs  # noqa: F401
    from legged_jump.utils.helpers import RunArgs
    from legged_jump.utils.task_registry import task_registry

    before = torch.get_num_threads()
    try:
        cfg = task_registry.get("a1_jump_flat").task_cfg()
        device, seed = RunArgs(num_envs=3, overrides=("sim.nthread=1", "control.kd=0.7")).configure_env(cfg, 5)
        assert (device, seed) == ("cpu", 5)  # no --seed: the default handed in (the train config's)
        assert cfg.env.num_envs == 3 and cfg.sim.nthread == 1 and cfg.control.kd == 0.7
        assert torch.get_num_threads() == 1
        assert RunArgs(seed=2, threads=1).configure_env(task_registry.get("a1_jump_flat").task_cfg(), 5)[1] == 2
        with pytest.raises(ValueError, match="unknown sim.backend"):
            RunArgs(overrides=("sim.backend=wrap",)).configure_env(task_registry.get("a1_jump_flat").task_cfg(), 0)
        with pytest.raises(ValueError, match="simulates on the CPU"):
            RunArgs(sim_device="cuda:0", threads=1).configure_env(task_registry.get("a1_jump_flat").task_cfg(), 0)
    finally:
        torch.set_num_threads(before)
