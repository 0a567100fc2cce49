"""Physics checks of planned jumps: the plans must be right for the robot that MuJoCo simulates.

Every check uses an independent route to the quantity: an RK4 integration of the centroidal dynamics, MuJoCo's own
forward kinematics and site Jacobians, closed-form ballistics. Plans are solved once per module (one shared NLP).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from legged_jump.planning import (
    InfeasibleJumpError,
    IpoptCfg,
    JumpPlanner,
    JumpReference,
    JumpTarget,
    PlannerCfg,
    default_robot,
    plan_jump,
)
from legged_jump.planning.__main__ import main as cli_main

G = np.array([0.0, 0.0, -9.81])

TARGETS = {
    "forward_0.3": JumpTarget(distance=0.3),
    "forward_0.5": JumpTarget(distance=0.5),
    "forward_0.8": JumpTarget(distance=0.8),
    "forward_1.0": JumpTarget(distance=1.0),
    "lateral_0.3": JumpTarget(distance=0.0, lateral=0.3),
    "diagonal": JumpTarget(distance=0.5, lateral=-0.3),
    "platform_up_0.1": JumpTarget(distance=0.6, height=0.1),
    "platform_down_0.1": JumpTarget(distance=0.6, height=-0.1),
    "narrow": JumpTarget(distance=0.8, landing="narrow"),
    "wide": JumpTarget(distance=0.8, landing="wide"),
    # issue 23: across the envelope map (benchmarks/planner_envelope.py), edges included. The two kinds of target
    # the after-check refused before the NLP kept every body above the terrain (Below_Ground):
    "lateral_0.4": JumpTarget(distance=0.0, lateral=0.4),  # a thigh was 12 mm into the start ground at 0.35 m
    "platform_up_0.15": JumpTarget(distance=0.6, height=0.15),  # a front foot 8 mm into the platform at 0.12 m
    "in_place": JumpTarget(distance=0.0),  # the map's corner: straight up and down
    "far_diagonal": JumpTarget(distance=1.0, lateral=-0.2),  # the last solved column before 1.2 m (out of reach)
    # the full map's other edges (session 19): its far corner down a drop, its sideways edge, its highest platform
    "drop_far": JumpTarget(distance=1.2, height=-0.2),  # 1.2 m solves only down a drop (flat: out of reach)
    "drop_wide": JumpTarget(distance=0.4, lateral=-0.6, height=-0.2),  # 0.6 m sideways solves only down a drop
    "platform_up_0.25": JumpTarget(distance=0.7, height=0.25),  # the map's top: 0.5-0.8 m straight ahead solve
}


@pytest.fixture(scope="module")
def robot():
    return default_robot()


@pytest.fixture(scope="module")
def planner():
    return JumpPlanner(PlannerCfg())


#: Targets the planner does not solve today, with why (the tests below xfail on them). Empty since the retry from
#: the balanced guess (SpeedCfg), and since IPOPT's inertia-free curvature test (IpoptCfg.neg_curv_test_tol) every
#: one solves from the analytic guess (the 0.6 m platform-up jump used to diverge from it and need the retry).
KNOWN_UNSOLVED: dict[str, str] = {}


@pytest.fixture(scope="module")
def plans(planner) -> dict[str, JumpReference]:
    out = {}
    for name, target in TARGETS.items():
        try:
            out[name] = planner.solve(target)
        except InfeasibleJumpError:
            if name not in KNOWN_UNSOLVED:
                raise
    return out


@pytest.fixture(params=list(TARGETS))
def plan(request, plans) -> tuple[str, JumpReference]:
    if request.param not in plans:
        pytest.xfail(f"{request.param}: {KNOWN_UNSOLVED[request.param]}")
    return request.param, plans[request.param]


def _mj_state(robot, base_pos, q, data=None):
    """MuJoCo data at the trunk position ``base_pos`` (homing orientation) and joint angles ``q``."""
    data = mujoco.MjData(robot.model) if data is None else data
    data.qpos[:3] = base_pos
    data.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
    data.qpos[robot.qpos_adr] = q
    mujoco.mj_forward(robot.model, data)
    return data


def test_all_targets_solve(plans):
    assert set(plans) >= set(TARGETS) - set(KNOWN_UNSOLVED)
    for name, ref in plans.items():
        assert ref.meta["solver"]["success"], name
        assert ref.meta["solver"]["status"] == "Solve_Succeeded", name


def test_forces_integrate_to_the_planned_com_path(plan):
    """RK4 on m r'' = sum f + m g with the planned forces (linear between knots) reproduces the stance CoM path."""
    _, ref = plan
    k = ref.knots
    t, grf = k["stance_t"], k["stance_grf"]
    mass = ref.meta["robot"]["mass"]
    acc = grf.sum(axis=1) / mass + G

    def a_at(tt):
        return np.array([np.interp(tt, t, acc[:, j]) for j in range(3)])

    r, v = k["stance_com_pos"][0].copy(), k["stance_com_vel"][0].copy()
    assert np.allclose(v, 0.0)
    r_out, v_out = [r.copy()], [v.copy()]
    for i in range(len(t) - 1):
        h = (t[i + 1] - t[i]) / 4
        for sub in range(4):
            t0 = t[i] + sub * h
            k1v, k1r = a_at(t0), v
            k2v, k2r = a_at(t0 + h / 2), v + h / 2 * k1v
            k3v, k3r = a_at(t0 + h / 2), v + h / 2 * k2v
            k4v, k4r = a_at(t0 + h), v + h * k3v
            r = r + h / 6 * (k1r + 2 * k2r + 2 * k3r + k4r)
            v = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        r_out.append(r.copy())
        v_out.append(v.copy())
    assert np.max(np.abs(np.array(r_out) - k["stance_com_pos"])) < 1e-5
    assert np.max(np.abs(np.array(v_out) - k["stance_com_vel"])) < 1e-4


def test_ground_moment_balances_the_legs_momentum(plan, robot):
    """The trunk keeps its attitude: over every stance interval the ground forces' moment about the CoM (applied at
    the contact points, a foot radius below the foot centres) changes the whole robot's angular momentum exactly as
    the legs' motion does, by MuJoCo's multibody value (``subtree_angmom`` with the trunk level and the interval's
    joint speeds); and at lift-off what the legs carry is within PlannerCfg.max_takeoff_angular_momentum."""
    _, ref = plan
    k = ref.knots
    t, q = k["stance_t"], k["stance_q"]
    dt = t[1] - t[0]
    qd = np.diff(q, axis=0) / dt
    data = mujoco.MjData(robot.model)
    mom = []
    for j in range(len(t) - 1):
        _mj_state(robot, k["stance_com_pos"][j] - robot.com_rel(q[j]), q[j], data)
        data.qvel[:] = 0.0
        data.qvel[robot.dof_adr] = qd[j]
        mujoco.mj_forward(robot.model, data)
        mujoco.mj_subtreeVel(robot.model, data)
        mom.append(data.subtree_angmom[robot.trunk_body_id].copy())  # about the CoM
    mom = np.array(mom)
    points = k["stance_contacts"] - np.array([0.0, 0.0, robot.foot_radius])
    arm = points[None] - k["stance_com_pos"][:, None, :]
    moment = np.cross(arm, k["stance_grf"]).sum(axis=1)
    np.testing.assert_allclose(mom[0], 0.0, atol=1e-5)
    np.testing.assert_allclose(mom[1:] - mom[:-1], dt * moment[1 : len(t) - 1], atol=1e-5)  # kg m^2/s
    assert np.all(np.abs(mom[-1]) <= PlannerCfg().max_takeoff_angular_momentum + 1e-6), mom[-1]


def test_friction_cone_and_unilateral(plan):
    _, ref = plan
    grf = ref.knots["stance_grf"]
    mu = ref.meta["cfg"]["mu"]
    weight = ref.meta["robot"]["mass"] * 9.81
    # the NLP's forces are in body weights and IPOPT holds its rows to constr_viol_tol = 1e-7 of them (~1e-5 N):
    # the 0.6 m sideways drop's octagon row sits 1.1e-6 N outside at one knot
    tol = 1e-7 * weight
    assert np.all(grf[..., 2] >= -tol)
    assert np.all(np.linalg.norm(grf[..., :2], axis=-1) <= mu * grf[..., 2] + tol)
    # the feet stay loaded until take-off (no free-fall phase in stance), and lift off with zero force
    assert np.all(
        grf[1:-1, :, 2] >= ref.meta["cfg"]["min_normal_force"] * weight - 1e-5
    )  # IPOPT relaxes bounds by 1e-8
    assert np.all(grf[-1] == 0.0)


def test_torques_within_limits_by_mujoco_jacobian(plan, robot):
    """tau = -J^T f with MuJoCo's site Jacobian at the planned configuration, within the actuator range."""
    _, ref = plan
    k = ref.knots
    limit = robot.model.actuator_forcerange[:, 1].min()
    jacp = np.zeros((3, robot.model.nv))
    data = mujoco.MjData(robot.model)
    for j in range(len(k["stance_t"])):
        base = k["stance_com_pos"][j] - robot.com_rel(k["stance_q"][j])
        _mj_state(robot, base, k["stance_q"][j], data)
        tau = np.zeros(12)
        for leg, sid in enumerate(robot.foot_site_ids):
            mujoco.mj_jacSite(robot.model, data, jacp, None, sid)
            cols = robot.dof_adr[3 * leg : 3 * leg + 3]
            tau[3 * leg : 3 * leg + 3] = -jacp[:, cols].T @ k["stance_grf"][j, leg]
        assert np.all(np.abs(tau) <= limit + 1e-6), (j, tau)
        np.testing.assert_allclose(tau, k["stance_tau"][j], atol=1e-6)


