"""Landing evaluation: plank geometry, scoring of scripted outcomes (physics and synthetic), energy, seeding,
figures, the elastic band, sim-to-sim settings and clear errors on bad input.

Kept fast: a handful of worlds per rollout, the zero policy (the PD holds the home posture) unless a test needs
something else.
"""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest
import torch

import envs  # noqa: F401  (registers the tasks)
from envs.base.jump_env import JumpEnv
from legged_jump import REFERENCES_DIR
from legged_jump.eval import (
    FAIL,
    FEET,
    MISSED,
    PAPER_SCENARIOS,
    SUCCESS,
    WEAK_SUCCESS,
    BandCfg,
    Cell,
    EvalCfg,
    PlankCfg,
    PolicyMismatchError,
    PolicySource,
    Thresholds,
    Trial,
    TrialTrace,
    build_cells,
    compare_results,
    cumulative_energy,
    elastic_band_force,
    energy_between,
    evaluate,
    leg_energy,
    make_planks,
    parse_heights,
    parse_scenario,
    parse_scenarios,
    planned_touchdown_feet,
    score_trial,
    write_outputs,
    zero_policy,
)
from legged_jump.eval.cli import main
from legged_jump.eval.runner import eval_env_cfg
from legged_jump.eval.scenarios import planned_first_contact, planned_start_feet
from legged_jump.eval.scene import trial_model
from legged_jump.eval.suite import sample_all_trials
from legged_jump.planning import JumpReference
from legged_jump.rl.runner import make_task_runner
from legged_jump.sim import Box
from legged_jump.utils.task_registry import task_registry

TASK = "a1_jump_rough"


@pytest.fixture(scope="module")
def task():
    env_cfg, train_cfg = task_registry.get_cfgs(TASK)
    env_cfg.sim.nthread = 1
    # actions around the homing posture, as in the paper: the zero policy then stands (residual actions around the
    # plan would make it replay the jump), which the scripted outcomes below rely on
    env_cfg.control.action_offset, env_cfg.control.feedforward = "default", False
    reference = task_registry.get(TASK).reference_loader(env_cfg)
    return env_cfg, train_cfg, reference


def _small_cfg(**kw) -> EvalCfg:
    base = {"num_trials": 2, "seed": 0, "nthread": 1}
    base.update(kw)
    return EvalCfg(**base)


# ------------------------------------------------------------------------------------------- geometry
@pytest.mark.parametrize("plan", ["jump_forward_0.8", "jump_narrow_0.8", "jump_wide_0.8"])
def test_planks_lie_under_the_named_feet_only(plan):
    """Every paper scenario: the planned touch-down spot of each named foot is on its plank's top (ray cast in
    the compiled scene), and every other foot's spot is on the floor."""
    ref = JumpReference.load(REFERENCES_DIR / f"{plan}.npz")
    spots = planned_touchdown_feet(ref)
    env_cfg, _ = task_registry.get_cfgs(TASK)
    scenarios = list(PAPER_SCENARIOS) + (["all"] if "narrow" in plan else []) + (["split"] if "wide" in plan else [])
    for name in scenarios:
        sc = parse_scenario(name)
        h = 0.13
        planks = make_planks(sc, h, spots)
        assert len(planks) == len(sc.groups)
        model = trial_model(env_cfg, Trial(0, 0, 0.9, 0.4, np.zeros((len(planks), 2)), planks))
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        for f, foot in enumerate(FEET):
            hit_z = _ray_hit_z(model, data, spots[f, :2])
            expect = h if foot in sc.feet else 0.0
            assert hit_z == pytest.approx(expect, abs=1e-6), f"{plan} {name} {foot}"


def _ray_hit_z(model, data, xy) -> float:
    start = np.array([xy[0], xy[1], 1.0])
    geomid = np.zeros(1, dtype=np.int32)
    dist = mujoco.mj_ray(model, data, start, np.array([0.0, 0.0, -1.0]), None, 1, -1, geomid)
    assert dist > 0
    return float(1.0 - dist)


