"""rsl-rl glue: our nested train config -> rsl-rl 5.x's flat runner dict -> OnPolicyRunner.

``JumpRunner`` is rsl-rl's ``OnPolicyRunner`` with two guarantees a long CPU training needs:

* a checkpoint is written to a temporary name and renamed, so a full disk or a kill mid-write never leaves a
  truncated ``model_<it>.pt`` that would later be picked as "the latest";
* Ctrl-C (SIGINT) and SIGTERM (what ``timeout``, a cluster scheduler or ``kill`` send) stop at a consistent point
  and save the last finished iteration: an interrupt during the rollout discards the half-collected batch, an
  interrupt during the PPO update lets the update finish first. ``learn`` then raises :class:`TrainingInterrupted`,
  which tells the caller which checkpoint to resume from;
* a checkpoint that cannot be written (full disk, the folder made read-only or removed) raises
  :class:`CheckpointWriteError`, an ``OSError`` naming the file, which the scripts print as one line.

:func:`make_task_runner` is what ``train.py`` calls: a registered task's runner with a fresh run folder
(:class:`~legged_jump.utils.run_folder.RunFolder`, created exclusively: two runs never share one), resumed
(``--resume``) or fine-tuned (``--init_from``) when asked, and only rank 0 of a torchrun job writing
(:mod:`legged_jump.rl.distributed`). Everything that can be checked before the first iteration is checked before the
folder is made: counts that rsl-rl divides by, a plan whose joints disagree with its feet, an episode that ends
before the planned touch-down, flags that would be ignored.
"""

from __future__ import annotations

import argparse
import copy
import math
import os
import re
import shutil
import signal
import warnings
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rsl_rl.env import VecEnv
from rsl_rl.runners import OnPolicyRunner
from rsl_rl.utils import resolve_callable

from legged_jump import ROOT_DIR, logs_dir
from legged_jump.rl.distributed import owns_run_folder
from legged_jump.utils.config import class_to_dict, update_from_dict, validate_config
from legged_jump.utils.helpers import RunArgs, checkpoint_problem, get_load_path
from legged_jump.utils.io import WriteError, atomic_target
from legged_jump.utils.run_folder import RUN_FILE, RunFolder, WrongTaskError, open_run
from legged_jump.utils.task_registry import TaskRegistry, task_registry


class TrainingInterrupted(KeyboardInterrupt):
    """Training stopped by SIGINT or SIGTERM; ``checkpoint`` is the file that holds the last finished iteration (or
    None); ``signum`` the signal (the exit status is 128 + it, as a shell reports a process ended by it)."""

    def __init__(self, checkpoint: Path | None, iteration: int, signum: int = signal.SIGINT) -> None:
        super().__init__(f"interrupted after iteration {iteration}")
        self.checkpoint = checkpoint
        self.iteration = iteration
        self.signum = int(signum)


class CheckpointWriteError(WriteError):
    """A checkpoint could not be written; ``last_saved`` is the newest checkpoint on disk from this run (or None)."""

    def __init__(self, path: Path, reason: str, last_saved: Path | None) -> None:
        super().__init__(path, reason)
        self.last_saved = last_saved


