"""Ground for the A1 worlds: flat floor, the paper's discrete-obstacle heightfield, and box scenarios.

A :class:`Terrain` is pure data (a height grid plus spawn pads); :mod:`legged_jump.sim.model` turns it into MuJoCo
geoms. Keeping the height grid in numpy lets the task query ground heights (``height_at``) without touching MuJoCo,
and the query reproduces MuJoCo's own heightfield triangulation so that "foot height above ground" means the same
thing to the reward as to the contact solver.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

__all__ = ["Box", "PadLayout", "Terrain", "boxes_height_at"]

# The four home foot centres relative to the trunk origin (x, y), used to size spawn pads.
_HOME_FOOT_XY = np.array([[0.1805, -0.131], [0.1805, 0.131], [-0.1805, -0.131], [-0.1805, 0.131]])


@dataclass(frozen=True)
class Box:
    """An axis-aligned box obstacle in the world: ``pos`` is its centre, ``size`` its half sizes (MuJoCo style)."""

    pos: tuple[float, float, float]
    size: tuple[float, float, float]

    def __post_init__(self) -> None:
        if len(self.pos) != 3 or len(self.size) != 3:
            raise ValueError(f"Box needs pos and size of length 3, got pos={self.pos}, size={self.size}")
        if min(self.size) <= 0:
            raise ValueError(f"Box half sizes must be positive, got {self.size}")

    @classmethod
    def on_ground(cls, x: float, y: float, half_x: float, half_y: float, height: float, ground: float = 0.0) -> Box:
        """A block of the given ``height`` standing on the ground at ``ground`` (planks under chosen feet)."""
        return cls(pos=(x, y, ground + height / 2.0), size=(half_x, half_y, height / 2.0))

    @property
    def top(self) -> float:
        """Height of the box's upper face."""
        return self.pos[2] + self.size[2]

    def covers(self, xy: np.ndarray) -> np.ndarray:
        """Boolean mask (...) of points whose xy lies inside the box footprint."""
        xy = np.asarray(xy, dtype=float)
        return (np.abs(xy[..., 0] - self.pos[0]) <= self.size[0]) & (np.abs(xy[..., 1] - self.pos[1]) <= self.size[1])


@dataclass(frozen=True)
class PadLayout:
    """A landing area built on purpose ahead of one spawn pad, in place of the random blocks there.

    Why: random blocks put a given step under given feet rarely (``legged_jump.sim.landings``: a one-sided step of
    10 cm in about 4 % of landings), so a task that must learn such landings can lay them out where its robots land.
    Coordinates are relative to the pad: x, y from its centre, heights from its level (the take-off ground).
    ``zone_lo`` / ``zone_hi`` (x, y) bound the area levelled at ``ground``; ``boxes`` stand in it; the spawn on this
    pad is jittered by ``jitter_scale`` times the terrain's ``spawn_jitter`` (small, so the feet meet the boxes).
    """

    pad: int
    zone_lo: tuple[float, float]
    zone_hi: tuple[float, float]
    ground: float
    boxes: tuple[Box, ...]
    jitter_scale: float = 1.0


def boxes_height_at(xy: np.ndarray, boxes: Sequence[Box], ground: np.ndarray) -> np.ndarray:
    """Ground height including box tops: the max of ``ground`` (...) and the top of every box covering the point."""
    height = np.array(ground, dtype=float, copy=True)
    for box in boxes:  # a handful of planks, never one per world
        height = np.where(box.covers(xy), np.maximum(height, box.top), height)
    return height


