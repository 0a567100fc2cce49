"""The jump task: reward terms against hand computations, relaxation switch, trigger clock, terminations,
and the env under rsl-rl's real OnPolicyRunner."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import envs  # noqa: F401
from envs.a1.a1_jump_config import A1JumpFlatCfg, A1JumpPaperFlatCfg, A1JumpRoughCfg
from legged_jump.rl.runner import make_runner, train_cfg_to_dict
from legged_jump.utils.task_registry import task_registry
from tests.conftest import set_fields

N = 8


def _env(cfg_cls=A1JumpPaperFlatCfg, n=N, **changes):
    """The paper's baseline config (no training aids) unless told otherwise: the mechanics tested here."""
    cfg = cfg_cls()
    cfg.env.num_envs = n
    cfg.observations.add_noise = False
    env, _ = task_registry.make_env("a1_jump_flat", env_cfg=set_fields(cfg, changes))
    return env


@pytest.fixture(scope="module")
def env():
    return _env()


def _set_known_state(env, rng):
    """Put every world in a perturbed home pose with random velocities; return (qpos, qvel)."""
    qpos = torch.zeros(env.num_envs, 19)
    qpos[:, :3] = torch.tensor([0.01, -0.02, 0.3]) + env.env_origins
    angle = 0.05
    qpos[:, 3:7] = torch.tensor([math.cos(angle / 2), math.sin(angle / 2), 0.0, 0.0])
    qpos[:, 7:] = env.default_joint_pos + torch.as_tensor(rng.uniform(-0.1, 0.1, (env.num_envs, 12)), dtype=torch.float)
    qvel = torch.as_tensor(rng.uniform(-1, 1, (env.num_envs, 18)), dtype=torch.float)
    env.sim.reset(torch.arange(env.num_envs), qpos, qvel)
    return qpos, qvel


def test_reward_terms_match_hand_computation(env):
    rng = np.random.default_rng(0)
    qpos, qvel = _set_known_state(env, rng)
    env.ref_step[:] = torch.arange(env.num_envs) * 8  # flight and landing steps both
    env.episode_length_buf[:] = env.trigger_step + env.ref_step
    a, a1, a2 = (torch.as_tensor(rng.normal(size=(env.num_envs, 12)), dtype=torch.float) for _ in range(3))
    env.actions[:], env.last_actions[:], env.last_last_actions[:] = a, a1, a2
    st, sig = env.state, env.cfg.rewards.sigmas
    k = env.ref_step.numpy()
    ref = env.reference.resample(env.step_dt)

    pos_err = ref.base_pos[k] + env.env_origins.numpy() - st.base_pos.numpy()
    np.testing.assert_allclose(env._reward_base_pos().numpy(), np.exp(-np.sum((pos_err / sig.base_pos) ** 2, -1)), rtol=1e-4, atol=1e-6)

    # rotation error of the known 0.05 rad roll against the reference attitude
    q = st.base_quat.numpy()
    q_ref = ref.base_quat[k]
    dot = np.abs(np.sum(q * q_ref, -1))
    sin_half = np.sqrt(np.clip(1 - dot**2, 0, 1))
    np.testing.assert_allclose(env._reward_base_rot().numpy(), np.exp(-((sin_half / sig.base_rot) ** 2)), rtol=1e-3, atol=1e-6)
    landing = k >= env.touchdown_step  # the wide landing kernel counts from the planned touch-down only
    assert 0 < landing.sum() < env.num_envs
    np.testing.assert_allclose(env._reward_base_rot_landing().numpy(),
                               landing * np.exp(-((sin_half / sig.base_rot_landing) ** 2)), rtol=1e-3, atol=1e-6)

    j_err = ref.joint_pos[k] - st.joint_pos.numpy()
    np.testing.assert_allclose(env._reward_joint_pos().numpy(), np.exp(-np.sum((j_err / sig.joint_pos) ** 2, -1)), rtol=1e-4, atol=1e-6)

    np.testing.assert_allclose(env._reward_action_rate().numpy(), np.sum((a - a1).numpy() ** 2, -1), rtol=1e-5)
    np.testing.assert_allclose(env._reward_action_smoothness().numpy(), np.sum((a - 2 * a1 + a2).numpy() ** 2, -1), rtol=1e-5)
    tau, dq = st.joint_torque.numpy(), st.joint_vel.numpy()
    np.testing.assert_allclose(env._reward_joint_power().numpy(), np.sum(np.abs(tau * dq), -1), rtol=1e-5)
    np.testing.assert_allclose(env._reward_joint_torque().numpy(), np.sum(tau**2, -1), rtol=1e-5)
    w = qvel[:, 3:5].numpy()  # the free joint's angular velocity is in the body frame
    np.testing.assert_allclose(env._reward_ang_vel_xy().numpy(), np.sum(w**2, -1), rtol=1e-5)
    assert torch.equal(env._reward_base_collision(), st.trunk_contact.float())


