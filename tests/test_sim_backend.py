"""MujocoBackend: agreement with plain mj_step, resets, friction bank, wrenches, state semantics, errors."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch

from legged_jump.sim import LEGS, Box, MujocoBackend, SimState, Terrain, build_model, friction_bank

# The A1 with legged_gym's kp = 20 sags ~7 cm under its own weight and the rear thighs touch down, so "holds the
# home pose" is tested with stiffer gains: kp = 60, kd = 1.5 leave ~1.8 cm of sag.
HOLD_KP, HOLD_KD = 60.0, 1.5


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return build_model(kp=HOLD_KP, kd=HOLD_KD)


@pytest.fixture(scope="module")
def rough_terrain() -> Terrain:
    return Terrain.discrete_obstacles(seed=0)


def _home(m: mujoco.MjModel, n: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    qpos = torch.tensor(m.key_qpos[0]).repeat(n, 1)
    return qpos, torch.zeros(n, m.nv, dtype=torch.float64), torch.tensor(m.key_ctrl[0]).repeat(n, 1)


def _random_starts(m: mujoco.MjModel, k: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    qpos = np.tile(m.key_qpos[0], (k, 1))
    qpos[:, 2] += rng.uniform(0.0, 0.1, k)
    qpos[:, 7:] += rng.normal(0, 0.1, (k, 12))
    qvel = rng.normal(0, 0.3, (k, m.nv))
    return qpos, qvel


def test_state_layout(model: mujoco.MjModel) -> None:
    sim = MujocoBackend(model, num_worlds=3, decimation=4, nthread=1)
    s = sim.state
    assert isinstance(s, SimState)
    shapes = {"base_pos": (3, 3), "base_quat": (3, 4), "joint_torque": (3, 12), "foot_pos": (3, 4, 3),
              "foot_contact": (3, 4), "foot_force": (3, 4, 3), "trunk_contact": (3,), "leg_contact": (3, 8),
              "qpos": (3, 19), "qvel": (3, 18), "substep_joint_torque": (3, 4, 12), "substep_joint_vel": (3, 4, 12)}
    for name, shape in shapes.items():
        assert tuple(getattr(s, name).shape) == shape, name
    assert s.foot_contact.dtype == torch.bool and s.base_pos.dtype == torch.float32
    assert sim.dt == pytest.approx(0.005) and sim.step_dt == pytest.approx(0.02)
    torch.testing.assert_close(s.base_pos[0], torch.tensor([0.0, 0.0, 0.27]))


def test_matches_sequential_mj_step(model: mujoco.MjModel) -> None:
    """K worlds through the rollout pool == K independent mj_step loops, to 1e-9 over 1 s of changing targets. The
    rollout starts every call with a zeroed solver warm start, so the loops do too: with the pyramidal cone it made
    no difference at 1e-9, with the MJCF's elliptic cone the state drifts by 1e-5 within 1 s without it."""
    k, dec, steps = 4, 4, 50
    qpos, qvel = _random_starts(model, k, seed=1)
    rng = np.random.default_rng(2)
    targets = model.key_ctrl[0] + rng.normal(0, 0.3, (steps, k, 12))
    sim = MujocoBackend(model, num_worlds=k, decimation=dec, nthread=2, dtype=torch.float64)
    sim.reset(torch.arange(k), torch.tensor(qpos), torch.tensor(qvel))
    datas = []
    for i in range(k):
        d = mujoco.MjData(model)
        d.qpos[:], d.qvel[:] = qpos[i], qvel[i]
        datas.append(d)
    torque_idx = [model.sensor(f"{model.actuator(j).name}_torque").adr[0] for j in range(12)]
    for t in range(steps):
        sim.step(torch.tensor(targets[t]))
        for i, d in enumerate(datas):
            d.ctrl[:] = targets[t, i]
            d.qacc_warmstart[:] = 0.0
            for _ in range(dec):
                mujoco.mj_step(model, d)
        np.testing.assert_allclose(sim.state.qpos.numpy(), [d.qpos for d in datas], atol=1e-9, rtol=0)
        np.testing.assert_allclose(sim.state.qvel.numpy(), [d.qvel for d in datas], atol=1e-9, rtol=0)
        np.testing.assert_allclose(sim.state.joint_torque.numpy(), [d.sensordata[torque_idx] for d in datas],
                                   atol=1e-9, rtol=0)
    assert sim.state.foot_contact.any()  # the comparison included contact dynamics


def test_deterministic_across_thread_counts(model: mujoco.MjModel) -> None:
    qpos, qvel = _random_starts(model, 16, seed=4)
    runs = []
    for nthread in (1, 2):
        sim = MujocoBackend(model, num_worlds=16, decimation=4, nthread=nthread, dtype=torch.float64)
        sim.reset(torch.arange(16), torch.tensor(qpos), torch.tensor(qvel))
        for _ in range(20):
            sim.step(torch.tensor(model.key_ctrl[0]).repeat(16, 1))
        runs.append(sim.state.qpos.clone())
    assert torch.equal(runs[0], runs[1])


