"""The evaluation suite: cells -> trials -> batched rollouts -> scored trial and cell records.

The suites (the paper's Sec. III-B experiments, in simulation) are registered objects, one file each under
:mod:`legged_jump.eval.suites`: ``landing`` (planks under chosen feet, scenarios x heights, Fig. 4), ``slippery``
(a soaped landing board, Fig. 9), ``band`` (the elastic band, Fig. 10), ``flat`` (landing accuracy). This module
asks them for their cells and their scoring and never branches on a suite's name, so a new suite needs no edit here.

The parts around it: :mod:`~legged_jump.eval.records` (what a trial's and a cell's result holds),
:mod:`~legged_jump.eval.report` (results.json, Markdown, comparison), :mod:`~legged_jump.eval.traces` (traces.npz),
:mod:`~legged_jump.eval.plots` (figures) and :mod:`~legged_jump.eval.cli` (the ``evaluate.py`` command line).
docs/evaluation.md is the protocol.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from legged_jump.eval.policies import ExportedPolicy, Policy, load_policy
from legged_jump.eval.records import SCORING, cell_record, trial_phases, trial_record
from legged_jump.eval.runner import (
    BandCfg,
    actuator_torque_limit,
    episode_steps,
    eval_env_cfg,
    make_eval_env,
    rollout_batch,
)
from legged_jump.eval.scenarios import (
    PAPER_HEIGHTS,
    PAPER_SCENARIOS,
    Cell,
    PlankCfg,
    RandomisationCfg,
    Trial,
    sample_trials,
)
from legged_jump.eval.scene import trial_boxes
from legged_jump.eval.scoring import Thresholds, TrialTrace
from legged_jump.eval.suites import CellRequest, find_suite, get_suite, parse_suites, plank_score
from legged_jump.eval.traces import compact_trace
from legged_jump.sim import default_device, env_device

__all__ = [
    "EvalCfg",
    "EvalRun",
    "PolicySource",
    "build_cells",
    "evaluate",
    "parse_suites",
    "plan_batches",
    "sample_all_trials",
]



@dataclass
class EvalCfg:
    """How to evaluate: trials per cell, seed, batching, the protocol's thresholds and perturbations."""

    num_trials: int = 20
    seed: int = 0
    max_envs: int = 256  # worlds per batch; a cell is never split across batches
    nthread: int | None = None
    # where the trials are simulated: None is where a run of its sim.backend runs (legged_jump.sim.default_device:
    # the CPU for the rollout backend, the first GPU, else warp's CPU device, for MuJoCo Warp)
    device: str | None = None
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
    # std of Gaussian noise on every action (action units): 0 scores the deterministic policy, as deployed; PPO's
    # exploration std (``Mean action std`` in the training log) shows the jump the policy makes while it trains
    action_noise: float = 0.0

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
        if not (math.isfinite(self.action_noise) and self.action_noise >= 0):
            raise ValueError(f"action noise (--action_noise) must be a non-negative std, got {self.action_noise}")
        if self.seed < 0:  # numpy's generators refuse it, but only once the trials are drawn
            raise ValueError(f"seed (--seed) must be non-negative, got {self.seed}")
        # BandCfg and PlankCfg let NaN / inf through (NaN fails their own >= 0 test with a message naming no flag),
        # and a NaN band or platform makes every trial diverge: a failed policy instead of a refused input
        b = self.band
        if not all(math.isfinite(v) for v in (b.stiffness, b.rest_length, *b.anchor)):
            raise ValueError(f"band stiffness, rest length and anchor (--band_stiffness, --band_rest_length, "
                             f"--band_anchor) must be finite, got {b.stiffness}, {b.rest_length}, {b.anchor}")
        h = self.planks.start_platform_height
        if not (math.isfinite(h) and h >= 0):
            raise ValueError(f"start platform height (--start_platform) must be a finite number >= 0 m, got {h}")