def test_planks_reach_back_where_early_feet_touch_down():
    """A plank makes the feet touch down early, so short of their spots: it reaches back over the point where the
    planned foot first meets its top (the plan's feet peak at 0.166 m, so a 16 cm top is never cleared: no reach),
    but never within the clearance of another foot's spot."""
    ref = JumpReference.load(REFERENCES_DIR / "jump_forward_0.8.npz")
    spots = planned_touchdown_feet(ref)
    cfg = PlankCfg()
    early = {h: planned_first_contact(ref, h) for h in (0.05, 0.10, 0.13, 0.16)}
    short = {h: spots[0, 0] - early[h][0, 0] for h in early}
    assert 0.03 < short[0.05] < short[0.10] < short[0.13] < 0.30 and short[0.16] == 0.0
    peak = max(float(np.asarray(ref.at(float(t))["foot_pos"]).reshape(4, 3)[0, 2])
               for t in np.linspace(ref.t_takeoff, ref.t_touchdown, 50))
    assert peak - spots[0, 2] < 0.16  # why: the foot's bottom never rises above a 16 cm top
    for h in (0.10, 0.13):
        (front,) = make_planks(parse_scenario("front"), h, spots, cfg, first_contact=early[h])
        assert front.pos[0] - front.size[0] == pytest.approx(early[h][:2, 0].min() - cfg.half_x)
        assert front.pos[0] + front.size[0] == pytest.approx(spots[:2, 0].max() + cfg.half_x)
    (flat16,) = make_planks(parse_scenario("front"), 0.16, spots, cfg, first_contact=early[0.16])
    assert flat16.pos[0] - flat16.size[0] == pytest.approx(spots[:2, 0].min() - cfg.half_x)
    narrow_ref = JumpReference.load(REFERENCES_DIR / "jump_narrow_0.8.npz")
    narrow = planned_touchdown_feet(narrow_ref)
    (cut,) = make_planks(parse_scenario("front"), 0.13, narrow, cfg, first_contact=planned_first_contact(narrow_ref, 0.13))
    assert narrow[2:, 0].max() <= cut.pos[0] - cut.size[0] - cfg.clearance + 1e-9  # cut short before the rear feet


def test_scenario_groups_and_custom_placements():
    assert parse_scenario("front").feet == ("FR", "FL")
    assert parse_scenario("hind_right").feet == ("RR",)
    assert parse_scenario("FR+RR").groups == (("FR", "RR"),)
    assert parse_scenario("fr/rl").groups == (("FR",), ("RL",))
    ref = JumpReference.load(REFERENCES_DIR / "jump_forward_0.8.npz")
    spots = planned_touchdown_feet(ref)
    two = make_planks(parse_scenario("FR/RL"), 0.05, spots)
    assert len(two) == 2 and all(b.top == pytest.approx(0.05) for b in two)
    with pytest.raises(ValueError, match="reaches within"):  # one diagonal plank would lie under FL and RR too
        make_planks(parse_scenario("FR+RL"), 0.05, spots)


def test_trial_jitter_moves_planks_a_little_and_seed_fixes_it(task):
    env_cfg, _, ref = task
    cells = build_cells(["landing"], "front,hind", "0.05", _small_cfg())
    cfg = _small_cfg(num_trials=5)
    a, b = sample_all_trials(cells, ref, cfg), sample_all_trials(cells, ref, cfg)
    c = sample_all_trials(cells, ref, _small_cfg(num_trials=5, seed=1))
    assert [t.friction for t in a] == [t.friction for t in b]
    assert [t.friction for t in a] != [t.friction for t in c]
    offs = np.concatenate([t.plank_offsets for t in a])
    assert np.abs(offs).max() <= cfg.rand.plank_jitter and np.abs(offs).max() > 0
    lo, hi = cfg.rand.friction_range
    assert all(lo <= t.friction <= hi for t in a)
    hind = [t for t in a if cells[t.cell_index].scenario.name == "hind"]
    assert all(t.platform is not None and t.origin_z == pytest.approx(0.10) for t in hind)  # the paper's platform


# -------------------------------------------------------------------------------- scoring with physics
def _drop_trials(ref, specs, friction=0.9):
    """Cells and trials that drop the robot (zero policy) from ``z`` onto planks under its *start* stance."""
    start = planned_start_feet(ref)
    cells, trials = [], []
    for k, (name, height, z) in enumerate(specs):
        sc = parse_scenario(name)
        cells.append(Cell("drop", sc, height))
        planks = make_planks(sc, height, start) if sc.groups else []
        trials.append(Trial(k, 0, friction, 0.02, np.zeros((len(sc.groups), 2)), planks, None, z))
    return cells, trials


