"""A trial's scene: the task's robot on flat ground of the trial's friction, with its planks, start platform and
landing board as boxes (one MuJoCo model per trial).

Apart from the rollout (:mod:`legged_jump.eval.runner`) because the scene is what a new kind of obstacle changes and
the rollout is what a new kind of force changes; the report draws the same boxes in its clips (``trial_boxes``).
"""

from __future__ import annotations

import mujoco

from legged_jump.eval.scenarios import Trial
from legged_jump.sim import Box, Terrain, build_task_model
from legged_jump.task import JumpTaskConfig

__all__ = ["trial_boxes", "trial_model"]


# Where unused box slots are parked: far away and below the floor, where nothing ever touches them.
_PARKED_BOX = Box(pos=(50.0, 50.0, -1.0), size=(0.01, 0.01, 0.01))


def trial_boxes(trial: Trial) -> list[Box]:
    """The trial's obstacles: its planks, then its start platform and its landing board (if any)."""
    extra = [b for b in (trial.platform, trial.board) if b is not None]
    return list(trial.planks) + extra


def trial_model(cfg: JumpTaskConfig, trial: Trial, num_boxes: int | None = None) -> mujoco.MjModel:
    """The trial's scene: the task's robot and contact model (:func:`legged_jump.sim.build_task_model`, as in
    training) on flat ground of the trial's friction, with its planks (``box_<i>``) and start platform.

    ``num_boxes`` pads the scene with parked boxes: ``mujoco.rollout`` steps every world of a batch with shared
    per-thread MjData and MuJoCo Warp holds them in one model, so all models of a batch must have the same sizes
    (geom count included).
    """
    boxes = trial_boxes(trial)
    n = len(boxes) if num_boxes is None else int(num_boxes)
    if n < len(boxes):
        raise ValueError(f"num_boxes {n} is less than the trial's {len(boxes)} boxes")
    model = build_task_model(cfg, Terrain.flat(), boxes + [_PARKED_BOX] * (n - len(boxes)), friction=trial.friction)
    if trial.plank_friction is not None:
        for i in range(len(boxes)):
            model.geom(f"box_{i}").friction[0] = trial.plank_friction
    if trial.board is not None:  # the last box: soaped
        model.geom(f"box_{len(boxes) - 1}").friction[0] = trial.board_friction
    return model
