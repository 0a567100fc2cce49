"""The kino-dynamic jump NLP (paper eq. 3, after Ding et al.), built once per configuration and reused.

Decision vector, knot-major so that the KKT matrix is banded (AMD ordering then factorises it in ~linear time)::

    w = [ r_0 v_0 q_0 u_0 dt_0 qd_0 | r_1 ... qd_1 | ... | r_{N_s-1} ... qd_{N_s-1} | T_f xi ]

``r, v`` CoM position/velocity (X over stance), ``q`` the 12 joint angles (Q), ``u = f / (m g)`` the four ground
forces in body weights (U), ``dt`` the stance step (T_s = (N_s - 1) dt; one value copied into every knot and chained
by equalities so that no variable couples all knots), ``qd`` the joint speeds (finite differences, bounded by the
speed limit), ``T_f`` the flight duration, ``xi`` the landing slack. The ballistic
flight has a closed form, so X over the N_f flight knots is a function of the take-off state and ``T_f`` instead of
decision variables: the NLP stays ~43 N_s variables while the record still holds N_f flight knots.

Everything that varies between jumps (start CoM, contact points, landing CoM target, flight-time reference) is an
NLP *parameter*, so one IPOPT instance serves every target of a configuration.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import os
import subprocess
import tempfile
import time
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import casadi as ca
import numpy as np

from .config import PlannerCfg
from .interrupt import IpoptStop, checkpoint
from .robot import RobotModel

NX = 43  # per-knot variables: r(3) v(3) q(12) u(12) dt(1) qd(12)
GRAVITY = 9.81


#: Length of the NLP parameter vector: start CoM (3), contacts (12), landing CoM (3), flight-time reference (1),
#: landing joint angles (12), terrain (6: ``TERRAIN_FIELDS``).
N_PARAMS = 37
#: The terrain of a jump as the NLP sees it: ``z_lo`` everywhere, rising to ``z_hi`` on the axis-aligned rectangle
#: ``[x_lo, x_hi] x [y_lo, y_hi]`` (the footprint of the higher of the start and landing grounds), over a C2 ramp.
TERRAIN_FIELDS = ("z_lo", "z_hi", "x_lo", "x_hi", "y_lo", "y_hi")


@dataclass
class NLPParams:
    """Per-solve inputs (the NLP parameter vector, plus the start joint angles fixed through the bounds)."""

    com_start: np.ndarray  # (3,)
    q_start: np.ndarray  # (12,)
    contacts: np.ndarray  # (4,3) foot centres during stance, world frame
    com_land: np.ndarray  # (3,) CoM target at touch-down
    t_flight_ref: float
    q_land: np.ndarray  # (12,) landing posture: where the flight's joint path ends
    terrain: np.ndarray  # (6,) TERRAIN_FIELDS

    def vector(self) -> np.ndarray:
        return np.concatenate(
            [self.com_start, self.contacts.ravel(), self.com_land, [self.t_flight_ref], self.q_land, self.terrain]
        )


def min_jerk(s):
    """Minimum-jerk progress 10 s^3 - 15 s^4 + 6 s^5 (numpy or CasADi), for s in [0, 1]."""
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def flight_joint_weights(cfg: PlannerCfg) -> np.ndarray:
    """h_j (N_f,): the flight joints at knot j are ``q_to + (q_land - q_to) h_j`` (``JumpPlanner._flight_joints``).

    The flight knots sit at ``j T_f / N_f`` and the swing ends at ``flight_swing_fraction T_f``, so the weights do not
    depend on ``T_f``: constants of the NLP.
    """
    s = np.clip(np.arange(1, cfg.n_flight + 1) / (cfg.n_flight * cfg.flight_swing_fraction), 0.0, 1.0)
    return min_jerk(s)


def terrain_height(x, y, terrain, grow: float, ramp: float):
    """Ground height under (x, y) (CasADi): ``z_lo``, and ``z_hi`` on the rectangle grown by ``grow``.

    Outside the rectangle the height falls to ``z_lo`` over ``ramp`` metres (a quintic smoothstep: zero slope and
    curvature at both ends, so the rows are twice differentiable). The ramp lies outside the rectangle, so the NLP's
    terrain is never below the after-check's (``checks.ground_violation``: the landing/start ground over its
    footprint, the lower ground elsewhere).
    """
    z_lo, z_hi, x_lo, x_hi, y_lo, y_hi = (terrain[i] for i in range(6))

    def step(t):
        t = ca.fmin(ca.fmax(t, 0.0), 1.0)
        return min_jerk(t)

    def plateau(v, lo, hi):
        return step((v - (lo - grow - ramp)) / ramp) * step(((hi + grow + ramp) - v) / ramp)

    return z_lo + (z_hi - z_lo) * plateau(x, x_lo, x_hi) * plateau(y, y_lo, y_hi)


@dataclass
class NLPSolution:
    """Raw optimiser output at the stance knots (numpy arrays) and IPOPT's statistics."""

    com_pos: np.ndarray  # (N_s,3)
    com_vel: np.ndarray  # (N_s,3)
    q: np.ndarray  # (N_s,12)
    grf: np.ndarray  # (N_s,4,3) in newtons
    t_stance: float
    t_flight: float
    slack: float
    success: bool
    status: str
    iterations: int
    solve_time: float  # wall clock [s]
    cpu_time: float  # process CPU time [s] (the machine is shared: wall time is noisy)
    objective: float
    w: np.ndarray  # full decision vector (warm start for the next solve)
    lam_x: np.ndarray | None = None  # bound multipliers (with lam_g: IPOPT's warm start)
    lam_g: np.ndarray | None = None  # constraint multipliers


#: IPOPT options of the warm-start instance (``JumpNLP.warm_solver``): start from the given primal point *and*
#: multipliers, barely pushed off the bounds, with a small fixed barrier. From the primal point alone IPOPT pushes
#: it 1 % into the interior and restarts the barrier at 0.1 (19 iterations even from the exact optimum).
WARM_START_OPTIONS = {
    "ipopt.warm_start_init_point": "yes",
    "ipopt.warm_start_bound_push": 1e-6,
    "ipopt.warm_start_bound_frac": 1e-6,
    "ipopt.warm_start_slack_bound_push": 1e-6,
    "ipopt.warm_start_slack_bound_frac": 1e-6,
    "ipopt.warm_start_mult_bound_push": 1e-6,
    "ipopt.mu_strategy": "monotone",
    "ipopt.mu_init": 1e-4,
}


#: What a stop signal during the NLP's construction interrupts (``interrupt.checkpoint``'s message).
_BUILDING = "building the jump NLP"


