"""The GPU path checked without a GPU: host syncs in ``JumpEnv.step``, the mask (sync-free) reset path against the
index path, the device terrain queries, the launch sequence a CUDA graph would capture, and the rough task's
801 x 801 heightfield on warp's CPU device against the rollout backend.

Why without a GPU: none is lent to this project; what a GPU run depends on is made checkable on the CPU. A host sync
is counted as a call of a torch function that reads a tensor's values on the host (``item``, ``tolist``,
``__bool__``, ``nonzero``, bool-mask indexing, ``cpu`` ...): on a CUDA tensor each one waits for the device.
"""

from __future__ import annotations

import contextlib
from collections import Counter
from collections.abc import Iterator

import numpy as np
import pytest
import torch
from torch.overrides import TorchFunctionMode

import envs  # noqa: F401
from envs.a1.a1_jump_config import A1JumpFlatCfg, A1JumpRoughCfg
from legged_jump.sim.device_terrain import DeviceTerrain
from legged_jump.sim.terrain import Terrain
from legged_jump.sim.warp_backend import warp_available
from legged_jump.utils.task_registry import task_registry

_WARP = warp_available()
needs_warp = pytest.mark.skipif(_WARP is not None, reason=f"warp's CPU device is missing: {_WARP}")

#: Tensor methods / torch functions that read values on the host (on a CUDA tensor: a device sync each).
_SYNC_FUNCS = {"item", "tolist", "__bool__", "__int__", "__float__", "__index__", "nonzero", "argwhere", "numpy",
               "cpu", "masked_select", "unique", "unique_consecutive", "repeat_interleave", "equal", "allclose"}


class _SyncCounter(TorchFunctionMode):
    """Counts the torch calls that would wait for a GPU (by name), bool-mask indexing included."""

    def __init__(self) -> None:
        super().__init__()
        self.calls: Counter[str] = Counter()

    def __torch_function__(self, func, types, args=(), kwargs=None):  # noqa: ANN001 - torch's protocol
        kwargs = kwargs or {}
        name = getattr(func, "__name__", str(func))
        if name in _SYNC_FUNCS or (name == "where" and len(args) == 1):
            self.calls[name] += 1
        elif name in ("__getitem__", "__setitem__") and _has_bool_index(args[1] if len(args) > 1 else None):
            self.calls[f"{name}[bool mask]"] += 1
        elif name == "to" and any(str(a) == "cpu" for a in (*args[1:], kwargs.get("device"))) and \
                args[0].device.type != "cpu":
            self.calls["to(cpu)"] += 1
        return func(*args, **kwargs)


def _has_bool_index(index: object) -> bool:
    items = index if isinstance(index, tuple) else (index,)
    return any(isinstance(i, torch.Tensor) and i.dtype == torch.bool for i in items)


@contextlib.contextmanager
def count_host_syncs() -> Iterator[Counter[str]]:
    """``with count_host_syncs() as calls:`` ... ``calls`` then holds each host-reading call's count."""
    mode = _SyncCounter()
    with mode:
        yield mode.calls


def test_the_counter_sees_the_usual_syncs() -> None:
    x = torch.arange(4.0)
    with count_host_syncs() as calls:
        _ = bool((x > 1).any()), x.sum().item(), x.nonzero(), x[x > 1], x.tolist()
        x[x > 2] = 0.0
        _ = torch.where(x > 0, x, 0.0), x.masked_fill(x > 0, 1.0)  # not syncs
    assert calls == Counter({"__bool__": 1, "item": 1, "nonzero": 1, "__getitem__[bool mask]": 1, "tolist": 1,
                             "__setitem__[bool mask]": 1})


def _make(cfg, backend: str = "mujoco", sync_free: bool = False):
    cfg.sim.backend, cfg.sim.nthread = backend, 1
    env, _ = task_registry.make_env("a1_jump_flat" if cfg.terrain.kind == "flat" else "a1_jump_rough", env_cfg=cfg)
    env.sync_free = sync_free
    if backend == "warp":
        env.sim.sync_free = sync_free
        env.sim.check_interval = 10**9  # the overflow check (one read per check_interval steps) is not per step
    return env


