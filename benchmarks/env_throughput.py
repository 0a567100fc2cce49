"""Environment throughput: how close the batched backend gets to the physics limit, and what it beats.

For N worlds on flat or rough ground, three ways to advance every world by one policy step (``decimation``
physics steps, PD targets held):

  (a) raw ``mujoco.rollout`` on the same compiled model with constant controls: one long call, no outputs.
      Pure threaded physics, the limit of this machine.
  (b) ``MujocoBackend.step``: the same physics plus what a task reads (state tensors, contact flags and forces,
      substep torques, foot kinematics) and input validation.
  (a1) the same raw rollout on one thread: what one core does, which bounds b/c (see docs/benchmarks.md).
  (c) the peer a user would otherwise write: one ``MjData`` per world stepped from Python as Gymnasium's MuJoCo
      environments do (``ctrl``, ``mj_step(nstep=frame_skip)``, ``mj_rnePostConstraint``), then the observation
      arrays (qpos, qvel, sensordata) gathered into one batch.
  (w) ``WarpBackend.step`` (MuJoCo Warp) on ``--warp_device``, state left on that device, timed to a device
      synchronisation. On by default where CUDA is available; ``--warp_device cpu`` runs it on warp's CPU device
      (single-threaded kernels: use few worlds there).

All start from the same settled states with the same targets, and are called round-robin (one call each in turn)
so that other processes sharing the CPU slow them alike. The backend's rollout call is also timed inside its
step: "physics share of b" is the fraction of (b)'s time spent in the physics, a load-independent view of what
the backend adds. Throughput is reported in world-steps
per second (one world advanced by one policy step; multiply by ``decimation`` for physics steps).

    python benchmarks/env_throughput.py            # 1024 and 4096 worlds, flat and rough
    python benchmarks/env_throughput.py --quick    # shorter timing windows
    python benchmarks/env_throughput.py --warp_device cpu --worlds 16 --terrain flat   # (w) on warp's CPU device
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from collections.abc import Callable

import mujoco
import numpy as np
import torch
from mujoco import rollout as mj_rollout

from legged_jump.sim import MujocoBackend, Terrain, WarpBackend, build_model

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS.value


def initial_states(m: mujoco.MjModel, terrain: Terrain, n: int, seed: int) -> np.ndarray:
    """Home pose at random places: on rough ground anywhere (feet on uneven blocks), on flat ground at the origin."""
    rng = np.random.default_rng(seed)
    qpos = np.tile(m.key_qpos[0], (n, 1))
    if not terrain.is_flat:
        half = np.array(terrain.size) / 2 - 1.0
        xy = rng.uniform(-half, half, (n, 2))
        feet = xy[:, None, :] + np.array([[0.18, -0.13], [0.18, 0.13], [-0.18, -0.13], [-0.18, 0.13]])
        qpos[:, :2] = xy
        qpos[:, 2] += terrain.height_at(feet).max(axis=1) + 0.005
    return qpos


def measure(methods: dict[str, Callable[[], int]], seconds: float) -> dict[str, float]:
    """World-steps/s of each method, calling them round-robin until each has run ``seconds``.

    Interleaving call by call exposes every method to the same background load (other processes share these
    cores), so the ratios stay meaningful even when the absolute numbers move.
    """
    work = dict.fromkeys(methods, 0)
    spent = dict.fromkeys(methods, 0.0)
    while min(spent.values()) < seconds:
        for name, fn in methods.items():
            if spent[name] < seconds:
                start = time.perf_counter()
                work[name] += fn()
                spent[name] += time.perf_counter() - start
    return {name: work[name] / spent[name] for name in methods}


class TimedPool:
    """Wraps the backend's rollout pool to split each step into physics time and bookkeeping time."""

    def __init__(self, pool: mj_rollout.Rollout) -> None:
        self.pool, self.seconds = pool, 0.0

    def rollout(self, *args: object, **kwargs: object) -> object:
        start = time.perf_counter()
        out = self.pool.rollout(*args, **kwargs)
        self.seconds += time.perf_counter() - start
        return out

    def close(self) -> None:
        self.pool.close()