def test_reset_subset_leaves_others_untouched(model: mujoco.MjModel) -> None:
    n = 6
    qpos, qvel = _random_starts(model, n, seed=5)
    ctrl = torch.tensor(model.key_ctrl[0]).repeat(n, 1)
    sims = [MujocoBackend(model, num_worlds=n, nthread=2, dtype=torch.float64) for _ in range(2)]
    for sim in sims:
        sim.reset(torch.arange(n), torch.tensor(qpos), torch.tensor(qvel))
        for _ in range(5):
            sim.step(ctrl)
    before = {k: v.clone() for k, v in vars(sims[0].state).items()}
    ids = torch.tensor([1, 4])
    new_qpos, new_qvel = _random_starts(model, 2, seed=6)
    sims[0].reset(ids, torch.tensor(new_qpos), torch.tensor(new_qvel))
    keep = torch.tensor([0, 2, 3, 5])
    for name, value in vars(sims[0].state).items():
        assert torch.equal(value[keep], before[name][keep]), name
    torch.testing.assert_close(sims[0].state.qpos[ids], torch.tensor(new_qpos))
    torch.testing.assert_close(sims[0].state.qvel[ids], torch.tensor(new_qvel))
    for _ in range(10):  # the untouched worlds go on exactly as in a run without the reset
        for sim in sims:
            sim.step(ctrl)
    assert torch.equal(sims[0].state.qpos[keep], sims[1].state.qpos[keep])


def test_foot_positions_and_base_velocities_match_mujoco(model: mujoco.MjModel) -> None:
    qpos, qvel = _random_starts(model, 5, seed=7)
    rot = np.random.default_rng(8).normal(size=(5, 4))
    qpos[:, 3:7] = rot / np.linalg.norm(rot, axis=1, keepdims=True)
    sim = MujocoBackend(model, num_worlds=5, nthread=1, dtype=torch.float64)
    sim.reset(torch.arange(5), torch.tensor(qpos), torch.tensor(qvel))
    for _ in range(3):
        sim.step(torch.tensor(model.key_ctrl[0]).repeat(5, 1))
    s, d = sim.state, mujoco.MjData(model)
    sites = [model.site(f"{leg}_foot").id for leg in LEGS]
    trunk = model.body("trunk").id
    for i in range(5):
        d.qpos[:], d.qvel[:] = s.qpos[i].numpy(), s.qvel[i].numpy()
        mujoco.mj_forward(model, d)
        np.testing.assert_allclose(s.foot_pos[i].numpy(), d.site_xpos[sites], atol=1e-12)
        vel_world, vel_local = np.zeros(6), np.zeros(6)
        mujoco.mj_objectVelocity(model, d, mujoco.mjtObj.mjOBJ_XBODY, trunk, vel_world, 0)
        mujoco.mj_objectVelocity(model, d, mujoco.mjtObj.mjOBJ_XBODY, trunk, vel_local, 1)
        np.testing.assert_allclose(s.base_lin_vel[i].numpy(), vel_world[3:], atol=1e-12)
        np.testing.assert_allclose(s.base_ang_vel[i].numpy(), vel_local[:3], atol=1e-12)


def test_substep_arrays_match_mj_step_and_the_pd_law(model: mujoco.MjModel) -> None:
    """Substep k holds the torque that acted during substep k (clipped PD at its pre-state) and the joint
    velocity after it."""
    qpos, qvel = _random_starts(model, 3, seed=9)
    sim = MujocoBackend(model, num_worlds=3, decimation=4, nthread=1, dtype=torch.float64)
    sim.reset(torch.arange(3), torch.tensor(qpos), torch.tensor(qvel))
    target = torch.tensor(model.key_ctrl[0]).repeat(3, 1) + 0.5
    sim.step(target)
    s = sim.state
    torque_idx = [model.sensor(f"{model.actuator(j).name}_torque").adr[0] for j in range(12)]
    for i in range(3):
        d = mujoco.MjData(model)
        d.qpos[:], d.qvel[:], d.ctrl[:] = qpos[i], qvel[i], target[i].numpy()
        for k in range(4):
            pd = np.clip(HOLD_KP * (d.ctrl - d.qpos[7:]) - HOLD_KD * d.qvel[6:], -33.5, 33.5)
            mujoco.mj_step(model, d)
            np.testing.assert_allclose(s.substep_joint_torque[i, k].numpy(), pd, atol=1e-9)
            np.testing.assert_allclose(s.substep_joint_torque[i, k].numpy(), d.sensordata[torque_idx], atol=1e-9)
            np.testing.assert_allclose(s.substep_joint_vel[i, k].numpy(), d.qvel[6:], atol=1e-9)
    torch.testing.assert_close(s.substep_joint_torque[:, -1], s.joint_torque)
    torch.testing.assert_close(s.substep_joint_vel[:, -1], s.joint_vel)


