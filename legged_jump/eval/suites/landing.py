"""``--suite landing``: planks under chosen feet, every ``--scenarios`` at every ``--heights`` (the paper's Fig. 4)."""

from __future__ import annotations

from legged_jump.eval.scenarios import Cell, parse_heights, parse_scenarios
from legged_jump.eval.suites.base import CellRequest, Suite, register_suite, start_height


@register_suite
class LandingSuite(Suite):
    """The plank grid: one cell per scenario and height (a scenario without planks, ``flat``, once); hind-foot
    scenarios start from the paper's platform."""

    name = "landing"
    summary = "planks under chosen feet: --scenarios x --heights (Fig. 4)"
    grid = True
    roll_pitch_figure = False

    def cells(self, request: CellRequest) -> list[Cell]:
        cells: list[Cell] = []
        for sc in parse_scenarios(request.scenarios):
            if not sc.groups:
                cells.append(self.cell(sc))
                continue
            start = start_height(sc, request.cfg)
            cells.extend(self.cell(sc, h, start_height=start) for h in parse_heights(request.heights))
        return cells