def test_feet_on_contacts_by_mujoco_kinematics(plan, robot):
    """MuJoCo FK of (base, q) keeps the feet on the contact points in stance (<= 1 mm) and reproduces the record's
    feet and whole-body CoM everywhere."""
    _, ref = plan
    contacts = ref.knots["stance_contacts"]
    n_s = len(ref.knots["stance_t"])
    data = mujoco.MjData(robot.model)
    for j in range(ref.num_samples):
        _mj_state(robot, ref.base_pos[j], ref.joint_pos[j], data)
        feet = data.site_xpos[list(robot.foot_site_ids)]
        assert np.max(np.abs(feet - ref.foot_pos[j])) < 1e-9
        assert np.max(np.abs(data.subtree_com[robot.trunk_body_id] - ref.com_pos[j])) < 1e-9
        if j < n_s:
            assert np.max(np.linalg.norm(feet - contacts, axis=1)) <= 1e-3
    # the stance feet stand on flat ground (foot-sphere centres one radius up)
    assert np.allclose(contacts[:, 2], robot.foot_radius, atol=1e-9)


def test_joint_limits_and_speeds(plan, robot):
    _, ref = plan
    q = ref.joint_pos
    assert np.all(q >= robot.q_lower - 1e-7) and np.all(q <= robot.q_upper + 1e-7)
    k = ref.knots
    qd = np.diff(k["stance_q"], axis=0) / np.diff(k["stance_t"])[:, None]
    assert np.max(np.abs(qd)) <= 21.0 + 1e-5
    qd_all = np.diff(q, axis=0) / np.diff(ref.t)[:, None]
    assert np.max(np.abs(qd_all)) <= 21.0 + 1e-5


