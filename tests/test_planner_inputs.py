"""Bad planner input gets a clear error, never a traceback, a below-ground plan or a half-written file.

Issue 10's planner items: non-finite targets, unreachable targets refused before IPOPT runs (with the physical limit
in the message), no plan with a body below the terrain, Ctrl-C and SIGTERM honoured within an IPOPT iteration or a
build step with one clean message (API and CLI; random moments: tests/test_faults.py), an unwritable --out
refused before the solve, plots written whole. Real MuJoCo, CasADi and IPOPT throughout; the solves use a coarse grid
(8 knots, about a second) because the default NLP takes tens of seconds to build on this 2-core machine.
"""

from __future__ import annotations

import dataclasses
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import mujoco
import numpy as np
import pytest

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
from legged_jump.planning.checks import ReachLimits, check_reachable, ground_violation
from legged_jump.planning.config import plan_hash
from legged_jump.planning.interrupt import PlanningInterrupted, stop_on_signals

ROOT = Path(__file__).resolve().parent.parent
SHIPPED = sorted((ROOT / "resources/robots/a1/references").glob("*.npz"))
COARSE = PlannerCfg(n_stance=8, n_flight=8)  # builds in ~1 s; same bounds and limits as the default
#: The targets tests/test_planning.py solves (all feasible): the reach bound must let every one through.
FEASIBLE = [
    JumpTarget(distance=0.3),
    JumpTarget(distance=1.0),
    JumpTarget(distance=0.0, lateral=0.3),
    JumpTarget(distance=0.5, lateral=-0.3),
    JumpTarget(distance=0.6, height=0.1),
    JumpTarget(distance=0.6, height=-0.1),
    JumpTarget(distance=0.8, landing="narrow"),
    JumpTarget(distance=0.8, landing="wide"),
]


@pytest.fixture(scope="module")
def robot():
    return default_robot()


@pytest.fixture(scope="module")
def planner():
    return JumpPlanner(PlannerCfg())


@pytest.fixture(scope="module")
def coarse():
    p = JumpPlanner(COARSE)
    p.nlp  # noqa: B018 - build once for the module
    return p


@pytest.fixture(scope="module")
def shipped_plan() -> JumpReference:
    return JumpReference.load(ROOT / "resources/robots/a1/references/jump_forward_0.8.npz")


