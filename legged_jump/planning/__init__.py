"""Kino-dynamic jump planning for the A1: the TO (CasADi + IPOPT), the JumpReference record and its cache."""

from .cache import DEFAULT_PLANS, default_plan_cfg, plan_jump, regenerate_defaults
from .config import (
    LANDING_POLYGONS,
    CostWeights,
    InfeasibleJumpError,
    IpoptCfg,
    JumpTarget,
    PlannerCfg,
    ReferenceFileError,
)
from .planner import JumpPlanner
from .reference import JumpReference
from .robot import RobotModel, default_robot, robot_from_file

__all__ = [
    "LANDING_POLYGONS",
    "CostWeights",
    "DEFAULT_PLANS",
    "default_plan_cfg",
    "InfeasibleJumpError",
    "IpoptCfg",
    "JumpPlanner",
    "JumpReference",
    "JumpTarget",
    "PlannerCfg",
    "ReferenceFileError",
    "RobotModel",
    "default_robot",
    "robot_from_file",
    "plan_jump",
    "regenerate_defaults",
]
