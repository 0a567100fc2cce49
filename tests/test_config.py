"""Config classes: subclassing, validation of names and types, dict round trips, the registry's errors."""

from __future__ import annotations

import pytest

import envs  # noqa: F401
from envs.a1.a1_jump_config import A1JumpFlatCfg, A1JumpNarrowCfg, A1JumpRoughCfg
from envs.base.jump_config import JumpTaskCfg, JumpTrainCfg
from legged_jump.rl.runner import train_cfg_to_dict
from legged_jump.utils.config import class_to_dict, update_from_dict, validate_config
from legged_jump.utils.task_registry import task_registry


def test_subclass_changes_only_its_fields():
    flat, rough, narrow = A1JumpFlatCfg(), A1JumpRoughCfg(), A1JumpNarrowCfg()
    assert flat.rewards.relaxation is False and rough.rewards.relaxation is True
    assert flat.terrain.kind == "flat" and rough.terrain.kind == "discrete_obstacles"
    # the rough tasks' critic sees the feet against their footholds (session 8); the flat ones' does not
    assert rough.observations.critic_footholds is True and flat.observations.critic_footholds is False
    assert narrow.reference.landing == "narrow" and narrow.terrain.kind == "flat"
    # untouched fields inherit the base values (Table I)
    assert rough.rewards.scales.base_pos == 5.0 and rough.rewards.sigmas.joint_pos_landing == 2.0


def test_the_rough_tasks_train_with_the_mirror_loss():
    """Session 9: rsl-rl's mirror loss (weight ROUGH_MIRROR_LOSS) held the rough policies on their footholds; the
    flat tasks train without it, and mirrored samples stay off everywhere."""
    from envs.a1.a1_jump_config import ROUGH_MIRROR_LOSS

    for task in ("a1_jump_rough", "a1_jump_rough_norelax"):
        sym = train_cfg_to_dict(task_registry.get_cfgs(task)[1])["algorithm"]["symmetry_cfg"]
        assert sym["use_mirror_loss"] is True and sym["mirror_loss_coeff"] == ROUGH_MIRROR_LOSS == 5.0
        assert sym["use_data_augmentation"] is False
    for task in ("a1_jump_flat", "a1_jump_narrow", "a1_jump_wide"):
        assert train_cfg_to_dict(task_registry.get_cfgs(task)[1])["algorithm"]["symmetry_cfg"] is None


def test_instances_do_not_share_state():
    a, b = JumpTaskCfg(), JumpTaskCfg()
    a.rewards.scales.base_pos = 1.0
    assert b.rewards.scales.base_pos == 5.0


def test_typo_in_subclass_fails_at_startup():
    class Typo(JumpTaskCfg):
        class rewards(JumpTaskCfg.rewards):
            relaxaton = False  # typo

    with pytest.raises(ValueError, match="unknown field 'rewards.relaxaton'"):
        validate_config(Typo(), JumpTaskCfg(), open_sections=("rewards.scales",))


def test_wrong_type_fails_at_startup():
    cfg = JumpTaskCfg()
    cfg.control.kp = "twenty"
    with pytest.raises(ValueError, match="control.kp"):
        validate_config(cfg, JumpTaskCfg())


def test_new_reward_term_is_allowed_but_must_be_numeric():
    cfg = JumpTaskCfg()
    cfg.rewards.scales.my_new_term = 0.5
    validate_config(cfg, JumpTaskCfg(), open_sections=("rewards.scales",))
    cfg.rewards.scales.my_new_term = "big"
    with pytest.raises(ValueError, match="must be a number"):
        validate_config(cfg, JumpTaskCfg(), open_sections=("rewards.scales",))


def test_dict_round_trip_and_unknown_key():
    cfg = JumpTaskCfg()
    d = class_to_dict(cfg)
    assert d["rewards"]["scales"]["joint_torque"] == -1e-5
    other = JumpTaskCfg()
    d["control"]["kd"] = 0.5
    update_from_dict(other, d)
    assert other.control.kd == 0.5
    with pytest.raises(KeyError, match="control.kpp"):
        update_from_dict(other, {"control": {"kpp": 1.0}})


