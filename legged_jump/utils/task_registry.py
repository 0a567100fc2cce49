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

from legged_jump.task import JumpTaskConfig
from legged_jump.utils.config import update_from_dict
from legged_jump.utils.helpers import (
    check_torch_device,
    configure_threads,
    parse_overrides,
    set_seed,
)


def load_reference(cfg: JumpTaskConfig) -> Any:
    """Default reference loader: the plan the task config asks for (:meth:`~legged_jump.task.JumpTaskConfig.
    planner_request`: its reference file, else its target and planner settings for its own robot), solved through
    the plan cache."""
    return cfg.planner_request().solve()


@dataclass
class TaskEntry:
    """One registered task: what a run of it is built from. A run opened from disk
    (:func:`legged_jump.utils.run_folder.open_run`) keeps its entry, so the task name is looked up once."""

    env_class: type
    task_cfg: type
    train_cfg: type
    reference_loader: Callable[[Any], Any]
    name: str = ""

    def seed(self, args: argparse.Namespace | None = None) -> int:
        """The run's one seed: ``--seed``, else the task's train config's ``seed``. The env's draws and torch's
        (weights, PPO's sampling) both take it; ``make_task_runner`` records the same value in the run's
        ``train_cfg.yaml``."""
        given = getattr(args, "seed", None) if args is not None else None
        return int(given) if given is not None else int(self.train_cfg.seed)

    def make_env(self, args: argparse.Namespace | None = None, env_cfg: Any = None, reference: Any = None):
        """The task's environment, ``(env, env_cfg)``: ``env_cfg`` (default: the task's) with the command line's
        ``--num_envs``, ``--set`` and ``--threads``, seeded with :meth:`seed`, tracking ``reference`` (default: the
        task's reference loader), on ``--device`` / ``--sim_device``."""
        device = getattr(args, "device", None) or "cpu"
        check_torch_device(device)  # before any planning or world building
        if env_cfg is None:
            env_cfg = self.task_cfg()
        if args is not None:
            env_cfg.runtime(num_envs=getattr(args, "num_envs", None))
        if args is not None and getattr(args, "overrides", None):
            update_from_dict(env_cfg, split_overrides(args.overrides)[0])
        from legged_jump.sim.factory import check_backend, env_device

        check_backend(env_cfg.sim.backend)  # a misspelt --set sim.backend fails before any planning
        threads = getattr(args, "threads", None) if args is not None else None
        env_cfg.runtime(nthread=threads)  # --threads: the rollout and torch share one count (configure_threads says why)
        configure_threads(threads, int(env_cfg.sim.nthread or 0))
        seed = self.seed(args)
        set_seed(seed)  # torch's weights and sampling from the same seed as the env's draws
        if reference is None:
            reference = self.reference_loader(env_cfg)
        if getattr(args, "sim_device", None):  # where the physics runs; for sim.backend=warp also the env's device
            device = args.device = env_device(env_cfg.sim.backend, args.sim_device, getattr(args, "device", None))
        env = self.env_class(env_cfg, reference, device=device, seed=seed)
        return env, env_cfg


class TaskRegistry:
    """Name -> (env class, configs, reference loader)."""

    def __init__(self) -> None:
        self.tasks: dict[str, TaskEntry] = {}

    def register(
        self, name: str, env_class: type, task_cfg: type, train_cfg: type,
        reference_loader: Callable[[Any], Any] = load_reference,
    ) -> None:
        self.tasks[name] = TaskEntry(env_class, task_cfg, train_cfg, reference_loader, name)

    def get(self, name: str) -> TaskEntry:
        if name not in self.tasks:
            known = ", ".join(sorted(self.tasks)) or "(none registered: import envs)"
            raise KeyError(f"unknown task '{name}'. Known tasks: {known}")
        return self.tasks[name]

    def get_cfgs(self, name: str) -> tuple[Any, Any]:
        entry = self.get(name)
        env_cfg, train_cfg = entry.task_cfg(), entry.train_cfg()
        return env_cfg, train_cfg

    def seed(self, name: str, args: argparse.Namespace | None = None) -> int:
        """The run's one seed (:meth:`TaskEntry.seed`)."""
        return self.get(name).seed(args)

    def make_env(self, name: str, args: argparse.Namespace | None = None, env_cfg: Any = None, reference: Any = None):
        """Create the environment of a registered task; command-line overrides come from ``args``."""
        return self.get(name).make_env(args, env_cfg=env_cfg, reference=reference)


def split_overrides(items: list[str]) -> tuple[dict, dict]:
    """``--set`` items as (task config dict, train config dict): a ``train.`` prefix addresses the train config,
    e.g. ``--set train.actor.distribution_cfg.init_std=0.5``; everything else the task config."""
    overrides = parse_overrides(items)
    return {k: v for k, v in overrides.items() if k != "train"}, overrides.get("train", {})


task_registry = TaskRegistry()