@pytest.fixture
def default_sigint():
    """Python's own SIGINT handler, as in a terminal (a shell's background job starts with SIGINT ignored)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


# ------------------------------------------------------------------------------------------ non-finite targets
@pytest.mark.parametrize("field", ["distance", "lateral", "height", "yaw"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_jump_target_refuses_non_finite(field, value):
    with pytest.raises(ValueError, match=f"{field} must be finite"):
        JumpTarget(**{field: value})


def test_plan_jump_refuses_forged_or_foreign_targets(tmp_path, planner):
    forged = JumpTarget(distance=0.5)
    object.__setattr__(forged, "distance", math.nan)  # past __post_init__
    with pytest.raises(ValueError, match="distance must be a finite number"):
        plan_jump(forged, cache_dir=tmp_path)
    with pytest.raises(ValueError, match="distance must be a finite number"):
        planner.solve(forged)
    with pytest.raises(ValueError, match="must be a JumpTarget"):
        plan_jump({"distance": 0.5}, cache_dir=tmp_path)
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------------------------------ reach bound
@pytest.mark.parametrize(
    ("target", "words"),
    [
        (JumpTarget(distance=100.0), ["horizontal CoM travel", "at most 22.9 m", "joint speed limit 21 rad/s"]),
        (JumpTarget(distance=5.0, lateral=-30.0), ["horizontal CoM travel", "t_flight_bounds"]),
        (JumpTarget(distance=0.8, height=30.0), ["higher", "at most 18.0 m"]),
        (JumpTarget(distance=0.8, height=-7.0), ["z >= -4.66 m", "flight of at most 1 s"]),
    ],
)
def test_unreachable_targets_refused_before_ipopt(tmp_path, target, words):
    """No NLP is built (so IPOPT cannot run): the error comes from the reach bound in milliseconds."""
    cfg = PlannerCfg(n_stance=9, n_flight=9)  # a structure nothing else in the process builds
    key = (id(default_robot()), cfg.structure_key())
    t0 = time.perf_counter()
    with pytest.raises(InfeasibleJumpError) as exc:
        plan_jump(target, cfg=cfg, cache_dir=tmp_path)
    assert time.perf_counter() - t0 < 5.0
    assert key not in planner_module._NLP_CACHE
    assert exc.value.status == "Target_Out_Of_Reach"
    for w in words:
        assert w in str(exc.value)
    assert "refused before solving" in str(exc.value)
    assert list(tmp_path.iterdir()) == []


def test_reach_bound_admits_every_feasible_target(planner):
    for target in FEASIBLE:
        geo = planner.geometry(target)
        check_reachable(target, planner.limits, geo.com_start, geo.com_land)  # raises if refused


def test_reach_bound_is_far_above_the_shipped_jump(planner, shipped_plan):
    v = np.linalg.norm(shipped_plan.meta["summary"]["takeoff_vel"])
    assert planner.limits.v_max > 5 * v  # the bound is loose by construction: nothing feasible is refused


def test_takeoff_speed_bound_holds_in_mujoco(robot, planner):
    """Independent check of ReachLimits.v_max: random stance postures and trunk velocities with the four feet
    planted (each leg's joint speeds from its own MuJoCo Jacobian), scaled to the joint speed limit; MuJoCo's
    whole-body CoM velocity never exceeds the bound."""
    m, rng = robot.model, np.random.default_rng(0)
    data = mujoco.MjData(m)
    jac_p = np.zeros((3, m.nv))
    worst = 0.0
    limits: ReachLimits = planner.limits
    for _ in range(300):
        q = rng.uniform(robot.q_lower, robot.q_upper)
        data.qpos[:] = 0.0
        data.qpos[2] = 0.4
        data.qpos[3] = 1.0
        data.qpos[robot.qpos_adr] = q
        mujoco.mj_kinematics(m, data)
        mujoco.mj_comPos(m, data)
        v_trunk = rng.normal(size=3)
        qd = np.zeros(12)
        ok = True
        for leg, sid in enumerate(robot.foot_site_ids):
            mujoco.mj_jacSite(m, data, jac_p, None, sid)
            cols = robot.dof_adr[3 * leg : 3 * leg + 3]
            j_leg = jac_p[:, cols]
            if abs(np.linalg.det(j_leg)) < 1e-4:
                ok = False
                break
            qd[3 * leg : 3 * leg + 3] = np.linalg.solve(j_leg, -v_trunk)  # foot at rest: v_trunk + J qd = 0
        if not ok:
            continue
        scale = limits.speed_limit / np.max(np.abs(qd))
        data.qvel[:] = 0.0
        data.qvel[:3] = v_trunk * scale
        data.qvel[robot.dof_adr] = qd * scale
        mujoco.mj_forward(m, data)
        mujoco.mj_subtreeVel(m, data)
        worst = max(worst, float(np.linalg.norm(data.subtree_linvel[robot.trunk_body_id])))
    assert 0.0 < worst <= limits.v_max


# ------------------------------------------------------------------------------------------ ground
def test_shipped_plans_clear_the_ground(robot):
    assert SHIPPED
    for path in SHIPPED:
        assert ground_violation(JumpReference.load(path), robot) is None, path.name


def test_body_through_the_ground_in_stance_is_detected(robot, shipped_plan):
    """One stance sample 3 cm too low (MuJoCo puts the foot spheres 3 cm into the start ground) is caught."""
    base = shipped_plan.base_pos.copy()
    stance = np.flatnonzero(shipped_plan.t <= shipped_plan.t_takeoff)
    base[stance[len(stance) // 2], 2] -= 0.03
    problem = ground_violation(dataclasses.replace(shipped_plan, base_pos=base), robot)
    assert problem is not None and "30 mm below the start ground" in problem and "(stance)" in problem
    # a 0.5 mm dip is within the tolerance (the feet touch the ground exactly); 5 mm is not
    for dz, bad in ((0.0005, False), (0.005, True)):
        shifted = dataclasses.replace(shipped_plan, base_pos=shipped_plan.base_pos - [0.0, 0.0, dz])
        assert (ground_violation(shifted, robot) is not None) is bad


def test_feet_after_touch_down_get_the_landing_slack(robot, shipped_plan):
    """The landing rows place the touch-down CoM (and with it the feet, in the fixed landing posture) within the
    slack xi of the target, so from touch-down on a foot may stand up to xi below the landing ground; before
    touch-down, and for every other body, the 1 mm holds (issue 23: two refusals by 2 mm were this)."""
    base = shipped_plan.base_pos.copy()
    landed = shipped_plan.t >= shipped_plan.t_touchdown
    base[landed, 2] -= 0.003
    low = dataclasses.replace(shipped_plan, base_pos=base)
    problem = ground_violation(low, robot, landing_slack=0.0)
    assert problem is not None and "_foot 3 mm below the landing ground" in problem and "(landing)" in problem
    assert ground_violation(low, robot, landing_slack=0.004) is None
    with_slack = dataclasses.replace(low, knots={**low.knots, "slack": np.array(0.004)})
    assert ground_violation(with_slack, robot) is None  # the plan's own slack is the default
    base[np.flatnonzero(shipped_plan.t <= shipped_plan.t_takeoff)[10], 2] -= 0.003  # and a stance dip is not excused
    problem = ground_violation(dataclasses.replace(with_slack, base_pos=base), robot)
    assert problem is not None and "(stance)" in problem


def test_below_ground_plan_from_a_real_solve_is_refused(tmp_path, coarse):
    """IPOPT 'solves' a 1 m drop by passing the rear feet through the start platform; the plan is refused."""
    target = JumpTarget(distance=0.8, height=-1.0)
    with pytest.raises(InfeasibleJumpError) as exc:
        plan_jump(target, cfg=COARSE, cache_dir=tmp_path)
    assert exc.value.status == "Below_Ground"
    assert "below the start ground" in str(exc.value)
    assert list(tmp_path.iterdir()) == []
    ref = coarse.solve(JumpTarget(distance=0.5))  # an ordinary jump on the same grid still passes
    assert ground_violation(ref, coarse.robot) is None


def test_below_ground_cache_hit_is_refused(tmp_path, robot, shipped_plan):
    """A plan cached before the check existed is refused on load, not handed to training (and not re-solved)."""
    target = JumpTarget(distance=0.81)  # not a shipped plan: the lookup reaches the cache folder
    digest = plan_hash(target, PlannerCfg(), robot.fingerprint())
    sunk = dataclasses.replace(
        shipped_plan,
        base_pos=shipped_plan.base_pos - [0.0, 0.0, 0.03],
        meta=shipped_plan.meta | {"cfg_hash": digest},
    )
    sunk.save(tmp_path / f"jump_{target.name()}_{digest}.npz")
    with pytest.raises(InfeasibleJumpError, match="goes through the ground") as exc:
        plan_jump(target, cache_dir=tmp_path, robot=robot)
    assert exc.value.status == "Below_Ground"


# ------------------------------------------------------------------------------------------ Ctrl-C, SIGTERM
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_stop_signal_stops_ipopt_within_an_iteration(coarse, default_sigint, signum):
    """A 20 m target on the coarse grid runs 300 IPOPT iterations (~10 s here); a signal 0.5 s in stops it: IPOPT
    ends after its current iteration (the flag-only handler, the iteration callback), the solve raises
    PlanningInterrupted (a KeyboardInterrupt) naming the signal, and the handlers are Python's again after it."""
    if signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL:
        pytest.skip("SIGTERM has a handler of the test runner's: the planner leaves it alone")
    sent = {}

    def interrupt():
        sent["t"] = time.perf_counter()
        os.kill(os.getpid(), signum)

    timer = threading.Timer(0.5, interrupt)
    timer.start()
    with pytest.raises(PlanningInterrupted, match=r"interrupted \((Ctrl-C|SIGTERM)\)") as exc:
        coarse.solve(JumpTarget(distance=20.0))
    stopped = time.perf_counter()
    timer.join()
    assert "t" in sent, "the solve ended before the signal"
    assert isinstance(exc.value, KeyboardInterrupt) and exc.value.signum == signum
    assert exc.value.exit_code == 128 + signum
    assert stopped - sent["t"] < 2.0
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # handlers restored
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
    assert coarse.solve(JumpTarget(distance=0.5)).meta["solver"]["success"]  # the shared NLP still works


def test_a_signal_no_checkpoint_saw_still_stops_the_solve(default_sigint):
    """A signal after IPOPT's last iteration (here: already there when the block is left) is not lost: leaving the
    block raises, so a solve never returns a plan after Ctrl-C."""
    with pytest.raises(PlanningInterrupted, match="planning x interrupted"):
        with stop_on_signals("planning x") as stop:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.01)  # the handler runs at the next bytecode: only the flag is set, nothing raised
            assert stop.signum == signal.SIGINT
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_stop_on_signals_leaves_other_handlers_alone():
    def mine(signum, frame):
        pass

    previous = signal.signal(signal.SIGINT, mine)
    try:
        with stop_on_signals() as stop:
            assert signal.getsignal(signal.SIGINT) is mine
        assert not stop
    finally:
        signal.signal(signal.SIGINT, previous)