def test_start_pose_is_homing(plan, robot):
    _, ref = plan
    np.testing.assert_allclose(ref.base_pos[0], [0.0, 0.0, 0.27], atol=1e-9)
    np.testing.assert_allclose(ref.com_vel[0], 0.0, atol=1e-9)
    np.testing.assert_allclose(ref.joint_pos[0], robot.q_home, atol=1e-3)
    np.testing.assert_allclose(ref.base_quat, np.tile([1.0, 0.0, 0.0, 0.0], (ref.num_samples, 1)))
    # static equilibrium at the trigger
    np.testing.assert_allclose(ref.grf[0].sum(axis=0), [0.0, 0.0, robot.mass * 9.81], atol=1e-5)


def test_lands_on_target(plan):
    """CoM at touch-down within 1 cm of the target; trunk displaced by the requested (distance, lateral, height)."""
    name, ref = plan
    target = TARGETS[name]
    i_td = int(np.searchsorted(ref.t, ref.t_touchdown - 1e-9))
    assert abs(ref.t[i_td] - ref.t_touchdown) < 1e-9
    assert np.linalg.norm(ref.com_pos[i_td] - ref.knots["landing_com_target"]) < 0.01
    disp = ref.base_pos[i_td] - ref.base_pos[0]
    assert np.linalg.norm(disp - [target.distance, target.lateral, target.height]) < 0.01
    # feet land on the landing ground, and the record then holds the landing posture
    assert np.allclose(ref.foot_pos[i_td, :, 2], target.height + 0.02, atol=0.01)
    assert np.allclose(ref.joint_pos[i_td:], ref.joint_pos[i_td], atol=1e-12)
    assert ref.duration == pytest.approx(ref.t_touchdown + ref.meta["cfg"]["hold_time"])
    assert ref.com_vel[i_td][2] <= 0.0  # descending at touch-down


