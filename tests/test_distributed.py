"""Multi-GPU plumbing that can be checked without GPUs: torchrun's variables, per-rank devices, seeds and worlds,
and which rank owns the run folder. (The NCCL process group itself needs NVIDIA GPUs: rsl-rl 5.5 uses NCCL only.)"""

from __future__ import annotations

import argparse

import pytest
import torch

from legged_jump.rl.distributed import DistInfo, configure, dist_info, owns_run_folder, rank_seed


def _args(**kw) -> argparse.Namespace:
    base = {"task": "a1_jump_flat", "num_envs": 8, "seed": None, "device": None, "sim_device": None, "overrides": []}
    base.update(kw)
    return argparse.Namespace(**base)


def test_dist_info_reads_torchrun_variables() -> None:
    assert dist_info({}) == DistInfo(0, 0, 1) and not dist_info({}).is_distributed
    info = dist_info({"WORLD_SIZE": "4", "RANK": "3", "LOCAL_RANK": "3"})
    assert info == DistInfo(rank=3, local_rank=3, world_size=4)
    assert info.is_distributed and not info.is_main and info.device == "cuda:3"
    two_nodes = dist_info({"WORLD_SIZE": "4", "RANK": "2", "LOCAL_RANK": "0"})  # second node's first GPU
    assert two_nodes.device == "cuda:0" and two_nodes.rank == 2
    with pytest.raises(ValueError, match="RANK 4 must lie in"):
        dist_info({"WORLD_SIZE": "4", "RANK": "4"})
    with pytest.raises(ValueError, match="not an integer"):
        dist_info({"WORLD_SIZE": "two"})
    with pytest.raises(ValueError, match="at least 1"):
        dist_info({"WORLD_SIZE": "0"})


def test_seeds_are_offset_by_rank_and_rank_zero_keeps_its_own() -> None:
    assert rank_seed(7, DistInfo(0, 0, 4)) == 7 and rank_seed(None, DistInfo(0, 0, 4)) is None
    assert [rank_seed(7, DistInfo(r, r, 4)) for r in range(4)] == [7, 8, 9, 10]
    assert rank_seed(None, DistInfo(2, 2, 4)) == 2


def test_configure_sets_each_rank_on_its_gpu() -> None:
    single = _args(seed=3, device="cpu")
    assert configure(single, DistInfo()) == DistInfo() and single.device == "cpu" and single.seed == 3
    rank1 = _args(seed=3, sim_device="cuda")
    configure(rank1, DistInfo(1, 1, 2), need_cuda=False)
    assert (rank1.device, rank1.sim_device, rank1.seed, rank1.num_envs) == ("cuda:1", "cuda:1", 4, 8)
    rank0 = _args(seed=3, device="cuda:0")
    configure(rank0, DistInfo(0, 0, 2), need_cuda=False)
    assert (rank0.device, rank0.sim_device, rank0.seed) == ("cuda:0", None, 3)
    with pytest.raises(ValueError, match="rank 1 .* trains on cuda:1"):
        configure(_args(device="cuda:0"), DistInfo(1, 1, 2), need_cuda=False)
    with pytest.raises(ValueError, match="--sim_device cpu"):
        configure(_args(sim_device="cpu"), DistInfo(1, 1, 2), need_cuda=False)


@pytest.mark.skipif(torch.cuda.device_count() >= 2, reason="this machine has the GPUs: the check would pass")
def test_configure_refuses_a_rank_without_its_gpu() -> None:
    with pytest.raises(ValueError, match="NCCL"):
        configure(_args(), DistInfo(1, 1, 2))


def test_run_folder_belongs_to_rank_zero(monkeypatch) -> None:
    assert owns_run_folder(DistInfo()) and owns_run_folder(DistInfo(0, 0, 8))
    assert not owns_run_folder(DistInfo(1, 1, 2)) and not owns_run_folder(DistInfo(5, 1, 8))
    monkeypatch.setenv("WORLD_SIZE", "2")
    monkeypatch.setenv("RANK", "1")
    assert not owns_run_folder()
    monkeypatch.setenv("RANK", "0")
    assert owns_run_folder()


