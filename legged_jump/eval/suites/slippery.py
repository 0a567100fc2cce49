"""``--suite slippery``: a soaped board under the landing area, a wooden plank on it (the paper's Fig. 9)."""

from __future__ import annotations

from legged_jump.eval.scenarios import Cell, parse_heights, parse_scenario
from legged_jump.eval.suites.base import CellRequest, Suite, register_suite, start_height


@register_suite
class SlipperySuite(Suite):
    """One cell: the board of friction ``EvalCfg.slippery_friction`` under the landing area only (the push stays on
    ordinary ground), a ``slippery_height`` plank under the ``slippery_scenario`` feet (10 cm, front-left)."""

    name = "slippery"
    summary = "soaped landing board (friction 0.2-0.3), 10 cm plank under the front-left foot (Fig. 9)"

    def cells(self, request: CellRequest) -> list[Cell]:
        cfg = request.cfg
        sc = parse_scenario(cfg.slippery_scenario)
        return [self.cell(sc, parse_heights([cfg.slippery_height])[0], friction_range=tuple(cfg.slippery_friction),
                          start_height=start_height(sc, cfg), board=True)]
