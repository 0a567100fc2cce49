"""``python -m legged_jump.deploy EXPORT_DIR``: run an export folder's policy in the deploy loop (plain MjData).

    python -m legged_jump.deploy logs/play/a1_jump_flat/exported                 # one jump at 1 kHz, its numbers
    python -m legged_jump.deploy logs/play/a1_jump_flat/exported --trials 20     # evaluate.py's flat-suite trials,
                                                                                 # scored by its scorer (S/WS/M/F)

The second form runs each of the trials ``evaluate.py --suite flat`` draws (same seed: same ground friction and
trigger time) through the deploy loop instead of ``JumpEnv`` and scores them with the evaluation's own scorer, so the
two S counts and foot errors can be set side by side.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from legged_jump.conventions import LEGS
from legged_jump.deploy.mujoco_loop import DeployTrace, MujocoRobot, load_controller, run_jump
from legged_jump.utils.helpers import DefaultsHelpFormatter


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m legged_jump.deploy", description=__doc__.split("\n\n")[0],
                                formatter_class=DefaultsHelpFormatter)
    p.add_argument("export_dir", help="folder with deploy.json, policy.onnx / policy.pt and reference.npz "
                                      "(play.py writes <run>/exported/, or logs/play/<name>/exported/ for a shipped one)")
    p.add_argument("--policy", default="policy.onnx", choices=("policy.onnx", "policy.pt"),
                   help="which exported file runs the policy (ONNX Runtime or TorchScript)")
    p.add_argument("--dt", type=float, default=0.001, help="motor loop / physics period (s); 0.005 = as trained")
    p.add_argument("--friction", type=float, default=0.85, help="ground friction of the single jump")
    p.add_argument("--trigger", type=float, default=None,
                   help="seconds after the start the jump is triggered (default: the earliest trained trigger)")
    p.add_argument("--seconds", type=float, default=3.0, help="length of the single jump's run")
    p.add_argument("--trials", type=int, default=0,
                   help="instead: this many trials of evaluate.py's flat suite, scored by its scorer")
    p.add_argument("--seed", type=int, default=0, help="the trials' seed (evaluate.py's --seed)")
    p.add_argument("--json", default="", help="also write the numbers to this JSON file")
    return p


def touchdown_foot_errors(trace: DeployTrace, reference) -> np.ndarray:
    """Each foot's xy distance (4,) from its planned foothold where it first touches down after the flight (NaN for a
    foot that never does): the measurement of tests/test_shipped_policy.py."""
    planned = reference.at(reference.t_touchdown)["foot_pos"][:, :2] + trace.origin[:2]
    contact = trace["foot_contact"]
    after = trace["t"] > trace.trigger_time
    flown = np.flatnonzero(after & ~contact.any(axis=1))
    err = np.full(4, np.nan)
    if flown.size == 0:
        return err
    for f in range(4):
        hits = np.flatnonzero(contact[flown[0]:, f])
        if hits.size:
            err[f] = np.linalg.norm(trace["foot_pos"][flown[0] + hits[0], f, :2] - planned[f])
    return err


def _single(args: argparse.Namespace) -> dict:
    ctrl, cfg = load_controller(args.export_dir, args.dt, policy_file=args.policy)
    trig = cfg.trigger_window[0] if args.trigger is None else args.trigger
    ctrl.trigger_step = max(1, int(round(trig / cfg.policy_dt)))
    trace = run_jump(ctrl, MujocoRobot(cfg, args.dt, friction=args.friction), args.seconds)
    from legged_jump.planning import JumpReference

    ref = JumpReference.load(Path(args.export_dir) / cfg.files.get("reference", "reference.npz"))
    err = touchdown_foot_errors(trace, ref)
    return {"task": cfg.task, "dt": args.dt, "friction": args.friction, "trigger_time": trace.trigger_time,
            "jump_distance": float(trace["base_pos"][-1, 0]), "trunk_height_end": float(trace["base_pos"][-1, 2]),
            "trunk_contact": bool(trace["trunk_contact"].any()),
            "foot_error_touchdown": dict(zip(LEGS, [None if np.isnan(e) else float(e) for e in err], strict=True)),
            "foot_error_touchdown_mean": None if np.isnan(err).all() else float(np.nanmean(err))}


def score_flat_trials(export_dir: str | Path, num_trials: int, dt: float, seed: int = 0,
                      policy_file: str = "policy.onnx") -> dict:
    """evaluate.py's flat-suite trials (its draws for ``seed``) through the deploy loop, scored by its scorer."""
    from legged_jump.eval.records import landing_accuracy
    from legged_jump.eval.runner import episode_steps
    from legged_jump.eval.scoring import Thresholds, TrialTrace, score_trial
    from legged_jump.eval.suite import EvalCfg, build_cells, sample_all_trials

    ctrl, cfg = load_controller(export_dir, dt, policy_file=policy_file)
    from legged_jump.planning import JumpReference

    reference = JumpReference.load(Path(export_dir) / cfg.files.get("reference", "reference.npz"))
    ecfg = EvalCfg(num_trials=num_trials, seed=seed, sim_dt=dt)
    cells = build_cells("flat", cfg=ecfg)
    trials = sample_all_trials(cells, reference, ecfg)
    th = Thresholds()
    steps = episode_steps(reference, cfg.policy_dt, max(t.trigger_time for t in trials), th)
    counts = {"S": 0, "WS": 0, "M": 0, "F": 0}
    foot_err, rows = [], []
    for trial in trials:
        ctrl.trigger_step = max(1, int(round(trial.trigger_time / cfg.policy_dt)))
        robot = MujocoRobot(cfg, dt, friction=trial.friction)
        tr = run_jump(ctrl, robot, steps * cfg.policy_dt, origin=(0.0, 0.0, trial.origin_z))
        a = tr.arrays
        trace = TrialTrace(dt=tr.dt, physics_dt=tr.physics_dt, trigger_time=tr.trigger_time, t=a["t"],
                           base_pos=a["base_pos"], base_quat=a["base_quat"], base_lin_vel=a["base_lin_vel"],
                           base_ang_vel=a["base_ang_vel"], foot_pos=a["foot_pos"], foot_contact=a["foot_contact"],
                           trunk_contact=a["trunk_contact"], substep_torque=a["substep_torque"],
                           substep_joint_vel=a["substep_joint_vel"], joint_pos=a["joint_pos"],
                           joint_target=a["joint_target"], ref_joint_pos=a["ref_joint_pos"], finite=a["finite"],
                           leg_contact=a["leg_contact"], origin=tr.origin)
        res = score_trial(trace, (), (), th, float(min(cfg.torque_limit)))
        acc = landing_accuracy(trace, res, reference)
        counts[res.outcome] += 1
        foot_err += [v for v in acc["foot_error_touchdown"].values() if v is not None and np.isfinite(v)]
        rows.append({"friction": trial.friction, "trigger_time": trial.trigger_time, "outcome": res.outcome,
                     "reason": res.reason, "jump_distance": acc["jump_distance"],
                     "foot_error_touchdown": acc["foot_error_touchdown"]})
    errs = np.asarray(foot_err)
    return {"task": cfg.task, "dt": dt, "num_trials": len(trials), "seed": seed, "counts": counts,
            "foot_error_touchdown_mean": float(errs.mean()) if errs.size else None,
            "feet_within_8cm": float((errs <= 0.08).sum() / (4 * len(trials))),
            "jump_distance_mean": float(np.mean([r["jump_distance"] for r in rows])), "trials": rows}


def main(argv: Sequence[str] | None = None) -> dict:
    args = build_parser().parse_args(argv)
    if args.json:
        from legged_jump.utils.io import check_writable

        check_writable(args.json)
    if args.trials < 0:
        raise ValueError(f"--trials must be 0 (one jump) or more, got {args.trials}")
    if args.trials:
        out = score_flat_trials(args.export_dir, args.trials, args.dt, args.seed, args.policy)
        shown = {k: v for k, v in out.items() if k != "trials"}
    else:
        out = _single(args)
        shown = out
    print(json.dumps(shown, indent=1))
    if args.json:
        from legged_jump.utils.io import atomic_write, jsonable

        with atomic_write(args.json) as f:
            json.dump(jsonable(out), f, indent=1, allow_nan=False)
    return out


if __name__ == "__main__":
    from legged_jump.utils.helpers import run_cli

    run_cli(main, sys.argv[1:])
