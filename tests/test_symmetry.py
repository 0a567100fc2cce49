"""Left-right symmetry: the joint mirror read from the MJCF, mirrored MuJoCo states giving mirrored observations, the
refusal of an asymmetric task, and rsl-rl's PPO training with mirrored samples."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

import envs  # noqa: F401
from envs.a1.a1_jump_config import A1JumpNarrowCfg
from envs.base.jump_env import FOOTHOLD_OBS, OBS_MIRROR, POLICY_OBS, PRIVILEGED_OBS
from envs.base.symmetry import PLAN_ASYMMETRY_TOL, JumpMirror, mirror_samples
from legged_jump.conventions import LEGS
from legged_jump.rl.runner import make_runner, make_task_runner, train_cfg_to_dict
from legged_jump.sim import build_model
from legged_jump.sim.mirror import mirror_axial, mirror_joint_map, mirror_leg_order, mirror_polar, mirror_quat
from legged_jump.utils.task_registry import task_registry


def _env(n: int = 4, critic_footholds: bool = False, **reference):
    cfg = A1JumpNarrowCfg()
    cfg.env.num_envs = n
    cfg.observations.critic_footholds = critic_footholds
    cfg.observations.add_noise = False
    cfg.domain_rand.randomize_friction = False
    cfg.sim.nthread = 1
    for k, v in reference.items():
        setattr(cfg.reference, k, v)
    env, _ = task_registry.make_env("a1_jump_narrow", env_cfg=cfg)
    return env


@pytest.fixture(scope="module")
def env():
    e = _env()
    yield e
    e.sim.close()


def test_the_a1_joint_mirror_comes_from_its_mjcf():
    """FR <-> FL and RR <-> RL; the abduction joints (axis x) change sign, thigh and calf (axis y) do not."""
    perm, sign = mirror_joint_map(build_model(), LEGS)
    np.testing.assert_array_equal(perm, [3, 4, 5, 0, 1, 2, 9, 10, 11, 6, 7, 8])
    np.testing.assert_array_equal(sign, [-1, 1, 1] * 4)
    np.testing.assert_array_equal(mirror_leg_order(LEGS), [1, 0, 3, 2])
    with pytest.raises(ValueError, match="mirror partner"):
        mirror_leg_order(["FR", "FL", "RR", "XX"])


def test_every_observation_term_says_how_it_mirrors():
    assert {name for name, _ in POLICY_OBS + PRIVILEGED_OBS + FOOTHOLD_OBS} == set(OBS_MIRROR)


def _mirrored_state(qpos: torch.Tensor, qvel: torch.Tensor, origin_from: torch.Tensor, origin_to: torch.Tensor,
                    m: JumpMirror) -> tuple[torch.Tensor, torch.Tensor]:
    """The MuJoCo state (free base + joints) reflected in the x-z plane through ``origin_from``, placed at
    ``origin_to``. qvel's angular part is in the body frame, which the reflection maps to the mirrored body frame."""
    qp, qv = qpos.clone(), qvel.clone()
    qp[:3] = origin_to + mirror_polar(qpos[:3] - origin_from)
    qp[3:7] = mirror_quat(qpos[3:7])
    qp[7:] = m.joints(qpos[7:])
    qv[:3] = mirror_polar(qvel[:3])
    qv[3:6] = mirror_axial(qvel[3:6])
    qv[6:] = m.joints(qvel[6:])
    return qp, qv


