"""rsl-rl glue: our nested train config -> rsl-rl 5.x's flat runner dict -> OnPolicyRunner.

``JumpRunner`` is rsl-rl's ``OnPolicyRunner`` with two guarantees a long CPU training needs:

* a checkpoint is written to a temporary name and renamed, so a full disk or a kill mid-write never leaves a
  truncated ``model_<it>.pt`` that would later be picked as "the latest";
* Ctrl-C (SIGINT) stops at a consistent point and saves the last finished iteration: an interrupt during the
  rollout discards the half-collected batch, an interrupt during the PPO update lets the update finish first.
  ``learn`` then raises :class:`TrainingInterrupted`, which tells the caller which checkpoint to resume from.
"""

from __future__ import annotations

import os
import signal
from pathlib import Path
from typing import Any

import torch
from rsl_rl.runners import OnPolicyRunner

from legged_jump.utils.config import class_to_dict
from legged_jump.utils.io import atomic_target


class TrainingInterrupted(KeyboardInterrupt):
    """Training stopped by SIGINT; ``checkpoint`` is the file that holds the last finished iteration (or None)."""

    def __init__(self, checkpoint: Path | None, iteration: int) -> None:
        super().__init__(f"interrupted after iteration {iteration}")
        self.checkpoint = checkpoint
        self.iteration = iteration


def train_cfg_to_dict(train_cfg: Any) -> dict:
    """rsl-rl 5.x wants one flat dict: runner keys at the top, then algorithm / actor / critic dicts.

    Keys unknown to rsl-rl's classes raise ``TypeError`` inside rsl-rl, so only known sections go in.
    """
    d = class_to_dict(train_cfg)
    out = dict(d["runner"])
    out["seed"] = d["seed"]
    out["algorithm"] = d["algorithm"]
    out["actor"] = d["actor"]
    out["critic"] = d["critic"]
    return out


class JumpRunner(OnPolicyRunner):
    """OnPolicyRunner with atomic checkpoints and a clean stop on Ctrl-C."""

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
            if state["pending"]:
                raise KeyboardInterrupt
            return out

        def on_sigint(signum: int, frame: Any) -> None:
            if state["in_update"]:
                state["pending"] = True  # let the PPO update finish: its parameters must not be half-written
                signal.signal(signal.SIGINT, signal.default_int_handler)  # a second Ctrl-C stops at once
                return
            raise KeyboardInterrupt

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
