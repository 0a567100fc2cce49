"""Is a difference between two policies' cells beyond the trial noise?

Issue 22 asks for "proposed > ablation beyond the 20-trial noise, on falls alone as well as on the strict score".
With 20 trials a cell a success rate moves in steps of 0.05 and two draws of the same policy differ by 0.1-0.2
(docs/results.md), so an eyeballed gap says little. Each comparison here is a 2 x 2 table (successes and the rest,
for two policies on the same cell) tested with Fisher's exact test (scipy), two-sided: the probability, if both
policies had the same rate, of a split at least as uneven as the one measured. Counted per trial: strict successes
(outcome ``S``; a weak success counts 0.8 in the headline score but is not a success here) and falls
(:func:`legged_jump.eval.scoring.fail_kind` ``fall``: tipped over or never stabilised).
"""

from __future__ import annotations

from dataclasses import dataclass

from scipy.stats import fisher_exact

ALPHA = 0.05  # "beyond the noise": p below this


@dataclass(frozen=True)
class CountDifference:
    """One count (successes or falls) of one cell for two policies, and Fisher's two-sided p of the split."""

    first: int
    second: int
    trials_first: int
    trials_second: int
    p: float

    @property
    def beyond_noise(self) -> bool:
        return self.p < ALPHA

    def __str__(self) -> str:
        return f"{self.first}/{self.trials_first} vs {self.second}/{self.trials_second}, p {self.p:.3f}"


def count_difference(first: int, trials_first: int, second: int, trials_second: int) -> CountDifference:
    """Fisher's exact test on ``first`` of ``trials_first`` against ``second`` of ``trials_second``.

    Raises:
        ValueError: a count below 0 or above its trials, or a policy with no trials.
    """
    for k, n in ((first, trials_first), (second, trials_second)):
        if n < 1 or not 0 <= k <= n:
            raise ValueError(f"a count must lie in [0, trials] with at least one trial, got {k} of {n}")
    _, p = fisher_exact([[first, trials_first - first], [second, trials_second - second]], alternative="two-sided")
    return CountDifference(first, second, trials_first, trials_second, float(min(1.0, p)))


def cell_differences(first: dict, second: dict) -> dict[str, CountDifference]:
    """Strict successes and falls of one cell (two ``results.json`` cell records of the same key)."""
    if first["key"] != second["key"]:
        raise ValueError(f"cells {first['key']!r} and {second['key']!r} are not the same cell")
    n1, n2 = first["num_trials"], second["num_trials"]
    falls = [c.get("fails", {}).get("fall") for c in (first, second)]
    out = {"success": count_difference(first["counts"]["S"], n1, second["counts"]["S"], n2)}
    if None not in falls:  # results written before the fail split have no fall count
        out["falls"] = count_difference(falls[0], n1, falls[1], n2)
    return out