def test_contact_forces_carry_the_weight(model: mujoco.MjModel) -> None:
    qpos, qvel, ctrl = _home(model, 2)
    sim = MujocoBackend(model, num_worlds=2, nthread=1, dtype=torch.float64)
    sim.reset(torch.arange(2), qpos, qvel)
    for _ in range(100):
        sim.step(ctrl)
    s = sim.state
    weight = mujoco.mj_getTotalmass(model) * 9.81
    assert s.foot_contact.all()
    torch.testing.assert_close(s.foot_force[..., 2].sum(-1), torch.full((2,), weight, dtype=torch.float64),
                               atol=0.5, rtol=0)
    assert (s.foot_force[..., 2] > 0).all()


def test_friction_bank_changes_sliding(model: mujoco.MjModel) -> None:
    """Same push on ice (mu 0.2) and on rubber (mu 1.0): on ice the feet slide with |Ft|/Fn = 0.2, and far."""
    bank = friction_bank(model, [0.2, 1.0])
    sim = MujocoBackend(bank, num_worlds=2, nthread=1, dtype=torch.float64)
    sim.set_model_index(torch.tensor([0, 1]), torch.tensor([0, 1]))
    qpos, qvel, ctrl = _home(model, 2)
    qpos[:, 2], qvel[:, 0] = 0.252, 1.0
    sim.reset(torch.arange(2), qpos, qvel)
    max_ratio = torch.zeros(2, dtype=torch.float64)
    for _ in range(25):
        sim.step(ctrl)
        f = sim.state.foot_force
        ratio = f[..., :2].norm(dim=-1) / f[..., 2].clamp(min=1e-3)
        max_ratio = torch.maximum(max_ratio, (ratio * sim.state.foot_contact).amax(-1))
    assert max_ratio[0] <= 0.2 * 1.01 and max_ratio[1] > 0.4
    assert sim.state.base_pos[0, 0] > 0.15 > 0.05 > sim.state.base_pos[1, 0].abs()


def test_external_wrench_lifts_one_world(model: mujoco.MjModel) -> None:
    qpos, qvel, ctrl = _home(model, 2)
    sim = MujocoBackend(model, num_worlds=2, nthread=2, dtype=torch.float64)
    wrench = torch.zeros(2, 6, dtype=torch.float64)
    wrench[0, 2] = 2.0 * mujoco.mj_getTotalmass(model) * 9.81
    sim.set_external_wrench("trunk", wrench)
    for _ in range(10):
        sim.step(ctrl)
    assert sim.state.base_pos[0, 2] > 0.3 and sim.state.base_pos[1, 2] < 0.275
    sim.set_external_wrench("trunk", torch.zeros(2, 6))  # switching off really stops pushing
    sim.reset(torch.arange(2), qpos, qvel)
    for _ in range(10):
        sim.step(ctrl)
    torch.testing.assert_close(sim.state.qpos[0], sim.state.qpos[1])
    with pytest.raises(ValueError, match="unknown body"):
        sim.set_external_wrench("tail", wrench)


def _hold_home(m: mujoco.MjModel, xy: tuple[float, float] = (0.0, 0.0), ground: float = 0.0,
               seconds: float = 5.0) -> None:
    """Start in the home pose standing at ``xy`` on ground of height ``ground``; PD holds it for ``seconds``."""
    qpos, qvel, ctrl = _home(m, 1)
    qpos[0, :2] = torch.tensor(xy)
    qpos[0, 2] += ground
    sim = MujocoBackend(m, num_worlds=1, nthread=1)
    sim.reset(torch.arange(1), qpos, qvel)
    s = sim.state
    with torch.inference_mode():  # as under rsl-rl
        for _ in range(int(round(seconds / sim.step_dt))):
            sim.step(ctrl)
            assert not s.trunk_contact.any() and not s.leg_contact.any()
    height = s.base_pos[0, 2].item() - ground
    assert 0.27 - 0.025 < height < 0.275
    assert s.foot_contact.all()
    assert (s.base_pos[0, :2] - torch.tensor(xy, dtype=s.base_pos.dtype)).abs().max() < 0.03
    assert (s.base_quat[0, 1:].abs() < 0.02).all()  # roll, pitch, yaw under ~2.3 degrees
    assert (s.joint_pos[0] - ctrl[0].float()).abs().max() < 0.15
    assert s.base_lin_vel.abs().max() < 1e-3


