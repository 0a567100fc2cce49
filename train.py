"""Train a jump policy with rsl-rl's PPO.

    python train.py --task=a1_jump_rough --num_envs=4096 --max_iterations=15000
    python train.py --task=a1_jump_rough --resume            # the latest run's latest checkpoint, continued up to
                                                             # max_iterations in a new run folder

Ctrl-C (SIGINT) and SIGTERM (``timeout``, ``kill``, a cluster scheduler) save the last finished iteration and print
the command that resumes from it (exit code 130 / 143). A checkpoint that cannot be written (disk full, folder
gone) stops the run with one line naming the file and the last checkpoint saved (exit code 1).
"""

from __future__ import annotations

import shlex
import signal
import sys

import envs  # noqa: F401  (registers the tasks)
from legged_jump.rl import distributed
from legged_jump.rl.runner import CheckpointWriteError, NothingToTrain, TrainingInterrupted, make_task_runner
from legged_jump.utils.helpers import RunArgs, get_args, run_cli
from legged_jump.utils.task_registry import task_registry


def train(args) -> None:
    rank = distributed.configure(args)  # torchrun: this rank's GPU, seed + rank (legged_jump/rl/distributed.py)
    run_args = RunArgs.from_namespace(args)  # the flags resolved once; only this goes on into the library
    env, _ = task_registry.make_env(run_args.task, run_args)
    try:
        runner, train_cfg, log_dir = make_task_runner(env, run_args.task, run_args)
    except NothingToTrain as done:  # a resume that is already complete: no new folder, not a failure
        print(done)
        return
    total = int(train_cfg.runner.max_iterations)
    remaining = total - runner.current_learning_iteration
    if remaining <= 0:
        print(f"Run already at iteration {runner.current_learning_iteration} >= max_iterations {total}; nothing to do.")
        return
    per_rank = f" per rank x {rank.world_size} ranks" if rank.is_distributed else ""
    print(f"Training {args.task}: {env.num_envs} envs{per_rank}, iterations {runner.current_learning_iteration}..{total}, logs in {log_dir}")
    try:
        runner.learn(num_learning_iterations=remaining, init_at_random_ep_len=False)
    except TrainingInterrupted as stop:
        name = signal.Signals(stop.signum).name
        if stop.checkpoint is None:
            print(f"\nInterrupted ({name}) before the first iteration finished; nothing saved in {log_dir}.",
                  file=sys.stderr)
        else:
            print(f"\nInterrupted ({name}): saved iteration {stop.iteration} to {stop.checkpoint}\nResume with:\n  "
                  + resume_command(args, log_dir, total), file=sys.stderr)
        sys.exit(128 + stop.signum)
    except CheckpointWriteError as exc:
        last = (f"the last checkpoint saved is {exc.last_saved}; resume with: "
                + resume_command(args, log_dir, total)) if exc.last_saved else "no checkpoint of this run was saved"
        sys.exit(f"error: {exc}; {last}")


def resume_command(args, log_dir, total: int) -> str:
    """The train.py command line that continues ``log_dir`` up to ``total`` iterations with the same flags."""
    cmd = ["python", "train.py", f"--task={args.task}", "--resume", "--load_run", str(log_dir),
           f"--max_iterations={total}"]
    if args.num_envs:
        cmd.append(f"--num_envs={args.num_envs}")
    if args.seed is not None:
        cmd.append(f"--seed={args.seed}")
    if args.experiment_name:
        cmd.append(f"--experiment_name={args.experiment_name}")
    if getattr(args, "threads", None):
        cmd.append(f"--threads={args.threads}")
    for item in getattr(args, "overrides", None) or []:
        cmd += ["--set", item]
    return shlex.join(cmd)


if __name__ == "__main__":
    run_cli(train, get_args("Train a legged_jump task with rsl-rl PPO"))
