"""domain_rand.foot_pull: a training disturbance like the evaluation's elastic band (one foot pulled by a spring
toward an anchor on a random side), drawn per episode; off in the deployment form."""

from __future__ import annotations

import pytest
import torch

from envs import task_registry


def _env(prob: float, num_envs: int = 8):
    cfg = task_registry.get("a1_jump_rough").task_cfg()
    cfg.env.num_envs = num_envs
    cfg.terrain.kind = "flat"
    cfg.sim.nthread = 1
    cfg.observations.add_noise = False
    cfg.init_state.joint_noise = 0.0
    cfg.init_state.reference_init_prob = cfg.init_state.landing_init_prob = 0.0
    cfg.domain_rand.trigger_jitter = False
    cfg.domain_rand.foot_pull_prob = prob
    env, _ = task_registry.make_env("a1_jump_rough", env_cfg=cfg)
    env.reset()
    return env


def _lateral_after(env, steps: int = 30) -> torch.Tensor:
    for _ in range(steps):  # zero actions: the plan's own joint targets (the jump is made, the pull acts on it)
        env.step(torch.zeros(env.num_envs, env.num_actions))
    return env.state.base_pos[:, 1] - env.env_origins[:, 1]


def test_the_pull_drags_the_robot_toward_its_anchor() -> None:
    pulled = _env(1.0)
    cfg = pulled.cfg.domain_rand
    lo, hi = cfg.foot_pull_stiffness
    assert bool(((pulled.pull_stiffness >= lo) & (pulled.pull_stiffness <= hi)).all())
    side = torch.sign(pulled.pull_anchor[:, 1] - pulled.env_origins[:, 1])
    assert set(side.tolist()) == {-1.0, 1.0}  # both sides drawn over 8 worlds (seeded)
    y_pulled = _lateral_after(pulled)
    pulled.sim.close()
    free = _env(0.0)
    assert bool((free.pull_stiffness == 0).all())
    y_free = _lateral_after(free)
    free.sim.close()
    assert float(y_free.abs().max()) < 0.02  # the plan's jump is straight
    drift = (y_pulled - y_free) * side
    assert bool((drift > 0.0).all()), drift  # every world moved toward its anchor's side


def test_the_pull_is_drawn_per_episode_on_both_reset_paths() -> None:
    env = _env(0.5, num_envs=64)
    on = env.pull_stiffness > 0
    assert 0.2 < float(on.float().mean()) < 0.8
    before = env.pull_anchor.clone()
    env._reset_where(torch.ones(env.num_envs, dtype=torch.bool))  # the GPU path draws for every world
    assert not torch.allclose(before, env.pull_anchor)
    assert 0.2 < float((env.pull_stiffness > 0).float().mean()) < 0.8
    env.sim.close()


@pytest.mark.parametrize("task", ["a1_jump_rough", "a1_jump_rough_norelax"])
def test_the_deployment_form_has_no_pull(task: str) -> None:
    cfg = task_registry.get(task).task_cfg()
    cfg.domain_rand.foot_pull_prob = 0.3
    assert cfg.deployment().domain_rand.foot_pull_prob == 0.0
    assert cfg.evaluation(4, 3.0).domain_rand.foot_pull_prob == 0.0