class RawRollout:
    """(a): the whole timing chunk in one rollout call, nothing recorded."""

    def __init__(self, m: mujoco.MjModel, qpos: np.ndarray, ctrl: np.ndarray, nthread: int, nstep: int) -> None:
        n = len(qpos)
        d = mujoco.MjData(m)
        self.state0 = np.zeros((n, mujoco.mj_stateSize(m, STATE_SPEC)))
        for i in range(n):
            d.qpos[:] = qpos[i]
            mujoco.mj_getState(m, d, self.state0[i], STATE_SPEC)
        self.models, self.datas = [m] * n, [mujoco.MjData(m) for _ in range(nthread)]
        self.pool = mj_rollout.Rollout(nthread=nthread if nthread > 1 else 0)
        self.control = np.ascontiguousarray(np.broadcast_to(ctrl, (n, nstep, m.nu)))
        self.n, self.nstep = n, nstep

    def __call__(self, decimation: int) -> int:
        self.pool.rollout(self.models, self.datas, self.state0, self.control, skip_checks=True, nstep=self.nstep,
                          control_spec=mujoco.mjtState.mjSTATE_CTRL.value)
        return self.n * self.nstep // decimation


class GymLoop:
    """(c): Gymnasium-style per-world stepping from Python, observations gathered into a batch."""

    def __init__(self, m: mujoco.MjModel, qpos: np.ndarray, ctrl: np.ndarray, decimation: int) -> None:
        self.m, self.decimation, self.ctrl = m, decimation, ctrl
        self.datas = []
        for q in qpos:
            d = mujoco.MjData(m)
            d.qpos[:] = q
            mujoco.mj_forward(m, d)
            self.datas.append(d)
        n = len(qpos)
        self.obs = np.zeros((n, m.nq + m.nv + m.nsensordata))

    def __call__(self) -> int:
        m, obs = self.m, self.obs
        for i, d in enumerate(self.datas):
            d.ctrl[:] = self.ctrl
            mujoco.mj_step(m, d, nstep=self.decimation)
            mujoco.mj_rnePostConstraint(m, d)
            obs[i] = np.concatenate((d.qpos, d.qvel, d.sensordata))
        torch.from_numpy(obs)
        return len(self.datas)


def bench_cell(terrain_name: str, n: int, args: argparse.Namespace) -> dict[str, float]:
    terrain = Terrain.flat() if terrain_name == "flat" else Terrain.discrete_obstacles(seed=0)
    m = build_model(terrain=terrain, kp=args.kp, kd=args.kd)
    qpos = initial_states(m, terrain, n, seed=1)
    ctrl = m.key_ctrl[0].copy()
    dec, nthread = args.decimation, args.nthread

    backend = MujocoBackend(m, num_worlds=n, decimation=dec, nthread=nthread)
    backend.reset(torch.arange(n), torch.tensor(qpos), torch.zeros(n, m.nv))
    targets = torch.tensor(ctrl, dtype=torch.float32).repeat(n, 1)
    for _ in range(args.warmup):  # let the robots settle so every method times standing contact, not free fall
        backend.step(targets)
    settled = backend.state.qpos.double().numpy().copy()
    raw = RawRollout(m, settled, ctrl, backend.nthread, nstep=dec * args.chunk)
    raw1 = RawRollout(m, settled, ctrl, 1, nstep=dec * args.chunk)
    gym = GymLoop(m, settled, ctrl, dec)
    backend.reset(torch.arange(n), torch.tensor(settled), torch.zeros(n, m.nv))

    timed = TimedPool(backend._pool)
    backend._pool = timed
    in_step = [0.0]

    def step_backend() -> int:
        start = time.perf_counter()
        with torch.inference_mode():
            backend.step(targets)
        in_step[0] += time.perf_counter() - start
        return n

    methods = {"a": lambda: raw(dec), "a1": lambda: raw1(dec), "b": step_backend, "c": gym}
    if args.warp_device:
        methods["w"] = warp_stepper(m, settled, ctrl, dec, args.warp_device)
    rates = measure(methods, args.seconds)
    rates["physics_share"] = timed.seconds / in_step[0]  # of the backend's step time, inside the rollout call
    backend.close()
    raw.pool.close()
    raw1.pool.close()
    return rates