def _deterministic(cfg):
    """No draw anywhere in a reset: the index and the mask path must then give the same numbers."""
    cfg.observations.add_noise = False
    cfg.init_state.joint_noise = 0.0
    cfg.init_state.reference_init_prob = cfg.init_state.landing_init_prob = 0.0
    cfg.domain_rand.randomize_friction = False
    cfg.domain_rand.trigger_jitter = False
    return cfg


def _end_some(env, step: int) -> None:
    """Make a few worlds time out at the next step (a different subset each time)."""
    ids = torch.arange(step % 3, env.num_envs, 3)
    env.episode_length_buf[ids] = env.max_episode_length - 1


def test_mask_reset_path_matches_index_path() -> None:
    """With no random draw in a reset, ``_reset_where`` leaves every buffer, observation, reward and episode log
    where ``_reset_idx`` leaves it (rollout backend, 6 worlds, resets of changing subsets and steps with none)."""
    envs_ = [_make(_deterministic(_small(A1JumpFlatCfg(), 6)), sync_free=flag) for flag in (False, True)]
    gen = torch.Generator().manual_seed(0)
    n = envs_[0].num_envs
    for step in range(12):
        actions = torch.randn(n, 12, generator=gen) * 0.3
        if step % 4 == 1:
            for e in envs_:
                _end_some(e, step)
        out = [e.step(actions) for e in envs_]
        (obs_a, rew_a, done_a, ex_a), (obs_b, rew_b, done_b, ex_b) = out
        torch.testing.assert_close(obs_b["policy"], obs_a["policy"], rtol=0, atol=0)
        torch.testing.assert_close(obs_b["privileged"], obs_a["privileged"], rtol=0, atol=0)
        torch.testing.assert_close(rew_b, rew_a, rtol=0, atol=0)
        assert torch.equal(done_a, done_b)
        a, b = envs_
        for name in ("episode_length_buf", "trigger_step", "ref_step", "env_origins", "actions", "last_actions"):
            assert torch.equal(getattr(a, name), getattr(b, name)), name
        if step > 1:  # the mask path logs zeros before the first end; the index path nothing
            assert ex_a["episode"].keys() == ex_b["episode"].keys()
            for key, value in ex_a["episode"].items():
                torch.testing.assert_close(ex_b["episode"][key], value, rtol=1e-6, atol=1e-7, msg=key)


def _small(cfg, n: int):
    cfg.env.num_envs = n
    return cfg


