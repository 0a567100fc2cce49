"""Landing evaluation: the paper's Sec. III-B experiments in simulation, on any policy.

    from legged_jump.eval import build_cells, evaluate, write_outputs, EvalCfg, Thresholds

* :mod:`~legged_jump.eval.scenarios`: planks under the planned landing spots of chosen feet, trial perturbations;
* :mod:`~legged_jump.eval.scoring`: S / WS / M (missed the plank) / F with every threshold in :class:`Thresholds`;
* :mod:`~legged_jump.eval.energy`: per-leg joint energy at the physics rate;
* :mod:`~legged_jump.eval.scene`: a trial's scene (planks, platform, board, friction on the task's robot);
* :mod:`~legged_jump.eval.runner`: batched rollouts of those scenes on the run's backend, the elastic band;
* :mod:`~legged_jump.eval.policies`: the policy a batch runs (checkpoint, exported file, built-in), checked;
* :mod:`~legged_jump.eval.suites`: the registered suites (``landing``, ``slippery``, ``band``, ``flat``), one file
  each, and :func:`register_suite` for a new one;
* :mod:`~legged_jump.eval.suite`: cells from the suites, the batch loop over trials;
* :mod:`~legged_jump.eval.records`: the per-trial and per-cell result records, scoring them again;
* :mod:`~legged_jump.eval.report`: results.json, the Markdown report, clips, comparison, staged output folders;
* :mod:`~legged_jump.eval.traces`: kept trial traces on disk (traces.npz);
* :mod:`~legged_jump.eval.plots`: the paper's figures (imported lazily: it loads matplotlib);
* :mod:`~legged_jump.eval.cli`: the ``evaluate.py`` command line.
"""

from legged_jump.eval.cli import main
from legged_jump.eval.energy import cumulative_energy, energy_between, joint_power, leg_energy
from legged_jump.eval.policies import PolicyFileError, PolicyMismatchError, load_policy, zero_policy
from legged_jump.eval.records import rescore
from legged_jump.eval.report import OutputDirError, compare_results, staged_out_dir, write_outputs
from legged_jump.eval.runner import BandCfg, elastic_band_force
from legged_jump.eval.scenarios import (
    FEET,
    PAPER_HEIGHTS,
    PAPER_SCENARIOS,
    SCENARIOS,
    Cell,
    PlankCfg,
    RandomisationCfg,
    Scenario,
    Trial,
    make_planks,
    parse_heights,
    parse_scenario,
    parse_scenarios,
    planned_touchdown_feet,
    sample_trials,
)
from legged_jump.eval.scoring import (
    FAIL,
    MISSED,
    OUTCOMES,
    SUCCESS,
    WEAK_SUCCESS,
    Thresholds,
    TrialResult,
    TrialTrace,
    score_trial,
)
from legged_jump.eval.suite import EvalCfg, EvalRun, PolicySource, build_cells, evaluate
from legged_jump.eval.suites import CellRequest, Suite, register_suite, suite_names, unregister_suite

__all__ = [
    "FAIL",
    "FEET",
    "MISSED",
    "OUTCOMES",
    "PAPER_HEIGHTS",
    "PAPER_SCENARIOS",
    "SCENARIOS",
    "SUCCESS",
    "WEAK_SUCCESS",
    "BandCfg",
    "Cell",
    "CellRequest",
    "EvalCfg",
    "EvalRun",
    "OutputDirError",
    "PlankCfg",
    "PolicyFileError",
    "PolicyMismatchError",
    "PolicySource",
    "RandomisationCfg",
    "Scenario",
    "Suite",
    "Thresholds",
    "Trial",
    "TrialResult",
    "TrialTrace",
    "build_cells",
    "compare_results",
    "cumulative_energy",
    "elastic_band_force",
    "energy_between",
    "evaluate",
    "joint_power",
    "leg_energy",
    "load_policy",
    "main",
    "make_planks",
    "parse_heights",
    "parse_scenario",
    "parse_scenarios",
    "planned_touchdown_feet",
    "sample_trials",
    "register_suite",
    "rescore",
    "score_trial",
    "staged_out_dir",
    "suite_names",
    "unregister_suite",
    "write_outputs",
    "zero_policy",
]