def test_scripted_physics_outcomes(task):
    """Dropped onto planks under the hind feet and standing there: S. Dropped with the PD switched off, the trunk
    hits the ground: F (base collision). Bang-bang actions keep the joints at their torque limit: F (torque)."""
    env_cfg, _, ref = task
    cells, trials = _drop_trials(ref, [("hind", 0.05, 0.17), ("front", 0.16, 0.28), ("flat", 0.0, 0.10)])
    run = evaluate(zero_policy, JumpEnv, env_cfg, ref, cells, _small_cfg(num_trials=1), trials=trials)
    got = {c["key"]: c["trials"][0] for c in run.cells}
    assert got["drop/hind@0.05"]["outcome"] == SUCCESS
    assert got["drop/hind@0.05"]["feet_on_plank_final"] == {"RR": True, "RL": True}
    assert got["drop/front@0.16"]["outcome"] == SUCCESS  # pitched 0.49 rad by geometry, yet stable
    assert got["drop/flat"]["outcome"] == SUCCESS
    for t in got.values():
        assert t["touchdown_time"] - t["takeoff_time"] > 0.1 and t["stabilised_time"] is not None

    limp = eval_env_cfg(env_cfg, 1, 1)
    limp.control.kp, limp.control.kd = 0.0, 0.0
    # on slippery ground: with the MJCF's elliptic cone the limp robot's feet stick at friction 0.9 and it folds onto
    # its legs with the trunk clear (scored S); at 0.3 they slide out as they did with the pyramidal cone
    cells, trials = _drop_trials(ref, [("flat", 0.0, 0.10)], friction=0.3)
    run = evaluate(zero_policy, JumpEnv, limp, ref, cells, _small_cfg(num_trials=1), trials=trials)
    assert run.cells[0]["trials"][0]["outcome"] == FAIL
    assert run.cells[0]["trials"][0]["reason"] == "base_collision"

    def bang_bang(obs):
        bang_bang.k += 1
        return torch.full((obs["policy"].shape[0], 12), 10.0 if bang_bang.k % 2 else -10.0)

    bang_bang.k = 0
    run = evaluate(bang_bang, JumpEnv, env_cfg, ref, cells, _small_cfg(num_trials=1), trials=trials)
    rec = run.cells[0]["trials"][0]
    assert rec["outcome"] == FAIL and "torque_limit" in rec["reasons"]
    assert rec["max_saturated_time"] > Thresholds().max_saturated_time


# ----------------------------------------------------------------------------- scoring, synthetic traces
def _synthetic(touch_at: float = 0.3, settle_at: float = 0.6, feet_z=None, feet_xy=None, T: int = 100,
               dt: float = 0.02) -> TrialTrace:
    """A robot that stands, flies from 0.1 s to ``touch_at``, moves until ``settle_at``, then stands still."""
    t = np.arange(1, T + 1) * dt
    quat = np.tile([1.0, 0, 0, 0], (T, 1))
    lin = np.zeros((T, 3))
    lin[t < settle_at] = [0.5, 0, 0]
    contact = np.ones((T, 4), bool)
    contact[(t > 0.1) & (t < touch_at)] = False
    foot = np.zeros((T, 4, 3))
    foot[:, :, :2] = feet_xy if feet_xy is not None else [[0.98, -0.13], [0.98, 0.13], [0.62, -0.13], [0.62, 0.13]]
    foot[:, :, 2] = 0.02 if feet_z is None else feet_z
    dec = 4
    return TrialTrace(dt=dt, physics_dt=dt / dec, trigger_time=0.04, t=t, base_pos=np.zeros((T, 3)), base_quat=quat,
                      base_lin_vel=lin, base_ang_vel=np.zeros((T, 3)), foot_pos=foot, foot_contact=contact,
                      trunk_contact=np.zeros(T, bool), substep_torque=np.zeros((T * dec, 12)),
                      substep_joint_vel=np.zeros((T * dec, 12)))


