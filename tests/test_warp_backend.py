"""The MuJoCo Warp backend on warp's CPU device against the rollout backend (the reference implementation).

Both backends take the same compiled model, so any difference is float32 (warp) against float64 (MuJoCo C) plus
solver round-off: measured here, trunk positions agree to ~1e-7 m after 1 s of standing and through the shipped
plan's push. The tolerances below are far looser (1e-4 m, 1e-3 rad, 0.05 N) so that other warp versions and
compilers pass; a wrong sensor column, frame or sign would miss them by orders of magnitude.
A few worlds and short horizons keep this quick; the first run compiles warp's kernels (~50 s, cached in
~/.cache/warp afterwards).
"""

from __future__ import annotations

import copy

import mujoco
import numpy as np
import pytest
import torch

from legged_jump import ROOT_DIR
from legged_jump.sim import Box, MujocoBackend, Terrain, build_model, friction_bank
from legged_jump.sim.warp_backend import WarpBackend, warp_available, warp_device

_REASON = warp_available()
pytestmark = pytest.mark.skipif(_REASON is not None, reason=f"warp's CPU device is missing: {_REASON}")

SHIPPED_REFERENCE = ROOT_DIR / "resources" / "policies" / "a1_jump_flat" / "reference.npz"
FIELDS = ("base_pos", "base_quat", "base_lin_vel", "base_ang_vel", "joint_pos", "joint_vel", "foot_pos")


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return build_model(kp=20.0, kd=0.8)


def _home(m: mujoco.MjModel, n: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home")
    qpos = torch.tensor(np.tile(m.key_qpos[key], (n, 1)), dtype=torch.float32)
    return qpos, torch.zeros(n, m.nv), qpos[:, 7:].clone()


def _pair(models, n: int) -> tuple[WarpBackend, MujocoBackend]:
    return WarpBackend(models, num_worlds=n), MujocoBackend(models, num_worlds=n, nthread=1)


def _max_err(a: WarpBackend, b: MujocoBackend, name: str) -> float:
    return float((getattr(a.state, name).double() - getattr(b.state, name).double()).abs().max())


def test_device_mapping_and_bad_inputs(model: mujoco.MjModel) -> None:
    assert warp_device("cpu") == "cpu" and warp_device("cuda:1") == "cuda:1"
    with pytest.raises(ValueError, match="cpu' or 'cuda"):
        warp_device("mps")
    sim = WarpBackend(model, num_worlds=2)
    assert sim.state.base_pos.device.type == "cpu" and sim.state.foot_contact.dtype == torch.bool
    with pytest.raises(ValueError, match="targets must have shape"):
        sim.step(torch.zeros(2, 11))
    with pytest.raises(ValueError, match="NaN"):
        sim.step(torch.full((2, 12), float("nan")))
    with pytest.raises(ValueError, match="duplicates"):
        sim.reset(torch.tensor([1, 1]), torch.zeros(2, 19), torch.zeros(2, 18))
    with pytest.raises(ValueError, match=r"lie in \[0, 2\)"):
        sim.set_model_index(torch.tensor([2]), torch.tensor([0]))
    with pytest.raises(ValueError, match="model index"):
        sim.set_model_index(torch.tensor([0]), torch.tensor([1]))
    with pytest.raises(ValueError, match="unknown body"):
        sim.set_external_wrench("tail", torch.zeros(2, 6))
    with pytest.raises(ValueError, match="float32"):
        WarpBackend(model, num_worlds=1, dtype=torch.float64)
    with pytest.raises(ValueError, match="CUDA graphs"):
        WarpBackend(model, num_worlds=1, graph=True)
    with pytest.raises(ValueError, match="on_overflow"):
        WarpBackend(model, num_worlds=1, on_overflow="ignore")
    other = copy.copy(model)  # MjModel copies are deep
    other.geom_condim[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "terrain")] = 1
    with pytest.raises(ValueError, match="differs from model 0 in 'geom_condim', which MuJoCo Warp shares"):
        WarpBackend([model, other], num_worlds=1)