def test_relaxation_switches_exactly_at_touchdown():
    for relax in (True, False):
        env = _env(A1JumpRoughCfg, n=4, rewards__relaxation=relax, terrain__kind="flat")
        td = env.touchdown_step
        env.episode_length_buf[:] = env.trigger_step + torch.tensor([td - 1, td, td + 1, 0])
        env._update_ref_step()
        sigma = env._joint_sigma()
        expected_landing = 2.0 if relax else 0.2
        assert sigma.tolist() == pytest.approx([0.2, expected_landing, expected_landing, 0.2])


def test_relaxation_from_contact_starts_at_the_first_landing_contact():
    """relaxation_from="contact": relaxed from the first foot contact after mid-flight, latched, whatever the plan's
    clock says; a contact before mid-flight (the stance) does not count, and a reset clears it."""
    env = _env(A1JumpRoughCfg, n=4, rewards__relaxation_from="contact", terrain__kind="flat")
    td, mid = env.touchdown_step, env.mid_flight_step
    clock = torch.tensor([mid - 2, mid + 1, td + 3, td + 3])
    env.episode_length_buf[:] = env.trigger_step + clock
    env._update_ref_step()
    env.state.foot_contact[:] = torch.tensor([[1, 1, 1, 1], [1, 0, 0, 0], [0, 0, 0, 0], [0, 0, 1, 0]],
                                             dtype=env.state.foot_contact.dtype)
    env._update_landed()
    assert env.landed_buf.tolist() == [False, True, False, True]  # stance contact, landing, still airborne, landing
    assert env._joint_sigma().tolist() == pytest.approx([0.2, 2.0, 0.2, 2.0])
    env.state.foot_contact[:] = 0
    env._update_landed()
    assert env.landed_buf.tolist() == [False, True, False, True]  # latched after the feet leave the ground again
    with pytest.raises(ValueError, match="relaxation_from must be"):
        _env(A1JumpRoughCfg, n=1, rewards__relaxation_from="touchdown", terrain__kind="flat")


def test_trigger_and_reference_clock():
    env = _env(n=16)
    lo, hi = (round(t / env.step_dt) for t in env.cfg.trigger.time_range)
    assert ((env.trigger_step >= lo) & (env.trigger_step <= hi)).all()
    assert len(set(env.trigger_step.tolist())) > 1  # jittered
    zero = torch.zeros(16, 12)
    for _ in range(hi + 3):
        obs, *_ = env.step(zero)
        before = env.episode_length_buf < env.trigger_step
        assert torch.equal(obs["policy"][:, -1] > 0.5, ~before)
        assert (env.ref_step[before] == 0).all()
        after = ~before
        assert torch.equal(env.ref_step[after], env.episode_length_buf[after] - env.trigger_step[after])
        # the policy sees the reference joints of its current reference step
        ref_q = (env.ref_joint_pos[env.ref_step] - env.default_joint_pos) * env.cfg.observations.scales.joint_pos
        assert torch.allclose(obs["policy"][:, 42:54], ref_q)


def test_timeout_and_collision_flags():
    env = _env(n=4)
    zero = torch.zeros(4, 12)
    env.episode_length_buf[:] = env.max_episode_length - 1
    _, _, dones, extras = env.step(zero)
    assert dones.all() and extras["time_outs"].all()
    assert (env.episode_length_buf == 0).all()  # reset happened
    # drop the robots upside down: the trunk hits the ground, which terminates without a time-out
    qpos = torch.zeros(4, 19)
    qpos[:, :3] = env.env_origins + torch.tensor([0.0, 0.0, 0.12])
    qpos[:, 3:7] = torch.tensor([0.0, 1.0, 0.0, 0.0])
    qpos[:, 7:] = env.default_joint_pos
    env.sim.reset(torch.arange(4), qpos, torch.zeros(4, 18))
    saw_collision = False
    for _ in range(10):
        _, rew, dones, extras = env.step(zero)
        if dones.any():
            assert not extras["time_outs"][dones].any()
            saw_collision = True
            break
    assert saw_collision
    assert "rew_base_collision" in env.extras["episode"]


