"""Issue 23: the NLP's ground probes against MuJoCo, warm starts from solved plans, refusals for footholds on two
grounds, the CLI's whole target, and the open-loop replay of a sideways plan that the ground rows now make (it was
refused with a thigh below the ground).

Real CasADi, IPOPT and MuJoCo. The full-size NLP is shared with tests/test_planning.py when both run in one process
(``planner.get_nlp`` caches it per configuration).
"""

from __future__ import annotations

import numpy as np
import pytest

from legged_jump import REFERENCES_DIR
from legged_jump.planning import (
    InfeasibleJumpError,
    JumpPlanner,
    JumpReference,
    JumpTarget,
    PlannerCfg,
    default_robot,
    plan_jump,
)
from legged_jump.planning import __main__ as cli
from legged_jump.planning import planner as planner_module
from legged_jump.planning.checks import ground_violation
from legged_jump.planning.planner import warm_start_vectors


@pytest.fixture(scope="module")
def planner() -> JumpPlanner:
    return JumpPlanner(PlannerCfg())


@pytest.fixture(scope="module")
def shipped() -> JumpReference:
    return JumpReference.load(REFERENCES_DIR / "jump_forward_0.8.npz")


def _max_dq(a: JumpReference, b: JumpReference) -> float:
    n = min(a.num_samples, b.num_samples)
    return float(np.max(np.abs(a.joint_pos[:n] - b.joint_pos[:n])))


def test_shipped_plans_carry_their_solution_for_warm_starts(planner):
    for path in sorted(REFERENCES_DIR.glob("*.npz")):
        w, lam_x, lam_g = warm_start_vectors(JumpReference.load(path), planner.nlp)
        assert w.size == lam_x.size == planner.nlp.n_w and lam_g.size == planner.nlp.n_g, path.name


def test_a_nearby_target_warm_starts_in_fewer_iterations_to_the_same_plan(planner, shipped):
    """5 cm further than the shipped jump: from its solution and multipliers IPOPT needs fewer iterations than from
    the analytic guess, and ends on a plan as good (the objective within 0.1 %, the same timing) near the cold one,
    which passes the ground check. Which of the nearby optima each start ends in depends on the CPU's rounding:
    on the Xeon of sessions 1-17 the two plans were within 2e-3 rad, on an AMD EPYC (session 18) 0.053 rad apart
    (the front-right hip abduction at one knot) with the warm objective 0.02 % lower."""
    target = JumpTarget(distance=0.85)
    warm = planner.solve(target, warm=shipped)
    cold = planner.solve(target)
    assert warm.meta["solver"]["initial_guess"].startswith("warm from forward_0.8 (0.050 m away)")
    assert warm.meta["solver"]["iterations"] < cold.meta["solver"]["iterations"]
    ow, oc = warm.meta["solver"]["objective"], cold.meta["solver"]["objective"]
    assert ow <= oc * 1.001, (ow, oc)
    assert _max_dq(warm, cold) < 0.1  # rad: a nearby optimum at most
    assert abs(warm.t_touchdown - cold.t_touchdown) < 1e-3
    assert ground_violation(warm, planner.robot) is None
    # "auto": the nearest plan this planner solved (both above are 0.85; 0.86 is 1 cm away from them)
    again = planner.solve(JumpTarget(distance=0.86), warm="auto")
    assert again.meta["solver"]["initial_guess"].startswith("warm from forward_0.85 (0.010 m away)")


def test_a_plan_of_another_layout_is_no_warm_start(shipped):
    """The shipped plan's vectors do not fit an 8-knot NLP: that planner solves from the analytic guess."""
    small = JumpPlanner(PlannerCfg(n_stance=8, n_flight=8))
    assert warm_start_vectors(shipped, small.nlp) is None
    ref = small.solve(JumpTarget(distance=0.5), warm=shipped)
    assert ref.meta["solver"]["initial_guess"] == "analytic"


def test_plan_jump_starts_from_the_nearest_shipped_plan(tmp_path, planner):
    ref = plan_jump(JumpTarget(distance=0.82), cache_dir=tmp_path, warm_start=True)
    assert ref.meta["solver"]["initial_guess"].startswith("warm from forward_0.8 (0.020 m away)")
    assert ref.meta["solver"]["status"] == "Solve_Succeeded"
    assert len(list(tmp_path.glob("*.npz"))) == 1


