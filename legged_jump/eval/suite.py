"""The evaluation suite: cells -> trials -> batched rollouts -> scores, energy, accuracy -> JSON, Markdown, figures.

Suites (the paper's Sec. III-B experiments, in simulation):

* ``landing``: planks under chosen feet, scenarios x heights (Fig. 4);
* ``slippery``: friction 0.2-0.3 with a 10 cm plank under the front-left foot (Fig. 9);
* ``band``: the elastic band pulling the hind-left foot toward an anchor on the robot's right (Fig. 10);
* ``flat``: flat ground, for landing accuracy against the plan (narrow / wide jumps: run it on those tasks).

``python evaluate.py`` is a thin wrapper of :func:`main`; docs/evaluation.md is the protocol.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from legged_jump.eval.energy import energy_between
from legged_jump.eval.runner import (
    BandCfg,
    Policy,
    actuator_torque_limit,
    episode_steps,
    eval_env_cfg,
    load_policy,
    make_eval_env,
    open_exported_policy,
    rollout_batch,
    trial_boxes,
)
from legged_jump.eval.scenarios import (
    FEET,
    PAPER_HEIGHTS,
    PAPER_SCENARIOS,
    Cell,
    PlankCfg,
    RandomisationCfg,
    Trial,
    parse_heights,
    parse_scenario,
    parse_scenarios,
    planned_touchdown_feet,
    sample_trials,
)
from legged_jump.eval.scoring import (
    OUTCOMES,
    Thresholds,
    TrialResult,
    TrialTrace,
    cell_score,
    classify,
    score_trial,
)

__all__ = [
    "SUITES",
    "EvalCfg",
    "EvalRun",
    "OutputDirError",
    "PolicySource",
    "build_cells",
    "build_parser",
    "compare_results",
    "evaluate",
    "main",
    "parse_suites",
    "rescore",
    "staged_out_dir",
    "write_outputs",
]

SUITES = ("landing", "slippery", "band", "flat")


@dataclass
class EvalCfg:
    """How to evaluate: trials per cell, seed, batching, the protocol's thresholds and perturbations."""

    num_trials: int = 20
    seed: int = 0
    max_envs: int = 256  # worlds per batch; a cell is never split across batches
    nthread: int | None = None
    sim_dt: float | None = None  # None: the task's; 0.001 for the sim-to-sim check (PD at 1 kHz)
    thresholds: Thresholds = field(default_factory=Thresholds)
    planks: PlankCfg = field(default_factory=PlankCfg)
    rand: RandomisationCfg = field(default_factory=RandomisationCfg)
    band: BandCfg = field(default_factory=BandCfg)
    slippery_friction: tuple[float, float] = (0.2, 0.3)
    slippery_scenario: str = "front_left"
    slippery_height: float = 0.10
    energy_mode: str = "abs"
    keep_traces: int = 1  # trials per cell whose full trace is kept (figures, traces.npz)

    def __post_init__(self) -> None:
        """Refuse settings that would fail deep inside a rollout (or divide by zero) with a message naming them."""
        if self.num_trials < 1:
            raise ValueError(f"trials per cell (--trials) must be at least 1, got {self.num_trials}")
        if self.max_envs < 1:
            raise ValueError(f"worlds per batch (--max_envs) must be at least 1, got {self.max_envs}")
        if self.nthread is not None and self.nthread < 1:
            raise ValueError(f"rollout threads (--nthread) must be at least 1 (or unset: all cores), got {self.nthread}")
        if self.sim_dt is not None and not (math.isfinite(self.sim_dt) and self.sim_dt > 0):
            raise ValueError(f"sim_dt must be a positive number of seconds (e.g. 0.001), got {self.sim_dt}")
        if self.keep_traces < 0:
            raise ValueError(f"keep_traces must be non-negative, got {self.keep_traces}")


def parse_suites(spec: str | Sequence[str]) -> list[str]:
    """``landing``, ``slippery``, ``band``, ``flat``, comma-separated, or ``all``."""
    items = [s.strip() for s in (spec.split(",") if isinstance(spec, str) else spec) if s.strip()]
    out: list[str] = []
    for s in items:
        for name in (SUITES if s == "all" else (s,)):
            if name not in SUITES:
                raise ValueError(f"unknown suite '{name}': use one of {', '.join(SUITES)} or 'all'")
            if name not in out:
                out.append(name)
    if not out:
        raise ValueError(f"no suite given; use one of {', '.join(SUITES)} or 'all'")
    return out


def build_cells(suites: Sequence[str], scenarios: str | Sequence[str] = PAPER_SCENARIOS,
                heights: str | Sequence[float] = PAPER_HEIGHTS, cfg: EvalCfg | None = None) -> list[Cell]:
    """The cells of the named suites, in a fixed order (the order trials are drawn in)."""
    cfg = cfg or EvalCfg()
    cells: list[Cell] = []
    for suite in parse_suites(suites):
        if suite == "landing":
            for sc in parse_scenarios(scenarios):
                if not sc.groups:
                    cells.append(Cell("landing", sc))
                    continue
                start = cfg.planks.start_platform_height if sc.uses_hind_feet else 0.0
                cells.extend(Cell("landing", sc, h, start_height=start) for h in parse_heights(heights))
        elif suite == "slippery":
            sc = parse_scenario(cfg.slippery_scenario)
            start = cfg.planks.start_platform_height if sc.uses_hind_feet else 0.0
            cells.append(Cell("slippery", sc, parse_heights([cfg.slippery_height])[0],
                              friction_range=tuple(cfg.slippery_friction), start_height=start))
        elif suite == "band":
            cells.append(Cell("band", parse_scenario("flat"), band=True))
        else:
            cells.append(Cell("flat", parse_scenario("flat")))
    return cells


@dataclass
class PolicySource:
    """A policy to resolve once the first env exists: ``zero``, ``init``, ``checkpoint`` or an exported file."""

    spec: str
    train_cfg: Any = None
    checkpoint: Path | None = None

    def resolve(self, env) -> tuple[Policy, dict]:
        return load_policy(self.spec, env, self.train_cfg, self.checkpoint)


