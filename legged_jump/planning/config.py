"""Jump targets, planner configuration and the errors the planner raises."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field

import numpy as np

#: Bumped whenever the formulation changes in a way that changes plans (part of the cache hash).
PLANNER_VERSION = 4  # 4: every collision geom above the terrain inside the NLP (issue 23)

LANDINGS = ("default", "narrow", "wide")


class InfeasibleJumpError(RuntimeError):
    """The planner found no plan: IPOPT did not converge, or the problem was ill-posed before solving.

    ``status`` is IPOPT's return status (e.g. ``Maximum_Iterations_Exceeded``), ``Target_Out_Of_Reach`` when IPOPT
    converged but only by using the landing slack beyond ``PlannerCfg.landing_tolerance`` (the target is further than
    the robot can jump), or a code for a problem caught before solving (``inconsistent_bounds``,
    ``unreachable_landing``). ``stats`` holds iterations, solve time and the slack when a solve ran.
    """

    def __init__(self, message: str, status: str, stats: dict | None = None) -> None:
        super().__init__(f"{message} [solver status: {status}]")
        self.status = status
        self.stats = stats or {}


class ReferenceFileError(ValueError):
    """A reference file is missing, corrupt, or does not match what the caller expects."""


@dataclass(frozen=True)
class JumpTarget:
    """Where the jump should end, relative to the start pose.

    ``distance``/``lateral``/``height`` are the displacement of the trunk origin from the start to touch-down in the
    world frame (x forward, y left, z up: ``height`` is the landing ground height, e.g. 0.1 for a platform).
    ``yaw`` must be 0: the centroidal model keeps zero angular momentum, so the body cannot turn in flight.
    ``landing`` picks the landing feet polygon (the paper's narrow/wide landings).
    """

    distance: float = 0.8
    lateral: float = 0.0
    height: float = 0.0
    yaw: float = 0.0
    landing: str = "default"

    def __post_init__(self) -> None:
        if self.landing not in LANDINGS:
            raise ValueError(f"landing must be one of {LANDINGS}, got {self.landing!r}")
        for name in ("distance", "lateral", "height", "yaw"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"JumpTarget.{name} must be finite")
        if self.yaw != 0.0:
            raise ValueError(
                "JumpTarget.yaw != 0 is not supported: the planner keeps the homing orientation with zero angular "
                "momentum (paper's assumption), so a turning jump needs a different model"
            )

    @property
    def displacement(self) -> np.ndarray:
        return np.array([self.distance, self.lateral, self.height])

    def to_dict(self) -> dict:
        return asdict(self)

    def name(self) -> str:
        """Short file-friendly name, e.g. ``forward_0.8`` or ``narrow_0.8``."""
        kind = self.landing if self.landing != "default" else "forward"
        parts = [f"{kind}_{self.distance:g}"]
        if self.lateral:
            parts.append(f"y{self.lateral:g}")
        if self.height:
            parts.append(f"z{self.height:g}")
        return "_".join(parts)


@dataclass(frozen=True)
class LandingPolygon:
    """Foot offsets (m, trunk frame) of the landing posture relative to the homing feet."""

    narrower: float = 0.0  # total width reduction (each side moves in by half)
    rear_forward: float = 0.0
    front_forward: float = 0.0

    def offsets(self) -> np.ndarray:
        """(4,3) offsets, legs FR, FL, RR, RL (y>0 is left)."""
        half = self.narrower / 2.0
        return np.array(
            [
                [self.front_forward, +half, 0.0],  # FR (right foot, y<0, moves toward +y when narrowing)
                [self.front_forward, -half, 0.0],  # FL
                [self.rear_forward, +half, 0.0],  # RR
                [self.rear_forward, -half, 0.0],  # RL
            ]
        )


#: The paper's landings: narrow = 12 cm narrower with rear feet 6 cm forward; wide = 16 cm wider, front 6 cm forward.
LANDING_POLYGONS: dict[str, LandingPolygon] = {
    "default": LandingPolygon(),
    "narrow": LandingPolygon(narrower=0.12, rear_forward=0.06),
    "wide": LandingPolygon(narrower=-0.16, front_forward=0.06),
}


@dataclass(frozen=True)
class CostWeights:
    """Weights of J = J_stance + J_takeoff + J_flight + J_land + J_t + J_q + J_xi (all terms are normalised so that
    a weight of 1 means 'one unit of the natural scale': forces in body weights, times relative to their reference)."""

    force: float = 1e-2  # J_stance: mean |f/mg|^2 over stance knots
    force_rate: float = 1.0  # J_stance: mean |d(f/mg)/ds|^2 / (N_s-1)^2 (smooth ground forces)
    support: float = 0.0  # J_stance: mean (sum f_z/mg - 1)^2 over stance knots (a stance that carries the weight)
    takeoff_vel: float = 1e-2  # J_takeoff: |v_takeoff|^2 (less energy)
    flight: float = 1.0  # J_flight: mean squared arc height over the take-off->landing chord [m^2 * 1e2]
    land_pos: float = 1e3  # J_land: |r_land - r_target|^2 (the hard constraint holds it within the slack anyway)
    land_vel: float = 1e-2  # J_land: |v_touchdown|^2 (softer impact)
    time: float = 1.0  # J_t: ((T_s - T_s_ref)/T_s_ref)^2 + ((T_f - T_f_ref)/T_f_ref)^2  (one local optimum)
    joint: float = 1e-1  # J_q: mean |q - q_home|^2
    joint_rate: float = 1e-1  # J_q: mean |dq/ds|^2 / (N_s-1)^2 (smooth joint motion)
    slack: float = 1e3  # J_xi: linear in xi


#: Stance weights that carry the trunk through the crouch (``CostWeights.support`` / ``force_rate``; session 13,
#: docs/planner.md "A stance that carries the trunk"): on the 0.8 m jump the four normal forces stay >= 0.78 body weights until the
#: push instead of falling to 0.2 for 60-100 ms; peak joint torque 20.6 instead of 30.5 N m, take-off 0.64 s.
CARRIED_STANCE = {"support": 3.0, "force_rate": 10.0}

#: The flight clearance of the plans the A1 forward tasks track (m, ``PlannerCfg.flight_foot_clearance``): the landing
#: grid's highest planks are 16 cm, and 8 cm more is room for tracking error. The shipped ``*_clear0.24`` plans and the
#: tasks that use them (envs/a1) read it here.
PLANK_GRID_CLEARANCE = 0.24


@dataclass(frozen=True)
class IpoptCfg:
    """IPOPT options that matter for speed and robustness (MUMPS is the only linear solver in CasADi's wheel)."""

    max_iter: int = 300
    tol: float = 1e-6
    acceptable_tol: float = 1e-4
    # 0 = AMD: ~8x faster per iteration than MUMPS's default on the first formulation (DESIGN.md). AMF (2) was 2-5x
    # faster on the 0.8 m jump once the torque rows carried armature x qdd and the legs' momentum, but with it the
    # 0.4 m jump stalled (Error_In_Step_Computation / 60 s CPU limit after 36 iterations) where AMD solves it in 41.
    mumps_pivot_order: int = 0
    mumps_scaling: int = 0  # no MUMPS row/column scaling: ~20 % less time per factorisation, same iterations
    mumps_permuting_scaling: int = 0
    nlp_scaling_method: str = "none"  # the NLP is scaled by construction (body weights, radians, metres)
    mu_strategy: str = "adaptive"
    # Inertia-free step test (Zavala and Chiang 2014; IPOPT's recommended 1e-12..1e-11; 0 = off): where the KKT
    # matrix's inertia is wrong, IPOPT keeps the step if it has positive curvature instead of refactorising with an
    # ever larger Hessian regularisation. The momentum rows make iterations ~4-18 need that regularisation (up to 1e4,
    # at least two factorisations each). Measured (same process, all seven benchmark targets from the analytic
    # guess): 0.8 m jump 44 -> 29 iterations, 5.2 -> 2.5 s CPU; the 0.4 m jump, which failed from the plain guess
    # (CPU limit) and needed the balanced retry, solves in 25; every target solves from the analytic guess.
    neg_curv_test_tol: float = 1e-12
    # IPOPT's fast_step_computation: trust MUMPS's solve of the KKT system instead of checking its residual (and
    # refining) every iteration; with the curvature test above the factorisations are not regularised, so the check
    # only cost back-solves. Measured (same process, the seven benchmark targets, best of two): total 15.6 -> 12.8 s
    # CPU, 0.8 m jump 1.81 -> 1.50 s (29 -> 27 iterations, plan within 4.4e-7 rad); the 1.0 m jump lands in a nearby
    # optimum (joint paths up to 0.067 rad apart), the platform-up one takes 36 iterations instead of 31.
    fast_step_computation: bool = True
    max_cpu_time: float = 60.0
    print_level: int = 0


@dataclass(frozen=True)
class SpeedCfg:
    """How the planner gets to a plan, not which plan: kept out of ``plan_hash`` on purpose.

    They decide what happens after a failed run and how the numbers are computed, not the problem: the same NLP,
    the same derivatives to rounding. Rounding does move IPOPT's path (the early iterations amplify it: the
    same jump takes 41 or 44 iterations with the derivatives summed in another order), so a re-solve lands within
    the solver's tolerance of a shipped plan, not bit for bit (0.8 m jump: max |dq| 3e-5 rad, |df| 0.08 N); the
    shipped and cached plans stay valid.
    """

    # When IPOPT fails from the analytic guess (not an out-of-reach target, not Ctrl-C), solve once more from the
    # same guess with its forces moved to satisfy the momentum rows (``JumpPlanner._balance_moments``). The 0.6 m
    # platform-up jump diverges from the plain guess (Hessian regularisation up to 1e19, 60 s CPU after 30
    # iterations) and solves from the balanced one in 28; the 0.8 m jump takes 55 iterations from it instead of 40,
    # so it is the second try, not the first. IpoptCfg.max_cpu_time is then shared: each attempt gets half.
    retry_balanced_guess: bool = True
    # Threads of the OpenBLAS under MUMPS during a solve (``nlp.set_blas_threads``; None = OpenBLAS's default, one
    # per core). One: ~70 % of the CPU time on the 2-core machine (the fronts are too small for two), and the run no
    # longer depends on the core count (with two threads the 0.8 m jump took 40 iterations instead of 41 and ended
    # 6e-6 rad from the plan shipped before issue 11 part 4, which one thread reproduced bit for bit).
    blas_threads: int | None = 1
    # The legs' momentum differentiated per knot and not through the whole NLP's SX graph (``JumpNLP.
    # _momentum_derivatives``): the same derivatives to rounding, a fraction of the instructions and of the build.
    structured_momentum_derivatives: bool = True
    # ... and those per-knot functions compiled by the system C compiler (falls back to CasADi's virtual machine
    # where none is found).
    compile_momentum: bool = True


@dataclass(frozen=True)
class PlannerCfg:
    """Everything that defines a plan besides the target and the robot (hashed for the plan cache)."""

    n_stance: int = 100  # N_s knots, the first at the trigger, the last at take-off
    n_flight: int = 100  # N_f knots after take-off, the last at touch-down
    homing_height: float = 0.25  # trunk origin above the foot centres at home and at landing
    # Friction coefficient of the planned cone (an inscribed octagon, so at most mu). 0.45: below the simulated and
    # trained range [0.5, 1.25] with a margin, because MuJoCo's soft contact lets a foot loaded at the cone's edge
    # creep (measured 34-50 mm at mu 0.6 with the pyramidal cone) and at mu 0.5 no 0.6-plan replay took off.
    mu: float = 0.45
    torque_scale: float = 0.92  # fraction of the MJCF actuator limit the plan may use (margin: see docs/planner.md)
    # The torque rows model what the motion costs the motors beyond -J^T f (the centroidal model leaves it out):
    armature_torque: bool = True  # + armature x qdd of the rotors (3.4 N m on the calves near lift-off)
    contact_point_torque: bool = True  # forces at the sphere's bottom (MuJoCo's contact point), not its centre
    # The legs' angular momentum: the ground's moment about the CoM equals its rate of change, so the trunk keeps its
    # attitude (the zero-moment centroidal plan left up to 5.4 N m of pitch moment unbalanced), and at lift-off it is
    # at most this per axis [kg m^2/s] (the 0.6-plan's replay lifted off with 0.137 and flipped on every landing).
    leg_momentum: bool = True
    max_takeoff_angular_momentum: float = 0.02
    # Lowest CoM during stance [m above the start ground]. Without it the 1.0 m jump crouched to a 0.08 m trunk with
    # the knees 12 cm below the ground (refused by the ground check); the 0.8 m jumps stay above 0.2 m anyway.
    min_com_height: float = 0.15
    speed_limit: float | None = None  # rad/s; None = the robot's (21 rad/s for the A1)
    t_stance_bounds: tuple[float, float] = (0.2, 1.0)
    # Flight at least 0.35 s. With the lower bound at 0.1 s the optimum for 0.8 m is a flat 0.25 s jump that
    # touches down at 2.4 m/s forward: in MuJoCo with the paper's Kp 20 the A1 then skids and pitches over on
    # every landing, even from the exact planned flight state. From the 0.35 s plan (1.9 m/s) it lands upright.
    t_flight_bounds: tuple[float, float] = (0.35, 1.0)
    t_stance_ref: float = 0.4  # regularisation target of the stance duration (picks one local optimum)
    min_takeoff_vz: float = 0.1  # the CoM must leave the ground upwards [m/s]
    min_normal_force: float = 0.05  # per foot between the first and the take-off knot [body weights]: keeps the
    # feet loaded (without it the optimum unloads all feet for ~50 ms mid-stance, a free fall before the push, which
    # a simulated foot turns into slipping); costs nothing in iterations
    # Lowest sum of the four normal forces between the first and the take-off knot [body weights]; 0 = no such rows.
    # The default plan (0) pushes 2.1 body weights with the front feet for 30 ms and then carries 0.2-0.4 for
    # 60-100 ms: the trunk is nearly in free fall while all four feet touch, and every PPO chain learnt to hop there
    # (docs/planner.md, Known limits). A floor on the total keeps the crouch carried, not fallen into.
    min_total_normal_force: float = 0.0
    landing_tolerance: float = 0.005  # largest accepted landing slack xi (per axis) [m]; beyond: out of reach
    hold_time: float = 1.0  # landing posture held in the record after touch-down [s]
    hold_dt: float = 0.01  # sample spacing of the hold part of the record [s]
    flight_swing_fraction: float = 0.8  # joints reach the landing posture after this fraction of the flight
    # Lowest peak height [m] of every foot's bottom above the landing ground during the flight swing; 0 = the plain
    # minimum-jerk swing, whose feet peak at 0.146 m on the 0.8 m jump: a 16 cm plank under a planned foothold then
    # meets the foot at its side whatever its length. Above 0, the feet are drawn up towards the trunk by a smooth
    # bump over the swing until each peaks at this height. The stance (the NLP) is untouched, so the push, take-off
    # and landing state are those of the plan without it; the bump returns to zero, so it leaves no net trunk pitch.
    flight_foot_clearance: float = 0.0
    # Every collision geom above the terrain at the knots, as NLP rows (``JumpNLP._ground_rows``): trunk corners,
    # thigh and calf ends at least ``ground_clearance`` [m] above it in stance and flight, the feet above it in flight.
    # The terrain is the start ground and the landing ground (at the target's height) over its footprint; the higher
    # one's footprint is surrounded by a ``ground_ramp`` [m] wide smooth ramp down to the lower one (the edge of the
    # step is not known, so a foot may not pass close to it below its top).
    ground_rows: bool = True
    ground_clearance: float = 0.01
    ground_ramp: float = 0.04
    ground_knot_stride: int = 2  # rows at every 2nd stance and flight knot (and the last of each phase)
    weights: CostWeights = field(default_factory=CostWeights)
    ipopt: IpoptCfg = field(default_factory=IpoptCfg)
    speed: SpeedCfg = field(default_factory=SpeedCfg)  # not hashed (see SpeedCfg)

    def validate(self) -> None:
        """Reject configurations that cannot define a problem, before building or solving anything."""
        problems = []
        for name in ("t_stance_bounds", "t_flight_bounds"):
            lo, hi = getattr(self, name)
            if not (0.0 < lo <= hi):
                problems.append(f"{name}={getattr(self, name)} (need 0 < lower <= upper)")
        if not (self.t_stance_bounds[0] <= self.t_stance_ref <= self.t_stance_bounds[1]):
            problems.append(f"t_stance_ref={self.t_stance_ref} outside t_stance_bounds={self.t_stance_bounds}")
        if self.n_stance < 3 or self.n_flight < 2:
            problems.append(f"n_stance={self.n_stance}, n_flight={self.n_flight} (need >= 3 and >= 2)")
        if self.mu <= 0.0:
            problems.append(f"mu={self.mu} (need > 0)")
        if self.torque_scale <= 0.0:
            problems.append(f"torque_scale={self.torque_scale} (need > 0)")
        if self.speed_limit is not None and self.speed_limit <= 0.0:
            problems.append(f"speed_limit={self.speed_limit} (need > 0)")
        if not (0.0 <= self.min_total_normal_force <= 0.9):
            problems.append(
                f"min_total_normal_force={self.min_total_normal_force} (need 0 <= value <= 0.9 body weights: the "
                "stance has to crouch, which needs less than the weight)"
            )
        if not (0.0 <= self.min_normal_force <= 0.25):
            problems.append(f"min_normal_force={self.min_normal_force} (need 0 <= value <= 0.25 body weights)")
        if not (0.0 <= self.min_com_height < self.homing_height):
            problems.append(f"min_com_height={self.min_com_height} (need 0 <= value < homing_height)")
        if self.landing_tolerance < 0.0:
            problems.append(f"landing_tolerance={self.landing_tolerance} (need >= 0)")
        if self.flight_foot_clearance < 0.0:
            problems.append(f"flight_foot_clearance={self.flight_foot_clearance} (need >= 0 m)")
        if self.ground_clearance < 0.0:
            problems.append(f"ground_clearance={self.ground_clearance} (need >= 0 m)")
        if self.ground_knot_stride < 1:
            problems.append(f"ground_knot_stride={self.ground_knot_stride} (need >= 1)")
        if self.ground_ramp <= 0.0:
            problems.append(f"ground_ramp={self.ground_ramp} (need > 0 m)")
        if self.homing_height <= 0.0:
            problems.append(f"homing_height={self.homing_height} (need > 0)")
        if problems:
            raise InfeasibleJumpError(
                "inconsistent planner bounds: " + "; ".join(problems), status="inconsistent_bounds"
            )

    def to_dict(self) -> dict:
        return asdict(self)

    def structure_key(self) -> str:
        """Hash of the fields that change the NLP's structure or functions (one built solver per key)."""
        return _digest(
            {
                k: v
                for k, v in self.to_dict().items()
                # flight_swing_fraction shapes the flight joint path, which the ground rows see: it is structure
                if k not in ("hold_time", "hold_dt", "flight_foot_clearance")
            }
        )


def _digest(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:16]


#: PlannerCfg fields added after the shipped plans were made, with the value that leaves the NLP as it was: while a
#: field has that value it stays out of the plan hash, so the shipped plans keep their hashes.
_ADDED_FIELDS_OFF: dict[str, object] = {"min_total_normal_force": 0.0, "weights.support": 0.0}


def without_added_fields_off(cfg_dict: dict) -> dict:
    """``cfg_dict`` (a ``PlannerCfg.to_dict()``, edited in place and returned) without the fields added after the
    shipped plans were made while they hold their off value, so that a configuration compares equal to the one a
    file written before them recorded (the plan hash, and which stored plans can warm-start a planner)."""
    for name, off in _ADDED_FIELDS_OFF.items():
        *parents, leaf = name.split(".")
        where = cfg_dict
        for key in parents:
            where = where.get(key, {})
        if leaf in where and where[leaf] == off:  # added later, left off: the plan is the one before it existed
            where.pop(leaf)
    return cfg_dict


def plan_hash(target: JumpTarget, cfg: PlannerCfg, robot_fingerprint: dict) -> str:
    """Cache key of a plan: target, config (all but IPOPT's verbosity and ``SpeedCfg``, which do not change a plan
    that solves), robot numbers and the formulation version."""
    cfg_dict = without_added_fields_off(cfg.to_dict())
    cfg_dict["ipopt"].pop("print_level")
    cfg_dict.pop("speed")
    return _digest(
        {"version": PLANNER_VERSION, "target": target.to_dict(), "cfg": cfg_dict, "robot": robot_fingerprint}
    )
