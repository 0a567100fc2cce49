"""Load a trained run, roll the policy out, measure the jump, record video.

Shared by ``play.py`` and the evaluation suite, so that "a run" means the same thing everywhere:
the run folder's own ``env_cfg.yaml`` and ``reference.npz`` (what it was trained with), plus a checkpoint.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from legged_jump import RESOURCES_DIR, logs_dir
from legged_jump.utils.helpers import get_load_path
from legged_jump.utils.run_folder import RunFolder
from legged_jump.utils.task_registry import TaskRegistry, task_registry

Policy = Callable[[torch.Tensor], torch.Tensor]


@dataclass
class LoadedRun:
    """Everything needed to replay a run."""

    task: str
    run_dir: Path
    checkpoint: Path
    env_cfg: Any
    reference: Any
    train_cfg: Any = None


def load_run(task: str, load_run: str | None = None, checkpoint: int | None = None,
             experiment: str | None = None, registry: TaskRegistry = task_registry) -> LoadedRun:
    """Find a run (latest by default) of ``task`` and rebuild its env config, train config and reference.

    ``registry`` holds the task (by default the one the task package registers into when a script imports it).
    Raises ValueError naming the file when the run belongs to another task or its files are unreadable.
    """
    _, train_cfg = registry.get_cfgs(task)
    root = logs_dir() / (experiment or train_cfg.runner.experiment_name)
    ckpt = get_load_path(root, load_run, checkpoint)
    env_cfg, train_cfg, reference = read_run_dir(task, ckpt.parent, registry)
    return LoadedRun(task, ckpt.parent, ckpt, env_cfg, reference, train_cfg)


def read_run_dir(task: str, run_dir: Path, registry: TaskRegistry = task_registry) -> tuple[Any, Any, Any]:
    """(env_cfg, train_cfg, reference) of a run folder: the task's configs updated from the run's YAML files,
    and the run's ``reference.npz`` (the task's reference loader where the run has none)."""
    folder = RunFolder(Path(run_dir))
    folder.check_task(task)
    env_cfg, train_cfg = registry.get_cfgs(task)
    folder.read_configs(env_cfg, train_cfg)
    reference = folder.reference()
    if reference is None:
        reference = registry.get(task).reference_loader(env_cfg)
    return env_cfg, train_cfg, reference


def deployment_cfg(env_cfg: Any) -> Any:
    """A copy of a task config in its deployment form: the training aids off, the task itself unchanged.

    Play and the evaluation both run a policy as it would run on the robot, so both start here:

    * no observation noise (``observations.add_noise``): it models sensor noise for robustness in training;
    * every robot starts standing (``init_state.reference_init_prob = 0``, ``landing_init_prob = 0``):
      reference-state initialisation drops robots mid-plan, which a deployed policy never sees;
    * no early end after a settled landing (``termination.end_after_landing``): it saves training samples, but a
      deployed robot must be watched standing to the end;
    * no episode end for leaving the plan (``termination.max_base_pos_error``) or for tilting
      (``termination.max_tilt``): both cut hopeless training episodes short, but a deployed robot that tilts or
      drifts keeps going, and it must be *measured* doing so (the evaluation scores a tilted robot; a reset would
      hide it). Play used to leave ``max_tilt`` on and so ended a tilting robot's episode where the evaluation
      went on: one helper makes the two read the same policy the same way.

    Fields an older run's config lacks are left alone. What only the evaluation needs on top (no start-posture
    noise or friction draws, base collisions recorded instead of ending the episode) is in
    :func:`legged_jump.eval.runner.eval_env_cfg`.
    """
    cfg = copy.deepcopy(env_cfg)
    cfg.observations.add_noise = False
    for name in ("reference_init_prob", "landing_init_prob"):
        if hasattr(cfg.init_state, name):
            setattr(cfg.init_state, name, 0.0)
    for name in ("max_base_pos_error", "max_tilt", "end_after_landing"):
        if hasattr(cfg.termination, name):
            setattr(cfg.termination, name, 0.0)
    return cfg


def output_dir(run_dir: Path) -> Path:
    """Where play and evaluation write for a run (exports, videos, results).

    The run folder itself, as in legged_gym, except for a shipped policy (under ``resources/``) or a folder this
    user cannot write: those go to ``logs/play/<folder name>`` so that shipped files stay byte-identical.
    """
    run_dir = Path(run_dir).resolve()
    shipped = run_dir.is_relative_to(RESOURCES_DIR.resolve())
    if shipped or not os.access(run_dir, os.W_OK):
        return logs_dir() / "play" / run_dir.name
    return run_dir


def policy_from_checkpoint(env: Any, train_cfg: Any, checkpoint: Path) -> tuple[Policy, Any]:
    """Rebuild the runner without logging, load the checkpoint, return (deterministic policy, runner).

    The policy runs on the env's device (a GPU for ``sim.backend=warp`` on CUDA), where the observations are."""
    from legged_jump.rl.runner import make_runner, train_cfg_to_dict

    device = str(getattr(env, "device", "cpu"))
    runner = make_runner(env, train_cfg_to_dict(train_cfg), log_dir=None, device=device)
    runner.load(str(checkpoint), map_location=device)
    actor = runner.get_inference_policy(device=device)

    def policy(obs: Any) -> torch.Tensor:
        with torch.inference_mode():
            return actor(obs)

    return policy, runner