def test_mirrored_states_give_mirrored_observations(env):
    """World 1 is world 0 mirrored (pose, velocities, previous action): MuJoCo's observations of it are the mirror
    of world 0's, term by term; the plan's joint angles agree up to the plan's own asymmetry."""
    m = JumpMirror(env)
    rng = np.random.default_rng(3)
    qpos = torch.zeros(env.num_envs, env.nq)
    qpos[:, :3] = env.env_origins + torch.tensor([0.05, 0.03, 0.28])
    axis = torch.as_tensor(rng.normal(size=3), dtype=torch.float)
    axis /= axis.norm()
    qpos[:, 3:7] = torch.cat([torch.tensor([math.cos(0.1)]), math.sin(0.1) * axis])
    qpos[:, 7:] = env.default_joint_pos + torch.as_tensor(rng.uniform(-0.2, 0.2, 12), dtype=torch.float)
    qvel = torch.as_tensor(rng.uniform(-1, 1, (env.num_envs, env.nv)), dtype=torch.float)
    qpos[1], qvel[1] = _mirrored_state(qpos[0], qvel[0], env.env_origins[0], env.env_origins[1], m)
    env.sim.reset(torch.arange(env.num_envs), qpos, qvel)
    env.trigger_step[:] = 10
    env.episode_length_buf[:] = 20
    env.ref_step[:] = env.takeoff_step - 3  # deep in the push, where the plan is least symmetric
    env.actions[0] = torch.as_tensor(rng.normal(size=12), dtype=torch.float)
    env.actions[1] = m.joints(env.actions[0])
    env._compute_observations()
    obs = env.get_observations()
    mirrored = m.observations(obs[0:1])
    ref_slice = env.policy_obs_layout["ref_joint_pos"]
    got, want = obs["policy"][1].clone(), mirrored["policy"][0].clone()
    assert float((got[ref_slice] - want[ref_slice]).abs().max()) <= PLAN_ASYMMETRY_TOL
    got[ref_slice] = want[ref_slice] = 0.0
    torch.testing.assert_close(got, want, atol=2e-5, rtol=1e-5)
    # the trunk-position error is measured from the plan's trunk, which drifts a few mm sideways: off by twice that
    got, want = obs["privileged"][1], mirrored["privileged"][0]
    plan_y = env.ref_base_pos[env.ref_step[0], 1]
    want = want + torch.nn.functional.one_hot(torch.tensor(env.privileged_obs_layout["base_pos_error"].start + 1),
                                              len(want)) * 2 * plan_y
    torch.testing.assert_close(got, want, atol=2e-5, rtol=1e-5)


def test_mirror_samples_appends_the_mirror_and_is_its_own_inverse(env):
    obs = env.get_observations()
    actions = torch.randn(env.num_envs, 12)
    aug_obs, aug_act = mirror_samples(env, obs, actions)
    assert aug_obs.batch_size[0] == 2 * env.num_envs and aug_act.shape == (2 * env.num_envs, 12)
    torch.testing.assert_close(aug_obs[: env.num_envs]["policy"], obs["policy"])
    twice, twice_act = mirror_samples(env, aug_obs[env.num_envs:], aug_act[env.num_envs:])
    torch.testing.assert_close(twice[env.num_envs:]["privileged"], obs["privileged"])
    torch.testing.assert_close(twice_act[env.num_envs:], actions)
    assert mirror_samples(env, None, actions)[0] is None


def test_symmetry_refuses_a_jump_to_the_side(tmp_path):
    """Directly, and when training starts: before the run folder is written, not after the first rollout."""
    side = _env(n=2, lateral=0.2, landing="default")
    with pytest.raises(ValueError, match="straight ahead"):
        JumpMirror(side)
    _, train_cfg = task_registry.get_cfgs("a1_jump_narrow")
    train_cfg.algorithm.symmetry_cfg.use_data_augmentation = True
    with pytest.raises(ValueError, match="straight ahead"):
        make_task_runner(side, "a1_jump_narrow", train_cfg=train_cfg, log_root=tmp_path)
    assert not any(tmp_path.iterdir())
    side.sim.close()


def test_ppo_learns_with_mirrored_samples(env, tmp_path):
    """rsl-rl's real PPO with the Symmetry extension: the mirror loss is computed and training runs."""
    _, train_cfg = task_registry.get_cfgs("a1_jump_narrow")
    train_cfg.runner.num_steps_per_env = 4
    sym = train_cfg.algorithm.symmetry_cfg
    sym.use_data_augmentation = True
    cfg = train_cfg_to_dict(train_cfg)
    assert cfg["algorithm"]["symmetry_cfg"]["data_augmentation_func"] == "envs.base.symmetry:mirror_samples"
    runner = make_runner(env, cfg, log_dir=str(tmp_path))
    assert runner.alg.symmetry is not None and runner.alg.symmetry.use_data_augmentation
    runner.learn(1)
    assert (tmp_path / "model_0.pt").is_file()
    sym.use_data_augmentation = False
    assert train_cfg_to_dict(train_cfg)["algorithm"]["symmetry_cfg"] is None


