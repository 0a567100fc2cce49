"""Batched MuJoCo simulation of the A1: scene building (MjSpec), terrain, and the rollout-threaded backend.

Public API::

    from legged_jump.sim import Terrain, Box, build_model, friction_bank, MujocoBackend, SimBackend, SimState
"""

from legged_jump.sim.backend import LEGS, MujocoBackend, SimBackend, SimState
from legged_jump.sim.model import build_model, environment_geoms, friction_bank, load_robot_spec, set_pd_gains
from legged_jump.sim.terrain import Box, Terrain, boxes_height_at

__all__ = [
    "LEGS",
    "Box",
    "MujocoBackend",
    "SimBackend",
    "SimState",
    "Terrain",
    "boxes_height_at",
    "build_model",
    "environment_geoms",
    "friction_bank",
    "load_robot_spec",
    "set_pd_gains",
]
