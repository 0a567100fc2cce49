"""Evaluation on the backend a run names: the shipped baseline's trials on MuJoCo Warp (warp's CPU device) score as
on the rollout backend, and ``evaluate.py --set sim.backend=warp`` runs a trial there.

What agreement to expect, measured on the first 20 trials of the flat cell and 4 of front@0.13, hind_right@0.13,
band and slippery (seed 0; float32 warp against float64 MuJoCo C; 2026-12 on this repository's CPU): every trial
has the same outcome, reason, take-off and touch-down step on both; at touch-down the feet agree to 1-7e-6 m,
except flat trial 0, whose front-right foot, barely loaded during the push, loses and regains contact at other
steps on the two (from 0.22 s after the trigger): from there its paths differ by up to 1.7 mm and its feet touch
down 1.4 mm apart.
The tolerance below, 5 mm, is 3.5 times that worst case and a fifth of the 2.6 cm mean touch-down foot error the
flat suite reports, so a trial that really landed elsewhere (a misplaced plank moved the feet by 13-21 cm when
warp still had model 0's scene) fails it. Trial 0 is in the set on purpose. The first warp step compiles its
kernels (about 30-50 s, cached in ~/.cache/warp afterwards); then the three runs below take about 20 s together.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import envs  # noqa: F401  (registers the tasks)
from legged_jump import ROOT_DIR
from legged_jump.eval.cli import main
from legged_jump.eval.scoring import TrialTrace
from legged_jump.eval.suite import EvalCfg, EvalRun, PolicySource, build_cells, evaluate
from legged_jump.rl.playback import load_run
from legged_jump.sim import warp_available
from legged_jump.utils.task_registry import task_registry

_REASON = warp_available()
pytestmark = [pytest.mark.skipif(_REASON is not None, reason=f"warp's CPU device is missing: {_REASON}"),
              pytest.mark.slow]

SHIPPED = ROOT_DIR / "resources" / "policies" / "a1_jump_flat"
TOUCHDOWN_TOL = 5e-3  # m, touch-down foot positions (the measurements above)
TRIALS = 3


def _evaluate(backend: str) -> EvalRun:
    """The flat cell and front@0.13 (a plank under both front feet), ``TRIALS`` each, in one batch on ``backend``
    on the CPU, every trace kept."""
    run = load_run("a1_jump_flat", str(SHIPPED))
    run.env_cfg.sim.backend = backend
    cells = build_cells(["flat", "landing"], "front", "0.13")
    cfg = EvalCfg(num_trials=TRIALS, keep_traces=TRIALS, nthread=1, device="cpu")
    return evaluate(PolicySource("checkpoint", run.train_cfg, run.checkpoint),
                    task_registry.get("a1_jump_flat").env_class, run.env_cfg, run.reference, cells, cfg,
                    log=lambda _: None)


def _touchdown_feet(trace: TrialTrace, record: dict) -> np.ndarray:
    """(4, 3) each foot's position at its first contact from the measured touch-down on (as the records' foot
    errors take it); NaN for a foot that never touches down."""
    out = np.full((4, 3), np.nan)
    k0 = int(np.searchsorted(trace.t, record["touchdown_time"] - 1e-9))
    for f in range(4):
        hits = np.flatnonzero(trace.foot_contact[k0:, f])
        if hits.size:
            out[f] = trace.foot_pos[k0 + hits[0], f]
    return out


def test_trials_score_alike_on_warp_cpu_and_the_rollout() -> None:
    cpu, wrp = _evaluate("mujoco"), _evaluate("warp")
    assert (cpu.meta["backend"], cpu.meta["device"]) == ("mujoco", "cpu")
    assert (wrp.meta["backend"], wrp.meta["device"]) == ("warp", "cpu")
    outcomes = []
    for cell_cpu, cell_warp in zip(cpu.cells, wrp.cells, strict=True):
        for a, b in zip(cell_cpu["trials"], cell_warp["trials"], strict=True):
            key = f"{cell_cpu['key']}#{a['trial']}"
            assert (b["outcome"], b["reason"]) == (a["outcome"], a["reason"]), key
            assert (b["takeoff_time"], b["touchdown_time"]) == (a["takeoff_time"], a["touchdown_time"]), key
            assert b["feet_touched_plank"] == a["feet_touched_plank"], key
            feet_cpu = _touchdown_feet(cpu.traces[key][0], a)
            feet_warp = _touchdown_feet(wrp.traces[key][0], b)
            assert np.array_equal(np.isnan(feet_cpu), np.isnan(feet_warp)), key
            gap = float(np.nanmax(np.abs(feet_warp - feet_cpu)))
            assert gap < TOUCHDOWN_TOL, (key, gap)
            outcomes.append(a["outcome"])
    # the comparison covers landings and falls, and the plank stood where each trial's scene put it on warp too
    assert {"S", "F"} <= set(outcomes), outcomes
    plank = wrp.cells[1]["trials"]
    assert all(t["feet_touched_plank"] == {"FR": True, "FL": True} for t in plank), [t["feet_touched_plank"]
                                                                                      for t in plank]


def test_evaluate_cli_runs_a_trial_on_warp_cpu(tmp_path) -> None:
    """``evaluate.py --set sim.backend=warp --device cpu``: the run's config switched to warp, one flat trial."""
    paths = main(["--task=a1_jump_flat", "--load_run", str(SHIPPED), "--suite", "flat", "--trials", "1",
                  "--set", "sim.backend=warp", "--device", "cpu", "--nthread", "1", "--no_figures",
                  "--out", str(tmp_path / "res")])
    res = json.loads(paths["json"].read_text())
    assert (res["meta"]["backend"], res["meta"]["device"]) == ("warp", "cpu")
    assert res["meta"]["overrides"] == ["sim.backend=warp"]
    assert res["cells"][0]["trials"][0]["outcome"] == "S"