@dataclass
class EvalRun:
    """The outcome of :func:`evaluate`: per-cell results (JSON-ready), kept traces and the metadata."""

    meta: dict
    cells: list[dict]
    traces: dict[str, tuple[TrialTrace, dict]]  # "<cell key>#<trial>" -> (trace, phases)

    def to_dict(self) -> dict:
        return {"meta": self.meta, "cells": self.cells}


# ------------------------------------------------------------------------------------------- evaluation
def sample_all_trials(cells: Sequence[Cell], reference, cfg: EvalCfg) -> list[Trial]:
    """Every cell's trials from one generator seeded by ``cfg.seed``, cell by cell: a fixed seed, the same trials."""
    rng = np.random.default_rng(cfg.seed)
    out: list[Trial] = []
    for i, cell in enumerate(cells):
        out.extend(sample_trials(cell, i, cfg.num_trials, reference, rng, cfg.rand, cfg.planks))
    return out


def plan_batches(trials: Sequence[Trial], max_envs: int) -> list[list[int]]:
    """Trial indices per batch: whole cells, packed up to ``max_envs`` worlds (a larger cell gets its own batch)."""
    by_cell: dict[int, list[int]] = {}
    for i, t in enumerate(trials):
        by_cell.setdefault(t.cell_index, []).append(i)
    batches: list[list[int]] = []
    current: list[int] = []
    for idx in by_cell.values():
        if current and len(current) + len(idx) > max_envs:
            batches.append(current)
            current = []
        current = current + idx
    if current:
        batches.append(current)
    return batches


def evaluate(policy: Policy | PolicySource, env_class: type, env_cfg: Any, reference, cells: Sequence[Cell],
             cfg: EvalCfg | None = None, trials: Sequence[Trial] | None = None, meta: dict | None = None,
             log: Callable[[str], None] = print) -> EvalRun:
    """Run every trial of ``cells`` with ``policy`` and score it.

    Args:
        policy: a callable (observation TensorDict -> actions) or a :class:`PolicySource` resolved on the first
            batch's env (so a policy that does not fit the task fails before any rollout).
        trials: custom trials (tests script outcomes this way); by default drawn with :func:`sample_all_trials`.
    """
    cfg = cfg or EvalCfg()
    trials = list(trials) if trials is not None else sample_all_trials(cells, reference, cfg)
    step_dt = env_cfg.sim.dt * env_cfg.sim.decimation
    num_steps = episode_steps(reference, step_dt, max(t.trigger_time for t in trials), cfg.thresholds)
    num_boxes = max(len(trial_boxes(t)) for t in trials)  # one scene size for every batch
    per_trial: list[dict | None] = [None] * len(trials)
    traces: dict[str, tuple[TrialTrace, dict]] = {}
    info = {"policy": {"kind": "callable"}, "torque_limit": math.nan}
    batches = plan_batches(trials, cfg.max_envs)
    t_start = time.time()
    for b, idx in enumerate(batches):
        ecfg = eval_env_cfg(env_cfg, len(idx), num_steps, cfg.sim_dt)
        env = make_eval_env(env_class, ecfg, reference, [trials[i] for i in idx], nthread=cfg.nthread,
                            num_boxes=num_boxes)
        if isinstance(policy, PolicySource):
            policy, info["policy"] = policy.resolve(env)
        info["torque_limit"] = actuator_torque_limit(env.sim.model)
        _run_batch(env, policy, cells, trials, idx, num_steps, reference, cfg, per_trial, traces,
                   info["torque_limit"])
        env.sim.close()
        log(f"[evaluate] batch {b + 1}/{len(batches)}: {len(idx)} trials, {time.time() - t_start:.1f} s")
    cell_dicts = [_cell_record(c, [r for r, t in zip(per_trial, trials, strict=True) if t.cell_index == i])
                  for i, c in enumerate(cells)]
    run_meta = _run_meta(env_cfg, reference, cfg, step_dt, num_steps, info)
    run_meta["scoring"] = SCORING
    run_meta["wall_time_s"] = round(time.time() - t_start, 2)
    run_meta.update(meta or {})
    return EvalRun(run_meta, cell_dicts, traces)


def _run_batch(env, policy: Policy, cells: Sequence[Cell], trials: Sequence[Trial], idx: list[int], num_steps: int,
               reference, cfg: EvalCfg, per_trial: list, traces: dict, torque_limit: float) -> None:
    """Roll one batch out and score its trials into ``per_trial`` (by trial index) and ``traces`` (kept ones)."""
    batch = [trials[i] for i in idx]
    band_mask = np.array([cells[t.cell_index].band for t in batch])
    trace = rollout_batch(env, policy, batch, num_steps, band=cfg.band if band_mask.any() else None,
                          band_mask=band_mask)
    for j, (i, trial) in enumerate(zip(idx, batch, strict=True)):
        cell = cells[trial.cell_index]
        tr = trace.trial(j)
        res = score_trial(tr, cell.scenario.groups, trial.planks, cfg.thresholds, torque_limit)
        phases = trial_phases(tr, res, reference, cfg.thresholds)
        per_trial[i] = _trial_record(trial, tr, res, phases, reference, cfg)
        if trial.trial_index < cfg.keep_traces:
            traces[f"{cell.key}#{trial.trial_index}"] = (_compact(tr), phases)


def _run_meta(env_cfg: Any, reference, cfg: EvalCfg, step_dt: float, num_steps: int, info: dict) -> dict:
    """Everything needed to interpret (and reproduce) a result: settings, thresholds, the plan's timing."""
    sim_dt = float(cfg.sim_dt or env_cfg.sim.dt)
    return {
        "created": datetime.now().isoformat(timespec="seconds"),
        "policy": info["policy"],
        "num_trials": cfg.num_trials,
        "seed": cfg.seed,
        "sim_dt": sim_dt,
        "decimation": int(round(step_dt / sim_dt)),
        "policy_dt": step_dt,
        "episode_steps": num_steps,
        "kp": float(env_cfg.control.kp),
        "kd": float(env_cfg.control.kd),
        "torque_limit": info["torque_limit"],
        "thresholds": cfg.thresholds.to_dict(),
        "planks": asdict(cfg.planks),
        "randomisation": asdict(cfg.rand),
        "band": asdict(cfg.band),
        "energy_mode": cfg.energy_mode,
        "reference": {"t_takeoff": float(reference.t_takeoff), "t_touchdown": float(reference.t_touchdown),
                      "target": dict(getattr(reference, "target", {}) or {})},
    }