def test_runs_under_rsl_rl_runner(tmp_path):
    env = _env(n=16)
    _, train_cfg = task_registry.get_cfgs("a1_jump_flat")
    train_cfg.runner.num_steps_per_env = 8
    runner = make_runner(env, train_cfg_to_dict(train_cfg), log_dir=str(tmp_path))
    runner.learn(2)
    assert runner.current_learning_iteration == 1
    assert (tmp_path / "model_1.pt").is_file()
    assert torch.isfinite(env.rew_buf).all()


def test_unknown_reward_term_fails_at_startup():
    cfg = A1JumpFlatCfg()
    cfg.env.num_envs = 2
    cfg.rewards.scales.base_hight = 1.0
    with pytest.raises(ValueError, match="_reward_base_hight"):
        task_registry.make_env("a1_jump_flat", env_cfg=cfg)


def test_legged_gym_tracking_form_is_the_wider_kernel():
    env = _env(n=2, rewards__tracking_form="legged_gym")
    err = torch.tensor([[0.1, 0.0, 0.0], [0.0, 0.2, 0.0]])
    np.testing.assert_allclose(env._tracking(err, 0.02).numpy(), np.exp(-np.array([0.01, 0.04]) / 0.02), rtol=1e-6)
    env.cfg.rewards.tracking_form = "paper"
    np.testing.assert_allclose(env._tracking(err, 0.1).numpy(), np.exp(-np.array([0.01, 0.04]) / 0.01), rtol=1e-6)


def test_reference_state_init_starts_on_the_plan():
    env = _env(n=32, init_state__reference_init_prob=1.0)
    k = env.ref_step
    assert (k >= 1).all() and (k < env.touchdown_step).all()
    assert torch.equal(env.ref_step, env.episode_length_buf - env.trigger_step)
    np.testing.assert_allclose(env.state.base_pos.numpy(), (env.ref_base_pos[k] + env.env_origins).numpy(), atol=1e-5)
    np.testing.assert_allclose(env.state.joint_pos.numpy(), env.ref_joint_pos[k].numpy(), atol=1e-5)
    assert (env.get_observations()["policy"][:, -1] == 1.0).all()  # already triggered


def test_tracking_termination_ends_a_robot_that_does_not_jump():
    env = _env(n=4, termination__max_base_pos_error=0.3)
    zero = torch.zeros(4, 12)
    ended_at = torch.full((4,), -1)
    for i in range(env.max_episode_length - 1):
        _, _, dones, extras = env.step(zero)
        ended_at[(ended_at < 0) & dones & ~extras["time_outs"]] = i
    assert (ended_at > 0).all()  # standing still: ended once the plan is 0.3 m away, long before the time-out


def test_rough_task_spawns_on_flat_pads_of_the_obstacle_terrain():
    env = _env(A1JumpRoughCfg, n=8, init_state__reference_init_prob=0.0, init_state__landing_init_prob=0.0)
    assert not env.terrain.is_flat
    origins = env.env_origins.numpy()
    np.testing.assert_allclose(origins[:, 2], env.terrain.height_at(origins[:, :2]), atol=1e-6)
    feet_z = env.state.foot_pos[:, :, 2].numpy() - origins[:, 2:3]
    np.testing.assert_allclose(feet_z, 0.02, atol=0.01)  # standing on the pad, feet spheres touching


def test_residual_actions_are_offsets_from_the_plan():
    env = _env(n=4, control__action_offset="reference")
    env.episode_length_buf[:] = env.trigger_step + torch.tensor([0, 10, 20, 200])
    env.actions[:] = 0.4
    nxt = torch.clamp(env.episode_length_buf + 1 - env.trigger_step, 0, env.ref_len - 1)
    expected = env.ref_joint_pos[nxt] + env.cfg.control.action_scale * 0.4
    assert torch.allclose(env._joint_targets(), expected)
    env.cfg.control.action_offset = "default"
    assert torch.allclose(env._joint_targets(), env.default_joint_pos + 0.1)


