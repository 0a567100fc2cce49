"""Evaluation suites as registered objects: the built-in ones build the cells they always built, the registry refuses
what would silently go wrong, and a new suite (one class plus one registering line, here in the test) runs end to
end through ``evaluate.py``'s entry point on real MuJoCo, and is scored and reported by its own declarations.
"""

from __future__ import annotations

import json
from collections.abc import Iterator

import pytest

import envs  # noqa: F401  (registers the tasks, as evaluate.py does)
from envs.base.jump_env import JumpEnv
from legged_jump import RESOURCES_DIR
from legged_jump.eval import (
    Cell,
    CellRequest,
    EvalCfg,
    Suite,
    build_cells,
    evaluate,
    parse_scenario,
    register_suite,
    suite_names,
    unregister_suite,
    zero_policy,
)
from legged_jump.eval.cli import build_parser, main
from legged_jump.eval.scoring import Thresholds, TrialResult, TrialTrace
from legged_jump.eval.suites import parse_suites, plank_score, registered_suites
from legged_jump.utils.task_registry import task_registry

SHIPPED = RESOURCES_DIR / "policies" / "a1_jump_flat"


@pytest.fixture(autouse=True)
def restore_registry() -> Iterator[None]:
    """Whatever a test registers is gone afterwards, even when it fails: ``--suite all`` elsewhere must not grow."""
    before = set(registered_suites())
    yield
    for name in set(registered_suites()) - before:
        unregister_suite(name)


# ------------------------------------------------------------------------------------------ built-in
def test_builtin_suites_build_the_cells_the_name_chain_built():
    """The registry replaced an if / elif chain on suite names; the cells (and so the trials drawn from them, in
    this order) are the chain's, spelt out here field by field."""
    cfg = EvalCfg(num_trials=1)
    front, hind, flat = parse_scenario("front"), parse_scenario("hind"), parse_scenario("flat")
    expected = [
        Cell("landing", front, 0.05), Cell("landing", front, 0.10),
        Cell("landing", hind, 0.05, start_height=0.10), Cell("landing", hind, 0.10, start_height=0.10),
        Cell("landing", flat),
        Cell("slippery", parse_scenario("front_left"), 0.10, friction_range=(0.2, 0.3), board=True),
        Cell("band", flat, band=True),
        Cell("flat", flat),
    ]
    assert build_cells("all", "front,hind,flat", "0.05,0.10", cfg) == expected
    assert suite_names(in_all=True) == ("landing", "slippery", "band", "flat")
    assert suite_names() == ("landing", "slippery", "band", "flat", "band_sweep")  # the sweep is not in 'all'
    sweep = build_cells("band_sweep", cfg=cfg)
    assert [c.band_stiffness for c in sweep] == [10.0, 15.0, 20.0, 30.0, 40.0] and all(c.band for c in sweep)
    assert len({c.key for c in sweep}) == 5 and sweep[1].key == "band_sweep/flat@k15"
    assert parse_suites("flat,all") == ["flat", "landing", "slippery", "band"]  # as named, each once
    # the slippery cell's settings are the evaluation's, and a hind-foot plank brings the start platform
    slip = build_cells("slippery", cfg=EvalCfg(num_trials=1, slippery_scenario="hind_left", slippery_height=0.05))
    assert slip == [Cell("slippery", parse_scenario("hind_left"), 0.05, friction_range=(0.2, 0.3),
                         start_height=0.10, board=True)]
    assert build_cells("flat", "no_such_scenario") == [Cell("flat", flat)]  # a suite that does not use it


def test_registry_refuses_names_that_would_go_wrong():
    class Flat2(Suite):
        name = "flat"
        summary = "a second flat"

        def cells(self, request: CellRequest) -> list[Cell]:
            return []

    with pytest.raises(ValueError, match="'flat' is registered already"):
        register_suite(Flat2)
    for bad in ("all", "a,b", "a/b", ""):
        Flat2.name = bad
        with pytest.raises(ValueError, match="name must be"):
            register_suite(Flat2)
    with pytest.raises(ValueError, match="unknown suite 'windy': use one of landing, slippery, band, flat, band_sweep or 'all'"):
        build_cells("windy")

    class Stray(Suite):  # builds a cell another suite's name: its scoring and report would be that suite's
        name = "stray"
        summary = "cells under another name"

        def cells(self, request: CellRequest) -> list[Cell]:
            return [Cell("flat", parse_scenario("flat"))]

    register_suite(Stray)
    with pytest.raises(ValueError, match="suite 'stray' built cells of suite \\['flat'\\]"):
        build_cells("stray")