def test_footholds_on_two_grounds_too_close_are_refused_before_any_nlp():
    """0.3 m forward onto a 10 cm platform: the rear feet would land where the front feet stand, 10 cm lower."""
    cfg = PlannerCfg(n_stance=7, n_flight=7)  # a structure nothing else builds
    with pytest.raises(InfeasibleJumpError) as exc:
        plan_jump(JumpTarget(distance=0.3, height=0.1), cfg=cfg)
    assert exc.value.status == "Footholds_Overlap"
    assert "100 mm step" in str(exc.value) and "ground_ramp" in str(exc.value)
    assert (id(default_robot()), cfg.structure_key()) not in planner_module._NLP_CACHE
    # far enough apart, and on flat ground at any distance, nothing is refused for it
    JumpPlanner(cfg).precheck(JumpTarget(distance=0.5, height=0.1))
    JumpPlanner(cfg).precheck(JumpTarget(distance=0.1))


def test_cli_refuses_yaw_with_the_reason(capsys):
    assert cli.main(["--yaw", "0.3", "--out", "/tmp/legged_jump_never_written.npz"]) == 2
    err = capsys.readouterr().err
    assert "yaw" in err and "angular momentum" in err


def test_cli_says_it_reused_a_plan(tmp_path, capsys):
    assert cli.main(["--landing", "narrow", "--out", str(tmp_path / "n.npz")]) == 0
    out = capsys.readouterr().out
    assert "reusing" in out and "reused, not solved" in out and "solved now" not in out


def test_cli_says_it_solved_and_from_where(tmp_path, capsys, planner):
    assert cli.main(["--distance", "0.83", "--no-cache", "--out", str(tmp_path / "j.npz")]) == 0
    out = capsys.readouterr().out
    assert "from jump_forward_0.8" in out and "solved now from the warm from forward_0.8" in out


@pytest.fixture(scope="module")
def sideways(planner) -> JumpReference:
    return planner.solve(JumpTarget(distance=0.0, lateral=0.4))


def test_the_sideways_jump_once_refused_now_clears_the_ground(sideways, planner):
    """Before the ground rows: RL_thigh 12 mm below the start ground in stance (0.35 m sideways)."""
    assert ground_violation(sideways, planner.robot) is None


def test_open_loop_replay_of_the_sideways_plan_lands_near_its_footholds(sideways, tmp_path):
    """Zero residual actions in the flat task's env (tests/test_replay.py's control law), at mu 1.0: the robot jumps
    the planned 0.4 m sideways and the trunk touches down within 5 cm of the plan's (measured 4.0 cm). The feet land
    less precisely than on the forward plans (1-4 cm there): 5.5 / 10.9 / 5.9 / 12.9 cm (FR, FL, RR, RL), the legs
    on the side it jumps towards furthest, so the bound on them is 15 cm: a sideways landing is the policy's job."""
    from test_replay import replay

    from envs.a1.a1_jump_config import A1JumpFlatCfg

    path = sideways.save(tmp_path / "sideways.npz")

    class Sideways(A1JumpFlatCfg):
        class reference(A1JumpFlatCfg.reference):
            file = str(path)

    err = replay(Sideways, 1.0)
    assert np.all(np.isfinite(err["feet"])), err
    assert err["trunk"] < 0.05, err
    assert np.max(err["feet"]) < 0.15, err


def test_ground_probes_are_the_lowest_points_mujoco_sees():
    """Independent of the planner's kinematics: at random joint angles, each geom's lowest point by MuJoCo's forward
    kinematics (``checks._geom_low_points``: box corners, sphere bottoms) is what the NLP's probes say, to the
    0.3 mm of the smoothed |x| (never higher than MuJoCo's: the rows are conservative). The calf's lower end is
    not probed; it stays above its foot sphere's bottom."""
    import casadi as ca
    import mujoco

    from legged_jump.planning.checks import _geom_low_points

    robot = default_robot()
    m = robot.model
    q_sym = ca.SX.sym("q", 12)
    fn = ca.Function("probes", [q_sym], list(robot.ground_probe_expr(q_sym)))
    names = [p.name.split(" ")[0] for p in robot.ground_probes]
    data = mujoco.MjData(m)
    rng = np.random.default_rng(3)
    for _ in range(20):
        q = rng.uniform(robot.q_lower, robot.q_upper)
        data.qpos[:3], data.qpos[3:7], data.qpos[robot.qpos_adr] = 0.0, (1.0, 0.0, 0.0, 0.0), q
        mujoco.mj_kinematics(m, data)
        z = np.asarray(fn(q)[0]).ravel()
        for name in set(names):
            g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)
            low = _geom_low_points(m, g, data.geom_xpos[g][None], data.geom_xmat[g].reshape(1, 3, 3))[0, :, 2].min()
            probed = min(zz for zz, n in zip(z, names, strict=True) if n == name)
            if name.endswith("calf"):
                foot = z[names.index(name.replace("calf", "foot"))]
                assert min(probed, foot) <= low + 1e-9, name  # the lower end is covered by the foot sphere
                continue
            assert low - 3e-4 <= probed <= low + 1e-9, (name, probed, low)