def test_standing_one_second_matches_rollout(model: mujoco.MjModel) -> None:
    """Home pose held by the PD for 1 s (50 policy steps): states, contacts, forces and torques agree."""
    n = 3
    warp_sim, cpu_sim = _pair(model, n)
    for name in FIELDS + ("foot_force",):  # after construction both sit in the home keyframe, forward-evaluated
        assert _max_err(warp_sim, cpu_sim, name) < 1e-3, name
    _, _, ctrl = _home(model, n)
    worst = dict.fromkeys(FIELDS + ("foot_force", "joint_torque", "substep_joint_torque"), 0.0)
    for _ in range(50):
        warp_sim.step(ctrl)
        cpu_sim.step(ctrl)
        for name in worst:
            worst[name] = max(worst[name], _max_err(warp_sim, cpu_sim, name))
        assert torch.equal(warp_sim.state.foot_contact, cpu_sim.state.foot_contact)
        assert torch.equal(warp_sim.state.trunk_contact, cpu_sim.state.trunk_contact)
        assert torch.equal(warp_sim.state.leg_contact, cpu_sim.state.leg_contact)
    assert warp_sim.state.foot_contact.all() and not warp_sim.state.trunk_contact.any()
    for name in ("base_pos", "joint_pos", "foot_pos"):
        assert worst[name] < 1e-4, (name, worst[name])
    for name in ("base_lin_vel", "base_ang_vel", "joint_vel"):
        assert worst[name] < 1e-3, (name, worst[name])
    assert worst["foot_force"] < 0.05 and worst["joint_torque"] < 0.01 and worst["substep_joint_torque"] < 0.01
    # the feet carry the robot: vertical contact forces sum to its weight
    weight = mujoco.mj_getTotalmass(model) * 9.81
    np.testing.assert_allclose(warp_sim.state.foot_force[..., 2].sum(-1).numpy(), weight, rtol=0.1)  # settling


def test_open_loop_push_of_the_shipped_plan_matches_rollout() -> None:
    """The residual A1 task with zero actions replays the shipped plan open loop (targets, torque and speed
    feedforward through the PD) on a friction bank: from the trigger through the crouch and the push to lift-off
    (0.4 s after the trigger) the two agree, end to end through JumpEnv."""
    import envs  # noqa: F401
    from envs.a1.a1_jump_config import A1JumpFlatCfg
    from legged_jump.planning import JumpReference
    from legged_jump.utils.task_registry import task_registry

    reference = JumpReference.load(SHIPPED_REFERENCE)
    run = {}
    for backend in ("mujoco", "warp"):
        cfg = A1JumpFlatCfg()
        cfg.env.num_envs = 4
        cfg.sim.backend, cfg.sim.nthread = backend, 1
        cfg.observations.add_noise = False
        cfg.init_state.reference_init_prob = 0.0
        cfg.trigger.time_range = [0.1, 0.1]  # trigger at step 5; lift-off t_takeoff later (0.49 s: step 30)
        env, _ = task_registry.make_env("a1_jump_flat", env_cfg=cfg, reference=reference)
        assert type(env.sim).__name__ == {"mujoco": "MujocoBackend", "warp": "WarpBackend"}[backend]
        trace, rewards = [], []
        with torch.inference_mode():
            for _ in range(5 + int(reference.t_takeoff / env.step_dt)):
                _, rew, done, _ = env.step(torch.zeros(env.num_envs, 12))
                assert not done.any()
                trace.append(torch.cat([env.state.base_pos, env.state.joint_pos, env.state.base_lin_vel], dim=-1))
                rewards.append(rew.clone())
        run[backend] = (torch.stack(trace), torch.stack(rewards), env.friction.clone())
    (cpu_trace, cpu_rew, cpu_mu), (warp_trace, warp_rew, warp_mu) = run["mujoco"], run["warp"]
    torch.testing.assert_close(warp_mu, cpu_mu)  # the same bank entries were drawn
    assert len(set(cpu_mu.tolist())) > 1, "the test should cover several friction variants"
    assert float(cpu_trace[-1, :, -3].min()) > 1.0 and float(cpu_trace[-1, :, -1].min()) > 1.0, "no push"
    err = (warp_trace - cpu_trace).abs()
    assert float(err[..., :3].max()) < 1e-4, float(err[..., :3].max())  # trunk position, m
    assert float(err[..., 3:15].max()) < 1e-3, float(err[..., 3:15].max())  # joint angles, rad
    assert float(err[..., 15:].max()) < 1e-2, float(err[..., 15:].max())  # trunk velocity, m/s
    assert float((warp_rew - cpu_rew).abs().max()) < 1e-3