def trial_phases(tr: TrialTrace, res: TrialResult, reference, th: Thresholds) -> dict:
    """Stance / flight / landing-recovery times of a trial; the planned ones when the robot never flew."""
    measured = res.takeoff_time is not None and res.touchdown_time is not None
    takeoff = res.takeoff_time if measured else tr.trigger_time + float(reference.t_takeoff)
    touchdown = res.touchdown_time if measured else tr.trigger_time + float(reference.t_touchdown)
    # the first contact happened during the step that ends at touchdown_time: recovery starts one step earlier
    start = touchdown - tr.dt if measured else touchdown
    end = min(start + th.settle_time, float(tr.t[-1]))
    return {"trigger": tr.trigger_time, "takeoff": takeoff, "touchdown": start, "recovery_end": end,
            "measured": measured}


def _compact(tr: TrialTrace) -> TrialTrace:
    """A copy of a trace safe to keep after its batch is gone (slices of the batch arrays would pin them)."""
    kw = {k: (np.array(v) if isinstance(v, np.ndarray) else v) for k, v in tr.__dict__.items()}
    return TrialTrace(**kw)


def _trial_record(trial: Trial, tr: TrialTrace, res: TrialResult, ph: dict, reference, cfg: EvalCfg) -> dict:
    """The JSON record of one trial: the verdict, its perturbation, energy and landing accuracy."""
    ts = tr.substep_time()
    e_take = energy_between(tr.substep_torque, tr.substep_joint_vel, tr.physics_dt, ph["trigger"], ph["takeoff"],
                            ts, cfg.energy_mode)
    e_land = energy_between(tr.substep_torque, tr.substep_joint_vel, tr.physics_dt, ph["touchdown"],
                            ph["recovery_end"], ts, cfg.energy_mode)
    rec = res.to_dict()
    rec.update({
        "trial": trial.trial_index,
        "friction": trial.friction,
        "plank_friction": trial.plank_friction,
        "trigger_time": tr.trigger_time,
        "plank_offsets": np.asarray(trial.plank_offsets).round(5).tolist(),
        "energy_takeoff": dict(zip(FEET, e_take.round(4).tolist(), strict=True)),
        "energy_landing": dict(zip(FEET, e_land.round(4).tolist(), strict=True)),
        **landing_accuracy(tr, res, reference),
    })
    return _jsonable(rec)


def landing_accuracy(tr: TrialTrace, res: TrialResult, reference) -> dict:
    """Landing position error and per-foot placement errors against the plan (xy, metres).

    ``landing_error``: final trunk xy vs the plan's final trunk xy. ``foot_error_touchdown``: each foot's xy at its
    first contact after the measured touch-down vs its planned touch-down spot. ``foot_error_final``: the same at
    the end of the trial. NaN where undefined (no touch-down, or a foot that never touched down).
    """
    origin = np.asarray(tr.origin, dtype=float)
    planned_base = origin[:2] + np.asarray(reference.base_pos[-1][:2], dtype=float)
    planned_feet = origin[:2] + planned_touchdown_feet(reference)[:, :2]
    final_base = tr.base_pos[-1, :2]
    out = {
        "jump_distance": float(tr.base_pos[-1, 0] - origin[0]),
        "lateral": float(tr.base_pos[-1, 1] - origin[1]),
        "landing_error": float(np.linalg.norm(final_base - planned_base)),
    }
    td_err = np.full(4, np.nan)
    if res.touchdown_time is not None:
        k0 = int(np.searchsorted(tr.t, res.touchdown_time - 1e-9))
        for f in range(4):
            hits = np.flatnonzero(np.asarray(tr.foot_contact[k0:, f], bool))
            if hits.size:
                td_err[f] = np.linalg.norm(tr.foot_pos[k0 + hits[0], f, :2] - planned_feet[f])
    fin_err = np.linalg.norm(tr.foot_pos[-1, :, :2] - planned_feet, axis=-1)
    out["foot_error_touchdown"] = dict(zip(FEET, td_err.round(5).tolist(), strict=True))
    out["foot_error_final"] = dict(zip(FEET, fin_err.round(5).tolist(), strict=True))
    return out


def _cell_record(cell: Cell, trials: list[dict]) -> dict:
    """Per cell: the success rate and counts, and means of energy and accuracy over its trials."""
    results = [_as_result(t) for t in trials]
    rec = {
        "key": cell.key, "suite": cell.suite, "scenario": cell.scenario.name,
        "groups": [list(g) for g in cell.scenario.groups], "feet": list(cell.scenario.feet), "height": cell.height,
        "friction_range": list(cell.friction_range) if cell.friction_range else None, "band": cell.band,
        "start_height": cell.start_height, **cell_score(results),
        "mean": _means(trials),
        "trials": trials,
    }
    return _jsonable(rec)


def _as_result(t: dict) -> TrialResult:
    names = TrialResult.__dataclass_fields__
    return TrialResult(**{k: t[k] for k in names})


def _means(trials: list[dict]) -> dict:
    """Means over trials (NaN-aware) of the scalar and per-foot numbers."""
    def mean(values: list[float]) -> float | None:
        arr = np.array([np.nan if v is None else v for v in values], dtype=float)
        return None if np.all(np.isnan(arr)) else float(np.nanmean(arr))

    out: dict[str, Any] = {}
    for k in ("landing_error", "jump_distance", "lateral", "peak_torque", "max_abs_roll", "max_abs_pitch"):
        out[k] = mean([t[k] for t in trials])
    stab = [t["stabilised_time"] - t["touchdown_time"] for t in trials
            if t["stabilised_time"] is not None and t["touchdown_time"] is not None]
    out["time_to_stabilise"] = mean(stab) if stab else None
    for k in ("energy_takeoff", "energy_landing", "foot_error_touchdown", "foot_error_final"):
        out[k] = {f: mean([t[k][f] for t in trials]) for f in FEET}
    land = out["energy_landing"]
    total = sum(v for v in land.values() if v is not None)
    out["energy_landing_share"] = {f: (None if v is None or total <= 0 else v / total) for f, v in land.items()}
    return out