def test_synthetic_outcomes_S_WS_M_F():
    th = Thresholds()
    plank = Box.on_ground(0.62, 0.0, 0.1, 0.2, 0.10)  # under both hind feet
    groups = (("RR", "RL"),)
    on_plank = np.where(np.arange(4) >= 2, 0.12, 0.02)  # hind feet rest on the 10 cm plank
    res = score_trial(_synthetic(feet_z=on_plank), groups, [plank], th)  # lands on it and stays: S
    assert (res.outcome, res.score, res.reason, res.missed_plank) == (SUCCESS, 1.0, "ok", False)

    hop = _synthetic(feet_z=on_plank)  # the hind feet land on the plank, then hop back off it to the ground
    late = hop.t > 0.5
    hop.foot_pos[late, 2:, 0] = 0.40
    hop.foot_pos[late, 2:, 2] = 0.02
    res = score_trial(hop, groups, [plank], th)
    assert (res.outcome, res.score, res.reason, res.missed_plank) == (WEAK_SUCCESS, 0.8, "hopped_off", False)
    assert res.feet_touched_plank == {"RR": True, "RL": True}
    assert res.feet_on_plank_final == {"RR": False, "RL": False}

    # landed short, in front of the plank, and stood there: the feet never touched it. Not WS (nothing hopped off):
    # a miss, scored as a failure of the jump
    res = score_trial(_synthetic(), groups, [plank], th)
    assert (res.outcome, res.score, res.reason, res.missed_plank) == (MISSED, 0.0, "missed_plank", True)
    assert res.feet_touched_plank == {"RR": False, "RL": False} and res.reasons == []

    one = _synthetic(feet_z=np.where(np.arange(4) == 2, 0.12, 0.02))  # RR on the plank, RL beside it (x 0.40)
    one.foot_pos[:, 3, 0] = 0.40
    res = score_trial(one, groups, [plank], th)
    assert (res.outcome, res.score, res.reason) == (MISSED, 0.0, "missed_some_feet")
    assert res.feet_touched_plank == {"RR": True, "RL": False}

    hover = _synthetic(feet_z=on_plank)  # RL held over the plank top after touch-down, never in contact: not S
    hover.foot_contact[hover.t >= 0.3, 3] = False
    res = score_trial(hover, groups, [plank], th)
    assert (res.outcome, res.reason) == (MISSED, "missed_some_feet")
    assert res.feet_on_plank_final == {"RR": True, "RL": True}

    slow = _synthetic(feet_z=on_plank, touch_at=0.3, settle_at=0.3 + th.settle_time + 0.1)
    res = score_trial(slow, groups, [plank], th)
    assert (res.outcome, res.score, res.reason) == (FAIL, 0.0, "not_stabilised")

    fell = _synthetic(feet_z=on_plank)
    fell.trunk_contact[-3:] = True
    assert score_trial(fell, groups, [plank], th).reason == "base_collision"

    tipped = _synthetic(feet_z=on_plank)
    roll = 1.0  # rad, beyond max_roll, at the very end only
    tipped.base_quat[-2:] = [np.cos(roll / 2), np.sin(roll / 2), 0, 0]
    assert score_trial(tipped, groups, [plank], th).reason == "fell_after_stabilising"

    stand = _synthetic()
    stand.foot_contact[:] = True  # never airborne: the jump did not happen
    assert score_trial(stand, (), [], th).reason == "no_takeoff"
    missed_and_fell = _synthetic()  # beside the plank and fell: F (the fall decides), and it counts as a miss
    missed_and_fell.trunk_contact[-3:] = True
    res = score_trial(missed_and_fell, groups, [plank], th)
    assert (res.outcome, res.reason, res.missed_plank) == (FAIL, "base_collision", True)
    assert score_trial(_synthetic(), (), [], th).missed_plank is None  # flat ground: nothing to miss


def test_cell_score_counts_misses_apart_and_reports_the_miss_rate():
    """Two S, one WS, one M, one F that also missed: score (1 + 1 + 0.8 + 0 + 0) / 5, miss rate 2 / 5."""
    from legged_jump.eval.scoring import cell_score

    th = Thresholds()
    plank = Box.on_ground(0.62, 0.0, 0.1, 0.2, 0.10)
    groups = (("RR", "RL"),)
    on_plank = np.where(np.arange(4) >= 2, 0.12, 0.02)
    hop = _synthetic(feet_z=on_plank)
    hop.foot_pos[hop.t > 0.5, 2:, 0] = 0.40
    hop.foot_pos[hop.t > 0.5, 2:, 2] = 0.02
    fell = _synthetic()
    fell.trunk_contact[-3:] = True
    traces = [_synthetic(feet_z=on_plank), _synthetic(feet_z=on_plank), hop, _synthetic(), fell]
    c = cell_score([score_trial(tr, groups, [plank], th) for tr in traces])
    assert c["counts"] == {"S": 2, "WS": 1, "M": 1, "F": 1}
    assert c["success_rate"] == pytest.approx(2.8 / 5)
    assert c["miss_rate"] == pytest.approx(2 / 5)
    assert cell_score([score_trial(_synthetic(), (), [], th)])["miss_rate"] is None