def test_subset_reset_leaves_other_worlds_untouched(model: mujoco.MjModel) -> None:
    """Resetting world 1 mid-run: worlds 0 and 2 continue exactly as in an undisturbed run; world 1 restarts at
    the given state with zero torques, contact flags of that state, and the same state as the rollout's reset."""
    n = 3
    qpos, qvel, ctrl = _home(model, n)
    ctrl = ctrl + 0.2 * torch.sin(torch.arange(12.0))  # a move, so that the worlds are somewhere else at the reset
    undisturbed, sim = WarpBackend(model, num_worlds=n), WarpBackend(model, num_worlds=n)
    cpu = MujocoBackend(model, num_worlds=n, nthread=1)
    for _ in range(5):
        for s in (undisturbed, sim, cpu):
            s.step(ctrl)
    q1 = qpos[1:2].clone()
    q1[0, 2] = 0.35  # in the air: no contact
    for s in (sim, cpu):
        s.reset(torch.tensor([1]), q1, qvel[1:2])
    assert not sim.state.foot_contact[1].any() and sim.state.foot_contact[[0, 2]].any()
    assert torch.equal(sim.state.foot_contact, cpu.state.foot_contact)
    assert float(sim.state.joint_torque[1].abs().max()) == 0.0
    assert float(sim.state.substep_joint_torque[1].abs().max()) == 0.0
    for name in FIELDS:
        assert _max_err(sim, cpu, name) < 1e-4, name
    for _ in range(5):
        for s in (undisturbed, sim, cpu):
            s.step(ctrl)
    for name in FIELDS + ("foot_force", "joint_torque"):
        keep = [0, 2]
        torch.testing.assert_close(getattr(sim.state, name)[keep], getattr(undisturbed.state, name)[keep],
                                   rtol=0, atol=0)
    assert _max_err(sim, cpu, "base_pos") < 1e-4 and _max_err(sim, cpu, "joint_pos") < 1e-3


def test_contact_flags_of_trunk_and_legs(model: mujoco.MjModel) -> None:
    """A robot dropped upside down touches the floor with the trunk: the warp backend raises the same flags."""
    n = 2
    warp_sim, cpu_sim = _pair(model, n)
    qpos, qvel, ctrl = _home(model, n)
    qpos[:, 2] = 0.08
    qpos[:, 3:7] = torch.tensor([0.0, 1.0, 0.0, 0.0])  # rolled by pi: legs up, trunk on the floor
    qpos[1, 2] = 0.5  # world 1 falls from higher up
    for s in (warp_sim, cpu_sim):
        s.reset(torch.arange(n), qpos, qvel)
    seen = torch.zeros(n, dtype=torch.bool)
    for _ in range(25):
        for s in (warp_sim, cpu_sim):
            s.step(ctrl)
        assert torch.equal(warp_sim.state.trunk_contact, cpu_sim.state.trunk_contact)
        assert torch.equal(warp_sim.state.foot_contact, cpu_sim.state.foot_contact)
        seen |= warp_sim.state.trunk_contact
    assert seen.all()


def test_friction_bank_per_world(model: mujoco.MjModel) -> None:
    """Two worlds sliding on ice (mu 0.2) and rubber (mu 1.0): each world uses its own bank entry, as the rollout."""
    bank = friction_bank(model, [0.2, 1.0])
    warp_sim, cpu_sim = _pair(bank, 2)
    qpos, qvel, ctrl = _home(model, 2)
    qpos[:, 2], qvel[:, 0] = 0.252, 1.0
    for s in (warp_sim, cpu_sim):
        s.set_model_index(torch.tensor([0, 1]), torch.tensor([0, 1]))
        s.reset(torch.arange(2), qpos, qvel)
    for _ in range(25):
        warp_sim.step(ctrl)
        cpu_sim.step(ctrl)
    assert warp_sim.state.base_pos[0, 0] > 0.15 > 0.1 > warp_sim.state.base_pos[1, 0].abs()
    assert _max_err(warp_sim, cpu_sim, "base_pos") < 2e-3
    assert torch.equal(warp_sim.model_index, torch.tensor([0, 1]))