def test_mask_reset_draws_fall_where_the_index_path_draws() -> None:
    """With every draw on (friction bank, trigger jitter, joint noise, reference and landing starts, observation
    noise), the mask path's resets stay inside what the index path draws from and leave the other worlds as they
    were; rough terrain: new spawns on pads, the ground under the footholds as the numpy terrain says."""
    cfg = A1JumpRoughCfg()
    cfg.env.num_envs = 64
    cfg.init_state.reference_init_prob = 0.5
    env = _make(cfg, sync_free=True)
    lo, hi = (int(round(t / env.step_dt)) for t in cfg.trigger.time_range)
    for step in range(3):
        before = {k: getattr(env, k).clone() for k in ("env_origins", "trigger_step", "friction", "foothold_height")}
        ended = torch.zeros(env.num_envs, dtype=torch.bool)
        ended[step::2] = True
        env.reset_buf[:] = ended
        env._reset_where(env.reset_buf)
        kept = ~ended
        for k, v in before.items():
            assert torch.equal(getattr(env, k)[kept], v[kept]), k
        assert torch.equal(env.episode_length_buf[ended], torch.zeros(int(ended.sum()), dtype=torch.long))
        on_plan = env.trigger_step[ended] < 0
        assert 0 < int(on_plan.sum()) < int(ended.sum())  # some start on the plan, some standing
        assert torch.equal(env.ref_step[ended][on_plan], -env.trigger_step[ended][on_plan])
        standing = env.trigger_step[ended][~on_plan]
        assert int(standing.min()) >= lo and int(standing.max()) <= hi
        mu = torch.as_tensor(env.frictions, dtype=torch.float)[torch.as_tensor(env.sim.model_index).long()]
        torch.testing.assert_close(env.friction, mu)  # the backend's variant is the one the env records
        origins = env.env_origins[ended].double().numpy()
        pads = env.terrain.spawn_xy
        off = np.abs(origins[:, None, :2] - pads[None]).min(axis=1)
        assert (off <= np.asarray(env.terrain.spawn_jitter) + 1e-5).all()
        np.testing.assert_allclose(origins[:, 2], env.terrain.height_at(origins[:, :2]), atol=1e-6)
        feet = env.env_origins[ended, None, :2].numpy() + env.ref_touchdown_feet_xy.numpy()[None]
        expect = env.terrain.height_at(feet) - env.env_origins[ended, None, 2].numpy()
        np.testing.assert_allclose(env.foothold_height[ended].numpy(), expect, atol=1e-6)
    # the state the backend now holds is the start the env chose: on the plan where triggered negatively
    k = env.ref_step[ended][on_plan]
    torch.testing.assert_close(env.state.joint_pos[ended][on_plan], env.ref_joint_pos[k], atol=1e-5, rtol=0)


def test_device_terrain_answers_as_the_numpy_terrain() -> None:
    terrain = Terrain.discrete_obstacles(seed=2, size=(12.0, 12.0), num_obstacles=200, platform_size=2.0,
                                         spawn_jitter=(0.1, 0.05), levels=3)
    dev = DeviceTerrain(terrain, "cpu")
    xy = np.random.default_rng(0).uniform(-6.5, 6.5, (2000, 2))
    np.testing.assert_allclose(dev.height_at(torch.as_tensor(xy)).numpy(), terrain.height_at(xy), rtol=0, atol=1e-12)
    gen = torch.Generator().manual_seed(1)
    levels = torch.arange(600) % 3
    pts = dev.spawn_points(600, gen, levels).numpy()
    dist = np.abs(pts[:, None, :2] - terrain.spawn_xy[None])
    pad = np.argmin(dist.max(axis=-1), axis=1)
    assert (dist[np.arange(600), pad] <= np.asarray(terrain.spawn_jitter) + 1e-9).all()  # on a widened pad
    np.testing.assert_array_equal(terrain.pad_level[pad], levels.numpy())  # of the world's band
    np.testing.assert_allclose(pts[:, 2], terrain.height_at(pts[:, :2]), atol=1e-12)
    assert len(np.unique(pad)) > len(terrain.spawn_xy) // 2  # spread over the pads


@needs_warp
def test_env_step_makes_no_host_sync_on_the_mask_path() -> None:
    """``JumpEnv.step`` on warp's CPU device with ``sync_free`` (the GPU setting): no host read in steps without
    a reset nor in steps with resets; the index path (the CPU's) reads the ended worlds' ids every step."""
    counts = {}
    for flag in (False, True):
        env = _make(_small(A1JumpFlatCfg(), 4), backend="warp", sync_free=flag)
        env.sim._run("step")  # compile/load outside the counted region
        actions = torch.zeros(env.num_envs, 12)
        quiet, with_resets = Counter(), Counter()
        with torch.inference_mode():
            for step in range(6):
                resets = step % 2 == 1
                if resets:
                    _end_some(env, step)
                with count_host_syncs() as calls:
                    _, _, done, _ = env.step(actions)
                (with_resets if resets else quiet).update(calls)
                if resets:
                    assert done.any()
        counts[flag] = (quiet, with_resets)
    assert counts[True] == (Counter(), Counter()), counts[True]
    quiet, with_resets = counts[False]
    assert quiet["nonzero"] == 3 and with_resets["nonzero"] >= 3, counts[False]  # the index path: >= 1 per step