class NothingToTrain(ValueError):
    """A resumed run is already at ``--max_iterations``: no folder is made, nothing runs."""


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
        self.critic_warmup = int(train_cfg.pop("critic_warmup", 0) or 0)  # ours too
        self.compiled = bool(train_cfg.pop("compile", False))  # ours too
        self.critic_lr_scale = float(train_cfg.pop("critic_lr_scale", 1.0) or 1.0)  # ours too
        if not (math.isfinite(self.critic_lr_scale) and self.critic_lr_scale > 0):
            raise ValueError(f"train.runner.critic_lr_scale must be a positive number, got {self.critic_lr_scale}")
        self.advantage_mask = str(train_cfg.pop("advantage_mask", "") or "")  # ours too
        if self.advantage_mask and not hasattr(env, "advantage_mask"):
            raise ValueError(f"train.runner.advantage_mask = '{self.advantage_mask}', but the env "
                             f"({type(env).__name__}) has no advantage_mask(observations, name) to say which samples")
        self.stance_anchor = float(train_cfg.pop("stance_anchor", 0.0) or 0.0)  # ours too
        if not (math.isfinite(self.stance_anchor) and self.stance_anchor >= 0):
            raise ValueError(f"train.runner.stance_anchor must be a number >= 0, got {self.stance_anchor}")
        if self.stance_anchor and not self.advantage_mask:
            raise ValueError("train.runner.stance_anchor holds the samples train.runner.advantage_mask drops; set "
                             "train.runner.advantage_mask (e.g. before_takeoff) too")
        self._anchor_actor: Any = None
        self._anchor_losses: list[torch.Tensor] = []
        betas = train_cfg.pop("adam_betas", None)  # ours too
        self.adam_betas = None if not betas else tuple(float(b) for b in betas)
        if self.adam_betas is not None and (len(self.adam_betas) != 2 or not all(0 <= b < 1 for b in self.adam_betas)):
            raise ValueError(f"train.runner.adam_betas must be two numbers in [0, 1), got {betas}")
        # rsl-rl's storage and models take a TensorDict, which the env builds only when asked (an evaluation env
        # has a plain dict); and JumpEnv, which does not inherit rsl-rl's VecEnv (importing it costs an evaluation
        # 1-2 s), counts as one wherever rsl-rl or a user checks
        if hasattr(env, "observations_as_tensordict"):
            env.observations_as_tensordict()
        VecEnv.register(type(env))
        super().__init__(env, train_cfg, log_dir=log_dir, device=device)
        # rsl-rl records the git state of its own install (site-packages: "Could not find git repository" on every
        # run, and an empty git/ folder); this repository's state is the one that says what code trained the run
        self.logger.git_status_repos = [str(ROOT_DIR)] if (ROOT_DIR / ".git").exists() else []
        self.last_saved: Path | None = None
        if self.compiled:
            self.compile_models()
        if self.critic_lr_scale != 1.0:
            self._split_critic_learning_rate()
        self._apply_betas()
        if self.stance_anchor:
            self._install_stance_anchor()

    def _apply_betas(self) -> None:
        """``adam_betas`` into every parameter group (Adam reads them there at each step; a loaded optimizer state
        brings the checkpoint's back, so this runs after ``load`` too)."""
        if self.adam_betas is None:
            return
        for group in self.alg.optimizer.param_groups:
            if "betas" not in group:
                raise ValueError(f"train.runner.adam_betas is set, but the optimizer ({type(self.alg.optimizer).__name__})"
                                 " has no betas: use train.algorithm.optimizer = 'adam' or 'adamw'")
            group["betas"] = self.adam_betas

    def _split_critic_learning_rate(self) -> None:
        """Give the critic its own parameter group at ``critic_lr_scale`` x PPO's learning rate (rsl-rl has one
        group for both). Why: with one Adam rate the critic moves as slowly as the actor's small fine-tuning rate
        and lags the policy; PPO's bootstrapped advantages then carry its stale values (session 14,
        docs/training.md). The adaptive schedule sets every group to its rate at each mini-batch, so the scale is
        put back before every step."""
        alg = self.alg
        actor = list(dict.fromkeys(alg.actor.parameters()))
        seen = set(map(id, actor))
        critic = [p for p in dict.fromkeys(alg.critic.parameters()) if id(p) not in seen]
        lr = float(alg.learning_rate)
        alg.optimizer = type(alg.optimizer)([{"params": actor, "lr": lr},
                                             {"params": critic, "lr": lr * self.critic_lr_scale}],
                                            **{k: v for k, v in alg.optimizer.defaults.items() if k != "lr"})
        optimizer, scale = alg.optimizer, self.critic_lr_scale
        step = optimizer.step

        def scaled_step(*args: Any, **kwargs: Any) -> Any:
            groups = optimizer.param_groups  # looked up each time: load_state_dict replaces the list
            groups[1]["lr"] = groups[0]["lr"] * scale
            return step(*args, **kwargs)

        alg.optimizer.step = scaled_step  # type: ignore[method-assign]

    def compile_models(self) -> None:
        """Compile the actor's and critic's MLPs in place (``nn.Module.compile``): the state-dict names stay those
        of the plain modules, so a checkpoint written here loads without torch.compile."""
        for name in ("actor", "critic"):
            model = getattr(self.alg, name, None)
            mlp = getattr(model, "mlp", None)
            if not isinstance(mlp, torch.nn.Module):
                raise ValueError(f"train.runner.compile is set, but the {name} ({type(model).__name__}) has no MLP "
                                 "to compile: set train.runner.compile = False")
            mlp.compile()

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

    def set_learning_rate(self, lr: float) -> None:
        """PPO's learning rate now, in every parameter group. Why: rsl-rl's ``load`` takes the rate from the
        checkpoint's optimizer, so a resume ran at the rate the run had stopped at whatever the config said; a
        fixed schedule, or a rate given on the command line, is meant (session 14: the resumes that asked for
        another rate, session 13's critic warm-up and session 12's ``s12_Pfix``, had run at their checkpoint's)."""
        self.alg.learning_rate = lr
        for i, group in enumerate(self.alg.optimizer.param_groups):
            group["lr"] = lr * (self.critic_lr_scale if i == 1 else 1.0)

    def save(self, path: str, infos: dict | None = None) -> None:
        """Like rsl-rl's save, but through a temporary file in the same folder and ``os.replace``."""
        path = Path(path)
        saved = self.alg.save()
        saved["iter"] = self.current_learning_iteration
        saved["infos"] = infos
        tmp = None
        try:
            tmp = atomic_target(path)
            torch.save(saved, tmp)
            os.replace(tmp, path)
        except (OSError, RuntimeError) as exc:  # torch.save reports a full disk as RuntimeError "unexpected pos"
            reason = (exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc).strip().splitlines()[0])
            raise CheckpointWriteError(path, reason[:200], self.last_saved) from exc
        finally:
            if tmp is not None:
                Path(tmp).unlink(missing_ok=True)
        self.last_saved = path
        self.logger.save_model(str(path), self.current_learning_iteration)

    def load(self, path: str, load_cfg: dict | None = None, strict: bool = True,
             map_location: str | None = None) -> dict:
        """rsl-rl's load, with a message that names the file when it does not fit this network."""
        opt = self.alg.optimizer
        plain_load = opt.load_state_dict
        opt.load_state_dict = lambda sd: plain_load(self._regroup(sd))  # type: ignore[method-assign]
        try:
            return super().load(path, load_cfg, strict, map_location)
        except (RuntimeError, KeyError, EOFError, OSError, ValueError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise ValueError(f"checkpoint {path} does not fit this task's network or is unreadable: {first}") from exc
        finally:
            opt.load_state_dict = plain_load  # type: ignore[method-assign]
            self._apply_betas()

    def _regroup(self, state: dict) -> dict:
        """A saved optimizer state in this optimizer's layout: one group for actor and critic (rsl-rl's) or two
        (``critic_lr_scale``), same parameter order, so a run resumes with or without the option; the critic's rate
        is this run's."""
        groups, mine = state["param_groups"], self.alg.optimizer.param_groups
        if len(groups) == len(mine):
            return state
        ids = [i for g in groups for i in g["params"]]
        if len(mine) == 1:
            return {"state": state["state"], "param_groups": [dict(groups[0], params=ids)]}
        n_actor = len(mine[0]["params"])
        lr = groups[0]["lr"]
        first = dict(groups[0], params=ids[:n_actor])
        return {"state": state["state"], "param_groups": [first, dict(groups[0], params=ids[n_actor:],
                                                                        lr=lr * self.critic_lr_scale)]}

    def learn(self, num_learning_iterations: int, init_at_random_ep_len: bool = False) -> None:
        """rsl-rl's learning loop; on SIGINT or SIGTERM save the last finished iteration and raise
        TrainingInterrupted."""
        start = self.current_learning_iteration
        state = {"in_update": False, "pending": False, "done": 0, "signum": signal.SIGINT}
        update = self.alg.update

        def guarded_update(*args: Any, **kwargs: Any) -> Any:
            state["in_update"] = True
            try:
                if self.advantage_mask:
                    self._mask_advantages()
                self._anchor_losses.clear()
                if start + state["done"] < self.critic_warmup:
                    out = self._update_critic_only(update, *args, **kwargs)
                else:
                    out = update(*args, **kwargs)
                if self._anchor_losses and isinstance(out, dict):
                    out["stance_anchor"] = float(torch.stack(self._anchor_losses).mean())
            finally:
                state["in_update"] = False
            state["done"] += 1
            self.apply_std_cap(start + state["done"])  # for the next iteration's rollout
            if state["pending"]:
                raise KeyboardInterrupt
            return out

        def on_signal(signum: int, frame: Any) -> None:
            state["signum"] = signum
            if state["in_update"]:
                state["pending"] = True  # let the PPO update finish: its parameters must not be half-written
                for sig in _STOP_SIGNALS:  # a second signal stops at once
                    signal.signal(sig, signal.default_int_handler)
                return
            raise KeyboardInterrupt

        self.apply_std_cap(start)
        if self.stance_anchor and self._anchor_actor is None:
            self._freeze_anchor()
        previous = {sig: signal.signal(sig, on_signal) for sig in _STOP_SIGNALS}
        self.alg.update = guarded_update  # type: ignore[method-assign]
        try:
            super().learn(num_learning_iterations, init_at_random_ep_len)
        except KeyboardInterrupt:
            raise self._save_interrupted(start, state["done"], state["signum"]) from None
        finally:
            self.alg.update = update  # type: ignore[method-assign]
            for sig, handler in previous.items():
                signal.signal(sig, handler)
            log_dir = getattr(self.logger, "log_dir", None)
            if log_dir is not None and (Path(log_dir) / "git").is_dir() and not any((Path(log_dir) / "git").iterdir()):
                (Path(log_dir) / "git").rmdir()  # no repository to record: no empty folder either

    def _mask_advantages(self) -> None:
        """Zero PPO's (already normalised) advantages on the rollout's samples that the env's
        ``advantage_mask(observations, name)`` marks 0: the actor gets no gradient of its own there, the critic still
        learns their returns. Why: fine-tuned on rough ground, the take-off's own gradient drove every chain off the
        jump it had learnt on flat ground, and the take-off pads are flat (session 14, docs/training.md)."""
        storage = self.alg.storage
        mask = self.env.advantage_mask(storage.observations, self.advantage_mask)
        storage.advantages = storage.advantages * mask.to(storage.advantages.dtype).reshape(storage.advantages.shape)

    def _install_stance_anchor(self) -> None:
        """Add ``stance_anchor`` x the mean squared distance between the actor's mean action and the anchor's (the
        actor as this run starts: see :meth:`learn`) on each mini-batch's masked samples to PPO's loss. Why: the mask
        takes away the take-off's own gradient, but the take-off still moved with the weights it shares with the
        landing (session 15: 50 iterations on, the proposed chain's hind feet landed 9-10 cm off their footholds on
        flat ground). rsl-rl's PPO adds two extra losses to its own, RND's and the mirror loss; the
        anchor rides on the mirror loss's call (scaled so that its coefficient does not weigh it), so it needs the
        mirror loss on."""
        sym = getattr(self.alg, "symmetry", None)
        if sym is None or not sym.use_mirror_loss:
            raise ValueError("train.runner.stance_anchor needs the mirror loss (train.algorithm.symmetry_cfg."
                             "use_mirror_loss with a positive mirror_loss_coeff): the anchor's loss rides on its call")
        compute, coef = sym.compute_loss, float(sym.mirror_loss_coeff)
        if coef <= 0:
            raise ValueError(f"train.runner.stance_anchor needs a positive mirror_loss_coeff, got {coef}")

        def with_anchor(actor: Any, batch: Any, original_batch_size: int) -> torch.Tensor:
            obs = batch.observations[:original_batch_size]  # before the mirror loss augments the batch
            held = self.env.advantage_mask(obs, self.advantage_mask).reshape(-1) == 0
            anchor = torch.zeros((), device=self.device)
            if self._anchor_actor is not None and bool(held.any()):
                with torch.no_grad():
                    target = self._anchor_actor(obs[held])
                anchor = torch.nn.functional.mse_loss(actor(obs[held]), target)
            self._anchor_losses.append(anchor.detach())
            return compute(actor, batch, original_batch_size) + (self.stance_anchor / coef) * anchor

        sym.compute_loss = with_anchor

    def _freeze_anchor(self) -> None:
        """The anchor is the actor this run starts from (after ``--resume`` / ``--init_from`` loaded it): a frozen
        copy, evaluated without gradients."""
        self._anchor_actor = copy.deepcopy(self.alg.actor).eval()
        for p in self._anchor_actor.parameters():
            p.requires_grad_(False)

    def _update_critic_only(self, update: Any, *args: Any, **kwargs: Any) -> Any:
        """One PPO update that moves the critic alone: the actor's parameters (its std included) get no gradient, and
        the learning rate the adaptive schedule raises on a zero KL is put back, so the first update after the
        warm-up does not step the actor at a rate it never earned."""
        actor = self.alg.actor
        frozen = [p for p in actor.parameters() if p.requires_grad]
        lr = self.alg.learning_rate
        for p in frozen:
            p.requires_grad_(False)
        try:
            return update(*args, **kwargs)
        finally:
            for p in frozen:
                p.requires_grad_(True)
            self.set_learning_rate(lr)

    def _save_interrupted(self, start: int, updates_done: int, signum: int = signal.SIGINT) -> TrainingInterrupted:
        """Save the last finished iteration; rsl-rl numbers the first iteration of a run ``start``."""
        if updates_done == 0:
            return TrainingInterrupted(None, start, signum)
        last = start + updates_done - 1
        self.current_learning_iteration = last
        log_dir = getattr(self.logger, "log_dir", None)
        if log_dir is None:
            return TrainingInterrupted(None, last, signum)
        path = Path(log_dir) / f"model_{last}.pt"
        self.save(str(path))
        return TrainingInterrupted(path, last, signum)


#: The signals that stop a training cleanly: Ctrl-C, and what ``timeout``, ``kill`` and cluster schedulers send.
_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def make_runner(env: Any, cfg_dict: dict, log_dir: str | None, device: str = "cpu") -> JumpRunner:
    """JumpRunner on ``env``; ``log_dir=None`` means no checkpoints and no tensorboard."""
    return JumpRunner(env, cfg_dict, log_dir=log_dir, device=device)


def make_task_runner(env: Any, task: str, args: RunArgs | argparse.Namespace | None = None, train_cfg: Any = None,
                     log_root: str | Path | None = None, registry: TaskRegistry = task_registry,
                     ) -> tuple[JumpRunner, Any, Path]:
    """rsl-rl's runner for ``env`` of the registered ``task``, with a fresh run folder; resume or fine-tune if asked.

    Returns (runner, train config, run folder). Everything is checked before anything is written: the counts rsl-rl
    divides by, the run and experiment names (plain folder names), the plan against the robot and the episode; a
    resume's run must be of this task and its checkpoint must load into this network, and a run already at
    ``max_iterations`` raises :class:`NothingToTrain`; a config that differs from the run's is reported (the new
    folder records the new one). ``--init_from`` starts a new run from another run's actor and critic weights. The
    folder is made exclusively (:meth:`RunFolder.create`): a second run started in the same second under the same
    name gets its own folder. ``args``: the command line, resolved (:class:`~legged_jump.utils.helpers.RunArgs`; a
    namespace is converted first).
    """
    run_args = RunArgs.of(args)
    entry = registry.get(task)
    if train_cfg is None:
        train_cfg = entry.train_cfg()
    # the env's device when --sim_device chose it (the warp backend's simulation device), else --device
    device = str(env.device) if run_args.sim_device else run_args.device
    _apply_train_args(train_cfg, run_args, device=device)
    validate_config(train_cfg, entry.train_cfg())
    check_train_counts(train_cfg)
    check_plan(env)
    resume, load_run, checkpoint = run_args.resume, run_args.load_run, run_args.checkpoint
    if not resume and (load_run or checkpoint is not None):
        raise ValueError("--load_run / --checkpoint pick the run that --resume continues: add --resume, or start a new "
                         "run from its weights with --init_from RUN_OR_CHECKPOINT")
    root = Path(log_root) if log_root is not None else logs_dir() / train_cfg.runner.experiment_name
    stamp = datetime.now().strftime("%b%d_%H-%M-%S")
    run = f"{stamp}_{train_cfg.runner.run_name}" if train_cfg.runner.run_name else stamp
    resume_path = None
    if resume:
        try:  # the one way a run is opened: its task checked, its configs read, its checkpoint found
            previous = open_run(task, load_run, checkpoint, registry=registry, root=root)
        except WrongTaskError as exc:
            raise ValueError(f"{exc}; to fine-tune a '{task}' policy from it, start a new run with "
                             f"--init_from {exc.path}") from None
        resume_path = previous.checkpoint
        changed = [f for f in previous.folder.changed_fields(env.cfg, train_cfg) if f not in _RESUME_FREE]
        if changed:
            shown = ", ".join(changed[:10]) + (f" and {len(changed) - 10} more" if len(changed) > 10 else "")
            warnings.warn(f"resuming {previous.run_dir} with a changed config ({shown}); the new run folder "
                          "records the new values", stacklevel=2)
    init_path = None
    if run_args.init_from:
        if resume_path is not None:
            raise ValueError("--init_from starts a new run from another run's weights; --resume continues a run: "
                             "pass one of them")
        init_path = init_checkpoint(run_args.init_from, registry=registry)
    cfg_dict = train_cfg_to_dict(train_cfg)
    sym = cfg_dict["algorithm"].get("symmetry_cfg")
    if sym is not None:  # the task's mirror refuses an asymmetric jump now, not after the first rollout
        resolve_callable(sym["data_augmentation_func"])(env=env, obs=None, actions=None)
    owner = owns_run_folder()  # under torchrun only rank 0 writes the run folder (legged_jump/rl/distributed.py)
    # the logger gets its folder once the folder exists (rsl-rl opens its writer only when learning starts)
    runner = make_runner(env, cfg_dict, log_dir=None, device=train_cfg.device)
    if resume_path is not None:
        print(f"Resuming from {resume_path}")
        runner.load(str(resume_path))
        lr_given = "learning_rate" in (run_args.train_overrides.get("algorithm") or {})
        if lr_given or train_cfg.algorithm.schedule == "fixed":
            runner.set_learning_rate(float(train_cfg.algorithm.learning_rate))
        if runner.current_learning_iteration >= int(train_cfg.runner.max_iterations):
            raise NothingToTrain(f"run {resume_path.parent} is at iteration {runner.current_learning_iteration}, "
                                 f"--max_iterations is {train_cfg.runner.max_iterations}: nothing to train (give a "
                                 "larger --max_iterations to continue it)")
    if init_path is not None:
        # weights only: the optimizer's state and the iteration count belong to the other task's run
        parts = {"actor": True, "critic": critic_fits(runner, init_path)}
        if parts["critic"]:
            print(f"Initialising the actor and critic from {init_path}")
        else:
            print(f"Initialising the actor from {init_path}; its critic saw other observations than this task's "
                  f"critic, which starts fresh (train.runner.critic_warmup = {runner.critic_warmup} iterations train "
                  "it alone)")
        runner.load(str(init_path), load_cfg=parts)
    log_dir = root / run
    if owner:
        folder = RunFolder.create(root, run)
        try:
            folder.write(task, env.cfg, train_cfg, env.reference,
                         init_from=str(init_path) if init_path is not None else None)
        except BaseException:
            shutil.rmtree(folder.path, ignore_errors=True)  # never a half-written run folder
            raise
        log_dir = folder.path
        runner.logger.log_dir = str(log_dir)
    return runner, train_cfg, log_dir


#: Train-config counts that rsl-rl divides by or loops over: 0 is a ZeroDivisionError deep in a run, or a run that
#: never checkpoints.
_POSITIVE_COUNTS = ("runner.max_iterations", "runner.save_interval", "runner.num_steps_per_env",
                    "algorithm.num_learning_epochs", "algorithm.num_mini_batches")
#: What a run or experiment name may hold: it is one folder under logs/, never a path.
_PLAIN_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._+=@-]*")