def test_flight_is_ballistic(plan):
    name, ref = plan
    k = ref.knots
    t_f, r_f, v_f = k["flight_t"], k["flight_com_pos"], k["flight_com_vel"]
    assert len(t_f) == ref.meta["cfg"]["n_flight"]
    r0, v0 = k["stance_com_pos"][-1], k["stance_com_vel"][-1]
    tau = (t_f - ref.t_takeoff)[:, None]
    np.testing.assert_allclose(r_f, r0 + v0 * tau + 0.5 * G * tau**2, atol=1e-12)
    np.testing.assert_allclose(v_f, v0 + G * tau, atol=1e-12)
    # second differences of the recorded CoM are gravity, no ground forces and no contact in flight
    in_flight = (ref.t > ref.t_takeoff + 1e-9) & (ref.t < ref.t_touchdown - 1e-9)
    tt, rr = ref.t[in_flight], ref.com_pos[in_flight]
    h = np.diff(tt)
    acc = (
        2
        * (np.diff(rr[1:], axis=0) / h[1:, None] - np.diff(rr[:-1], axis=0) / h[:-1, None])
        / (h[1:] + h[:-1])[:, None]
    )
    np.testing.assert_allclose(acc, np.tile(G, (len(acc), 1)), atol=1e-6)
    assert np.all(ref.grf[in_flight] == 0.0)
    assert not ref.contact[in_flight].any()
    assert ref.contact[ref.t <= ref.t_takeoff].all() and ref.contact[ref.t >= ref.t_touchdown].all()
    # feet clear the ground during the flight (foot centres at least one radius above the lower ground)
    assert ref.foot_pos[in_flight][..., 2].min() >= min(0.0, TARGETS[name].height) + 0.02 - 1e-6


def test_landing_polygons(plans, robot):
    """Narrow: 12 cm narrower, rear feet 6 cm forward; wide: 16 cm wider, front feet 6 cm forward (trunk frame)."""

    def polygon(ref):
        i_td = int(np.searchsorted(ref.t, ref.t_touchdown - 1e-9))
        return ref.foot_pos[i_td] - ref.base_pos[i_td]

    home = polygon(plans["forward_0.8"])
    narrow, wide = polygon(plans["narrow"]), polygon(plans["wide"])
    width = lambda p: p[1, 1] - p[0, 1]  # noqa: E731 - FL y minus FR y
    assert width(home) - width(narrow) == pytest.approx(0.12, abs=1e-6)
    assert width(wide) - width(home) == pytest.approx(0.16, abs=1e-6)
    np.testing.assert_allclose(narrow[2:, 0] - home[2:, 0], 0.06, atol=1e-6)
    np.testing.assert_allclose(narrow[:2, 0] - home[:2, 0], 0.0, atol=1e-6)
    np.testing.assert_allclose(wide[:2, 0] - home[:2, 0], 0.06, atol=1e-6)
    np.testing.assert_allclose(wide[2:, 0] - home[2:, 0], 0.0, atol=1e-6)
    np.testing.assert_allclose(narrow[:, 2], -0.25, atol=1e-9)  # homing height