@needs_warp
def test_captured_sequences_replay_the_same_launches() -> None:
    """What a CUDA graph records must not change between calls: every kernel launch of ``step`` and of the mask
    reset takes the same kernels, sizes, arrays (by address) and scalars on every call, whatever the mask, the
    targets and the reset rows (they travel in preallocated device arrays). Checked by recording the launches of
    two calls each on warp's CPU device, where graph capture itself is not available. (mujoco-warp's own
    temporaries are compared by shape: under capture they are allocated from the graph's memory pool; its solver
    loop, ``wp.capture_while``, by its condition array: its iterations are data-dependent, a conditional node in
    a graph.)"""
    import warp as wp

    cfg = A1JumpFlatCfg()
    cfg.env.num_envs = 3
    env = _make(cfg, backend="warp", sync_free=True)
    sim = env.sim
    log: list[tuple] = []
    real_launch = wp.launch
    owned = {a.ptr for holder in (sim._d, sim._m, sim) for a in vars(holder).values() if isinstance(a, wp.array)}
    owned |= {a.ptr for a in sim._out.values()}

    def key(v: object) -> object:  # the backend's arrays by address; mujoco-warp's temporaries by shape
        if isinstance(v, wp.array):
            return ("array", v.ptr if v.ptr in owned else "temporary", v.shape)
        return ("value", repr(v))

    depth = [0]  # inside a captured loop or branch: its launches depend on data, as a graph's conditional node does

    def recording_launch(kernel, dim=None, inputs=(), outputs=(), *args, **kwargs):  # noqa: ANN001
        if depth[0] == 0:
            log.append((getattr(kernel, "key", kernel), str(dim), tuple(key(v) for v in (*inputs, *outputs))))
        return real_launch(kernel, dim, inputs, outputs, *args, **kwargs)

    def conditional(real):  # noqa: ANN001, ANN202
        def run(cond, *args, **kwargs):  # noqa: ANN001, ANN202
            body = kwargs.get("while_body", kwargs.get("on_true", args[0] if args else None))
            log.append((real.__name__, getattr(body, "__name__", str(body)), key(cond)))
            depth[0] += 1
            try:
                return real(cond, *args, **kwargs)
            finally:
                depth[0] -= 1
        return run

    patched = {"launch": recording_launch, "capture_while": conditional(wp.capture_while),
               "capture_if": conditional(wp.capture_if)}
    originals = {name: getattr(wp, name) for name in patched}

    def record(fn) -> list[tuple]:  # noqa: ANN001
        log.clear()
        for name, f in patched.items():
            setattr(wp, name, f)
        try:
            fn()
        finally:
            for name, f in originals.items():
                setattr(wp, name, f)
        return list(log)

    t1 = env._joint_targets()
    first = record(lambda: sim.step(t1))
    second = record(lambda: sim.step(t1 + 0.1))
    assert first and first == second
    assert sum(a[1] != "temporary" for _, _, args in first for a in args if a[0] == "array") > 100  # owned arrays
    q, v = env.state.qpos.clone(), env.state.qvel.clone()
    r1 = record(lambda: sim.reset_where(torch.tensor([True, False, True]), q, v))
    r2 = record(lambda: sim.reset_where(torch.tensor([False, False, False]), q + 0.01, v))
    assert r1 and r1 == r2


