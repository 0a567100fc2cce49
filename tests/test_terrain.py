"""Terrain: the discrete-obstacle heightfield, its flat areas, spawn points, and height queries."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from legged_jump.sim import Box, Terrain, boxes_height_at, build_model


@pytest.fixture(scope="module")
def rough() -> Terrain:
    return Terrain.discrete_obstacles(seed=0)


def test_heights_take_legged_gyms_four_levels(rough: Terrain) -> None:
    h = rough.heights
    levels = np.unique(np.round(h, 6))
    np.testing.assert_allclose(levels, [-0.1, -0.05, 0.0, 0.05, 0.1], atol=1e-6)  # 0: pads, platform, uncovered
    assert np.mean(np.abs(h) > 0.005) > 0.5  # most of the ground is covered by blocks
    # block edges lie on the 0.4 m lattice from the map's corner: away from pads and the platform, every change of
    # height between neighbouring vertices sits at x = -20 + 0.4 k
    row = h[400 + 160]  # y = 8 m
    xs = np.linspace(-20, 20, 801)
    edges = xs[1:][np.abs(np.diff(row)) > 1e-6]
    off_lattice = np.abs((edges + 20) / 0.4 - np.round((edges + 20) / 0.4)) > 1e-6
    pads_near = np.min(np.abs(edges[:, None] - rough.spawn_xy[np.abs(rough.spawn_xy[:, 1] - 8) < 1.0][:, 0]), axis=1)
    assert np.all(pads_near[off_lattice] < 0.55)  # the only edges off the lattice are those of spawn pads


def test_uniform_generator_kept_as_an_option() -> None:
    t = Terrain.discrete_obstacles(seed=0, heights="uniform", pad_jitter=0.0)
    h = t.heights
    assert h.min() >= 0.0 and h.max() <= 0.1 + 1e-12
    assert len(np.unique(np.round(h, 4))) > 100  # heights drawn from a continuum
    np.testing.assert_array_equal(t.spawn_xy % 2.0, 0.0)  # pads on the 2 m grid, as before
    with pytest.raises(ValueError, match="heights must be"):
        Terrain.discrete_obstacles(heights="steps")


def test_spawn_jitter_widens_pads_and_spreads_spawns() -> None:
    t = Terrain.discrete_obstacles(seed=2, spawn_jitter=(0.1, 0.08))
    pts = t.spawn_points(2000, np.random.default_rng(0))
    assert all(t.pad_is_flat(p[:2]) for p in pts[:200])  # the feet stand on level ground wherever the spawn lies
    nearest = np.abs(pts[:, None, :2] - t.spawn_xy[None]).max(axis=-1).min(axis=1)
    assert nearest.max() <= 0.1 + 1e-9 and nearest.max() > 0.09
    off = pts[:, :2] - t.spawn_xy[np.argmin(np.abs(pts[:, None, :2] - t.spawn_xy[None]).max(axis=-1), axis=1)]
    assert np.abs(off[:, 1]).max() <= 0.08 + 1e-9


def test_seeded(rough: Terrain) -> None:
    np.testing.assert_array_equal(rough.heights, Terrain.discrete_obstacles(seed=0).heights)
    assert not np.array_equal(rough.heights, Terrain.discrete_obstacles(seed=1).heights)


def test_central_platform_is_flat(rough: Terrain) -> None:
    g = np.linspace(-2.5, 2.5, 101)
    xy = np.stack(np.meshgrid(g, g), axis=-1)
    np.testing.assert_array_equal(rough.height_at(xy), 0.0)


def test_spawn_pads_are_flat_and_spawn_follows_terrain(rough: Terrain) -> None:
    rng = np.random.default_rng(3)
    pts = rough.spawn_points(256, rng)
    assert pts.shape == (256, 3)
    np.testing.assert_allclose(pts[:, 2], rough.height_at(pts[:, :2]))
    assert all(rough.pad_is_flat(p[:2]) for p in pts)
    assert np.ptp(pts[:, 2]) > 0.05  # pads sit at different heights
    np.testing.assert_array_equal(pts, rough.spawn_points(256, np.random.default_rng(3)))
    # the landing zone 0.8 m ahead of a pad is not levelled
    ahead = rough.spawn_xy[np.abs(rough.spawn_xy).max(axis=1) > 4] + [0.8, 0.0]
    assert not all(rough.pad_is_flat(p) for p in ahead)


def test_height_at_matches_mujoco_heightfield(rough: Terrain) -> None:
    m = build_model(terrain=rough)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    gid = m.geom("terrain").id
    xy = np.random.default_rng(0).uniform(-19.9, 19.9, (500, 2))
    down = np.array([0.0, 0.0, -1.0])
    hit = np.array([mujoco.mj_rayHfield(m, d, gid, np.array([x, y, 1.0]), down) for x, y in xy])
    np.testing.assert_allclose(rough.height_at(xy), 1.0 - hit, atol=1e-6)


def test_flat_terrain() -> None:
    flat = Terrain.flat()
    np.testing.assert_array_equal(flat.height_at(np.ones((5, 7, 2))), np.zeros((5, 7)))
    np.testing.assert_array_equal(flat.spawn_points(4, np.random.default_rng(0)), np.zeros((4, 3)))


def test_boxes_raise_the_ground() -> None:
    boxes = [Box.on_ground(1.0, 0.0, 0.2, 0.1, 0.13), Box(pos=(1.1, 0.0, 0.05), size=(0.2, 0.2, 0.05))]
    xy = np.array([[1.0, 0.0], [1.25, 0.15], [3.0, 0.0]])
    np.testing.assert_allclose(boxes_height_at(xy, boxes, np.zeros(3)), [0.13, 0.10, 0.0])


def test_bad_inputs() -> None:
    with pytest.raises(ValueError, match="pad_size"):
        Terrain.discrete_obstacles(pad_size=(0.2, 0.2))
    with pytest.raises(ValueError, match="max_height"):
        Terrain.discrete_obstacles(max_height=0.0)
    with pytest.raises(ValueError, match=r"\(\.\.\., 2\)"):
        Terrain.flat().height_at(np.zeros(3))
    with pytest.raises(ValueError, match="half sizes"):
        Box(pos=(0, 0, 0), size=(0.1, 0.0, 0.1))
