"""The ``evaluate.py`` command line: flags -> suites, policy, run config and output folder -> results.

:func:`main` resolves everything a user can get wrong (flags, scenario names, the run, the policy file, the output
folder) before anything is simulated; ``evaluate.py`` calls it through :func:`legged_jump.utils.helpers.run_cli`,
which turns those errors into one line. The tasks come from the registry (``legged_jump.utils.task_registry``),
which the calling script fills by importing its task package; ``registry`` names another one.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

from legged_jump.eval.policies import ExportedPolicy, open_exported_policy
from legged_jump.eval.records import SCORING, rescore
from legged_jump.eval.report import (
    compare_results,
    markdown_report,
    moved_paths,
    staged_out_dir,
    write_cell_clips,
    write_outputs,
)
from legged_jump.eval.runner import BandCfg, eval_env_cfg
from legged_jump.eval.scenarios import MAX_PLANK_HEIGHT, PAPER_HEIGHTS, PAPER_SCENARIOS, PlankCfg, parse_heights
from legged_jump.eval.suite import EvalCfg, EvalRun, PolicySource, build_cells, evaluate, sample_all_trials
from legged_jump.eval.traces import load_traces
from legged_jump.sim import check_backend, default_device, env_device
from legged_jump.sim.model import robot_file
from legged_jump.utils.helpers import check_torch_device, configure_threads
from legged_jump.utils.run_folder import OpenedRun, open_run
from legged_jump.utils.task_registry import TaskEntry, TaskRegistry, task_registry

__all__ = ["BUILTIN_POLICIES", "build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    """legged_gym-style flags (``--task``, ``--load_run``, ``--checkpoint``) plus the protocol's own."""
    from legged_jump.eval.suites import registered_suites, suite_names
    from legged_jump.utils.helpers import DefaultsHelpFormatter

    p = argparse.ArgumentParser(description="Evaluate a jump policy: landing scenarios, scores, energy, plots",
                                formatter_class=DefaultsHelpFormatter)
    p.add_argument("--task", default="a1_jump_rough", help="registered task (its config and reference)")
    p.add_argument("--load_run", default=None, help="run folder name or path (default: the latest)")
    p.add_argument("--checkpoint", type=int, default=None, help="checkpoint iteration (default: the latest)")
    p.add_argument("--experiment_name", default=None, help="log folder under logs/ (default: the task's)")
    p.add_argument("--policy", default=None,
                   help="exported policy (.onnx / .pt), 'zero' (zero actions: home posture, or the plan in residual mode), 'init' (fresh actor) or "
                        "'reference' (open-loop replay of the plan's joint angles); "
                        "default: the run's checkpoint")
    p.add_argument("--reference", default=None, help="a JumpReference .npz instead of the run's / task's")
    suites = "; ".join(f"{n}: {s.summary}" for n, s in registered_suites().items())  # whatever is registered now
    p.add_argument("--suite", default="landing",
                   help=f"comma-separated, or all (= {','.join(suite_names(in_all=True))}). {suites}")
    p.add_argument("--scenarios", default=",".join(PAPER_SCENARIOS),
                   help="landing scenarios: names or feet like FR+FL (one plank) / FR/RL (two planks)")
    p.add_argument("--heights", default=",".join(f"{h:.2f}" for h in PAPER_HEIGHTS), help="plank heights (m)")
    p.add_argument("--trials", type=int, default=20, help="trials per cell")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--sim_dt", type=float, default=None, help="physics dt (s); 0.001 = PD at 1 kHz, policy 50 Hz")
    p.add_argument("--action_noise", type=float, default=0.0, metavar="STD",
                   help="Gaussian noise on every action (action units, like PPO's 'Mean action std'); 0 = deterministic")
    p.add_argument("--max_envs", type=int, default=256, help="worlds per batch")
    p.add_argument("--nthread", "--threads", dest="nthread", type=int, default=None,
                   help="CPU threads, for the rollout and torch alike (default: $OMP_NUM_THREADS when set, else all "
                        "cores); with N jobs side by side give each cores / N")
    p.add_argument("--start_platform", type=float, default=None,
                   help="start platform height for hind-foot scenarios (m; the paper's 0.10; 0 disables)")
    p.add_argument("--band_stiffness", type=float, default=None, help="elastic band stiffness (N/m)")
    p.add_argument("--band_rest_length", type=float, default=None, help="elastic band rest length (m)")
    p.add_argument("--band_anchor", default=None, help="band anchor x,y,z in the start frame (m)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                   help="override a task config field, e.g. --set control.kd=0.8 (repeatable)")
    p.add_argument("--label", default=None, help="policy name in tables and legends")
    p.add_argument("--out", default=None,
                   help="output folder, must not exist yet or be empty (default: <run>/eval/<suite> for a run "
                        "under logs/, else logs/eval/<task>_<name>/<suite>)")
    p.add_argument("--overwrite", action="store_true", help="replace the results in an existing --out folder")
    p.add_argument("--device", default=None,
                   help="where the trials are simulated, on the run's sim.backend: cpu, or cuda[:N] for sim.backend=warp "
                        "(default: the CPU for mujoco; for warp the first GPU, else warp's CPU device)")
    p.add_argument("--rescore", default=None, metavar="DIR",
                   help="score an earlier result folder again under today's rules (no simulation) into --out")
    p.add_argument("--no_figures", action="store_true", help="skip the figures")
    p.add_argument("--video", action="store_true",
                   help="also write one clip per cell (its first trial) to <out>/videos/ (needs MUJOCO_GL=egl)")
    p.add_argument("--camera", default="side", choices=("side", "track", "follow"), help="camera of the --video clips")
    p.add_argument("--compare", default=None,
                   help="comma-separated result folders to combine (no evaluation): tables and figures")
    p.add_argument("--labels", default=None, help="comma-separated labels for --compare")
    return p


def _eval_cfg_from_args(args: argparse.Namespace) -> EvalCfg:
    """The evaluation settings from the flags, every number checked here and refused by its flag's name.

    argparse's ``float`` takes ``nan`` and ``inf``: unchecked, ``--band_anchor nan,0,0`` ran the whole suite and
    reported the policy as failed (``sim_diverged``), which reads as a verdict on the policy, not on the input.
    """
    if args.sim_dt is not None and not (math.isfinite(args.sim_dt) and args.sim_dt > 0):
        raise ValueError(f"--sim_dt must be a positive number of seconds (e.g. 0.001 for the PD at 1 kHz), "
                         f"got {args.sim_dt:g}")
    _check_number("--action_noise", args.action_noise, "an action std (action units; 0 = deterministic)")
    planks = PlankCfg()
    if args.start_platform is not None:
        height = _check_number("--start_platform", args.start_platform, "a height in m (0 disables it)",
                               maximum=MAX_PLANK_HEIGHT)
        planks = PlankCfg(start_platform_height=height)
    band = asdict(BandCfg())
    if args.band_stiffness is not None:
        band["stiffness"] = _check_number("--band_stiffness", args.band_stiffness, "a stiffness in N/m")
    if args.band_rest_length is not None:
        band["rest_length"] = _check_number("--band_rest_length", args.band_rest_length, "a length in m")
    if args.band_anchor is not None:
        band["anchor"] = _parse_anchor(args.band_anchor)
    return EvalCfg(num_trials=args.trials, seed=args.seed, max_envs=args.max_envs, nthread=args.nthread,
                   device=args.device, sim_dt=args.sim_dt, action_noise=args.action_noise, planks=planks, band=BandCfg(**band))


def _check_number(flag: str, value: float, what: str, maximum: float | None = None) -> float:
    """``value`` when it is finite and in ``[0, maximum]``, else a ValueError naming ``flag``.

    Every float flag checked here is a size (a std, a height, a stiffness, a length), so a negative value is as
    meaningless as NaN or infinity; ``maximum`` catches a unit slip (a platform of ``10``: 10 m, not 10 cm).
    """
    if math.isfinite(value) and value >= 0 and (maximum is None or value <= maximum):
        return float(value)
    bound = ">= 0" if maximum is None else f"in [0, {maximum:g}]"
    slip = maximum is not None and math.isfinite(value) and value > 1
    hint = " (heights are in metres: 0.10 is 10 cm)" if slip else ""
    raise ValueError(f"{flag} must be {what}: a finite number {bound}, got {value:g}{hint}")


def _parse_anchor(text: str) -> tuple[float, float, float]:
    """``--band_anchor x,y,z``: exactly three finite numbers (m, in the start frame; any sign: y < 0 is the right)."""
    try:
        xyz = tuple(float(v) for v in text.split(","))
    except ValueError:
        xyz = ()
    if len(xyz) != 3 or not all(math.isfinite(v) for v in xyz):
        raise ValueError(f"--band_anchor needs three finite numbers x,y,z (m, start frame), got {text!r}")
    x, y, z = xyz
    return x, y, z


def _heights_from_args(args: argparse.Namespace) -> list[float]:
    """``--heights`` parsed and checked whatever the suite, the error prefixed with the flag's name (the parser's
    own message names the height, not the flag)."""
    try:
        return parse_heights(args.heights)
    except ValueError as exc:
        raise ValueError(f"--heights: {exc}") from None


def _resolve_policy(args: argparse.Namespace, registry: TaskRegistry
                    ) -> tuple[PolicySource, Any, Any, dict, TaskEntry]:
    """(policy source, env config, reference, metadata, task entry) from the flags: a run, an exported file, or a
    built-in.

    The env config and reference are the run's own when there is a run (a checkpoint, or an export inside a run
    folder: :func:`legged_jump.utils.run_folder.open_run`, which looks the task up), else the task's; ``--set``
    overrides apply to the config before the task's reference is loaded.
    """
    from legged_jump.planning import JumpReference

    meta: dict = {"task": args.task}
    reference = None
    run = None
    exported = None
    if args.policy is None:
        run = open_run(args.task, args.load_run, args.checkpoint, experiment=args.experiment_name, registry=registry)
        source = PolicySource("checkpoint", run.train_cfg, run.checkpoint)
        meta.update(run_dir=str(run.run_dir), checkpoint=str(run.checkpoint))
    elif args.policy not in BUILTIN_POLICIES:
        exported = _open_policy_file(Path(args.policy))  # opened once: the rollout runs this same one
        run = _exported_run(args.task, Path(args.policy), meta, registry)
    if run is not None:
        entry, env_cfg, train_cfg = run.entry, run.env_cfg, run.train_cfg
        reference = None if args.reference else run.reference  # --reference replaces it below
    else:  # a built-in policy, or an export standing alone: the task's own configs and plan
        entry = registry.get(args.task)
        env_cfg, train_cfg = entry.task_cfg(), entry.train_cfg()
    if args.policy is not None:
        source = PolicySource(args.policy, train_cfg, exported=exported)
    _apply_overrides(env_cfg, entry.task_cfg(), args.overrides, meta)
    if args.reference:
        reference = JumpReference.load(args.reference)
        meta["reference_file"] = str(args.reference)
    if reference is None:
        reference = entry.reference_loader(env_cfg)
    return source, env_cfg, reference, meta, entry


BUILTIN_POLICIES = ("zero", "init", "reference")


def _open_policy_file(path: Path) -> ExportedPolicy:
    """``--policy FILE`` loaded, once: a missing file or one that does not load fails here, before any output
    folder or simulation, and the evaluation runs this loaded policy (the file is not read again)."""
    if not path.is_file():
        raise FileNotFoundError(f"--policy {path}: no such file (an exported .onnx / .pt, or one of "
                                f"{', '.join(BUILTIN_POLICIES)})")
    return open_exported_policy(path)


def _exported_run(task: str, path: Path, meta: dict, registry: TaskRegistry) -> OpenedRun | None:
    """For an export inside a run folder (``<run>/exported/policy.onnx``): that run, opened (its configs and
    reference); for a file standing alone: None (the task's configs and plan are used)."""
    run_dir = next((d for d in (path.parent, path.parent.parent) if (d / "env_cfg.yaml").is_file()), None)
    if run_dir is None:
        return None
    meta["run_dir"] = str(run_dir)
    return open_run(task, run_dir, registry=registry, need_checkpoint=False)


def _apply_overrides(env_cfg: Any, schema: Any, overrides: Sequence[str], meta: dict) -> None:
    """``--set SECTION.FIELD=VALUE`` on the env config, validated against the task's config class."""
    if not overrides:
        return
    from legged_jump.utils.config import update_from_dict, validate_config
    from legged_jump.utils.helpers import parse_overrides

    update_from_dict(env_cfg, parse_overrides(list(overrides)))
    validate_config(env_cfg, schema)  # the schema's own open sections (a new reward term is a new key)
    meta["overrides"] = list(overrides)


def _default_out(args: argparse.Namespace, meta: dict) -> Path:
    from legged_jump import logs_dir

    tag = args.suite.replace(",", "+") + (f"_dt{args.sim_dt:g}" if args.sim_dt else "")
    run_dir = Path(meta["run_dir"]).resolve() if "run_dir" in meta else None
    if run_dir is not None and run_dir.is_relative_to(logs_dir().resolve()):
        return run_dir / "eval" / tag  # a training run's own results, next to its checkpoints
    # a shipped policy (resources/policies/...) or a file standing alone: results go under logs/, never next to it
    name = run_dir.name if run_dir is not None else Path(args.policy or "policy").stem
    return logs_dir() / "eval" / f"{args.task}_{name}" / tag


def _git_commit() -> str | None:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              check=True, cwd=Path(__file__).parent).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def main(argv: Sequence[str] | None = None, registry: TaskRegistry = task_registry) -> dict[str, Path]:
    """Run the CLI; returns the written paths (and prints where they are). ``--task`` names a task of ``registry``.

    Every user error (a bad flag value, an unknown scenario, a policy file that does not load or fit, a taken or
    unwritable ``--out``) raises ``ValueError`` / ``FileNotFoundError`` / ``KeyError`` *before* any simulation;
    ``evaluate.py`` turns them into one line through :func:`legged_jump.utils.helpers.run_cli`.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    if args.labels is not None and not args.compare:  # else silently unused
        raise ValueError("--labels goes with --compare (the name of one evaluation's policy is --label)")
    if args.compare or args.rescore:
        return _main_offline(args)
    if args.device is not None:
        check_torch_device(args.device)
    if args.video:
        from legged_jump.sim.render import egl_available

        if not egl_available():  # before the suite runs, not after it
            raise ValueError("--video: no off-screen OpenGL here; install libegl1 libegl-mesa0 libgl1-mesa-dri and "
                             "set MUJOCO_GL=egl, or drop --video")
    cfg = _eval_cfg_from_args(args)
    configure_threads(cfg.nthread)  # torch takes the rollout's count: no oversubscribed cores (its docstring)
    heights = _heights_from_args(args)
    cells = build_cells(args.suite, args.scenarios, heights, cfg)  # bad names fail here, before any loading
    source, env_cfg, reference, meta, entry = _resolve_policy(args, registry)
    backend = check_backend(env_cfg.sim.backend)  # the run's physics, on a device it runs on: refused before any output
    env_device(backend, args.device or default_device(backend), None, flag="--device")
    if cfg.sim_dt is not None:  # the policy period must be a whole number of physics steps
        eval_env_cfg(env_cfg, 1, 1, cfg.sim_dt)
    env_class = entry.env_class
    meta.update(git_commit=_git_commit(), command="python evaluate.py " + " ".join(argv))
    out = Path(args.out) if args.out else _default_out(args, meta)
    label = args.label or (args.policy and Path(args.policy).stem) or Path(meta.get("run_dir", args.task)).name
    with staged_out_dir(out, args.overwrite) as stage:
        run = evaluate(source, env_class, env_cfg, reference, cells, cfg, meta=meta)
        _print_summary(label, run)  # first: a write that fails (a full disk) still leaves the numbers on screen
        written = write_outputs(run, stage, label=label, figures=not args.no_figures)
        if args.video:
            written.update(write_cell_clips(run, cells, sample_all_trials(cells, reference, cfg), reference,
                                            stage / "videos", camera=args.camera,
                                            robot_xml=robot_file(env_cfg.asset.file)))
        paths = moved_paths(written, stage, out)
    print(f"Results written to {out.resolve()}")
    for k, v in paths.items():
        print(f"  {k}: {v}")
    return paths


def _print_summary(label: str, run: EvalRun) -> None:
    """The cell scores (the report's tables before its per-cell reasons) on stdout, flushed.

    Printed before any result file is written: when the disk fills at the end of an evaluation, the one-line
    ``cannot write`` error (:class:`legged_jump.utils.io.WriteError`) leaves nothing on disk, but the numbers of
    the work already done stay on screen (and in a redirected stdout on another disk).
    """
    print(markdown_report({label: run.to_dict()}).split("## Reasons")[0], flush=True)


def _compare_labels(args: argparse.Namespace, dirs: Sequence[str]) -> list[str] | None:
    """``--labels`` for ``--compare``: one per folder, in order, or none (each run's own label).

    A count that does not match was silently cut or padded with the runs' own labels, so a table could name a
    policy after another one's label; it is refused with both counts instead.
    """
    if args.label is not None:
        raise ValueError("--compare takes --labels (one per folder, comma-separated), not --label")
    if args.labels is None:
        return None
    labels = [lab.strip() for lab in args.labels.split(",") if lab.strip()]
    if len(labels) != len(dirs):
        raise ValueError(f"--labels: {len(labels)} label{'s' * (len(labels) != 1)} given for {len(dirs)} --compare "
                         f"folder{'s' * (len(dirs) != 1)}; give one label per folder, in order")
    return labels


def _main_offline(args: argparse.Namespace) -> dict[str, Path]:
    """``--compare`` (several result folders in one table and figures) and ``--rescore`` (one folder scored again)."""
    from legged_jump import logs_dir

    if args.compare and args.rescore:
        raise ValueError("--compare and --rescore do not go together: give one")
    if args.compare:
        dirs = [d for d in args.compare.split(",") if d.strip()]
        if not dirs:
            raise ValueError(f"--compare needs result folders, comma-separated, got {args.compare!r}")
        labels = _compare_labels(args, dirs)  # before the output folder is made
        out = Path(args.out) if args.out else logs_dir() / "eval" / "compare"
        with staged_out_dir(out, args.overwrite) as stage:
            paths = moved_paths(compare_results(dirs, stage, labels, figures=not args.no_figures), stage, out)
        print(f"Comparison written to {out.resolve()}")
    else:
        src = Path(args.rescore)
        if not (src / "results.json").is_file():
            raise FileNotFoundError(f"--rescore {src}: no results.json there")
        if not args.out:
            raise ValueError("--rescore needs --out (a new folder: the original results are kept as they are)")
        out = Path(args.out)
        if out.resolve() == src.resolve():
            raise ValueError("--rescore: --out must differ from the folder being scored again")
        try:
            res = rescore(json.loads((src / "results.json").read_text()))
        except (json.JSONDecodeError, KeyError, TypeError, AttributeError) as exc:
            raise ValueError(f"{src / 'results.json'} is not a results.json written by evaluate.py "
                             f"({type(exc).__name__}: {exc})") from None
        label = args.label or res["meta"].get("label", src.name)
        traces = load_traces(src / "traces.npz") if (src / "traces.npz").is_file() else {}
        with staged_out_dir(out, args.overwrite) as stage:
            run = EvalRun(res["meta"], res["cells"], traces)
            _print_summary(label, run)
            paths = moved_paths(write_outputs(run, stage, label=label, figures=not args.no_figures and bool(traces)),
                                stage, out)
        print(f"Results scored again ({res['meta'].get('rescored_from', SCORING)} -> {SCORING}) written to "
              f"{out.resolve()}")
    for k, v in paths.items():
        print(f"  {k}: {v}")
    return paths