@dataclass
class Terrain:
    """Ground shared by every world of a model: flat (a plane) or a heightfield with flat spawn pads.

    Heightfield layout follows MuJoCo: ``heights[r, c]`` is the vertex at ``x = -L/2 + c * dx``,
    ``y = -W/2 + r * dy``; the grid is centred on the world origin.
    """

    kind: str  # "flat" or "heightfield"
    size: tuple[float, float] = (0.0, 0.0)  # full extent (L along x, W along y) of the heightfield, metres
    heights: np.ndarray | None = None  # (nrow, ncol) vertex heights, metres
    spawn_xy: np.ndarray = field(default_factory=lambda: np.zeros((1, 2)))  # (P, 2) centres of the spawn pads
    pad_half_size: tuple[float, float] = (0.0, 0.0)
    platform_size: float = 0.0
    seed: int | None = None
    spawn_jitter: tuple[float, float] = (0.0, 0.0)  # a spawn lies within this (x, y) of its pad's centre
    pad_level: np.ndarray | None = None  # (P,) curriculum band of each pad (discrete_obstacles' levels)
    num_levels: int = 1
    pad_jitter_scale: np.ndarray | None = None  # (P,) each pad's share of spawn_jitter (with_layouts); None: all 1
    layouts: tuple[PadLayout, ...] = ()  # the landing areas laid out on purpose (with_layouts)

    # ------------------------------------------------------------------ constructors
    @classmethod
    def flat(cls) -> Terrain:
        """Infinite flat floor at z = 0. Every world is its own physics scene, so all spawn at the origin."""
        return cls(kind="flat")

    @classmethod
    def discrete_obstacles(
        cls,
        seed: int = 0,
        max_height: float = 0.1,
        num_obstacles: int = 1500,
        min_size: float = 0.4,
        max_size: float = 2.0,
        platform_size: float = 5.0,
        size: tuple[float, float] = (40.0, 40.0),
        resolution: float = 0.05,
        pad_size: tuple[float, float] = (0.6, 0.45),
        pad_spacing: float = 2.0,
        border: float = 2.0,
        heights: str = "levels",
        grid: float = 0.4,
        pad_jitter: float = 0.3,
        spawn_jitter: tuple[float, float] = (0.0, 0.0),
        levels: int = 1,
    ) -> Terrain:
        """The paper's rough terrain (Table III): random rectangular blocks on flat ground, seeded.

        ``heights = "levels"`` (default) builds the blocks as legged_gym does (isaacgym's
        ``discrete_obstacles_terrain``, which legged_gym calls with exactly Table III's fields): each block's sides
        are drawn from ``min_size, min_size + grid, ...`` (below ``max_size``), its corner from a ``grid`` lattice,
        its height from the four levels {-h, -h/2, +h/2, +h}, and later blocks overwrite earlier ones. No block is
        level with the ground and half of the steps between neighbours are >= h, so one-sided steps of h lie under
        the planned footholds of many landings (``legged_jump.sim.landings`` counts them). ``grid`` 0.4 m is its 4
        cells of legged_gym's 0.1 m. ``heights = "uniform"`` is the generator this project used before: sides
        uniform in [min_size, max_size], heights uniform in [0, h], anywhere; it almost never puts a one-sided step
        of 8 cm or more under the feet.

        Flat areas, and why there are two kinds: the paper lists a 5 m platform. A 5 m flat square around the
        spawn would make every 0.8 m jump land on flat ground, so the terrain teaches nothing about landing.
        Hence ``platform_size`` only flattens a central square at z = 0 (set it to 0 to drop it), while robots
        spawn on small *pads* (``pad_size``, full x/y size, large enough for the four home feet plus a margin)
        laid on a grid of spacing ``pad_spacing`` at least ``border`` from the edge. A pad is levelled at the
        height the terrain had at its centre, so spawn heights follow the terrain, and the landing zone between
        pads stays rough. Each pad is moved off the grid by up to ``pad_jitter`` (x and y), so that the footholds
        do not sit at one offset from the block lattice on every pad; ``spawn_jitter`` (x, y half ranges) widens
        every pad so that a spawn may lie anywhere within that distance of its centre (``spawn_points``): a pad
        then gives a continuum of landings instead of one.

        ``levels`` > 1 builds legged_gym's curriculum map: the terrain is cut into that many bands along y, band k's
        block heights scaled by (k + 1) / levels (band 0 the lowest, the last at ``max_height``); ``pad_level`` says
        each pad's band, and ``spawn_points(..., levels=...)`` draws from a band.
        """
        _check_positive(max_height=max_height, min_size=min_size, max_size=max_size, resolution=resolution,
                        pad_spacing=pad_spacing)
        if min_size > max_size:
            raise ValueError(f"min_size {min_size} must not exceed max_size {max_size}")
        if pad_size[0] < 2 * 0.1805 + 0.04 or pad_size[1] < 2 * 0.131 + 0.04:
            raise ValueError(f"pad_size {pad_size} is too small for the A1's feet (needs > (0.401, 0.302))")
        if heights not in ("levels", "uniform"):
            raise ValueError(f"heights must be 'levels' (legged_gym's four levels) or 'uniform', got '{heights}'")
        jitter = (float(spawn_jitter[0]), float(spawn_jitter[1]))
        if min(jitter) < 0 or pad_jitter < 0:
            raise ValueError(f"spawn_jitter {tuple(spawn_jitter)} and pad_jitter {pad_jitter} must not be negative")
        rng = np.random.default_rng(seed)
        ncol = int(round(size[0] / resolution)) + 1
        nrow = int(round(size[1] / resolution)) + 1
        xs = np.linspace(-size[0] / 2, size[0] / 2, ncol)
        ys = np.linspace(-size[1] / 2, size[1] / 2, nrow)
        if heights == "levels":
            _check_positive(grid=grid)
            grid_h = _level_blocks(rng, xs, ys, num_obstacles, min_size, max_size, max_height, grid)
        else:
            grid_h = _random_blocks(rng, xs, ys, num_obstacles, min_size, max_size, max_height)
        if levels < 1:
            raise ValueError(f"levels must be at least 1, got {levels}")
        band = np.minimum(((ys - ys[0]) / (ys[-1] - ys[0]) * levels).astype(int), levels - 1)
        grid_h *= ((band + 1) / levels)[:, None]  # curriculum bands along y (1 level: unchanged)
        _flatten(grid_h, xs, ys, (0.0, 0.0), (platform_size / 2, platform_size / 2), 0.0)
        pads = _pad_grid(size, pad_spacing, border)
        if pad_jitter > 0:
            pads = pads + rng.uniform(-pad_jitter, pad_jitter, pads.shape)
        half_pad = (pad_size[0] / 2, pad_size[1] / 2)
        flat_half = (half_pad[0] + jitter[0], half_pad[1] + jitter[1])
        for cx, cy in pads:  # at most a few hundred pads, once at construction
            level = grid_h[np.argmin(np.abs(ys - cy)), np.argmin(np.abs(xs - cx))]
            _flatten(grid_h, xs, ys, (cx, cy), flat_half, level)
        grid_h = _as_mujoco_stores(grid_h)
        pad_level = np.minimum(((pads[:, 1] + size[1] / 2) / size[1] * levels).astype(int), levels - 1)
        if len(np.unique(pad_level)) < levels:
            raise ValueError(f"{levels} curriculum levels on a {size[1]:g} m wide terrain leave some level without a "
                             f"spawn pad (pads every {pad_spacing:g} m): use fewer levels or a wider terrain")
        return cls(kind="heightfield", size=(float(size[0]), float(size[1])), heights=grid_h, spawn_xy=pads,
                   pad_half_size=half_pad, platform_size=float(platform_size), seed=seed, spawn_jitter=jitter,
                   pad_level=pad_level, num_levels=int(levels))

    def clear_pads(self, zone_lo: Sequence[float], zone_hi: Sequence[float]) -> np.ndarray:
        """Indices of the pads whose area from ``zone_lo`` to ``zone_hi`` (x, y from the pad's centre) stays clear of
        every other pad's spawn area (the pad widened by the spawn jitter): the pads that can take a layout there."""
        reach = np.asarray(self.pad_half_size) + np.asarray(self.spawn_jitter)
        centres = self.spawn_xy + (np.asarray(zone_lo) + np.asarray(zone_hi)) / 2
        half = (np.asarray(zone_hi) - np.asarray(zone_lo)) / 2 + reach
        hits = np.all(np.abs(centres[:, None, :] - self.spawn_xy[None, :, :]) < half, axis=2)  # (zone of i, pad j)
        np.fill_diagonal(hits, False)
        return np.flatnonzero(~hits.any(axis=1))

    def with_layouts(self, layouts: Sequence[PadLayout]) -> Terrain:
        """A copy with each layout's landing area levelled and its boxes raised on the height grid (vertices inside
        a box's footprint take its top; the cells along its sides become MuJoCo's usual heightfield slopes).

        Raises:
            ValueError: on flat ground (no height grid), for a pad index out of range, a pad laid out twice, or an
                area that reaches into another pad's spawn area.
        """
        if self.heights is None:
            raise ValueError("landing layouts need a heightfield terrain (terrain.kind = 'discrete_obstacles')")
        pads = [lay.pad for lay in layouts]
        if len(set(pads)) != len(pads) or any(not 0 <= p < len(self.spawn_xy) for p in pads):
            raise ValueError(f"layout pads must be distinct indices below {len(self.spawn_xy)}, got {sorted(pads)}")
        heights = self.heights.copy()
        nrow, ncol = heights.shape
        xs = np.linspace(-self.size[0] / 2, self.size[0] / 2, ncol)
        ys = np.linspace(-self.size[1] / 2, self.size[1] / 2, nrow)
        gx, gy = np.meshgrid(xs, ys, indexing="xy")
        grid_xy = np.stack([gx, gy], axis=-1)
        scale = np.ones(len(self.spawn_xy)) if self.pad_jitter_scale is None else self.pad_jitter_scale.copy()
        clear: dict[tuple, np.ndarray] = {}  # per landing area: every pad checked against every pad once, not per layout
        for lay in layouts:
            cx, cy = self.spawn_xy[lay.pad]
            level = float(self.height_at(np.array([cx, cy])))
            lo = np.array([cx, cy]) + lay.zone_lo
            hi = np.array([cx, cy]) + lay.zone_hi
            zone = (tuple(lay.zone_lo), tuple(lay.zone_hi))
            if zone not in clear:
                clear[zone] = self.clear_pads(*zone)
            if lay.pad not in clear[zone]:
                raise ValueError(f"the landing area of pad {lay.pad} reaches into another pad's spawn area: lay it out "
                                 "on a pad of clear_pads(), or use a larger terrain.pad_spacing or a smaller area")
            _flatten(heights, xs, ys, tuple((lo + hi) / 2), tuple((hi - lo) / 2), level + lay.ground)
            moved = [Box(pos=(b.pos[0] + cx, b.pos[1] + cy, b.pos[2] + level), size=b.size) for b in lay.boxes]
            r0, r1 = np.searchsorted(ys, [lo[1] - 0.5, hi[1] + 0.5])
            c0, c1 = np.searchsorted(xs, [lo[0] - 0.5, hi[0] + 0.5])
            window = heights[r0:r1, c0:c1]
            window[...] = np.maximum(window, boxes_height_at(grid_xy[r0:r1, c0:c1], moved, np.full(window.shape,
                                                                                                  -np.inf)))
            scale[lay.pad] = lay.jitter_scale
        return replace(self, heights=_as_mujoco_stores(heights), pad_jitter_scale=scale,
                       layouts=tuple(self.layouts) + tuple(layouts))

    # ------------------------------------------------------------------ queries
    @property
    def is_flat(self) -> bool:
        return self.kind == "flat"

    @property
    def min_height(self) -> float:
        """Lowest vertex of the heightfield, or 0 if none is below the take-off ground (where MuJoCo's hfield
        geom sits); 0 for flat ground."""
        return 0.0 if self.heights is None else float(min(self.heights.min(), 0.0))

    @property
    def max_height(self) -> float:
        """Highest vertex of the heightfield; 0 for flat ground."""
        return 0.0 if self.heights is None else float(self.heights.max())

    @property
    def height_span(self) -> float:
        """Elevation range of the heightfield (MuJoCo's hfield size[2]: its data are fractions of it)."""
        return 0.0 if self.heights is None else float(max(self.max_height - self.min_height, 1e-6))

    def height_at(self, xy: np.ndarray) -> np.ndarray:
        """Ground height (...) under points ``xy`` (..., 2), on MuJoCo's triangulated heightfield surface.

        Points outside the heightfield get the height of the nearest edge (the floor there is missing; a task
        should keep robots inside, see ``border``).
        """
        xy = np.asarray(xy, dtype=float)
        if xy.shape[-1] != 2:
            raise ValueError(f"height_at expects points of shape (..., 2), got {xy.shape}")
        if self.heights is None:
            return np.zeros(xy.shape[:-1])
        nrow, ncol = self.heights.shape
        u = np.clip((xy[..., 0] + self.size[0] / 2) / self.size[0] * (ncol - 1), 0, ncol - 1)
        v = np.clip((xy[..., 1] + self.size[1] / 2) / self.size[1] * (nrow - 1), 0, nrow - 1)
        c = np.minimum(np.floor(u).astype(int), ncol - 2)
        r = np.minimum(np.floor(v).astype(int), nrow - 2)
        fu, fv = u - c, v - r
        h = self.heights
        h00, h01, h10, h11 = h[r, c], h[r, c + 1], h[r + 1, c], h[r + 1, c + 1]
        # MuJoCo splits each cell along the diagonal from (r, c) to (r+1, c+1) (checked against mj_rayHfield
        # and against foot-sphere contacts on sloped cells).
        below_diag = h00 + fu * (h01 - h00) + fv * (h11 - h01)
        above_diag = h00 + fv * (h10 - h00) + fu * (h11 - h10)
        return np.where(fu >= fv, below_diag, above_diag)

    def spawn_points(self, n: int, rng: np.random.Generator, levels: np.ndarray | None = None) -> np.ndarray:
        """``n`` spawn points (n, 3): xy of randomly chosen pad centres and the ground z there.

        Flat ground returns the origin for every world (worlds never share a scene, so they cannot collide).
        """
        if n < 0:
            raise ValueError(f"n must be non-negative, got {n}")
        idx = rng.integers(0, len(self.spawn_xy), size=n)
        if levels is not None and self.pad_level is not None and self.num_levels > 1:  # a pad of each one's band
            levels = np.clip(np.asarray(levels, dtype=int), 0, self.num_levels - 1)
            for lv in np.unique(levels):
                pick = np.flatnonzero(levels == lv)
                pads = np.flatnonzero(self.pad_level == lv)
                idx[pick] = pads[rng.integers(0, len(pads), size=len(pick))]
        xy = self.spawn_xy[idx]
        if max(self.spawn_jitter) > 0:  # anywhere on the widened pad (discrete_obstacles' spawn_jitter)
            jitter = np.asarray(self.spawn_jitter)
            if self.pad_jitter_scale is not None:
                jitter = jitter * self.pad_jitter_scale[idx, None]
            xy = xy + rng.uniform(-1.0, 1.0, (n, 2)) * jitter
        return np.concatenate([xy, self.height_at(xy)[:, None]], axis=1)

    def pad_is_flat(self, xy: np.ndarray, tol: float = 1e-9) -> bool:
        """True when the ground under the four home feet (± 3 cm) around ``xy`` is level (for tests and checks)."""
        offsets = _HOME_FOOT_XY[:, None, :] + np.array([[0, 0], [0.03, 0.03], [-0.03, -0.03], [0.03, -0.03]])
        z = self.height_at(np.asarray(xy, dtype=float)[None, None, :] + offsets)
        return bool(np.ptp(z) <= tol)


