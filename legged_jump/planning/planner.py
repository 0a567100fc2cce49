"""JumpPlanner: target -> NLP parameters and initial guess -> IPOPT -> JumpReference.

The NLP (``nlp.py``) is built once per configuration and shared by all planners in the process; a solve only sets
parameters, bounds and the initial guess. The initial guess is analytic -- a minimum-speed ballistic flight and a cubic
crouch-and-push CoM path whose joint angles come from batched IK -- so every solve starts near a sensible optimum.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .checks import ReachLimits, check_ground, check_reachable, check_target_values
from .config import LANDING_POLYGONS, PLANNER_VERSION, InfeasibleJumpError, JumpTarget, PlannerCfg, plan_hash
from .interrupt import checkpoint, stop_on_signals
from .nlp import GRAVITY, JumpNLP, NLPParams, NLPSolution, min_jerk
from .reference import JumpReference
from .robot import LEGS, BatchKinematics, RobotModel, default_robot

_NLP_CACHE: dict[tuple[int, str], JumpNLP] = {}
_GVEC = np.array([0.0, 0.0, -GRAVITY])


@dataclass
class JumpGeometry:
    """Start and landing poses implied by a target (world frame, trunk in homing orientation)."""

    base_start: np.ndarray
    q_start: np.ndarray
    com_start: np.ndarray
    contacts: np.ndarray  # (4,3) stance foot centres
    base_land: np.ndarray
    q_land: np.ndarray
    com_land: np.ndarray
    landing_contacts: np.ndarray  # (4,3)
    terrain: np.ndarray  # (6,) nlp.TERRAIN_FIELDS: the start and landing grounds as the NLP's ground rows see them


def get_nlp(robot: RobotModel, cfg: PlannerCfg) -> JumpNLP:
    """The shared NLP for (robot, cfg structure), built on first use (~1 s) and reused afterwards."""
    key = (id(robot), cfg.structure_key())
    if key not in _NLP_CACHE:
        _NLP_CACHE[key] = JumpNLP(robot, cfg)
    return _NLP_CACHE[key]


class JumpPlanner:
    """Plans jumps for one robot and configuration. ``solve`` raises InfeasibleJumpError when IPOPT fails."""

    def __init__(self, cfg: PlannerCfg | None = None, robot: RobotModel | None = None) -> None:
        self.cfg = cfg or PlannerCfg()
        self.cfg.validate()
        self.robot = robot or default_robot()
        self._batch = BatchKinematics(self.robot, self.cfg.n_stance)
        self._solved: list[JumpReference] = []  # the last plans solved here (warm starts, ``nearest_solved``)

    @property
    def nlp(self) -> JumpNLP:
        return get_nlp(self.robot, self.cfg)

    @cached_property
    def limits(self) -> ReachLimits:
        """Upper bounds on one jump's CoM motion for this robot and configuration (targets beyond are refused)."""
        geo = self.geometry(JumpTarget(distance=0.0))
        return ReachLimits.from_robot(self.robot, self.cfg, geo.q_start, geo.base_start)

    # ------------------------------------------------------------------ geometry and guess
    def geometry(self, target: JumpTarget) -> JumpGeometry:
        """Start pose (homing at x = y = 0) and landing posture (IK of the landing polygon at homing height)."""
        robot, cfg = self.robot, self.cfg
        base_z = cfg.homing_height + robot.foot_radius
        feet_home = robot.feet(robot.q_home)
        feet_home[:, 2] = -cfg.homing_height
        base_start = np.array([0.0, 0.0, base_z])
        q_start = robot.leg_ik(feet_home, robot.q_home)
        feet_land = feet_home + LANDING_POLYGONS[target.landing].offsets()
        try:
            q_land = robot.leg_ik(feet_land, robot.q_home)
        except ValueError as exc:
            raise InfeasibleJumpError(
                f"landing polygon {target.landing!r}: {exc}", status="unreachable_landing"
            ) from exc
        base_land = base_start + target.displacement
        contacts = base_start + robot.feet(q_start)
        landing_contacts = base_land + robot.feet(q_land)
        return JumpGeometry(
            base_start=base_start,
            q_start=q_start,
            com_start=base_start + robot.com_rel(q_start),
            contacts=contacts,
            base_land=base_land,
            q_land=q_land,
            com_land=base_land + robot.com_rel(q_land),
            landing_contacts=landing_contacts,
            terrain=self.terrain(contacts, landing_contacts),
        )

    def terrain(self, contacts: np.ndarray, landing_contacts: np.ndarray) -> np.ndarray:
        """The NLP's terrain (``nlp.TERRAIN_FIELDS``): the lower ground everywhere, the higher one on its footprint.

        The footprints are the after-check's (``checks.ground_violation``): the rectangle under a set of foot
        centres, grown by the foot radius. On flat ground (same height) the rectangle is irrelevant.
        """
        r = self.robot.foot_radius
        z_start = float(np.min(contacts[:, 2]) - r)
        z_land = float(np.min(landing_contacts[:, 2]) - r)
        high = landing_contacts if z_land > z_start else contacts
        lo_xy, hi_xy = high[:, :2].min(axis=0) - r, high[:, :2].max(axis=0) + r
        return np.array([min(z_start, z_land), max(z_start, z_land), lo_xy[0], hi_xy[0], lo_xy[1], hi_xy[1]])

    def check_footholds_apart(self, target: JumpTarget, geo: JumpGeometry) -> None:
        """Refuse a target whose start and landing footholds are on two grounds of different heights closer than
        the NLP's terrain ramp (``PlannerCfg.ground_ramp``): a step edge would run under (or right beside) a planted
        foot, so no plan can stand on one ground and land on the other there."""
        z_lo, z_hi, x_lo, x_hi, y_lo, y_hi = geo.terrain
        if z_hi - z_lo < 1e-9:
            return
        up = geo.landing_contacts[0, 2] > geo.contacts[0, 2]
        low = geo.contacts if up else geo.landing_contacts  # foot centres on the lower ground
        gap_x = max(x_lo - low[:, 0].max(), low[:, 0].min() - x_hi)
        gap_y = max(y_lo - low[:, 1].max(), low[:, 1].min() - y_hi)
        ramp = self.cfg.ground_ramp
        if max(gap_x, gap_y) < ramp:
            low_name, high_name = ("start", "landing") if up else ("landing", "start")
            gap = max(gap_x, gap_y)
            where = f"{1e3 * gap:.0f} mm from" if gap >= 0.0 else f"{-1e3 * gap:.0f} mm inside"
            raise InfeasibleJumpError(
                f"footholds too close for a {1e3 * (z_hi - z_lo):.0f} mm step: {target} puts the {low_name} feet "
                f"{where} the {high_name} footprint {1e3 * (z_hi - z_lo):.0f} mm higher (at least "
                f"{1e3 * ramp:.0f} mm apart needed, PlannerCfg.ground_ramp: the step's edge would run under or "
                "against a planted foot)",
                status="Footholds_Overlap",
            )

    def _flight_time_guess(self, r_to: np.ndarray, com_land: np.ndarray) -> float:
        """Flight time of the slowest ballistic arc from ``r_to`` to ``com_land`` (within the configured bounds)."""
        lo, hi = self.cfg.t_flight_bounds
        ts = np.linspace(lo, hi, 400)
        v = (com_land - r_to - 0.5 * _GVEC * ts[:, None] ** 2) / ts[:, None]
        speed = np.sum(v**2, axis=1) + np.where(v[:, 2] - GRAVITY * ts >= 0.0, 1e3, 0.0)  # must descend at landing
        return float(ts[np.argmin(speed)])

    def initial_guess(self, geo: JumpGeometry, balanced: bool = False) -> tuple[np.ndarray, float]:
        """Analytic guess: cubic (Hermite) CoM path from rest to a ballistic take-off state; IK for the joints.

        ``balanced``: the forces also satisfy the legs' momentum rows (``_balance_moments``; the retry guess).
        """
        cfg, n = self.cfg, self.cfg.n_stance
        delta = geo.com_land - geo.com_start
        horiz = delta[:2] / max(np.linalg.norm(delta[:2]), 1e-9) if np.linalg.norm(delta[:2]) > 1e-6 else np.zeros(2)
        r_to = geo.com_start + np.array([0.06 * horiz[0], 0.06 * horiz[1], 0.07])
        t_f = self._flight_time_guess(r_to, geo.com_land)
        v_to = (geo.com_land - r_to - 0.5 * _GVEC * t_f**2) / t_f
        t_s = cfg.t_stance_ref
        s = np.linspace(0.0, 1.0, n)[:, None]
        h01 = 3 * s**2 - 2 * s**3
        h11 = s**3 - s**2
        r = geo.com_start + h01 * (r_to - geo.com_start) + h11 * t_s * v_to
        v = ((6 * s - 6 * s**2) * (r_to - geo.com_start) + (3 * s**2 - 2 * s) * t_s * v_to) / t_s
        a = ((6 - 12 * s) * (r_to - geo.com_start) + (6 * s - 2) * t_s * v_to) / t_s**2
        u = np.tile((a - _GVEC) / (4 * GRAVITY), (1, 4))
        u[:, 2::3] = np.maximum(u[:, 2::3], 0.0)
        u[0] = np.tile([0.0, 0.0, 0.25], 4)
        u[-1] = 0.0
        q = self._batch.stance_ik(r, geo.contacts, geo.q_start)
        if balanced and cfg.leg_momentum:
            u = self._balance_moments(r, q, u, geo.contacts, t_s)
        w0 = self.nlp.pack(r, v, q, u, t_s, t_f, 0.0)
        return w0, t_f

    def _balance_moments(
        self, r: np.ndarray, q: np.ndarray, u: np.ndarray, contacts: np.ndarray, t_s: float
    ) -> np.ndarray:
        """The guess's forces, moved (least change per knot) so that they satisfy the momentum rows exactly.

        The even split of ``m (a - g)`` over the feet leaves the ground's moment about the CoM unrelated to the rate
        of change of the legs' momentum along the IK joint path; each knot's 12 forces are corrected by the
        minimum-norm change that keeps their sum and gives the moment ``(L_k - L_{k-1}) / dt``.
        """
        robot, n = self.robot, self.cfg.n_stance
        dt = t_s / (n - 1)
        qd = np.vstack([np.diff(q, axis=0) / dt, np.zeros((1, 12))])
        ang = np.asarray(robot.angular_momentum_fn.map(n)(q.T, qd.T)).T  # (n,3)
        offset = np.array([0.0, 0.0, -robot.foot_radius]) if self.cfg.contact_point_torque else np.zeros(3)
        weight = robot.mass * GRAVITY
        out = u.copy()
        for k in range(1, n - 1):
            lever = contacts + offset - r[k]  # (4,3)
            a = np.zeros((6, 12))
            for i in range(4):
                a[0:3, 3 * i : 3 * i + 3] = np.eye(3)
                lx, ly, lz = lever[i]
                a[3:6, 3 * i : 3 * i + 3] = np.array([[0.0, -lz, ly], [lz, 0.0, -lx], [-ly, lx, 0.0]])
            target = np.concatenate([a[0:3] @ u[k], (ang[k] - ang[k - 1]) / (dt * weight)])
            out[k] = u[k] + np.linalg.lstsq(a, target - a @ u[k], rcond=None)[0]
        out[:, 2::3] = np.maximum(out[:, 2::3], 0.0)
        return out

    # ------------------------------------------------------------------ solve
    def precheck(self, target: JumpTarget) -> JumpGeometry:
        """What ``solve`` refuses before any NLP is built or run (InfeasibleJumpError): a landing posture out of
        reach, a target beyond the reach bound, footholds on two grounds too close together. Returns the geometry."""
        target = check_target_values(target)
        geo = self.geometry(target)
        check_reachable(target, self.limits, geo.com_start, geo.com_land)
        if self.cfg.ground_rows:
            self.check_footholds_apart(target, geo)
        return geo

    def nearest_solved(self, target: JumpTarget) -> JumpReference | None:
        """The plan this planner solved last that is nearest to ``target`` (``target_distance``), if any."""
        usable = [r for r in self._solved if warm_start_vectors(r, self.nlp) is not None]
        return min(usable, key=lambda r: target_distance(r.target, target), default=None)

    def solve(
        self, target: JumpTarget, w0: np.ndarray | None = None, warm: JumpReference | str | None = None
    ) -> JumpReference:
        """Plan ``target``; ``w0`` optionally starts IPOPT from a decision vector (primal only).

        ``warm``: a solved plan (its stored decision vector and multipliers, ``warm_start_vectors``) to start IPOPT's
        warm-start instance from, or ``"auto"``: the nearest plan this planner has solved. A warm run that fails
        falls back to the analytic guess (and its retry), so ``warm`` changes how fast a target solves, never
        whether; the plan can differ from the cold one within IPOPT's tolerance, or where the problem has two
        optima nearby, by more (``meta.solver.initial_guess`` says where it started).

        Raises ValueError for a non-finite target, InfeasibleJumpError for a target beyond ``self.limits`` (before
        IPOPT runs), a failed solve, or a plan that puts a body below the ground; ``interrupt.PlanningInterrupted``
        (a KeyboardInterrupt) on Ctrl-C or SIGTERM anywhere in it, the NLP's build included: flag-only handlers
        cover the whole call and IPOPT stops at the end of its current iteration (``interrupt.stop_on_signals``).
        """
        target = check_target_values(target)
        with stop_on_signals(f"planning {target}"):
            return self._solve(target, w0, warm)

    def _solve(self, target: JumpTarget, w0: np.ndarray | None, warm: JumpReference | str | None) -> JumpReference:
        """``solve`` under its signal guard; ``checkpoint`` between the stages honours a stop signal."""
        t_start = time.perf_counter()
        what = f"planning {target}"
        if isinstance(warm, str):
            if warm != "auto":
                raise ValueError(f"warm must be a JumpReference, 'auto' or None, got {warm!r}")
            warm = self.nearest_solved(target)
        geo = self.precheck(target)
        guess, t_f_ref = self.initial_guess(geo)  # builds the NLP on first use (checkpoints inside)
        checkpoint(what)
        params = NLPParams(
            com_start=geo.com_start,
            q_start=geo.q_start,
            contacts=geo.contacts,
            com_land=geo.com_land,
            t_flight_ref=t_f_ref,
            q_land=geo.q_land,
            terrain=geo.terrain,
        )
        start = warm_start_vectors(warm, self.nlp) if warm is not None else None
        failed_warm = None
        sol = None
        if start is not None:
            sol = self._run_ipopt(target, params, *start)
            guess_kind = f"warm from {JumpTarget(**warm.target).name()} ({target_distance(warm.target, target):.3f} m away)"
            if not sol.success or sol.slack > self.cfg.landing_tolerance:
                failed_warm, sol = sol, None
        if sol is None:
            sol = self._run_ipopt(target, params, guess if w0 is None else w0)
            guess_kind = "analytic" if w0 is None else "given"
            if failed_warm is not None:
                guess_kind += f" (after a failed warm start: {failed_warm.status})"
        if not sol.success and w0 is None and self.cfg.speed.retry_balanced_guess and self.cfg.leg_momentum:
            # see SpeedCfg: a target that fails from the plain guess gets one more try from the balanced one
            first = sol
            sol = self._run_ipopt(target, params, self.initial_guess(geo, balanced=True)[0])
            sol.iterations += first.iterations
            sol.solve_time += first.solve_time
            sol.cpu_time += first.cpu_time
            guess_kind = f"balanced (retry after {first.status})"
        if failed_warm is not None:
            sol.iterations += failed_warm.iterations
            sol.solve_time += failed_warm.solve_time
            sol.cpu_time += failed_warm.cpu_time
        stats = {"iterations": sol.iterations, "solve_time": sol.solve_time, "slack": sol.slack}
        if not sol.success:
            raise InfeasibleJumpError(
                f"no jump plan for {target} after {sol.iterations} IPOPT iterations ({sol.solve_time:.2f} s)",
                status=sol.status,
                stats=stats,
            )
        if sol.slack > self.cfg.landing_tolerance:
            # The landing slack is unbounded in the NLP, so an out-of-reach target converges to the closest jump
            # the robot can do (fast and informative) instead of IPOPT wandering to its iteration limit.
            active = self.nlp.active_limits(sol, params)
            held = ", ".join(f"{name} ({count})" for name, count in sorted(active.items(), key=lambda kv: -kv[1]))
            raise InfeasibleJumpError(
                f"target out of reach: the best plan for {target} misses the landing CoM by up to "
                f"{sol.slack:.3f} m per axis (tolerance {self.cfg.landing_tolerance} m; IPOPT: {sol.status}); "
                f"it presses against: {held or 'no bound'} (rows or knots at the limit)",
                status="Target_Out_Of_Reach",
                stats=stats | {"active_limits": active},
            )
        ref = self._assemble(target, geo, sol, params)
        ref.meta["solver"]["initial_guess"] = guess_kind
        checkpoint(what)
        check_ground(ref, self.robot, target)
        ref.meta["solver"]["total_time"] = time.perf_counter() - t_start
        self._solved = [*self._solved[-(MAX_REMEMBERED - 1) :], ref]
        return ref

    def _run_ipopt(
        self,
        target: JumpTarget,
        params: NLPParams,
        w0: np.ndarray,
        lam_x0: np.ndarray | None = None,
        lam_g0: np.ndarray | None = None,
    ) -> NLPSolution:
        """One IPOPT run; a stop signal ends it after IPOPT's current iteration (``interrupt.IpoptStop``) and raises
        ``PlanningInterrupted`` here, never a plan or an InfeasibleJumpError."""
        checkpoint(f"planning {target}")
        sol = self.nlp.solve(params, w0, lam_x0, lam_g0)
        checkpoint(f"planning {target} after {sol.iterations} IPOPT iterations")
        return sol

    # ------------------------------------------------------------------ record
    def _flight_joints(self, q_to: np.ndarray, q_land: np.ndarray, tau: np.ndarray, t_f: float) -> np.ndarray:
        """Minimum-jerk path from the take-off angles to the landing posture, reached after
        ``flight_swing_fraction`` of the flight and held until touch-down.

        It starts at rest rather than continuing the take-off joint speeds: continuing the push extends the legs
        further and drives the feet ~5 mm into the ground just after take-off (measured), which a simulator turns
        into a scuff.
        """
        s = self._swing_phase(tau, t_f)[:, None]
        return q_to + (q_land - q_to) * min_jerk(s)  # the path the NLP's ground rows see (nlp.flight_joint_weights)

    def _swing_phase(self, tau: np.ndarray, t_f: float) -> np.ndarray:
        """Swing progress in [0, 1] at flight times ``tau``: 1 from ``flight_swing_fraction`` of the flight on."""
        return np.clip(tau / (self.cfg.flight_swing_fraction * t_f), 0.0, 1.0)

    def _raise_feet(self, q_f: np.ndarray, com_f: np.ndarray, tau: np.ndarray, t_f: float, ground_z: float) -> np.ndarray:
        """Draw the flight feet up so that each foot's bottom peaks ``flight_foot_clearance`` above the landing
        ground (``PlannerCfg.flight_foot_clearance``); returns the new flight joint angles (N_f, 12).

        Each foot's trunk-frame path gets ``a_i * 64 s^3 (1 - s)^3`` upwards over the swing (zero speed and
        acceleration at both ends, peak 1 at mid-swing) and IK gives the angles. Tucked legs lift the whole-body CoM
        in the trunk, so with the ballistic CoM fixed the trunk sinks a little: ``a_i`` is corrected from the world
        heights the angles really give, until within 0.5 mm (3 passes on the 0.8 m jump).
        """
        clearance = self.cfg.flight_foot_clearance
        s = self._swing_phase(tau, t_f)
        bump = 64.0 * s**3 * (1.0 - s) ** 3
        kin = BatchKinematics(self.robot, q_f.shape[0])
        feet0, _, _ = kin(q_f)  # trunk frame, foot centres
        amp = np.zeros(4)
        q = q_f
        for _ in range(8):
            feet_rel, com_rel, _ = kin(q)
            bottom = (com_f[:, None, 2] - com_rel[:, None, 2] + feet_rel[..., 2]) - self.robot.foot_radius - ground_z
            short = clearance - bottom.max(axis=0)
            if np.all(np.abs(short) < 5e-4) or (np.all(short <= 0.0) and not amp.any()):
                break
            amp = np.maximum(amp + short, 0.0)
            target = feet0 + (amp[None, :] * bump[:, None])[..., None] * np.array([0.0, 0.0, 1.0])
            try:
                q = np.array([self.robot.leg_ik(tk, qk) for tk, qk in zip(target, q, strict=True)])
            except ValueError as exc:
                raise InfeasibleJumpError(
                    f"flight_foot_clearance={clearance} m: the feet cannot be drawn up that far ({exc})",
                    status="unreachable_clearance",
                ) from exc
        return q

    def _static_forces(self, com: np.ndarray, contacts: np.ndarray) -> np.ndarray:
        """Vertical foot forces (4,3) that hold the robot still with zero moment (minimum-norm distribution)."""
        a = np.vstack([np.ones(4), contacts[:, 1] - com[1], -(contacts[:, 0] - com[0])])
        b = np.array([self.robot.mass * GRAVITY, 0.0, 0.0])
        fz = np.linalg.lstsq(a, b, rcond=None)[0]
        out = np.zeros((4, 3))
        out[:, 2] = fz
        return out

    def _assemble(self, target: JumpTarget, geo: JumpGeometry, sol: NLPSolution, params: NLPParams) -> JumpReference:
        robot, cfg = self.robot, self.cfg
        n_s, n_f = cfg.n_stance, cfg.n_flight
        t_s, t_f = sol.t_stance, sol.t_flight
        dt_s = t_s / (n_s - 1)
        t_stance = np.arange(n_s) * dt_s
        t_stance[-1] = t_s
        # flight: closed-form ballistic CoM at N_f knots after take-off (the last one at touch-down)
        tau = np.arange(1, n_f + 1) / n_f * t_f
        r_to, v_to = sol.com_pos[-1], sol.com_vel[-1]
        com_f = r_to + v_to * tau[:, None] + 0.5 * _GVEC * tau[:, None] ** 2
        vel_f = v_to + _GVEC * tau[:, None]
        q_f = self._flight_joints(sol.q[-1], geo.q_land, tau, t_f)
        if cfg.flight_foot_clearance > 0.0:
            q_f = self._raise_feet(q_f, com_f, tau, t_f, ground_z=target.height)
        # hold: landing posture at rest
        n_h = max(int(np.ceil(cfg.hold_time / cfg.hold_dt)), 1)
        t_hold = t_s + t_f + np.arange(1, n_h + 1) * (cfg.hold_time / n_h)
        com_td = com_f[-1]
        q_h = np.tile(geo.q_land, (n_h, 1))
        com_h = np.tile(com_td, (n_h, 1))

        t = np.concatenate([t_stance, t_s + tau, t_hold])
        com = np.vstack([sol.com_pos, com_f, com_h])
        vel = np.vstack([sol.com_vel, vel_f, np.zeros((n_h, 3))])
        q = np.vstack([sol.q, q_f, q_h])
        feet_rel, com_rel, _ = _batch_eval(robot, q)
        base = com - com_rel
        feet = base[:, None, :] + feet_rel
        grf_hold = self._static_forces(com_td, feet[n_s + n_f - 1])
        grf = np.concatenate([sol.grf, np.zeros((n_f, 4, 3)), np.tile(grf_hold, (n_h, 1, 1))])
        grf[n_s + n_f - 1] = 0.0  # the touch-down instant itself: impact forces are not planned
        contact = np.zeros((t.size, 4), dtype=bool)
        contact[:n_s] = True
        contact[n_s + n_f - 1 :] = True
        quat = np.tile([1.0, 0.0, 0.0, 0.0], (t.size, 1))
        tau_stance = np.array([robot.torques(qk, fk) for qk, fk in zip(sol.q, sol.grf, strict=True)])
        # the feedforward the MJCF really needs (armature, legs' inertia and weight, damping, contact point)
        tau_id, id_residual = robot.inverse_dynamics(t, base, q, grf, (t_s, t_s + t_f))

        knots = {
            "stance_t": t_stance,
            "stance_com_pos": sol.com_pos,
            "stance_com_vel": sol.com_vel,
            "stance_q": sol.q,
            "stance_grf": sol.grf,
            "stance_tau": tau_stance,
            "stance_contacts": geo.contacts,
            "flight_t": t_s + tau,
            "flight_com_pos": com_f,
            "flight_com_vel": vel_f,
            "landing_contacts": geo.landing_contacts,
            "landing_q": geo.q_land,
            "landing_com_target": geo.com_land,
            "durations": np.array([t_s, t_f]),
            "slack": np.array(sol.slack),
            # IPOPT's solution itself, so that any later solve can warm-start from this plan (warm_start_vectors)
            "nlp_w": sol.w,
            "nlp_lam_x": sol.lam_x,
            "nlp_lam_g": sol.lam_g,
        }
        meta = {
            "planner": "kino-dynamic centroidal jump TO (legged_jump.planning)",
            "cfg_hash": plan_hash(target, cfg, robot.fingerprint()),
            "cfg": cfg.to_dict(),
            "robot": robot.fingerprint() | {"legs": list(LEGS), "joint_names": list(robot.joint_names)},
            "solver": {
                "status": sol.status,
                "success": sol.success,
                "iterations": sol.iterations,
                "solve_time": sol.solve_time,
                "cpu_time": sol.cpu_time,
                "objective": sol.objective,
                "cost_terms": self.nlp.cost_terms(sol.w, params),
                "nlp_build_time": self.nlp.build_time,
                "nlp_layout": nlp_layout(self.nlp),
            },
            "summary": {
                "t_stance": t_s,
                "t_flight": t_f,
                "takeoff_vel": v_to.tolist(),
                "touchdown_vel": vel_f[-1].tolist(),
                "landing_error": float(np.linalg.norm(com_td - geo.com_land)),
                "peak_torque": float(np.max(np.abs(tau_stance))),
                "peak_torque_id": float(np.max(np.abs(tau_id[:n_s]))),
                "peak_residual_force_id": float(np.max(np.linalg.norm(id_residual[1 : n_s - 1, :3], axis=1))),
                "peak_residual_moment_id": float(np.max(np.linalg.norm(id_residual[1 : n_s - 1, 3:], axis=1))),
                "peak_joint_speed": float(np.max(np.abs(np.diff(sol.q, axis=0))) / dt_s),
                "peak_grf_z": float(np.max(sol.grf[..., 2])),
                "apex_com_z": float(max(com_f[:, 2].max(), sol.com_pos[:, 2].max())),
            },
        }
        return JumpReference(
            t=t,
            com_pos=com,
            com_vel=vel,
            base_pos=base,
            base_quat=quat,
            joint_pos=q,
            foot_pos=feet,
            grf=grf,
            contact=contact,
            t_takeoff=float(t_s),
            t_touchdown=float(t_s + t_f),
            target=target.to_dict(),
            meta=meta,
            knots=knots,
            joint_tau=tau_id,
        )


