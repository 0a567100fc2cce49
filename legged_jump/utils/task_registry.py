"""A tiny task registry: a name pairs an env class, its task config, its train config and a reference loader.

The task package fills it (``envs/__init__.py`` registers the A1 tasks when a script imports ``envs``); the library
looks tasks up here and never imports the tasks itself.

    env, env_cfg = task_registry.make_env("a1_jump_rough", args)
    runner, train_cfg, log_dir = make_task_runner(env, "a1_jump_rough", args)   # legged_jump.rl.runner
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from legged_jump.utils.config import update_from_dict
from legged_jump.utils.helpers import (
    check_torch_device,
    configure_threads,
    parse_overrides,
    set_seed,
)


def load_reference(cfg: Any):
    """Default reference loader: the file named in ``cfg.reference.file``, else the (cached) TO solution for the
    task's own robot (``asset.file``), so a task on another MJCF is planned for the body it simulates."""
    from dataclasses import replace

    from legged_jump.planning import JumpReference, JumpTarget, PlannerCfg, plan_jump, robot_from_file
    from legged_jump.sim.model import robot_file

    r = cfg.reference
    if r.file:
        return JumpReference.load(r.file)
    target = JumpTarget(distance=r.distance, lateral=r.lateral, height=r.height, yaw=r.yaw, landing=r.landing)
    planner_cfg = PlannerCfg()
    planner_cfg = replace(
        planner_cfg,
        t_flight_bounds=(float(r.min_flight_time), planner_cfg.t_flight_bounds[1]),
        flight_foot_clearance=float(r.flight_foot_clearance),
    )
    return plan_jump(target, planner_cfg, robot=robot_from_file(robot_file(cfg.asset.file)))  # the task's own robot


@dataclass
class TaskEntry:
    env_class: type
    task_cfg: type
    train_cfg: type
    reference_loader: Callable[[Any], Any]


class TaskRegistry:
    """Name -> (env class, configs, reference loader)."""

    def __init__(self) -> None:
        self.tasks: dict[str, TaskEntry] = {}

    def register(
        self, name: str, env_class: type, task_cfg: type, train_cfg: type,
        reference_loader: Callable[[Any], Any] = load_reference,
    ) -> None:
        self.tasks[name] = TaskEntry(env_class, task_cfg, train_cfg, reference_loader)

    def get(self, name: str) -> TaskEntry:
        if name not in self.tasks:
            known = ", ".join(sorted(self.tasks)) or "(none registered: import envs)"
            raise KeyError(f"unknown task '{name}'. Known tasks: {known}")
        return self.tasks[name]

    def get_cfgs(self, name: str) -> tuple[Any, Any]:
        entry = self.get(name)
        env_cfg, train_cfg = entry.task_cfg(), entry.train_cfg()
        return env_cfg, train_cfg

    def make_env(self, name: str, args: argparse.Namespace | None = None, env_cfg: Any = None, reference: Any = None):
        """Create the environment of a registered task; command-line overrides come from ``args``."""
        entry = self.get(name)
        device = getattr(args, "device", None) or "cpu"
        check_torch_device(device)  # before any planning or world building
        if env_cfg is None:
            env_cfg = entry.task_cfg()
        if args is not None and getattr(args, "num_envs", None):
            env_cfg.env.num_envs = int(args.num_envs)
        if args is not None and getattr(args, "overrides", None):
            update_from_dict(env_cfg, split_overrides(args.overrides)[0])
        from legged_jump.sim.factory import check_backend, env_device

        check_backend(env_cfg.sim.backend)  # a misspelt --set sim.backend fails before any planning
        threads = getattr(args, "threads", None) if args is not None else None
        if threads:  # --threads: the rollout and torch share one count (configure_threads says why)
            env_cfg.sim.nthread = int(threads)
        configure_threads(threads, int(env_cfg.sim.nthread or 0))
        seed = int(getattr(args, "seed", None) or 0) if args is not None else 0
        set_seed(seed)
        if reference is None:
            reference = entry.reference_loader(env_cfg)
        if getattr(args, "sim_device", None):  # where the physics runs; for sim.backend=warp also the env's device
            device = args.device = env_device(env_cfg.sim.backend, args.sim_device, getattr(args, "device", None))
        env = entry.env_class(env_cfg, reference, device=device, seed=seed)
        return env, env_cfg


def split_overrides(items: list[str]) -> tuple[dict, dict]:
    """``--set`` items as (task config dict, train config dict): a ``train.`` prefix addresses the train config,
    e.g. ``--set train.actor.distribution_cfg.init_std=0.5``; everything else the task config."""
    overrides = parse_overrides(items)
    return {k: v for k, v in overrides.items() if k != "train"}, overrides.get("train", {})


task_registry = TaskRegistry()
