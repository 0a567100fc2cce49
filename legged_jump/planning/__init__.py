"""Kino-dynamic jump planning for the A1: the TO (CasADi + IPOPT), the JumpReference record and its cache.

The names below are loaded on first use (PEP 562 ``__getattr__``), each from the submodule that defines it: a task
config reads :mod:`.config` and an evaluation reads a shipped plan (:mod:`.reference`) and the robot's feedforward
(:mod:`.robot`), and none of them may pay for the planner and the cache (CasADi, the NLP) just by importing this
package. ``from legged_jump.planning import JumpPlanner`` still works and imports the planner then.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

#: Each public name -> the submodule that defines it.
_EXPORTS: dict[str, str] = {
    "DEFAULT_PLANS": "cache",
    "default_plan_cfg": "cache",
    "plan_jump": "cache",
    "regenerate_defaults": "cache",
    "LANDING_POLYGONS": "config",
    "CostWeights": "config",
    "InfeasibleJumpError": "config",
    "IpoptCfg": "config",
    "JumpTarget": "config",
    "PlannerCfg": "config",
    "ReferenceFileError": "config",
    "JumpPlanner": "planner",
    "JumpReference": "reference",
    "RobotModel": "robot",
    "default_robot": "robot",
    "robot_from_file": "robot",
}

if TYPE_CHECKING:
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


def __getattr__(name: str) -> Any:
    """Import the submodule that defines ``name`` and keep the name here (later look-ups skip this function)."""
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}") from None
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))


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
