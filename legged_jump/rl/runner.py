"""rsl-rl glue: our nested train config -> rsl-rl 5.x's flat runner dict -> OnPolicyRunner.

``JumpRunner`` is rsl-rl's ``OnPolicyRunner`` with two guarantees a long CPU training needs:

* a checkpoint is written to a temporary name and renamed, so a full disk or a kill mid-write never leaves a
  truncated ``model_<it>.pt`` that would later be picked as "the latest";
* Ctrl-C (SIGINT) stops at a consistent point and saves the last finished iteration: an interrupt during the
  rollout discards the half-collected batch, an interrupt during the PPO update lets the update finish first.
  ``learn`` then raises :class:`TrainingInterrupted`, which tells the caller which checkpoint to resume from.

:func:`make_task_runner` is what ``train.py`` calls: a registered task's runner with a fresh run folder
(:class:`~legged_jump.utils.run_folder.RunFolder`), resumed (``--resume``) or fine-tuned (``--init_from``) when asked,
and only rank 0 of a torchrun job writing (:mod:`legged_jump.rl.distributed`).
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import warnings
from datetime import datetime
from pathlib import Path
from typing import Any

import torch
from rsl_rl.runners import OnPolicyRunner
from rsl_rl.utils import resolve_callable

from legged_jump import logs_dir
from legged_jump.rl.distributed import owns_run_folder
from legged_jump.utils.config import class_to_dict, update_from_dict, validate_config
from legged_jump.utils.helpers import checkpoint_problem, get_load_path
from legged_jump.utils.io import atomic_target
from legged_jump.utils.run_folder import RunFolder
from legged_jump.utils.task_registry import TaskRegistry, split_overrides, task_registry


class TrainingInterrupted(KeyboardInterrupt):
    """Training stopped by SIGINT; ``checkpoint`` is the file that holds the last finished iteration (or None)."""

    def __init__(self, checkpoint: Path | None, iteration: int) -> None:
        super().__init__(f"interrupted after iteration {iteration}")
        self.checkpoint = checkpoint
        self.iteration = iteration


def train_cfg_to_dict(train_cfg: Any) -> dict:
    """rsl-rl 5.x wants one flat dict: runner keys at the top, then algorithm / actor / critic dicts.

    Keys unknown to rsl-rl's classes raise ``TypeError`` inside rsl-rl, so only known sections go in. A symmetry
    section with both of its flags off becomes None (rsl-rl's "no symmetry").
    """
    d = class_to_dict(train_cfg)
    out = dict(d["runner"])
    out["seed"] = d["seed"]
    out["algorithm"] = d["algorithm"]
    sym = out["algorithm"].get("symmetry_cfg")
    if sym is not None and not (sym.get("use_data_augmentation") or sym.get("use_mirror_loss")):
        out["algorithm"]["symmetry_cfg"] = None  # off: rsl-rl would still mirror every mini-batch to log the loss
    out["actor"] = d["actor"]
    out["critic"] = d["critic"]
    return out


def std_cap_at(iteration: int, cap: dict | None) -> float | None:
    """The exploration std's ceiling at ``iteration`` under ``train.runner.std_cap`` (None: no ceiling)."""
    if not cap or float(cap.get("end", 0.0)) <= 0.0 or iteration < int(cap["start_iteration"]):
        return None
    span = int(cap["end_iteration"]) - int(cap["start_iteration"])
    frac = 1.0 if span <= 0 else min(1.0, (iteration - int(cap["start_iteration"])) / span)
    return float(cap["start"]) + frac * (float(cap["end"]) - float(cap["start"]))


class JumpRunner(OnPolicyRunner):
    """OnPolicyRunner with atomic checkpoints, a clean stop on Ctrl-C and an optional exploration-std ceiling."""

    def __init__(self, env: Any, train_cfg: dict, log_dir: str | None = None, device: str = "cpu") -> None:
        train_cfg = dict(train_cfg)
        self.std_cap = train_cfg.pop("std_cap", None)  # ours, not rsl-rl's
        super().__init__(env, train_cfg, log_dir=log_dir, device=device)

    def apply_std_cap(self, iteration: int) -> float | None:
        """Set the actor distribution's upper std bound (rsl-rl clamps the std to ``std_range`` when it builds the
        Gaussian) for ``iteration``; returns the bound, None where there is none."""
        cap = std_cap_at(iteration, self.std_cap)
        if cap is None:
            return None
        dist = getattr(self.alg.actor, "distribution", None)
        if dist is None or not hasattr(dist, "std_range"):
            raise ValueError(f"train.runner.std_cap is set, but the actor's distribution ({type(dist).__name__}) has no "
                             "std_range to clamp: set train.runner.std_cap.end = 0, or use rsl-rl's Gaussian")
        dist.std_range[1] = cap
        if hasattr(dist, "log_std_range"):
            dist.log_std_range[1] = math.log(cap)
        return cap

    def save(self, path: str, infos: dict | None = None) -> None:
        """Like rsl-rl's save, but through a temporary file in the same folder and ``os.replace``."""
        path = Path(path)
        saved = self.alg.save()
        saved["iter"] = self.current_learning_iteration
        saved["infos"] = infos
        tmp = atomic_target(path)
        try:
            torch.save(saved, tmp)
            os.replace(tmp, path)
        finally:
            Path(tmp).unlink(missing_ok=True)
        self.logger.save_model(str(path), self.current_learning_iteration)

    def load(self, path: str, load_cfg: dict | None = None, strict: bool = True,
             map_location: str | None = None) -> dict:
        """rsl-rl's load, with a message that names the file when it does not fit this network."""
        try:
            return super().load(path, load_cfg, strict, map_location)
        except (RuntimeError, KeyError, EOFError, OSError, ValueError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise ValueError(f"checkpoint {path} does not fit this task's network or is unreadable: {first}") from exc

    def learn(self, num_learning_iterations: int, init_at_random_ep_len: bool = False) -> None:
        """rsl-rl's learning loop; on SIGINT save the last finished iteration and raise TrainingInterrupted."""
        start = self.current_learning_iteration
        state = {"in_update": False, "pending": False, "done": 0}
        update = self.alg.update

        def guarded_update(*args: Any, **kwargs: Any) -> Any:
            state["in_update"] = True
            try:
                out = update(*args, **kwargs)
            finally:
                state["in_update"] = False
            state["done"] += 1
            self.apply_std_cap(start + state["done"])  # for the next iteration's rollout
            if state["pending"]:
                raise KeyboardInterrupt
            return out

        def on_sigint(signum: int, frame: Any) -> None:
            if state["in_update"]:
                state["pending"] = True  # let the PPO update finish: its parameters must not be half-written
                signal.signal(signal.SIGINT, signal.default_int_handler)  # a second Ctrl-C stops at once
                return
            raise KeyboardInterrupt

        self.apply_std_cap(start)
        previous = signal.signal(signal.SIGINT, on_sigint)
        self.alg.update = guarded_update  # type: ignore[method-assign]
        try:
            super().learn(num_learning_iterations, init_at_random_ep_len)
        except KeyboardInterrupt:
            raise self._save_interrupted(start, state["done"]) from None
        finally:
            self.alg.update = update  # type: ignore[method-assign]
            signal.signal(signal.SIGINT, previous)

    def _save_interrupted(self, start: int, updates_done: int) -> TrainingInterrupted:
        """Save the last finished iteration; rsl-rl numbers the first iteration of a run ``start``."""
        if updates_done == 0:
            return TrainingInterrupted(None, start)
        last = start + updates_done - 1
        self.current_learning_iteration = last
        log_dir = getattr(self.logger, "log_dir", None)
        if log_dir is None:
            return TrainingInterrupted(None, last)
        path = Path(log_dir) / f"model_{last}.pt"
        self.save(str(path))
        return TrainingInterrupted(path, last)


def make_runner(env: Any, cfg_dict: dict, log_dir: str | None, device: str = "cpu") -> JumpRunner:
    """JumpRunner on ``env``; ``log_dir=None`` means no checkpoints and no tensorboard."""
    return JumpRunner(env, cfg_dict, log_dir=log_dir, device=device)


def make_task_runner(env: Any, task: str, args: argparse.Namespace | None = None, train_cfg: Any = None,
                     log_root: str | Path | None = None, registry: TaskRegistry = task_registry,
                     ) -> tuple[JumpRunner, Any, Path]:
    """rsl-rl's runner for ``env`` of the registered ``task``, with a fresh run folder; resume or fine-tune if asked.

    Returns (runner, train config, run folder). A resume is checked before anything is written: the run must be of
    this task, its checkpoint must load into this network; a config that differs from the run's is reported (the new
    folder records the new one). ``--init_from`` starts a new run from another run's actor and critic weights.
    """
    entry = registry.get(task)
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
            previous.check_task(task)
        except ValueError as exc:
            raise ValueError(f"{exc}; to fine-tune a '{task}' policy from it, start a new run with "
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
    sym = cfg_dict["algorithm"].get("symmetry_cfg")
    if sym is not None:  # the task's mirror refuses an asymmetric jump now, not after the first rollout
        resolve_callable(sym["data_augmentation_func"])(env=env, obs=None, actions=None)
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
        RunFolder(log_dir).write(task, env.cfg, train_cfg, env.reference,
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
    """The train.py flags that set train config fields (``--set train.<...>`` included)."""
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
