"""The flight foot clearance (``PlannerCfg.flight_foot_clearance``): the feet are drawn up in flight so that a plank
as high as the landing grid's 16 cm one is cleared, and nothing else about the jump changes.

Checked on the shipped plans (the plain forward jump and the A1 forward tasks' 24 cm one) with MuJoCo kinematics,
so the heights are the MJCF's, not the planner's own model of them.
"""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pytest

from legged_jump import REFERENCES_DIR
from legged_jump.conventions import LEGS
from legged_jump.eval.scenarios import planned_first_contact, planned_touchdown_feet
from legged_jump.planning import (
    InfeasibleJumpError,
    JumpReference,
    JumpTarget,
    PlannerCfg,
    default_plan_cfg,
    default_robot,
)
from legged_jump.planning.config import plan_hash

CLEAR = "jump_forward_0.8_clear0.24.npz"


@pytest.fixture(scope="module")
def plans() -> tuple[JumpReference, JumpReference]:
    return JumpReference.load(REFERENCES_DIR / "jump_forward_0.8.npz"), JumpReference.load(REFERENCES_DIR / CLEAR)


def _flight(ref: JumpReference) -> np.ndarray:
    return (ref.t > ref.t_takeoff) & (ref.t < ref.t_touchdown)


def _mujoco_foot_bottoms(ref: JumpReference, rows: np.ndarray) -> np.ndarray:
    """Lowest point of each foot sphere (N, 4) at the given record rows, by MuJoCo forward kinematics."""
    robot = default_robot()
    model = robot.model
    data = mujoco.MjData(model)
    sites = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{leg}_foot") for leg in LEGS]
    out = []
    for i in np.flatnonzero(rows):
        data.qpos[:3] = ref.base_pos[i]
        data.qpos[3:7] = ref.base_quat[i]
        data.qpos[7:19] = ref.joint_pos[i]
        mujoco.mj_kinematics(model, data)
        out.append([data.site_xpos[s][2] - robot.foot_radius for s in sites])
    return np.asarray(out)


def test_feet_peak_at_the_clearance_by_mujoco_kinematics(plans):
    plain, clear = plans
    peak_plain = _mujoco_foot_bottoms(plain, _flight(plain)).max(axis=0)
    peak_clear = _mujoco_foot_bottoms(clear, _flight(clear)).max(axis=0)
    assert np.all(peak_plain < 0.16)  # why the option exists: the plain swing meets a 16 cm plank at its side
    np.testing.assert_allclose(peak_clear, 0.24, atol=2e-3)


def test_the_stance_and_the_landing_are_untouched(plans):
    plain, clear = plans
    # the same NLP solved in another process: equal to IPOPT's tolerance, not bit for bit
    assert clear.t_takeoff == pytest.approx(plain.t_takeoff, abs=1e-5)
    assert clear.t_touchdown == pytest.approx(plain.t_touchdown, abs=1e-5)
    stance = plain.t <= plain.t_takeoff
    np.testing.assert_allclose(clear.joint_pos[stance], plain.joint_pos[stance], atol=1e-4)
    np.testing.assert_allclose(clear.grf[stance], plain.grf[stance], atol=0.05)  # N
    np.testing.assert_allclose(clear.com_pos, plain.com_pos, atol=1e-5)  # the ballistic CoM is the same
    after = plain.t >= plain.t_touchdown
    np.testing.assert_allclose(clear.joint_pos[after], plain.joint_pos[after], atol=1e-4)
    np.testing.assert_allclose(clear.foot_pos[after], plain.foot_pos[after], atol=1e-4)


def test_a_16cm_plank_is_reached_from_above(plans):
    _, clear = plans
    spots = planned_touchdown_feet(clear)
    early = planned_first_contact(clear, 0.16)
    reach = spots[:, 0] - early[:, 0]
    assert np.all(reach > 0.10), reach  # the feet come down onto the top, 0.24 m before their spots


def test_the_clearance_is_part_of_the_plan_hash():
    """Same target and stance, another flight: another plan, so another cache entry and shipped file."""
    robot = default_robot().fingerprint()
    target = JumpTarget(0.8)
    assert plan_hash(target, default_plan_cfg(CLEAR), robot) != plan_hash(target, PlannerCfg(), robot)
    assert JumpReference.load(REFERENCES_DIR / CLEAR).meta["cfg_hash"] == plan_hash(target, default_plan_cfg(CLEAR), robot)


def test_an_unreachable_clearance_is_refused_with_its_reason(tmp_path):
    from legged_jump.planning import plan_jump

    with pytest.raises(InfeasibleJumpError, match="flight_foot_clearance"):
        plan_jump(JumpTarget(0.8), replace(PlannerCfg(), flight_foot_clearance=0.45), cache_dir=tmp_path)
    assert not list(tmp_path.iterdir())
