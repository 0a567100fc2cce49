"""Landing planks on the training terrain: steps laid under the planned footholds of some spawn pads.

Why (beyond the paper): Table III's random blocks put a one-sided step of 10 cm under the footholds in about 4 % of
landings (``python -m legged_jump.sim.landings``), and on that terrain no policy of this project learnt to land one
(docs/results.md: ``right`` / ``left`` at 10 cm about 0 for all three). ``terrain.landing_planks`` lays such
landings out on purpose: on a share of the pads the landing area ahead is levelled, and planks built as the
evaluation builds them (:func:`legged_jump.eval.scenarios.make_planks`, reaching back to where the descending feet
first meet their top) stand under a random subset of the planned touch-down feet, at a random height, either raised
above the take-off ground or with the take-off ground and the planks level and the rest of the landing lower (the
paper's start platform). Which feet: one of ``scenarios`` (the grid's names or custom ones such as ``FR/RL``), drawn
alike; the plank's place and height are drawn per pad, so no pad repeats a grid trial's exact layout.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from legged_jump.eval.scenarios import (
    PlankCfg,
    make_planks,
    parse_scenarios,
    planned_first_contact,
    planned_touchdown_feet,
)
from legged_jump.sim.terrain import PadLayout, Terrain

__all__ = ["with_landing_planks"]

def with_landing_planks(terrain: Terrain, reference, cfg, rng: np.random.Generator) -> Terrain:
    """``terrain`` with planks under the planned footholds of ``cfg.fraction`` of its pads (``cfg``: the task's
    ``terrain.landing_planks``; ``reference``: the planned jump, which says where the feet land).

    Raises:
        ValueError: a fraction outside [0, 1], a height range outside (0, 0.25] m or reversed, a negative margin.
    """
    lo_h, hi_h = (float(h) for h in cfg.heights)
    if not 0 <= cfg.fraction <= 1 or not 0 < lo_h <= hi_h <= 0.25 or not 0 <= cfg.lower_prob <= 1 or cfg.margin < 0:
        raise ValueError(f"terrain.landing_planks: fraction and lower_prob in [0, 1], heights [lo, hi] with "
                         f"0 < lo <= hi <= 0.25 m and margin >= 0 (got fraction {cfg.fraction}, heights "
                         f"{list(cfg.heights)}, lower_prob {cfg.lower_prob}, margin {cfg.margin})")
    feet = planned_touchdown_feet(reference)
    zone_lo = tuple(feet[:, :2].min(axis=0) - cfg.margin)
    zone_hi = tuple(feet[:, :2].max(axis=0) + cfg.margin)
    zone_lo = (max(zone_lo[0], terrain.pad_half_size[0] + terrain.spawn_jitter[0]), zone_lo[1])  # off the pad
    clear = terrain.clear_pads(zone_lo, zone_hi)  # a jittered neighbour pad may lie where this one's robots land
    count = min(int(round(cfg.fraction * len(terrain.spawn_xy))), len(clear))
    if count == 0:
        return terrain
    scenarios = parse_scenarios(list(cfg.scenarios))
    if any(not sc.groups for sc in scenarios):
        raise ValueError(f"terrain.landing_planks.scenarios must name feet to put planks under, got {list(cfg.scenarios)}")
    first_contact = lru_cache(maxsize=None)(lambda h: planned_first_contact(reference, h))
    layouts = []
    for pad in rng.choice(clear, size=count, replace=False):
        scenario = scenarios[rng.integers(len(scenarios))]
        height = round(float(rng.uniform(lo_h, hi_h)), 3)  # mm steps: the first contacts are computed once each
        ground = -height if rng.random() < cfg.lower_prob else 0.0
        offsets = rng.uniform(-cfg.jitter, cfg.jitter, (len(scenario.groups), 2))
        boxes = make_planks(scenario, height, feet, PlankCfg(), offsets=offsets, ground=ground,
                            first_contact=first_contact(height))
        layouts.append(PadLayout(pad=int(pad), zone_lo=zone_lo, zone_hi=zone_hi, ground=ground, boxes=tuple(boxes),
                                 jitter_scale=float(cfg.spawn_jitter_scale)))
    return terrain.with_layouts(layouts)


def main(argv: list[str] | None = None) -> str:
    """Print the landing classes at a task's planned footholds on its terrain, without and with landing planks."""
    import argparse

    from envs import task_registry
    from envs.base.jump_env import make_terrain
    from legged_jump.sim.landings import _table, landing_classes

    p = argparse.ArgumentParser(description="Landing classes on a task's terrain, without and with landing planks")
    p.add_argument("--task", default="a1_jump_rough")
    p.add_argument("--fraction", type=float, default=1.0, help="terrain.landing_planks.fraction of the second row")
    p.add_argument("--landings", type=int, default=5000)
    args = p.parse_args(argv)
    entry = task_registry.get(args.task)
    cfg = entry.task_cfg()
    reference = entry.reference_loader(cfg)
    feet = planned_touchdown_feet(reference)[:, :2]
    rows = {}
    for fraction in (0.0, args.fraction):
        cfg.terrain.landing_planks.fraction = fraction
        terrain = make_terrain(cfg, reference)
        label = f"{args.task}, landing planks {fraction:g} ({len(terrain.layouts)} of {len(terrain.spawn_xy)} pads)"
        rows[label] = landing_classes(terrain, feet, args.landings)
    text = _table(rows)
    print(text)
    return text


if __name__ == "__main__":
    main()
