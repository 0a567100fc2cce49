"""Landings per CPU-minute: what the landing-focused sampling options buy, measured on the rough task.

The rough task's policy must learn landings; a sample spent standing before the trigger or after a settled landing
teaches it little. This benchmark rolls the shipped proposed policy (its deterministic actions plus PPO-like
Gaussian noise, as in training) on the task's training terrain under two or more sampling settings, each for the
same number of policy steps, and counts

* landings: episodes that reached the planned touch-down (whatever came after),
* samples / s and landings / CPU-minute (``time.process_time`` of this process: physics, observations, policy),
* the share of samples within 0.5 s after a planned touch-down (the landing phase the terrain changes).

    python benchmarks/landings.py                      # 256 worlds x 400 policy steps per arm, 1 thread
    python benchmarks/landings.py --worlds 512 --steps 600

Each arm is one env built from the task config with ``--set`` style overrides; arms run in turn in one process.
"""

from __future__ import annotations

import argparse
import time

import torch

import envs  # noqa: F401  (registers the tasks)
from legged_jump import ROOT_DIR
from legged_jump.rl.playback import load_run, policy_from_checkpoint
from legged_jump.utils.config import update_from_dict
from legged_jump.utils.helpers import configure_threads, parse_overrides
from legged_jump.utils.task_registry import task_registry

ARMS: dict[str, list[str]] = {
    "task default (RSI 0.5, 3 s episodes)": [],
    "landing starts 0.3 + end 0.5 s after a settled landing": [
        "init_state.landing_init_prob=0.3", "termination.end_after_landing=0.5"],
    "end 0.5 s after a settled landing only": ["termination.end_after_landing=0.5"],
}


def run_arm(task: str, overrides: list[str], worlds: int, steps: int, noise: float, seed: int) -> dict[str, float]:
    """Roll ``steps`` policy steps of ``worlds`` worlds; count landings and time the process."""
    run = load_run(task, str(ROOT_DIR / "resources" / "policies" / task))
    cfg = run.env_cfg
    cfg.env.num_envs = worlds
    cfg.sim.nthread = 1
    update_from_dict(cfg, parse_overrides(overrides))
    env, _ = task_registry.make_env(task, env_cfg=cfg, reference=run.reference)
    policy, _ = policy_from_checkpoint(env, run.train_cfg, run.checkpoint)
    gen = torch.Generator().manual_seed(seed)
    landing_window = int(round(0.5 / env.step_dt))
    landings = 0
    reached = torch.zeros(worlds, dtype=torch.bool)
    landing_samples = 0
    obs = env.get_observations()
    t0, w0 = time.process_time(), time.perf_counter()
    with torch.inference_mode():
        for _ in range(steps):
            act = policy(obs)
            act = act + noise * torch.randn(act.shape, generator=gen)
            triggered = env.episode_length_buf >= env.trigger_step
            since_td = env.ref_step - env.touchdown_step
            landing_samples += int((triggered & (since_td >= 0) & (since_td < landing_window)).sum())
            obs, _, dones, _ = env.step(act)
            reached |= (env.ref_step >= env.touchdown_step) & (env.episode_length_buf > env.trigger_step)
            landings += int((dones & reached).sum())
            reached &= ~dones
    cpu, wall = time.process_time() - t0, time.perf_counter() - w0
    samples = worlds * steps
    return {"samples/s": samples / cpu, "landings": landings, "landings/CPU-min": landings / cpu * 60,
            "landing-phase share": landing_samples / samples, "cpu_s": cpu, "wall_s": wall}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="a1_jump_rough", help="a task with a shipped policy (resources/policies/)")
    p.add_argument("--worlds", type=int, default=256)
    p.add_argument("--steps", type=int, default=400, help="policy steps per arm")
    p.add_argument("--noise", type=float, default=0.3, help="Gaussian action noise (PPO's exploration std)")
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    configure_threads(1)
    rows = {name: run_arm(args.task, ov, args.worlds, args.steps, args.noise, args.seed) for name, ov in ARMS.items()}
    base = next(iter(rows.values()))
    print(f"{args.task}: shipped policy + noise {args.noise}, {args.worlds} worlds x {args.steps} policy steps per arm, "
          f"1 thread, the task's training terrain")
    print("| sampling | samples / CPU-s | landings | landings / CPU-min | vs default | samples in the 0.5 s after "
          "touch-down |")
    print("|---|---|---|---|---|---|")
    for name, r in rows.items():
        print(f"| {name} | {r['samples/s']:,.0f} | {r['landings']} | {r['landings/CPU-min']:,.0f} | "
              f"{r['landings/CPU-min'] / base['landings/CPU-min']:.2f}x | {100 * r['landing-phase share']:.1f} % |")


if __name__ == "__main__":
    main()
