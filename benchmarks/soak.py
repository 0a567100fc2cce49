"""Soak: a million env steps of random actions on rough terrain; the env must neither crash nor miss a blow-up.

    python benchmarks/soak.py                          # 10^6 env steps, a1_jump_rough, 4096 worlds
    python benchmarks/soak.py --steps 200000 --envs 1024 --scale 3

Random actions far outside what a policy does (``--scale`` times the action clip, Gaussian) slam the legs into the
obstacles, the trunk into the ground and the joints into their limits. Every episode end is classified by its cause;
worlds that MuJoCo auto-reset (its "huge value in QACC" warning) or that went NaN are counted as diverged, and each
must have been reset by the env (no diverged world may survive to the next step). Prints one table.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time

import torch

import envs  # noqa: F401  (registers the tasks)
from legged_jump.utils.task_registry import task_registry


def soak(task: str, num_envs: int, total_steps: int, scale: float, seed: int) -> dict[str, float]:
    cfg, _ = task_registry.get_cfgs(task)
    cfg.env.num_envs = num_envs
    env, _ = task_registry.make_env(task, env_cfg=cfg)
    gen = torch.Generator().manual_seed(seed)
    clip = cfg.control.clip_actions
    iterations = math.ceil(total_steps / num_envs)
    counts = {"episodes": 0, "time_outs": 0, "diverged": 0, "diverged_survived": 0, "non_finite_obs": 0}
    t0 = time.perf_counter()
    for _ in range(iterations):
        actions = torch.randn(num_envs, env.num_actions, generator=gen) * scale * clip
        obs, rew, dones, extras = env.step(actions)
        done = dones.bool()
        counts["episodes"] += int(done.sum())
        counts["time_outs"] += int((done & extras["time_outs"].bool()).sum())
        counts["diverged"] += int(env.nan_buf.sum())
        counts["diverged_survived"] += int((env.nan_buf & ~done).sum())
        counts["non_finite_obs"] += int((~torch.isfinite(obs["policy"])).any(dim=-1).sum())
        if not torch.isfinite(rew).all():
            raise RuntimeError("non-finite reward")
    wall = time.perf_counter() - t0
    counts.update(env_steps=iterations * num_envs, wall_s=wall, env_steps_per_s=iterations * num_envs / wall,
                  backend_diverged=env.sim.diverged_count)
    return counts


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="a1_jump_rough")
    p.add_argument("--envs", type=int, default=4096)
    p.add_argument("--steps", type=int, default=1_000_000)
    p.add_argument("--scale", type=float, default=1.0, help="action std as a multiple of control.clip_actions")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    r = soak(a.task, a.envs, a.steps, a.scale, a.seed)
    print(f"# soak: {a.task}, {a.envs} worlds, random actions N(0, ({a.scale} x clip)^2); "
          f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}")
    print("| env steps | wall (s) | env steps/s | episodes | time-outs | diverged (env) | diverged (backend) "
          "| diverged left unreset | non-finite obs |")
    print("|---|---|---|---|---|---|---|---|---|")
    print(f"| {r['env_steps']} | {r['wall_s']:.0f} | {r['env_steps_per_s']:.0f} | {r['episodes']} | {r['time_outs']} "
          f"| {r['diverged']} | {r['backend_diverged']} | {r['diverged_survived']} | {r['non_finite_obs']} |")
    if r["diverged_survived"] or r["non_finite_obs"]:
        raise SystemExit("FAILED: a diverged world was not reset or an observation was not finite")


if __name__ == "__main__":
    main()