def test_landing_accuracy_against_the_plan():
    """Feet landing 3 cm behind their planned spots (narrow plan), trunk 5 cm short: errors 0.03 and 0.05 m."""
    from legged_jump.eval.records import landing_accuracy

    ref = JumpReference.load(REFERENCES_DIR / "jump_narrow_0.8.npz")
    spots = planned_touchdown_feet(ref)
    tr = _synthetic(feet_xy=spots[:, :2] - [0.03, 0.0])
    tr.base_pos[:, :2] = ref.base_pos[-1][:2] - [0.05, 0.0]
    res = score_trial(tr, (), [], Thresholds())
    acc = landing_accuracy(tr, res, ref)
    assert acc["landing_error"] == pytest.approx(0.05, abs=1e-9)
    assert acc["jump_distance"] == pytest.approx(ref.base_pos[-1][0] - 0.05)
    assert list(acc["foot_error_touchdown"].values()) == pytest.approx([0.03] * 4, abs=1e-5)
    assert list(acc["foot_error_final"].values()) == pytest.approx([0.03] * 4, abs=1e-5)


def test_torque_tolerance_counts_consecutive_physics_steps():
    th = Thresholds(torque_tolerance=0.5, max_saturated_time=0.05)
    tr = _synthetic()
    k = th.saturation_steps(tr.physics_dt)  # 10 steps at 5 ms
    assert k == 10
    tr.substep_torque[100:100 + k, 4] = 33.2  # at the limit within tolerance, exactly k steps: allowed
    assert "torque_limit" not in score_trial(tr, (), [], th, torque_limit=33.5).reasons
    tr.substep_torque[100 + k, 4] = -33.5  # one more consecutive step: fail
    assert score_trial(tr, (), [], th, torque_limit=33.5).reason == "torque_limit"
    assert Thresholds().saturation_steps(0.001) == 50  # the same 50 ms at the sim-to-sim dt


# -------------------------------------------------------------------------------------------- energy
def test_energy_integration_hand_case():
    """tau = 2 N m, qdot = -3 rad/s on the FL thigh for 1 s at dt 1 ms: 6 J consumed (|P|), 0 J positive work."""
    dt, n = 0.001, 1000
    tau, qd = np.zeros((n, 12)), np.zeros((n, 12))
    tau[:, 4], qd[:, 4] = 2.0, -3.0
    cum = cumulative_energy(tau, qd, dt)
    assert cum[-1] == pytest.approx([0.0, 6.0, 0.0, 0.0])
    assert cum[499, 1] == pytest.approx(3.0)
    assert leg_energy(tau, qd, dt, mode="positive").sum() == pytest.approx(0.0)
    tau[:, 9], qd[:, 9] = 1.5, 2.0  # RL hip: 3 W, positive work
    time = np.arange(1, n + 1) * dt
    window = energy_between(tau, qd, dt, 0.25, 0.75, time)
    assert window == pytest.approx([0.0, 3.0, 0.0, 1.5])
    with pytest.raises(ValueError, match="unknown energy mode"):
        leg_energy(tau, qd, dt, mode="joules")


# --------------------------------------------------------------------- determinism, outputs, figures
def test_fixed_seed_same_results_and_outputs_render(task, tmp_path):
    env_cfg, train_cfg, ref = task
    cfg = _small_cfg()
    cells = build_cells(["landing", "slippery", "flat"], "front,hind_right", "0.10", cfg)
    run_a = evaluate(zero_policy, JumpEnv, env_cfg, ref, cells, cfg)
    run_b = evaluate(zero_policy, JumpEnv, env_cfg, ref, cells, _small_cfg(max_envs=2))  # other batches
    assert json.dumps(run_a.cells) == json.dumps(run_b.cells)
    assert all(c["num_trials"] == 2 for c in run_a.cells)
    slip = next(c for c in run_a.cells if c["suite"] == "slippery")
    assert all(0.2 <= t["board_friction"] <= 0.3 for t in slip["trials"])  # the soaped board under the landing
    assert all(t["plank_friction"] >= 0.7 and t["friction"] >= 0.7 for t in slip["trials"])  # wooden plank, floor
    assert [c["reason"] for c in run_a.cells[0]["trials"]] == ["no_takeoff"] * 2  # the zero policy never jumps

    paths = write_outputs(run_a, tmp_path / "a", label="zero")
    for key in ("json", "markdown", "traces", "polar", "energy", "joint_tracking_landing", "roll_pitch_slippery"):
        assert paths[key].is_file() and paths[key].stat().st_size > 1000, key
    saved = json.loads(paths["json"].read_text())
    assert saved["meta"]["thresholds"]["settle_time"] == 1.0 and len(saved["cells"]) == len(cells)
    assert "| front |" in paths["markdown"].read_text()

    init = evaluate(PolicySource("init", train_cfg), JumpEnv, env_cfg, ref, cells[:1], cfg)  # a fresh rsl-rl actor
    assert init.meta["policy"]["kind"] == "init"
    write_outputs(init, tmp_path / "b", label="init", figures=False)
    out = compare_results([tmp_path / "a", tmp_path / "b"], tmp_path / "cmp")
    assert out["polar"].is_file() and "Δ" in out["markdown"].read_text()


