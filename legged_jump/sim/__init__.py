"""Batched MuJoCo simulation of the A1: scene building (MjSpec), terrain, the rollout-threaded CPU backend and the
MuJoCo Warp (GPU) backend, and the one factory that picks a backend for a task.

Public API::

    from legged_jump.sim import Terrain, Box, build_model, friction_bank, MujocoBackend, SimBackend, SimState
    from legged_jump.sim import WarpBackend  # needs the "warp" extra; importing it never needs warp
    from legged_jump.sim import build_task_model, make_backend, env_device  # what the env, registry, eval call
"""

from legged_jump.sim.backend import MujocoBackend
from legged_jump.sim.factory import BACKENDS, build_task_model, check_backend, default_device, env_device, make_backend
from legged_jump.sim.interface import LEGS, SimBackend, SimState
from legged_jump.sim.model import (
    build_model,
    environment_geoms,
    friction_bank,
    home_posture,
    load_robot_spec,
    robot_file,
    set_pd_gains,
)
from legged_jump.sim.terrain import Box, Terrain, boxes_height_at
from legged_jump.sim.warp_backend import WarpBackend, warp_available

__all__ = [
    "BACKENDS",
    "LEGS",
    "Box",
    "MujocoBackend",
    "SimBackend",
    "SimState",
    "Terrain",
    "WarpBackend",
    "boxes_height_at",
    "build_model",
    "build_task_model",
    "check_backend",
    "default_device",
    "env_device",
    "environment_geoms",
    "friction_bank",
    "home_posture",
    "load_robot_spec",
    "make_backend",
    "robot_file",
    "set_pd_gains",
    "warp_available",
]