def check_train_counts(train_cfg: Any) -> None:
    """Refuse, naming the field, a count below 1 and a run or experiment name that is not a plain folder name."""
    for dotted in _POSITIVE_COUNTS:
        node = train_cfg
        for part in dotted.split("."):
            node = getattr(node, part)
        if isinstance(node, bool) or not isinstance(node, int) or node < 1:
            raise ValueError(f"train.{dotted} must be a whole number >= 1, got {node!r}")
    for flag, name in (("--run_name", train_cfg.runner.run_name), ("--experiment_name",
                                                                   train_cfg.runner.experiment_name)):
        if name and not _PLAIN_NAME.fullmatch(str(name)):
            raise ValueError(f"{flag} {name!r}: a run folder name is letters, digits and . _ + = @ - (no '/', no "
                             "'..'), so that the run lands in logs/<experiment>/<date>_<name>/")


#: How far (m) a plan's foot may lie from where its own joint angles put it on the robot before the plan is refused.
PLAN_FOOT_TOLERANCE = 0.005


def check_plan(env: Any) -> None:
    """Refuse a plan the task cannot learn from, naming the plan's file and the field.

    * its joint angles must put the feet where its ``foot_pos`` says (forward kinematics on the task's robot, every
      sample): a hand-edited plan whose joints and feet disagree trains the policy on a jump the robot cannot make;
    * the episode must last past the planned touch-down from the earliest trigger (``env.episode_length_s``): else no
      robot that starts standing ever lands in training.

    Envs without a plan and a MuJoCo model (tests' stand-ins) are not checked.
    """
    ref = getattr(env, "reference", None)
    model = getattr(getattr(env, "sim", None), "model", None)
    if ref is None or model is None or not hasattr(ref, "foot_pos"):
        return
    import mujoco

    from legged_jump.conventions import LEGS

    cfg = getattr(env, "cfg", None)
    named = getattr(getattr(cfg, "reference", None), "file", "") if cfg is not None else ""
    where = getattr(ref, "source_path", None) or (f"reference.file {named}" if named else "the task's plan")
    sites = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{leg}_foot") for leg in LEGS]
    if min(sites) >= 0 and model.nq == 7 + ref.joint_pos.shape[1]:
        d = mujoco.MjData(model)
        worst, at = 0.0, 0
        for i in range(ref.num_samples):
            d.qpos[:3], d.qpos[3:7], d.qpos[7:] = ref.base_pos[i], ref.base_quat[i], ref.joint_pos[i]
            mujoco.mj_kinematics(model, d)
            err = float(np.max(np.linalg.norm(d.site_xpos[sites] - ref.foot_pos[i], axis=-1)))
            if err > worst:
                worst, at = err, i
        if worst > PLAN_FOOT_TOLERANCE:
            raise ValueError(f"{where}: its joint_pos and foot_pos disagree (a foot {worst * 100:.1f} cm from where the "
                             f"joints put it at t = {ref.t[at]:.3f} s, tolerance {PLAN_FOOT_TOLERANCE * 100:.1f} cm): "
                             "plan it again (python -m legged_jump.planning) rather than editing it by hand")
    if cfg is not None and hasattr(cfg, "trigger"):
        needed = float(cfg.trigger.time_range[0]) + float(ref.t_touchdown)
        if float(cfg.env.episode_length_s) <= needed:
            raise ValueError(f"env.episode_length_s = {cfg.env.episode_length_s} s ends before the planned touch-down "
                             f"(earliest trigger {cfg.trigger.time_range[0]} s + touch-down {ref.t_touchdown:.3f} s of "
                             f"{where}): no robot would land in training; make it longer than {needed:.2f} s")