def test_elastic_band_pulls_toward_the_anchor(task):
    band = BandCfg(stiffness=100.0, rest_length=0.5, anchor=(0.0, -1.0, 0.0))
    foot = torch.tensor([[0.0, 0.0, 0.0], [0.0, -0.7, 0.0]])
    anchor = torch.tensor([[0.0, -1.0, 0.0], [0.0, -1.0, 0.0]])
    f = elastic_band_force(foot, anchor, band)
    assert f[0].tolist() == pytest.approx([0.0, -50.0, 0.0])  # 0.5 m stretch * 100 N/m toward the anchor
    assert f[1].tolist() == pytest.approx([0.0, 0.0, 0.0])  # slack: a band does not push

    env_cfg, _, ref = task
    cfg = _small_cfg(num_trials=1, band=BandCfg(stiffness=150.0))
    cells = build_cells(["band", "flat"], cfg=cfg)
    run = evaluate(zero_policy, JumpEnv, env_cfg, ref, cells, cfg)
    band_tr, _ = run.traces["band/flat#0"]
    flat_tr, _ = run.traces["flat/flat#0"]
    assert band_tr.band_force.min() > 0
    rl = FEET.index("RL")
    assert band_tr.foot_pos[-1, rl, 1] < flat_tr.foot_pos[-1, rl, 1] - 0.005  # dragged toward the robot's right
    k = torch.tensor([[100.0], [0.0]])  # per-world stiffness (the band_sweep suite's cells in one batch)
    torch.testing.assert_close(elastic_band_force(foot, anchor, band, k), f * torch.tensor([[1.0], [0.0]]))


def test_band_sweep_cells_pull_with_their_own_stiffness(task):
    """Two cells of one batch, 10 and 40 N/m: the band force at the first step (same start, same stretch) is in
    the ratio of the stiffnesses, and each cell's record says its stiffness."""
    env_cfg, _, ref = task
    cfg = _small_cfg(num_trials=1)
    flat = parse_scenario("flat")
    cells = [Cell("band_sweep", flat, band=True, band_stiffness=k) for k in (10.0, 40.0)]
    run = evaluate(zero_policy, JumpEnv, env_cfg, ref, cells, cfg)
    soft, _ = run.traces["band_sweep/flat@k10#0"]
    stiff, _ = run.traces["band_sweep/flat@k40#0"]
    assert float(soft.band_force[0]) > 0
    assert float(stiff.band_force[0]) == pytest.approx(4 * float(soft.band_force[0]), rel=1e-4)
    assert [c["band_stiffness"] for c in run.cells] == [10.0, 40.0]


def test_sim_to_sim_runs_pd_at_1khz(task):
    env_cfg, _, ref = task
    ecfg = eval_env_cfg(env_cfg, 2, 10, sim_dt=0.001)
    assert (ecfg.sim.dt, ecfg.sim.decimation) == (0.001, 20)
    with pytest.raises(ValueError, match="does not divide"):
        eval_env_cfg(env_cfg, 2, 10, sim_dt=0.003)
    cfg = _small_cfg(num_trials=1, sim_dt=0.001)
    run = evaluate(zero_policy, JumpEnv, env_cfg, ref, build_cells(["flat"], cfg=cfg), cfg)
    assert run.meta["sim_dt"] == 0.001 and run.meta["decimation"] == 20
    tr, _ = run.traces["flat/flat#0"]
    assert tr.substep_torque.shape[0] == 20 * tr.num_steps