def test_longer_jumps_take_off_faster(plans):
    speeds = [
        np.linalg.norm(plans[f"forward_{d}"].meta["summary"]["takeoff_vel"]) for d in ("0.3", "0.5", "0.8", "1.0")
    ]
    assert all(a < b for a, b in zip(speeds, speeds[1:], strict=False))


def test_unreachable_target_raises_and_writes_nothing(tmp_path):
    """A 3 m jump converges to the robot's best attempt and is reported as out of reach, with the solver status.

    A coarser grid keeps the test quick; reachability does not depend on the resolution."""
    cfg = PlannerCfg(n_stance=30, n_flight=30)
    with pytest.raises(InfeasibleJumpError) as exc:
        plan_jump(JumpTarget(distance=3.0), cfg=cfg, cache_dir=tmp_path)
    assert exc.value.status == "Target_Out_Of_Reach"
    assert "IPOPT" in str(exc.value) and "solver status" in str(exc.value)
    assert list(tmp_path.iterdir()) == []


def test_inconsistent_bounds_raise_before_solving(tmp_path):
    cfg = PlannerCfg(t_stance_bounds=(0.6, 0.3))
    with pytest.raises(InfeasibleJumpError) as exc:
        plan_jump(JumpTarget(), cfg=cfg, cache_dir=tmp_path)
    assert exc.value.status == "inconsistent_bounds"
    assert "t_stance_bounds" in str(exc.value)
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(InfeasibleJumpError):
        JumpPlanner(PlannerCfg(mu=-1.0))


def test_yaw_and_unknown_landing_rejected():
    with pytest.raises(ValueError, match="yaw"):
        JumpTarget(yaw=0.3)
    with pytest.raises(ValueError, match="landing"):
        JumpTarget(landing="sideways")


def test_plan_jump_caches_by_hash(tmp_path, planner):
    target = JumpTarget(distance=0.45)
    ref = plan_jump(target, cache_dir=tmp_path)
    files = list(tmp_path.glob("*.npz"))
    assert len(files) == 1 and ref.meta["cfg_hash"] in files[0].name
    again = plan_jump(target, cache_dir=tmp_path)  # a cache hit: loaded, not solved
    np.testing.assert_array_equal(again.joint_pos, ref.joint_pos)
    assert again.meta["cfg_hash"] == ref.meta["cfg_hash"]
    other_cfg = plan_jump(target, cfg=PlannerCfg(hold_time=0.5), cache_dir=tmp_path)
    assert other_cfg.meta["cfg_hash"] != ref.meta["cfg_hash"]
    assert len(list(tmp_path.glob("*.npz"))) == 2
    assert other_cfg.duration == pytest.approx(other_cfg.t_touchdown + 0.5)


def test_shipped_default_is_a_cache_hit():
    ref = plan_jump(JumpTarget())
    assert ref.meta["solver"]["status"] == "Solve_Succeeded"
    assert ref.target == JumpTarget().to_dict()


def test_cli_writes_plan_and_plots(tmp_path, planner):
    out = tmp_path / "jump.npz"
    assert cli_main(["--distance", "0.4", "--out", str(out), "--no-cache", "--plot"]) == 0
    ref = JumpReference.load(out)
    assert ref.target["distance"] == 0.4
    assert len(list(tmp_path.glob("*.png"))) >= 1


def test_every_target_solves_from_the_analytic_guess(plans):
    """With the inertia-free curvature test no target here needs the balanced retry (the platform-up jump did): the
    plans, and the shipped files, come from the analytic guess."""
    for name, ref in plans.items():
        assert ref.meta["solver"]["initial_guess"] == "analytic", name


def test_failed_run_is_retried_from_the_balanced_guess():
    """A run that fails from the analytic guess gets a second IPOPT run from the balanced one (SpeedCfg); here both
    stop at a 3-iteration limit, and the error counts the iterations of both."""
    cfg = PlannerCfg(n_stance=20, n_flight=20, ipopt=IpoptCfg(max_iter=3))
    with pytest.raises(InfeasibleJumpError) as info:
        JumpPlanner(cfg).solve(JumpTarget(distance=0.5))
    assert info.value.status == "Maximum_Iterations_Exceeded"
    assert info.value.stats["iterations"] == 6