@needs_warp
@pytest.mark.slow
def test_rough_task_on_warp_cpu_matches_rollout() -> None:
    """``a1_jump_rough`` as it trains (the 801 x 801 obstacle heightfield, its pads, friction bank, critic
    footholds) on warp's CPU device against the rollout backend: the plan replayed open loop from the trigger to
    past lift-off, through ``JumpEnv`` on both, and one reset through each one's path (warp: the mask path)."""
    run = {}
    for backend in ("mujoco", "warp"):
        cfg = A1JumpRoughCfg()
        cfg.env.num_envs = 2
        cfg.observations.add_noise = False
        cfg.init_state.reference_init_prob = cfg.init_state.landing_init_prob = 0.0
        cfg.trigger.time_range = [0.1, 0.1]
        cfg.init_state.joint_noise = 0.0  # the two reset paths draw differently; the reset world must start at home
        env = _make(cfg, backend=backend, sync_free=backend == "warp")
        assert env.terrain.heights.shape == (801, 801)
        trace, rewards = [], []
        with torch.inference_mode():
            for _ in range(5 + int(env.reference.t_takeoff / env.step_dt) + 2):
                _, rew, done, _ = env.step(torch.zeros(env.num_envs, 12))
                assert not done.any()
                trace.append(torch.cat([env.state.base_pos, env.state.joint_pos, env.state.foot_pos.flatten(1)], -1))
                rewards.append(rew.clone())
            mu = env.friction.clone()  # the first draw; the reset below draws world 0's anew, each path its own way
            env.episode_length_buf[0] = env.max_episode_length - 1
            env.step(torch.zeros(env.num_envs, 12))
            start = torch.cat([env.state.base_pos[0] - env.env_origins[0], env.state.joint_pos[0]])
            assert float(env.friction[1]) == float(mu[1])  # the world that did not end keeps its ground
            assert min(abs(float(env.friction[0]) - float(v)) for v in env.frictions) < 1e-6  # one of the bank's
        run[backend] = (torch.stack(trace), torch.stack(rewards), mu, start)
        if backend == "warp":
            env.sim.check_overflow(raise_error=True)  # the heightfield's contacts fit the default buffers
    (ct, cr, cmu, cs), (wt, wr, wmu, ws) = run["mujoco"], run["warp"]
    torch.testing.assert_close(wmu, cmu)
    err = (wt - ct).abs()
    # looser than the flat test's 1e-4 m: the pads lie up to 18 m from the origin, where float32 resolves 2e-6 m,
    # and the push amplifies it (measured: 5e-7 m at the first step, 3.4e-4 m within the first 10 steps of one
    # world's push, 1.5e-3 m two steps past lift-off); a wrong ground height or collision would put the feet
    # centimetres off at once
    assert float(err[:10, :, :3].max()) < 1e-3, float(err[:10, :, :3].max())  # on the pad, into the push
    assert float(err[..., :3].max()) < 5e-3, float(err[..., :3].max())
    assert float(err[..., 3:15].max()) < 5e-2, float(err[..., 3:15].max())
    # the feet swing in flight: 0.04 rad of joint difference at 0.2-0.4 m from the hip (measured 1.2e-2 m, with the
    # trunk within 1.5e-3 m)
    assert float(err[..., 15:].max()) < 2e-2, float(err[..., 15:].max())
    assert float((wr - cr).abs().max()) < 5e-2, float((wr - cr).abs().max())
    torch.testing.assert_close(ws, cs, atol=2e-3, rtol=0)  # the reset world stands at home on its new pad


@needs_warp
@pytest.mark.slow
def test_gpu_train_script_on_warp_cpu(tmp_path) -> None:
    """``benchmarks/gpu_train.py`` end to end on warp's CPU device: train.py on a1_jump_rough for a short wall time,
    stopped by SIGTERM, leaves steps/s, curves and the last checkpoint in one folder."""
    import json
    import subprocess
    import sys

    from legged_jump import ROOT_DIR

    out = tmp_path / "run"
    cmd = [sys.executable, str(ROOT_DIR / "benchmarks" / "gpu_train.py"), "--out", str(out), "--device", "cpu",
           "--num_envs", "4", "--wall_s", "90", "--", "--threads", "1"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["iterations"] >= 2 and summary["env_steps_per_s"] > 0, summary
    assert (out / summary["checkpoint"]).is_file() and (out / "curves.png").is_file() and (out / "train.log").is_file()