def test_train_cfg_matches_table_ii_and_rsl_rl_layout():
    d = train_cfg_to_dict(JumpTrainCfg())
    alg = d["algorithm"]
    assert (alg["value_loss_coef"], alg["entropy_coef"], alg["clip_param"]) == (1.0, 0.01, 0.2)
    assert (alg["num_learning_epochs"], alg["num_mini_batches"], alg["schedule"]) == (5, 4, "adaptive")
    assert (alg["gamma"], alg["lam"], alg["max_grad_norm"]) == (0.99, 0.95, 1.0)
    assert d["actor"]["hidden_dims"] == [512, 256, 128] and d["critic"]["activation"] == "elu"
    assert d["num_steps_per_env"] == 24 and d["max_iterations"] == 15000
    assert d["obs_groups"]["critic"] == ["policy", "privileged"]


def test_unknown_task_lists_known_ones():
    with pytest.raises(KeyError) as err:
        task_registry.get("a1_jump_moon")
    for name in ["a1_jump_flat", "a1_jump_rough_norelax", "a1_jump_rough", "a1_jump_narrow", "a1_jump_wide"]:
        assert name in str(err.value)


def test_command_line_overrides_are_validated():
    from legged_jump.utils.helpers import parse_overrides

    cfg = JumpTaskCfg()
    update_from_dict(cfg, parse_overrides(["rewards.tracking_form=legged_gym", "control.kd=0.5"]))
    assert cfg.rewards.tracking_form == "legged_gym" and cfg.control.kd == 0.5
    with pytest.raises(KeyError, match="rewards.tracking_fom"):
        update_from_dict(cfg, parse_overrides(["rewards.tracking_fom=x"]))


def test_train_prefix_overrides_reach_the_train_config_only():
    from legged_jump.utils.task_registry import split_overrides

    task, train = split_overrides(["control.kd=0.5", "train.actor.distribution_cfg.init_std=0.5"])
    assert task == {"control": {"kd": 0.5}}
    train_cfg = JumpTrainCfg()
    update_from_dict(train_cfg, train)
    assert train_cfg.actor.distribution_cfg.init_std == 0.5
    with pytest.raises(KeyError, match="algorithm.entropy_cof"):
        update_from_dict(JumpTrainCfg(), split_overrides(["train.algorithm.entropy_cof=0"])[1])


def test_task_flight_bound_matches_the_planner_default_so_shipped_plans_are_used():
    from legged_jump.planning import PlannerCfg

    assert JumpTaskCfg().reference.min_flight_time == PlannerCfg().t_flight_bounds[0]


def test_a1_tasks_carry_the_training_aids_and_the_paper_task_none():
    for name in ["a1_jump_flat", "a1_jump_rough_norelax", "a1_jump_rough", "a1_jump_narrow", "a1_jump_wide"]:
        env_cfg, train_cfg = task_registry.get_cfgs(name)
        assert env_cfg.control.action_offset == "reference" and env_cfg.control.feedforward, name
        assert env_cfg.init_state.reference_init_prob == 0.5 and env_cfg.termination.max_base_pos_error == 0.25
        assert train_cfg.actor.distribution_cfg.init_std == 0.5
    paper, paper_train = task_registry.get_cfgs("a1_jump_flat_paper")
    assert paper.control.action_offset == "default" and not paper.control.feedforward
    assert paper.init_state.reference_init_prob == 0.0 and paper.termination.max_base_pos_error == 0.0
    assert paper.rewards.tracking_form == "paper" and paper_train.actor.distribution_cfg.init_std == 1.0
    assert JumpTrainCfg().actor.distribution_cfg.init_std == 1.0  # the base class is untouched