def _jsonable(x: Any) -> Any:
    """Plain JSON types: numpy scalars to Python, NaN to None."""
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if not np.isfinite(x) else float(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


# ---------------------------------------------------------------------------------------------- outputs
def write_outputs(run: EvalRun, out_dir: str | Path, label: str = "policy", figures: bool = True) -> dict[str, Path]:
    """Write results.json, results.md, traces.npz and figures/ into ``out_dir``; return the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    run.meta.setdefault("label", label)
    paths = {"json": out / "results.json", "markdown": out / "results.md", "traces": out / "traces.npz"}
    _atomic_write(paths["json"], json.dumps(run.to_dict(), indent=1))
    _atomic_write(paths["markdown"], markdown_report({label: run.to_dict()}))
    save_traces(run.traces, paths["traces"])
    if figures:
        paths.update(draw_figures({label: (run.to_dict(), run.traces)}, out / "figures"))
    return paths


def write_cell_clips(run: EvalRun, cells: Sequence[Cell], trials: Sequence[Trial], reference, out_dir: Path,
                     camera: str = "side", fps: int = 25) -> dict[str, Path]:
    """One MP4 per cell from its first trial's kept trace: the trial's planks, the plan's footholds and trunk path
    drawn in (:mod:`legged_jump.sim.render`). Rendering happens after scoring, from the traces: it cannot change a
    result, and nothing is rendered unless asked for."""
    from legged_jump.sim.model import build_model
    from legged_jump.sim.render import JumpOverlay, RenderCfg, colour_platform, render_trace, save_frames

    paths: dict[str, Path] = {}
    for trial in trials:
        key = f"{cells[trial.cell_index].key}#{trial.trial_index}"
        if trial.trial_index != 0 or key not in run.traces:
            continue
        tr, _ = run.traces[key]
        boxes = trial_boxes(trial)
        overlay = JumpOverlay.from_reference(reference, tr.origin, boxes=boxes, dt=float(tr.dt))
        every = max(1, int(round(1.0 / (fps * tr.dt))))
        model = colour_platform(build_model(boxes=boxes), len(trial.planks))
        frames = render_trace(model, tr, overlay, RenderCfg(camera=camera), every=every)
        name = _slug(key.split("#")[0].replace("/", "_").replace("@", "_"))
        paths[f"video_{name}"] = save_frames(frames, out_dir / f"{name}.mp4", fps=1.0 / (every * tr.dt))
    return paths


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    tmp.replace(path)


def save_traces(traces: dict[str, tuple[TrialTrace, dict]], path: Path) -> None:
    """Kept traces as one .npz (no pickles): arrays under ``<n>__<field>`` plus a JSON index."""
    arrays: dict[str, np.ndarray] = {}
    index = []
    for n, (key, (tr, ph)) in enumerate(traces.items()):
        scalars = {"dt": tr.dt, "physics_dt": tr.physics_dt, "trigger_time": tr.trigger_time}
        index.append({"key": key, "n": n, "phases": ph, **scalars})
        for name, value in tr.__dict__.items():
            if isinstance(value, np.ndarray):
                arrays[f"{n}__{name}"] = value
    arrays["index_json"] = np.array(json.dumps(_jsonable(index)))
    tmp = path.with_name(f".{path.name}.tmp.npz")
    np.savez_compressed(tmp, **arrays)
    tmp.replace(path)


def load_traces(path: str | Path) -> dict[str, tuple[TrialTrace, dict]]:
    """Read :func:`save_traces` output back."""
    with np.load(path, allow_pickle=False) as z:
        index = json.loads(str(z["index_json"]))
        out = {}
        for item in index:
            n = item["n"]
            fields = {k.split("__", 1)[1]: z[k] for k in z.files if k.startswith(f"{n}__")}
            out[item["key"]] = (TrialTrace(dt=item["dt"], physics_dt=item["physics_dt"],
                                           trigger_time=item["trigger_time"], **fields), item["phases"])
    return out


SCORING = "S/WS/M/F"  # meta["scoring"]: results without it were scored S/WS/F (a miss counted as WS)


def rescore(res: dict) -> dict:
    """Score a results dict again, in place, under this version's rules, from its stored per-trial records.

    Every trial record keeps its failure checks (``reasons``) and, per named foot, ``feet_touched_plank`` and
    ``feet_on_plank_final``, so the outcome can be derived again without simulating: results written before the
    *missed* outcome existed (where a stable landing off the plank was WS, 0.8) become comparable with new ones.
    The scores come from the results' own thresholds (``score_missed`` from today's default where they lack it).
    """
    th_fields = Thresholds.__dataclass_fields__
    th = Thresholds(**{k: v for k, v in res["meta"].get("thresholds", {}).items() if k in th_fields})
    scores = {"S": th.score_success, "WS": th.score_weak_success, "M": th.score_missed, "F": th.score_fail}
    for cell in res["cells"]:
        for t in cell["trials"]:
            t["outcome"], t["reason"] = classify(t["reasons"], t["feet_on_plank_final"], t["feet_touched_plank"])
            t["score"] = float(scores[t["outcome"]])
            touched = t["feet_touched_plank"]
            t["missed_plank"] = (not all(touched.values())) if touched else None
        cell.update(cell_score([_as_result(t) for t in cell["trials"]]))
    meta = res["meta"]
    if meta.get("scoring") != SCORING:
        meta["rescored_from"] = meta.get("scoring", "S/WS/F")
    meta["scoring"] = SCORING
    meta["thresholds"] = th.to_dict()
    return res


class OutputDirError(ValueError):
    """The output folder cannot be used: it exists (and ``--overwrite`` was not given), or it is not writable."""


_OUTPUT_NAMES = frozenset({"results.json", "results.md", "traces.npz", "figures", "comparison.md", "videos"})


def check_out_dir(out: Path, overwrite: bool) -> None:
    """Refuse an output folder before anything runs: a file, a folder with results (unless ``overwrite``), or a
    folder holding anything else (never replaced: it might be a run folder with checkpoints)."""
    if out.exists() and not out.is_dir():
        raise OutputDirError(f"--out {out} is a file, not a folder")
    if not out.is_dir():
        return
    entries = sorted(p.name for p in out.iterdir())
    if not entries:
        return
    foreign = [e for e in entries if e not in _OUTPUT_NAMES]
    if foreign:
        raise OutputDirError(f"--out {out} already exists and holds other files than results "
                             f"({', '.join(foreign[:4])}{', ...' if len(foreign) > 4 else ''}); give a new folder")
    if not overwrite:
        raise OutputDirError(f"--out {out} already holds results ({', '.join(entries)}); pass --overwrite to "
                             f"replace them, or give another --out")


@contextmanager
def staged_out_dir(out: str | Path, overwrite: bool = False) -> Iterator[Path]:
    """A fresh hidden folder next to ``out`` to write into; on success it replaces ``out`` in one rename.

    Checked and created *before* the evaluation runs, so an unwritable or taken ``out`` fails in a second, not after
    the whole suite; and a run that fails half-way (or is interrupted) leaves ``out`` as it was, never half-written.
    """
    out = Path(out)
    check_out_dir(out, overwrite)
    above = next(p for p in out.absolute().parents if p.exists())
    if not above.is_dir():
        raise OutputDirError(f"--out {out}: {above} is a file, so no folder can be made under it")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    except OSError as exc:
        raise OutputDirError(f"--out {out}: cannot create it ({exc.strerror or exc})") from None
    try:
        yield stage
        old = None
        if out.exists():
            old = out.with_name(f".{out.name}.old-{os.getpid()}")
            out.rename(old)
        stage.rename(out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    finally:
        if stage.exists():
            shutil.rmtree(stage, ignore_errors=True)


def _moved(paths: dict[str, Path], stage: Path, out: Path) -> dict[str, Path]:
    return {k: out / Path(p).relative_to(stage) for k, p in paths.items()}


def _fmt_rate(c: dict) -> str:
    """``score / miss rate (S/WS/M/F)``; the miss rate is ``–`` for a cell without planks."""
    n = c["counts"]
    rate = "–" if c["success_rate"] is None else f"{c['success_rate']:.2f}"
    miss = c.get("miss_rate")
    miss_s = "–" if miss is None else f"{miss:.2f}"
    return f"{rate} / {miss_s} ({'/'.join(str(n.get(k, 0)) for k in OUTCOMES)})"


ENTRY_LEGEND = ("- entries: score / miss rate (S/WS/M/F counts). Score = mean over trials of S = 1, WS = 0.8 "
                "(the named feet touched the plank, hopped off, the robot stabilised), M = 0 (stabilised, but a named "
                "foot never touched its plank: the jump missed its obstacle), F = 0. Miss rate = share of trials in "
                "which a named foot never touched its plank, failed ones included (– without planks)")


def markdown_report(results: dict[str, dict]) -> str:
    """Markdown tables: landing success (scenario x height), other suites, reasons, accuracy and energy."""
    lines: list[str] = []
    for label, res in results.items():
        m = res["meta"]
        lines += [f"# Landing evaluation: {label}", "",
                  f"- policy: `{json.dumps(m.get('policy', {}))}`; task: `{m.get('task', '?')}`",
                  f"- trials per cell: {m['num_trials']}, seed {m['seed']}; sim dt {m['sim_dt']} s, decimation "
                  f"{m['decimation']} (policy {1 / m['policy_dt']:.0f} Hz); Kp {m['kp']}, Kd {m['kd']}",
                  ENTRY_LEGEND, ""]
        lines += _landing_table(res["cells"])
        other = [c for c in res["cells"] if c["suite"] != "landing"]
        if other:
            lines += ["", "| suite | cell | score / miss (S/WS/M/F) | reasons | max roll | max pitch |",
                      "|---|---|---|---|---|---|"]
            for c in other:
                lines.append(f"| {c['suite']} | {c['key']} | {_fmt_rate(c)} | {_reasons(c)} | "
                             f"{_num(c['mean']['max_abs_roll'])} | {_num(c['mean']['max_abs_pitch'])} |")
        lines += ["", "## Reasons per cell", "", "| cell | reasons |", "|---|---|"]
        lines += [f"| {c['key']} | {_reasons(c)} |" for c in res["cells"]]
        lines += ["", "## Landing accuracy (xy error vs the plan, m)", "",
                  "| cell | jump distance | landing error | foot error at touch-down FR/FL/RR/RL | final foot error |",
                  "|---|---|---|---|---|"]
        for c in res["cells"]:
            mm = c["mean"]
            lines.append(f"| {c['key']} | {_num(mm['jump_distance'])} | {_num(mm['landing_error'])} | "
                         f"{_feet(mm['foot_error_touchdown'])} | {_feet(mm['foot_error_final'])} |")
        lines += ["", "## Energy per leg (J, mean over trials)", "",
                  "| cell | take-off FR/FL/RR/RL | landing recovery FR/FL/RR/RL | landing share FR/FL/RR/RL |",
                  "|---|---|---|---|"]
        for c in res["cells"]:
            mm = c["mean"]
            share = " / ".join("–" if mm["energy_landing_share"][f] is None else f"{100 * mm['energy_landing_share'][f]:.1f}%"
                               for f in FEET)
            lines.append(f"| {c['key']} | {_feet(mm['energy_takeoff'], 2)} | {_feet(mm['energy_landing'], 2)} | "
                         f"{share} |")
        lines.append("")
    return "\n".join(lines)


def _landing_table(cells: list[dict]) -> list[str]:
    land = [c for c in cells if c["suite"] == "landing"]
    if not land:
        return []
    heights = sorted({c["height"] for c in land if c["groups"]})
    scen = list(dict.fromkeys(c["scenario"] for c in land))
    lines = ["| scenario | " + " | ".join(f"{h * 100:.0f} cm" for h in heights) + " | mean score / miss |",
             "|---" * (len(heights) + 2) + "|"]
    for s in scen:
        row = {c["height"]: c for c in land if c["scenario"] == s}
        cols = [_fmt_rate(row[h]) if h in row else "" for h in heights]
        lines.append(f"| {s} | " + "".join(f"{c} | " for c in cols) + f"{_mean_pair(list(row.values()))} |")
    if len(scen) > 1:  # the paper's Fig. 4 in one line: per height, the mean over the scenarios
        cols = [_mean_pair([c for c in land if c["height"] == h and c["groups"]]) for h in heights]
        lines.append("| mean | " + "".join(f"{c} | " for c in cols) + f"{_mean_pair([c for c in land if c['groups']])} |")
    return lines


def _mean_pair(cells: list[dict]) -> str:
    """Mean score / mean miss rate of some cells (``–`` where none has a value)."""
    def mean(key: str) -> str:
        v = [c.get(key) for c in cells if c.get(key) is not None]
        return f"{np.mean(v):.2f}" if v else "–"

    return f"{mean('success_rate')} / {mean('miss_rate')}"


def _reasons(c: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in c["reasons"].items())


def _num(x: float | None, d: int = 3) -> str:
    return "–" if x is None else f"{x:.{d}f}"


def _feet(d: dict, digits: int = 3) -> str:
    return " / ".join(_num(d[f], digits) for f in FEET)


def _phases(ph: dict):
    from legged_jump.eval.plots import Phases

    return Phases(ph["trigger"], ph["takeoff"], ph["touchdown"], ph["recovery_end"], bool(ph["measured"]))


def draw_figures(runs: dict[str, tuple[dict, dict]], fig_dir: str | Path, joint_tracking: bool = True
                 ) -> dict[str, Path]:
    """The paper's figures for one or several policies: ``{label: (results dict, traces)}``.

    Joint tracking (one figure per suite and policy) is skipped with ``joint_tracking=False``: a comparison only
    draws the figures that overlay policies (polar, energy, roll / pitch).
    """
    from legged_jump.eval import plots

    fig_dir = Path(fig_dir)
    paths: dict[str, Path] = {}
    first_res = next(iter(runs.values()))[0]
    land = [c for c in first_res["cells"] if c["suite"] == "landing" and c["groups"]]
    if land:
        scen = list(dict.fromkeys(c["scenario"] for c in land))
        heights = sorted({c["height"] for c in land})
        def per_cell(res: dict, key: str) -> dict:
            return {(c["scenario"], c["height"]): c[key] for c in res["cells"]
                    if c["suite"] == "landing" and c.get(key) is not None}

        rates = {label: per_cell(res, "success_rate") for label, (res, _) in runs.items()}
        misses = {label: per_cell(res, "miss_rate") for label, (res, _) in runs.items()}
        paths["polar"] = plots.plot_success_polar(rates, scen, heights, fig_dir / "success_polar.png",
                                                  miss_rates=misses)
    for label, (res, traces) in runs.items() if joint_tracking else ():
        tag = _slug(label) if len(runs) > 1 else ""
        seen: set[str] = set()
        for c in res["cells"]:
            key = f"{c['key']}#0"
            if c["suite"] in seen or key not in traces:
                continue
            seen.add(c["suite"])
            tr, ph = traces[key]
            leg = c["feet"][0] if c["feet"] else "RL"
            name = f"joint_tracking_{c['suite']}{'_' + tag if tag else ''}.png"
            paths[f"joint_tracking_{c['suite']}{tag}"] = plots.plot_joint_tracking(
                tr, _phases(ph), fig_dir / name, leg=leg, title=f"{label}: {c['key']}, {leg} leg")
    energy_key = _pick_cell(first_res, ("landing/right@0.10", "landing/"), require_trace=runs)
    if energy_key:
        sel = {label: (tr[energy_key][0], _phases(tr[energy_key][1])) for label, (_, tr) in runs.items()
               if energy_key in tr}
        paths["energy"] = plots.plot_energy(sel, fig_dir / "energy.png", legs=FEET,
                                            title=f"Cumulative joint energy: {energy_key.split('#')[0]}")
    for suite in ("slippery", "band", "flat"):
        key = _pick_cell(first_res, (f"{suite}/",), require_trace=runs)
        if key:
            sel = {label: (tr[key][0], _phases(tr[key][1])) for label, (_, tr) in runs.items() if key in tr}
            paths[f"roll_pitch_{suite}"] = plots.plot_roll_pitch(sel, fig_dir / f"roll_pitch_{suite}.png",
                                                                 title=f"Base roll and pitch: {key.split('#')[0]}")
    return paths


def _pick_cell(res: dict, prefixes: Sequence[str], require_trace: dict) -> str | None:
    """The first kept trace key whose cell key starts with one of ``prefixes`` (in preference order)."""
    keys = [f"{c['key']}#0" for c in res["cells"]]
    for p in prefixes:
        for k in keys:
            if k.startswith(p) and all(k in tr for _, tr in require_trace.values()):
                return k
    return None


def _slug(label: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in label)


def compare_results(dirs: Sequence[str | Path], out_dir: str | Path, labels: Sequence[str] | None = None,
                    figures: bool = True) -> dict:
    """Several result folders (policies, or one policy at two sim dts) in one table and one set of figures."""
    dirs = [Path(d) for d in dirs]
    labels = list(labels) if labels else []
    runs: dict[str, tuple[dict, dict]] = {}
    for k, d in enumerate(dirs):
        f = d / "results.json"
        if not f.is_file():
            raise FileNotFoundError(f"{f} does not exist (run evaluate.py --out {d} first)")
        try:
            res = rescore(json.loads(f.read_text()))
        except (json.JSONDecodeError, KeyError, TypeError, AttributeError) as exc:
            raise ValueError(f"{f} is not a results.json written by evaluate.py ({type(exc).__name__}: {exc})") from None
        label = labels[k] if k < len(labels) else res["meta"].get("label", d.name)
        if label in runs:
            label = f"{label} ({d.name})"
        traces = load_traces(d / "traces.npz") if (d / "traces.npz").is_file() else {}
        runs[label] = (res, traces)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    table = comparison_table({k: v[0] for k, v in runs.items()})
    _atomic_write(out / "comparison.md", table)
    paths = {"markdown": out / "comparison.md"}
    if figures:
        paths.update(draw_figures(runs, out / "figures", joint_tracking=False))
    return paths


def comparison_table(results: dict[str, dict]) -> str:
    """Success rate per cell and policy; with two inputs, their difference (e.g. sim-to-sim: dt 1 ms - 5 ms)."""
    labels = list(results)
    keys = list(dict.fromkeys(c["key"] for r in results.values() for c in r["cells"]))
    by = {lab: {c["key"]: c for c in r["cells"]} for lab, r in results.items()}
    head = "| cell | " + " | ".join(labels) + (" | Δ score (2nd − 1st) |" if len(labels) == 2 else " |")
    lines = ["# Comparison", "", ", ".join(f"{lab}: sim dt {r['meta']['sim_dt']} s" for lab, r in results.items()),
             "", ENTRY_LEGEND, "", head, "|---" * (len(labels) + 1 + (len(labels) == 2)) + "|"]
    for k in keys:
        cols = [_fmt_rate(by[lab][k]) if k in by[lab] else "" for lab in labels]
        row = f"| {k} | " + " | ".join(cols)
        if len(labels) == 2:
            a, b = (by[lab].get(k, {}).get("success_rate") for lab in labels)
            row += " | " + ("" if a is None or b is None else f"{b - a:+.2f}")
        lines.append(row + " |")
    heights = sorted({c["height"] for r in results.values() for c in r["cells"]
                      if c["suite"] == "landing" and c["groups"]})
    for h in heights:  # the paper's Fig. 4 per height: mean over the landing scenarios
        cols = [_mean_pair([c for c in results[lab]["cells"] if c["suite"] == "landing" and c["groups"]
                            and c["height"] == h]) for lab in labels]
        lines.append(f"| landing mean @ {h * 100:.0f} cm | " + " | ".join(cols) + (" | |" if len(labels) == 2 else " |"))
    lines += ["", "Means per cell: jump distance / landing error (m), max |roll| (rad), landing-recovery energy of all "
              "legs (J)", "", "| cell | " + " | ".join(labels) + " |", "|---" * (len(labels) + 1) + "|"]
    for k in keys:
        lines.append(f"| {k} | " + " | ".join(_metrics(by[lab].get(k)) for lab in labels) + " |")
    return "\n".join(lines) + "\n"


def _metrics(cell: dict | None) -> str:
    if cell is None:
        return ""
    m = cell["mean"]
    energy = [v for v in m["energy_landing"].values() if v is not None]
    total = f"{sum(energy):.1f}" if energy else "–"
    return f"{_num(m['jump_distance'], 2)} / {_num(m['landing_error'], 2)}, {_num(m['max_abs_roll'], 2)}, {total}"


# ------------------------------------------------------------------------------------------------- CLI
def build_parser() -> argparse.ArgumentParser:
    """legged_gym-style flags (``--task``, ``--load_run``, ``--checkpoint``) plus the protocol's own."""
    p = argparse.ArgumentParser(description="Evaluate a jump policy: landing scenarios, scores, energy, plots")
    p.add_argument("--task", default="a1_jump_rough", help="registered task (its config and reference)")
    p.add_argument("--load_run", default=None, help="run folder name or path (default: the latest)")
    p.add_argument("--checkpoint", type=int, default=None, help="checkpoint iteration (default: the latest)")
    p.add_argument("--experiment_name", default=None, help="log folder under logs/ (default: the task's)")
    p.add_argument("--policy", default=None,
                   help="exported policy (.onnx / .pt), 'zero' (zero actions: home posture, or the plan in residual mode), 'init' (fresh actor) or "
                        "'reference' (open-loop replay of the plan's joint angles); "
                        "default: the run's checkpoint")
    p.add_argument("--reference", default=None, help="a JumpReference .npz instead of the run's / task's")
    p.add_argument("--suite", default="landing", help="landing, slippery, band, flat (comma-separated) or all")
    p.add_argument("--scenarios", default=",".join(PAPER_SCENARIOS),
                   help="landing scenarios: names or feet like FR+FL (one plank) / FR/RL (two planks)")
    p.add_argument("--heights", default=",".join(f"{h:.2f}" for h in PAPER_HEIGHTS), help="plank heights (m)")
    p.add_argument("--trials", type=int, default=20, help="trials per cell")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--sim_dt", type=float, default=None, help="physics dt (s); 0.001 = PD at 1 kHz, policy 50 Hz")
    p.add_argument("--max_envs", type=int, default=256, help="worlds per batch")
    p.add_argument("--nthread", type=int, default=None, help="rollout threads (default: all cores)")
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
    p.add_argument("--device", default="cpu",
                   help="torch device; the evaluation runs on the CPU (MuJoCo C backend), so only 'cpu'")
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
    if args.sim_dt is not None and not (math.isfinite(args.sim_dt) and args.sim_dt > 0):
        raise ValueError(f"--sim_dt must be a positive number of seconds (e.g. 0.001 for the PD at 1 kHz), "
                         f"got {args.sim_dt:g}")
    cfg = EvalCfg(num_trials=args.trials, seed=args.seed, max_envs=args.max_envs, nthread=args.nthread,
                  sim_dt=args.sim_dt)
    if args.start_platform is not None:
        cfg.planks = PlankCfg(start_platform_height=float(args.start_platform))
    band = asdict(cfg.band)
    if args.band_stiffness is not None:
        band["stiffness"] = args.band_stiffness
    if args.band_rest_length is not None:
        band["rest_length"] = args.band_rest_length
    if args.band_anchor is not None:
        xyz = [float(v) for v in args.band_anchor.split(",")]
        if len(xyz) != 3:
            raise ValueError(f"--band_anchor needs x,y,z, got {args.band_anchor!r}")
        band["anchor"] = tuple(xyz)
    cfg.band = BandCfg(**band)
    return cfg


