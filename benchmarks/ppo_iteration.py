"""PPO iteration time on this machine, split into rollout collection and learning, at several env counts.

    python benchmarks/ppo_iteration.py                     # 1024 and 4096 envs, flat and rough
    python benchmarks/ppo_iteration.py --envs 256 1024 --iterations 2
    python benchmarks/ppo_iteration.py --envs 512 --tasks a1_jump_flat --symmetry   # + mirrored samples, same run
    python benchmarks/ppo_iteration.py --envs 512 --tasks a1_jump_rough --variants none,loss,loss+mb2,loss+compile

Runs rsl-rl's real OnPolicyRunner on the real JumpEnv (no logging); the numbers are the runner's own
collection / learning timers, averaged over the iterations after a warm-up one.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import torch

import envs  # noqa: F401
from legged_jump.rl.runner import make_runner, train_cfg_to_dict
from legged_jump.utils.task_registry import task_registry

#: What a variant changes: "none" no symmetry, "loss" rsl-rl's mirror loss (the rough tasks' default), "augment"
#: mirrored samples; "+compile" sets train.runner.compile (the MLPs through torch.compile), "+mbK" K mini-batches per epoch.
VARIANT_HELP = "comma-separated: none | loss | augment, each optionally +compile and/or +mbK (e.g. loss+mb2)"


def parse_variant(spec: str) -> dict:
    """``loss+compile+mb2`` -> {"symmetry": "loss", "compile": True, "mini_batches": 2}."""
    head, *mods = spec.strip().split("+")
    if head not in ("none", "loss", "augment"):
        raise SystemExit(f"unknown variant '{spec}': {VARIANT_HELP}")
    out = {"symmetry": head, "compile": False, "mini_batches": None}
    for mod in mods:
        if mod == "compile":
            out["compile"] = True
        elif mod.startswith("mb") and mod[2:].isdigit() and int(mod[2:]) > 0:
            out["mini_batches"] = int(mod[2:])
        else:
            raise SystemExit(f"unknown variant modifier '+{mod}' in '{spec}': {VARIANT_HELP}")
    return out


def measure(task: str, num_envs: int, iterations: int, symmetry: str = "none", compile: bool = False,
            mini_batches: int | None = None) -> dict[str, float]:
    """One runner of ``task`` at ``num_envs``; ``symmetry`` none / loss / augment (train.algorithm.symmetry_cfg),
    ``compile`` the MLPs through torch.compile, ``mini_batches`` instead of Table II's 4."""
    env_cfg, train_cfg = task_registry.get_cfgs(task)
    env_cfg.env.num_envs = num_envs
    train_cfg.algorithm.symmetry_cfg.use_data_augmentation = symmetry == "augment"
    train_cfg.algorithm.symmetry_cfg.use_mirror_loss = symmetry == "loss"
    if symmetry == "loss" and not train_cfg.algorithm.symmetry_cfg.mirror_loss_coeff:
        train_cfg.algorithm.symmetry_cfg.mirror_loss_coeff = 5.0
    if mini_batches:
        train_cfg.algorithm.num_mini_batches = mini_batches
    train_cfg.runner.compile = compile  # what train.py does with --set train.runner.compile=true
    env, _ = task_registry.make_env(task, env_cfg=env_cfg)
    runner = make_runner(env, train_cfg_to_dict(train_cfg), log_dir=None)
    steps = train_cfg.runner.num_steps_per_env
    collect, learn = [], []
    obs = env.get_observations()
    runner.alg.train_mode()
    for it in range(iterations + 1):
        t0 = time.perf_counter()
        with torch.inference_mode():
            for _ in range(steps):
                actions = runner.alg.act(obs)
                obs, rew, dones, extras = env.step(actions)
                runner.alg.process_env_step(obs, rew, dones, extras)
            runner.alg.compute_returns(obs)
        t1 = time.perf_counter()
        runner.alg.update()
        t2 = time.perf_counter()
        if it > 0:  # the first iteration warms up allocators, threads and torch.compile's kernels
            collect.append(t1 - t0)
            learn.append(t2 - t1)
    c, lr = sum(collect) / len(collect), sum(learn) / len(learn)
    return {"collect_s": c, "learn_s": lr, "iter_s": c + lr, "env_steps_per_s": num_envs * steps / (c + lr)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--envs", type=int, nargs="+", default=[1024, 4096])
    p.add_argument("--tasks", nargs="+", default=["a1_jump_flat", "a1_jump_rough"])
    p.add_argument("--iterations", type=int, default=2)
    p.add_argument("--variants", default="none", help=VARIANT_HELP + "; ratios against the first")
    p.add_argument("--symmetry", action="store_true", help="same as --variants none,augment")
    args = p.parse_args()
    variants = ["none", "augment"] if args.symmetry else [v for v in args.variants.split(",") if v]
    parsed = [parse_variant(v) for v in variants]
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, torch {torch.__version__}, "
          f"{torch.get_num_threads()} torch threads")
    print(f"{'task':<16}{'envs':>6}{'variant':>16}{'collect s':>11}{'learn s':>9}{'iter s':>8}{'env steps/s':>13}"
          f"{'learn share':>12}{'learn ratio':>12}{'iter ratio':>11}")
    for task in args.tasks:
        for n in args.envs:
            base = None
            for name, v in zip(variants, parsed, strict=True):
                r = measure(task, n, args.iterations, **v)
                base = base or r
                print(f"{task:<16}{n:>6}{name:>16}{r['collect_s']:>11.2f}{r['learn_s']:>9.2f}"
                      f"{r['iter_s']:>8.2f}{r['env_steps_per_s']:>13.0f}{r['learn_s'] / r['iter_s']:>12.0%}"
                      f"{r['learn_s'] / base['learn_s']:>12.2f}{r['iter_s'] / base['iter_s']:>11.2f}")


if __name__ == "__main__":
    main()
