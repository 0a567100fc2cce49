"""Replay a trained jump policy: print its numbers, record a video, export TorchScript + ONNX + the deployment.

    python play.py --task=a1_jump_flat                     # latest run, latest checkpoint
    python play.py --task=a1_jump_rough --load_run Dec14_18-00-00 --checkpoint 500 --num_envs 100

Its numbers are play's own: ``survival_rate`` counts a robot upright only with its trunk above 0.18 m at the end (the
shipped baseline lands in a crouch: 0.73 there), ``trunk_clear_rate`` the robots that never touched the ground with
the trunk; the landing score the README quotes (S, stabilised) is ``evaluate.py``'s. The export goes to
``<run>/exported/`` (``logs/play/<name>/exported/`` for a shipped policy): policy.pt, policy.onnx, reference.npz and
deploy.json, what ``python -m legged_jump.deploy`` runs (docs/deploy.md).
"""

from __future__ import annotations

import json
import os
from dataclasses import replace

import envs  # noqa: F401  (registers the tasks)
from legged_jump.rl.export import export_policy
from legged_jump.rl.playback import VideoRecorder, output_dir, policy_from_checkpoint, rollout_jump
from legged_jump.utils.helpers import RunArgs, get_args, run_cli
from legged_jump.utils.io import atomic_write, check_writable, jsonable
from legged_jump.utils.run_folder import RunFolder

#: train.py's flags that play.py would otherwise accept and ignore (get_args is shared by both scripts).
TRAINING_ONLY = {"resume": "--resume", "max_iterations": "--max_iterations", "init_from": "--init_from",
                 "run_name": "--run_name"}


#: Worlds play.py replays when --num_envs is not given (the task's training count would be thousands).
PLAY_NUM_ENVS = 16


def refuse_training_flags(args) -> None:
    """The command line gave a flag only train.py reads: say so instead of ignoring it."""
    given = [flag for name, flag in TRAINING_ONLY.items() if getattr(args, name, None)]
    if given:
        raise ValueError(f"{', '.join(given)}: train.py's flag(s); play.py replays a run (pick it with --load_run and "
                         "--checkpoint) and trains nothing")


def play_cli(args) -> dict:
    refuse_training_flags(args)
    return play(args)


def play(args) -> dict:
    """Replay the run the flags in ``args`` (play.py's namespace) name; returns the printed summary."""
    if getattr(args, "json", ""):
        check_writable(args.json)  # before the rollout, not after it
    render_cfg = None if args.no_video else _render_cfg(args)  # a bad --video_size / --camera fails here
    # the run's flags, resolved once (a bad --device or --set fails here); only this goes on into the library
    run_args = RunArgs.from_namespace(args)
    run_args = replace(run_args, num_envs=run_args.num_envs or PLAY_NUM_ENVS)
    run = RunFolder.open(run_args.task, run_args.load_run, run_args.checkpoint, run_args.experiment)  # one lookup
    cfg = run.env_cfg.deployment()  # training aids off, as the evaluation runs it
    env, _ = run.make_env(run_args, env_cfg=cfg)
    policy, runner = policy_from_checkpoint(env, run.train_cfg, run.checkpoint)
    out = output_dir(run.run_dir)
    paths = export_policy(runner.alg.get_policy(), env.num_obs, out / "exported", env=env, task=run.task)
    print(f"Loaded {run.checkpoint}\nExported {paths['torchscript']} and {paths['onnx']}, with the plan and "
          f"{paths['deploy'].name} for legged_jump.deploy (docs/deploy.md)")

    recorder = None
    callbacks = []
    if render_cfg is not None:
        os.environ.setdefault("MUJOCO_GL", "egl")
        recorder = VideoRecorder(env.sim.model, cfg=render_cfg)
        callbacks.append(recorder)
    trial = None
    if getattr(args, "plot", False):
        from legged_jump.rl.trial_plot import TrialRecorder

        trial = TrialRecorder(0)
        callbacks.append(trial)
    if not args.headless and os.environ.get("DISPLAY") and args.viewer:
        _view(env, policy)
    metrics = rollout_jump(env, policy, on_step=(lambda e: [cb(e) for cb in callbacks]) if callbacks else None)
    summary = metrics.summary(getattr(args, "min_distance", 0.6))
    summary["checkpoint"] = str(run.checkpoint)
    summary = jsonable(summary)  # a number that is undefined (no robot landed: landed_distance_min) is null, not NaN
    print(json.dumps(summary, indent=2))
    if getattr(args, "json", ""):
        with atomic_write(args.json) as f:  # never a half-written file; strict JSON
            json.dump(summary, f, indent=2, allow_nan=False)
    if recorder is not None:
        ext = getattr(args, "video_format", "mp4")
        video = recorder.save(out / "videos" / f"{run.checkpoint.stem}.{ext}", fps=int(round(1 / env.step_dt)))
        print(f"Video: {video}")
    if trial is not None:
        from legged_jump.rl.trial_plot import plot_trial_vs_plan

        plot = plot_trial_vs_plan(trial.series(), out / "plots" / f"{run.checkpoint.stem}_vs_plan.png",
                                  title=f"{run.task}: {run.checkpoint.parent.name}/{run.checkpoint.name}, robot 0")
        print(f"Trial vs plan: {plot}")
    return summary


