"""Train a jump policy with rsl-rl's PPO.

    python train.py --task=a1_jump_rough --num_envs=4096 --max_iterations=15000
    python train.py --task=a1_jump_rough --resume            # continue the latest run up to max_iterations
"""

from __future__ import annotations

import envs  # noqa: F401  (registers the tasks)
from legged_jump.utils.helpers import get_args, run_cli
from legged_jump.utils.task_registry import task_registry


def train(args) -> None:
    env, _ = task_registry.make_env(args.task, args)
    runner, train_cfg, log_dir = task_registry.make_runner(env, args.task, args)
    total = int(train_cfg.runner.max_iterations)
    remaining = total - runner.current_learning_iteration
    if remaining <= 0:
        print(f"Run already at iteration {runner.current_learning_iteration} >= max_iterations {total}; nothing to do.")
        return
    print(f"Training {args.task}: {env.num_envs} envs, iterations {runner.current_learning_iteration}..{total}, logs in {log_dir}")
    runner.learn(num_learning_iterations=remaining, init_at_random_ep_len=False)


if __name__ == "__main__":
    run_cli(train, get_args("Train a legged_jump task with rsl-rl PPO"))