def _resolve_policy(args: argparse.Namespace) -> tuple[PolicySource, Any, Any, dict]:
    """(policy source, env config, reference, metadata) from the flags: a run, an exported file, or a built-in.

    The env config and reference are the run's own when there is a run (a checkpoint, or an export inside a run
    folder), else the task's; ``--set`` overrides apply to the config before the task's reference is loaded.
    """
    from legged_jump.planning import JumpReference
    from legged_jump.rl.playback import load_run
    from legged_jump.utils.task_registry import task_registry

    entry = task_registry.get(args.task)
    env_cfg, train_cfg = task_registry.get_cfgs(args.task)
    meta: dict = {"task": args.task}
    reference = None
    if args.policy is None:
        run = load_run(args.task, args.load_run, args.checkpoint, args.experiment_name)
        env_cfg, reference, train_cfg = run.env_cfg, run.reference, run.train_cfg
        source = PolicySource("checkpoint", train_cfg, run.checkpoint)
        meta.update(run_dir=str(run.run_dir), checkpoint=str(run.checkpoint))
    else:
        if args.policy not in BUILTIN_POLICIES:
            env_cfg, train_cfg, reference = _exported_run_config(args.task, Path(args.policy), env_cfg, train_cfg, meta)
        source = PolicySource(args.policy, train_cfg)
    _apply_overrides(env_cfg, entry.task_cfg(), args.overrides, meta)
    if args.reference:
        reference = JumpReference.load(args.reference)
        meta["reference_file"] = str(args.reference)
    if reference is None:
        reference = entry.reference_loader(env_cfg)
    return source, env_cfg, reference, meta