def _render_cfg(args):
    """The video's look from the flags: ``--video_size WxH``, ``--camera``, ``--no_overlays`` (one-line errors)."""
    from legged_jump.sim.render import RenderCfg

    spec = getattr(args, "video_size", "640x400")
    try:
        width, height = (int(v) for v in str(spec).lower().split("x"))
    except ValueError:
        raise ValueError(f"--video_size must look like 640x400, got {spec!r}") from None
    overlays = not getattr(args, "no_overlays", False)
    return RenderCfg(width=width, height=height, camera=getattr(args, "camera", "side"), footholds=overlays,
                     plan_path=overlays, ghost=overlays)


def _view(env, policy) -> None:
    """Interactive MuJoCo viewer on world 0 (needs a display)."""
    import mujoco
    import mujoco.viewer

    data = mujoco.MjData(env.sim.model)
    obs, _ = env.reset()
    with mujoco.viewer.launch_passive(env.sim.model, data) as viewer:
        for _ in range(env.max_episode_length - 1):
            obs, *_ = env.step(policy(obs))
            data.qpos[:] = env.state.qpos[0].numpy()
            mujoco.mj_forward(env.sim.model, data)
            viewer.sync()


if __name__ == "__main__":
    run_cli(play_cli, get_args("Replay a trained legged_jump policy", extra=[
        {"name": "--no_video", "action": "store_true", "help": "skip the MP4"},
        {"name": "--camera", "default": "side", "choices": ["side", "track", "follow"],
         "help": "video camera: side (fixed, frames the whole planned jump), track (side view sliding with the "
                 "trunk), follow (close, trunk-centred)"},
        {"name": "--no_overlays", "action": "store_true",
         "help": "video without the plan's footholds, trunk path and ghost"},
        {"name": "--video_format", "default": "mp4", "choices": ["mp4", "gif"], "help": "video file type"},
        {"name": "--video_size", "default": "640x400", "help": "video width x height in pixels (up to 1280x960)"},
        {"name": "--plot", "action": "store_true",
         "help": "also plot robot 0 against the plan (trunk x/z, pitch, joint angles, torques) as PNG"},
        {"name": "--viewer", "action": "store_true", "help": "open the MuJoCo viewer (needs a display)"},
        {"name": "--json", "default": "", "help": "also write the jump numbers to this JSON file"},
        {"name": "--min_distance", "type": float, "default": 0.6,
         "help": "landed_beyond_rate counts robots that landed upright at least this far forward (m)"},
    ]))
