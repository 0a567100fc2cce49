"""End-to-end training throughput: env steps per second of real PPO iterations, GPU (MuJoCo Warp) or CPU.

One iteration is what ``train.py`` runs: ``num_steps_per_env`` policy steps of every world (policy inference,
``JumpEnv.step`` with its rewards, terminations and resets, rollout storage), returns, then rsl-rl's PPO update.
Env steps/s = worlds x steps per iteration / iteration wall time, after warm-up iterations (the first one also
compiles warp kernels and captures the CUDA graphs). The iterations run in rsl-rl's own ``learn`` loop with its
logger on (tensorboard to a scratch folder), as ``train.py`` runs them; the device is synchronised at every
iteration boundary. ``--budget_s`` (540 s) starts no cell that would end past it, so the default set fits in 10
minutes of one GPU (rough first, the proposed task's terrain).

    python benchmarks/train_throughput.py            # on a GPU: warp, 4096 and 16384 worlds, flat and rough
    python benchmarks/train_throughput.py --device cpu --worlds 32 --iterations 2            # warp's CPU device
    python benchmarks/train_throughput.py --device cpu --backend mujoco --worlds 1024         # the CPU rollout

The paper's schedule is 4096 worlds x 24 steps x 15 000 iterations = 1.47e9 env steps; the last column is the
time that schedule would take at the measured rate.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import platform
import tempfile
import time
from pathlib import Path

import torch

import envs  # noqa: F401
from legged_jump.rl.runner import make_runner, train_cfg_to_dict
from legged_jump.utils.task_registry import task_registry

PAPER_SAMPLES = 4096 * 24 * 15000
TASKS = {"flat": "a1_jump_flat", "rough": "a1_jump_rough"}


def sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def measure(task: str, backend: str, num_envs: int, device: str, iterations: int, warmup: int) -> dict[str, float]:
    """Seconds per iteration and env steps/s of ``iterations`` timed PPO iterations, run as ``train.py`` runs them.

    Why the real loop: rsl-rl's ``OnPolicyRunner.learn`` (through ``JumpRunner``) with its logger writing
    tensorboard events to a scratch folder, so the per-step costs train.py pays are in the numbers: the logger's
    episode bookkeeping (a ``nonzero`` and a ``.cpu()`` of the ended episodes every step: host syncs on a GPU),
    rsl-rl's NaN check and the per-iteration log. An iteration's time is the wall time between two of the logger's
    calls, with the device synchronised there; collection and learning are rsl-rl's own split (not synchronised:
    on a GPU some of the update may be counted in the next collection). Checkpoints are not written (train.py
    writes one every ``save_interval`` iterations).
    """
    env_cfg, train_cfg = task_registry.get_cfgs(task)
    env_cfg.env.num_envs = num_envs
    env_cfg.sim.backend = backend
    env, _ = task_registry.make_env(task, env_cfg=env_cfg, args=argparse.Namespace(device=device))
    dev = torch.device(device)
    steps = int(train_cfg.runner.num_steps_per_env)
    cfg = train_cfg_to_dict(train_cfg)
    cfg["save_interval"] = 10**9  # no checkpoint inside the timed iterations
    stamps, split = [], []
    with tempfile.TemporaryDirectory(prefix="train_throughput_") as log_dir:
        runner = make_runner(env, cfg, log_dir=log_dir, device=device)
        log = runner.logger.log

        def timed_log(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202 - rsl-rl's Logger.log, timed
            out = log(*args, **kwargs)
            sync(dev)
            stamps.append(time.perf_counter())
            split.append((kwargs.get("collect_time", 0.0), kwargs.get("learn_time", 0.0)))
            return out

        runner.logger.log = timed_log
        sync(dev)
        stamps.append(time.perf_counter())
        with contextlib.redirect_stdout(io.StringIO()):  # rsl-rl prints a block per iteration
            runner.learn(num_learning_iterations=warmup + iterations)
    periods = [b - a for a, b in zip(stamps, stamps[1:], strict=False)][warmup:]
    c = sum(x[0] for x in split[warmup:]) / len(periods)
    lr = sum(x[1] for x in split[warmup:]) / len(periods)
    it_s = sum(periods) / len(periods)
    sps = num_envs * steps / it_s
    close = getattr(env.sim, "close", None)
    if close is not None:
        close()
    return {"collect_s": c, "learn_s": lr, "iter_s": it_s, "env_steps_per_s": sps,
            "collect_steps_per_s": num_envs * steps / c if c > 0 else float("nan"),
            "paper_schedule_h": PAPER_SAMPLES / sps / 3600}


def machine_line(device: str) -> str:
    dev = torch.device(device)
    if dev.type == "cuda":
        where = f"GPU {torch.cuda.get_device_name(dev)}"
    else:
        where = f"CPU {platform.processor() or platform.machine()}"
        try:
            with open("/proc/cpuinfo") as f:
                where = "CPU " + next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
        except (OSError, StopIteration):
            pass
    versions = [f"torch {torch.__version__}"]
    try:
        import mujoco_warp
        import warp

        versions += [f"mujoco-warp {mujoco_warp.__version__}", f"warp-lang {warp.__version__}"]
    except ImportError:
        versions.append("mujoco-warp not installed")
    return f"{where}; {', '.join(versions)}"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    default_device = "cuda" if torch.cuda.is_available() else "cpu"
    p.add_argument("--device", default=default_device, help=f"cuda[:N] or cpu (default here: {default_device})")
    p.add_argument("--backend", default="warp", choices=["warp", "mujoco"])
    p.add_argument("--worlds", type=int, nargs="+", default=[4096, 16384])
    p.add_argument("--terrain", nargs="+", default=["rough", "flat"], choices=list(TASKS))
    p.add_argument("--iterations", type=int, default=5, help="timed PPO iterations per cell")
    p.add_argument("--warmup", type=int, default=2, help="untimed iterations first (compile, graph capture)")
    p.add_argument("--json", type=Path, default=None, help="also write the results here")
    p.add_argument("--budget_s", type=float, default=540.0,
                   help="start no further cell once this much wall time is spent (default 540: the whole benchmark "
                        "fits in 10 minutes of a GPU, cells in order of --worlds then --terrain)")
    args = p.parse_args()
    if args.iterations < 1 or args.warmup < 0:
        p.error("--iterations must be >= 1 and --warmup >= 0")
    dev = torch.device(args.device)
    if dev.type == "cuda" and not torch.cuda.is_available():
        p.error(f"--device {args.device}: this torch build sees no CUDA device (torch {torch.__version__})")
    if args.backend == "mujoco" and dev.type != "cpu":
        print("note: the mujoco backend simulates on the CPU and copies the state to the device every step")
    print(f"machine: {machine_line(args.device)}; backend {args.backend}")
    print("| terrain | worlds | collect s/it | learn s/it | env steps/s (end to end) | collection only | "
          "paper's 1.47e9 steps |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    rows, skipped, t0 = [], [], time.perf_counter()
    for n in args.worlds:
        for terrain in args.terrain:
            spent = time.perf_counter() - t0
            # the next cell costs about what the last one did (the first also compiles): stop before the budget
            last = rows[-1]["cell_s"] if rows else 0.0
            if rows and spent + last > args.budget_s:
                skipped.append(f"{terrain}@{n}")
                continue
            c0 = time.perf_counter()
            r = measure(TASKS[terrain], args.backend, n, args.device, args.iterations, args.warmup)
            rows.append({"terrain": terrain, "worlds": n, **r, "cell_s": time.perf_counter() - c0})
            print(f"| {terrain} | {n} | {r['collect_s']:.3f} | {r['learn_s']:.3f} | {r['env_steps_per_s']:,.0f} | "
                  f"{r['collect_steps_per_s']:,.0f} | {r['paper_schedule_h']:.1f} h |", flush=True)
    total = time.perf_counter() - t0
    print(f"wall {total:.0f} s" + (f"; skipped (over --budget_s {args.budget_s:.0f} s): {', '.join(skipped)}"
                                   if skipped else ""))
    if args.json is not None:
        args.json.write_text(json.dumps({"machine": machine_line(args.device), "backend": args.backend,
                                         "rows": rows, "skipped": skipped, "wall_s": total}, indent=2))


if __name__ == "__main__":
    main()
