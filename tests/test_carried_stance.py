"""A stance that carries the trunk (session 13): ``CostWeights.support`` and ``PlannerCfg.min_total_normal_force``.

The default plan lets the four normal forces drop to 0.2 body weights for a tenth of a second between the front
push and the final push; every PPO continuation on it learnt to hop off the ground there (docs/planner.md). These
tests check that the two options do what they say on the plans themselves (the forces the NLP returns), that they
stay out of the plan hash while off (so the shipped plans are not made stale), and that a task asks for the
carried plan through its config and gets the shipped file.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from legged_jump.planning import (
    CostWeights,
    InfeasibleJumpError,
    JumpPlanner,
    JumpReference,
    JumpTarget,
    PlannerCfg,
    default_robot,
)
from legged_jump.planning.cache import REFERENCES_DIR
from legged_jump.planning.config import CARRIED_STANCE, plan_hash

DEFAULT_FILE = "jump_forward_0.8_clear0.24.npz"
CARRIED_FILE = "jump_forward_0.8_clear0.24_carried.npz"


@pytest.fixture(scope="module")
def robot():
    return default_robot()


def _total_normal_force(ref: JumpReference, robot) -> np.ndarray:
    """Sum of the four planned normal forces at each stance knot, in body weights."""
    return np.asarray(ref.knots["stance_grf"])[:, :, 2].sum(axis=1) / (robot.mass * 9.81)


def test_options_at_their_off_value_leave_the_hash_alone(robot):
    fp = robot.fingerprint()
    target = JumpTarget()
    base = plan_hash(target, PlannerCfg(), fp)
    explicit_off = PlannerCfg(min_total_normal_force=0.0, weights=replace(CostWeights(), support=0.0))
    assert plan_hash(target, explicit_off, fp) == base
    assert plan_hash(target, PlannerCfg(min_total_normal_force=0.5), fp) != base
    assert plan_hash(target, PlannerCfg(weights=CostWeights(support=3.0)), fp) != base


def test_floor_outside_its_range_is_refused_before_building_anything():
    for value in (1.2, -0.1):  # a stance cannot crouch while pushing the whole weight; a negative floor means nothing
        with pytest.raises(InfeasibleJumpError, match="min_total_normal_force"):
            JumpPlanner(PlannerCfg(min_total_normal_force=value))


def test_shipped_carried_plan_carries_the_trunk_and_the_default_does_not(robot):
    """The shipped carried plan (support 3, force_rate 10) keeps >= 0.75 body weights on the ground over the whole
    stance before the last knot; the default plan of the same jump drops to 0.2. Both land the same jump."""
    default = JumpReference.load(REFERENCES_DIR / DEFAULT_FILE)
    carried = JumpReference.load(REFERENCES_DIR / CARRIED_FILE)
    assert carried.meta["solver"]["status"] == "Solve_Succeeded"
    carried_total = _total_normal_force(carried, robot)[:-1]
    default_total = _total_normal_force(default, robot)[:-1]
    assert carried_total.min() >= 0.75
    assert default_total.min() <= 0.3
    np.testing.assert_allclose(carried.knots["landing_com_target"], default.knots["landing_com_target"], atol=1e-6)
    assert carried.t_takeoff > default.t_takeoff  # the longer, gentler push that carrying the weight costs


def test_min_total_normal_force_rows_hold(robot):
    """A coarse plan (20 + 20 knots) with a 0.6 body-weight floor: every interior stance knot has the four normal
    forces summing to at least 0.6 (to IPOPT's tolerance); without the floor the same plan dips below it."""
    coarse = PlannerCfg(n_stance=20, n_flight=20)
    target = JumpTarget(distance=0.8)
    floored = JumpPlanner(replace(coarse, min_total_normal_force=0.6)).solve(target)
    total = _total_normal_force(floored, robot)
    assert total[1:-1].min() >= 0.6 - 1e-6
    free = JumpPlanner(coarse).solve(target)
    assert _total_normal_force(free, robot)[1:-1].min() < 0.6


def test_task_config_asks_for_the_shipped_carried_plan():
    """``reference.stance_support`` / ``reference.force_rate`` reach the planner's weights, and CARRIED_STANCE on
    the rough task's jump is the shipped file (a cache hit: the hash matches, nothing is solved)."""
    import envs  # noqa: F401  (registers the tasks)
    from legged_jump.planning import robot_from_file
    from legged_jump.planning.cache import find_plan
    from legged_jump.utils.task_registry import task_registry

    env_cfg, _ = task_registry.get_cfgs("a1_jump_rough")
    env_cfg.reference.stance_support = CARRIED_STANCE["support"]
    env_cfg.reference.force_rate = CARRIED_STANCE["force_rate"]
    env_cfg.reference.stance_min_normal_force = PlannerCfg().min_normal_force  # the rough tasks' default is 0.15
    request = env_cfg.planner_request()
    assert request.planner.weights.support == CARRIED_STANCE["support"]
    assert request.planner.weights.force_rate == CARRIED_STANCE["force_rate"]
    digest = plan_hash(request.target, request.planner, robot_from_file(request.robot_file).fingerprint())
    found = find_plan(digest)
    assert found is not None and found.name == CARRIED_FILE


def test_carried_plan_with_the_front_pair_loaded():
    """``reference.stance_min_normal_force=0.15`` on the carried stance: each foot keeps 0.15 body weights (the
    front pair 0.3, where the plain carried plan lets it ride 0.1 with the CoM 9 cm back over the hind feet), and
    the task finds the shipped file."""
    import envs  # noqa: F401  (registers the tasks)
    from legged_jump.planning import robot_from_file
    from legged_jump.planning.cache import find_plan
    from legged_jump.utils.task_registry import task_registry

    robot = default_robot()
    ref = JumpReference.load(REFERENCES_DIR / "jump_forward_0.8_clear0.24_carried_floor0.15.npz")
    fz = np.asarray(ref.knots["stance_grf"])[:-1, :, 2] / (robot.mass * 9.81)
    assert fz.min() >= 0.15 - 1e-6 and fz[:, :2].sum(axis=1).min() >= 0.3 - 1e-6
    carried = JumpReference.load(REFERENCES_DIR / CARRIED_FILE)
    assert np.asarray(ref.knots["stance_com_pos"])[:, 0].min() > np.asarray(carried.knots["stance_com_pos"])[:, 0].min()
    for task in ("a1_jump_rough", "a1_jump_rough_norelax"):  # the rough tasks' default plan since session 17
        env_cfg, _ = task_registry.get_cfgs(task)
        request = env_cfg.planner_request()
        found = find_plan(plan_hash(request.target, request.planner, robot_from_file(request.robot_file).fingerprint()))
        assert found is not None and found.name == "jump_forward_0.8_clear0.24_carried_floor0.15.npz", task
