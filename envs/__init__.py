"""The task package: the jump environment and the A1 task configs, registered by name.

    python train.py --task=a1_jump_rough
"""

from envs.a1.a1_jump_config import (
    FLAT_STD_CAP,
    ROUGH_MIRROR_LOSS,
    ROUGH_STD_CAP,
    A1JumpFlatCfg,
    A1JumpNarrowCfg,
    A1JumpPaperFlatCfg,
    A1JumpRoughCfg,
    A1JumpRoughNoRelaxCfg,
    A1JumpWideCfg,
    train_cfg,
)
from envs.base.jump_config import JumpTaskCfg, JumpTrainCfg
from envs.base.jump_env import JumpEnv
from legged_jump.utils.task_registry import task_registry

task_registry.register("a1_jump_flat", JumpEnv, A1JumpFlatCfg, train_cfg("a1_jump_flat", std_cap=FLAT_STD_CAP))
task_registry.register("a1_jump_rough_norelax", JumpEnv, A1JumpRoughNoRelaxCfg,
                       train_cfg("a1_jump_rough_norelax", std_cap=ROUGH_STD_CAP, mirror_loss=ROUGH_MIRROR_LOSS))
task_registry.register("a1_jump_rough", JumpEnv, A1JumpRoughCfg,
                       train_cfg("a1_jump_rough", std_cap=ROUGH_STD_CAP, mirror_loss=ROUGH_MIRROR_LOSS))
task_registry.register("a1_jump_narrow", JumpEnv, A1JumpNarrowCfg, train_cfg("a1_jump_narrow"))
task_registry.register("a1_jump_wide", JumpEnv, A1JumpWideCfg, train_cfg("a1_jump_wide"))
# the baseline with the paper's settings only (no training aids, rsl-rl's initial action std 1.0)
task_registry.register("a1_jump_flat_paper", JumpEnv, A1JumpPaperFlatCfg, train_cfg("a1_jump_flat_paper", init_std=1.0))

__all__ = ["JumpEnv", "JumpTaskCfg", "JumpTrainCfg", "task_registry"]
