"""Evaluation start-up (issue 24 item 5): ``python -c "import torch"`` against a one-trial evaluation, wall seconds.

Each round runs every arm once, in turn, each a fresh interpreter: ``import torch`` alone, then ``evaluate.py`` on
the shipped baseline (one flat trial, one thread, no figures) from this checkout and from every ``--compare``
checkout (e.g. a ``git worktree`` of the commit before a change), so a machine whose load drifts hits every arm
alike. Printed: the median wall seconds (and CPU seconds, user + system, which a loaded machine distorts less) of
each arm, and each evaluation's excess over ``import torch`` (the goal: at most 1.5 s), also as the median of the
per-round differences (each evaluation against the ``import torch`` of its own round)::

    python benchmarks/eval_startup.py                               # 5 rounds, this checkout
    git worktree add --detach /tmp/before <commit> && python benchmarks/eval_startup.py --compare /tmp/before
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def evaluation_cmd(checkout: Path, out: Path) -> list[str]:
    """The one-trial flat evaluation of the shipped baseline, as docs/benchmarks.md times it."""
    policy = checkout / "resources" / "policies" / "a1_jump_flat"
    return [sys.executable, str(checkout / "evaluate.py"), "--task", "a1_jump_flat", "--load_run", str(policy),
            "--suite", "flat", "--trials", "1", "--nthread", "1", "--no_figures", "--out", str(out), "--overwrite"]


def timed(cmd: list[str], cwd: Path, env: dict[str, str]) -> tuple[float, float]:
    """(wall seconds, CPU seconds of the child) of one run of ``cmd``; a failure raises with its output."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({proc.returncode}):\n{(proc.stdout + proc.stderr)[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=5, help="alternations of the arms (median over them)")
    p.add_argument("--compare", nargs="*", default=[], type=Path,
                   help="other checkouts whose evaluate.py runs as an arm of its own (e.g. a worktree of main)")
    args = p.parse_args()
    checkouts = {"this checkout": ROOT, **{str(c): c.resolve() for c in args.compare}}
    results: dict[str, list[tuple[float, float]]] = {"import torch": [], **{f"evaluate.py ({k})": [] for k in checkouts}}
    with tempfile.TemporaryDirectory() as tmp:
        env = dict(os.environ, LEGGED_JUMP_LOGS=str(Path(tmp) / "logs"), OMP_NUM_THREADS="1")
        for r in range(args.rounds):
            results["import torch"].append(timed([sys.executable, "-c", "import torch"], ROOT, env))
            for name, checkout in checkouts.items():
                # PYTHONPATH: the checkout's own library, not the editable install's, wherever the script runs
                arm_env = dict(env, PYTHONPATH=str(checkout))
                results[f"evaluate.py ({name})"].append(
                    timed(evaluation_cmd(checkout, Path(tmp) / "out"), checkout, arm_env))
            print(f"round {r + 1}/{args.rounds}: " + ", ".join(f"{k} {v[-1][0]:.2f} s" for k, v in results.items()),
                  flush=True)
    torch_wall = statistics.median(w for w, _ in results["import torch"])
    torch_cpu = statistics.median(c for _, c in results["import torch"])
    print(f"\n{args.rounds} rounds, arms alternated; median over the rounds (min-max of the wall time)\n")
    print("| arm | wall [s] | wall range [s] | beyond `import torch`, wall [s] | per-round beyond, wall [s] | CPU [s] "
          "| beyond, CPU [s] |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for name, runs in results.items():
        walls, cpus = [w for w, _ in runs], [c for _, c in runs]
        wall, cpu = statistics.median(walls), statistics.median(cpus)
        beyond = beyond_paired = beyond_cpu = ""
        if name != "import torch":
            beyond, beyond_cpu = f"{wall - torch_wall:.2f}", f"{cpu - torch_cpu:.2f}"
            paired = [w - t for w, (t, _) in zip(walls, results["import torch"], strict=True)]
            beyond_paired = f"{statistics.median(paired):.2f}"
        print(f"| {name} | {wall:.2f} | {min(walls):.2f}-{max(walls):.2f} | {beyond} | {beyond_paired} | {cpu:.2f} "
              f"| {beyond_cpu} |")


if __name__ == "__main__":
    main()