def test_scene_variants_place_their_boxes_per_world() -> None:
    """One scene per world, as the evaluation builds them: a box under the robot in world 0, parked far away in
    world 1 (variants differ in box position and size, which MuJoCo Warp fixes once for static geoms). Dropped from
    0.5 m, robot 0 lands on its box and robot 1 on the floor, in both backends alike."""
    under = build_model(boxes=[Box(pos=(0.0, 0.0, 0.05), size=(0.4, 0.3, 0.05))], kp=20.0, kd=0.8)
    parked = build_model(boxes=[Box(pos=(50.0, 50.0, -1.0), size=(0.01, 0.01, 0.01))], kp=20.0, kd=0.8)
    warp_sim, cpu_sim = _pair([parked, under], 2)  # model 0 (the one warp is built from) has no box in reach
    qpos, qvel, ctrl = _home(under, 2)
    qpos[:, 2] = 0.5
    for s in (warp_sim, cpu_sim):
        s.set_model_index(torch.arange(2), torch.tensor([1, 0]))
        s.reset(torch.arange(2), qpos, qvel)
    for _ in range(40):
        warp_sim.step(ctrl)
        cpu_sim.step(ctrl)
    z = warp_sim.state.base_pos[:, 2]
    assert float(z[0] - z[1]) == pytest.approx(0.1, abs=0.01)  # standing on the 10 cm box, and on the floor
    assert warp_sim.state.foot_contact.all()
    assert _max_err(warp_sim, cpu_sim, "base_pos") < 1e-3


def test_external_wrench_lifts_one_world_and_survives_resets(model: mujoco.MjModel) -> None:
    qpos, qvel, ctrl = _home(model, 2)
    sim = WarpBackend(model, num_worlds=2)
    wrench = torch.zeros(2, 6)
    wrench[0, 2] = 2.0 * mujoco.mj_getTotalmass(model) * 9.81
    sim.set_external_wrench("trunk", wrench)
    for _ in range(10):
        sim.step(ctrl)
    assert sim.state.base_pos[0, 2] > 0.3 and sim.state.base_pos[1, 2] < 0.275
    sim.reset(torch.arange(2), qpos, qvel)  # the band is persistent: a reset does not remove it
    for _ in range(10):
        sim.step(ctrl)
    assert sim.state.base_pos[0, 2] > 0.3
    sim.set_external_wrench("trunk", torch.zeros(2, 6))  # switching off really stops pushing
    sim.reset(torch.arange(2), qpos, qvel)
    for _ in range(10):
        sim.step(ctrl)
    torch.testing.assert_close(sim.state.qpos[0], sim.state.qpos[1])


def test_contact_buffer_overflow_is_reported(model: mujoco.MjModel) -> None:
    """Room for one contact per world while four feet stand: the check names the overflow, warns or raises."""
    sim = WarpBackend(model, num_worlds=2, nconmax=1, check_interval=1000)
    _, _, ctrl = _home(model, 2)
    sim.step(ctrl)
    with pytest.raises(RuntimeError, match="overflow in 2 world.*Raise nconmax"):
        sim.check_overflow(raise_error=True)
    assert sim.check_overflow() == 0  # the check clears the flags
    sim.step(ctrl)
    with pytest.warns(RuntimeWarning, match="overflow"):
        assert sim.check_overflow() == 2
    assert sim.overflow_count == 4
    roomy = WarpBackend(model, num_worlds=1)  # defaults: 48 contacts, 4 rows each (3: elliptic cone) plus 2 per dof
    rows = 3 if model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC else 4
    assert (roomy.nconmax, roomy.njmax) == (48, 48 * rows + 2 * model.nv)