def warp_stepper(m: mujoco.MjModel, qpos: np.ndarray, ctrl: np.ndarray, decimation: int,
                 device: str) -> Callable[[], int]:
    """(w): ``WarpBackend.step`` from the same settled states; one warm-up step compiles and captures the graph."""
    n = len(qpos)
    sim = WarpBackend(m, num_worlds=n, decimation=decimation, device=device)
    sim.reset(torch.arange(n, device=sim.device), torch.tensor(qpos, dtype=torch.float32, device=sim.device),
              torch.zeros(n, m.nv, device=sim.device))
    targets = torch.tensor(ctrl, dtype=torch.float32, device=sim.device).repeat(n, 1)
    sim.step(targets)
    sim.synchronize()

    def step() -> int:
        with torch.inference_mode():
            sim.step(targets)
        sim.synchronize()
        return n

    return step


def machine_line(nthread: int) -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (f"{cpu}; {cores} cores available, rollout threads {nthread}; load average {load:.2f}; "
            f"mujoco {mujoco.__version__}, torch {torch.__version__}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--worlds", type=int, nargs="+", default=[1024, 4096])
    parser.add_argument("--terrain", nargs="+", default=["flat", "rough"], choices=["flat", "rough"])
    parser.add_argument("--decimation", type=int, default=4)
    parser.add_argument("--nthread", type=int, default=None, help="rollout threads (default: one per core)")
    parser.add_argument("--kp", type=float, default=20.0)
    parser.add_argument("--kd", type=float, default=0.5)
    parser.add_argument("--seconds", type=float, default=4.0, help="timing budget per method and cell")
    parser.add_argument("--warmup", type=int, default=25, help="policy steps to settle before timing")
    parser.add_argument("--chunk", type=int, default=10, help="policy steps per raw-rollout call in (a)")
    parser.add_argument("--quick", action="store_true", help="short budgets (1 s per method, 10 warmup steps)")
    parser.add_argument("--warp_device", default="cuda" if torch.cuda.is_available() else None,
                        help="device of column (w), WarpBackend: cuda[:N] or cpu; 'none' leaves it out "
                             "(default: cuda where available, else none)")
    parser.add_argument("--contact", action="store_true",
                        help="contact-model table instead: backend speed and open-loop foot creep per cone/impratio")
    args = parser.parse_args()
    if args.quick:
        args.seconds, args.warmup, args.chunk = 1.0, 10, 4
    nthread = args.nthread or (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1)
    args.nthread = nthread
    if args.warp_device in ("none", ""):
        args.warp_device = None
    if args.contact:
        print(f"machine: {machine_line(nthread)}; decimation {args.decimation}, dt 0.005, kp {args.kp}, kd {args.kd}\n")
        contact_table(args)
        return
    print(f"machine: {machine_line(nthread)}")
    if args.warp_device:
        import mujoco_warp
        import warp

        print(f"(w): mujoco-warp {mujoco_warp.__version__}, warp-lang {warp.__version__} on {args.warp_device}")
    print(f"decimation {args.decimation}, dt 0.005, kp {args.kp}, kd {args.kd}; world-steps/s (x{args.decimation} "
          "for physics steps/s)\n")
    print("| terrain | worlds | (a) raw rollout | (a1) raw, 1 thread | (b) backend step | (c) per-world mj_step "
          "| b/a | b/c | physics share of b | load |" + (f" (w) warp on {args.warp_device} |" if args.warp_device else ""))
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|" + ("---:|" if args.warp_device else ""))
    for terrain_name in args.terrain:
        for n in args.worlds:
            r = bench_cell(terrain_name, n, args)
            print(f"| {terrain_name} | {n} | {r['a']:,.0f} | {r['a1']:,.0f} | {r['b']:,.0f} | {r['c']:,.0f} | "
                  f"{r['b'] / r['a']:.2f} | {r['b'] / r['c']:.1f} | {r['physics_share']:.3f} | "
                  f"{os.getloadavg()[0]:.1f} |" + (f" {r['w']:,.0f} |" if "w" in r else ""), flush=True)


CONTACT_MODELS = {"pyramidal": ("pyramidal", 1.0), "elliptic": ("elliptic", 1.0), "elliptic_i10": ("elliptic", 10.0)}


