"""Per-trial and per-cell result records (the JSON that ``results.json`` holds) and scoring them again.

A trial record is everything the report, the comparison and a later :func:`rescore` need without the trace: the
verdict and its failure checks, the perturbation, per-leg energy of take-off and landing recovery, and the landing
accuracy against the plan. A cell record adds the cell's score, counts and means over its trials.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from legged_jump.eval.energy import energy_between
from legged_jump.eval.scenarios import FEET, Cell, Trial, planned_touchdown_feet
from legged_jump.eval.scoring import Thresholds, TrialResult, TrialTrace, cell_score, classify
from legged_jump.utils.io import jsonable

__all__ = ["SCORING", "cell_record", "landing_accuracy", "rescore", "trial_phases", "trial_record"]


def trial_phases(tr: TrialTrace, res: TrialResult, reference, th: Thresholds) -> dict:
    """Stance / flight / landing-recovery times of a trial; the planned ones when the robot never flew."""
    measured = res.takeoff_time is not None and res.touchdown_time is not None
    takeoff = res.takeoff_time if measured else tr.trigger_time + float(reference.t_takeoff)
    touchdown = res.touchdown_time if measured else tr.trigger_time + float(reference.t_touchdown)
    # the first contact happened during the step that ends at touchdown_time: recovery starts one step earlier
    start = touchdown - tr.dt if measured else touchdown
    end = min(start + th.settle_time, float(tr.t[-1]))
    return {"trigger": tr.trigger_time, "takeoff": takeoff, "touchdown": start, "recovery_end": end,
            "measured": measured}


def trial_record(trial: Trial, tr: TrialTrace, res: TrialResult, ph: dict, reference, energy_mode: str) -> dict:
    """The JSON record of one trial: the verdict, its perturbation, energy (``energy_mode``: see
    :func:`~legged_jump.eval.energy.energy_between`) and landing accuracy."""
    ts = tr.substep_time()
    e_take = energy_between(tr.substep_torque, tr.substep_joint_vel, tr.physics_dt, ph["trigger"], ph["takeoff"],
                            ts, energy_mode)
    e_land = energy_between(tr.substep_torque, tr.substep_joint_vel, tr.physics_dt, ph["touchdown"],
                            ph["recovery_end"], ts, energy_mode)
    rec = res.to_dict()
    rec.update({
        "trial": trial.trial_index,
        "friction": trial.friction,
        "plank_friction": trial.plank_friction,
        "board_friction": trial.board_friction,
        "trigger_time": tr.trigger_time,
        "plank_offsets": np.asarray(trial.plank_offsets).round(5).tolist(),
        "energy_takeoff": dict(zip(FEET, e_take.round(4).tolist(), strict=True)),
        "energy_landing": dict(zip(FEET, e_land.round(4).tolist(), strict=True)),
        **landing_accuracy(tr, res, reference),
    })
    return jsonable(rec)


def landing_accuracy(tr: TrialTrace, res: TrialResult, reference) -> dict:
    """Landing position error and per-foot placement errors against the plan (xy, metres).

    ``landing_error``: final trunk xy vs the plan's final trunk xy. ``foot_error_touchdown``: each foot's xy at its
    first contact after the measured touch-down vs its planned touch-down spot. ``foot_error_final``: the same at
    the end of the trial. NaN where undefined (no touch-down, or a foot that never touched down).
    """
    origin = np.asarray(tr.origin, dtype=float)
    planned_base = origin[:2] + np.asarray(reference.base_pos[-1][:2], dtype=float)
    planned_feet = origin[:2] + planned_touchdown_feet(reference)[:, :2]
    final_base = tr.base_pos[-1, :2]
    out = {
        "jump_distance": float(tr.base_pos[-1, 0] - origin[0]),
        "lateral": float(tr.base_pos[-1, 1] - origin[1]),
        "landing_error": float(np.linalg.norm(final_base - planned_base)),
    }
    td_err = np.full(4, np.nan)
    if res.touchdown_time is not None:
        k0 = int(np.searchsorted(tr.t, res.touchdown_time - 1e-9))
        for f in range(4):
            hits = np.flatnonzero(np.asarray(tr.foot_contact[k0:, f], bool))
            if hits.size:
                td_err[f] = np.linalg.norm(tr.foot_pos[k0 + hits[0], f, :2] - planned_feet[f])
    fin_err = np.linalg.norm(tr.foot_pos[-1, :, :2] - planned_feet, axis=-1)
    out["foot_error_touchdown"] = dict(zip(FEET, td_err.round(5).tolist(), strict=True))
    out["foot_error_final"] = dict(zip(FEET, fin_err.round(5).tolist(), strict=True))
    return out


def cell_record(cell: Cell, trials: list[dict]) -> dict:
    """Per cell: the success rate and counts, and means of energy and accuracy over its trials."""
    results = [_as_result(t) for t in trials]
    rec = {
        "key": cell.key, "suite": cell.suite, "scenario": cell.scenario.name,
        "groups": [list(g) for g in cell.scenario.groups], "feet": list(cell.scenario.feet), "height": cell.height,
        "friction_range": list(cell.friction_range) if cell.friction_range else None, "band": cell.band,
        "band_stiffness": cell.band_stiffness,
        "start_height": cell.start_height, **cell_score(results),
        "mean": _means(trials),
        "trials": trials,
    }
    return jsonable(rec)


def _as_result(t: dict) -> TrialResult:
    names = TrialResult.__dataclass_fields__
    return TrialResult(**{k: t[k] for k in names})


def _means(trials: list[dict]) -> dict:
    """Means over trials (NaN-aware) of the scalar and per-foot numbers."""
    def mean(values: list[float]) -> float | None:
        arr = np.array([np.nan if v is None else v for v in values], dtype=float)
        return None if np.all(np.isnan(arr)) else float(np.nanmean(arr))

    out: dict[str, Any] = {}
    for k in ("landing_error", "jump_distance", "lateral", "peak_torque", "max_abs_roll", "max_abs_pitch"):
        out[k] = mean([t[k] for t in trials])
    stab = [t["stabilised_time"] - t["touchdown_time"] for t in trials
            if t["stabilised_time"] is not None and t["touchdown_time"] is not None]
    out["time_to_stabilise"] = mean(stab) if stab else None
    for k in ("energy_takeoff", "energy_landing", "foot_error_touchdown", "foot_error_final"):
        out[k] = {f: mean([t[k][f] for t in trials]) for f in FEET}
    land = out["energy_landing"]
    total = sum(v for v in land.values() if v is not None)
    out["energy_landing_share"] = {f: (None if v is None or total <= 0 else v / total) for f, v in land.items()}
    return out


SCORING = "S/WS/M/F"  # meta["scoring"]: results without it were scored S/WS/F (a miss counted as WS)


def rescore(res: dict) -> dict:
    """Score a results dict again, in place, under this version's rules, from its stored per-trial records.

    Every trial record keeps its failure checks (``reasons``) and, per named foot, ``feet_touched_plank`` and
    ``feet_on_plank_final``, so the outcome can be derived again without simulating: results written before the
    *missed* outcome existed (where a stable landing off the plank was WS, 0.8) become comparable with new ones.
    The scores come from the results' own thresholds (``score_missed`` from today's default where they lack it).
    """
    th_fields = Thresholds.__dataclass_fields__
    th = Thresholds(**{k: v for k, v in res["meta"].get("thresholds", {}).items() if k in th_fields})
    scores = {"S": th.score_success, "WS": th.score_weak_success, "M": th.score_missed, "F": th.score_fail}
    for cell in res["cells"]:
        for t in cell["trials"]:
            t["outcome"], t["reason"] = classify(t["reasons"], t["feet_on_plank_final"], t["feet_touched_plank"])
            t["score"] = float(scores[t["outcome"]])
            touched = t["feet_touched_plank"]
            t["missed_plank"] = (not all(touched.values())) if touched else None
        cell.update(cell_score([_as_result(t) for t in cell["trials"]]))
    meta = res["meta"]
    if meta.get("scoring") != SCORING:
        meta["rescored_from"] = meta.get("scoring", "S/WS/F")
    meta["scoring"] = SCORING
    meta["thresholds"] = th.to_dict()
    return res