def test_holds_home_pose_on_flat_ground(model: mujoco.MjModel) -> None:
    _hold_home(model)


def test_holds_home_pose_on_a_spawn_pad(rough_terrain: Terrain) -> None:
    """On the rough terrain, on its highest spawn pad (a raised flat island among obstacles)."""
    m = build_model(terrain=rough_terrain, kp=HOLD_KP, kd=HOLD_KD)
    levels = rough_terrain.height_at(rough_terrain.spawn_xy)
    pick = int(np.argmax(levels))
    assert levels[pick] > 0.05
    _hold_home(m, xy=tuple(rough_terrain.spawn_xy[pick]), ground=float(levels[pick]))


def test_holds_home_pose_on_the_central_platform(rough_terrain: Terrain) -> None:
    m = build_model(terrain=rough_terrain, kp=HOLD_KP, kd=HOLD_KD)
    _hold_home(m, xy=(1.0, -0.5), ground=0.0)


def test_state_tensors_are_updated_in_place(model: mujoco.MjModel) -> None:
    sim = MujocoBackend(model, num_worlds=2, nthread=1)
    ptrs = {k: v.data_ptr() for k, v in vars(sim.state).items()}
    qpos, qvel, ctrl = _home(model, 2)
    with torch.inference_mode():
        sim.step(ctrl.float())
        sim.reset(torch.tensor([1]), qpos[:1], qvel[:1])
    assert {k: v.data_ptr() for k, v in vars(sim.state).items()} == ptrs
    sim.step(ctrl)  # and still writable outside inference mode
    assert not sim.state.qpos.is_inference()


def test_bad_inputs_are_named(model: mujoco.MjModel) -> None:
    sim = MujocoBackend(model, num_worlds=3, nthread=1)
    with pytest.raises(ValueError, match=r"targets must have shape \(3, 12\)"):
        sim.step(torch.zeros(3, 11))
    with pytest.raises(ValueError, match=r"qpos must have shape \(2, 19\)"):
        sim.reset(torch.tensor([0, 1]), torch.zeros(2, 18), torch.zeros(2, 18))
    with pytest.raises(ValueError, match=r"qvel must have shape \(1, 18\)"):
        sim.reset(torch.tensor([0]), torch.zeros(1, 19), torch.zeros(18))
    with pytest.raises(ValueError, match="env_ids"):
        sim.reset(torch.tensor([5]), torch.zeros(1, 19), torch.zeros(1, 18))
    with pytest.raises(ValueError, match="model index"):
        sim.set_model_index(torch.tensor([0]), torch.tensor([1]))
    with pytest.raises(ValueError, match="NaN"):
        sim.step(torch.full((3, 12), float("nan")))
    with pytest.raises(ValueError, match=r"wrench must have shape \(3, 6\)"):
        sim.set_external_wrench("trunk", torch.zeros(6))
    with pytest.raises(MemoryError, match="worlds need about"):
        MujocoBackend(model, num_worlds=10**11)
    with pytest.raises(ValueError, match="num_worlds"):
        MujocoBackend(model, num_worlds=0)


def test_structurally_different_models_are_rejected(model: mujoco.MjModel) -> None:
    """Worlds share per-thread MjData sized for the first model: a scene with more geoms must not slip in."""
    plank = build_model(boxes=[Box.on_ground(0.5, 0.0, 0.1, 0.1, 0.05)], kp=HOLD_KP, kd=HOLD_KD)
    moved = build_model(boxes=[Box.on_ground(0.9, 0.2, 0.3, 0.1, 0.13)], kp=HOLD_KP, kd=HOLD_KD)
    with pytest.raises(ValueError, match="structurally different"):
        MujocoBackend([model, plank], num_worlds=2)
    MujocoBackend([plank, moved], num_worlds=2)  # same structure, other values: fine


def test_device_staging_path_matches_shared_path(model: mujoco.MjModel) -> None:
    """The copy-to-device path (used off the CPU) publishes the same values as the shared-memory CPU path."""
    qpos, qvel = _random_starts(model, 4, seed=11)
    shared = MujocoBackend(model, num_worlds=4, nthread=1)
    staged = MujocoBackend(model, num_worlds=4, nthread=1)
    staged.state = SimState(**{k: v.clone() for k, v in vars(staged.state).items()})  # detach from host arrays
    staged._shared = False
    ctrl = torch.tensor(model.key_ctrl[0]).repeat(4, 1)
    for sim in (shared, staged):
        sim.reset(torch.arange(4), torch.tensor(qpos), torch.tensor(qvel))
        sim.step(ctrl)
        sim.reset(torch.tensor([2]), torch.tensor(qpos[:1]), torch.tensor(qvel[:1]))
    for name, value in vars(shared.state).items():
        assert torch.equal(value, getattr(staged.state, name)), name
