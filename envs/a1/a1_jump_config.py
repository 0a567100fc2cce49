"""The A1 jump tasks of the paper: baseline, ablation, proposed, and the two landing-polygon jumps.

Each differs from the base config in a handful of fields; that is the whole point of the nested-class style.
"""

from __future__ import annotations

from envs.base.jump_config import JumpTaskCfg, JumpTrainCfg


class A1JumpFlatCfg(JumpTaskCfg):
    """The paper's baseline: flat ground, no reward relaxation (deployed with Kd = 0.8)."""

    class control(JumpTaskCfg.control):
        kd = 0.8

    class terrain(JumpTaskCfg.terrain):
        kind = "flat"

    class rewards(JumpTaskCfg.rewards):
        relaxation = False


class A1JumpRoughNoRelaxCfg(JumpTaskCfg):
    """The ablation: discrete obstacles (Table III), no reward relaxation (Kd = 1.0)."""

    class control(JumpTaskCfg.control):
        kd = 1.0

    class terrain(JumpTaskCfg.terrain):
        kind = "discrete_obstacles"

    class rewards(JumpTaskCfg.rewards):
        relaxation = False


class A1JumpRoughCfg(JumpTaskCfg):
    """The proposed method: discrete obstacles and reward relaxation (Kd = 0.95)."""

    class control(JumpTaskCfg.control):
        kd = 0.95

    class terrain(JumpTaskCfg.terrain):
        kind = "discrete_obstacles"

    class rewards(JumpTaskCfg.rewards):
        relaxation = True


class A1JumpNarrowCfg(A1JumpFlatCfg):
    """Baseline setup, landing polygon 12 cm narrower with the rear feet 6 cm forward."""

    class reference(A1JumpFlatCfg.reference):
        landing = "narrow"


class A1JumpWideCfg(A1JumpFlatCfg):
    """Baseline setup, landing polygon 16 cm wider with the front feet 6 cm forward."""

    class reference(A1JumpFlatCfg.reference):
        landing = "wide"


def train_cfg(experiment: str) -> type[JumpTrainCfg]:
    """A train config class whose only change is the experiment (log folder) name."""

    class _Cfg(JumpTrainCfg):
        class runner(JumpTrainCfg.runner):
            experiment_name = experiment

    _Cfg.__name__ = f"TrainCfg_{experiment}"
    return _Cfg