def test_critic_foothold_terms_mirror_foot_by_foot():
    """With observations.critic_footholds the critic sees each foot's offset from its planned foothold: world 1
    mirrored from world 0 gives the mirrored offsets, the partner foot's with y flipped (the narrow plan's footholds
    are symmetric to a few mm)."""
    e = _env(n=2, critic_footholds=True)
    m = JumpMirror(e)
    qpos = torch.zeros(2, e.nq)
    qpos[:, :3] = e.env_origins + torch.tensor([0.3, 0.04, 0.3])
    qpos[:, 3] = 1.0
    qpos[:, 7:] = e.default_joint_pos + torch.linspace(-0.2, 0.2, 12)
    qvel = torch.zeros(2, e.nv)
    qpos[1], qvel[1] = _mirrored_state(qpos[0], qvel[0], e.env_origins[0], e.env_origins[1], m)
    e.sim.reset(torch.arange(2), qpos, qvel)
    e._compute_observations()
    obs = e.get_observations()
    sl = e.privileged_obs_layout["foothold_offset"]
    assert sl.stop - sl.start == 8 and e.num_privileged_obs == obs["privileged"].shape[1]
    got, want = obs["privileged"][1, sl], m.observations(obs[0:1])["privileged"][0, sl]
    torch.testing.assert_close(got, want, atol=0.01, rtol=0)
    feet = e.state.foot_pos[0, :, :2] - e.env_origins[0, :2] - e.ref_touchdown_feet_xy
    torch.testing.assert_close(obs["privileged"][0, sl], feet.flatten(), atol=1e-6, rtol=0)
    e.sim.close()


def test_the_symmetric_twin_has_its_mass_on_the_sagittal_plane(tmp_path):
    """The A1's trunk centre of mass sits 2.2 mm left; its twin's on the plane, the legs mirror images, the same
    total mass, joints and mirror map."""
    import mujoco

    from envs.base.symmetry import write_symmetric_robot
    from legged_jump import A1_XML

    a1 = mujoco.MjModel.from_xml_path(str(A1_XML))
    twin = mujoco.MjModel.from_xml_path(str(write_symmetric_robot(A1_XML, tmp_path / "twin.xml")))
    trunk = twin.body("trunk").id
    assert abs(a1.body_ipos[trunk, 1] - 0.002186) < 1e-9 and twin.body_ipos[trunk, 1] == 0.0
    assert twin.body_ipos[trunk, 0] == a1.body_ipos[trunk, 0]
    np.testing.assert_allclose(twin.body_subtreemass[trunk], a1.body_subtreemass[trunk])
    for leg, partner in (("FR", "FL"), ("RR", "RL")):
        for part in ("hip", "thigh", "calf"):
            b, p = twin.body(f"{leg}_{part}").id, twin.body(f"{partner}_{part}").id
            np.testing.assert_allclose(twin.body_ipos[b] * [1, -1, 1], twin.body_ipos[p], atol=1e-12)
            np.testing.assert_allclose(twin.body_inertia[b], twin.body_inertia[p], atol=1e-12)
    assert twin.nq == a1.nq and twin.nu == a1.nu
    np.testing.assert_array_equal(mirror_joint_map(twin, LEGS)[0], mirror_joint_map(a1, LEGS)[0])


