"""A tiny task registry: a name pairs an env class, its task config, its train config and a reference loader.

The task package fills it (``envs/__init__.py`` registers the A1 tasks when a script imports ``envs``); the library
looks tasks up here and never imports the tasks itself.

    run_args = RunArgs.from_namespace(get_args())                                 # legged_jump.utils.helpers
    env, env_cfg = task_registry.make_env("a1_jump_rough", run_args)
    runner, train_cfg, log_dir = make_task_runner(env, "a1_jump_rough", run_args)   # legged_jump.rl.runner
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from legged_jump.task import JumpTaskConfig
from legged_jump.utils.helpers import RunArgs, split_overrides

__all__ = ["RunArgs", "TaskEntry", "TaskRegistry", "load_reference", "split_overrides", "task_registry"]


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

    def seed(self, given: int | None = None) -> int:
        """The run's one seed: ``given`` (``--seed``), else the task's train config's ``seed``. The env's draws and
        torch's (weights, PPO's sampling) both take it; ``make_task_runner`` records the same value in the run's
        ``train_cfg.yaml``."""
        return int(given) if given is not None else int(self.train_cfg.seed)

    def make_env(self, args: RunArgs | argparse.Namespace | None = None, env_cfg: Any = None, reference: Any = None):
        """The task's environment, ``(env, env_cfg)``: ``env_cfg`` (default: the task's) with the command line in
        ``args`` applied (:meth:`RunArgs.configure_env`: sizes, ``--set``, threads, seed, device; a namespace is
        converted first), tracking ``reference`` (default: the task's reference loader)."""
        run_args = RunArgs.of(args)
        if env_cfg is None:
            env_cfg = self.task_cfg()
        device, seed = run_args.configure_env(env_cfg, self.seed())
        if reference is None:
            reference = self.reference_loader(env_cfg)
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

    def seed(self, name: str, given: int | None = None) -> int:
        """The run's one seed (:meth:`TaskEntry.seed`)."""
        return self.get(name).seed(given)

    def make_env(self, name: str, args: RunArgs | argparse.Namespace | None = None, env_cfg: Any = None,
                 reference: Any = None):
        """Create the environment of a registered task; command-line overrides come from ``args``."""
        return self.get(name).make_env(args, env_cfg=env_cfg, reference=reference)


task_registry = TaskRegistry()
