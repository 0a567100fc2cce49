"""``--suite band``: the elastic band pulling the hind-left foot to the robot's right (the paper's Fig. 10)."""

from __future__ import annotations

from legged_jump.eval.scenarios import Cell, parse_scenario
from legged_jump.eval.suites.base import CellRequest, Suite, register_suite


@register_suite
class BandSuite(Suite):
    """One cell on flat ground with the band (``EvalCfg.band``: stiffness, rest length, anchor) on its worlds."""

    name = "band"
    summary = "elastic band on the hind-left foot, anchored to the robot's right (Fig. 10)"

    def cells(self, request: CellRequest) -> list[Cell]:
        return [self.cell(parse_scenario("flat"), band=True)]
