"""Batched MuJoCo simulation of the A1: scene building (MjSpec), terrain, the rollout-threaded CPU backend and the
MuJoCo Warp (GPU) backend.

Public API::

    from legged_jump.sim import Terrain, Box, build_model, friction_bank, MujocoBackend, SimBackend, SimState
    from legged_jump.sim import WarpBackend  # needs the "warp" extra; importing it never needs warp
"""

from legged_jump.sim.backend import LEGS, MujocoBackend, SimBackend, SimState
from legged_jump.sim.model import (
    build_model,
    environment_geoms,
    friction_bank,
    load_robot_spec,
    robot_file,
    set_pd_gains,
)
from legged_jump.sim.terrain import Box, Terrain, boxes_height_at
from legged_jump.sim.warp_backend import WarpBackend, warp_available

__all__ = [
    "LEGS",
    "Box",
    "MujocoBackend",
    "SimBackend",
    "SimState",
    "Terrain",
    "WarpBackend",
    "boxes_height_at",
    "build_model",
    "robot_file",
    "environment_geoms",
    "friction_bank",
    "load_robot_spec",
    "set_pd_gains",
    "warp_available",
]