def _as_mujoco_stores(heights: np.ndarray) -> np.ndarray:
    """The heights as MuJoCo will see them: it stores float32 fractions of the elevation range."""
    lo, span = float(heights.min()), float(max(np.ptp(heights), 1e-6))
    return ((heights - lo) / span).astype(np.float32).astype(np.float64) * span + lo


def _check_positive(**values: float) -> None:
    for name, value in values.items():
        if not value > 0:
            raise ValueError(f"{name} must be positive, got {value}")


def _random_blocks(rng: np.random.Generator, xs: np.ndarray, ys: np.ndarray, count: int, min_size: float,
                   max_size: float, max_height: float) -> np.ndarray:
    """Height grid with ``count`` random axis-aligned blocks; each raises its footprint to its own height."""
    heights = np.zeros((len(ys), len(xs)))
    lx, ly = xs[-1] - xs[0], ys[-1] - ys[0]
    sx = rng.uniform(min_size, max_size, count)
    sy = rng.uniform(min_size, max_size, count)
    cx = rng.uniform(xs[0], xs[0] + lx, count)
    cy = rng.uniform(ys[0], ys[0] + ly, count)
    hz = rng.uniform(0.0, max_height, count)
    for i in range(count):  # construction only; ~1500 slice writes
        c0, c1 = np.searchsorted(xs, [cx[i] - sx[i] / 2, cx[i] + sx[i] / 2])
        r0, r1 = np.searchsorted(ys, [cy[i] - sy[i] / 2, cy[i] + sy[i] / 2])
        heights[r0:r1, c0:c1] = hz[i]
    return heights


