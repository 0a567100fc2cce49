"""Regenerate the README gallery from whatever policies ship under resources/policies/.

    MUJOCO_GL=egl python docs/media/make_media.py                 # every shipped policy
    MUJOCO_GL=egl python docs/media/make_media.py --only a1_jump_flat --out /tmp/media

Per shipped policy folder (one with ``run.yaml`` naming its task and a ``model_<it>.pt``):

* ``<folder>.gif``: one robot (seed 0) jumping on the task's own ground, side camera over the whole planned jump,
  the plan's touch-down footholds (magenta), trunk path (blue line) and trunk ghost (faint blue) drawn in;
* ``<folder>_vs_plan.png``: that robot's trunk x / z, pitch, joint angles and torques against the plan;
* ``<folder>_plank_front_0.13.gif``: the policy in evaluate.py's ``landing/front@0.13`` cell (a 13 cm plank under
  the planned front-foot landing spots, first trial of seed 0), for the rough-ground policies; while none ships,
  for the flat one (``a1_jump_flat``), which shows what a policy that never saw a plank does with one.

GIFs are 480x300 at 25 fps from 0.3 s before the jump trigger to 1.2 s after the planned touch-down, one shared
palette, so each stays well under 1.5 MB. Nothing here trains or changes a policy; files are written whole.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

import envs  # noqa: E402,F401  (registers the tasks)
from legged_jump import RESOURCES_DIR  # noqa: E402

WIDTH, HEIGHT, FPS = 480, 300, 25
LEAD_S, TAIL_S = 0.3, 1.2  # clip: from LEAD_S before the trigger to TAIL_S after the planned touch-down
PLANK_CELL = ("front", 0.13)  # the height where the paper's order first shows (docs/results.md)


def shipped_policies(root: Path = RESOURCES_DIR / "policies") -> list[tuple[str, Path]]:
    """(task, folder) of every shipped policy: a folder with run.yaml (its task) and at least one checkpoint."""
    import yaml

    out = []
    for folder in sorted(p for p in root.iterdir() if p.is_dir()):
        run_yaml = folder / "run.yaml"
        if run_yaml.is_file() and any(folder.glob("model_*.pt")):
            task = (yaml.safe_load(run_yaml.read_text()) or {}).get("task")
            if task:
                out.append((str(task), folder))
    return out


def jump_clip(task: str, folder: Path, out: Path) -> dict[str, Path]:
    """Roll one robot of the policy out as play.py does (training aids off), write its GIF and trial-vs-plan plot."""
    from legged_jump.rl.playback import VideoRecorder, deployment_cfg, load_run, policy_from_checkpoint, rollout_jump
    from legged_jump.rl.trial_plot import TrialRecorder, plot_trial_vs_plan
    from legged_jump.sim.render import RenderCfg, save_frames
    from legged_jump.utils.task_registry import task_registry

    run = load_run(task, str(folder))
    cfg = deployment_cfg(run.env_cfg)  # the training aids off, exactly as play.py and the evaluation
    cfg.env.num_envs = 1
    env, _ = task_registry.make_env(task, env_cfg=cfg, reference=run.reference)
    with contextlib.redirect_stdout(io.StringIO()):  # rsl-rl prints the networks
        policy, _ = policy_from_checkpoint(env, run.train_cfg, run.checkpoint)
    every = max(1, int(round(1.0 / (FPS * env.step_dt))))
    video = VideoRecorder(env.sim.model, cfg=RenderCfg(width=WIDTH, height=HEIGHT), every=every)
    trial = TrialRecorder(0)
    metrics = rollout_jump(env, policy, on_step=lambda e: (video(e), trial(e)))
    print(f"  {folder.name}: jumped {metrics.distance[0]:.3f} m forward (plan {run.reference.base_pos[-1][0]:.2f} m), "
          f"{'landed upright' if metrics.survived[0] else 'did not land upright'}")
    # frame j shows the state after policy step j * every + 1
    steps = np.arange(len(video.frames)) * every + 1
    trigger = int(env.trigger_step[0])
    first = trigger - LEAD_S / env.step_dt
    last = trigger + (run.reference.t_touchdown + TAIL_S) / env.step_dt
    frames = [f for f, s in zip(video.frames, steps, strict=True) if first <= s <= last]
    name = folder.name
    paths = {"gif": save_frames(frames, out / f"{name}.gif", fps=1.0 / (every * env.step_dt)),
             "plot": plot_trial_vs_plan(trial.series(), out / f"{name}_vs_plan.png",
                                        title=f"{task} ({name}/{run.checkpoint.name}), one robot, seed 0")}
    env.sim.close()
    return paths


def plank_clip(task: str, folder: Path, out: Path, cell: tuple[str, float] = PLANK_CELL) -> dict[str, Path]:
    """The policy in one evaluate.py landing cell (scenario, height): one trial, its kept trace rendered as a GIF."""
    from legged_jump.eval.scene import trial_boxes
    from legged_jump.eval.suite import EvalCfg, PolicySource, build_cells, evaluate, sample_all_trials
    from legged_jump.rl.playback import load_run
    from legged_jump.sim.model import build_model
    from legged_jump.sim.render import JumpOverlay, RenderCfg, colour_platform, render_trace, save_frames
    from legged_jump.utils.task_registry import task_registry

    scenario, height = cell
    run = load_run(task, str(folder))
    ecfg = EvalCfg(num_trials=1, seed=0, keep_traces=1)
    cells = build_cells(["landing"], [scenario], [height], ecfg)
    with contextlib.redirect_stdout(io.StringIO()):
        result = evaluate(PolicySource("checkpoint", run.train_cfg, run.checkpoint), task_registry.get(task).env_class,
                          run.env_cfg, run.reference, cells, ecfg, log=lambda _: None)
    trial = sample_all_trials(cells, run.reference, ecfg)[0]
    trace, _ = result.traces[f"{cells[0].key}#0"]
    boxes = trial_boxes(trial)
    overlay = JumpOverlay.from_reference(run.reference, trace.origin, boxes=boxes, dt=float(trace.dt))
    every = max(1, int(round(1.0 / (FPS * trace.dt))))
    end = trace.trigger_time + run.reference.t_touchdown + TAIL_S
    keep = np.asarray(trace.t) <= end + 1e-9
    trace.t = np.asarray(trace.t)[keep]
    frames = render_trace(colour_platform(build_model(boxes=boxes), len(trial.planks)), trace, overlay, RenderCfg(width=WIDTH, height=HEIGHT),
                          every=every)
    rec = result.cells[0]["trials"][0]
    print(f"  {folder.name} on {cells[0].key}: outcome {rec['outcome']} ({rec['reason']}), jumped "
          f"{rec['jump_distance']:.3f} m")
    return {"plank_gif": save_frames(frames, out / f"{folder.name}_plank_{scenario}_{height:.2f}.gif",
                                     fps=1.0 / (every * trace.dt))}


def main(argv: list[str] | None = None) -> dict[str, Path]:
    p = argparse.ArgumentParser(description="Regenerate docs/media/ from the shipped policies")
    p.add_argument("--out", default=str(Path(__file__).resolve().parent), help="folder for the GIFs and plots")
    p.add_argument("--only", default=None, help="comma-separated policy folder names (default: all shipped)")
    p.add_argument("--no_plank", action="store_true", help="skip the plank-landing clips")
    p.add_argument("--plank_cell", default=f"{PLANK_CELL[0]}@{PLANK_CELL[1]:.2f}",
                   help="the landing cell of the plank clips, scenario@height (e.g. front@0.13)")
    args = p.parse_args(argv)
    try:
        scenario, height = args.plank_cell.split("@")
        cell = (scenario, float(height))
    except ValueError:
        raise SystemExit(f"make_media: --plank_cell {args.plank_cell!r} is not scenario@height, e.g. front@0.13") from None
    from legged_jump.sim.render import egl_available

    if not egl_available():
        raise SystemExit("make_media: no off-screen OpenGL; install libegl1 libegl-mesa0 libgl1-mesa-dri and set "
                         "MUJOCO_GL=egl")
    out = Path(args.out)
    policies = shipped_policies()
    if args.only:
        wanted = set(args.only.split(","))
        unknown = wanted - {f.name for _, f in policies}
        if unknown:
            raise SystemExit(f"make_media: no shipped policy named {', '.join(sorted(unknown))} "
                             f"(shipped: {', '.join(f.name for _, f in policies)})")
        policies = [(t, f) for t, f in policies if f.name in wanted]
    # the plank clip: the rough-ground policies (trained for it); while none ships, the flat one stands in
    plank = [f for t, f in policies if "rough" in t] or [f for t, f in policies if t == "a1_jump_flat"]
    written: dict[str, Path] = {}
    for task, folder in policies:
        print(f"{folder.name} ({task})")
        with_plank = not args.no_plank and folder in plank
        for k, v in {**jump_clip(task, folder, out), **(plank_clip(task, folder, out, cell) if with_plank else {})
                     }.items():
            written[f"{folder.name}:{k}"] = v
            print(f"  {v} ({v.stat().st_size / 1e3:.0f} kB)")
    return written


if __name__ == "__main__":
    main()
