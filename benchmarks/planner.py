"""Planner speed: median solve time of 5 runs and IPOPT iterations for the default jump and a few others.

    python benchmarks/planner.py [--repeats 5] [--targets default,diagonal,platform,forward_1.0]

The NLP is built once (its build time is reported separately); every run solves from the analytic initial guess, so
the runs are independent (no warm start from the previous solution). "guess" says which guess the plan came from:
``balanced`` when the run from the plain guess failed and the retry (``SpeedCfg``) solved it; its times and
iterations are those of both attempts. Wall and process-CPU times are both reported: on
a shared machine the wall clock includes time spent waiting for a core.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

from legged_jump.planning import JumpPlanner, JumpTarget, PlannerCfg

TARGETS = {
    "default": JumpTarget(distance=0.8),
    "diagonal": JumpTarget(distance=0.5, lateral=0.3),
    "platform": JumpTarget(distance=0.6, height=0.1),
    "lateral": JumpTarget(distance=0.0, lateral=0.3),
    "forward_1.0": JumpTarget(distance=1.0),
    "narrow": JumpTarget(distance=0.8, landing="narrow"),
    "wide": JumpTarget(distance=0.8, landing="wide"),
}


def bench(names: list[str], repeats: int) -> list[dict]:
    t0 = time.perf_counter()
    planner = JumpPlanner(PlannerCfg())
    nlp = planner.nlp
    build = time.perf_counter() - t0
    rows = []
    for name in names:
        target = TARGETS[name]
        walls, cpus, iters, status, guesses = [], [], [], set(), set()
        for _ in range(repeats):
            ref = planner.solve(target)
            s = ref.meta["solver"]
            walls.append(s["solve_time"])
            cpus.append(s["cpu_time"])
            iters.append(s["iterations"])
            status.add(s["status"])
            guesses.add(s.get("initial_guess", "analytic").split(" ")[0])
        rows.append(
            {
                "name": name,
                "target": f"d={target.distance} y={target.lateral} z={target.height} {target.landing}",
                "wall": statistics.median(walls),
                "cpu": statistics.median(cpus),
                "iters": statistics.median(iters),
                "status": "/".join(sorted(status)),
                "guess": "/".join(sorted(guesses)),
                "t_stance": ref.meta["summary"]["t_stance"],
                "t_flight": ref.meta["summary"]["t_flight"],
            }
        )
    return [{"build": build, "n_w": nlp.n_w, "n_g": nlp.n_g}, *rows]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--targets", default="default,diagonal,platform,forward_1.0")
    args = ap.parse_args()
    names = args.targets.split(",")
    load = os.getloadavg()[0]
    header, *rows = bench(names, args.repeats)
    print(
        f"# planner benchmark: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"load average at start {load:.1f}; NLP {header['n_w']} variables, {header['n_g']} constraints, "
        f"built once in {header['build']:.2f} s"
    )
    print("| jump | target | median wall [s] | median CPU [s] | IPOPT iterations | status | guess | T_s / T_f [s] |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['name']} | {r['target']} | {r['wall']:.2f} | {r['cpu']:.2f} | {r['iters']:.0f} | {r['status']} | {r['guess']} | "
            f"{r['t_stance']:.3f} / {r['t_flight']:.3f} |"
        )


if __name__ == "__main__":
    main()