#: How many solved plans a planner keeps for ``solve(warm="auto")``.
MAX_REMEMBERED = 32


def nlp_layout(nlp: JumpNLP) -> str:
    """What a warm start needs to match: the formulation version, the knots and the sizes of w and g."""
    return f"v{PLANNER_VERSION}/ns{nlp.n}/nf{nlp.cfg.n_flight}/w{nlp.n_w}/g{nlp.n_g}"


def target_distance(a: dict | JumpTarget, b: dict | JumpTarget) -> float:
    """How far apart two targets are for a warm start [m]: the displacement difference, + 0.1 for another landing
    polygon (its landing posture differs by up to 8 cm per foot)."""
    a, b = (t.to_dict() if isinstance(t, JumpTarget) else t for t in (a, b))
    d = np.array([a["distance"] - b["distance"], a["lateral"] - b["lateral"], a["height"] - b["height"]])
    return float(np.linalg.norm(d)) + (0.1 if a.get("landing", "default") != b.get("landing", "default") else 0.0)


def warm_start_vectors(ref: JumpReference, nlp: JumpNLP) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(w, lam_x, lam_g) stored with a plan, if it was solved by an NLP of the same layout (``nlp_layout``)."""
    k = ref.knots
    if ref.meta.get("solver", {}).get("nlp_layout") != nlp_layout(nlp) or "nlp_w" not in k:
        return None
    return np.asarray(k["nlp_w"], float), np.asarray(k["nlp_lam_x"], float), np.asarray(k["nlp_lam_g"], float)


def _batch_eval(robot: RobotModel, q: np.ndarray):
    return BatchKinematics(robot, q.shape[0])(q)