def test_balanced_guess_satisfies_the_momentum_rows(planner, robot):
    """The retry guess: same net force per knot as the plain guess, and a ground moment about the CoM (at the
    contact points) equal to the legs' momentum change along the guess's joint path."""
    geo = planner.geometry(JumpTarget(distance=0.6, height=0.1))
    plain = planner.nlp.unpack(planner.initial_guess(geo)[0])
    bal = planner.nlp.unpack(planner.initial_guess(geo, balanced=True)[0])
    np.testing.assert_array_equal(bal["q"], plain["q"])
    n, weight = planner.cfg.n_stance, robot.mass * 9.81
    dt = bal["t_stance"] / (n - 1)
    u, u_plain = bal["u"].reshape(n, 4, 3), plain["u"].reshape(n, 4, 3)
    qd = np.vstack([np.diff(bal["q"], axis=0) / dt, np.zeros((1, 12))])
    ang = np.array([np.asarray(robot.angular_momentum_fn(q, v)).ravel() for q, v in zip(bal["q"], qd, strict=True)])
    points = geo.contacts - np.array([0.0, 0.0, robot.foot_radius])
    checked = 0
    for k in range(1, n - 1):
        if np.min(u[k, :, 2]) <= 0.0:
            continue  # a normal force clipped at zero changes sum and moment (the guess only has to be close)
        np.testing.assert_allclose(u[k].sum(axis=0), u_plain[k].sum(axis=0), atol=1e-9)
        moment = np.cross(points - bal["r"][k], u[k]).sum(axis=0) * weight
        np.testing.assert_allclose(moment, (ang[k] - ang[k - 1]) / dt, atol=1e-6)
        checked += 1
    assert checked > n // 2


def test_speed_options_are_not_in_the_plan_hash(robot):
    """SpeedCfg decides only what happens after a failed run, so it must not make the shipped plans stale."""
    from legged_jump.planning.config import SpeedCfg, plan_hash

    off = PlannerCfg(speed=SpeedCfg(retry_balanced_guess=False))
    assert plan_hash(JumpTarget(), off, robot.fingerprint()) == plan_hash(
        JumpTarget(), PlannerCfg(), robot.fingerprint()
    )
    assert off.structure_key() != PlannerCfg().structure_key()  # a different solver instance (its CPU budget)


def test_per_knot_momentum_derivatives_equal_casadis(robot):
    """The Jacobian and Hessian assembled from per-knot (compiled) momentum functions are CasADi's whole-graph ones."""
    from legged_jump.planning.config import SpeedCfg
    from legged_jump.planning.nlp import JumpNLP

    small = PlannerCfg(n_stance=6, n_flight=6)
    fast = JumpNLP(robot, small)
    plain = JumpNLP(robot, PlannerCfg(n_stance=6, n_flight=6, speed=SpeedCfg(structured_momentum_derivatives=False)))
    from legged_jump.planning.nlp import N_PARAMS

    rng = np.random.default_rng(1)
    x, p = rng.normal(size=fast.n_w) * 0.3, rng.normal(size=N_PARAMS) * 0.3
    p[31:37] = [0.0, 0.1, -0.2, 0.3, -0.2, 0.2]  # a 10 cm step: the ground rows' ramps are in play
    lam = rng.normal(size=fast.n_g)
    for name, args in (("nlp_jac_g", [x, p]), ("nlp_hess_l", [x, p, 0.7, lam])):
        a = fast.solver.get_function(name)(*args)
        b = plain.solver.get_function(name)(*args)
        a, b = (a[-1], b[-1]) if isinstance(a, tuple | list) else (a, b)
        # the per-knot ground Jacobian blocks are stored dense (structural zeros included)
        assert b.sparsity().is_subset(a.sparsity()), name
        np.testing.assert_allclose(np.asarray(a.full()), np.asarray(b.full()), atol=1e-12, err_msg=name)