def set_blas_threads(threads: int | None) -> bool:
    """Set the thread count of the OpenBLAS that CasADi's MUMPS factorises with; False where it cannot be set.

    The wheel's ``libcasadi-tp-openblas`` starts one thread per core. The KKT system's dense fronts are small
    (~150 rows), so a second thread buys no wall time and costs CPU time: on the 2-core machine the default jump took
    5.7 s CPU with one thread against 7.9 s with two (40-41 iterations, docs/planner.md "Speed"), and the run no
    longer depends on the core count. ``None`` leaves it alone.
    """
    if threads is None:
        return False
    try:
        lib = ctypes.CDLL(os.path.join(os.path.dirname(ca.__file__), "libcasadi-tp-openblas.so.0"))
        lib.openblas_set_num_threads(int(threads))
    except (OSError, AttributeError):  # another CasADi build (system BLAS): nothing to set
        return False
    return True


def compiled_cache_dir() -> Path:
    """Where compiled per-knot functions are kept between processes: ``$LEGGED_JUMP_NLP_CACHE`` or
    ``<repo>/.cache/nlp`` (git-ignored)."""
    from legged_jump import ROOT_DIR

    env = os.environ.get("LEGGED_JUMP_NLP_CACHE")
    return Path(env) if env else ROOT_DIR / ".cache" / "nlp"


def _compile(cmd: list[str], timeout: float) -> None:
    """Run the C compiler; raise CalledProcessError / TimeoutExpired as ``subprocess.run(check=True)`` would.

    Polled instead of waited for, so that a stop signal sent to this process only (``kill -INT``, a scheduler's
    SIGTERM; a terminal's Ctrl-C reaches the compiler too) ends the compile at once: the compiler is killed and
    ``checkpoint`` raises, instead of the build going on for the seconds one compile takes (a cold library cache
    compiles six, ~2 s CPU each)."""
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + timeout
    try:
        while True:
            try:
                _, err = proc.communicate(timeout=0.05)
                break
            except subprocess.TimeoutExpired:
                checkpoint(_BUILDING)
                if time.monotonic() > deadline:
                    raise subprocess.TimeoutExpired(cmd, timeout) from None
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    if proc.returncode:
        raise subprocess.CalledProcessError(proc.returncode, cmd, stderr=err)


def _knot_function(name: str, make, compile_c: bool, key: str = "") -> tuple[ca.Function, bool]:
    """A function of one knot, compiled to a shared library by the system C compiler if ``compile_c``; the
    virtual-machine function where compiling fails (no compiler). Returns it and whether it is compiled.
    ``make()`` returns the function's (inputs, outputs); it is only called when the library is not on disk yet (the
    symbolic derivatives are most of the work).

    The library is kept in ``compiled_cache_dir()`` under a digest of ``key`` (what the function is made from: the
    planner's source, the robot's numbers, the configuration; ``JumpNLP._compile_key``) and CasADi's version, so every
    later process loads it in milliseconds instead of compiling it again (the two momentum functions took ~2.8 s of
    each process's NLP build; CasADi's own JIT compiles in a temporary folder every time). Without a key the digest
    is the generated C source's (~0.1 s per function to generate). ``-O0``: one knot's momentum Hessian (~38k
    instructions) compiles in ~2 s CPU and ran as fast as with ``-O1`` (~12 s to compile), ~12x faster than CasADi's
    virtual machine.
    """
    checkpoint(_BUILDING)
    if not compile_c:
        return ca.Function(name, *make()), False
    fn = None
    try:
        folder = compiled_cache_dir()
        folder.mkdir(parents=True, exist_ok=True)
        tag = hashlib.sha256(f"{name}|{key}|-O0|{ca.__version__}".encode()).hexdigest()[:16] if key else None
        lib = folder / f"{name}_{tag}.so" if tag else None
        if lib is None or not lib.exists():
            fn = ca.Function(name, *make())
            checkpoint(_BUILDING)
            with tempfile.TemporaryDirectory(prefix=f".{name}.", dir=folder) as tmp:
                source = Path(tmp) / f"{name}.c"
                gen = ca.CodeGenerator(source.name, {"with_header": False})
                gen.add(fn)
                gen.generate(tmp + os.sep)
                if lib is None:
                    digest = hashlib.sha256(source.read_bytes() + b"-O0 " + ca.__version__.encode()).hexdigest()[:16]
                    lib = folder / f"{name}_{digest}.so"
                if not lib.exists():
                    built = Path(tmp) / lib.name
                    cc = os.environ.get("CC", "gcc")
                    _compile([cc, "-O0", "-fPIC", "-shared", str(source), "-o", str(built)], timeout=600.0)
                    os.replace(built, lib)  # whole or absent, even with several processes compiling at once
        return ca.external(name, str(lib)), True
    except (OSError, subprocess.SubprocessError, RuntimeError):
        checkpoint(_BUILDING)  # a terminal's Ctrl-C also stops the compiler: the stop, not a fallback build
        return (fn if fn is not None else ca.Function(name, *make())), False


