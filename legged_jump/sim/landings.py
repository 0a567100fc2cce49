"""What a terrain puts under the planned footholds: landing classes counted over spawns drawn as the task draws them.

The landing grid of the paper tests planks under chosen feet (front pair, hind pair, one side, one foot); a policy
can only learn those landings if its training terrain shows them. :func:`landing_classes` draws spawns from a
:class:`~legged_jump.sim.terrain.Terrain` (``spawn_points``, as ``JumpEnv`` does at every reset), reads the ground
height under each planned touch-down foothold relative to the take-off pad, and counts each class of step at a few
thresholds::

    python -m legged_jump.sim.landings            # both generators of Table III, 5000 landings, 5 / 8 / 10 cm

Classes (not exclusive; feet in the project's order FR, FL, RR, RL; ``d`` the four heights minus take-off):
``level`` every foot within the threshold of the take-off height; ``front_pair`` / ``hind_pair`` the front (hind)
feet differ from the other pair by at least the threshold, while each pair agrees within it; ``one_side`` the same
for the right pair against the left; ``one_foot`` one foot differs from the other three, which agree; ``lower``
the mean foothold at least the threshold below take-off.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import numpy as np

from legged_jump.sim.terrain import Terrain

__all__ = ["CLASSES", "classify", "landing_classes"]

CLASSES = ("level", "front_pair", "hind_pair", "one_side", "one_foot", "lower")
_FRONT, _HIND, _RIGHT, _LEFT = [0, 1], [2, 3], [0, 2], [1, 3]


def _pair_step(d: np.ndarray, a: list[int], b: list[int], tol: float) -> np.ndarray:
    """Pair ``a`` against pair ``b``: each pair level within ``tol``, the two at least ``tol`` apart."""
    flat_a = np.ptp(d[:, a], axis=1) < tol
    flat_b = np.ptp(d[:, b], axis=1) < tol
    return flat_a & flat_b & (np.abs(d[:, a].mean(axis=1) - d[:, b].mean(axis=1)) >= tol)


def classify(d: np.ndarray, tol: float) -> dict[str, np.ndarray]:
    """Boolean masks (N,) of each landing class for foothold heights ``d`` (N, 4) relative to take-off."""
    d = np.asarray(d, dtype=float)
    if d.ndim != 2 or d.shape[1] != 4:
        raise ValueError(f"foothold heights must be (N, 4) in the order FR, FL, RR, RL, got {d.shape}")
    one_foot = np.zeros(len(d), dtype=bool)
    for i in range(4):
        rest = [j for j in range(4) if j != i]
        level_rest = np.ptp(d[:, rest], axis=1) < tol
        one_foot |= level_rest & (np.abs(d[:, i] - d[:, rest].mean(axis=1)) >= tol)
    front_vs_hind = _pair_step(d, _FRONT, _HIND, tol)
    front_high = d[:, _FRONT].mean(axis=1) > d[:, _HIND].mean(axis=1)
    return {
        "level": np.all(np.abs(d) < tol, axis=1),
        "front_pair": front_vs_hind & front_high,
        "hind_pair": front_vs_hind & ~front_high,
        "one_side": _pair_step(d, _RIGHT, _LEFT, tol),
        "one_foot": one_foot,
        "lower": d.mean(axis=1) <= -tol,
    }


def landing_classes(terrain: Terrain, footholds_xy: np.ndarray, n: int = 5000, seed: int = 0,
                    thresholds: Sequence[float] = (0.05, 0.08, 0.10)) -> dict[float, dict[str, float]]:
    """Share of ``n`` landings in each class, per threshold: spawns drawn by ``terrain.spawn_points`` (pad and
    offset, as every reset draws them), the footholds ``footholds_xy`` (4, 2) relative to the spawn."""
    footholds_xy = np.asarray(footholds_xy, dtype=float)
    if footholds_xy.shape != (4, 2):
        raise ValueError(f"footholds_xy must be (4, 2) (FR, FL, RR, RL), got {footholds_xy.shape}")
    spawn = terrain.spawn_points(n, np.random.default_rng(seed))
    feet = spawn[:, None, :2] + footholds_xy[None]
    d = terrain.height_at(feet) - spawn[:, 2:3]
    return {float(t): {name: float(mask.mean()) for name, mask in classify(d, t).items()} for t in thresholds}


def _table(rows: dict[str, dict[float, dict[str, float]]]) -> str:
    head = "| terrain | step | " + " | ".join(CLASSES) + " |"
    lines = [head, "|" + "---|" * (len(CLASSES) + 2)]
    for name, by_tol in rows.items():
        for tol, shares in by_tol.items():
            cells = " | ".join(f"{100 * shares[c]:.1f} %" for c in CLASSES)
            lines.append(f"| {name} | >= {100 * tol:.0f} cm | {cells} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> str:
    """Print the landing classes of both Table III generators as the rough tasks build them (a Markdown table)."""
    p = argparse.ArgumentParser(description="Landing classes at the planned footholds, per terrain generator")
    p.add_argument("--landings", type=int, default=5000)
    p.add_argument("--seed", type=int, default=0, help="the spawn draw (the terrain is the task's, seed_terrain 0)")
    p.add_argument("--distance", type=float, default=0.8, help="forward jump (m): the footholds are home + this")
    args = p.parse_args(argv)
    home = np.array([[0.1805, -0.131], [0.1805, 0.131], [-0.1805, -0.131], [-0.1805, 0.131]])
    footholds = home + [args.distance, 0.0]
    terrains = {
        "levels (legged_gym), new spawn every reset": Terrain.discrete_obstacles(seed=0, spawn_jitter=(0.1, 0.1)),
        "uniform U[0, h], pads on the 2 m grid (before)": Terrain.discrete_obstacles(seed=0, heights="uniform",
                                                                                        pad_jitter=0.0),
    }
    rows = {name: landing_classes(t, footholds, args.landings, args.seed) for name, t in terrains.items()}
    text = _table(rows)
    print(text)
    return text


if __name__ == "__main__":
    main()
