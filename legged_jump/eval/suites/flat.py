"""``--suite flat``: flat ground, landing accuracy against the plan (the narrow / wide jumps: run it on their tasks)."""

from __future__ import annotations

from legged_jump.eval.scenarios import Cell, parse_scenario
from legged_jump.eval.suites.base import CellRequest, Suite, register_suite


@register_suite
class FlatSuite(Suite):
    """One cell on flat ground: no obstacle, the jump's own accuracy (foot errors at touch-down, landing error)."""

    name = "flat"
    summary = "flat ground: landing accuracy against the plan"

    def cells(self, request: CellRequest) -> list[Cell]:
        return [self.cell(parse_scenario("flat"))]