@dataclass
class JumpMetrics:
    """The jump's numbers, per robot."""

    distance: np.ndarray  # final forward displacement of the trunk (m)
    lateral: np.ndarray
    landing_error: np.ndarray  # final trunk xy distance to the planned landing (m)
    peak_torque: np.ndarray  # max |tau| over the episode (N m)
    survived: np.ndarray  # landed: no episode end (base collision, tilt, NaN) and upright at the end
    trunk_clear: np.ndarray | None = None  # only: no episode end (the trunk never touched; may lie on its side)
    frames: list = field(default_factory=list)

    def summary(self, min_distance: float = 0.6) -> dict[str, float]:
        """Aggregates; ``landed_beyond_rate``: landed and jumped at least ``min_distance`` forward (m)."""
        return {
            "landed_beyond_rate": float((self.survived & (self.distance >= min_distance)).mean()),
            "min_distance": float(min_distance),
            "distance_mean": float(self.distance.mean()),
            "distance_min": float(self.distance.min()),
            "distance_p10": float(np.percentile(self.distance, 10)),
            "distance_median": float(np.median(self.distance)),
            "landed_distance_min": float(self.distance[self.survived].min()) if self.survived.any() else float("nan"),
            "lateral_mean": float(self.lateral.mean()),
            "landing_error_mean": float(self.landing_error.mean()),
            "peak_torque_max": float(self.peak_torque.max()),
            "survival_rate": float(self.survived.mean()),
            "trunk_clear_rate": float(self.trunk_clear.mean()) if self.trunk_clear is not None else float("nan"),
            "num_trials": int(self.survived.size),
        }


#: A robot counts as landed if, at the end of its episode, |roll| and |pitch| are below this (rad) ...
UPRIGHT_TILT = 0.5
#: ... and its trunk is this far above its start ground (m; standing: 0.27, lying on the side: ~0.14).
UPRIGHT_HEIGHT = 0.18