def _cli(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "legged_jump.planning", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_cli_ctrl_c_exits_130_and_writes_nothing(tmp_path):
    """The full 100-knot NLP (its build: tens of seconds of symbolic work here) with --plot: Ctrl-C 1 s after the
    "planning" line lands in the build, which stops at its next checkpoint (per knot, around each derivative)."""
    out = tmp_path / "plan.npz"
    proc = subprocess.Popen(
        [sys.executable, "-m", "legged_jump.planning", "--distance", "10", "--out", str(out), "--no-cache", "--plot"],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=os.environ | {"LEGGED_JUMP_CACHE": str(tmp_path / "cache")},
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),  # as typed in a terminal
    )
    try:
        assert "planning" in proc.stdout.readline()
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        sent = time.perf_counter()
        _, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == 130
    assert time.perf_counter() - sent < 5.0
    assert err.strip() == "interrupted (Ctrl-C) while planning; nothing written", err
    assert list(tmp_path.iterdir()) == []


def test_cli_stops_ipopt_at_its_next_iteration(tmp_path):
    """Ctrl-C while IPOPT itself runs (the 8-knot grid, 20 m: 300 iterations unless stopped): IPOPT ends after its
    current iteration, the CLI prints the one line and exits 130 within a second or so."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "legged_jump.planning", "--distance", "20", "--knots", "8", "--no-cache", "--cold",
         "--out", str(tmp_path / "plan.npz")],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=os.environ | {"LEGGED_JUMP_CACHE": str(tmp_path / "cache")},
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        while not proc.stdout.readline().startswith("  solving"):
            assert proc.poll() is None
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        sent = time.perf_counter()
        out, err = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 130, (out, err)
    assert time.perf_counter() - sent < 2.0
    assert err.strip() == "interrupted (Ctrl-C) while planning; nothing written" and "wrote" not in out
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------------------------------ CLI input and output
@pytest.mark.parametrize(
    "args",
    [["--distance", "nan"], ["--height", "inf"], ["--lateral=-inf"], ["--mu", "nan"], ["--min_flight", "inf"]],
)
def test_cli_non_finite_numbers_exit_2(tmp_path, capsys, args):
    out = tmp_path / "plan.npz"
    with pytest.raises(SystemExit) as exc:
        cli.main([*args, "--out", str(out)])
    assert exc.value.code == 2
    assert "must be a finite number" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_cli_unwritable_out_exits_2_before_solving(tmp_path, capsys):
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    cases = {
        str(tmp_path): "a directory, not a file",
        str(a_file / "plan.npz"): "is not a directory",
        "/proc/legged_jump_plan.npz": "cannot create files in /proc",
        "/dev/null": "not a regular file",
    }
    for out, words in cases.items():
        t0 = time.perf_counter()
        assert cli.main(["--distance", "10", "--out", out, "--no-cache"]) == 2
        assert time.perf_counter() - t0 < 5.0  # refused before the NLP is built or solved
        err = capsys.readouterr().err
        assert err.startswith("error: --out") and words in err, err
    (tmp_path / "plan_com.png").mkdir()  # --plot's figure path taken by a folder
    assert cli.main(["--out", str(tmp_path / "plan.npz"), "--plot"]) == 2
    assert "plan_com.png: a directory" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file.txt", "plan_com.png"]


def test_cli_unreachable_target_exits_2_in_one_line():
    res = _cli("--distance", "100", "--no-cache", "--out", "/tmp/legged_jump_never_written.npz")
    assert res.returncode == 2
    lines = [ln for ln in res.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("infeasible: target out of reach (refused before solving)")
    assert not Path("/tmp/legged_jump_never_written.npz").exists()


def test_cli_writes_plan_and_whole_figures(tmp_path, capsys):
    """The default target is the shipped plan (a cache hit): .npz and four PNGs, no temporary files left."""
    out = tmp_path / "sub" / "jump.npz"
    assert cli.main(["--out", str(out), "--plot"]) == 0
    assert JumpReference.load(out).target == JumpTarget().to_dict()
    names = sorted(p.name for p in out.parent.iterdir())
    assert names == ["jump.npz", *sorted(p.name for p in cli.plot_paths(out))]
    assert "reusing" in capsys.readouterr().out


def test_cli_failed_plot_leaves_nothing(tmp_path, capsys, monkeypatch):
    """Figures that fail half-way (disk full while the second is written, say) leave neither the .npz nor any PNG.

    Fault injection: the stand-in writes one whole figure and a truncated second one, then fails (the real
    rendering is what test_cli_writes_plan_and_whole_figures runs)."""
    from legged_jump.planning import plots

    def fail_half_way(ref, prefix):
        first, second = (Path(f"{prefix}_{name}.png") for name in cli.PLOT_NAMES[:2])
        first.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(100))
        second.write_bytes(b"\x89PNG")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(plots, "plot_reference", fail_half_way)
    out = tmp_path / "jump.npz"
    assert cli.main(["--out", str(out), "--plot"]) == 2
    assert "No space left on device" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
