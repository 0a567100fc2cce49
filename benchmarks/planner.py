"""Planner speed: cold, warm and CLI times side by side, then the median solve time of 5 runs and IPOPT iterations
for the default jump and a few others.

    python benchmarks/planner.py [--repeats 5] [--targets default,diagonal,platform,forward_1.0] [--baseline]
    python benchmarks/planner.py --repeats 0      # only the cold / warm / CLI rows

Cold / warm / CLI (issue 23's goals on a quiet machine: <= 1 s cold, <= 0.3 s warm within 0.1 m, <= 2 s CLI):
``cold`` is a fresh process that imports the planner, builds the NLP (the compiled per-knot libraries already on
disk) and solves the default 0.8 m jump from the analytic guess; ``warm`` re-solves targets 5-10 cm from the shipped
0.8 m plan in this process from that plan's stored solution and multipliers (the NLP already built); ``CLI`` is
``python -m legged_jump.planning`` end to end for a new target 5 cm from the shipped plan (``--no-cache``: it warm
starts from the shipped plan) and the same with ``--cold``.

The NLP is built once (its build time is reported separately); every run solves from the analytic initial guess, so
the runs are independent (no warm start from the previous solution). "guess" says which guess the plan came from:
``balanced`` when the run from the plain guess failed and the retry (``SpeedCfg``) solved it; its times and
iterations are those of both attempts. Wall and process-CPU times are both reported: on
a shared machine the wall clock includes time spent waiting for a core.

``--baseline`` also solves every target, in the same process and alternating run by run, as the planner did before
issue 11 part 4 (``BASELINE_CFG``): the same NLP, so the ratio of the two is the change's, whatever the machine's
load.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time

from legged_jump import REFERENCES_DIR
from legged_jump.planning import JumpPlanner, JumpReference, JumpTarget, PlannerCfg
from legged_jump.planning.config import IpoptCfg, SpeedCfg

TARGETS = {
    "default": JumpTarget(distance=0.8),
    "diagonal": JumpTarget(distance=0.5, lateral=0.3),
    "platform": JumpTarget(distance=0.6, height=0.1),
    "lateral": JumpTarget(distance=0.0, lateral=0.3),
    "forward_0.4": JumpTarget(distance=0.4),
    "forward_1.0": JumpTarget(distance=1.0),
    "narrow": JumpTarget(distance=0.8, landing="narrow"),
    "wide": JumpTarget(distance=0.8, landing="wide"),
}


#: The planner before issue 11 part 4: no inertia-free curvature test, the KKT residual checked every iteration,
#: OpenBLAS with one thread per core, the legs' momentum differentiated through the whole SX graph (the NLP itself
#: is the same).
BASELINE_CFG = PlannerCfg(
    ipopt=IpoptCfg(neg_curv_test_tol=0.0, fast_step_computation=False),
    speed=SpeedCfg(blas_threads=os.cpu_count(), structured_momentum_derivatives=False, compile_momentum=False),
)


def _row(name: str, target: JumpTarget, refs: list) -> dict:
    s = [r.meta["solver"] for r in refs]
    return {
        "name": name,
        "target": f"d={target.distance} y={target.lateral} z={target.height} {target.landing}",
        "wall": statistics.median(x["solve_time"] for x in s),
        "cpu": statistics.median(x["cpu_time"] for x in s),
        "iters": statistics.median(x["iterations"] for x in s),
        "status": "/".join(sorted({x["status"] for x in s})),
        "guess": "/".join(sorted({x.get("initial_guess", "analytic").split(" ")[0] for x in s})),
        "t_stance": refs[-1].meta["summary"]["t_stance"],
        "t_flight": refs[-1].meta["summary"]["t_flight"],
    }


def bench(names: list[str], repeats: int, baseline: bool = False) -> list[dict]:
    configs = {"": PlannerCfg()}
    if baseline:
        configs["baseline"] = BASELINE_CFG
    planners, builds = {}, {}
    for key, cfg in configs.items():
        t0, c0 = time.perf_counter(), time.process_time()
        planners[key] = JumpPlanner(cfg)
        planners[key].nlp  # noqa: B018 - builds the NLP (once per configuration)
        builds[key] = (time.perf_counter() - t0, time.process_time() - c0)
    rows = []
    for name in names:
        target = TARGETS[name]
        refs: dict[str, list] = {key: [] for key in planners}
        for _ in range(repeats):
            for key, planner in planners.items():  # alternating: both see the same load
                refs[key].append(planner.solve(target))
        for key in planners:
            rows.append(_row(f"{name} ({key})" if key else name, target, refs[key]))
    nlp = planners[""].nlp
    return [{"build": builds, "n_w": nlp.n_w, "n_g": nlp.n_g}, *rows]


_COLD = """
import time
w0, c0 = time.perf_counter(), time.process_time()
from legged_jump.planning import JumpPlanner, JumpTarget, PlannerCfg
w1 = time.perf_counter()
p = JumpPlanner(PlannerCfg()); p.nlp
w2 = time.perf_counter()
ref = p.solve(JumpTarget(distance=0.8))
s = ref.meta["solver"]
print(w1 - w0, w2 - w1, s["solve_time"], time.perf_counter() - w0, time.process_time() - c0, s["iterations"])
"""

#: Targets 5-10 cm from the shipped 0.8 m plan (its warm start).
WARM_TARGETS = {
    "0.85": JumpTarget(distance=0.85),
    "0.9": JumpTarget(distance=0.9),
    "0.8 y0.05": JumpTarget(distance=0.8, lateral=0.05),
    "0.8 z0.05": JumpTarget(distance=0.8, height=0.05),
    "0.75": JumpTarget(distance=0.75),
}


def bench_speed() -> list[dict]:
    """The cold / warm / CLI rows (see the module docstring)."""
    rows = []
    out = subprocess.run([sys.executable, "-c", _COLD], capture_output=True, text=True, check=True).stdout.split()
    imp, build, solve, total, cpu, iters = (float(x) for x in out[-6:])
    rows.append({"what": "cold: new process, default 0.8 m jump", "wall": total, "cpu": cpu, "iters": int(iters),
                 "note": f"import {imp:.2f} s + NLP build {build:.2f} s + IPOPT {solve:.2f} s"})
    planner = JumpPlanner(PlannerCfg())
    planner.nlp  # noqa: B018 - built once, as in any process that plans more than one jump
    shipped = JumpReference.load(REFERENCES_DIR / "jump_forward_0.8.npz")
    planner.solve(JumpTarget(distance=0.85), warm=shipped)  # the warm IPOPT instance is made on first use
    for name, target in WARM_TARGETS.items():
        c0 = time.process_time()
        ref = planner.solve(target, warm=shipped)
        cpu = time.process_time() - c0
        s = ref.meta["solver"]
        cold = planner.solve(target)
        rows.append({"what": f"warm: {name} from the shipped 0.8 m plan", "wall": s["total_time"],
                     "cpu": cpu, "iters": s["iterations"],
                     "note": f"IPOPT {s['solve_time']:.2f} s; cold {cold.meta['solver']['iterations']} it "
                             f"{cold.meta['solver']['solve_time']:.2f} s; plans {_max_dq(ref, cold):.1e} rad apart"})
    with tempfile.TemporaryDirectory() as tmp:
        for extra in ([], ["--cold"]):
            t0 = time.perf_counter()
            res = subprocess.run(
                [sys.executable, "-m", "legged_jump.planning", "--distance", "0.85", "--no-cache", "--out",
                 os.path.join(tmp, "j.npz"), *extra], capture_output=True, text=True, check=True)
            wall = time.perf_counter() - t0
            line = next((ln for ln in res.stdout.splitlines() if "solved now" in ln), "")
            rows.append({"what": f"CLI: --distance 0.85 --no-cache {' '.join(extra)}".strip(), "wall": wall,
                         "cpu": float("nan"), "iters": int(line.split("iterations ")[1].split()[0]) if line else -1,
                         "note": line.split(":")[0]})
    return rows


def _max_dq(a: JumpReference, b: JumpReference) -> float:
    n = min(a.num_samples, b.num_samples)
    return float(abs(a.joint_pos[:n] - b.joint_pos[:n]).max())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--targets", default="default,diagonal,platform,forward_1.0")
    ap.add_argument("--baseline", action="store_true", help="also solve as before issue 11 part 4 (BASELINE_CFG)")
    args = ap.parse_args()
    names = args.targets.split(",")
    load = os.getloadavg()[0]
    speed = bench_speed()
    print(f"# cold / warm / CLI: {os.cpu_count()} cores, load average at start {load:.1f} "
          f"(end {os.getloadavg()[0]:.1f})")
    print("| run | wall [s] | CPU [s] | IPOPT iterations | note |")
    print("|---|---|---|---|---|")
    for r in speed:
        print(f"| {r['what']} | {r['wall']:.2f} | {r['cpu']:.2f} | {r['iters']} | {r['note']} |")
    if args.repeats <= 0:
        return
    load = os.getloadavg()[0]
    header, *rows = bench(names, args.repeats, args.baseline)
    builds = "; ".join(f"{k or 'this'}: {w:.1f} s wall / {c:.1f} s CPU" for k, (w, c) in header["build"].items())
    print(
        f"# planner benchmark: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"load average at start {load:.1f} (end {os.getloadavg()[0]:.1f}); NLP {header['n_w']} variables, "
        f"{header['n_g']} constraints, built once ({builds})"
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
