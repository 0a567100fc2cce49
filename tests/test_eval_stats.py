"""legged_jump.eval.stats: Fisher's exact test on two policies' counts of one cell, and its place in the comparison."""

import math

import pytest

from legged_jump.eval.report import comparison_table
from legged_jump.eval.stats import cell_differences, count_difference


def _two_sided_fisher(a: int, n1: int, b: int, n2: int) -> float:
    """By hand: the sum of the hypergeometric probabilities of every split no likelier than the measured one."""
    k, n = a + b, n1 + n2
    prob = lambda x: math.comb(n1, x) * math.comb(n2, k - x) / math.comb(n, k)  # noqa: E731
    observed = prob(a)
    return sum(prob(x) for x in range(max(0, k - n2), min(k, n1) + 1) if prob(x) <= observed * (1 + 1e-7))


@pytest.mark.parametrize("a,b", [(20, 10), (13, 19), (7, 13), (0, 18), (5, 5)])
def test_count_difference_is_fishers_exact_test(a, b):
    d = count_difference(a, 20, b, 20)
    assert d.p == pytest.approx(_two_sided_fisher(a, 20, b, 20), rel=1e-9)
    assert (d.first, d.second) == (a, b)


def test_beyond_noise_at_twenty_trials():
    """At 20 trials a cell, 15 vs 20 successes is beyond the noise (p 0.047) and 14 vs 19 is not (p 0.091): the gap
    the issue's "beyond the 20-trial noise" needs is about five to six trials of twenty."""
    assert count_difference(15, 20, 20, 20).beyond_noise
    assert count_difference(15, 20, 20, 20).p == pytest.approx(0.0471, abs=1e-4)
    assert not count_difference(14, 20, 19, 20).beyond_noise
    assert not count_difference(10, 20, 10, 20).beyond_noise and count_difference(10, 20, 10, 20).p == 1.0


def test_count_difference_refuses_impossible_counts():
    with pytest.raises(ValueError, match="count"):
        count_difference(21, 20, 3, 20)
    with pytest.raises(ValueError, match="trial"):
        count_difference(0, 0, 3, 20)


def _cell(key: str, s: int, falls: int, n: int = 20) -> dict:
    return {"key": key, "suite": "landing", "scenario": key.split("/")[1].split("@")[0], "groups": [["FR"]],
            "height": 0.16, "num_trials": n, "success_rate": s / n, "miss_rate": 0.0, "fall_rate": falls / n,
            "counts": {"S": s, "WS": 0, "M": 0, "F": n - s}, "fails": {"fall": falls, "touch": n - s - falls,
                                                                       "other": 0},
            "mean": {"jump_distance": 0.8, "landing_error": 0.1, "max_abs_roll": 0.2, "energy_landing": {}}}


def test_cell_differences_split_successes_and_falls():
    a, b = _cell("landing/front@0.16", 2, 18), _cell("landing/front@0.16", 6, 0)
    d = cell_differences(a, b)
    assert not d["success"].beyond_noise  # 2 vs 6 of 20
    assert d["falls"].beyond_noise and d["falls"].first == 18  # 18 vs 0 falls
    with pytest.raises(ValueError, match="same cell"):
        cell_differences(a, _cell("landing/hind@0.16", 2, 0))
    old = dict(a)
    del old["fails"]  # results written before the fail split: no falls test, the successes still
    assert set(cell_differences(old, b)) == {"success"}


def test_two_policy_comparison_names_the_cells_beyond_the_noise():
    meta = {"sim_dt": 0.005}
    first = {"meta": meta, "cells": [_cell("landing/front@0.16", 2, 18), _cell("landing/hind@0.16", 10, 0)]}
    second = {"meta": meta, "cells": [_cell("landing/front@0.16", 15, 0), _cell("landing/hind@0.16", 11, 1)]}
    table = comparison_table({"ablation": first, "proposed": second})
    front = next(line for line in table.splitlines() if line.startswith("| landing/front@0.16"))
    assert front.count("*") == 2  # successes and falls both beyond the noise
    assert "on S: landing/front@0.16 (proposed); on falls: landing/front@0.16 (proposed)" in table
    hind = next(line for line in table.splitlines() if line.startswith("| landing/hind@0.16"))
    assert "*" not in hind
    first_table = table.split("Means per cell")[0]
    rows = [line for line in first_table.splitlines() if line.startswith("| landing")]
    assert {row.count("|") for row in rows} == {6}  # every row of the first table has the header's five columns