def test_action_noise_is_seeded_and_changes_the_jump(task):
    """``action_noise`` perturbs every action as PPO's exploration does: the same seed gives the same trace, and
    the noisy jump is not the deterministic one (the training's noise shortens the push: docs/training.md)."""
    env_cfg, _, ref = task
    cells = build_cells(["flat"], cfg=_small_cfg(num_trials=1))
    runs = [evaluate(zero_policy, JumpEnv, env_cfg, ref, cells, _small_cfg(num_trials=1, action_noise=s))
            for s in (0.0, 0.5, 0.5)]
    feet = [r.traces["flat/flat#0"][0].foot_pos for r in runs]
    np.testing.assert_array_equal(feet[1], feet[2])
    assert np.abs(feet[1] - feet[0]).max() > 0.01
    assert runs[1].meta["action_noise"] == 0.5 and runs[0].meta["action_noise"] == 0.0
    with pytest.raises(ValueError, match="--action_noise"):
        _small_cfg(action_noise=-0.1)

# ------------------------------------------------------------------------------------------ bad input
def test_bad_scenarios_and_heights_are_refused_clearly():
    with pytest.raises(ValueError, match="unknown scenario 'diagonal'.*front_left"):
        parse_scenario("diagonal")
    with pytest.raises(ValueError, match=r"unknown foot \['XX'\]"):
        parse_scenario("FR+XX")
    with pytest.raises(ValueError, match="unknown height 'tall'"):
        parse_heights("0.05,tall")
    with pytest.raises(ValueError, match="in metres"):
        parse_heights("10")
    with pytest.raises(ValueError, match="outside"):
        parse_heights([0.0])
    with pytest.raises(ValueError, match="unknown suite 'windy'"):
        build_cells("windy")
    assert [s.name for s in parse_scenarios("front,front,FL/RR")] == ["front", "FL/RR"]
    with pytest.raises(ValueError, match="unknown scenario"):  # the CLI fails before loading anything
        main(["--policy", "zero", "--scenarios", "front,sideways", "--trials", "1"])
    with pytest.raises(ValueError, match="clearance"):
        make_planks(parse_scenario("front"), 0.05, np.zeros((4, 3)), PlankCfg())


def test_policy_with_wrong_observation_size_is_refused(task, tmp_path):
    env_cfg, train_cfg, ref = task
    lin = torch.nn.Linear(10, 12)
    onnx_path, jit_path = tmp_path / "small.onnx", tmp_path / "small.pt"
    torch.onnx.export(lin, (torch.zeros(2, 10),), str(onnx_path), input_names=["obs"], output_names=["actions"],
                      dynamic_axes={"obs": {0: "batch"}, "actions": {0: "batch"}}, opset_version=18, dynamo=False)
    torch.jit.script(lin).save(str(jit_path))
    cells = build_cells(["flat"], cfg=_small_cfg(num_trials=1))
    for path in (onnx_path, jit_path):
        with pytest.raises(PolicyMismatchError, match=r"size (10|55)|observations of size"):
            evaluate(PolicySource(str(path), train_cfg), JumpEnv, env_cfg, ref, cells, _small_cfg(num_trials=1))


# ------------------------------------------------------------------------------------ CLI on a real run
def test_cli_on_a_trained_run_checkpoint_export_and_sim_to_sim(tmp_path, monkeypatch, capsys):
    """An (untrained) run folder as train.py writes it, evaluated from its checkpoint and from its ONNX export at
    dt 1 ms, then compared."""
    from legged_jump.rl.export import export_policy

    monkeypatch.setenv("LEGGED_JUMP_LOGS", str(tmp_path / "logs"))
    task = "a1_jump_flat"
    cfg, _ = task_registry.get_cfgs(task)
    cfg.env.num_envs = 2
    env, _ = task_registry.make_env(task, env_cfg=cfg)
    runner, _, log_dir = make_task_runner(env, task)
    runner.save(str(log_dir / "model_0.pt"))
    onnx = export_policy(runner.alg.get_policy(), env.num_obs, log_dir / "exported")["onnx"]

    common = ["--task", task, "--suite", "flat,landing", "--scenarios", "front", "--heights", "0.05",
              "--trials", "1", "--nthread", "1", "--no_figures"]
    a = main(common + ["--out", str(tmp_path / "ckpt")])
    printed = capsys.readouterr().out
    assert f"Results written to {(tmp_path / 'ckpt').resolve()}" in printed
    res = json.loads(a["json"].read_text())
    assert res["meta"]["policy"]["kind"] == "checkpoint" and res["meta"]["checkpoint"].endswith("model_0.pt")
    b = main(common + ["--policy", str(onnx), "--sim_dt", "0.001", "--out", str(tmp_path / "onnx")])
    res_b = json.loads(b["json"].read_text())
    assert res_b["meta"]["run_dir"] == str(log_dir)  # the export picked up its run's config and plan
    assert (res_b["meta"]["sim_dt"], res_b["meta"]["decimation"]) == (0.001, 20)
    cmp = main(["--compare", f"{tmp_path / 'ckpt'},{tmp_path / 'onnx'}", "--labels", "dt5ms,dt1ms",
                "--out", str(tmp_path / "cmp"), "--no_figures"])
    assert "dt1ms" in cmp["markdown"].read_text()


