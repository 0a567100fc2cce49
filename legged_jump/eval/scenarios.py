"""Landing scenarios: planks (box obstacles) under the planned landing spots of chosen feet.

The paper (Sec. III-B-2) places wooden planks "on the landing spots of different feet" and jumps blind onto
them. Here a scenario is a named set of plank groups; each group is one plank covering the planned touch-down
positions of its feet (the reference's ``foot_pos`` at ``t_touchdown``), so ``front`` is one plank across both
front feet and ``hind_right`` a small plank under the hind-right foot only. Users name other placements as
``FR+FL`` (one plank under both feet) or ``FR/RL`` (two planks), and any height.

A trial perturbs the cell a little (plank position, ground friction, trigger time), as the hardware trials
differed from each other; :func:`sample_trials` draws those perturbations from one seeded generator so that a
fixed seed gives the same trials.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from legged_jump.sim.terrain import Box

__all__ = [
    "FEET",
    "HIND_FEET",
    "MAX_PLANK_HEIGHT",
    "PAPER_HEIGHTS",
    "PAPER_SCENARIOS",
    "SCENARIOS",
    "Cell",
    "PlankCfg",
    "RandomisationCfg",
    "Scenario",
    "Trial",
    "make_planks",
    "parse_heights",
    "parse_scenario",
    "parse_scenarios",
    "planned_touchdown_feet",
    "sample_trials",
    "start_platform",
]

FEET = ("FR", "FL", "RR", "RL")  # leg order of the whole project (MJCF order)
HIND_FEET = frozenset({"RR", "RL"})
MAX_PLANK_HEIGHT = 0.25  # m; the trunk origin stands 0.27 m high: a taller block is a wall, not a landing plank

# The paper's five scenarios (Fig. 4 labels: front, hind, right, HR, FL) and its four difficulty levels.
SCENARIOS: dict[str, tuple[tuple[str, ...], ...]] = {
    "flat": (),
    "front": (("FR", "FL"),),
    "hind": (("RR", "RL"),),
    "right": (("FR", "RR"),),
    "left": (("FL", "RL"),),
    "hind_right": (("RR",),),
    "hind_left": (("RL",),),
    "front_right": (("FR",),),
    "front_left": (("FL",),),
    "all": (("FR", "FL", "RR", "RL"),),  # one plank under all four feet (the narrow-landing plank)
    "split": (("FL", "RL"), ("FR", "RR")),  # two planks with a gap in the middle (the wide landing)
}
PAPER_SCENARIOS = ("front", "hind", "right", "hind_right", "front_left")
PAPER_HEIGHTS = (0.05, 0.10, 0.13, 0.16)


@dataclass(frozen=True)
class Scenario:
    """A named placement: ``groups`` of feet, one plank per group (empty for flat ground)."""

    name: str
    groups: tuple[tuple[str, ...], ...]

    @property
    def feet(self) -> tuple[str, ...]:
        """The chosen feet, in leg order: these must finally rest on the planks for a success."""
        chosen = {f for g in self.groups for f in g}
        return tuple(f for f in FEET if f in chosen)

    @property
    def uses_hind_feet(self) -> bool:
        return bool(HIND_FEET & set(self.feet))


def parse_scenario(spec: str) -> Scenario:
    """A scenario by name (see ``SCENARIOS``) or a custom placement such as ``FR+FL`` or ``FR/RL``.

    Raises:
        ValueError: an unknown name or foot, or a foot named twice; the message lists what is accepted.
    """
    name = spec.strip()
    if name in SCENARIOS:
        return Scenario(name, SCENARIOS[name])
    if not re.fullmatch(r"[A-Za-z]{2}([+/][A-Za-z]{2})*", name):
        raise ValueError(
            f"unknown scenario '{spec}'. Known scenarios: {', '.join(SCENARIOS)}; or name feet of {FEET} "
            "joined by '+' (one plank under them) and '/' (separate planks), e.g. 'FR+FL' or 'FR/RL'"
        )
    groups = tuple(tuple(f.upper() for f in g.split("+")) for g in name.split("/"))
    named = [f for g in groups for f in g]
    unknown = sorted(set(named) - set(FEET))
    if unknown:
        raise ValueError(f"unknown foot {unknown} in scenario '{spec}': feet are {', '.join(FEET)}")
    if len(named) != len(set(named)):
        raise ValueError(f"scenario '{spec}' names a foot twice")
    return Scenario(name.upper(), groups)


def parse_scenarios(specs: str | Sequence[str]) -> list[Scenario]:
    """Comma-separated (or listed) scenario names; duplicates are kept once, in order."""
    items = specs.split(",") if isinstance(specs, str) else list(specs)
    out: list[Scenario] = []
    for item in items:
        if not item.strip():
            continue
        sc = parse_scenario(item)
        if sc not in out:
            out.append(sc)
    if not out:
        raise ValueError(f"no scenario given in {specs!r}; known scenarios: {', '.join(SCENARIOS)}")
    return out


def parse_heights(specs: str | Sequence[float | str]) -> list[float]:
    """Plank heights in metres (comma-separated or listed), each in (0, MAX_PLANK_HEIGHT].

    Centimetre values such as ``10`` are refused rather than guessed: a 10 m plank is surely a unit slip.
    """
    items = specs.split(",") if isinstance(specs, str) else list(specs)
    out: list[float] = []
    for item in items:
        if isinstance(item, str) and not item.strip():
            continue
        try:
            h = float(item)
        except (TypeError, ValueError):
            raise ValueError(f"unknown height '{item}': heights are numbers in metres, e.g. 0.05,0.10") from None
        if not np.isfinite(h) or not (0.0 < h <= MAX_PLANK_HEIGHT):
            hint = " (heights are in metres: 0.10 is 10 cm)" if h > 1.0 else ""
            raise ValueError(f"height {item} is outside (0, {MAX_PLANK_HEIGHT}] m{hint}")
        if h not in out:
            out.append(round(h, 4))
    if not out:
        raise ValueError(f"no height given in {specs!r}")
    return out


@dataclass(frozen=True)
class PlankCfg:
    """Plank geometry: the footprint around each planned foot spot, and the start platform.

    ``half_x``/``half_y`` extend the plank beyond the outermost planned foot centres of its group, so a foot
    landing up to that far off the plan still lands on it. ``clearance`` is the least distance a plank must keep
    from the planned spot of a foot that is *not* meant to land on it: a placement that breaks it is refused,
    since its score would mean something else than its name says.

    The paper let the robot jump from a 10 cm platform in every scenario with a hind foot on a plank;
    ``start_platform_height`` does the same (0 disables it), and the platform is a box under the start stance.
    """

    half_x: float = 0.10
    half_y: float = 0.07
    clearance: float = 0.05
    start_platform_height: float = 0.10
    # around the four start feet. 0.15 since session 15: at 0.08 the planned stance (the trunk 12-14 cm back, the
    # hind feet 2-5 cm back) put the hind feet 1 cm from the platform's back edge and the calves came down on it, and
    # the hind-plank cells measured that: s14_proposed_mask it. 100, `hind` @ 10 cm 0.70 -> 1.00 at 0.15 (10 trials)
    start_platform_margin: float = 0.15
    # The slippery suite's soaped board (the paper's Fig. 9 set-up): a thin board under the landing area only, so the
    # push is made on ordinary ground and the landing on the board; its top this far above the floor.
    board_thickness: float = 0.002
    board_behind: float = 0.25  # m behind the planned hind footholds (kept clear of the start feet)
    board_ahead: float = 0.6  # m ahead of the planned front footholds
    board_start_clearance: float = 0.08  # m the board keeps ahead of the start feet
    board_half_width: float = 0.45  # m to either side of the footholds' centre


@dataclass(frozen=True)
class RandomisationCfg:
    """The small per-trial perturbations (uniform): plank shift, ground friction, jump trigger time."""

    plank_jitter: float = 0.02  # m, each plank independently in x and y
    friction_range: tuple[float, float] = (0.7, 1.0)
    trigger_range: tuple[float, float] = (0.3, 0.5)  # s after the episode start


def planned_touchdown_feet(reference) -> np.ndarray:
    """Planned foot positions (4, 3) at the planned touch-down, in the reference frame (start trunk at x=y=0)."""
    return np.asarray(reference.at(float(reference.t_touchdown))["foot_pos"], dtype=float).reshape(4, 3)


def planned_first_contact(reference, height: float, samples: int = 400) -> np.ndarray:
    """Where each foot (4, 2), following the plan, first meets a top ``height`` above the landing ground.

    The foot's lowest point is its centre minus its height at the planned touch-down (the foot radius); going back
    from the touch-down, the first sample at or above ``height`` is where the descending foot meets the top. A foot
    that never clears ``height`` in flight meets the plank's side whatever its length: its planned spot is
    returned (no reach back)."""
    t_off, t_td = float(reference.t_takeoff), float(reference.t_touchdown)
    ts = np.linspace(t_off, t_td, samples)
    feet = np.stack([np.asarray(reference.at(float(t))["foot_pos"], dtype=float).reshape(4, 3) for t in ts])
    bottom = feet[..., 2] - feet[-1, :, 2]
    out = feet[-1, :, :2].copy()
    for f in range(4):
        above = np.flatnonzero(bottom[:, f] >= height)
        if above.size:
            out[f] = feet[above[-1], f, :2]
    return out


def planned_start_feet(reference) -> np.ndarray:
    """Planned foot positions (4, 3) at the jump trigger (the stance the robot starts from)."""
    return np.asarray(reference.at(0.0)["foot_pos"], dtype=float).reshape(4, 3)


def make_planks(
    scenario: Scenario,
    height: float,
    landing_feet: np.ndarray,
    cfg: PlankCfg = PlankCfg(),
    origin: Sequence[float] = (0.0, 0.0, 0.0),
    offsets: np.ndarray | None = None,
    ground: float = 0.0,
    first_contact: np.ndarray | None = None,
) -> list[Box]:
    """One plank per foot group of ``scenario``, standing on ``ground`` with its top at ``ground + height``.

    Args:
        landing_feet: planned touch-down foot positions (4, 3), reference frame (see planned_touchdown_feet).
        origin: the world position of the reference frame (the robot's env origin).
        offsets: (num_groups, 2) xy shift of each plank (the trial's jitter); zero by default.
        first_contact: (4, 2) where each foot, following the plan, first meets a top at this height
            (:func:`planned_first_contact`); the plank reaches back to cover it. A plank makes the feet touch
            down early, and along the plan early means short: the plain 0.8 m plan's feet peak at 0.166 m
            mid-flight and descend at a shallow angle, so they meet a 5 / 10 / 13 cm top 6 / 14 / 21 cm before
            the planned spot (the A1 forward tasks' plan, feet drawn up to 0.24 m: 6 / 14 / 19 / 24 cm at
            5 / 10 / 13 / 16 cm). A foot-sized plank was hit on its side: the feet slid off in front of
            it and the trunk came down on it, a trip rather than the early touch-down the paper's planks test
            (its planks were wooden boards). The reach is cut short where it would come within ``clearance`` of
            another foot's planned spot. None: foot-sized planks.

    Raises:
        ValueError: a plank would cover the planned spot of a foot that is not in its group.
    """
    shift = np.asarray(origin, dtype=float)[:2]
    spots = np.asarray(landing_feet, dtype=float)[:, :2] + shift
    offsets = np.zeros((len(scenario.groups), 2)) if offsets is None else np.asarray(offsets, dtype=float)
    early = spots if first_contact is None else np.asarray(first_contact, dtype=float)[:, :2] + shift
    boxes = []
    for k, group in enumerate(scenario.groups):
        idx = [FEET.index(f) for f in group]
        lo0 = spots[idx].min(axis=0) - (cfg.half_x, cfg.half_y)
        hi0 = spots[idx].max(axis=0) + (cfg.half_x, cfg.half_y)
        _check_clearance(scenario, group, spots, (lo0 + hi0) / 2 + offsets[k], (hi0 - lo0) / 2, cfg.clearance)
        # reach toward the first-contact points, as far (in 5 % steps) as the clearance to other feet allows
        for frac in np.linspace(1.0, 0.0, 21):
            pts = spots[idx] + frac * (early[idx] - spots[idx])
            lo = np.minimum(lo0, pts.min(axis=0) - (cfg.half_x, cfg.half_y))
            hi = np.maximum(hi0, pts.max(axis=0) + (cfg.half_x, cfg.half_y))
            if min(_gaps_to_others(group, spots, (lo + hi) / 2 + offsets[k], (hi - lo) / 2).values(),
                   default=np.inf) >= cfg.clearance:
                break
        centre = (lo + hi) / 2 + offsets[k]
        half = (hi - lo) / 2
        boxes.append(Box.on_ground(float(centre[0]), float(centre[1]), float(half[0]), float(half[1]), height,
                                   ground=ground))
    return boxes


def _gaps_to_others(group: tuple[str, ...], spots: np.ndarray, centre: np.ndarray,
                    half: np.ndarray) -> dict[str, float]:
    """L-inf distance from the footprint to the planned spot of each foot outside ``group`` (< 0: under it)."""
    return {foot: float(np.max(np.abs(spots[j] - centre) - half)) for j, foot in enumerate(FEET) if foot not in group}


def _check_clearance(scenario: Scenario, group: tuple[str, ...], spots: np.ndarray, centre: np.ndarray,
                     half: np.ndarray, clearance: float) -> None:
    """Refuse a plank that reaches within ``clearance`` of a foot that should land elsewhere."""
    for foot, gap in _gaps_to_others(group, spots, centre, half).items():
        if gap < clearance:
            raise ValueError(
                f"scenario '{scenario.name}': the plank under {'+'.join(group)} reaches within {max(gap, 0):.3f} m "
                f"of the planned landing spot of {foot} (clearance {clearance} m). Name feet on separate planks "
                f"with '/' (e.g. 'FR/RL') or make PlankCfg smaller"
            )


def landing_board(landing_feet: np.ndarray, start_feet: np.ndarray, cfg: PlankCfg = PlankCfg()) -> Box:
    """The slippery suite's board: a thin box under the landing area, reaching ``board_behind`` behind the planned
    hind footholds (but never under the start feet, whose push stays on ordinary ground) to ``board_ahead`` beyond
    the front ones."""
    land = np.asarray(landing_feet, dtype=float)[:, :2]
    start = np.asarray(start_feet, dtype=float)[:, :2]
    x_lo = max(land[:, 0].min() - cfg.board_behind, start[:, 0].max() + cfg.board_start_clearance)
    x_hi = land[:, 0].max() + cfg.board_ahead
    if x_hi <= x_lo:
        raise ValueError("the landing board would reach under the start feet: the jump is too short for a board")
    yc = float(land[:, 1].mean())
    half_y = float(np.ptp(land[:, 1]) / 2 + cfg.board_half_width)
    return Box.on_ground((x_lo + x_hi) / 2, yc, (x_hi - x_lo) / 2, half_y, cfg.board_thickness, ground=0.0)


def start_platform(start_feet: np.ndarray, height: float, cfg: PlankCfg = PlankCfg(),
                   origin: Sequence[float] = (0.0, 0.0, 0.0)) -> Box:
    """The box the robot stands on before the jump (its top at ``height``), under the four start feet."""
    spots = np.asarray(start_feet, dtype=float)[:, :2] + np.asarray(origin, dtype=float)[:2]
    lo = spots.min(axis=0) - cfg.start_platform_margin
    hi = spots.max(axis=0) + cfg.start_platform_margin
    c, h = (lo + hi) / 2, (hi - lo) / 2
    return Box.on_ground(float(c[0]), float(c[1]), float(h[0]), float(h[1]), height, ground=0.0)


@dataclass(frozen=True)
class Cell:
    """One cell of the evaluation: a scenario at a plank height on a ground, optionally with the band.

    ``suite`` groups cells in the report (landing, slippery, band, flat); ``friction_range`` overrides the
    randomisation's range (slippery ground): of the whole floor, or with ``board`` of a thin board under the landing
    area only (the paper's soaped board; the floor and the planks keep the ordinary range); ``band`` switches the
    elastic band on, ``band_stiffness`` (N/m) sets its stiffness for this cell (None: the evaluation's band).
    """

    suite: str
    scenario: Scenario
    height: float = 0.0
    friction_range: tuple[float, float] | None = None
    band: bool = False
    start_height: float = 0.0
    board: bool = False
    band_stiffness: float | None = None

    @property
    def key(self) -> str:
        """A stable name used in the JSON, the tables and the traces file."""
        h = f"@{self.height:.2f}" if self.scenario.groups else ""
        k = f"@k{self.band_stiffness:g}" if self.band_stiffness is not None else ""
        return f"{self.suite}/{self.scenario.name}{h}{k}"


@dataclass
class Trial:
    """One robot of a batch: its cell, its perturbation and the obstacles it meets."""

    cell_index: int
    trial_index: int
    friction: float
    trigger_time: float
    plank_offsets: np.ndarray  # (groups, 2)
    planks: list[Box] = field(default_factory=list)  # the scored planks, in scenario group order
    platform: Box | None = None
    origin_z: float = 0.0  # the start stance height (platform top) of the reference frame
    plank_friction: float | None = None  # None: the ground's friction (planks on slippery ground are wood)
    board: Box | None = None  # the slippery suite's board under the landing area
    board_friction: float | None = None


def sample_trials(cell: Cell, cell_index: int, num_trials: int, reference, rng: np.random.Generator,
                  rand: RandomisationCfg = RandomisationCfg(), planks: PlankCfg = PlankCfg()) -> list[Trial]:
    """``num_trials`` perturbed copies of ``cell``; all draws come from ``rng`` in a fixed order."""
    if num_trials < 1:
        raise ValueError(f"num_trials must be at least 1, got {num_trials}")
    landing = planned_touchdown_feet(reference)
    start = planned_start_feet(reference)
    early = planned_first_contact(reference, cell.height) if cell.scenario.groups else None
    f_lo, f_hi = cell.friction_range or rand.friction_range
    own_plank_friction = cell.friction_range is not None  # low-friction ground, ordinary (wooden) planks
    board = landing_board(landing, start, planks) if cell.board else None
    if board is not None:  # only the board is soaped: the floor and the planks keep the ordinary range
        if cell.friction_range is None:
            raise ValueError(f"cell {cell.key}: a landing board needs its friction_range")
        f_lo, f_hi = rand.friction_range
    t_lo, t_hi = rand.trigger_range
    n_groups = len(cell.scenario.groups)
    trials = []
    for i in range(num_trials):
        offsets = rng.uniform(-rand.plank_jitter, rand.plank_jitter, size=(n_groups, 2))
        friction = float(rng.uniform(f_lo, f_hi))
        trigger = float(rng.uniform(t_lo, t_hi))
        plank_mu = float(rng.uniform(*rand.friction_range)) if own_plank_friction else None
        board_mu = float(rng.uniform(*cell.friction_range)) if board is not None else None
        boxes = (make_planks(cell.scenario, cell.height, landing, planks, offsets=offsets, first_contact=early)
                 if n_groups else [])
        platform = start_platform(start, cell.start_height, planks) if cell.start_height > 0 else None
        if platform is not None and platform.covers(landing[:, :2]).any():
            raise ValueError(f"cell {cell.key}: the start platform reaches under a planned landing spot; "
                             "the jump is too short for PlankCfg.start_platform_margin")
        trials.append(Trial(cell_index, i, friction, trigger, offsets, boxes, platform, cell.start_height, plank_mu,
                            board, board_mu))
    return trials
