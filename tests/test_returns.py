"""envs.base.returns: a checkpoint's first-episode returns on its own training env."""

from __future__ import annotations

import pytest

from envs.base.returns import END_KINDS, main

SHIPPED = "resources/policies/a1_jump_flat"


@pytest.fixture(scope="module")
def shipped():
    return main(["--task", "a1_jump_flat", "--load_run", SHIPPED, "--num_envs", "8", "--std", "0"])


def test_every_world_ends_once_and_is_counted_once(shipped):
    assert shipped.num_worlds == 8
    assert sum(shipped.ends.values()) == pytest.approx(1.0)
    assert set(shipped.ends) == {*END_KINDS, "other"}


def test_the_shipped_flat_policy_jumps_its_plan_and_earns_more_with_less_noise(shipped):
    """The shipped flat policy, deterministic, on its own task: every episode runs to its time-out, about 0.8 m
    forward; PPO-sized noise on every action (0.5, its training std) costs it return."""
    assert shipped.ends["time_out"] == 1.0
    assert 0.7 < shipped.distance < 0.9
    noisy = main(["--task", "a1_jump_flat", "--load_run", SHIPPED, "--num_envs", "8", "--std", "0.5"])
    assert noisy.ret < shipped.ret
    assert shipped.discounted < shipped.ret