def test_divergence_is_flagged_and_cleared_by_reset(model: mujoco.MjModel) -> None:
    """A world thrown at 1e11 m/s is published as NaN and flagged; the task's NaN check then resets it."""
    qpos, qvel, ctrl = _home(model, 2)
    sim = WarpBackend(model, num_worlds=2)
    wild = qvel.clone()
    wild[1, 6:] = 1e11
    sim.reset(torch.arange(2), qpos, wild)
    assert bool(sim.diverged[1]) and not bool(sim.diverged[0])
    assert torch.isnan(sim.state.qpos[1]).all() and torch.isfinite(sim.state.qpos[0]).all()
    sim.step(ctrl)
    assert bool(sim.diverged[1]) and torch.isfinite(sim.state.qpos[0]).all()
    sim.reset(torch.tensor([1]), qpos[1:], qvel[1:])
    assert not sim.diverged.any() and torch.isfinite(sim.state.qpos).all()
    sim.step(ctrl)
    assert not sim.diverged.any()


def test_rough_terrain_heightfield_stands_like_rollout() -> None:
    """The discrete-obstacle heightfield collides in warp as in MuJoCo: standing on a spawn pad for 0.4 s."""
    terrain = Terrain.discrete_obstacles(seed=3, size=(8.0, 8.0), num_obstacles=60, platform_size=2.0)
    m = build_model(terrain=terrain, kp=20.0, kd=0.8)
    warp_sim, cpu_sim = _pair(m, 2)
    qpos, qvel, ctrl = _home(m, 2)
    xy = torch.as_tensor(terrain.spawn_points(2, np.random.default_rng(0)), dtype=torch.float32)
    qpos[:, :3] += xy
    for s in (warp_sim, cpu_sim):
        s.reset(torch.arange(2), qpos, qvel)
    for _ in range(20):
        warp_sim.step(ctrl)
        cpu_sim.step(ctrl)
        assert torch.equal(warp_sim.state.foot_contact, cpu_sim.state.foot_contact)
    assert warp_sim.state.foot_contact.all()
    assert _max_err(warp_sim, cpu_sim, "base_pos") < 1e-3
    warp_sim.check_overflow()  # the default buffers hold the heightfield's contacts


def test_train_runs_two_iterations_on_warp_cpu(tmp_path) -> None:
    """``train.py --task=a1_jump_flat --set sim.backend=warp --num_envs 8 --max_iterations 2`` on the CPU."""
    import subprocess
    import sys

    cmd = [sys.executable, str(ROOT_DIR / "train.py"), "--task=a1_jump_flat", "--set", "sim.backend=warp",
           "--num_envs", "8", "--max_iterations", "2", "--experiment_name", "warp_ci"]
    env = dict(__import__("os").environ, LEGGED_JUMP_LOGS=str(tmp_path))
    out = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    ckpts = list(tmp_path.rglob("model_*.pt"))
    assert ckpts, f"no checkpoint written under {tmp_path}: {out.stdout[-1500:]}"


def test_sim_device_flag_resolution(monkeypatch) -> None:
    """``--sim_device``: the warp backend puts the env where it simulates; the rollout backend only simulates on
    the CPU; contradicting flags fail with one line."""
    import sys

    import envs  # noqa: F401
    from legged_jump.planning import JumpReference
    from legged_jump.sim import default_device, env_device
    from legged_jump.utils.helpers import get_args
    from legged_jump.utils.task_registry import task_registry

    assert default_device("mujoco") == "cpu"  # evaluate.py's device when --device is not given
    assert default_device("warp") == ("cuda:0" if _cuda_for_warp() else "cpu")
    assert env_device("mujoco", "cpu", None) == "cpu" and env_device("mujoco", "cpu", "cpu") == "cpu"
    assert env_device("warp", "cpu", None) == "cpu" and env_device("warp", "cpu", "cpu") == "cpu"
    with pytest.raises(ValueError, match="simulates on the CPU"):
        env_device("mujoco", "cuda:0", None)
    with pytest.raises(ValueError, match="differ"):
        env_device("warp", "cpu", "cuda:0")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="no CUDA device"):
            env_device("warp", "cuda:0", None)
    monkeypatch.setattr(sys, "argv", ["train.py", "--task=a1_jump_flat", "--sim_device", "cpu", "--num_envs", "2",
                                      "--set", "sim.backend=warp"])
    args = get_args()
    assert args.sim_device == "cpu" and args.device is None
    env, cfg = task_registry.make_env(args.task, args, reference=JumpReference.load(SHIPPED_REFERENCE))
    assert type(env.sim).__name__ == "WarpBackend" and cfg.sim.backend == "warp"
    assert str(env.device) == "cpu" and env.state.base_pos.device.type == "cpu"  # args are read, never written
    from envs.a1.a1_jump_config import A1JumpFlatCfg

    bad = A1JumpFlatCfg()
    bad.env.num_envs, bad.sim.backend = 2, "physx"
    with pytest.raises(ValueError, match="unknown sim.backend 'physx'.*'warp'"):
        task_registry.make_env("a1_jump_flat", env_cfg=bad, reference=JumpReference.load(SHIPPED_REFERENCE))


