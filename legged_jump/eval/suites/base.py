"""What an evaluation suite is, and the registry that ``evaluate.py --suite`` reads.

A suite is a small object: its name, the cells it builds from the evaluation settings, how a trial of its cells is
scored, and how its cells are reported (as a scenario x height grid, or one row per cell; with a roll / pitch
figure or not). The batch loop (:mod:`legged_jump.eval.suite`), the report (:mod:`legged_jump.eval.report`) and
the figures (:mod:`legged_jump.eval.plots`) ask the suite, never its name: before the registry, every new kind of
experiment grew an ``if / elif`` chain on suite names in three modules.

A new suite is one file under ``legged_jump/eval/suites/`` (a :class:`Suite` subclass decorated with
:func:`register_suite`) and one import line in ``legged_jump/eval/suites/__init__.py``; a script or a test can also
register one of its own before it calls the CLI. Its cells are plain :class:`~legged_jump.eval.scenarios.Cell`s:
planks under named feet (any scenario and height), a start platform, a soaped landing board, the floor's friction
range and the elastic band are all cell fields that the trial sampler and the rollout already honour.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, TypeVar

from legged_jump.eval.scenarios import Cell, Scenario, Trial
from legged_jump.eval.scoring import Thresholds, TrialResult, TrialTrace, score_trial

if TYPE_CHECKING:  # suite.py imports this module: the settings' type only for the checker
    from legged_jump.eval.suite import EvalCfg

__all__ = [
    "CellRequest",
    "Suite",
    "find_suite",
    "get_suite",
    "grid_suites",
    "parse_suites",
    "plank_score",
    "register_suite",
    "registered_suites",
    "report_form",
    "start_height",
    "suite_names",
    "unregister_suite",
]


@dataclass(frozen=True)
class CellRequest:
    """What every suite is asked to build its cells from: the command line's landing grid and the settings.

    ``scenarios`` and ``heights`` stay as given (text or lists): a suite that does not use them never parses them,
    so ``--suite flat`` does not refuse a ``--scenarios`` it has no use for.
    """

    scenarios: str | Sequence[str]
    heights: str | Sequence[float]
    cfg: EvalCfg


def plank_score(trace: TrialTrace, cell: Cell, trial: Trial, thresholds: Thresholds,
                torque_limit: float) -> TrialResult:
    """The protocol's S / WS / M / F on the cell's planks (:func:`~legged_jump.eval.scoring.score_trial`): what
    every built-in suite scores by, and what a cell of no registered suite (a test's scripted cell) gets."""
    return score_trial(trace, cell.scenario.groups, trial.planks, thresholds, torque_limit)


def start_height(scenario: Scenario, cfg: EvalCfg) -> float:
    """The start platform under a scenario's start stance: the paper's 10 cm box when a hind foot lands on a plank
    (the hind legs would otherwise reach for a plank above their start height), else none (0)."""
    return cfg.planks.start_platform_height if scenario.uses_hind_feet else 0.0


class Suite(ABC):
    """One kind of experiment.

    Class attributes (a subclass sets them; the defaults suit a suite of a few named cells):
        name: what ``--suite`` takes and the first part of every cell key (``<name>/<scenario>[@<height>]``).
        summary: one line for ``evaluate.py --help`` and the docs.
        in_all: whether ``--suite all`` runs it.
        grid: report its cells as a scenario x height table with per-height means and draw the success polar
            (the paper's Fig. 4); otherwise each cell is a row of the other-suites table.
        roll_pitch_figure: draw base roll and pitch of its first kept trace (the paper's Fig. 9 / 10).
    """

    name: ClassVar[str]
    summary: ClassVar[str]
    in_all: ClassVar[bool] = True
    grid: ClassVar[bool] = False
    roll_pitch_figure: ClassVar[bool] = True

    @abstractmethod
    def cells(self, request: CellRequest) -> list[Cell]:
        """The suite's cells, in a fixed order: the trials are drawn cell by cell in that order, so it fixes them."""

    def cell(self, scenario: Scenario, height: float = 0.0, **fields: Any) -> Cell:
        """A cell of this suite (``fields``: the other :class:`Cell` fields, e.g. ``band=True``)."""
        return Cell(self.name, scenario, height, **fields)

    def score(self, trace: TrialTrace, cell: Cell, trial: Trial, thresholds: Thresholds,
              torque_limit: float) -> TrialResult:
        """Score one trial of one of this suite's cells; by default the protocol's plank scoring
        (:func:`plank_score`). Its result must stay a :class:`TrialResult`: records and ``--rescore`` read it."""
        return plank_score(trace, cell, trial, thresholds, torque_limit)


_REGISTRY: dict[str, Suite] = {}
_SuiteT = TypeVar("_SuiteT", type[Suite], Suite)


def register_suite(suite: _SuiteT) -> _SuiteT:
    """Register a suite (a :class:`Suite` subclass, built with no arguments, or an instance); usable as a class
    decorator. Returns its argument unchanged.

    Raises:
        ValueError: a name that is empty, ``all``, holds a comma or a slash (the CLI splits on commas, cell keys on
            slashes), or is taken: a second suite of the same name would silently replace the first's cells.
    """
    obj = suite() if isinstance(suite, type) else suite
    name = getattr(obj, "name", "")
    if not isinstance(name, str) or not name or name == "all" or any(c in name for c in ",/ "):
        raise ValueError(f"a suite's name must be a non-empty word other than 'all', without ',', '/' or spaces; "
                         f"got {name!r}")
    if name in _REGISTRY:
        raise ValueError(f"suite '{name}' is registered already ({type(_REGISTRY[name]).__name__})")
    if not getattr(obj, "summary", ""):
        raise ValueError(f"suite '{name}' needs a one-line summary (its --help entry)")
    _REGISTRY[name] = obj
    return suite


def unregister_suite(name: str) -> Suite:
    """Remove a registered suite and return it (tests that register their own suite undo it this way)."""
    try:
        return _REGISTRY.pop(name)
    except KeyError:
        raise KeyError(f"no suite '{name}' is registered") from None


def registered_suites() -> dict[str, Suite]:
    """The registered suites by name, in registration order (a copy: registering goes through
    :func:`register_suite`)."""
    return dict(_REGISTRY)


def suite_names(in_all: bool = False) -> tuple[str, ...]:
    """The registered suite names in registration order; ``in_all``: only those ``--suite all`` runs."""
    return tuple(n for n, s in _REGISTRY.items() if s.in_all or not in_all)


def find_suite(name: str) -> Suite | None:
    """The suite of that name, or None: results on disk may name a suite this process has not registered (an
    older or a script's own one), and the report still shows them, as a row per cell."""
    return _REGISTRY.get(name)


def report_form(name: str) -> Suite | type[Suite]:
    """Whose ``grid`` and ``roll_pitch_figure`` the report and the figures follow for cells of suite ``name``: the
    registered suite, else :class:`Suite`'s defaults (one row per cell, a roll / pitch figure)."""
    return _REGISTRY.get(name) or Suite


def grid_suites(cells: Iterable[dict]) -> list[str]:
    """The suites reported as a grid among result cells (``results.json``'s), in the order their cells come."""
    return [n for n in dict.fromkeys(c["suite"] for c in cells) if report_form(n).grid]


def get_suite(name: str) -> Suite:
    """The suite of that name; ValueError listing the registered ones otherwise."""
    suite = _REGISTRY.get(name)
    if suite is None:
        raise ValueError(f"unknown suite '{name}': use one of {', '.join(_REGISTRY)} or 'all'")
    return suite


def parse_suites(spec: str | Sequence[str]) -> list[str]:
    """Registered suite names, comma-separated (or listed), or ``all`` (every suite with ``in_all``), in the
    order given, each once."""
    items = [s.strip() for s in (spec.split(",") if isinstance(spec, str) else spec) if s.strip()]
    out: list[str] = []
    for s in items:
        for name in (suite_names(in_all=True) if s == "all" else (s,)):
            get_suite(name)
            if name not in out:
                out.append(name)
    if not out:
        raise ValueError(f"no suite given; use one of {', '.join(_REGISTRY)} or 'all'")
    return out
