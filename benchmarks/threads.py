"""Two trainings side by side, as README's 2-core recipe runs them: torch's default threads against ``--threads``.

Each arm starts ``--runs`` copies of ``train.py`` at once (no run folder kept: ``--experiment_name`` points into a
temporary logs root) and reads rsl-rl's own "Iteration time" lines, skipping the first iteration (warm-up). The
arms alternate, so that a drift of the machine's speed hits both::

    python benchmarks/threads.py                          # 2 runs x 6 iterations at 512 envs, two rounds
    python benchmarks/threads.py --runs 2 --threads 1 --iterations 8

Printed: seconds per iteration (median over the runs' iterations) per arm, and their ratio.
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
_ITER = re.compile(r"Iteration time:\s+([0-9.]+)s")


def run_arm(runs: int, threads: int | None, iterations: int, num_envs: int, task: str) -> list[float]:
    """Start ``runs`` trainings together; their iteration times after the first, pooled."""
    env = dict(os.environ)
    env.pop("OMP_NUM_THREADS", None)  # the default arm is what a user gets without setting anything
    with tempfile.TemporaryDirectory() as logs:
        env["LEGGED_JUMP_LOGS"] = logs
        cmd = [sys.executable, "train.py", f"--task={task}", f"--num_envs={num_envs}",
               f"--max_iterations={iterations}", "--run_name=bench_threads"]
        if threads:
            cmd.append(f"--threads={threads}")
        procs = [subprocess.Popen(cmd + [f"--seed={i + 1}"], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                                  stderr=subprocess.STDOUT, text=True) for i in range(runs)]
        times: list[float] = []
        for p in procs:
            out, _ = p.communicate()
            if p.returncode != 0:
                raise RuntimeError(f"train.py failed ({p.returncode}):\n{out[-2000:]}")
            times += [float(t) for t in _ITER.findall(out)[1:]]
    return times


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=2, help="trainings side by side")
    p.add_argument("--threads", type=int, default=1, help="--threads of the second arm")
    p.add_argument("--iterations", type=int, default=6)
    p.add_argument("--num_envs", type=int, default=512)
    p.add_argument("--task", default="a1_jump_flat")
    p.add_argument("--rounds", type=int, default=2, help="alternations of the two arms")
    args = p.parse_args()
    arms: dict[str, list[float]] = {"default threads": [], f"--threads {args.threads}": []}
    for _ in range(args.rounds):
        arms["default threads"] += run_arm(args.runs, None, args.iterations, args.num_envs, args.task)
        arms[f"--threads {args.threads}"] += run_arm(args.runs, args.threads, args.iterations, args.num_envs, args.task)
    base = statistics.median(arms["default threads"])
    print(f"{args.runs} x train.py --task={args.task} --num_envs={args.num_envs} side by side, "
          f"{os.cpu_count()} cores; median of {len(arms['default threads'])} iterations per arm")
    print("| arm | s / iteration | samples / s per run | vs default |")
    print("|---|---|---|---|")
    for name, times in arms.items():
        med = statistics.median(times)
        print(f"| {name} | {med:.2f} | {args.num_envs * 24 / med:,.0f} | {base / med:.2f}x |")


if __name__ == "__main__":
    main()