def _level_blocks(rng: np.random.Generator, xs: np.ndarray, ys: np.ndarray, count: int, min_size: float,
                  max_size: float, max_height: float, grid: float) -> np.ndarray:
    """Height grid with ``count`` blocks laid as legged_gym lays them (``Terrain.discrete_obstacles``'s "levels")."""
    heights = np.zeros((len(ys), len(xs)))
    sides = np.arange(min_size, max_size - 1e-9, grid)
    if len(sides) == 0:
        sides = np.array([min_size])
    levels = np.array([-max_height, -max_height / 2, max_height / 2, max_height])
    x_corners = np.arange(xs[0], xs[-1] - sides.max() + 1e-9, grid)
    y_corners = np.arange(ys[0], ys[-1] - sides.max() + 1e-9, grid)
    if len(x_corners) == 0 or len(y_corners) == 0:
        raise ValueError(f"the terrain ({xs[-1] - xs[0]:g} x {ys[-1] - ys[0]:g} m) is smaller than its largest block "
                         f"({sides.max():g} m)")
    w, length = rng.choice(sides, count), rng.choice(sides, count)
    x0, y0 = rng.choice(x_corners, count), rng.choice(y_corners, count)
    z = rng.choice(levels, count)
    for i in range(count):  # construction only; ~1500 slice writes, later blocks overwrite earlier ones
        c0, c1 = np.searchsorted(xs, [x0[i] - 1e-9, x0[i] + w[i] - 1e-9])
        r0, r1 = np.searchsorted(ys, [y0[i] - 1e-9, y0[i] + length[i] - 1e-9])
        heights[r0:r1, c0:c1] = z[i]
    return heights


