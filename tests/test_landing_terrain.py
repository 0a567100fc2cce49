"""Landing planks on the training terrain: layouts on pads (Terrain.with_layouts) and the task's planks under the
planned footholds (envs/base/landing_terrain.py, terrain.landing_planks)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from envs import task_registry
from envs.base.jump_config import JumpTaskCfg
from envs.base.jump_env import make_terrain
from legged_jump.eval.scenarios import FEET, parse_scenario, planned_touchdown_feet
from legged_jump.sim import Box, Terrain
from legged_jump.sim.device_terrain import DeviceTerrain
from legged_jump.sim.terrain import PadLayout


@pytest.fixture(scope="module")
def task():
    entry = task_registry.get("a1_jump_rough")
    cfg = entry.task_cfg()
    return cfg, entry.reference_loader(cfg)


@pytest.fixture(scope="module")
def planked(task) -> tuple[Terrain, Terrain, np.ndarray]:
    cfg, ref = task
    default = cfg.terrain.landing_planks.fraction
    try:
        cfg.terrain.landing_planks.fraction = 0.0
        base = make_terrain(cfg, ref)
        cfg.terrain.landing_planks.fraction = 1.0
        terrain = make_terrain(cfg, ref)
    finally:
        cfg.terrain.landing_planks.fraction = default
    return base, terrain, planned_touchdown_feet(ref)[:, :2]


def test_layout_levels_its_area_raises_its_boxes_and_keeps_the_pad() -> None:
    rough = Terrain.discrete_obstacles(seed=0, spawn_jitter=(0.1, 0.1))
    pad = int(rough.clear_pads((0.4, -0.4), (1.2, 0.4))[0])
    box = Box.on_ground(0.9, -0.13, 0.1, 0.07, 0.12, ground=-0.05)
    lay = PadLayout(pad=pad, zone_lo=(0.4, -0.4), zone_hi=(1.2, 0.4), ground=-0.05, boxes=(box,), jitter_scale=0.2)
    out = rough.with_layouts([lay])
    centre = rough.spawn_xy[pad]
    level = float(rough.height_at(centre))
    assert out.pad_is_flat(centre)
    assert float(out.height_at(centre)) == pytest.approx(level, abs=1e-6)
    assert float(out.height_at(centre + [0.9, -0.13])) == pytest.approx(level + 0.07, abs=1e-6)  # the box top
    assert float(out.height_at(centre + [0.9, 0.13])) == pytest.approx(level - 0.05, abs=1e-6)  # the levelled area
    assert out.pad_jitter_scale[pad] == 0.2 and np.all(np.delete(out.pad_jitter_scale, pad) == 1.0)
    # elsewhere the blocks are untouched
    far = np.ones(rough.heights.shape, bool)
    far[np.abs(np.linspace(-20, 20, far.shape[0]) - centre[1]) < 1.5, :] = False
    np.testing.assert_allclose(out.heights[far], rough.heights[far], atol=1e-6)
    assert rough.layouts == () and out.layouts == (lay,)


def test_layouts_refuse_a_crowded_pad_and_flat_ground() -> None:
    rough = Terrain.discrete_obstacles(seed=0, spawn_jitter=(0.1, 0.1))
    crowded = np.setdiff1d(np.arange(len(rough.spawn_xy)), rough.clear_pads((0.4, -0.4), (1.3, 0.4)))
    assert len(crowded) > 0  # jittered pads: some neighbour sits where the robots of this one land
    with pytest.raises(ValueError, match="another pad's spawn area"):
        rough.with_layouts([PadLayout(int(crowded[0]), (0.4, -0.4), (1.3, 0.4), 0.0, ())])
    with pytest.raises(ValueError, match="heightfield"):
        Terrain.flat().with_layouts([])


def test_spawns_on_a_laid_out_pad_keep_to_its_jitter() -> None:
    rough = Terrain.discrete_obstacles(seed=0, spawn_jitter=(0.1, 0.1))
    pad = int(rough.clear_pads((0.4, -0.4), (1.2, 0.4))[0])
    out = rough.with_layouts([PadLayout(pad, (0.4, -0.4), (1.2, 0.4), 0.0, (), jitter_scale=0.25)])
    xy = out.spawn_points(20000, np.random.default_rng(0))[:, :2]
    on = np.all(np.abs(xy - rough.spawn_xy[pad]) <= 0.1, axis=1)
    offsets = np.abs(xy[on] - rough.spawn_xy[pad])
    assert offsets.max() <= 0.025 + 1e-9 and offsets.max() > 0.02
    dev = DeviceTerrain(out, "cpu").spawn_points(20000, torch.Generator().manual_seed(0))[:, :2].numpy()
    on = np.all(np.abs(dev - rough.spawn_xy[pad]) <= 0.1, axis=1)
    assert on.sum() > 10 and np.abs(dev[on] - rough.spawn_xy[pad]).max() <= 0.025 + 1e-9


def test_without_planks_the_terrain_is_table_iiis(task, planked) -> None:
    """Fraction 0 (the base config's default) is Table III's terrain alone; the rough tasks train with planks on
    half the pads (the session-16 chains' recipe)."""
    cfg, ref = task
    base, _, _ = planked
    assert cfg.terrain.landing_planks.fraction == 0.5 and JumpTaskCfg.terrain.landing_planks.fraction == 0.0
    assert base.layouts == () and base.pad_jitter_scale is None
    cfg.terrain.landing_planks.fraction = 0.0
    try:
        np.testing.assert_array_equal(base.heights, make_terrain(cfg).heights)  # no plan needed, same blocks
    finally:
        cfg.terrain.landing_planks.fraction = 0.5


def test_planks_stand_under_the_planned_feet_of_their_scenario(task, planked) -> None:
    cfg, _ = task
    _, terrain, feet = planked
    assert len(terrain.layouts) > 0.7 * len(terrain.spawn_xy)
    names = set()
    for lay in terrain.layouts:
        centre = terrain.spawn_xy[lay.pad]
        level = float(terrain.height_at(centre))
        d = terrain.height_at(centre + feet) - level  # under the four planned feet, from the take-off ground
        tops = {round(b.top, 6) for b in lay.boxes}
        assert len(tops) == 1
        top = tops.pop()
        raised = {FEET[i] for i in np.flatnonzero(np.isclose(d, top, atol=1e-4))}
        low = {FEET[i] for i in np.flatnonzero(np.isclose(d, lay.ground, atol=1e-4))}
        assert raised | low == set(FEET) and not raised & low
        names.add(tuple(sorted(raised)))
        height = top - lay.ground
        lo, hi = cfg.terrain.landing_planks.heights
        assert lo - 1e-6 <= height <= hi + 1e-6
        assert lay.ground in (0.0, pytest.approx(-height))
        assert terrain.pad_is_flat(centre)
    expected = {tuple(sorted(parse_scenario(s).feet)) for s in cfg.terrain.landing_planks.scenarios}
    assert names == expected  # every scenario is laid out, and only those


def test_bad_plank_settings_are_refused(task) -> None:
    cfg, ref = task
    planks = cfg.terrain.landing_planks
    for field, bad in (("heights", [0.1, 0.05]), ("fraction", 1.5), ("scenarios", ["flat"]), ("scenarios", ["XX"])):
        saved = getattr(planks, field), planks.fraction
        planks.fraction = 0.5
        setattr(planks, field, bad)
        try:
            with pytest.raises(ValueError):
                make_terrain(cfg, ref)
        finally:
            setattr(planks, field, saved[0])
            planks.fraction = saved[1]
    planks.fraction = 0.5
    try:
        with pytest.raises(ValueError, match="needs the planned jump"):
            make_terrain(cfg)
    finally:
        planks.fraction = 0.0


def test_landing_classes_cli_prints_both_terrains(capsys) -> None:
    from envs.base.landing_terrain import main

    text = main(["--fraction", "0.2", "--landings", "300"])
    rows = [line for line in text.splitlines() if line.startswith("| a1_jump_rough")]
    assert len(rows) == 6 and "landing planks 0 (0 of" in rows[0] and "landing planks 0.2 (" in rows[3]
    assert text in capsys.readouterr().out