def test_eval_env_records_falls_instead_of_resetting(task):
    """Every episode-ending switch of training is off in evaluation: a reset mid-trial would read as divergence."""
    env_cfg, _, _ = task
    ecfg = eval_env_cfg(env_cfg, 2, 10)
    assert not ecfg.termination.base_collision
    assert ecfg.termination.max_base_pos_error == 0.0 and ecfg.termination.max_tilt == 0.0


def test_slippery_board_lies_under_the_landing_and_not_under_the_push(task):
    """The paper's Fig. 9 set-up: the robot pushes off ordinary ground and lands on the soaped board; the plank on
    the board is wood."""
    from legged_jump.eval.scenarios import planned_start_feet, planned_touchdown_feet, sample_trials
    from legged_jump.eval.scene import trial_model

    env_cfg, _, ref = task
    cfg = _small_cfg()
    cell = next(c for c in build_cells(["slippery"], "front", "0.10", cfg))
    trial = sample_trials(cell, 0, 1, ref, np.random.default_rng(0))[0]
    board = trial.board
    assert board is not None and 0.2 <= trial.board_friction <= 0.3
    assert board.covers(planned_touchdown_feet(ref)[:, :2]).all()
    assert not board.covers(planned_start_feet(ref)[:, :2]).any()
    assert board.top == pytest.approx(0.002)
    m = trial_model(env_cfg, trial)
    boxes = [m.geom(i) for i in range(m.ngeom) if m.geom(i).name.startswith("box_")]
    assert boxes[-1].friction[0] == pytest.approx(trial.board_friction)  # the board, soaped
    assert all(b.friction[0] >= 0.7 for b in boxes[:-1])  # the plank: wood
    assert m.geom("terrain").friction[0] == pytest.approx(trial.friction) and trial.friction >= 0.7


def test_failures_split_into_falls_touches_and_others():
    """The tables tell a policy whose trunk brushes a plank and then stands from one that tips over."""
    from legged_jump.eval.scoring import fail_kind

    assert fail_kind("F", ["base_collision", "not_stabilised"]) == "fall"
    assert fail_kind("F", ["fell_after_stabilising"]) == "fall"
    assert fail_kind("F", ["base_collision"]) == "touch"  # touched, then stabilised in time
    assert fail_kind("F", ["no_takeoff"]) == "other" and fail_kind("F", ["torque_limit"]) == "other"
    assert fail_kind("S", []) is None and fail_kind("M", []) is None


def test_tracking_trace_records_the_setpoint_the_pd_ran():
    """In residual mode (the A1 tasks) a zero action steers the PD to the plan: the trace's q_a is then the plan's
    angle at every step (it used to be the homing posture, which no A1 task ever commanded)."""
    from legged_jump.eval.runner import make_eval_env, rollout_batch
    from legged_jump.eval.scenarios import sample_trials

    env_cfg, _ = task_registry.get_cfgs("a1_jump_flat")
    env_cfg.sim.nthread = 1
    ref = task_registry.get("a1_jump_flat").reference_loader(env_cfg)
    cell = build_cells(["flat"], "front", "0.05", _small_cfg())[0]
    trials = sample_trials(cell, 0, 2, ref, np.random.default_rng(0))
    env = make_eval_env(JumpEnv, eval_env_cfg(env_cfg, 2, 60), ref, trials, nthread=1)
    tr = rollout_batch(env, zero_policy, trials, num_steps=60)
    np.testing.assert_allclose(tr.arrays["joint_target"], tr.arrays["ref_joint_pos"], atol=1e-6)
    assert np.ptp(tr.arrays["joint_target"][:, 0, 1]) > 0.3  # the plan moves the thigh: not a constant posture