def _flatten(heights: np.ndarray, xs: np.ndarray, ys: np.ndarray, centre: tuple[float, float],
             half: tuple[float, float], level: float) -> None:
    """Level the vertices within ``half`` (x, y) of ``centre`` to ``level``, in place.

    One extra vertex ring is included so that every cell touching the area is flat, not just its vertices.
    """
    if half[0] <= 0 or half[1] <= 0:
        return
    dx, dy = xs[1] - xs[0], ys[1] - ys[0]
    cols = np.abs(xs - centre[0]) <= half[0] + dx
    rows = np.abs(ys - centre[1]) <= half[1] + dy
    heights[np.ix_(rows, cols)] = level


def _pad_grid(size: tuple[float, float], spacing: float, border: float) -> np.ndarray:
    """Centres (P, 2) of spawn pads on a grid through the origin, at least ``border`` from every edge."""
    def axis(extent: float) -> np.ndarray:
        k = int(np.floor((extent / 2 - border) / spacing))
        if k < 0:
            raise ValueError(f"terrain extent {extent} leaves no room for spawn pads with border {border}")
        return np.arange(-k, k + 1) * spacing

    gx, gy = np.meshgrid(axis(size[0]), axis(size[1]), indexing="xy")
    return np.stack([gx.ravel(), gy.ravel()], axis=1).astype(float)
