"""What the robot's collision geoms cost against the rough terrain's heightfield (issue 24, item 3).

    python benchmarks/collision_geoms.py [--worlds 256] [--steps 200] [--rounds 4]

Raw ``mujoco.rollout`` (one thread) of standing robots spread over the rough training terrain, the same settled
states and controls for every variant, variants alternated in each round, CPU seconds (the median over rounds):

* ``mjcf``: the A1 as its MJCF defines it (calves as 16 x 16 x 200 mm boxes);
* ``capsule calves``: the calves as capsules of the same length and 8 mm radius;
* ``no limb contacts``: thighs and calves collide with nothing -- not a model to train on, the bound on what the
  limbs' collisions cost.

Why the calves: a calf's lower end sits 2 cm above the ground at the foot, so its bounding box reaches into the
heightfield cells under it on every step and MuJoCo tests it against each cell's prisms; the thighs stay clear of
the ground. A capsule was the candidate for a cheaper calf (its support function is simpler than a box's).
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np
from mujoco import rollout

from legged_jump.sim import Terrain, build_model

STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS


def _limbs(m: mujoco.MjModel, suffix: str) -> list[int]:
    return [g for g in range(m.ngeom) if (mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or "").endswith(suffix)]


def variant(terrain: Terrain, kind: str) -> mujoco.MjModel:
    """The rough-terrain model with the named change to the limbs' collision geoms."""
    m = build_model(terrain=terrain)
    if kind == "capsule calves":
        for g in _limbs(m, "_calf"):
            radius, half = float(m.geom_size[g, 0]), float(m.geom_size[g, 2])
            m.geom_type[g] = mujoco.mjtGeom.mjGEOM_CAPSULE
            m.geom_size[g] = [radius, half - radius, 0.0]
            m.geom_aabb[g, 3:] = [radius, radius, half]
            m.geom_rbound[g] = half
    elif kind == "no limb contacts":
        for g in _limbs(m, "_calf") + _limbs(m, "_thigh"):
            m.geom_contype[g] = m.geom_conaffinity[g] = 0
    return m


def settled_states(m: mujoco.MjModel, terrain: Terrain, n: int, seed: int, ctrl: np.ndarray) -> np.ndarray:
    """Home posture at random places on the terrain (feet on whatever blocks are there), settled for 0.5 s."""
    rng = np.random.default_rng(seed)
    half = np.array(terrain.size) / 2 - 1.0
    d = mujoco.MjData(m)
    states = np.zeros((n, mujoco.mj_stateSize(m, STATE)))
    for i in range(n):
        xy = rng.uniform(-half, half)
        feet = xy + np.array([[0.18, -0.13], [0.18, 0.13], [-0.18, -0.13], [-0.18, 0.13]])
        d.qpos[:] = m.key_qpos[0]
        d.qpos[:2] = xy
        d.qpos[2] += terrain.height_at(feet).max() + 0.005
        d.qvel[:] = 0
        mujoco.mj_getState(m, d, states[i], STATE)
    with rollout.Rollout(nthread=1) as pool:
        out, _ = pool.rollout(m, [mujoco.MjData(m)], states, ctrl[:, :100])
    return out[:, -1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--worlds", type=int, default=256)
    parser.add_argument("--steps", type=int, default=200, help="physics steps per timed rollout")
    parser.add_argument("--rounds", type=int, default=4)
    args = parser.parse_args()

    terrain = Terrain.discrete_obstacles(seed=0)
    kinds = ("mjcf", "capsule calves", "no limb contacts")
    models = {k: variant(terrain, k) for k in kinds}
    base = models["mjcf"]
    ctrl = np.tile(base.key_ctrl[0], (args.worlds, max(args.steps, 100), 1))
    states = settled_states(base, terrain, args.worlds, seed=1, ctrl=ctrl)
    cpu: dict[str, list[float]] = {k: [] for k in kinds}
    with rollout.Rollout(nthread=1) as pool:
        for _ in range(args.rounds):
            for k, m in models.items():
                start = time.process_time()
                pool.rollout(m, [mujoco.MjData(m)], states, ctrl[:, : args.steps])
                cpu[k].append(time.process_time() - start)
    ref = float(np.median(cpu["mjcf"]))
    steps = args.worlds * args.steps
    print(f"{args.worlds} standing robots on the rough terrain, {args.steps} physics steps, 1 thread, "
          f"median of {args.rounds} alternated rounds")
    print("| collision geoms | CPU [s] | µs per physics step | speed vs the MJCF |")
    print("|---|---:|---:|---:|")
    for k in kinds:
        t = float(np.median(cpu[k]))
        print(f"| {k} | {t:.2f} | {1e6 * t / steps:.1f} | {ref / t:.2f} |")


if __name__ == "__main__":
    main()