def test_a_symmetric_robot_jumps_as_its_own_mirror_image(tmp_path, monkeypatch):
    """The whole task is mirror-equivariant: on the symmetric twin (and its plan, exactly symmetric), world 1 driven
    by the mirror image of world 0's controller stays world 0's mirror image for a whole episode -- the physics, every
    observation term (critic's foothold terms included) and every reward. This is what makes mirrored samples valid
    and what showed that the rough policies' one-sided drift comes from the policy, not the task (docs/training.md,
    session 9)."""
    from envs.a1.a1_jump_config import A1JumpRoughCfg
    from envs.base.symmetry import write_symmetric_robot
    from legged_jump import A1_XML

    monkeypatch.setenv("LEGGED_JUMP_CACHE", str(tmp_path / "plans"))
    cfg = A1JumpRoughCfg()
    cfg.asset.file = str(write_symmetric_robot(A1_XML, tmp_path / "twin.xml"))
    cfg.env.num_envs = 2
    cfg.terrain.kind = "flat"
    cfg.observations.add_noise = False
    cfg.observations.critic_footholds = True
    cfg.domain_rand.randomize_friction = False
    cfg.domain_rand.trigger_jitter = False
    cfg.init_state.joint_noise = 0.0
    cfg.init_state.reference_init_prob = cfg.init_state.landing_init_prob = 0.0
    cfg.sim.nthread = 1
    env, _ = task_registry.make_env("a1_jump_rough", env_cfg=cfg)
    m = JumpMirror(env)
    q = env.ref_joint_pos
    assert float((m.joints(q) - q).abs().max()) < 1e-6  # the twin's plan is symmetric to the solver's precision
    from legged_jump import RESOURCES_DIR
    from legged_jump.rl.playback import policy_from_checkpoint

    _, train_cfg = task_registry.get_cfgs("a1_jump_rough")  # the shipped proposed policy as the controller
    (ckpt,) = (RESOURCES_DIR / "policies" / "a1_jump_rough").glob("model_*.pt")  # a shipped folder holds one
    policy, _ = policy_from_checkpoint(env, train_cfg, ckpt)
    obs, _ = env.reset()
    origins = env.env_origins.clone()
    for _ in range(env.max_episode_length - 1):
        mirrored = m.observations(obs[0:1])
        for group in ("policy", "privileged"):
            # 1e-3: float32 rounding grows through the contacts (the session-17 policy: 1.2e-4 in one term)
            torch.testing.assert_close(obs[group][1], mirrored[group][0], atol=1e-3, rtol=1e-3)
        # world 1 runs the mirrored controller on its own observation: M pi(M o_1)
        actions = torch.stack([policy(obs)[0], m.joints(policy(m.observations(obs[1:2]))[0])])
        obs, rew, dones, _ = env.step(actions)
        torch.testing.assert_close(rew[1], rew[0], atol=1e-5, rtol=1e-5)
        y = env.state.base_pos[:, 1] - origins[:, 1]
        assert abs(float(y[0] + y[1])) < 1e-5  # mirror images to float precision (a drift is centimetres)
        assert bool(dones[0]) == bool(dones[1])
    env.sim.close()


def test_a_mirrored_checkpoint_is_the_mirror_image_of_the_policy(env, tmp_path):
    """pi'(o) = M pi(M o) and V'(o) = V(M o) for the actor and critic of a real rsl-rl checkpoint; Adam's moments
    follow; mirroring twice gives the checkpoint back."""
    from envs.base.symmetry import mirror_checkpoint

    _, train_cfg = task_registry.get_cfgs("a1_jump_narrow")
    cfg = train_cfg_to_dict(train_cfg)
    runner = make_runner(env, cfg, log_dir=None)
    runner.save(str(tmp_path / "model.pt"))
    ck = torch.load(tmp_path / "model.pt", weights_only=False)
    params = list(runner.alg.actor.parameters()) + list(runner.alg.critic.parameters())
    assert len(params) == len(ck["actor_state_dict"]) + len(ck["critic_state_dict"])
    gen = torch.Generator().manual_seed(1)
    ck["optimizer_state_dict"]["state"] = {  # Adam's moments as after some training, so their mirror is checked too
        i: {"step": torch.tensor(3.0), "exp_avg": torch.randn(p.shape, generator=gen),
            "exp_avg_sq": torch.rand(p.shape, generator=gen)} for i, p in enumerate(params)}
    mirrored = mirror_checkpoint(env, ck, cfg["obs_groups"])
    m = JumpMirror(env)
    obs = env.get_observations()
    obs["policy"] = obs["policy"] + torch.randn_like(obs["policy"])
    runner.alg.actor.load_state_dict(ck["actor_state_dict"])
    runner.alg.critic.load_state_dict(ck["critic_state_dict"])
    with torch.no_grad():
        want_a = m.joints(runner.alg.actor(m.observations(obs)))
        want_v = runner.alg.critic(m.observations(obs))
        runner.alg.actor.load_state_dict(mirrored["actor_state_dict"])
        runner.alg.critic.load_state_dict(mirrored["critic_state_dict"])
        torch.testing.assert_close(runner.alg.actor(obs), want_a, atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(runner.alg.critic(obs), want_v, atol=1e-5, rtol=1e-5)
    twice = mirror_checkpoint(env, mirrored, cfg["obs_groups"])
    for part in ("actor_state_dict", "critic_state_dict"):
        for k, v in ck[part].items():
            torch.testing.assert_close(twice[part][k], v)
    for i, st in ck["optimizer_state_dict"]["state"].items():
        for k in ("exp_avg", "exp_avg_sq"):
            torch.testing.assert_close(twice["optimizer_state_dict"]["state"][i][k], st[k])
        assert bool((mirrored["optimizer_state_dict"]["state"][i]["exp_avg_sq"] >= 0).all())