def rollout_jump(env: Any, policy: Callable[[Any], torch.Tensor], num_steps: int | None = None,
                 on_step: Callable[[Any], None] | None = None) -> JumpMetrics:
    """One episode on every robot of ``env`` from a fresh reset; robots that end early are frozen in the record.

    A robot has landed if its episode did not end early (no base collision, tilt or NaN) and it stands upright at
    the end: no trunk contact alone is not enough, a robot lying on its side on its hips has none.

    ``policy`` takes the env's observation TensorDict (wrap an exported policy as ``lambda o: f(o["policy"])``).
    """
    n = env.num_envs
    steps = num_steps or env.max_episode_length - 1
    obs, _ = env.reset()
    alive = torch.ones(n, dtype=torch.bool)
    peak = torch.zeros(n)
    final_pos = env.state.base_pos.clone()
    origins = env.env_origins.clone()
    for _ in range(steps):
        with torch.inference_mode():
            actions = policy(obs)
        obs, _, dones, extras = env.step(actions)
        torque = env.state.joint_torque.abs().max(dim=-1).values
        peak = torch.where(alive, torch.maximum(peak, torque), peak)
        ended = dones.bool() & ~extras["time_outs"].bool()
        # a robot reset this step: its pre-reset position is lost, keep the last one seen
        final_pos = torch.where((alive & ~dones.bool()).unsqueeze(-1), env.state.base_pos, final_pos)
        alive &= ~ended
        if on_step is not None:
            on_step(env)
    planned = origins + env.ref_base_pos[-1]
    disp = final_pos - origins
    err = torch.linalg.norm((final_pos - planned)[:, :2], dim=-1)
    upright = ~env.tilted(UPRIGHT_TILT) & (env.state.base_pos[:, 2] - origins[:, 2] > UPRIGHT_HEIGHT)
    landed = alive & upright
    return JumpMetrics(disp[:, 0].numpy(), disp[:, 1].numpy(), err.numpy(), peak.numpy(), landed.numpy(),
                       trunk_clear=alive.numpy())


class VideoRecorder:
    """Off-screen frames of world 0 while a rollout runs (``on_step`` of :func:`rollout_jump`), EGL when headless.

    A thin user of :class:`legged_jump.sim.render.JumpRenderer`: by default a side camera over the whole planned
    jump with the plan's footholds, trunk path and ghost drawn in (``cfg``: :class:`~legged_jump.sim.render.RenderCfg`).
    The overlay is built from the env's own plan and world-0 origin on the first frame, so callers only pass the
    model. ``every`` keeps one frame in ``every`` policy steps (2: 25 fps from the 50 Hz policy).
    """

    def __init__(self, model: Any, width: int = 480, height: int = 320, cfg: Any = None, every: int = 1) -> None:
        from legged_jump.sim.render import JumpRenderer, RenderCfg

        self.model = model
        self.cfg = cfg or RenderCfg(width=width, height=height)
        self.every = max(1, int(every))
        self.renderer = JumpRenderer(model, self.cfg)  # here, so that a machine without GL fails before the rollout
        self.frames: list[np.ndarray] = []
        self._calls = 0
        self._overlay_set = False

    def _set_overlay(self, env: Any) -> None:
        from legged_jump.sim.render import JumpOverlay

        self._overlay_set = True
        if getattr(env, "reference", None) is None:
            return
        terrain = getattr(env, "terrain", None)
        ground = None if terrain is None or terrain.is_flat else terrain.height_at
        self.renderer.set_overlay(JumpOverlay.from_reference(env.reference, env.env_origins[0].cpu().numpy(),
                                                             ground=ground, dt=float(env.step_dt)))

    def __call__(self, env: Any) -> None:
        self._calls += 1
        if (self._calls - 1) % self.every:
            return
        if not self._overlay_set:  # the plan and world 0's origin are known once the env runs
            self._set_overlay(env)
        step = int(env.ref_step[0]) if hasattr(env, "ref_step") else None
        self.frames.append(self.renderer.frame(env.state.qpos[0].cpu().numpy(), step))

    def save(self, path: str | Path, fps: float) -> Path:
        """Write the frames as ``.mp4`` or ``.gif`` (by the suffix), whole or not at all."""
        from legged_jump.sim.render import save_frames

        return save_frames(self.frames, path, fps=fps)