def test_each_rank_builds_its_own_worlds_with_its_own_seed() -> None:
    """Ranks 0 and 1 of a 2-GPU job as train.py would build them (on the CPU here): the same task and world count,
    different random episode starts; the train config carries the rank's seed."""
    import envs  # noqa: F401
    from legged_jump import ROOT_DIR
    from legged_jump.planning import JumpReference
    from legged_jump.rl.runner import _apply_train_args
    from legged_jump.utils.task_registry import task_registry

    reference = JumpReference.load(ROOT_DIR / "resources" / "policies" / "a1_jump_flat" / "reference.npz")
    triggers, seeds = [], []
    for rank in (0, 1):
        args = _args(seed=5, num_envs=16)
        configure(args, DistInfo(rank, rank, 2), need_cuda=False)
        args.device = args.sim_device = None  # this machine has no GPU: build the rank's env on the CPU
        env, cfg = task_registry.make_env(args.task, args, reference=reference)
        _, train_cfg = task_registry.get_cfgs(args.task)
        _apply_train_args(train_cfg, args)
        assert env.num_envs == cfg.env.num_envs == 16  # --num_envs is per rank
        triggers.append(env.trigger_step.clone())
        seeds.append(train_cfg.seed)
        env.sim.close()
    assert seeds == [5, 6]
    assert not torch.equal(triggers[0], triggers[1])


def test_only_rank_zero_writes_the_run_folder(monkeypatch, tmp_path) -> None:
    """make_task_runner on a rank other than 0 builds the runner without a log folder: no configs, no checkpoints, no
    tensorboard from it (rsl-rl's process group is not started here: that needs NCCL, so the rank is given to
    ``owns_run_folder`` directly while rsl-rl sees a one-process run)."""
    import envs  # noqa: F401
    from legged_jump import ROOT_DIR
    from legged_jump.planning import JumpReference
    from legged_jump.rl import distributed
    from legged_jump.rl.runner import make_task_runner
    from legged_jump.utils.task_registry import task_registry

    reference = JumpReference.load(ROOT_DIR / "resources" / "policies" / "a1_jump_flat" / "reference.npz")
    env, _ = task_registry.make_env("a1_jump_flat", _args(num_envs=2), reference=reference)
    monkeypatch.setattr(distributed, "dist_info", lambda environ=None: DistInfo(1, 1, 2))
    runner, _, log_dir = make_task_runner(env, "a1_jump_flat", _args(), log_root=tmp_path)
    assert runner.logger.log_dir is None and not log_dir.exists() and not any(tmp_path.iterdir())
    monkeypatch.setattr(distributed, "dist_info", lambda environ=None: DistInfo(0, 0, 2))
    runner, _, log_dir = make_task_runner(env, "a1_jump_flat", _args(), log_root=tmp_path)
    assert runner.logger.log_dir == str(log_dir) and (log_dir / "env_cfg.yaml").is_file()
    env.sim.close()


@pytest.mark.skipif(torch.cuda.device_count() >= 2, reason="this machine has the GPUs: train.py would really start")
def test_train_py_under_torchrun_without_gpus_fails_in_one_line(tmp_path) -> None:
    import os
    import subprocess
    import sys

    from legged_jump import ROOT_DIR

    env = dict(os.environ, WORLD_SIZE="2", RANK="1", LOCAL_RANK="1", LEGGED_JUMP_LOGS=str(tmp_path))
    out = subprocess.run([sys.executable, str(ROOT_DIR / "train.py"), "--task=a1_jump_flat", "--num_envs", "2",
                          "--max_iterations", "1"], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode != 0 and "NCCL" in out.stderr and "Traceback" not in out.stderr, out.stderr[-1500:]
    assert not any(tmp_path.iterdir())
