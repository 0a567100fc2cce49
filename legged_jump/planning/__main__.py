"""Command line: plan one jump, or regenerate the shipped default plans.

    python -m legged_jump.planning --distance 0.8 [--lateral Y] [--height Z] [--landing narrow|wide] --out FILE [--plot]
    python -m legged_jump.planning --regenerate-defaults

Exit status: 0 on success, 2 when the jump is infeasible (nothing is written).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from .cache import DEFAULT_PLANS, default_cache_dir, find_plan, regenerate_defaults
from .config import LANDINGS, InfeasibleJumpError, JumpTarget, PlannerCfg, plan_hash
from .planner import JumpPlanner
from .reference import JumpReference
from .robot import default_robot


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m legged_jump.planning", description=__doc__.split("\n\n")[0])
    ap.add_argument("--distance", type=float, default=0.8, help="forward displacement of the trunk [m]")
    ap.add_argument("--lateral", type=float, default=0.0, help="leftward displacement [m]")
    ap.add_argument("--height", type=float, default=0.0, help="landing ground height (platform) [m]")
    ap.add_argument("--landing", choices=LANDINGS, default="default", help="landing feet polygon")
    ap.add_argument("--mu", type=float, default=None, help="friction coefficient (default: PlannerCfg.mu)")
    ap.add_argument("--min_flight", type=float, default=None, help="shortest flight [s] (default: PlannerCfg's)")
    ap.add_argument("--out", type=Path, help="output .npz (default: the plan cache)")
    ap.add_argument("--plot", action="store_true", help="also write PNG figures next to --out")
    ap.add_argument("--no-cache", action="store_true", help="solve even if a plan with the same hash exists")
    ap.add_argument(
        "--regenerate-defaults", action="store_true", help=f"rewrite the shipped plans {list(DEFAULT_PLANS)}"
    )
    return ap


def _summary(ref: JumpReference) -> str:
    s, so = ref.meta["summary"], ref.meta["solver"]
    v = np.round(s["takeoff_vel"], 3).tolist()
    return (
        f"status {so['status']}  iterations {so['iterations']}  solve {so['solve_time']:.2f} s\n"
        f"  stance {s['t_stance']:.3f} s  flight {s['t_flight']:.3f} s  take-off velocity {v} m/s\n"
        f"  peak |tau| {s['peak_torque']:.1f} N m  peak |qdot| {s['peak_joint_speed']:.1f} rad/s  "
        f"peak f_z {s['peak_grf_z']:.0f} N  landing error {1e3 * s['landing_error']:.2f} mm  "
        f"apex CoM z {s['apex_com_z']:.3f} m"
    )


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.regenerate_defaults:
        for path in regenerate_defaults():
            ref = JumpReference.load(path)
            print(f"{path.name}: {_summary(ref)}")
        return 0
    target = JumpTarget(distance=args.distance, lateral=args.lateral, height=args.height, landing=args.landing)
    cfg = PlannerCfg()
    if args.mu is not None:
        cfg = replace(cfg, mu=args.mu)
    if args.min_flight is not None:
        cfg = replace(cfg, t_flight_bounds=(args.min_flight, cfg.t_flight_bounds[1]))
    digest = plan_hash(target, cfg, default_robot().fingerprint())
    cached = None if args.no_cache else find_plan(digest)
    try:
        if cached is not None:
            ref = JumpReference.load(cached, expect_hash=digest)
            print(f"reusing {cached} (same plan hash {digest})")
        else:
            ref = JumpPlanner(cfg).solve(target)
    except InfeasibleJumpError as exc:
        print(f"infeasible: {exc}", file=sys.stderr)
        return 2
    out = args.out or default_cache_dir() / f"jump_{target.name()}_{digest}.npz"
    ref.save(out)
    print(_summary(ref))
    print(f"wrote {out}")
    if args.plot:
        from .plots import plot_reference

        for fig_path in plot_reference(ref, out.with_suffix("")):
            print(f"wrote {fig_path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
