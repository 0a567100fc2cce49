"""What a checkpoint's policy earns on its own training env, from a standing start: the first episode of every world.

    python -m envs.base.returns --task a1_jump_rough --load_run RUN --checkpoint 50 [--std 0.25] [--set FIELD=VALUE]

Why (session 14, docs/training.md): the landing grid (``evaluate.py``) scores the deterministic policy on the test's
terrain, and the training log's mean reward mixes the standing starts with the starts on the plan
(``init_state.reference_init_prob`` / ``landing_init_prob``) and with iterations of other policies. Neither says
whether PPO's last updates made the jump it practises better or worse. This does, in half a minute: the run's own
task config (terrain, planks, frictions, noise, terminations), every world started standing, the deterministic
action plus Gaussian noise of PPO's std, one episode each; the undiscounted and discounted (PPO's gamma) return, the
forward distance at the end and how the episodes ended.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np
import torch

import envs  # noqa: F401  (registers the tasks)
from legged_jump.rl.playback import policy_from_checkpoint
from legged_jump.utils.helpers import RunArgs
from legged_jump.utils.run_folder import open_run
from legged_jump.utils.task_registry import task_registry

#: How an episode ended, in the order the env checks them (the first that holds is the one counted).
END_KINDS = ("trunk_contact", "tracking_lost", "fall", "early_takeoff", "time_out")


@dataclass
class Returns:
    """The first episode of every world: means over the worlds, and the share of each way to end."""

    num_worlds: int
    ret: float  # undiscounted sum of the step rewards
    discounted: float  # with PPO's gamma, from the first step
    distance: float  # trunk's forward travel from the spawn when the episode ended (m)
    ends: dict[str, float]

    def line(self) -> str:
        ends = ", ".join(f"{k} {v:.2f}" for k, v in self.ends.items() if v > 0)
        return (f"{self.num_worlds} worlds: return {self.ret:.2f}, discounted {self.discounted:.2f}, distance "
                f"{self.distance:.2f} m; ended by {ends}")


def first_episode_returns(env, policy, std: float, gamma: float, seed: int = 0) -> Returns:
    """Step every world of ``env`` (just built: all standing) until each has ended once."""
    n = env.num_envs
    gen = torch.Generator(device=env.device).manual_seed(seed)
    obs = env.get_observations()
    ret, disc = torch.zeros(n, device=env.device), torch.zeros(n, device=env.device)
    ended = torch.zeros(n, dtype=torch.bool, device=env.device)
    kind = np.full(n, "", dtype=object)
    dist = torch.zeros(n, device=env.device)
    discount = 1.0
    for _ in range(env.max_episode_length + 1):
        actions = policy(obs)
        if std > 0:
            actions = actions + std * torch.randn(actions.shape, generator=gen, device=env.device)
        travelled = env.state.base_pos[:, 0] - env.env_origins[:, 0]
        obs, rew, dones, _ = env.step(actions)
        live = ~ended
        ret += torch.where(live, rew, 0.0)
        disc += torch.where(live, discount * rew, 0.0)
        discount *= gamma
        new = dones.bool() & live
        flags = (env.collision_buf, env.tracking_lost_buf, env.fall_buf, env.early_takeoff_buf, env.time_out_buf)
        for name, flag in zip(END_KINDS, flags, strict=True):
            hit = (new & flag).cpu().numpy() & (kind == "")
            kind[hit] = name
        dist = torch.where(new, travelled, dist)  # before the reset moved the world back to a spawn
        ended |= dones.bool()
        if bool(ended.all()):
            break
    kind[kind == ""] = "other"
    ends = {k: float(np.mean(kind == k)) for k in (*END_KINDS, "other")}
    return Returns(n, float(ret.mean()), float(disc.mean()), float(dist.mean()), ends)


def main(argv: list[str] | None = None) -> Returns:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawTextHelpFormatter)
    p.add_argument("--task", required=True)
    p.add_argument("--load_run", required=True, help="run folder name or path")
    p.add_argument("--checkpoint", type=int, default=None, help="iteration (default: the latest)")
    p.add_argument("--std", type=float, default=None, help="action noise (default: the run's std cap end, else 0)")
    p.add_argument("--num_envs", type=int, default=256)
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                   help="task-config change on top of the run's (e.g. terrain.landing_planks.fraction=1)")
    a = p.parse_args(argv)
    torch.set_num_threads(1)
    run = open_run(a.task, a.load_run, a.checkpoint)
    starts = ("init_state.reference_init_prob=0.0", "init_state.landing_init_prob=0.0")
    args = RunArgs(task=a.task, num_envs=a.num_envs, seed=a.seed, threads=1, overrides=(*starts, *a.overrides))
    env, _ = task_registry.make_env(a.task, args, env_cfg=run.env_cfg, reference=run.reference)
    policy, _ = policy_from_checkpoint(env, run.train_cfg, run.checkpoint)
    std = a.std
    if std is None:
        cap = run.train_cfg.runner.std_cap
        std = float(cap.end) if float(cap.end) > 0 else 0.0
    out = first_episode_returns(env, policy, std, float(run.train_cfg.algorithm.gamma), seed=a.seed)
    print(f"{run.run_dir.name} it. {run.checkpoint.stem.split('_')[-1]}, std {std:g}: {out.line()}")
    return out


if __name__ == "__main__":
    main()
