"""A tiny task registry: a name pairs an env class, its task config, its train config and a reference loader.

    env, env_cfg = task_registry.make_env("a1_jump_rough", args)
    runner, train_cfg, log_dir = task_registry.make_runner(env, "a1_jump_rough", args)
"""

from __future__ import annotations

import argparse
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

from legged_jump import logs_dir
from legged_jump.utils.config import update_from_dict, validate_config
from legged_jump.utils.helpers import (
    check_torch_device,
    checkpoint_problem,
    get_load_path,
    parse_overrides,
    set_seed,
)
from legged_jump.utils.run_folder import RunFolder


def load_reference(cfg: Any):
    """Default reference loader: the file named in ``cfg.reference.file``, else the (cached) TO solution."""
    from dataclasses import replace

    from legged_jump.planning import JumpReference, JumpTarget, PlannerCfg, plan_jump

    r = cfg.reference
    if r.file:
        return JumpReference.load(r.file)
    target = JumpTarget(distance=r.distance, lateral=r.lateral, height=r.height, yaw=r.yaw, landing=r.landing)
    planner_cfg = PlannerCfg()
    planner_cfg = replace(planner_cfg, t_flight_bounds=(float(r.min_flight_time), planner_cfg.t_flight_bounds[1]))
    return plan_jump(target, planner_cfg)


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
        seed = int(getattr(args, "seed", None) or 0) if args is not None else 0
        set_seed(seed)
        if reference is None:
            reference = entry.reference_loader(env_cfg)
        if getattr(args, "sim_device", None):  # where the physics runs; for sim.backend=warp also the env's device
            from legged_jump.sim.warp_backend import env_device

            device = args.device = env_device(env_cfg.sim.backend, args.sim_device, getattr(args, "device", None))
        env = entry.env_class(env_cfg, reference, device=device, seed=seed)
        return env, env_cfg

    def make_runner(self, env: Any, name: str, args: argparse.Namespace | None = None, train_cfg: Any = None,
                    log_root: str | Path | None = None):
        """Create rsl-rl's OnPolicyRunner with a fresh log folder; resume from a checkpoint if asked.

        A resume is checked before anything is written: the run must be of this task, its checkpoint must load
        into this network; a config that differs from the run's is reported (the new folder records the new one).
        """
        from legged_jump.rl.distributed import owns_run_folder
        from legged_jump.rl.runner import make_runner, train_cfg_to_dict

        entry = self.get(name)
        if train_cfg is None:
            train_cfg = entry.train_cfg()
        _apply_train_args(train_cfg, args)
        validate_config(train_cfg, entry.train_cfg())
        root = Path(log_root) if log_root is not None else logs_dir() / train_cfg.runner.experiment_name
        stamp = datetime.now().strftime("%b%d_%H-%M-%S")
        run = f"{stamp}_{train_cfg.runner.run_name}" if train_cfg.runner.run_name else stamp
        log_dir = root / run
        resume_path = None
        if args is not None and getattr(args, "resume", False):
            resume_path = get_load_path(root, getattr(args, "load_run", None), getattr(args, "checkpoint", None))
            previous = RunFolder(resume_path.parent)
            try:
                previous.check_task(name)
            except ValueError as exc:
                raise ValueError(f"{exc}; to fine-tune a '{name}' policy from it, start a new run with "
                                 f"--init_from {previous.path}") from None
            changed = [f for f in previous.changed_fields(env.cfg, train_cfg) if f not in _RESUME_FREE]
            if changed:
                shown = ", ".join(changed[:10]) + (f" and {len(changed) - 10} more" if len(changed) > 10 else "")
                warnings.warn(f"resuming {previous.path} with a changed config ({shown}); the new run folder "
                              "records the new values", stacklevel=2)
        init_path = None
        if args is not None and getattr(args, "init_from", None):
            if resume_path is not None:
                raise ValueError("--init_from starts a new run from another run's weights; --resume continues a run: "
                                 "pass one of them")
            init_path = init_checkpoint(args.init_from)
        cfg_dict = train_cfg_to_dict(train_cfg)
        owner = owns_run_folder()  # under torchrun only rank 0 writes the run folder (legged_jump/rl/distributed.py)
        runner = make_runner(env, cfg_dict, log_dir=str(log_dir) if owner else None, device=train_cfg.device)
        if resume_path is not None:
            print(f"Resuming from {resume_path}")
            runner.load(str(resume_path))
        if init_path is not None:
            # weights only: the optimizer's state and the iteration count belong to the other task's run
            print(f"Initialising the actor and critic from {init_path}")
            runner.load(str(init_path), load_cfg={"actor": True, "critic": True})
        if owner:
            RunFolder(log_dir).write(name, env.cfg, train_cfg, env.reference,
                                     init_from=str(init_path) if init_path is not None else None)
        return runner, train_cfg, log_dir


def init_checkpoint(path: str | Path) -> Path:
    """The checkpoint ``--init_from`` names: a ``model_<it>.pt`` file, or a run folder's latest readable one."""
    p = Path(path)
    if p.is_dir():
        return get_load_path(p.parent, str(p), None)
    if not p.is_file():
        raise FileNotFoundError(f"--init_from {path}: no such run folder or checkpoint file")
    problem = checkpoint_problem(p)
    if problem:
        raise ValueError(f"--init_from {path}: {problem}")
    return p


#: Fields a resume is expected to change (the new target length, the new folder's name).
_RESUME_FREE = frozenset({"train.runner.max_iterations", "train.runner.run_name"})


def _apply_train_args(train_cfg: Any, args: argparse.Namespace | None) -> None:
    if args is None:
        return
    r = train_cfg.runner
    if getattr(args, "max_iterations", None):
        r.max_iterations = int(args.max_iterations)
    if getattr(args, "experiment_name", None):
        r.experiment_name = args.experiment_name
    if getattr(args, "run_name", None):
        r.run_name = args.run_name
    if getattr(args, "seed", None) is not None:
        train_cfg.seed = int(args.seed)
    if getattr(args, "device", None):
        train_cfg.device = args.device
    if getattr(args, "overrides", None):
        update_from_dict(train_cfg, split_overrides(args.overrides)[1])


def split_overrides(items: list[str]) -> tuple[dict, dict]:
    """``--set`` items as (task config dict, train config dict): a ``train.`` prefix addresses the train config,
    e.g. ``--set train.actor.distribution_cfg.init_std=0.5``; everything else the task config."""
    overrides = parse_overrides(items)
    return {k: v for k, v in overrides.items() if k != "train"}, overrides.get("train", {})


task_registry = TaskRegistry()
