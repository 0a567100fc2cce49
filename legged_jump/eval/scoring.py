"""Scoring of one landing trial as in the paper: success (1), weak success (0.8), fail (0), plus *missed* (0).

The paper's words (Sec. III-B-2): *success* is "a stable landing and a final stop of the corresponding feet on
the obstacles", *weak success* "the feet hopped off the obstacles and finally stabilized", *fail* "the robot
either knocked its body, exceeded joint torque limits, or failed to stabilize itself within 1 second after
touch-down". Those words need numbers before a simulator can apply them; every number is a field of
:class:`Thresholds`, the one place they live, and docs/evaluation.md explains each.

A fourth outcome, *missed* (``M``), is this project's: the robot landed and stabilised, but a foot the scenario
put a plank under never touched that plank. The paper's trials did not have it (its feet reached the planks), and
scoring it as WS would reward a jump that falls short of its obstacle: a policy that lands in front of every plank
would score 0.8 without ever testing the terrain. So a miss scores like a failure of the jump (0 by default) and
every table reports the miss rate next to the score.

The scorer reads a :class:`TrialTrace` (plain numpy arrays of one robot), so it can be tested on synthetic
trajectories as well as on physics, and it never touches the simulator.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from legged_jump.conventions import roll_pitch
from legged_jump.eval.scenarios import FEET
from legged_jump.sim.terrain import Box

__all__ = [
    "FAIL",
    "MISSED",
    "OUTCOMES",
    "SUCCESS",
    "WEAK_SUCCESS",
    "Thresholds",
    "TrialResult",
    "TrialTrace",
    "FAIL_KINDS",
    "cell_score",
    "classify",
    "fail_kind",
    "longest_run",
    "roll_pitch",
    "score_trial",
]

SUCCESS, WEAK_SUCCESS, MISSED, FAIL = "S", "WS", "M", "F"
OUTCOMES = (SUCCESS, WEAK_SUCCESS, MISSED, FAIL)  # the order of every count in tables and results.json


@dataclass(frozen=True)
class Thresholds:
    """Every threshold of the protocol. Times are in seconds, so they mean the same at any sim dt.

    Stability (:meth:`stable_mask`) at a policy step means all of: base linear speed below ``max_lin_vel``,
    base angular speed below ``max_ang_vel``, |roll| and |pitch| below ``max_roll``/``max_pitch``, at least
    ``min_feet_in_contact`` feet on something, no trunk contact, finite state. The robot *is stabilised* once
    that holds for ``stable_window`` seconds in a row. Roll and pitch are bounded generously because a robot
    standing still with its right feet on a 16 cm plank rolls atan(0.16 / 0.262) = 0.55 rad by geometry.
    """

    # scores of the paper's three categories, and of a miss (a stable landing off the plank: the jump did not
    # reach its target, so it counts as a failure of the jump; see the module docstring)
    score_success: float = 1.0
    score_weak_success: float = 0.8
    score_fail: float = 0.0
    score_missed: float = 0.0
    # fail: torque at the limit. |tau| >= limit - tolerance for longer than max_saturated_time (consecutive
    # physics steps: k = round(max_saturated_time / physics dt), 10 at dt 5 ms, 50 at dt 1 ms).
    torque_limit: float | None = None  # N m; None: the model's actuator forcerange (33.5 for the A1)
    torque_tolerance: float = 0.5  # N m
    max_saturated_time: float = 0.05  # s
    # fail: not stabilised within settle_time after the measured touch-down
    settle_time: float = 1.0  # s (the paper's 1 second)
    stable_window: float = 0.2  # s the stability conditions must hold in a row
    max_lin_vel: float = 0.2  # m/s, world-frame base speed
    max_ang_vel: float = 0.6  # rad/s, body-frame base angular speed
    max_roll: float = 0.7  # rad
    max_pitch: float = 0.7  # rad
    min_feet_in_contact: int = 3
    # events: take-off is the first step after the trigger from which no part of the robot touches anything for
    # min_flight_time; touch-down is the first contact (foot, leg or trunk) after that.
    min_flight_time: float = 0.04  # s
    # "feet on the plank": foot centre inside the plank footprint grown by plank_xy_margin and between
    # plank_z_tolerance below and plank_rest_height above the plank top
    plank_xy_margin: float = 0.02  # m (the foot sphere's radius: the sole can rest on the edge)
    plank_z_tolerance: float = 0.01  # m
    plank_rest_height: float = 0.05  # m
    # protocol timing: how long a trial runs after the planned touch-down (the suite sizes episodes with these)
    late_touchdown_margin: float = 0.3  # s a touch-down may come later than planned and still get its full window
    hold_time: float = 0.5  # s after the settle window the robot must still be stable (checked at the end)

    def saturation_steps(self, physics_dt: float) -> int:
        """The ``k`` of "torque at the limit for more than k consecutive physics steps"."""
        return max(1, int(round(self.max_saturated_time / physics_dt)))

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass
class TrialTrace:
    """What the scorer, the energy integrator and the plots need of one robot (numpy, world frame).

    Policy-step arrays have T rows: row k is the state after policy step k + 1, at time ``t[k]`` from the
    episode start. Substep arrays have T * decimation rows at the physics dt.
    """

    dt: float  # policy step (s)
    physics_dt: float
    trigger_time: float  # s from the episode start
    t: np.ndarray  # (T,)
    base_pos: np.ndarray  # (T, 3)
    base_quat: np.ndarray  # (T, 4) wxyz
    base_lin_vel: np.ndarray  # (T, 3) world
    base_ang_vel: np.ndarray  # (T, 3) body
    foot_pos: np.ndarray  # (T, 4, 3)
    foot_contact: np.ndarray  # (T, 4) bool
    trunk_contact: np.ndarray  # (T,) bool
    substep_torque: np.ndarray  # (T * decimation, 12)
    substep_joint_vel: np.ndarray  # (T * decimation, 12)
    joint_pos: np.ndarray | None = None  # (T, 12) measured
    joint_target: np.ndarray | None = None  # (T, 12) policy-desired angles (default + scale * action)
    ref_joint_pos: np.ndarray | None = None  # (T, 12) the reference at the robot's reference clock
    finite: np.ndarray | None = None  # (T,) bool; None: all finite
    band_force: np.ndarray | None = None  # (T,) N, the elastic band's pull (band suite only)
    leg_contact: np.ndarray | None = None  # (T, 8) bool, thighs then calves: a knee on a plank edge is contact
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))  # the reference frame in the world

    @property
    def num_steps(self) -> int:
        return int(self.t.shape[0])

    @property
    def decimation(self) -> int:
        return int(round(self.dt / self.physics_dt))

    def substep_time(self) -> np.ndarray:
        """End time of every physics substep (T * decimation,)."""
        n = self.substep_torque.shape[0]
        return self.t[0] - self.dt + self.physics_dt * np.arange(1, n + 1)


@dataclass
class TrialResult:
    """The verdict on one trial and the numbers behind it (times relative to the episode start)."""

    outcome: str
    score: float
    reason: str  # F: the first failing check; S "ok"; WS "hopped_off"; M "missed_plank" / "missed_some_feet"
    reasons: list[str]
    takeoff_time: float | None
    touchdown_time: float | None
    stabilised_time: float | None  # first time the robot was stabilised after touch-down
    max_saturated_time: float
    peak_torque: float
    max_abs_roll: float
    max_abs_pitch: float
    feet_on_plank_final: dict[str, bool]
    feet_touched_plank: dict[str, bool]
    missed_plank: bool | None = None  # a named foot never touched its plank (whatever the outcome); None: no plank

    def to_dict(self) -> dict:
        return asdict(self)


def longest_run(mask: np.ndarray) -> int:
    """Length of the longest run of consecutive True values in a 1-D mask."""
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        return 0
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
    return int((edges[1::2] - edges[0::2]).max())


def stable_mask(trace: TrialTrace, th: Thresholds) -> np.ndarray:
    """Per policy step: do the stability conditions hold right now (see :class:`Thresholds`)."""
    rp = roll_pitch(trace.base_quat)
    finite = np.ones(trace.num_steps, dtype=bool) if trace.finite is None else np.asarray(trace.finite, bool)
    return (
        (np.linalg.norm(trace.base_lin_vel, axis=-1) < th.max_lin_vel)
        & (np.linalg.norm(trace.base_ang_vel, axis=-1) < th.max_ang_vel)
        & (np.abs(rp[:, 0]) < th.max_roll)
        & (np.abs(rp[:, 1]) < th.max_pitch)
        & (np.asarray(trace.foot_contact, bool).sum(axis=-1) >= th.min_feet_in_contact)
        & ~np.asarray(trace.trunk_contact, bool)
        & finite
    )


def _window_steps(trace: TrialTrace, seconds: float) -> int:
    return max(1, int(round(seconds / trace.dt)))


def stable_windows(trace: TrialTrace, th: Thresholds) -> np.ndarray:
    """Per policy step k: the stability conditions held over the last ``stable_window`` seconds up to k."""
    w = _window_steps(trace, th.stable_window)
    stable = stable_mask(trace, th).astype(np.int64)
    csum = np.concatenate([[0], np.cumsum(stable)])
    k = np.arange(trace.num_steps)
    full = k >= w - 1
    counts = csum[k + 1] - csum[np.maximum(k + 1 - w, 0)]
    return full & (counts == w)


def detect_events(trace: TrialTrace, th: Thresholds) -> tuple[int | None, int | None]:
    """Indices of the measured take-off and touch-down (None when the robot never got airborne)."""
    airborne = ~np.asarray(trace.foot_contact, bool).any(axis=-1) & ~np.asarray(trace.trunk_contact, bool)
    if trace.leg_contact is not None:
        airborne &= ~np.asarray(trace.leg_contact, bool).any(axis=-1)
    m = _window_steps(trace, th.min_flight_time)
    start = int(np.searchsorted(trace.t, trace.trigger_time + 1e-9))
    for k in range(start, trace.num_steps - m + 1):
        if airborne[k:k + m].all():
            after = np.flatnonzero(~airborne[k + m:])
            return k, (k + m + int(after[0])) if after.size else None
    return None, None


def feet_on_planks(trace: TrialTrace, groups: Sequence[Sequence[str]], planks: Sequence[Box],
                   th: Thresholds) -> dict[str, np.ndarray]:
    """Per chosen foot, a (T,) mask: its centre rests on (above the top of, within the footprint of) its plank."""
    out: dict[str, np.ndarray] = {}
    for group, box in zip(groups, planks, strict=True):
        for foot in group:
            p = trace.foot_pos[:, FEET.index(foot)]
            inside = (np.abs(p[:, 0] - box.pos[0]) <= box.size[0] + th.plank_xy_margin) & (
                np.abs(p[:, 1] - box.pos[1]) <= box.size[1] + th.plank_xy_margin)
            dz = p[:, 2] - box.top
            out[foot] = inside & (dz >= -th.plank_z_tolerance) & (dz <= th.plank_rest_height)
    return out


def score_trial(trace: TrialTrace, groups: Sequence[Sequence[str]] = (), planks: Sequence[Box] = (),
                th: Thresholds = Thresholds(), torque_limit: float = 33.5) -> TrialResult:
    """Classify one trial as S / WS / M / F (see the module docstring, :func:`classify` and :class:`Thresholds`).

    Args:
        groups: the scenario's foot groups, one per plank (empty on flat ground: then S needs stability only).
        planks: the trial's planks, in group order.
        torque_limit: the actuator limit, used unless ``th.torque_limit`` is set.
    """
    if len(groups) != len(planks):
        raise ValueError(f"{len(groups)} foot groups but {len(planks)} planks")
    limit = th.torque_limit if th.torque_limit is not None else torque_limit
    reasons: list[str] = []

    finite = np.ones(trace.num_steps, bool) if trace.finite is None else np.asarray(trace.finite, bool)
    if not finite.all():
        reasons.append("sim_diverged")
    if np.asarray(trace.trunk_contact, bool).any():
        reasons.append("base_collision")
    abs_tau = np.abs(np.nan_to_num(trace.substep_torque))
    saturated = (abs_tau >= limit - th.torque_tolerance).any(axis=-1)
    run = longest_run(saturated)
    if run > th.saturation_steps(trace.physics_dt):
        reasons.append("torque_limit")

    takeoff, touchdown = detect_events(trace, th)
    stable_w = stable_windows(trace, th)
    stabilised = None
    if takeoff is None:
        reasons.append("no_takeoff")
    elif touchdown is None:
        reasons.append("no_touchdown")
    else:
        after = np.flatnonzero(stable_w[touchdown:])
        if after.size:
            stabilised = touchdown + int(after[0])
        if stabilised is None or trace.t[stabilised] - trace.t[touchdown] > th.settle_time + 1e-9:
            reasons.append("not_stabilised")
        elif not stable_w[-1]:
            reasons.append("fell_after_stabilising")

    on = feet_on_planks(trace, groups, planks, th)
    contact = np.asarray(trace.foot_contact, bool)
    td = touchdown if touchdown is not None else trace.num_steps
    final = {f: bool(m[-1]) for f, m in on.items()}
    touched = {f: bool((m & contact[:, FEET.index(f)])[td:].any()) for f, m in on.items()}

    outcome, reason = classify(reasons, final, touched)
    score = {SUCCESS: th.score_success, WEAK_SUCCESS: th.score_weak_success, MISSED: th.score_missed,
             FAIL: th.score_fail}[outcome]

    after_trigger = trace.t >= trace.trigger_time
    rp = np.abs(roll_pitch(trace.base_quat[after_trigger])) if after_trigger.any() else np.zeros((1, 2))
    t_of = lambda k: None if k is None else float(trace.t[k])  # noqa: E731
    return TrialResult(
        outcome=outcome, score=float(score), reason=reason, reasons=reasons,
        takeoff_time=t_of(takeoff), touchdown_time=t_of(touchdown), stabilised_time=t_of(stabilised),
        max_saturated_time=float(run * trace.physics_dt), peak_torque=float(abs_tau.max(initial=0.0)),
        max_abs_roll=float(np.nan_to_num(rp[:, 0]).max()), max_abs_pitch=float(np.nan_to_num(rp[:, 1]).max()),
        feet_on_plank_final=final, feet_touched_plank=touched,
        missed_plank=(not all(touched.values())) if touched else None,
    )


def classify(reasons: Sequence[str], final: dict[str, bool], touched: dict[str, bool]) -> tuple[str, str]:
    """(outcome, reason) from the failure checks and, per named foot, "finally on its plank" / "touched it".

    F whenever a failure check fired (a fall is a fall, on the plank or beside it). Otherwise the plank decides:
    every named foot touched its plank after touch-down (foot contact with the foot centre on the plank top) and
    rests there at the end: S; every one touched it but some left it: WS (the paper's "hopped off"); some named
    foot never touched its plank: M, ``missed_plank`` when none did, ``missed_some_feet`` when only some did. No
    named feet (flat ground): S.
    """
    if reasons:
        return FAIL, reasons[0]
    if not all(touched.values()):
        return MISSED, "missed_plank" if not any(touched.values()) else "missed_some_feet"
    if all(final.values()):
        return SUCCESS, "ok"
    return WEAK_SUCCESS, "hopped_off"


#: How a failed trial failed, for the tables: ``fall`` tipped over or never stabilised after touch-down; ``touch`` the
#: trunk touched something (often a plank for 20-80 ms) and the robot then stabilised; ``other`` the rest (no
#: take-off, no touch-down, a torque limit held, a diverged simulation).
FAIL_KINDS = ("fall", "touch", "other")
_FALL_REASONS = frozenset({"not_stabilised", "fell_after_stabilising"})


def fail_kind(outcome: str, reasons: Sequence[str]) -> str | None:
    """``fall`` / ``touch`` / ``other`` for a failed trial (:data:`FAIL_KINDS`), None for one that did not fail."""
    if outcome != FAIL:
        return None
    if "sim_diverged" in reasons or "no_takeoff" in reasons or "no_touchdown" in reasons:
        return "other"
    if _FALL_REASONS & set(reasons):
        return "fall"
    if "base_collision" in reasons:
        return "touch"
    return "other"


def cell_score(results: Sequence[TrialResult]) -> dict:
    """Mean score (the paper's success rate; a miss scores ``score_missed``), the counts behind it and the miss
    rate: the share of trials in which a named foot never touched its plank, failed trials included (None on flat
    ground, where there is no plank to miss). The failures are split by :func:`fail_kind` (``fails``), and
    ``fall_rate`` is the share of trials that fell: a policy whose trunk brushes a plank and then stands is told
    apart from one that tips over."""
    n = len(results)
    counts = {c: sum(r.outcome == c for r in results) for c in OUTCOMES}
    reasons: dict[str, int] = {}
    fails = dict.fromkeys(FAIL_KINDS, 0)
    for r in results:
        reasons[r.reason] = reasons.get(r.reason, 0) + 1
        kind = fail_kind(r.outcome, r.reasons)
        if kind is not None:
            fails[kind] += 1
    mean = float(np.mean([r.score for r in results])) if n else math.nan
    with_plank = [r.missed_plank for r in results if r.missed_plank is not None]
    miss_rate = float(np.mean(with_plank)) if with_plank else None
    return {"success_rate": mean, "miss_rate": miss_rate, "num_trials": n, "counts": counts,
            "reasons": dict(sorted(reasons.items())), "fails": fails,
            "fall_rate": fails["fall"] / n if n else math.nan}