def critic_fits(runner: OnPolicyRunner, path: str | Path) -> bool:
    """Whether the checkpoint's critic has this runner's critic's parameters, name by name and shape by shape. A
    critic given more observations (``observations.critic_footholds``) does not: ``--init_from`` then loads the actor
    alone."""
    saved = torch.load(str(path), weights_only=False, map_location="cpu").get("critic_state_dict", {})
    own = runner.alg.critic.state_dict()
    return saved.keys() == own.keys() and all(saved[k].shape == own[k].shape for k in own)


def init_checkpoint(path: str | Path, registry: TaskRegistry = task_registry) -> Path:
    """The checkpoint ``--init_from`` names: a run folder's latest readable one, or a ``model_<it>.pt`` file.

    A run folder (one with ``run.yaml``), or a ``model_<it>.pt`` inside one, is opened the one way every run is
    (:func:`~legged_jump.utils.run_folder.open_run` under the task it recorded): its configs are read and checked
    and its checkpoint found as ``--resume``, play and evaluate find theirs, so an unreadable run fails here by
    file name, not half-way into loading weights. A checkpoint file elsewhere, or a folder without ``run.yaml``
    (runs older than the file), is taken as it is (only its weights are used either way).
    """
    p = Path(path)
    if p.is_file():
        problem = checkpoint_problem(p)
        if problem:
            raise ValueError(f"--init_from {path}: {problem}")
    elif not p.is_dir():
        raise FileNotFoundError(f"--init_from {path}: no such run folder or checkpoint file")
    folder = RunFolder(p if p.is_dir() else p.parent)
    iteration = None if p.is_dir() else _checkpoint_iteration(p)
    task = folder.info().get("task") if (folder.path / RUN_FILE).is_file() else None
    if task is not None and (p.is_dir() or iteration is not None):
        if task not in registry.tasks:
            raise ValueError(f"--init_from {path}: its run was trained as task '{task}', which is not registered "
                             f"here (known: {', '.join(sorted(registry.tasks))})")
        return open_run(task, folder.path, iteration, registry=registry, root=folder.path.parent).checkpoint
    if p.is_dir():
        return get_load_path(p.parent, str(p), None)
    return p


