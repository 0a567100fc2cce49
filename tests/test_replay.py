"""Open-loop replay of the shipped plans through the training control law: the jump the robot makes is the jump
that was planned.

Zero residual actions in the A1 tasks' env (Kp 20, Kd 0.8, the plan's inverse-dynamics feedforward and targets at
every physics substep, the elliptic contact cone): every foot must touch down within 5 cm of its planned foothold
and the trunk within 5 cm of the plan's trunk position at touch-down, at ground friction 0.8 and 1.0. (After the
touch-down the plan only holds its landing posture; arriving at 1.9 m/s the open-loop robot skids and pitches over:
the landing is the policy's job, so nothing after the touch-down is asserted here.)
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

import envs  # noqa: F401
from envs.a1.a1_jump_config import A1JumpFlatCfg, A1JumpNarrowCfg, A1JumpWideCfg
from legged_jump.utils.task_registry import task_registry

TASKS = {"forward": A1JumpFlatCfg, "narrow": A1JumpNarrowCfg, "wide": A1JumpWideCfg}
FRICTIONS = (0.8, 1.0)
TOLERANCE = 0.05  # m


def replay(cfg_cls: type, friction: float) -> dict:
    """One open-loop jump at ``friction``: feet xy at their first contact after lift-off and the trunk xy at the
    first touch-down, against the plan (world frame, m)."""
    cfg = cfg_cls()
    cfg.env.num_envs = 1
    cfg.observations.add_noise = False
    cfg.init_state.joint_noise = 0.0
    cfg.init_state.reference_init_prob = 0.0
    cfg.termination.max_base_pos_error = 0.0
    cfg.termination.max_tilt = 0.0
    cfg.termination.base_collision = False
    cfg.domain_rand.friction_range = [friction, friction]
    cfg.domain_rand.num_friction_variants = 1
    cfg.domain_rand.trigger_jitter = False
    cfg.trigger.time_range = [0.3, 0.3]
    env, _ = task_registry.make_env("a1_jump_flat", env_cfg=cfg)
    ref = env.reference
    origin = env.env_origins[0].numpy()
    planned_feet = ref.at(ref.t_touchdown)["foot_pos"][:, :2] + origin[:2]
    planned_trunk = ref.at(ref.t_touchdown)["base_pos"][:2] + origin[:2]
    feet = np.full((4, 2), np.nan)
    trunk = None
    airborne = False
    for _ in range(int((0.3 + ref.t_touchdown + 0.3) / env.step_dt)):
        env.step(torch.zeros(1, 12))
        contact = env.state.foot_contact[0].numpy()
        airborne |= not contact.any()
        if not airborne:
            continue
        if contact.any() and trunk is None:
            trunk = env.state.base_pos[0, :2].numpy().copy()
        for f in np.flatnonzero(contact & np.isnan(feet[:, 0])):
            feet[f] = env.state.foot_pos[0, f, :2].numpy()
    assert airborne and trunk is not None, "the replay never left the ground or never came back"
    return {
        "feet": np.linalg.norm(feet - planned_feet, axis=1),
        "trunk": float(np.linalg.norm(trunk - planned_trunk)),
    }


@pytest.mark.parametrize("friction", FRICTIONS)
@pytest.mark.parametrize("name", list(TASKS))
def test_open_loop_replay_lands_on_the_planned_footholds(name, friction):
    err = replay(TASKS[name], friction)
    assert np.all(np.isfinite(err["feet"])), f"a foot never touched down: {err}"
    assert np.max(err["feet"]) < TOLERANCE, f"{name} at mu {friction}: foot errors {np.round(err['feet'], 3)} m"
    assert err["trunk"] < TOLERANCE, f"{name} at mu {friction}: trunk {err['trunk']:.3f} m from the plan"


def test_the_old_control_law_falls_short():
    """The same plan through the original law (quasi-static -J^T f feedforward, each 20 ms step's end sample):
    the feet land more than 10 cm from their footholds -- what the inverse dynamics and the substep targets fix."""
    class Old(A1JumpFlatCfg):
        class control(A1JumpFlatCfg.control):
            feedforward_model = "quasi_static"
            reference_sampling = "end_sample"

    err = replay(Old, 1.0)
    assert np.nanmin(err["feet"]) > 0.10, err
