"""Command line: plan one jump, or regenerate the shipped default plans.

    python -m legged_jump.planning --distance 0.8 [--lateral Y] [--height Z] [--yaw PSI] [--landing narrow|wide]
                                   [--out FILE] [--plot] [--no-cache] [--cold] [--knots N]
    python -m legged_jump.planning --regenerate-defaults

Exit status: 0 on success; 2 on bad input (a number that is not finite, an --out that cannot be written, a
configuration the planner refuses) or when the jump is infeasible; 130 on Ctrl-C and 143 on SIGTERM, which stop the
NLP's build or IPOPT (after its current iteration) with one line, "interrupted (Ctrl-C) while planning; nothing
written". Nothing is written unless the plan succeeds, and no file is ever half-written (each is written to a
temporary file in the same folder and renamed into place).
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import signal
import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from .cache import DEFAULT_PLANS, default_cache_dir, find_plan, iter_regenerate_defaults, nearest_plan
from .checks import check_ground
from .config import LANDINGS, InfeasibleJumpError, JumpTarget, PlannerCfg, ReferenceFileError, plan_hash
from .interrupt import STOP_SIGNALS, checkpoint, stop_on_signals
from .planner import JumpPlanner
from .reference import JumpReference
from .robot import default_robot

#: The figures ``plots.plot_reference`` writes next to ``--out`` (``<stem>_<name>.png``).
PLOT_NAMES = ("com", "grf", "joints", "torques", "terrain")


def _finite_float(text: str) -> float:
    """argparse type: a float that is neither NaN nor infinite (argparse's ``float`` accepts 'nan' and 'inf')."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def _knot_count(text: str) -> int:
    """argparse type: the NLP's knot count per phase (PlannerCfg needs at least 3 stance knots)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 3:
        raise argparse.ArgumentTypeError(f"at least 3 knots, got {value}")
    return value


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m legged_jump.planning",
        description=__doc__.split("\n\n")[0],
        epilog=__doc__.split("\n\n")[2],
    )
    ap.add_argument("--distance", type=_finite_float, default=0.8, help="forward displacement of the trunk [m]")
    ap.add_argument("--lateral", type=_finite_float, default=0.0, help="leftward displacement [m]")
    ap.add_argument("--height", type=_finite_float, default=0.0, help="landing ground height (platform) [m]")
    ap.add_argument(
        "--yaw", type=_finite_float, default=0.0, help="turn in flight [rad]; refused until yaw jumps are planned"
    )
    ap.add_argument("--landing", choices=LANDINGS, default="default", help="landing feet polygon")
    ap.add_argument("--mu", type=_finite_float, default=None, help="friction coefficient (default: PlannerCfg.mu)")
    ap.add_argument(
        "--min_flight", type=_finite_float, default=None, help="shortest flight [s] (default: PlannerCfg's)"
    )
    ap.add_argument(
        "--foot_clearance",
        type=_finite_float,
        default=None,
        help="lowest peak of every foot's bottom in flight [m above the landing ground] (default: 0 = plain swing)",
    )
    ap.add_argument(
        "--knots",
        type=_knot_count,
        default=None,
        help="stance and flight knots of the NLP (default: PlannerCfg's 100; fewer: a coarse plan in about a second)",
    )
    ap.add_argument("--out", type=Path, help="output .npz (default: the plan cache)")
    ap.add_argument("--plot", action="store_true", help="also write PNG figures next to --out")
    ap.add_argument("--no-cache", action="store_true", help="solve even if a plan with the same hash exists")
    ap.add_argument(
        "--cold", action="store_true", help="solve from the analytic guess, not from the nearest shipped/cached plan"
    )
    ap.add_argument(
        "--regenerate-defaults", action="store_true", help=f"rewrite the shipped plans {list(DEFAULT_PLANS)}"
    )
    return ap


def _summary(ref: JumpReference, solved_now: bool = True) -> str:
    """What the plan is, and whether this run solved it (with its start) or reused one solved earlier."""
    s, so = ref.meta["summary"], ref.meta["solver"]
    v = np.round(s["takeoff_vel"], 3).tolist()
    how = (
        f"solved now from the {so.get('initial_guess', 'analytic')} guess: "
        if solved_now
        else "reused, not solved (when it was solved: "
    )
    end = "" if solved_now else ")"
    return (
        f"{how}status {so['status']}  iterations {so['iterations']}  solve {so['solve_time']:.2f} s{end}\n"
        f"  stance {s['t_stance']:.3f} s  flight {s['t_flight']:.3f} s  take-off velocity {v} m/s\n"
        f"  peak |tau| {s['peak_torque']:.1f} N m  peak |qdot| {s['peak_joint_speed']:.1f} rad/s  "
        f"peak f_z {s['peak_grf_z']:.0f} N  landing error {1e3 * s['landing_error']:.2f} mm  "
        f"apex CoM z {s['apex_com_z']:.3f} m"
    )


def plot_paths(out: Path) -> list[Path]:
    """Where ``--plot`` puts the figures for ``--out out``."""
    stem = out.with_suffix("")
    return [stem.with_name(f"{stem.name}_{name}.png") for name in PLOT_NAMES]


def unwritable(path: Path) -> str | None:
    """Why ``path`` cannot be written as an output file (None if it can), checked before any solve.

    It tries what the atomic save will do -- create a temporary file in the folder -- in the nearest folder that
    exists (missing folders are created only once there is something to write); os.access would say yes to root on
    a read-only mount or in /proc.
    """
    if path.is_dir():
        return "a directory, not a file"
    if path.exists() and not path.is_file():
        return "exists and is not a regular file"
    folder = path.parent
    while not folder.exists():
        if folder == folder.parent:
            break
        folder = folder.parent
    if not folder.is_dir():
        return f"{folder} is not a directory"
    try:
        fd, probe = tempfile.mkstemp(prefix=".write_test.", dir=folder)
    except OSError as exc:
        return f"cannot create files in {folder} ({exc.strerror or exc})"
    os.close(fd)
    os.unlink(probe)
    return None


class _Run:
    """One CLI invocation; ``written`` lists the files already in place (for the message after Ctrl-C)."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.written: list[Path] = []

    def regenerate(self) -> int:
        for path in iter_regenerate_defaults():
            self.written.append(path)
            print(f"{path.name}: {_summary(JumpReference.load(path))}")
        return 0

    def plan(self) -> int:
        args = self.args
        try:
            target = JumpTarget(
                distance=args.distance, lateral=args.lateral, height=args.height, yaw=args.yaw, landing=args.landing
            )
        except ValueError as exc:
            return _fail(str(exc))
        cfg = PlannerCfg()
        if args.mu is not None:
            cfg = replace(cfg, mu=args.mu)
        if args.min_flight is not None:
            cfg = replace(cfg, t_flight_bounds=(args.min_flight, cfg.t_flight_bounds[1]))
        if args.foot_clearance is not None:
            cfg = replace(cfg, flight_foot_clearance=args.foot_clearance)
        if args.knots is not None:
            cfg = replace(cfg, n_stance=args.knots, n_flight=args.knots)
        robot = default_robot()
        digest = plan_hash(target, cfg, robot.fingerprint())
        out = args.out if args.out is not None else default_cache_dir() / f"jump_{target.name()}_{digest}.npz"
        for path in [out, *(plot_paths(out) if args.plot else [])]:
            problem = unwritable(path)
            if problem is not None:
                return _fail(f"--out {path}: {problem}")
        if args.plot:
            try:
                import matplotlib  # noqa: F401 - only checked for, before the solve
            except ImportError:
                return _fail("--plot needs matplotlib (pip install matplotlib)")

        try:
            ref = None if args.no_cache else self._cached(digest, robot, target)
            solved_now = ref is None
            if ref is None:  # main's signal guard covers the build and the solve: a stop raises PlanningInterrupted
                print(f"planning {target.name()} (Ctrl-C stops it) ...", flush=True)
                planner = JumpPlanner(cfg, robot)
                planner.precheck(target)  # refusals first, then the NLP's build (the warm-start lookup needs it)
                planner.nlp  # noqa: B018 - built here, so that the line below marks IPOPT's start
                near = None if args.cold else nearest_plan(target, planner)
                start = f"from {near[1].name}" if near is not None else "from the analytic guess"
                print(f"  solving {start}", flush=True)
                ref = planner.solve(target, warm=near[0] if near is not None else None)
        except InfeasibleJumpError as exc:
            print(f"infeasible: {exc}", file=sys.stderr)
            return 2
        checkpoint("planning")  # a stop during the cache lookup or after the solve: nothing written
        try:
            self._write(ref, out)
        except Exception as exc:  # noqa: BLE001 - a one-line error, never a traceback; _write left whole files only
            return _fail(f"cannot write {out}: {type(exc).__name__}: {exc}")
        print(_summary(ref, solved_now))
        for path in self.written:
            print(f"wrote {path}")
        return 0

    def _cached(self, digest: str, robot, target: JumpTarget) -> JumpReference | None:
        path = find_plan(digest)
        if path is None:
            return None
        try:
            ref = JumpReference.load(path, expect_hash=digest)
        except ReferenceFileError as exc:
            print(f"ignoring unusable cached plan: {exc}", file=sys.stderr)
            return None
        check_ground(ref, robot, target)  # a plan cached before the ground check existed
        print(f"reusing {path} (same plan hash {digest})")
        return ref

    def _write(self, ref: JumpReference, out: Path) -> None:
        """The figures are rendered into a temporary folder first, then the .npz is saved atomically and the figures
        are renamed into place: an error or Ctrl-C leaves either nothing or whole files."""
        if not self.args.plot:
            self.written.append(ref.save(out))
            return
        from .plots import plot_reference

        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.plots.", dir=out.parent))
        try:
            rendered = plot_reference(ref, tmp / out.with_suffix("").name)
            self.written.append(ref.save(out))
            for src in rendered:
                dst = out.parent / src.name
                os.replace(src, dst)
                self.written.append(dst)
        finally:
            shutil.rmtree(tmp, ignore_errors=True)


def _fail(message: str) -> int:
    print(f"error: {message}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None, hold_signals: bool = False) -> int:
    """The CLI; returns the exit status. SIGINT and SIGTERM are flag-only over the whole run (``interrupt.py``):
    whenever one comes, the run ends with one line naming it and what is already written, status 128 + signal.

    ``hold_signals``: leave the flag-only handlers installed on return (``python -m``: the process exits next)."""
    written: list[Path] = []
    try:
        with stop_on_signals("planning", restore=not hold_signals):
            args = _parser().parse_args(argv)
            run = _Run(args)
            written = run.written
            return run.regenerate() if args.regenerate_defaults else run.plan()
    except KeyboardInterrupt as exc:  # PlanningInterrupted; Python's own where SIGINT had a handler of the caller's
        signum = getattr(exc, "signum", signal.SIGINT)
        done = f"already written: {', '.join(map(str, written))}" if written else "nothing written"
        print(f"interrupted ({STOP_SIGNALS.get(signum, 'Ctrl-C')}) while planning; {done}", file=sys.stderr)
        return 128 + signum


if __name__ == "__main__":
    raise SystemExit(main(hold_signals=True))
