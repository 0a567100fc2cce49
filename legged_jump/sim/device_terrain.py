"""A :class:`~legged_jump.sim.terrain.Terrain`'s queries as torch ops on the env's device: ground heights and spawns.

Why: :class:`Terrain` is numpy data queried on the host, which is right for the CPU env but means a host round trip
(a device sync and two copies) at every reset of a GPU env: a new spawn per episode (``terrain.redraw_spawn``) and
the ground under the footholds (``observations.critic_footholds``). This holds the same grid on the device and
answers the same two questions with the same formulas (MuJoCo's triangulation of the heightfield, a uniformly drawn
pad of the world's curriculum band, uniform jitter on the widened pad), drawing from a torch generator on that
device. The draws are not the numpy generator's, so a GPU env's spawns are other samples from the same distribution
(tests/test_jump_env.py compares the two).
"""

from __future__ import annotations

import torch

from legged_jump.sim.terrain import Terrain

__all__ = ["DeviceTerrain"]


class DeviceTerrain:
    """The height grid, spawn pads and curriculum bands of ``terrain`` as tensors on ``device`` (float64 heights)."""

    def __init__(self, terrain: Terrain, device: torch.device | str) -> None:
        self.device = torch.device(device)
        self.size = tuple(float(s) for s in terrain.size)
        f64 = dict(dtype=torch.float64, device=self.device)
        self.heights = None if terrain.heights is None else torch.as_tensor(terrain.heights, **f64)
        self.spawn_xy = torch.as_tensor(terrain.spawn_xy, **f64)
        self.spawn_jitter = torch.as_tensor(terrain.spawn_jitter, **f64)
        self.has_jitter = max(terrain.spawn_jitter) > 0
        self.pad_jitter_scale = (None if terrain.pad_jitter_scale is None
                                 else torch.as_tensor(terrain.pad_jitter_scale, **f64))
        self.num_levels = int(terrain.num_levels)
        self.band_pads: torch.Tensor | None = None  # (levels, most pads in a band): pad indices, padded
        self.band_count: torch.Tensor | None = None  # (levels,): pads in each band
        if terrain.pad_level is not None and self.num_levels > 1:
            bands = [torch.as_tensor((terrain.pad_level == lv).nonzero()[0]) for lv in range(self.num_levels)]
            width = max(len(b) for b in bands)
            table = torch.stack([torch.cat([b, b[:1].expand(width - len(b))]) for b in bands])
            self.band_pads = table.to(device=self.device, dtype=torch.long)
            self.band_count = torch.as_tensor([len(b) for b in bands], dtype=torch.long, device=self.device)

    def height_at(self, xy: torch.Tensor) -> torch.Tensor:
        """Ground height (...) under ``xy`` (..., 2), float64: :meth:`Terrain.height_at` on the device."""
        xy = xy.to(torch.float64)
        if self.heights is None:
            return torch.zeros(xy.shape[:-1], dtype=torch.float64, device=xy.device)
        nrow, ncol = self.heights.shape
        u = torch.clamp((xy[..., 0] + self.size[0] / 2) / self.size[0] * (ncol - 1), 0, ncol - 1)
        v = torch.clamp((xy[..., 1] + self.size[1] / 2) / self.size[1] * (nrow - 1), 0, nrow - 1)
        c = torch.clamp(torch.floor(u).long(), max=ncol - 2)
        r = torch.clamp(torch.floor(v).long(), max=nrow - 2)
        fu, fv = u - c, v - r
        h = self.heights
        h00, h01, h10, h11 = h[r, c], h[r, c + 1], h[r + 1, c], h[r + 1, c + 1]
        below_diag = h00 + fu * (h01 - h00) + fv * (h11 - h01)  # MuJoCo's split along (r, c) -> (r+1, c+1)
        above_diag = h00 + fv * (h10 - h00) + fu * (h11 - h10)
        return torch.where(fu >= fv, below_diag, above_diag)

    def spawn_points(self, n: int, generator: torch.Generator, levels: torch.Tensor | None = None) -> torch.Tensor:
        """``n`` spawn points (n, 3) float64: a uniformly drawn pad (of each world's band with ``levels``), jittered
        on the widened pad, at the ground height there; no host read."""
        dev = self.device
        if levels is not None and self.band_pads is not None:
            lv = torch.clamp(levels.to(dev).long(), 0, self.num_levels - 1)
            count = self.band_count[lv]
            u = torch.rand(n, generator=generator, device=dev, dtype=torch.float64)
            j = torch.minimum((u * count).long(), count - 1)
            idx = self.band_pads[lv, j]
        else:
            idx = torch.randint(0, len(self.spawn_xy), (n,), generator=generator, device=dev)
        xy = self.spawn_xy[idx]
        if self.has_jitter:
            jitter = self.spawn_jitter if self.pad_jitter_scale is None else (
                self.spawn_jitter * self.pad_jitter_scale[idx, None])
            xy = xy + (torch.rand(n, 2, generator=generator, device=dev, dtype=torch.float64) * 2 - 1) * jitter
        return torch.cat([xy, self.height_at(xy)[:, None]], dim=1)