def contact_creep(cone: str, impratio: float, friction: float) -> dict[str, float]:
    """Open-loop replay of the shipped 0.8 m plan through the A1 task's control law (zero residual) with this
    contact model: the largest horizontal drift of a stance foot before lift-off (mm; it includes ~10 mm of the
    sphere rolling with the calf) and the worst touch-down foot error against the plan (cm)."""
    import envs  # noqa: F401
    from envs.a1.a1_jump_config import A1JumpFlatCfg
    from legged_jump.utils.task_registry import task_registry

    cfg = A1JumpFlatCfg()
    cfg.env.num_envs = 1
    cfg.observations.add_noise = False
    cfg.init_state.joint_noise = cfg.init_state.reference_init_prob = 0.0
    cfg.termination.max_base_pos_error = cfg.termination.max_tilt = 0.0
    cfg.termination.base_collision = False
    cfg.domain_rand.friction_range, cfg.domain_rand.num_friction_variants = [friction, friction], 1
    cfg.domain_rand.trigger_jitter = False
    cfg.trigger.time_range = [0.3, 0.3]
    cfg.sim.cone, cfg.sim.impratio, cfg.sim.nthread = cone, impratio, 1
    env, _ = task_registry.make_env("a1_jump_flat", env_cfg=cfg)
    ref = env.reference
    planned = ref.at(ref.t_touchdown)["foot_pos"][:, :2] + env.env_origins[0, :2].numpy()
    feet0 = env.state.foot_pos[0, :, :2].numpy().copy()
    creep, td, airborne = 0.0, np.full((4, 2), np.nan), False
    for _ in range(int((0.3 + ref.t_touchdown + 0.2) / env.step_dt)):
        env.step(torch.zeros(1, 12))
        c = env.state.foot_contact[0].numpy()
        xy = env.state.foot_pos[0, :, :2].numpy()
        if not airborne and c.all():
            creep = max(creep, float(np.max(np.linalg.norm(xy - feet0, axis=1))))
        airborne |= not c.any()
        if airborne:
            for f in np.flatnonzero(c & np.isnan(td[:, 0])):
                td[f] = xy[f]
    return {"creep_mm": 1e3 * creep, "foot_err_cm": 1e2 * float(np.nanmax(np.linalg.norm(td - planned, axis=1)))}


def contact_table(args: argparse.Namespace) -> None:
    """``--contact``: speed of ``MujocoBackend.step`` per contact model (round-robin, standing robots), and the
    open-loop replay's foot creep and touch-down error per model and friction."""
    print("| contact model | terrain | worlds | backend step [world-steps/s] | relative |")
    print("|---|---|---:|---:|---:|")
    for terrain_name in args.terrain:
        terrain = Terrain.flat() if terrain_name == "flat" else Terrain.discrete_obstacles(seed=0)
        for n in args.worlds:
            runs = {}
            for name, (cone, imp) in CONTACT_MODELS.items():
                m = build_model(terrain=terrain, kp=args.kp, kd=args.kd, cone=cone, impratio=imp)
                b = MujocoBackend(m, num_worlds=n, decimation=args.decimation, nthread=args.nthread)
                b.reset(torch.arange(n), torch.tensor(initial_states(m, terrain, n, seed=1)), torch.zeros(n, m.nv))
                tg = torch.tensor(m.key_ctrl[0], dtype=torch.float32).repeat(n, 1)
                for _ in range(args.warmup):
                    b.step(tg)
                runs[name] = [b, tg, 0.0, 0]
            end = time.perf_counter() + args.seconds * len(runs)
            while time.perf_counter() < end:
                for r in runs.values():
                    t0 = time.perf_counter()
                    r[0].step(r[1])
                    r[2] += time.perf_counter() - t0
                    r[3] += 1
            base = n * runs["pyramidal"][3] / runs["pyramidal"][2]
            for name, r in runs.items():
                rate = n * r[3] / r[2]
                print(f"| {name} | {terrain_name} | {n} | {rate:,.0f} | {rate / base:.2f} |", flush=True)
                r[0].close()
    print("\n| contact model | friction | stance foot drift [mm] | worst touch-down foot error [cm] |")
    print("|---|---:|---:|---:|")
    for name, (cone, imp) in CONTACT_MODELS.items():
        for mu in (0.6, 0.8, 1.0):
            r = contact_creep(cone, imp, mu)
            print(f"| {name} | {mu} | {r['creep_mm']:.1f} | {r['foot_err_cm']:.1f} |", flush=True)


if __name__ == "__main__":
    main()