def _checkpoint_iteration(path: Path) -> int | None:
    """The ``<it>`` of a ``model_<it>.pt`` file name, else None (a checkpoint under another name)."""
    m = re.fullmatch(r"model_(\d+)\.pt", path.name)
    return int(m.group(1)) if m and path.name == f"model_{int(m.group(1))}.pt" else None


#: Fields a resume is expected to change (the new target length, the new folder's name).
#: ``train.seed``: runs made before the seed had one source recorded 1 while every run without --seed was seeded 0
#: (the env's default; rsl-rl reads no seed), so a resume of one would warn about a change that is none.
_RESUME_FREE = frozenset({"train.runner.max_iterations", "train.runner.run_name", "train.seed"})


def _apply_train_args(train_cfg: Any, args: RunArgs | argparse.Namespace | None, device: str | None = None) -> None:
    """The train.py flags that set train config fields (``--set train.<...>`` included); ``device``: the one the
    env runs on where it is not ``--device`` (``--sim_device``), else ``--device`` is taken."""
    if args is None:
        return
    run_args = RunArgs.of(args)
    train_cfg.apply_flags(max_iterations=run_args.max_iterations, experiment_name=run_args.experiment,
                          run_name=run_args.run_name, seed=run_args.seed, device=device or run_args.device)
    if run_args.train_overrides:
        update_from_dict(train_cfg, run_args.train_overrides)
