"""Load a trained run, roll the policy out, measure the jump, record video.

Shared by ``play.py`` and the evaluation suite, so that "a run" means the same thing everywhere:
the run folder's own ``env_cfg.yaml`` and ``reference.npz`` (what it was trained with), plus a checkpoint.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from legged_jump import RESOURCES_DIR, logs_dir
from legged_jump.task import JumpTask, JumpTaskConfig
from legged_jump.utils.run_folder import OpenedRun, open_run
from legged_jump.utils.task_registry import TaskRegistry, task_registry

Policy = Callable[[torch.Tensor], torch.Tensor]


#: A run opened for replay: :class:`legged_jump.utils.run_folder.OpenedRun` (task, folder, checkpoint, configs, plan,
#: exports), the one way a run is opened.
LoadedRun = OpenedRun


def load_run(task: str, load_run: str | None = None, checkpoint: int | None = None,
             experiment: str | None = None, registry: TaskRegistry = task_registry) -> OpenedRun:
    """Find a run (latest by default) of ``task`` with its configs and plan: :func:`~legged_jump.utils.run_folder.
    open_run` (kept for its callers: scripts, benchmarks, tests).

    Raises ValueError naming the file when the run belongs to another task or its files are unreadable.
    """
    return open_run(task, load_run, checkpoint, experiment=experiment, registry=registry)


def read_run_dir(task: str, run_dir: Path, registry: TaskRegistry = task_registry) -> tuple[Any, Any, Any]:
    """(env_cfg, train_cfg, reference) of a run folder, checkpoints or not (:func:`~legged_jump.utils.run_folder.
    open_run` with ``need_checkpoint=False``)."""
    run = open_run(task, run_dir, registry=registry, need_checkpoint=False)
    return run.env_cfg, run.train_cfg, run.reference


def deployment_cfg(env_cfg: JumpTaskConfig) -> JumpTaskConfig:
    """A copy of a task config in its deployment form (the training aids off): the config's own
    :meth:`~legged_jump.task.JumpTaskConfig.deployment`, which decides the fields (``envs/base/jump_config.py``).
    Play and the evaluation both start from it, so both read a policy the same way."""
    return env_cfg.deployment()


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


def policy_from_checkpoint(env: JumpTask, train_cfg: Any, checkpoint: Path) -> tuple[Policy, Any]:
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


def rollout_jump(env: JumpTask, policy: Callable[[Any], torch.Tensor], num_steps: int | None = None,
                 on_step: Callable[[JumpTask], None] | None = None) -> JumpMetrics:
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

    def _set_overlay(self, env: JumpTask) -> None:
        from legged_jump.sim.render import JumpOverlay

        self._overlay_set = True
        if getattr(env, "reference", None) is None:
            return
        terrain = getattr(env, "terrain", None)
        ground = None if terrain is None or terrain.is_flat else terrain.height_at
        self.renderer.set_overlay(JumpOverlay.from_reference(env.reference, env.env_origins[0].cpu().numpy(),
                                                             ground=ground, dt=float(env.step_dt)))

    def __call__(self, env: JumpTask) -> None:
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