def test_feedforward_adds_the_plans_torque_and_speed_through_the_target():
    env = _env(n=4, control__action_offset="reference", control__feedforward=True)
    c = env.cfg.control
    env.episode_length_buf[:] = env.trigger_step + torch.tensor([0, 10, 20, 200])
    env.actions[:] = 0.4
    nxt = torch.clamp(env.episode_length_buf + 1 - env.trigger_step, 0, env.ref_len - 1)
    expected = env.ref_joint_pos[nxt] + (env.ref_joint_tau[nxt] + c.kd * env.ref_joint_vel[nxt]) / c.kp
    assert torch.allclose(env._joint_targets(), expected + c.action_scale * 0.4)
    # before the trigger the plan's standing forces: -J^T f balances the weight (~ mg / 4 per foot)
    ref = env.reference.resample(env.step_dt)
    np.testing.assert_allclose(ref.grf[0, :, 2].sum(), 12.454 * 9.81, rtol=0.02)
    assert abs(env.ref_joint_tau[0, 2].item()) > 3.0  # calf torque holding the knee against gravity
    assert torch.allclose(env.ref_joint_tau[-1], env.ref_joint_tau[0], atol=1.0)  # landed: the same stand


def test_feedforward_holds_the_homing_height_that_kp_20_alone_sags_from():
    """Kp 20 alone: the trunk sinks ~6 cm under its weight before the trigger; with the feedforward it stays."""
    heights = {}
    for ff in (False, True):
        env = _env(n=2, control__action_offset="reference", control__feedforward=ff, trigger__time_range=[1.0, 1.0])
        for _ in range(40):  # 0.8 s, all before the trigger
            env.step(torch.zeros(2, 12))
        heights[ff] = (env.state.base_pos[:, 2] - env.env_origins[:, 2]).mean().item()
    assert heights[False] < 0.23
    assert abs(heights[True] - env.home_base_height) < 0.01


