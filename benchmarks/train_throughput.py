"""End-to-end training throughput: env steps per second of real PPO iterations, GPU (MuJoCo Warp) or CPU.

One iteration is what ``train.py`` runs: ``num_steps_per_env`` policy steps of every world (policy inference,
``JumpEnv.step`` with its rewards, terminations and resets, rollout storage), returns, then rsl-rl's PPO update.
Env steps/s = worlds x steps per iteration / iteration wall time, after warm-up iterations (the first one also
compiles warp kernels and captures the CUDA graphs). The device is synchronised at every iteration boundary.

    python benchmarks/train_throughput.py            # on a GPU: warp, 4096 and 16384 worlds, flat and rough
    python benchmarks/train_throughput.py --device cpu --worlds 32 --iterations 2            # warp's CPU device
    python benchmarks/train_throughput.py --device cpu --backend mujoco --worlds 1024         # the CPU rollout

The paper's schedule is 4096 worlds x 24 steps x 15 000 iterations = 1.47e9 env steps; the last column is the
time that schedule would take at the measured rate.
"""

from __future__ import annotations

import argparse
import json
import platform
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
    """Seconds per iteration (collection, learning) and env steps/s of ``iterations`` timed PPO iterations."""
    env_cfg, train_cfg = task_registry.get_cfgs(task)
    env_cfg.env.num_envs = num_envs
    env_cfg.sim.backend = backend
    env, _ = task_registry.make_env(task, env_cfg=env_cfg, args=argparse.Namespace(device=device))
    runner = make_runner(env, train_cfg_to_dict(train_cfg), log_dir=None, device=device)
    dev = torch.device(device)
    steps = int(train_cfg.runner.num_steps_per_env)
    obs = env.get_observations().to(dev)
    runner.alg.train_mode()
    collect, learn = [], []
    for it in range(warmup + iterations):
        sync(dev)
        t0 = time.perf_counter()
        with torch.inference_mode():
            for _ in range(steps):
                actions = runner.alg.act(obs)
                obs, rew, dones, extras = env.step(actions.to(env.device))
                obs, rew, dones = obs.to(dev), rew.to(dev), dones.to(dev)
                runner.alg.process_env_step(obs, rew, dones, extras)
            runner.alg.compute_returns(obs)
        sync(dev)
        t1 = time.perf_counter()
        runner.alg.update()
        sync(dev)
        t2 = time.perf_counter()
        if it >= warmup:
            collect.append(t1 - t0)
            learn.append(t2 - t1)
    c, lr = sum(collect) / len(collect), sum(learn) / len(learn)
    sps = num_envs * steps / (c + lr)
    close = getattr(env.sim, "close", None)
    if close is not None:
        close()
    return {"collect_s": c, "learn_s": lr, "iter_s": c + lr, "env_steps_per_s": sps,
            "collect_steps_per_s": num_envs * steps / c, "paper_schedule_h": PAPER_SAMPLES / sps / 3600}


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
    p.add_argument("--terrain", nargs="+", default=["flat", "rough"], choices=list(TASKS))
    p.add_argument("--iterations", type=int, default=5, help="timed PPO iterations per cell")
    p.add_argument("--warmup", type=int, default=2, help="untimed iterations first (compile, graph capture)")
    p.add_argument("--json", type=Path, default=None, help="also write the results here")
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
    rows = []
    for terrain in args.terrain:
        for n in args.worlds:
            r = measure(TASKS[terrain], args.backend, n, args.device, args.iterations, args.warmup)
            rows.append({"terrain": terrain, "worlds": n, **r})
            print(f"| {terrain} | {n} | {r['collect_s']:.3f} | {r['learn_s']:.3f} | {r['env_steps_per_s']:,.0f} | "
                  f"{r['collect_steps_per_s']:,.0f} | {r['paper_schedule_h']:.1f} h |", flush=True)
    if args.json is not None:
        args.json.write_text(json.dumps({"machine": machine_line(args.device), "backend": args.backend,
                                         "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