def build_cells(suites: str | Sequence[str], scenarios: str | Sequence[str] = PAPER_SCENARIOS,
                heights: str | Sequence[float] = PAPER_HEIGHTS, cfg: EvalCfg | None = None) -> list[Cell]:
    """The cells of the named suites (:func:`legged_jump.eval.suites.parse_suites`: registered names,
    comma-separated, or ``all``), suite by suite in the order named, each suite's in its own order (the order
    trials are drawn in)."""
    request = CellRequest(scenarios, heights, cfg or EvalCfg())
    cells: list[Cell] = []
    for name in parse_suites(suites):
        made = get_suite(name).cells(request)
        wrong = sorted({c.suite for c in made} - {name})
        if wrong:  # the scorer and the report find a cell's suite by the name it carries
            raise ValueError(f"suite '{name}' built cells of suite {wrong}: build them with Suite.cell")
        cells.extend(made)
    return cells


@dataclass
class PolicySource:
    """A policy to resolve once the first env exists: ``zero``, ``init``, ``checkpoint`` or an exported file
    (``exported``: that file already loaded, :func:`~legged_jump.eval.policies.open_exported_policy`, so that it is
    opened once; None: loaded from ``spec`` here)."""

    spec: str
    train_cfg: Any = None
    checkpoint: Path | None = None
    exported: ExportedPolicy | None = None

    def resolve(self, env) -> tuple[Policy, dict]:
        return load_policy(self.spec, env, self.train_cfg, self.checkpoint, exported=self.exported)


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
    backend = env_cfg.sim.backend
    device = env_device(backend, cfg.device or default_device(backend), None)  # refused before any scene is built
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
                            num_boxes=num_boxes, device=device)
        if isinstance(policy, PolicySource):
            policy, info["policy"] = policy.resolve(env)
        info["torque_limit"] = actuator_torque_limit(env.sim.model)
        _run_batch(env, policy, cells, trials, idx, num_steps, reference, cfg, per_trial, traces,
                   info["torque_limit"])
        env.sim.close()
        log(f"[evaluate] batch {b + 1}/{len(batches)}: {len(idx)} trials, {time.time() - t_start:.1f} s")
    cell_dicts = [cell_record(c, [r for r, t in zip(per_trial, trials, strict=True) if t.cell_index == i])
                  for i, c in enumerate(cells)]
    run_meta = _run_meta(env_cfg, reference, cfg, step_dt, num_steps, info)
    run_meta.update(backend=backend, device=device)
    run_meta["scoring"] = SCORING
    run_meta["wall_time_s"] = round(time.time() - t_start, 2)
    run_meta.update(meta or {})
    return EvalRun(run_meta, cell_dicts, traces)


def _run_batch(env, policy: Policy, cells: Sequence[Cell], trials: Sequence[Trial], idx: list[int], num_steps: int,
               reference, cfg: EvalCfg, per_trial: list, traces: dict, torque_limit: float) -> None:
    """Roll one batch out and score its trials into ``per_trial`` (by trial index) and ``traces`` (kept ones)."""
    batch = [trials[i] for i in idx]
    band_mask = np.array([cells[t.cell_index].band for t in batch])
    stiffness = np.array([cfg.band.stiffness if (k := cells[t.cell_index].band_stiffness) is None else k
                          for t in batch], dtype=float)
    trace = rollout_batch(env, policy, batch, num_steps, band=cfg.band if band_mask.any() else None,
                          band_mask=band_mask, band_stiffness=stiffness, action_noise=cfg.action_noise,
                          noise_seed=cfg.seed * 100003 + idx[0])
    for j, (i, trial) in enumerate(zip(idx, batch, strict=True)):
        cell = cells[trial.cell_index]
        tr = trace.trial(j)
        suite = find_suite(cell.suite)  # a cell of no registered suite (a test's scripted drop) is plank-scored
        res = (suite.score if suite is not None else plank_score)(tr, cell, trial, cfg.thresholds, torque_limit)
        phases = trial_phases(tr, res, reference, cfg.thresholds)
        per_trial[i] = trial_record(trial, tr, res, phases, reference, cfg.energy_mode)
        if trial.trial_index < cfg.keep_traces:
            traces[f"{cell.key}#{trial.trial_index}"] = (compact_trace(tr), phases)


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
        "action_noise": cfg.action_noise,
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

