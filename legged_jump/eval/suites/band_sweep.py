"""``--suite band_sweep``: the elastic band at a range of stiffnesses, one cell each.

The paper gives no number for its resistance band, only what it did: a roll of up to 0.78 rad in the flight for the
policy that survived. One stiffness is one point of a curve that falls from every trial landed to none; the sweep
shows where each policy's curve falls, which a single band cannot.
"""

from __future__ import annotations

from typing import ClassVar

from legged_jump.eval.scenarios import Cell, parse_scenario
from legged_jump.eval.suites.base import CellRequest, Suite, register_suite


@register_suite
class BandSweepSuite(Suite):
    """Flat ground with the band (``EvalCfg.band``'s rest length and anchor) at each of ``stiffnesses``."""

    name = "band_sweep"
    summary = "the elastic band at 10, 15, 20, 30 and 40 N/m (one cell each; not in 'all')"
    in_all = False
    roll_pitch_figure = False
    stiffnesses: ClassVar[tuple[float, ...]] = (10.0, 15.0, 20.0, 30.0, 40.0)  # N/m; the band suite's is 40

    def cells(self, request: CellRequest) -> list[Cell]:
        flat = parse_scenario("flat")
        return [self.cell(flat, band=True, band_stiffness=k) for k in self.stiffnesses]