# ------------------------------------------------------------------------------------------ a new suite
def test_a_new_suite_is_one_class_and_one_line_end_to_end(tmp_path):
    """A toy experiment, a 7 cm plank under the front-right foot on a floor of friction 0.5-0.6, run by the CLI's
    ``main`` (what evaluate.py calls) on the shipped flat policy: its cells, trials, report rows and figures
    come out of its declarations alone."""

    class ToySuite(Suite):
        """One cell: the front-right foot lands on a 7 cm plank; the floor is slicker than the protocol's."""

        name = "toy"
        summary = "7 cm plank under the front-right foot, floor friction 0.5-0.6"
        in_all = False

        def cells(self, request: CellRequest) -> list[Cell]:
            return [self.cell(parse_scenario("front_right"), 0.07, friction_range=(0.5, 0.6))]

    register_suite(ToySuite)  # the one line

    assert "toy: 7 cm plank under the front-right foot" in " ".join(build_parser().format_help().split())
    assert "toy" not in parse_suites("all")  # in_all = False
    out = tmp_path / "toy"
    paths = main(["--task", "a1_jump_flat", "--load_run", str(SHIPPED), "--suite", "toy,flat", "--trials", "2",
                  "--nthread", "1", "--out", str(out)])
    res = json.loads(paths["json"].read_text())
    assert [c["key"] for c in res["cells"]] == ["toy/front_right@0.07", "flat/flat"]
    toy = res["cells"][0]
    assert toy["suite"] == "toy" and toy["height"] == 0.07 and toy["num_trials"] == 2
    assert sum(toy["counts"].values()) == 2
    for t in toy["trials"]:  # the floor is the suite's; the plank keeps the ordinary (wooden) friction
        assert 0.5 <= t["friction"] <= 0.6 and 0.7 <= t["plank_friction"] <= 1.0
        assert list(t["feet_touched_plank"]) == ["FR"]  # scored on its own plank, under its one named foot
    assert res["cells"][1]["counts"]["S"] == 2  # the flat cell beside it: the shipped policy lands
    report = paths["markdown"].read_text()
    assert "| toy | toy/front_right@0.07 |" in report  # a row of the other-suites table (grid = False)
    assert "| scenario |" not in report  # no grid suite was run: no scenario x height table
    assert {"roll_pitch_toy", "joint_tracking_toy", "roll_pitch_flat"} <= set(paths)
    assert "polar" not in paths
    unregister_suite("toy")
    with pytest.raises(ValueError, match="unknown suite 'toy'"):
        parse_suites("toy")


def test_the_batch_loop_scores_with_the_suite_s_own_score():
    """``Suite.score`` is what the batch loop calls: a suite that scores its trials by another rule (here a
    verdict of its own on top of the protocol's) gets its verdict into the records and the cell's score."""
    seen: list[str] = []

    class Stricter(Suite):
        name = "stricter"
        summary = "flat ground, but a trial that did not leave the ground fails as 'no_jump'"

        def cells(self, request: CellRequest) -> list[Cell]:
            return [self.cell(parse_scenario("flat"))]

        def score(self, trace: TrialTrace, cell: Cell, trial, thresholds: Thresholds,
                  torque_limit: float) -> TrialResult:
            res = plank_score(trace, cell, trial, thresholds, torque_limit)
            seen.append(cell.key)
            if res.takeoff_time is None:
                res.outcome, res.score, res.reason = "F", 0.0, "no_jump"
            return res

    register_suite(Stricter)
    env_cfg, _ = task_registry.get_cfgs("a1_jump_rough")
    env_cfg.sim.nthread = 1
    env_cfg.control.action_offset, env_cfg.control.feedforward = "default", False  # zero actions: it stands
    ref = task_registry.get("a1_jump_rough").reference_loader(env_cfg)
    cfg = EvalCfg(num_trials=1, nthread=1)
    run = evaluate(zero_policy, JumpEnv, env_cfg, ref, build_cells("stricter,flat", cfg=cfg), cfg)
    assert seen == ["stricter/flat"]  # the flat cell is scored by the flat suite, not this one
    stricter, flat = run.cells
    assert stricter["trials"][0]["reason"] == "no_jump" and stricter["success_rate"] == 0.0
    assert flat["trials"][0]["reason"] == "no_takeoff"  # the protocol's own verdict on the same standing robot