def _cuda_for_warp() -> bool:
    if _REASON is not None or not torch.cuda.is_available():
        return False
    import warp as wp

    return wp.get_cuda_device_count() > 0


@pytest.mark.skipif(not _cuda_for_warp(), reason="no CUDA device: the CUDA-graph path is checked where there is one")
def test_cuda_graphs_match_eager_launches_and_the_rollout(model: mujoco.MjModel) -> None:
    """On a GPU: the captured step/reset graphs give what eager launches give, and both track the rollout backend
    through moves, a subset reset and an external wrench (state on the GPU, compared on the host)."""
    n = 64
    graph = WarpBackend(model, num_worlds=n, device="cuda", graph=True)
    eager = WarpBackend(model, num_worlds=n, device="cuda", graph=False)
    cpu = MujocoBackend(model, num_worlds=n, nthread=1)
    assert graph.uses_graph and graph.state.qpos.is_cuda
    qpos, qvel, ctrl = _home(model, n)
    wrench = torch.zeros(n, 6)
    wrench[::4, 2] = 60.0
    for s in (graph, eager, cpu):
        s.set_external_wrench("trunk", wrench.to(s.state.qpos.device))
    for i in range(30):
        target = ctrl + 0.2 * np.sin(0.3 * i)
        for s in (graph, eager, cpu):
            s.step(target.to(s.state.qpos.device))
        if i == 10:
            ids = torch.arange(0, n, 3)
            for s in (graph, eager, cpu):
                dev = s.state.qpos.device
                s.reset(ids.to(dev), qpos[ids].to(dev), qvel[ids].to(dev))
    assert graph._step_graph is not None and graph._reset_graph is not None
    for name in FIELDS:
        g, e, c = (getattr(s.state, name).double().cpu() for s in (graph, eager, cpu))
        assert float((g - e).abs().max()) < 1e-4, name
        assert float((g - c).abs().max()) < 1e-3, name
    assert torch.equal(graph.state.foot_contact.cpu(), cpu.state.foot_contact)
    graph.check_overflow(raise_error=True)


def test_shipped_policy_jumps_the_same_on_warp() -> None:
    """Closed loop: the shipped flat policy, played on both backends from the same starts, lands at the same
    distances (measured here: to ~1e-6 m) and survives alike: results do not depend on the backend."""
    import envs  # noqa: F401
    from legged_jump.rl.playback import load_run, policy_from_checkpoint, rollout_jump
    from legged_jump.utils.task_registry import task_registry

    out = {}
    for backend in ("mujoco", "warp"):
        run = load_run("a1_jump_flat", str(SHIPPED_REFERENCE.parent))
        cfg = run.env_cfg
        cfg.env.num_envs, cfg.sim.nthread, cfg.sim.backend = 2, 1, backend
        cfg.observations.add_noise = False
        env, _ = task_registry.make_env("a1_jump_flat", env_cfg=cfg, reference=run.reference)
        policy, _ = policy_from_checkpoint(env, run.train_cfg, run.checkpoint)
        out[backend] = rollout_jump(env, policy)
    cpu, gpu_path = out["mujoco"], out["warp"]
    assert np.min(cpu.distance) > 0.3, cpu.summary()  # a real jump
    np.testing.assert_allclose(gpu_path.distance, cpu.distance, atol=1e-3)
    np.testing.assert_array_equal(gpu_path.survived, cpu.survived)