BUILTIN_POLICIES = ("zero", "init", "reference")


def _exported_run_config(task: str, path: Path, env_cfg: Any, train_cfg: Any, meta: dict):
    """For an export inside a run folder (``<run>/exported/policy.onnx``): that run's configs and reference;
    for a file standing alone: the task's configs and no reference (the task's plan is used)."""
    from legged_jump.rl.playback import read_run_dir

    if not path.is_file():
        raise FileNotFoundError(f"--policy {path}: no such file (an exported .onnx / .pt, or one of "
                                f"{', '.join(BUILTIN_POLICIES)})")
    open_exported_policy(path)  # a file that does not load fails here, before any output folder or simulation
    run_dir = next((d for d in (path.parent, path.parent.parent) if (d / "env_cfg.yaml").is_file()), None)
    if run_dir is None:
        return env_cfg, train_cfg, None
    meta["run_dir"] = str(run_dir)
    return read_run_dir(task, run_dir)


def _apply_overrides(env_cfg: Any, schema: Any, overrides: Sequence[str], meta: dict) -> None:
    """``--set SECTION.FIELD=VALUE`` on the env config, validated against the task's config class."""
    if not overrides:
        return
    from legged_jump.utils.config import update_from_dict, validate_config
    from legged_jump.utils.helpers import parse_overrides

    update_from_dict(env_cfg, parse_overrides(list(overrides)))
    validate_config(env_cfg, schema, open_sections=("rewards.scales",))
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


