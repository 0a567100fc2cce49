"""Run an exported jump policy outside the training env: the controller a robot runs and its MuJoCo stand-in.

An export folder (``play.py`` writes it: ``exported/``; every shipped policy comes with one,
``resources/policies/<task>/exported``) holds ``policy.pt`` / ``policy.onnx``, the plan ``reference.npz`` and
``deploy.json`` (:mod:`legged_jump.deploy.config`). :class:`JumpController` turns a state estimate
into joint commands at any motor rate (50 Hz policy, feedforward PD per tick); :class:`MujocoRobot` is a plain
``mujoco.MjData`` of the task's MJCF standing in for the robot (docs/deploy.md)::

    from legged_jump.deploy import MujocoRobot, load_controller, run_jump
    ctrl, cfg = load_controller("resources/policies/a1_jump_flat/exported", dt=0.001, trigger_step=15)
    trace = run_jump(ctrl, MujocoRobot(cfg, dt=0.001, friction=0.8), seconds=3.0)
"""

from legged_jump.deploy.config import DEPLOY_FILE, DeployConfig, DeployConfigError, load_deploy_config
from legged_jump.deploy.controller import JointCommand, JumpController, RobotState
from legged_jump.deploy.mujoco_loop import DeployTrace, MujocoRobot, load_controller, run_jump
from legged_jump.deploy.policy import load_policy

__all__ = [
    "DEPLOY_FILE",
    "DeployConfig",
    "DeployConfigError",
    "DeployTrace",
    "JointCommand",
    "JumpController",
    "MujocoRobot",
    "RobotState",
    "load_controller",
    "load_deploy_config",
    "load_policy",
    "run_jump",
]