def _cross(a, b):
    return ca.vertcat(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _block_sparsity(block_rows: int | None, idx: np.ndarray, n_w: int, block: ca.Sparsity) -> ca.Sparsity:
    """The sparsity of per-knot blocks placed in the NLP's matrices, in the nonzero order of their horizontal
    concatenation (what ``Function.map`` returns), so that ``sparsity_cast`` moves them into place.

    ``idx`` (m, c): the global columns of block k (ascending within and across blocks, which the knot-major layout
    gives). ``block_rows`` set: Jacobian blocks, block k in rows ``k * block_rows...`` (shape m block_rows x n_w);
    None: Hessian blocks, rows and columns both ``idx[k]`` (shape n_w x n_w).
    """
    rows, cols = [], []
    colind, row = block.colind(), block.row()
    for k in range(idx.shape[0]):
        for c in range(block.size2()):
            for rr in row[colind[c] : colind[c + 1]]:
                rows.append(k * block_rows + rr if block_rows is not None else int(idx[k, rr]))
                cols.append(int(idx[k, c]))
    shape = (idx.shape[0] * block_rows, n_w) if block_rows is not None else (n_w, n_w)
    return ca.Sparsity.triplet(*shape, rows, cols)


class JumpNLP:
    """Symbolic problem + IPOPT solver for one (robot, PlannerCfg)."""

    def __init__(self, robot: RobotModel, cfg: PlannerCfg) -> None:
        cfg.validate()
        self.robot = robot
        self.cfg = cfg
        self.n = cfg.n_stance
        self.speed_limit = float(cfg.speed_limit if cfg.speed_limit is not None else robot.speed_limit.min())
        t0 = time.perf_counter()
        self._build()
        self.build_time = time.perf_counter() - t0

    @cached_property
    def _compile_key(self) -> str:
        """What the per-knot functions are made from: this package's planner source, the robot's numbers and ground
        probes, the configuration (a change to any of them compiles new libraries; stale ones are never loaded)."""
        here = Path(__file__).resolve().parent
        src = b"".join((here / f).read_bytes() for f in ("nlp.py", "robot.py"))
        probes = [(pr.name, pr.body, pr.pos.tolist(), pr.rot.tolist(), pr.shape, pr.size.tolist(), pr.is_foot)
                  for pr in self.robot.ground_probes]
        blob = json.dumps([self.robot.fingerprint(), probes, self.cfg.to_dict()], sort_keys=True, default=str)
        return hashlib.sha256(src + blob.encode()).hexdigest()

    # ------------------------------------------------------------------ layout helpers
    @property
    def n_w(self) -> int:
        return NX * self.n + 2

    def pack(self, r, v, q, u, t_stance, t_flight, slack) -> np.ndarray:
        """Decision vector from per-knot arrays (r, v: (N,3); q, u: (N,12))."""
        dt = np.full((self.n, 1), t_stance / (self.n - 1))
        qd = np.vstack([np.diff(q, axis=0) / dt[0, 0], np.zeros((1, 12))])
        knots = np.hstack([r, v, q, u, dt, qd])  # (N, 43)
        return np.concatenate([knots.ravel(), [t_flight, slack]])

    def unpack(self, w: np.ndarray) -> dict:
        knots = np.asarray(w[: NX * self.n]).reshape(self.n, NX)
        return {
            "r": knots[:, 0:3],
            "v": knots[:, 3:6],
            "q": knots[:, 6:18],
            "u": knots[:, 18:30],
            "t_stance": float(knots[-1, 30]) * (self.n - 1),
            "qd": knots[:, 31:43],
            "t_flight": float(w[-2]),
            "slack": float(w[-1]),
        }

    # ------------------------------------------------------------------ problem
    def _build(self) -> None:
        robot, cfg, n = self.robot, self.cfg, self.n
        wts = cfg.weights
        w = ca.SX.sym("w", self.n_w)
        p = ca.SX.sym("p", N_PARAMS)
        knots = ca.reshape(w[: NX * n], NX, n)
        r, v, q, u, dts = knots[0:3, :], knots[3:6, :], knots[6:18, :], knots[18:30, :], knots[30, :]
        qd = knots[31:43, :]
        t_f, xi = w[NX * n], w[NX * n + 1]
        t_s = dts[n - 1] * (n - 1)
        com_start, contacts, com_land, t_f_ref = p[0:3], ca.reshape(p[3:15], 3, 4), p[15:18], p[18]
        q_land, terrain = p[19:31], p[31:37]
        del com_start  # fixed through the variable bounds instead (keeps the first knot out of the KKT system)

        qs = ca.SX.sym("q", 12)
        us = ca.SX.sym("u", 3, 4)
        feet = robot.feet_expr(qs)
        kin = ca.Function("kin", [qs], [ca.reshape(feet, 12, 1) - ca.repmat(robot.com_expr(qs), 4, 1)])
        qds = ca.SX.sym("qd", 12)
        ang_mom = ca.Function("L", [qs, qds], [robot.angular_momentum_expr(qs, qds)])
        dt_nom = cfg.t_stance_ref / (n - 1)
        # Each knot's leg momentum L_k enters the rows through a placeholder symbol: the rows are linear in it with
        # constant coefficients, so its first and second derivatives can be taken per knot (``_momentum_derivatives``)
        # instead of through the whole NLP's SX graph, where they were ~90 % of the Hessian's and ~70 % of the
        # Jacobian's instructions (and of the build time).
        leg_sym = ca.SX.sym("L", 3, n - 1)
        leg_l = [leg_sym[:, k] for k in range(n - 1)] if cfg.leg_momentum else []
        mom_scale = 1.0 / (robot.mass * GRAVITY * dt_nom)  # momentum rows in the units of the moment rows
        offset = np.array([0.0, 0.0, -robot.foot_radius]) if cfg.contact_point_torque else None
        tau = ca.Function("tau", [qs, us], [robot.joint_torques_expr(qs, us, offset)])
        armature = ca.DM(robot.armature) if cfg.armature_torque else ca.DM.zeros(12)
        contact_pts = contacts + (ca.repmat(ca.DM(offset), 1, 4) if offset is not None else 0)
        inv_limit = ca.DM(1.0 / (robot.torque_limit * cfg.torque_scale))

        gvec = ca.DM([0.0, 0.0, -GRAVITY])
        acc = [GRAVITY * ca.sum2(ca.reshape(u[:, k], 3, 4)) + gvec for k in range(n)]
        weight = robot.mass * GRAVITY

        g, lbg, ubg = [], [], []

        groups: list[np.ndarray] = []

        def add(expr, lo, hi, group: str = ""):
            g.append(expr)
            size = expr.shape[0]
            groups.append(np.full(size, group, dtype=object))
            lbg.append(np.broadcast_to(lo, (size,)).astype(float))
            ubg.append(np.broadcast_to(hi, (size,)).astype(float))

        cone_mu = cfg.mu * np.cos(np.pi / 8)  # apothem of the inscribed octagon
        for k in range(n):
            checkpoint(_BUILDING)
            uk = ca.reshape(u[:, k], 3, 4)
            if k < n - 1:
                # one stance dt, copied into every knot and chained: keeps the KKT matrix banded (a single T_s
                # variable would couple every dynamics constraint into one dense row/column)
                dt = dts[k]
                add(dts[k + 1] - dt, 0.0, 0.0)
                # discretised dynamics: exact for ground forces linear between knots
                add(v[:, k + 1] - v[:, k] - dt / 2 * (acc[k] + acc[k + 1]), 0.0, 0.0)
                add(r[:, k + 1] - r[:, k] - dt * v[:, k] - dt**2 / 6 * (2 * acc[k] + acc[k + 1]), 0.0, 0.0)
                # joint speed: finite differences over the stance dt define qd_k, whose bounds are the speed limit
                # (bounds are diagonal in the KKT system; two inequality rows per joint cost ~15 % more per
                # iteration)
                add(q[:, k + 1] - q[:, k] - dt * qd[:, k], 0.0, 0.0)
            if k > 0:
                # kinematics: with the trunk in its homing orientation, the feet stay on the contacts
                add(ca.repmat(r[:, k], 4, 1) + kin(q[:, k]) - ca.reshape(contacts, 12, 1), 0.0, 0.0)
            if k < n - 1:
                # about the CoM, from where the force acts (the sphere's bottom with contact_point_torque: 2 cm
                # below the centre is ~3 N m of pitch at the push's horizontal force)
                moment = sum(_cross(contact_pts[:, i] - r[:, k], uk[:, i]) for i in range(4))
                if not cfg.leg_momentum:
                    # zero net moment about the CoM (constant, zero centroidal angular momentum)
                    add(moment, 0.0, 0.0)
                elif k == 0:
                    add(moment, 0.0, 0.0)  # static start
                    add(leg_l[0] * mom_scale, 0.0, 0.0)
                else:
                    # the trunk keeps its attitude: the ground's moment about the CoM is the rate of change of the
                    # legs' angular momentum (L_k: over the interval after knot k, from its joint speeds)
                    add((leg_l[k] - leg_l[k - 1]) * mom_scale - dts[k] / dt_nom * moment, 0.0, 0.0)
                # friction cone: the regular octagon inscribed in the circle |f_xy| <= mu f_z (at most 7.6 % below
                # the exact cone, so the exact cone always holds). Linear rows keep MFCQ at f = 0, where the
                # quadratic form |f_xy|^2 <= (mu f_z)^2 loses its gradient and IPOPT needed 3-5x the iterations on
                # long jumps (forces vanish towards take-off). Then the joint torques tau = -J^T f.
                for i in range(4):
                    fx, fy, fz = uk[0, i], uk[1, i], uk[2, i]
                    e = ca.vertcat(fx, fy, (fx + fy) / np.sqrt(2), (fx - fy) / np.sqrt(2))
                    add(e - cone_mu * fz, -np.inf, 0.0, "friction cone")
                    add(e + cone_mu * fz, 0.0, np.inf, "friction cone")
                # + the rotors: armature x qdd (qdd from the chained speeds; the robot starts at rest) -- 3.4 N m on
                # the calves near lift-off, which -J^T f alone leaves to the PD. The speed difference is divided by
                # the *nominal* stance step (t_stance_ref), not the variable one: linear rows keep IPOPT at ~25 ms
                # per iteration (dividing by the variable step made each one 5x slower), and the stance duration
                # stays within a few % of its reference (regularised), so the term is off by that much (< 0.2 N m).
                qd_prev = qd[:, k - 1] if k > 0 else ca.DM.zeros(12)
                rotor = armature * (qd[:, k] - qd_prev) * ((n - 1) / cfg.t_stance_ref)
                add((tau(q[:, k], uk) * weight + rotor) * inv_limit, -1.0, 1.0, "torque limit")
        if cfg.min_total_normal_force > 0:
            # the stance carries the trunk: the four normal forces together, between the first and take-off knot
            fz_total = ca.sum1(u[2::3, 1 : n - 1]).T
            add(fz_total, cfg.min_total_normal_force, np.inf, "total normal force")
        # start: static equilibrium at the trigger
        add(ca.sum2(ca.reshape(u[:, 0], 3, 4)), np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 1.0]))
        # ballistic flight in closed form and the landing single-knot constraints
        r_to, v_to = r[:, n - 1], v[:, n - 1]
        r_td = r_to + v_to * t_f + 0.5 * gvec * t_f**2
        v_td = v_to + gvec * t_f
        add(r_td - com_land - xi, -np.inf, 0.0)
        add(r_td - com_land + xi, 0.0, np.inf)
        add(v_td[2], -np.inf, 0.0, "descending touch-down")  # touch down while descending
        if cfg.leg_momentum:
            # what the legs carry at lift-off turns the whole robot in flight once they stop: bound it
            l_max = cfg.max_takeoff_angular_momentum
            add(leg_l[n - 2], -l_max, l_max, "lift-off angular momentum")

        # cost
        inv = 1.0 / n
        j_stance = wts.force * inv * ca.sumsqr(u) + wts.force_rate * inv * ca.sumsqr(u[:, 1:] - u[:, :-1])
        if wts.support:
            j_stance = j_stance + wts.support * inv * ca.sumsqr(ca.sum1(u[2::3, : n - 1]) - 1.0)
        j_takeoff = wts.takeoff_vel * ca.sumsqr(v_to)
        s = np.arange(1, cfg.n_flight + 1) / cfg.n_flight
        arc = 0.5 * GRAVITY * t_f**2 * (s * (1 - s))  # ballistic arc height above the take-off->landing chord
        j_flight = wts.flight * 1e2 * ca.sumsqr(arc) / cfg.n_flight
        j_land = wts.land_pos * ca.sumsqr(r_td - com_land) + wts.land_vel * ca.sumsqr(v_td)
        j_t = wts.time * (((t_s - cfg.t_stance_ref) / cfg.t_stance_ref) ** 2 + ((t_f - t_f_ref) / t_f_ref) ** 2)
        q_home = ca.repmat(ca.DM(robot.q_home), 1, n)
        j_q = wts.joint * inv * ca.sumsqr(q - q_home) + wts.joint_rate * inv * ca.sumsqr(q[:, 1:] - q[:, :-1])
        j_xi = wts.slack * xi
        cost = j_stance + j_takeoff + j_flight + j_land + j_t + j_q + j_xi
        self._cost_terms = ca.Function(
            "cost_terms",
            [w, p],
            [ca.vertcat(j_stance, j_takeoff, j_flight, j_land, j_t, j_q, j_xi)],
        )

        self.n_rest = int(sum(x.size for x in lbg))  # rows before the ground rows
        g_ph = ca.vertcat(*g)  # the rows with L_k as placeholders
        checkpoint(_BUILDING)
        if cfg.leg_momentum:
            leg_true = ca.horzcat(*[ang_mom(q[:, k], qd[:, k]) for k in range(n - 1)])
            g_all = ca.substitute(g_ph, ca.vec(leg_sym), ca.vec(leg_true))
        else:
            g_all = g_ph
        self._ground = None
        self.row_groups = np.concatenate(groups)
        if cfg.ground_rows:
            checkpoint(_BUILDING)
            self._ground = self._ground_functions()
            checkpoint(_BUILDING)
            g_ground = self._ground_expr(r, q, r_to, v_to, t_f, q_land, terrain)
            g_all = ca.vertcat(g_all, g_ground)
            lo, hi = self._ground_bounds()
            lbg.append(lo)
            ubg.append(hi)
            self.row_groups = np.concatenate([self.row_groups, np.full(lo.size, "ground clearance", dtype=object)])
        self._lbg = np.concatenate(lbg)
        self._ubg = np.concatenate(ubg)
        ip = cfg.ipopt
        opts = {
            "print_time": False,
            "ipopt.print_level": ip.print_level,
            "ipopt.sb": "yes",
            "ipopt.linear_solver": "mumps",
            "ipopt.mumps_pivot_order": ip.mumps_pivot_order,
            "ipopt.mumps_scaling": ip.mumps_scaling,
            "ipopt.mumps_permuting_scaling": ip.mumps_permuting_scaling,
            "ipopt.nlp_scaling_method": ip.nlp_scaling_method,
            "ipopt.max_iter": ip.max_iter,
            "ipopt.tol": ip.tol,
            "ipopt.acceptable_tol": ip.acceptable_tol,
            "ipopt.constr_viol_tol": 1e-7,
            "ipopt.mu_strategy": ip.mu_strategy,
            "ipopt.neg_curv_test_tol": ip.neg_curv_test_tol,
            "ipopt.fast_step_computation": "yes" if ip.fast_step_computation else "no",
            # with a retry from the balanced guess (SpeedCfg) the budget is shared: half per attempt
            "ipopt.max_cpu_time": ip.max_cpu_time * (0.5 if cfg.speed.retry_balanced_guess else 1.0),
        }
        self._problem = {"x": w, "p": p, "f": cost, "g": g_all}
        self.momentum_compiled = False
        if cfg.leg_momentum and cfg.speed.structured_momentum_derivatives:
            checkpoint(_BUILDING)
            opts |= self._momentum_derivatives(w, p, cost, g_ph, leg_sym, ang_mom)
        self.n_g = int(self._lbg.size)
        # Ctrl-C / SIGTERM: IPOPT asks this after every iteration and stops once a stop signal came (interrupt.py)
        self._ipopt_stop = IpoptStop(self.n_w, self.n_g, N_PARAMS)
        opts["iteration_callback"] = self._ipopt_stop
        self._opts = opts
        self._solver = None  # made on first use (``solver``): a warm-started process may never need it
        checkpoint(_BUILDING)

    # ------------------------------------------------------------------ bodies above the terrain
    def _ground_functions(self) -> dict:
        """Per-knot functions of the ground rows (``RobotModel.ground_probes``), with their first and second derivatives.

        Every collision geom above the terrain at every stance and flight knot: stance knots 1... (knot 0 is the
        fixed start) hold the trunk's lowest corners and the thigh and calf ends (the feet stand on their contacts:
        kinematic rows); flight knots 1..N_f hold the same plus the feet, with the trunk from the closed-form ballistic
        CoM and the joints on the record's minimum-jerk path from the take-off angles to the landing posture
        (``flight_joint_weights``): the very samples ``checks.ground_violation`` later judges. Each row is
        ``z_low - terrain(x, y)`` with lower bound ``ground_clearance`` for the bodies, 0 for the feet, which leave and
        meet the ground (at the touch-down knot the landing rows put them on the landing ground: lower bound -1 m,
        inactive). Without these rows the NLP only bounded the CoM height: a sideways jump of 0.35 m put a thigh
        12 mm into the start ground, a 0.12 m platform a front foot 8 mm into the landing one.

        A stance knot's rows depend on z = (r_k, q_k) (15), a flight knot's on the take-off state z = (r, v, q at the
        last stance knot, T_f) (19): derivatives per knot and mapped, as for the legs' momentum (the same rows
        differentiated through the whole SX graph took the build from ~5 to ~31 s CPU).
        """
        robot, cfg = self.robot, self.cfg
        probes = robot.ground_probes
        qs = ca.SX.sym("q", 12)
        z_rel, xy_rel = robot.ground_probe_expr(qs)
        com_rel = robot.com_expr(qs)
        terrain = ca.SX.sym("terrain", 6)
        ramp = cfg.ground_ramp

        def heights(com, feet: bool):
            base = com - com_rel
            out = []
            for i, pr in enumerate(probes):
                if pr.is_foot and not feet:
                    continue
                x, y = base[0] + xy_rel[0, i], base[1] + xy_rel[1, i]
                out.append(base[2] + z_rel[i] - terrain_height(x, y, terrain, pr.radius, ramp))
            return ca.vertcat(*out)

        r = ca.SX.sym("r", 3)
        zs = ca.vertcat(r, qs)
        rows_s = heights(r, feet=False)
        stance = ca.Function("ground_stance", [zs, terrain], [rows_s])
        # flight: z = (r_to, v_to, q_to, T_f); the joints q = q_to + (q_land - q_to) h at flight time frac * T_f
        r_to, v_to, q_to, t_f = ca.SX.sym("r", 3), ca.SX.sym("v", 3), ca.SX.sym("q_to", 12), ca.SX.sym("t_f")
        q_land, h, frac = ca.SX.sym("q_land", 12), ca.SX.sym("h"), ca.SX.sym("frac")
        zf = ca.vertcat(r_to, v_to, q_to, t_f)
        tau = frac * t_f
        com = r_to + v_to * tau + 0.5 * ca.DM([0.0, 0.0, -GRAVITY]) * tau**2
        rows_f = ca.substitute(heights(com, feet=True), qs, q_to + (q_land - q_to) * h)
        flight = ca.Function("ground_flight", [zf, q_land, terrain, h, frac], [rows_f])
        mu_s, mu_f = ca.SX.sym("mu", rows_s.shape[0]), ca.SX.sym("mu", rows_f.shape[0])
        cc, key = self.cfg.speed.compile_momentum, self._compile_key
        fins = [zf, q_land, terrain, h, frac]
        derivs = {
            "stance_jac": _knot_function(
                "gs_jac", lambda: ([zs, terrain], [ca.densify(ca.jacobian(rows_s, zs))]), cc, key
            ),
            "stance_hess": _knot_function(
                "gs_hess", lambda: ([zs, terrain, mu_s], [ca.triu(ca.hessian(ca.dot(mu_s, rows_s), zs)[0])]), cc, key
            ),
            "flight_jac_t": _knot_function(
                "gf_jac", lambda: (fins, [ca.densify(ca.jacobian(rows_f, zf)).T]), cc, key
            ),
            "flight_hess": _knot_function(
                "gf_hess", lambda: ([*fins, mu_f], [ca.triu(ca.hessian(ca.dot(mu_f, rows_f), zf)[0])]), cc, key
            ),
        }
        self.ground_compiled = all(c for _, c in derivs.values())
        return {
            "stance": stance,
            "flight": flight,
            **{k: f for k, (f, _) in derivs.items()},
            "n_stance_rows": int(rows_s.shape[0]),
            "n_flight_rows": int(rows_f.shape[0]),
            "feet": np.array([pr.is_foot for pr in probes]),
        }

    def ground_knots(self) -> tuple[np.ndarray, np.ndarray]:
        """The stance knots (1..N_s-1) and flight knots (0-based: knot j is at (j+1) T_f / N_f) with ground rows:
        every ``ground_knot_stride``-th one and the last of each phase.

        Between two such knots a body path bends by at most ~a dt^2 / 8 below their chord (0.1 mm for a stride of 2
        at 20 m/s^2), far inside the after-check's 1 mm tolerance; every row costs IPOPT time.
        """
        n, n_f, st = self.n, self.cfg.n_flight, self.cfg.ground_knot_stride
        stance = np.array([k for k in range(1, n) if k % st == 0 or k == n - 1])
        flight = np.array([j for j in range(n_f) if (j + 1) % st == 0 or j == n_f - 1])
        return stance, flight

    def _flight_knot_inputs(self) -> tuple[np.ndarray, np.ndarray]:
        """Per flight knot with ground rows: the joint-path weight h_j and the fraction of T_f at which it lies."""
        flight = self.ground_knots()[1]
        return flight_joint_weights(self.cfg)[flight], (flight + 1) / self.cfg.n_flight

    def _ground_index(self) -> tuple[np.ndarray, np.ndarray]:
        """Columns of w: z of each stance knot with ground rows (m, 15) and the flight rows' z (19,)."""
        n = self.n
        local_s = np.r_[0:3, 6:18]
        idx_s = (NX * self.ground_knots()[0][:, None] + local_s[None, :]).astype(int)
        idx_f = np.r_[NX * (n - 1) + np.arange(18), NX * n].astype(int)
        return idx_s, idx_f

    def _ground_expr(self, r, q, r_to, v_to, t_f, q_land, terrain):
        """The ground rows as one SX column (their values; the derivatives come from ``_ground_derivatives``)."""
        gf = self._ground
        rows = [gf["stance"](ca.vertcat(r[:, k], q[:, k]), terrain) for k in self.ground_knots()[0]]
        zf = ca.vertcat(r_to, v_to, q[:, self.n - 1], t_f)
        for h, frac in zip(*self._flight_knot_inputs(), strict=True):
            rows.append(gf["flight"](zf, q_land, terrain, float(h), float(frac)))
        return ca.vertcat(*rows)

    def _ground_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        gf, cfg = self._ground, self.cfg
        feet = gf["feet"]
        stance_knots, flight_knots = self.ground_knots()
        body = np.full(int((~feet).sum()), cfg.ground_clearance)
        lo_s = np.tile(body, stance_knots.size)
        flight = np.where(feet, 0.0, cfg.ground_clearance)
        lo_f = np.tile(flight, (flight_knots.size, 1))
        lo_f[-1, feet] = -1.0  # touch-down: the landing rows place the feet (within the slack)
        lo = np.concatenate([lo_s, lo_f.ravel()])
        return lo, np.full(lo.size, np.inf)

    def _ground_derivatives(self, xs, ps, lam_ground) -> tuple:
        """MX Jacobian rows (n_ground, n_w) and Lagrangian Hessian part (n_w, n_w, upper triangle) of the ground rows."""
        gf, n = self._ground, self.n
        stance_knots, flight_knots = self.ground_knots()
        m, n_f = stance_knots.size, flight_knots.size
        idx_s, idx_f = self._ground_index()
        rs, rf = gf["n_stance_rows"], gf["n_flight_rows"]
        knots = ca.reshape(xs[: NX * n], NX, n)
        cols = stance_knots.tolist()
        zs = ca.vertcat(knots[0:3, cols], knots[6:18, cols])  # (15, m)
        zf = ca.vertcat(knots[0:18, n - 1], xs[NX * n])
        q_land, terrain = ps[19:31], ps[31:37]
        h, frac = (ca.DM(a).T for a in self._flight_knot_inputs())
        # Jacobian: stance blocks (block diagonal), then the flight rows (dense in the 19 take-off columns)
        js = gf["stance_jac"].map(m, [False, True], [False])(zs, terrain)
        js_sp = _block_sparsity(rs, idx_s, self.n_w, ca.Sparsity.dense(rs, 15))
        jf = gf["flight_jac_t"].map(n_f, [True, True, True, False, False], [False])(zf, q_land, terrain, h, frac)
        rows = np.repeat(np.arange(rf * n_f), 19).reshape(-1, 19)
        jf_sp = ca.Sparsity.triplet(
            rf * n_f, self.n_w, rows.T.ravel().tolist(), np.repeat(idx_f, rf * n_f).tolist()
        )
        jac = ca.vertcat(ca.sparsity_cast(js, js_sp), ca.sparsity_cast(jf.T, jf_sp))
        # Hessian: stance blocks, plus one 19 x 19 block summed over the flight knots
        mu_s = ca.reshape(lam_ground[: rs * m], rs, m)
        mu_f = ca.reshape(lam_ground[rs * m :], rf, n_f)
        hs_fn = gf["stance_hess"]
        hs = hs_fn.map(m, [False, True, False], [False])(zs, terrain, mu_s)
        hs_sp = _block_sparsity(None, idx_s, self.n_w, hs_fn.sparsity_out(0))
        hf_fn = gf["flight_hess"]
        hf = hf_fn.map(n_f, [True, True, True, False, False, False], [True])(zf, q_land, terrain, h, frac, mu_f)
        hf_sp = _block_sparsity(None, idx_f[None, :], self.n_w, hf_fn.sparsity_out(0))
        hess = ca.sparsity_cast(hs, hs_sp) + ca.sparsity_cast(hf, hf_sp)
        return jac, hess

    def _momentum_derivatives(self, w, p, cost, g_ph, leg_sym, ang_mom: ca.Function) -> dict:
        """IPOPT's constraint Jacobian and Lagrangian Hessian with the legs' momentum differentiated per knot.

        ``g_ph`` holds each knot's momentum as the placeholder ``leg_sym[:, k]`` (rows linear in it, constant
        coefficients ``C``), so with z_k = (q_k, qd_k) and the true L_k(z_k):

            dg/dw       = dg_ph/dw + C blockdiag(dL_k/dz_k)
            hess(lagr.) = hess(f + lam' g_ph) + blockdiag(hess_z_k(mu_k' L_k)),  mu = C' lam

        The per-knot parts are one small function of one knot (``3 x 24`` Jacobian, ``24 x 24`` Hessian), compiled
        with the system C compiler where one is found (``SpeedCfg.compile_momentum``: ~12x faster than CasADi's
        virtual machine) and mapped over the knots; the rest stays SX. Same numbers as differentiating the whole
        SX graph, to rounding. Returns the nlpsol options ``jac_g``, ``hess_lag`` (and ``grad_f``).
        """
        n, n_g, n_rest = self.n, int(self._lbg.size), self.n_rest
        m = n - 1  # knots with a momentum (the take-off knot has no interval after it)
        zero_l = ca.substitute(g_ph, ca.vec(leg_sym), ca.SX.zeros(3 * m))
        coeff = ca.sparsify(ca.evalf(ca.jacobian(g_ph, ca.vec(leg_sym))))  # C: constant, (n_rest, 3m)
        lam_f, lam_g = ca.SX.sym("lam_f"), ca.SX.sym("lam_g", n_rest)
        jac_rest = ca.Function("jac_rest", [w, p], [ca.jacobian(zero_l, w)])
        checkpoint(_BUILDING)
        hess_rest = ca.Function(
            "hess_rest", [w, p, lam_f, lam_g], [ca.triu(ca.hessian(lam_f * cost + ca.dot(lam_g, zero_l), w)[0])]
        )
        # one knot: z = (q, qd), the momentum's Jacobian and its weighted Hessian (upper triangle)
        qz, qdz, mu = ca.SX.sym("q", 12), ca.SX.sym("qd", 12), ca.SX.sym("mu", 3)
        z = ca.vertcat(qz, qdz)
        l_k = ang_mom(qz, qdz)
        compile_c = self.cfg.speed.compile_momentum
        key = self._compile_key
        knot_jac, c1 = _knot_function(
            "mom_jac", lambda: ([qz, qdz], [ca.densify(ca.jacobian(l_k, z))]), compile_c, key
        )
        knot_hess, c2 = _knot_function(
            "mom_hess", lambda: ([qz, qdz, mu], [ca.triu(ca.hessian(ca.dot(mu, l_k), z)[0])]), compile_c, key
        )
        self.momentum_compiled = c1 and c2
        # global index of each knot's z: q at columns 6..17 and qd at 31..42 of the knot's block (ascending in z)
        local = np.r_[6:18, 31:43]
        gidx = (NX * np.arange(m)[:, None] + local[None, :]).astype(int)  # (m, 24)
        jsp = ca.Sparsity.dense(3, 24)
        hsp = knot_hess.sparsity_out(0)
        rows, cols = [], []
        for k in range(m):  # column-major enumeration of each block = the mapped output's nonzero order
            for kk, (lo, hi) in enumerate(zip(jsp.colind()[:-1], jsp.colind()[1:], strict=True)):
                rows += [3 * k + r for r in jsp.row()[lo:hi]]
                cols += [int(gidx[k, kk])] * (hi - lo)
        bd_sp = ca.Sparsity.triplet(3 * m, self.n_w, rows, cols)
        rows, cols = [], []
        h_rows, h_colind = hsp.row(), hsp.colind()
        for k in range(m):
            for kk in range(24):
                rows += [int(gidx[k, r]) for r in h_rows[h_colind[kk] : h_colind[kk + 1]]]
                cols += [int(gidx[k, kk])] * (h_colind[kk + 1] - h_colind[kk])
        hb_sp = ca.Sparsity.triplet(self.n_w, self.n_w, rows, cols)
        assert bd_sp.nnz() == 72 * m and hb_sp.nnz() == hsp.nnz() * m

        xs, ps = ca.MX.sym("x", self.n_w), ca.MX.sym("p", p.shape[0])
        lfs, lgs = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", n_g)
        knots = ca.reshape(xs[: NX * n], NX, n)
        qs, qds = knots[6:18, :m], knots[31:43, :m]
        cmx = ca.DM(coeff)
        bd = ca.sparsity_cast(knot_jac.map(m)(qs, qds), bd_sp)  # (3m, n_w) block diagonal
        jac = jac_rest(xs, ps) + ca.mtimes(cmx, bd)
        lg_rest = lgs[:n_rest]
        mus = ca.reshape(ca.mtimes(cmx.T, lg_rest), 3, m)
        hb = ca.sparsity_cast(knot_hess.map(m)(qs, qds, mus), hb_sp)
        hess = hess_rest(xs, ps, lfs, lg_rest) + hb
        checkpoint(_BUILDING)
        if self._ground is not None:
            jac_ground, hess_ground = self._ground_derivatives(xs, ps, lgs[n_rest:])
            jac = ca.vertcat(jac, jac_ground)
            hess = hess + hess_ground
        g_fn = ca.Function("g", [w, p], [self._problem["g"]])
        jac_g = ca.Function("nlp_jac_g", [xs, ps], [g_fn(xs, ps), jac], ["x", "p"], ["g", "jac_g_x"])
        hess_lag = ca.Function(
            "nlp_hess_l", [xs, ps, lfs, lgs], [hess], ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"]
        )
        # the objective's gradient from the cost alone: nlpsol would derive it from the whole oracle (f and g), ~0.6 s
        # CPU of each IPOPT instance's construction; the same numbers (the 0.8 m plan is identical to the bit)
        grad_f = ca.Function("nlp_grad_f", [w, p], [cost, ca.gradient(cost, w)], ["x", "p"], ["f", "grad_f_x"])
        return {"jac_g": jac_g, "hess_lag": hess_lag, "grad_f": grad_f}

    def make_solver(self, extra: dict | None = None):
        """An IPOPT instance of this problem, with ``extra`` nlpsol/IPOPT options on top of the configured ones
        (one ``checkpoint`` before and after nlpsol's construction, ~1.5-2.5 s of C++ that cannot be stopped)."""
        checkpoint(_BUILDING)
        solver = ca.nlpsol("jump", "ipopt", self._oracle(), self._opts | (extra or {}))
        checkpoint(_BUILDING)
        return solver

    def _oracle(self):
        """What nlpsol is built from. With the structured derivatives (which bring their own Jacobian, Hessian and
        objective gradient) an MX function calling the SX objective and the SX constraints separately: nlpsol then
        derives nothing from the whole graph, and its construction takes 1.5 s instead of 2.7 s CPU (3.3 s without
        the own gradient); the values are the same operations, so the 0.8 m plan is identical to the bit."""
        if not (self.cfg.leg_momentum and self.cfg.speed.structured_momentum_derivatives):
            return self._problem
        if getattr(self, "_oracle_fn", None) is None:
            pr = self._problem
            f_fn = ca.Function("f_sx", [pr["x"], pr["p"]], [pr["f"]])
            g_fn = ca.Function("g_sx", [pr["x"], pr["p"]], [pr["g"]])
            x, p = ca.MX.sym("x", pr["x"].shape[0]), ca.MX.sym("p", pr["p"].shape[0])
            self._oracle_fn = ca.Function("nlp", [x, p], [f_fn(x, p), g_fn(x, p)], ["x", "p"], ["f", "g"])
        return self._oracle_fn

    def bounds(self, params: NLPParams) -> tuple[np.ndarray, np.ndarray]:
        """Variable bounds; the first knot (homing at rest) and the take-off forces (zero) are fixed here."""
        robot, cfg, n = self.robot, self.cfg, self.n
        inf = np.inf
        umax = 5.0  # body weights per foot: far above anything the torque limits allow
        dt_lo, dt_hi = (b / (n - 1) for b in cfg.t_stance_bounds)
        w_max = [self.speed_limit] * 12
        lo_knot = np.concatenate(
            [[-inf, -inf, cfg.min_com_height], [-10.0] * 3, robot.q_lower, [-umax, -umax, 0.0] * 4, [dt_lo], -np.array(w_max)]
        )
        hi_knot = np.concatenate([[inf, inf, inf], [10.0] * 3, robot.q_upper, [umax, umax, umax] * 4, [dt_hi], w_max])
        lo = np.tile(lo_knot, (n, 1))
        hi = np.tile(hi_knot, (n, 1))
        for arr in (lo, hi):
            arr[0, 0:3] = params.com_start
            arr[0, 3:6] = 0.0
            arr[0, 6:18] = params.q_start
            arr[n - 1, 31:43] = 0.0  # unused joint speed after the last knot
            arr[n - 1, 18:30] = 0.0  # the feet lift off together: no force at the take-off knot
        lo[n - 1, 5] = cfg.min_takeoff_vz
        lo[1 : n - 1, 20:30:3] = cfg.min_normal_force
        lbx = np.concatenate([lo.ravel(), [cfg.t_flight_bounds[0], 0.0]])
        ubx = np.concatenate([hi.ravel(), [cfg.t_flight_bounds[1], np.inf]])  # xi is checked after the solve
        return lbx, ubx

    @property
    def solver(self):
        """The IPOPT instance for solves from a guess without multipliers (made on first use: CasADi's nlpsol
        construction is ~2.5 s of the build, and a process that only warm-starts needs the other instance)."""
        if self._solver is None:
            self._solver = self.make_solver()
        return self._solver

    @solver.setter
    def solver(self, value) -> None:
        self._solver = value

    @property
    def warm_solver(self):
        """The IPOPT instance for warm starts (``WARM_START_OPTIONS``), made on first use (~1-2 s: CasADi derives
        the objective's gradient again; the constraint derivatives are shared)."""
        if getattr(self, "_warm_solver", None) is None:
            self._warm_solver = self.make_solver(WARM_START_OPTIONS)
        return self._warm_solver

    def solve(
        self, params: NLPParams, w0: np.ndarray, lam_x0: np.ndarray | None = None, lam_g0: np.ndarray | None = None
    ) -> NLPSolution:
        """Run IPOPT from ``w0`` and unpack the result (no exception on failure: check ``success``).

        With multipliers (``lam_x0``, ``lam_g0``: a previous solution's, same layout) the warm-start instance runs.
        """
        lbx, ubx = self.bounds(params)
        w0 = np.clip(w0, lbx, ubx)
        set_blas_threads(self.cfg.speed.blas_threads)
        warm = lam_x0 is not None and lam_g0 is not None
        solver = self.warm_solver if warm else self.solver
        extra = {"lam_x0": lam_x0, "lam_g0": lam_g0} if warm else {}
        t0, c0 = time.perf_counter(), time.process_time()
        res = solver(x0=w0, p=params.vector(), lbx=lbx, ubx=ubx, lbg=self._lbg, ubg=self._ubg, **extra)
        elapsed, cpu = time.perf_counter() - t0, time.process_time() - c0
        stats = solver.stats()
        w = np.asarray(res["x"]).ravel()
        parts = self.unpack(w)
        weight = self.robot.mass * GRAVITY
        return NLPSolution(
            com_pos=parts["r"],
            com_vel=parts["v"],
            q=parts["q"],
            grf=parts["u"].reshape(self.n, 4, 3) * weight,
            t_stance=parts["t_stance"],
            t_flight=parts["t_flight"],
            slack=parts["slack"],
            success=bool(stats.get("success", False)),
            status=str(stats.get("return_status", "unknown")),
            iterations=int(stats.get("iter_count", -1)),
            solve_time=elapsed,
            cpu_time=cpu,
            objective=float(res["f"]),
            w=w,
            lam_x=np.asarray(res["lam_x"]).ravel(),
            lam_g=np.asarray(res["lam_g"]).ravel(),
        )

    def active_limits(self, sol: NLPSolution, params: NLPParams, tol: float = 1e-5) -> dict[str, int]:
        """The physical limits a solution presses against: how many rows or variables sit at each kind of bound.

        Why a target is out of reach: at the closest jump the robot can make, what holds it back (the joint speed
        limit, the torque limit, the friction cone, the flight-time bound, ...). Counted on the primal values,
        within ``tol`` of a finite bound (rows and variables are scaled to order 1: body weights, radians, m).
        """
        out: dict[str, int] = {}
        if getattr(self, "_g_fn", None) is None:
            self._g_fn = ca.Function("g_eval", [self._problem["x"], self._problem["p"]], [self._problem["g"]])
        g = np.asarray(self._g_fn(sol.w, params.vector())).ravel()
        ineq = self._lbg < self._ubg
        hit = ineq & ((np.isfinite(self._lbg) & (g - self._lbg < tol)) | (np.isfinite(self._ubg) & (self._ubg - g < tol)))
        for name in self.row_groups[hit]:
            if name:
                out[name] = out.get(name, 0) + 1
        lbx, ubx = self.bounds(params)
        labels = self.variable_groups()
        free = lbx < ubx
        at = free & ((np.isfinite(lbx) & (sol.w - lbx < tol)) | (np.isfinite(ubx) & (ubx - sol.w < tol)))
        for name in labels[at]:
            if name:
                out[name] = out.get(name, 0) + 1
        return out

    def variable_groups(self) -> np.ndarray:
        """A label per decision variable for ``active_limits`` (empty: bounds that say nothing physical)."""
        knot = np.array(
            [""] * 2 + ["lowest CoM height"] + [""] * 3 + ["joint range"] * 12 + ["least normal force"] * 12
            + ["stance duration"] + ["joint speed limit"] * 12,
            dtype=object,
        )
        return np.concatenate([np.tile(knot, self.n), np.array(["flight duration", ""], dtype=object)])

    def cost_terms(self, w: np.ndarray, params: NLPParams) -> dict[str, float]:
        """The seven cost terms at ``w`` (for the metadata and for tuning)."""
        vals = np.asarray(self._cost_terms(w, params.vector())).ravel()
        names = ("stance", "takeoff", "flight", "land", "t", "q", "xi")
        return {k: float(x) for k, x in zip(names, vals, strict=True)}
