"""Multi-GPU training with rsl-rl's data-parallel PPO: one process per GPU, started by ``torchrun``.

    torchrun --standalone --nproc_per_node=4 train.py --task=a1_jump_rough --set sim.backend=warp --num_envs 4096

What each rank does, and why:

* **its own GPU**: rank r simulates and learns on ``cuda:<LOCAL_RANK>`` (rsl-rl 5.5 refuses any other device).
  ``--device`` / ``--sim_device`` may be left out or given as plain ``cuda``; a different index is an error.
* **its own worlds**: ``--num_envs`` is *per rank* (as in Isaac Lab and mjlab), so N GPUs step N x num_envs worlds
  and the PPO batch grows with them; rsl-rl all-reduces the gradients.
* **its own seed**: rank r uses ``seed + r``, so the ranks draw different triggers, spawn pads, frictions and
  noise. Rank 0 keeps the seed of a one-GPU run; the policy weights are broadcast from rank 0 at the start.
* **one run folder**: only rank 0 writes ``logs/<experiment>/<run>/`` (configs, reference, checkpoints,
  tensorboard); rsl-rl already silences the other ranks' logger, and :func:`owns_run_folder` guards our own files.

rsl-rl 5.5 initialises NCCL only, so this runs on NVIDIA GPUs; on a CPU-only machine everything here is testable
except the process group itself (tests/test_distributed.py).
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Mapping
from dataclasses import dataclass

import torch

__all__ = ["DistInfo", "configure", "dist_info", "owns_run_folder", "rank_seed"]


@dataclass(frozen=True)
class DistInfo:
    """Where this process sits in a ``torchrun`` job (world_size 1: not distributed)."""

    rank: int = 0
    local_rank: int = 0
    world_size: int = 1

    @property
    def is_distributed(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        """Rank 0: the process that owns the run folder and prints the summary."""
        return self.rank == 0

    @property
    def device(self) -> str:
        """The device rsl-rl requires for this rank."""
        return f"cuda:{self.local_rank}" if self.is_distributed else "cpu"


def dist_info(environ: Mapping[str, str] | None = None) -> DistInfo:
    """Read ``WORLD_SIZE`` / ``RANK`` / ``LOCAL_RANK`` (set by torchrun) the way rsl-rl does, with checks.

    Raises:
        ValueError: a variable that is not an integer, or ranks outside [0, WORLD_SIZE).
    """
    env = os.environ if environ is None else environ

    def read(name: str, default: int) -> int:
        raw = env.get(name, "")
        if raw == "":
            return default
        try:
            return int(raw)
        except ValueError:
            raise ValueError(f"environment variable {name}={raw!r} is not an integer (set by torchrun)") from None

    world = read("WORLD_SIZE", 1)
    if world < 1:
        raise ValueError(f"WORLD_SIZE must be at least 1, got {world}")
    rank, local = read("RANK", 0), read("LOCAL_RANK", 0)
    if not 0 <= rank < world:
        raise ValueError(f"RANK {rank} must lie in [0, WORLD_SIZE={world})")
    if not 0 <= local < world:
        raise ValueError(f"LOCAL_RANK {local} must lie in [0, WORLD_SIZE={world})")
    return DistInfo(rank=rank, local_rank=local, world_size=world)


def rank_seed(seed: int | None, info: DistInfo) -> int | None:
    """``seed + rank``; rank 0 (and a one-process run) keeps ``seed`` unchanged, None included."""
    if info.rank == 0:
        return seed
    return (0 if seed is None else int(seed)) + info.rank


def owns_run_folder(info: DistInfo | None = None) -> bool:
    """True in the one process that writes the run folder (rank 0, or any non-distributed run)."""
    return (dist_info() if info is None else info).is_main


def configure(args: argparse.Namespace, info: DistInfo | None = None, need_cuda: bool = True) -> DistInfo:
    """Adapt parsed ``train.py`` flags to this rank, in place: device, simulation device and seed.

    A one-process run (``WORLD_SIZE`` unset or 1) is returned untouched. Under torchrun the rank's GPU is made
    the current CUDA device before any env is built, so stray allocations (warp, torch) land there too.
    ``need_cuda=False`` skips the check that this rank's GPU exists (tests of the flag handling on a CPU).

    Raises:
        ValueError: a ``--device`` / ``--sim_device`` naming another GPU than this rank's, or a CPU device; no
            CUDA device for this rank (rsl-rl 5.5's multi-GPU PPO uses NCCL), before anything is built or written.
    """
    info = dist_info() if info is None else info
    if not info.is_distributed:
        return info
    if need_cuda and torch.cuda.device_count() <= info.local_rank:
        raise ValueError(f"WORLD_SIZE={info.world_size}: rank {info.rank} needs cuda:{info.local_rank}, but torch "
                         f"sees {torch.cuda.device_count()} CUDA device(s); rsl-rl's multi-GPU PPO runs on NVIDIA "
                         "GPUs only (NCCL). Run without torchrun for one device")
    want = torch.device(info.device)
    for flag in ("device", "sim_device"):
        given = getattr(args, flag, None)
        if given is None:
            continue
        dev = torch.device(given)
        if dev.type != "cuda" or (dev.index is not None and dev.index != want.index):
            raise ValueError(f"--{flag} {given}: under torchrun rank {info.rank} (LOCAL_RANK {info.local_rank}) "
                             f"trains on {want}; leave --{flag} out or give 'cuda'")
        setattr(args, flag, str(want))
    if getattr(args, "device", None) is None:
        args.device = str(want)
    args.seed = rank_seed(getattr(args, "seed", None), info)
    if need_cuda:
        torch.cuda.set_device(want)
    return info