def check_device(spec: str) -> None:
    """Only the CPU is supported; say why a CUDA device is refused (a CPU-only torch, or this script's backend)."""
    import torch

    try:
        dev = torch.device(spec)
    except (RuntimeError, ValueError):
        raise ValueError(f"--device {spec!r} is not a torch device; use --device cpu") from None
    if dev.type == "cpu":
        return
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"--device {spec}: this torch ({torch.__version__}) has no usable CUDA "
                         f"(torch.cuda.is_available() is False); use --device cpu")
    raise ValueError(f"--device {spec}: evaluate.py runs the policy and the MuJoCo C backend on the CPU; "
                     f"use --device cpu")


def _git_commit() -> str | None:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              check=True, cwd=Path(__file__).parent).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def main(argv: Sequence[str] | None = None) -> dict[str, Path]:
    """Run the CLI; returns the written paths (and prints where they are).

    Every user error (a bad flag value, an unknown scenario, a policy file that does not load or fit, a taken or
    unwritable ``--out``) raises ``ValueError`` / ``FileNotFoundError`` / ``KeyError`` *before* any simulation;
    ``evaluate.py`` turns them into one line through :func:`legged_jump.utils.helpers.run_cli`.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    if args.compare or args.rescore:
        return _main_offline(args)
    check_device(args.device)
    if args.video:
        from legged_jump.sim.render import egl_available

        if not egl_available():  # before the suite runs, not after it
            raise ValueError("--video: no off-screen OpenGL here; install libegl1 libegl-mesa0 libgl1-mesa-dri and "
                             "set MUJOCO_GL=egl, or drop --video")
    cfg = _eval_cfg_from_args(args)
    cells = build_cells(args.suite, args.scenarios, args.heights, cfg)  # bad names fail here, before any loading
    source, env_cfg, reference, meta = _resolve_policy(args)
    if cfg.sim_dt is not None:  # the policy period must be a whole number of physics steps
        eval_env_cfg(env_cfg, 1, 1, cfg.sim_dt)
    from legged_jump.utils.task_registry import task_registry

    env_class = task_registry.get(args.task).env_class
    meta.update(git_commit=_git_commit(), command="python evaluate.py " + " ".join(argv))
    out = Path(args.out) if args.out else _default_out(args, meta)
    label = args.label or (args.policy and Path(args.policy).stem) or Path(meta.get("run_dir", args.task)).name
    with staged_out_dir(out, args.overwrite) as stage:
        run = evaluate(source, env_class, env_cfg, reference, cells, cfg, meta=meta)
        written = write_outputs(run, stage, label=label, figures=not args.no_figures)
        if args.video:
            written.update(write_cell_clips(run, cells, sample_all_trials(cells, reference, cfg), reference,
                                            stage / "videos", camera=args.camera))
        paths = _moved(written, stage, out)
    print(markdown_report({label: run.to_dict()}).split("## Reasons")[0])
    print(f"Results written to {out.resolve()}")
    for k, v in paths.items():
        print(f"  {k}: {v}")
    return paths


def _main_offline(args: argparse.Namespace) -> dict[str, Path]:
    """``--compare`` (several result folders in one table and figures) and ``--rescore`` (one folder scored again)."""
    from legged_jump import logs_dir

    if args.compare and args.rescore:
        raise ValueError("--compare and --rescore do not go together: give one")
    if args.compare:
        out = Path(args.out) if args.out else logs_dir() / "eval" / "compare"
        labels = args.labels.split(",") if args.labels else None
        with staged_out_dir(out, args.overwrite) as stage:
            paths = _moved(compare_results([d for d in args.compare.split(",") if d], stage, labels,
                                           figures=not args.no_figures), stage, out)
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
            paths = _moved(write_outputs(run, stage, label=label, figures=not args.no_figures and bool(traces)),
                           stage, out)
        print(markdown_report({label: run.to_dict()}).split("## Reasons")[0])
        print(f"Results scored again ({res['meta'].get('rescored_from', SCORING)} -> {SCORING}) written to "
              f"{out.resolve()}")
    for k, v in paths.items():
        print(f"  {k}: {v}")
    return paths