def test_the_plan_lands_upright_from_its_own_flight_state():
    """Started in the planned mid-flight state, zero residual actions (the plan's joint targets, Kp 20 / Kd 0.8):
    the shipped 0.35 s-flight plan lands without trunk contact and with moderate pitch. (The earlier 0.25 s flight,
    2.4 m/s at touch-down, pitched over to 1.5 rad and hit the trunk from the same start. With the feedforward's
    standing torques held after touch-down the same start also pitches over: the policy has to learn the landing.)"""
    env = _env(A1JumpFlatCfg, n=1, init_state__reference_init_prob=0.0, termination__max_base_pos_error=0.0,
               domain_rand__randomize_friction=False, control__feedforward=False)
    k = torch.tensor([(env.takeoff_step + env.touchdown_step) // 2])
    q = torch.zeros(1, 19)
    q[:, :3] = env.env_origins + env.ref_base_pos[k]
    q[:, 3:7], q[:, 7:] = env.ref_base_quat[k], env.ref_joint_pos[k]
    v = torch.zeros(1, 18)
    v[:, :3], v[:, 6:] = env.ref_base_vel[k], env.ref_joint_vel[k]
    env.sim.reset(torch.arange(1), q, v)
    env.trigger_step[:], env.ref_step[:], env.episode_length_buf[:] = -k, k, 0
    max_pitch = 0.0
    for _ in range(60):  # 1.2 s: touch-down and landing
        env.step(torch.zeros(1, 12))
        assert not env.state.trunk_contact.any()
        w, x, y, z = env.state.base_quat[0].tolist()
        max_pitch = max(max_pitch, abs(math.asin(2 * (w * y - z * x))))
    assert max_pitch < 0.6
    assert (env.state.base_pos[0, 2] - env.env_origins[0, 2]).item() > 0.18  # standing, not lying


def test_tracking_termination_stops_after_its_window_past_touchdown():
    env = _env(n=2, termination__max_base_pos_error=0.3, termination__tracking_window_after_touchdown=0.2)
    window = env.touchdown_step + round(0.2 / env.step_dt)
    env.trigger_step[:] = 5
    env.ref_step[:] = torch.tensor([window, window + 1])  # both robots standing at the start, 0.8 m short
    env.episode_length_buf[:] = env.trigger_step + env.ref_step
    env._check_termination()
    assert env.reset_buf.tolist() == [True, False]


def test_physics_rate_control_gives_every_substep_its_own_target():
    """A1 tasks (issue 11): per physics substep i the PD target is q*(t_i) + (mean tau_ID over the substep +
    Kd (q*(t_i + dt) - q*(t_i)) / dt) / Kp, plus the held action; before the trigger the standing row."""
    env = _env(A1JumpFlatCfg, n=3, init_state__reference_init_prob=0.0)
    c, dt, dec = env.cfg.control, env.cfg.sim.dt, env.cfg.sim.decimation
    assert (c.feedforward_model, c.reference_sampling) == ("inverse_dynamics", "physics_rate")
    env.episode_length_buf[:] = env.trigger_step + torch.tensor([-5, 10, 21])
    env.actions[:] = 0.4
    targets = env._joint_targets()
    assert targets.shape == (3, dec, 12)
    ref = env.reference
    for w, clock in ((1, 10), (2, 21)):
        for j in range(dec):
            t = (clock * dec + j) * dt
            q0, q1 = ref.at(t)["joint_pos"], ref.at(t + dt)["joint_pos"]
            tau = ref.interval_mean("joint_tau", np.array([t]), dt)[0]
            want = q0 + (tau + c.kd * (q1 - q0) / dt) / c.kp + c.action_scale * 0.4
            np.testing.assert_allclose(targets[w, j].numpy(), want, atol=2e-5)
    stand = ref.joint_pos[0] + ref.joint_tau[0] / c.kp + c.action_scale * 0.4
    np.testing.assert_allclose(targets[0].numpy(), np.tile(stand, (dec, 1)), atol=2e-5)
    assert torch.allclose(env.action_offset(), env.substep_offsets()[:, -1])
    env.sim.step(targets)  # the backend takes one target per substep and world
    torques = env.state.substep_joint_torque[1]
    assert (torques[0] - torques[-1]).abs().max() > 0.1  # the substeps really got different targets
    with pytest.raises(ValueError, match="targets must have shape"):
        env.sim.step(torch.zeros(3, dec + 1, 12))


def test_base_config_keeps_the_original_control_law():
    """The paper's config (and any run YAML older than the switches) replays as before: quasi-static torques at the
    end of each 20 ms step, one target per step."""
    env = _env(n=2, control__action_offset="reference", control__feedforward=True)
    assert env.cfg.control.feedforward_model == "quasi_static" and env.cfg.control.reference_sampling == "end_sample"
    assert env._joint_targets().shape == (2, 12)
    with pytest.raises(ValueError, match="reference_sampling"):
        _env(n=1, control__reference_sampling="bogus")


def _quat_rpy(roll: float, pitch: float) -> list[float]:
    """wxyz of roll about x, then pitch about y (yaw 0): q = q_pitch * q_roll."""
    cr, sr, cp, sp = math.cos(roll / 2), math.sin(roll / 2), math.cos(pitch / 2), math.sin(pitch / 2)
    return [cp * cr, cp * sr, sp * cr, -sp * sr]


def test_landing_reflex_extends_the_lowered_legs_after_touchdown_only():
    """control.landing_reflex, hand-computed: a right-side-down roll of 0.1 rad extends FR and RR by gain x 0.1
    (calf +, thigh - half of it) and nothing else; the same roll before the planned touch-down does nothing; a
    nose-down pitch beyond the plan's lowers the front corners; the PD targets carry the offset."""
    env = _env(A1JumpRoughCfg, n=3, terrain__kind="flat", control__landing_reflex__gain=2.0,
               control__landing_reflex__lead=0.0, control__landing_reflex__pitch_weight=1.0,
               control__landing_reflex__retract=0.0)  # the raised legs' flexion: the next test
    td = env.touchdown_step
    env.episode_length_buf[:] = env.trigger_step + torch.tensor([td + 2, td - 3, td + 2])
    env._update_ref_step()
    q_ref = env.ref_base_quat[env.ref_step]
    w, x, y, z = q_ref[2].tolist()
    plan_pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    quats = torch.tensor([_quat_rpy(0.1, plan_pitch), _quat_rpy(0.1, 0.0), _quat_rpy(0.0, plan_pitch + 0.05)])
    env.state.base_quat[:] = quats
    env.state.base_ang_vel[:] = 0.0
    off = env.landing_reflex().reshape(3, 4, 3)
    # roll +0.1 about x (forward; y left, z up): the left side rises, the right side (FR, RR) goes down
    expected = torch.zeros(3, 4, 3)
    expected[0, [0, 2], 1], expected[0, [0, 2], 2] = -0.1, 0.2
    expected[2, [0, 1], 1], expected[2, [0, 1], 2] = -0.05, 0.1  # nose down 0.05 beyond the plan: front legs
    torch.testing.assert_close(off, expected, atol=1e-5, rtol=0)
    env.actions[:] = 0.3
    targets = env._joint_targets()  # (N, decimation, 12) with the rough task's physics-rate plan
    last = targets[:, -1] if targets.dim() == 3 else targets
    scaled = env.cfg.control.action_scale * env.actions
    torch.testing.assert_close(last - env.action_offset() - scaled, off.reshape(3, 12), atol=1e-5, rtol=0)
    torch.testing.assert_close(env.joint_setpoint() - env.ref_joint_pos[
        torch.clamp(env.episode_length_buf - env.trigger_step, 0, env.ref_len - 1)] - scaled, off.reshape(3, 12),
        atol=1e-5, rtol=0)




def test_landing_reflex_retract_flexes_the_raised_legs():
    """control.landing_reflex.retract, hand-computed: the same right-side-down roll of 0.1 rad at gain 2 extends FR
    and RR by 0.2 and flexes the raised FL and RL by retract x 0.2 (calf -, thigh + half of it); a negative share
    is refused."""
    env = _env(A1JumpRoughCfg, n=1, terrain__kind="flat", control__landing_reflex__gain=2.0,
               control__landing_reflex__lead=0.0, control__landing_reflex__pitch_weight=0.0,
               control__landing_reflex__retract=0.5)
    env.episode_length_buf[:] = env.trigger_step + env.touchdown_step + 2
    env._update_ref_step()
    env.state.base_quat[:] = torch.tensor([_quat_rpy(0.1, 0.0)])
    env.state.base_ang_vel[:] = 0.0
    off = env.landing_reflex().reshape(4, 3)
    expected = torch.zeros(4, 3)
    expected[[0, 2], 1], expected[[0, 2], 2] = -0.1, 0.2  # FR, RR lowered: extend
    expected[[1, 3], 1], expected[[1, 3], 2] = 0.05, -0.1  # FL, RL raised: flex by half the extension
    torch.testing.assert_close(off, expected, atol=1e-5, rtol=0)
    with pytest.raises(ValueError, match="retract"):
        _env(A1JumpRoughCfg, n=1, terrain__kind="flat", control__landing_reflex__retract=-0.1)

def test_landing_reflex_retract_pitch_weight_weighs_the_raised_legs_pitch():
    """control.landing_reflex.retract_pitch_weight, hand-computed: a nose-down pitch of 0.1 rad beyond the plan at
    gain 2, pitch weight 1, retract 0.5 extends the front legs by 0.2 and flexes the hind ones by 0.1 (None: the
    pitch weight); with retract_pitch_weight 0 the hind legs do not flex, and a roll still flexes the high side."""
    def offsets(rpw, roll):
        env = _env(A1JumpRoughCfg, n=1, terrain__kind="flat", control__landing_reflex__gain=2.0,
                   control__landing_reflex__lead=0.0, control__landing_reflex__pitch_weight=1.0,
                   control__landing_reflex__retract=0.5, control__landing_reflex__retract_pitch_weight=rpw)
        env.episode_length_buf[:] = env.trigger_step + env.touchdown_step + 2
        env._update_ref_step()
        q = env.ref_base_quat[env.ref_step][0].tolist()
        plan_pitch = math.asin(max(-1.0, min(1.0, 2 * (q[0] * q[2] - q[3] * q[1]))))
        env.state.base_quat[:] = torch.tensor([_quat_rpy(roll, plan_pitch + 0.1)])
        env.state.base_ang_vel[:] = 0.0
        return env.landing_reflex().reshape(4, 3)

    expected = torch.zeros(4, 3)
    expected[[0, 1], 1], expected[[0, 1], 2] = -0.1, 0.2  # FR, FL lowered by the pitch: extend
    expected[[2, 3], 1], expected[[2, 3], 2] = 0.05, -0.1  # RR, RL raised: flex by half
    torch.testing.assert_close(offsets(None, 0.0), expected, atol=1e-5, rtol=0)
    expected[[2, 3]] = 0.0  # the pitch raises the hind legs, but their flexion ignores the pitch
    torch.testing.assert_close(offsets(0.0, 0.0), expected, atol=1e-5, rtol=0)
    # roll +0.1 (right side down) with the same pitch: FL's drop is 0.1 - 0.1 = 0 (no extension), and its raise by
    # the roll alone is 0.1: flexes by 0.5 x 2 x 0.1; RL is raised by roll and pitch (drop -0.2) but flexes by roll only
    off = offsets(0.0, 0.1)
    torch.testing.assert_close(off[1], torch.tensor([0.0, 0.05, -0.1]), atol=1e-5, rtol=0)
    torch.testing.assert_close(off[3], torch.tensor([0.0, 0.05, -0.1]), atol=1e-5, rtol=0)
    with pytest.raises(ValueError, match="retract_pitch_weight"):
        _env(A1JumpRoughCfg, n=1, terrain__kind="flat", control__landing_reflex__retract_pitch_weight=-1.0)


def test_landing_reflex_refuses_a_negative_lead():
    with pytest.raises(ValueError, match="landing_reflex.lead"):
        _env(A1JumpRoughCfg, n=1, terrain__kind="flat", control__landing_reflex__lead=-0.1)


def test_stance_contact_counts_planned_stance_feet_in_the_air(env):
    """Before the planned take-off, each foot the plan has on the ground but that is in the air counts 1/4; in the
    flight and the landing nothing counts (on a plank a foot may rightly be in the air there)."""
    rng = np.random.default_rng(1)
    _set_known_state(env, rng)
    env.ref_step[:] = torch.arange(env.num_envs) * 8
    env.episode_length_buf[:] = env.trigger_step + env.ref_step
    # half the robots lowered so their feet press the ground, the others held 3 cm above standing height
    qpos = env.sim.state.qpos.clone()
    qpos[:, 7:] = env.default_joint_pos
    qpos[:, 2] = torch.where(torch.arange(env.num_envs) % 2 == 0, 0.25, 0.33)
    env.sim.reset(torch.arange(env.num_envs), qpos, torch.zeros(env.num_envs, 18))
    k = env.ref_step.numpy()
    planned = env.reference.resample(env.step_dt).contact[k] & (k < env.takeoff_step)[:, None]
    contact = env.state.foot_contact.numpy().astype(bool)
    expected = (planned & ~contact).mean(-1)
    assert contact.any() and not contact.all()
    np.testing.assert_allclose(env._reward_stance_contact().numpy(), expected)
    assert expected.max() > 0 and (expected[k >= env.takeoff_step] == 0).all()


def test_stance_slip_is_the_feet_distance_from_their_planned_stance_spots(env):
    """Standing where the plan stands costs nothing; feet moved back by 4 cm (the trunk with them) cost 0.04 m
    each before the planned take-off, and nothing from the take-off on (the feet are meant to move then)."""
    qpos = env.sim.state.qpos.clone()
    qpos[:, :3] = env.env_origins + env.ref_base_pos[0]
    qpos[:, 3:7] = env.ref_base_quat[0]
    qpos[:, 7:] = env.ref_joint_pos[0]
    shift = torch.where(torch.arange(env.num_envs) % 2 == 0, 0.0, -0.04)
    qpos[:, 0] += shift
    env.sim.reset(torch.arange(env.num_envs), qpos, torch.zeros(env.num_envs, 18))
    env.ref_step[:] = torch.where(torch.arange(env.num_envs) < env.num_envs // 2, 0, env.takeoff_step)
    slip = env._reward_stance_slip()
    in_stance = env.ref_step < env.takeoff_step
    torch.testing.assert_close(slip, torch.where(in_stance, -shift, 0.0), atol=2e-4, rtol=0)
    assert slip[in_stance & (shift < 0)].min() > 0.039


def test_early_takeoff_ends_a_hop_during_the_planned_stance_only():
    """termination.early_takeoff: a robot with no foot on the ground for that long while the plan is in stance
    ends its episode (early_takeoff_buf, the early_takeoff reward); one as long in the air past the take-off
    does not, nor one standing; the deployment form turns it off."""
    env = _env(n=4, termination__early_takeoff=0.04, rewards__scales__early_takeoff=-10.0)
    assert env.cfg.deployment().termination.early_takeoff == 0.0
    qpos = env.sim.state.qpos.clone()
    qpos[:, 7:] = env.default_joint_pos
    qpos[:, 2] = torch.tensor([0.36, 0.36, 0.27, 0.27])  # robots 0, 1 held 9 cm over standing height
    env.sim.reset(torch.arange(4), qpos, torch.zeros(4, 18))
    env.episode_length_buf[:] = 0
    env.trigger_step[:] = torch.tensor([100, -env.takeoff_step, 100, 100])  # robot 1's plan is at its take-off
    ended = torch.zeros(4, dtype=torch.bool)
    paid = torch.zeros(4)
    for _ in range(3):
        _, rew, dones, _ = env.step(torch.zeros(4, 12))
        ended |= dones & env.early_takeoff_buf
        paid += torch.where(env.early_takeoff_buf, rew, 0.0)
    assert ended.tolist() == [True, False, False, False]
    assert paid[0] < -10.0 * env.step_dt * 0.5
    assert "early_takeoff_rate" in env.extras["episode"]


def test_early_takeoff_can_count_a_lifted_pair():
    """termination.early_takeoff_feet = 2: two feet in the air during the planned stance are enough to end it."""
    env = _env(n=2, termination__early_takeoff=0.04, termination__early_takeoff_feet=2)
    qpos = env.sim.state.qpos.clone()
    qpos[:, 7:] = env.default_joint_pos
    qpos[:, 2] = 0.27
    qpos[0, 3:7] = torch.tensor([math.cos(0.15), 0.0, math.sin(0.15), 0.0])  # pitched 0.3 rad: the hind feet up
    env.sim.reset(torch.arange(2), qpos, torch.zeros(2, 18))
    env.episode_length_buf[:] = 0
    env.trigger_step[:] = 100
    lifted = (~env.state.foot_contact.bool()).sum(-1)
    assert lifted.tolist()[0] >= 2 and lifted.tolist()[1] == 0
    ended = torch.zeros(2, dtype=torch.bool)
    for _ in range(2):
        _, _, dones, _ = env.step(torch.zeros(2, 12))
        ended |= dones & env.early_takeoff_buf
    assert ended.tolist() == [True, False]


def test_tracking_lost_ends_and_pays_once_the_trunk_is_off_the_plan():
    """termination.max_base_pos_error with rewards.scales.tracking_lost: a trunk put 0.3 m behind the plan after the
    trigger ends its episode as tracking_lost (and pays the term); one on the plan does not; the rate is logged."""
    env = _env(n=2, termination__max_base_pos_error=0.2, rewards__scales__tracking_lost=-10.0)
    qpos = env.sim.state.qpos.clone()
    qpos[:, 7:] = env.default_joint_pos
    qpos[:, :3] = env.ref_base_pos[0] + env.env_origins
    qpos[0, 0] -= 0.3  # robot 0 0.3 m behind the planned trunk
    env.sim.reset(torch.arange(2), qpos, torch.zeros(2, 18))
    env.episode_length_buf[:] = 0
    env.trigger_step[:] = -1  # triggered: the tracking window is open
    _, rew, dones, _ = env.step(torch.zeros(2, 12))
    assert env.tracking_lost_buf.tolist() == [True, False]
    assert dones.tolist()[0] and not dones.tolist()[1]
    assert rew[0] < rew[1] - 10.0 * env.step_dt * 0.5
    assert "tracking_lost_rate" in env.extras["episode"]


def test_advantage_mask_drops_the_samples_before_the_planned_takeoff():
    """advantage_mask("before_takeoff"): 0 for the standing wait and the stance (reference phase below the
    take-off's), 1 from the take-off on, over any leading shape of stored observations; an unknown name is refused."""
    env = _env(n=3)
    i = env.privileged_obs_layout["phase"].start
    takeoff = env.takeoff_step / (env.ref_len - 1)
    priv = torch.zeros(2, 3, env.num_privileged_obs)
    priv[..., i] = torch.tensor([0.0, takeoff - 0.01, takeoff + 0.01])
    mask = env.advantage_mask({"privileged": priv}, "before_takeoff")
    assert mask.shape == (2, 3)
    assert mask[0].tolist() == [0.0, 0.0, 1.0] and mask[1].tolist() == [0.0, 0.0, 1.0]
    with pytest.raises(ValueError, match="unknown mask"):
        env.advantage_mask({"privileged": priv}, "stance")
