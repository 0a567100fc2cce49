"""The paper's evaluation figures, drawn from results and recorded traces (matplotlib, no display needed).

* :func:`plot_success_polar`: success rate over scenarios, one polar panel per plank height, one line per policy
  (Fig. 4).
* :func:`plot_joint_tracking`: one leg's measured, policy-desired and reference joint angles with stance /
  flight / landing bands (Fig. 3, Fig. 5).
* :func:`plot_energy`: cumulative energy per leg and the landing-recovery totals (Fig. 8).
* :func:`plot_roll_pitch`: base roll and pitch over time with the landing-recovery period shaded (Fig. 9, 10).
* :func:`draw_figures`: all of them for one or several evaluated policies, from their results and kept traces.

Every function writes one file (its format from the suffix) and returns its path; a figure is closed after saving
so long suites do not pile figures up in memory.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from legged_jump.eval.energy import cumulative_energy  # noqa: E402
from legged_jump.eval.scenarios import FEET  # noqa: E402
from legged_jump.eval.scoring import TrialTrace, roll_pitch  # noqa: E402
from legged_jump.eval.suites import grid_suites, report_form  # noqa: E402
from legged_jump.utils.io import safe_name  # noqa: E402

__all__ = ["Phases", "draw_figures", "plot_energy", "plot_joint_tracking", "plot_roll_pitch", "plot_success_polar"]

JOINT_NAMES = ("hip", "thigh", "calf")
_BANDS = {"stance": "#f4a6a6", "flight": "#a6dba0", "landing": "#f7e08a"}


@dataclass(frozen=True)
class Phases:
    """Times (s from the episode start) that split a trial into stance, flight and landing recovery.

    ``measured`` is False when the robot never got airborne and the planned times stand in for the events.
    """

    trigger: float
    takeoff: float
    touchdown: float
    recovery_end: float
    measured: bool = True

    def to_dict(self) -> dict:
        return {"trigger": self.trigger, "takeoff": self.takeoff, "touchdown": self.touchdown,
                "recovery_end": self.recovery_end, "measured": self.measured}


def _save(fig: plt.Figure, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return path


def _shade(ax: plt.Axes, ph: Phases, t0: float, which: Sequence[str] = ("stance", "flight", "landing")) -> None:
    spans = {"stance": (ph.trigger, ph.takeoff), "flight": (ph.takeoff, ph.touchdown),
             "landing": (ph.touchdown, ph.recovery_end)}
    for name in which:
        a, b = spans[name]
        ax.axvspan(a - t0, b - t0, color=_BANDS[name], alpha=0.35, lw=0, label=name)


def plot_success_polar(rates: Mapping[str, Mapping[tuple[str, float], float]], scenarios: Sequence[str],
                       heights: Sequence[float], path: str | Path, title: str = "Landing score (solid) and miss rate (dashed)",
                       miss_rates: Mapping[str, Mapping[tuple[str, float], float]] | None = None) -> Path:
    """Fig. 4: one polar panel per height; angle = scenario, radius = success rate (0..1), a line per policy.

    Args:
        rates: ``{policy label: {(scenario, height): success rate}}``; a missing cell is drawn as a gap.
        miss_rates: the same for the miss rate (share of trials whose named feet never touched their plank), drawn
            dashed in the policy's colour: a low score with a high miss rate says "jumped past or short of the
            obstacle", not "could not cope with it".
    """
    if not scenarios or not heights:
        raise ValueError("need at least one scenario and one height to draw the polar plot")
    n = len(scenarios)
    angles = np.linspace(0, 2 * np.pi, n, endpoint=False)
    fig, axes = plt.subplots(1, len(heights), subplot_kw={"projection": "polar"},
                             figsize=(3.2 * len(heights), 3.6), squeeze=False)
    for ax, h in zip(axes[0], heights, strict=True):
        for k, (label, cells) in enumerate(rates.items()):
            r = np.array([cells.get((s, h), np.nan) for s in scenarios], dtype=float)
            closed_a, closed_r = np.append(angles, angles[0]), np.append(r, r[0])
            ax.plot(closed_a, closed_r, marker="o", color=f"C{k}", label=f"{label}: score")
            ax.fill(closed_a, np.nan_to_num(closed_r), color=f"C{k}", alpha=0.1)
            miss = (miss_rates or {}).get(label)
            if miss:
                m = np.array([miss.get((s, h), np.nan) for s in scenarios], dtype=float)
                ax.plot(closed_a, np.append(m, m[0]), ls="--", marker="x", color=f"C{k}", lw=1.0,
                        label=f"{label}: miss rate")
        ax.set_xticks(angles)
        ax.set_xticklabels(list(scenarios), fontsize=8)
        ax.set_ylim(0, 1.0)
        ax.set_yticks([0.25, 0.5, 0.75, 1.0])
        ax.tick_params(axis="y", labelsize=7)
        ax.set_title(f"{h * 100:.0f} cm", fontsize=10)
    axes[0][-1].legend(loc="upper left", bbox_to_anchor=(1.05, 1.0), fontsize=8)
    fig.suptitle(title, y=1.02)
    return _save(fig, path)


def plot_joint_tracking(trace: TrialTrace, phases: Phases, path: str | Path, leg: str = "RL",
                        title: str = "") -> Path:
    """Fig. 3: q_m (measured), q_a (policy-desired) and q_r (reference) of one leg, with phase bands."""
    if leg not in FEET:
        raise ValueError(f"unknown leg '{leg}': legs are {', '.join(FEET)}")
    if trace.joint_pos is None or trace.joint_target is None or trace.ref_joint_pos is None:
        raise ValueError("the trace lacks joint_pos / joint_target / ref_joint_pos")
    i = FEET.index(leg)
    t0 = phases.trigger
    t = trace.t - t0
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 6.5))
    for j, ax in enumerate(axes):
        col = 3 * i + j
        _shade(ax, phases, t0)
        ax.plot(t, trace.joint_pos[:, col], "k-", lw=1.4, label="$q_m$ measured")
        ax.plot(t, trace.joint_target[:, col], "b--", lw=1.0, label="$q_a$ policy setpoint")
        ax.plot(t, trace.ref_joint_pos[:, col], "r:", lw=1.4, label="$q_r$ reference")
        ax.set_ylabel(f"{leg} {JOINT_NAMES[j]} (rad)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=3, loc="upper right")
    axes[-1].set_xlabel("time from jump trigger (s)" + ("" if phases.measured else "  [bands: planned times]"))
    fig.suptitle(title or f"{leg} joint tracking")
    return _save(fig, path)


def plot_energy(traces: Mapping[str, tuple[TrialTrace, Phases]], path: str | Path, legs: Sequence[str] = ("FL", "FR"),
                mode: str = "abs", title: str = "Cumulative joint energy") -> Path:
    """Fig. 8: per policy (a row), cumulative energy of ``legs`` over time and their landing-recovery totals."""
    if not traces:
        raise ValueError("no traces to plot")
    bad = [leg for leg in legs if leg not in FEET]
    if bad:
        raise ValueError(f"unknown legs {bad}: legs are {', '.join(FEET)}")
    fig, axes = plt.subplots(len(traces), 2, figsize=(9, 2.8 * len(traces)), squeeze=False,
                             gridspec_kw={"width_ratios": [3, 1.3]})
    for row, (label, (tr, ph)) in zip(axes, traces.items(), strict=True):
        ts = tr.substep_time()
        start = int(np.searchsorted(ts, ph.trigger))
        cum = cumulative_energy(tr.substep_torque, tr.substep_joint_vel, tr.physics_dt, mode, start=start)
        ax = row[0]
        _shade(ax, ph, ph.trigger)
        for leg in legs:
            ax.plot(ts - ph.trigger, cum[:, FEET.index(leg)], label=leg)
        ax.set_xlim(left=-0.1)
        ax.set_ylabel("energy (J)")
        ax.set_title(label, fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
        landing = _between(cum, ts, ph.touchdown, ph.recovery_end)
        totals = [landing[FEET.index(leg)] for leg in legs]
        share = np.array(totals) / max(sum(totals), 1e-12) * 100
        bars = row[1].bar(list(legs), totals, color=[f"C{k}" for k in range(len(legs))])
        for b, s in zip(bars, share, strict=True):
            row[1].annotate(f"{s:.1f}%", (b.get_x() + b.get_width() / 2, b.get_height()), ha="center",
                            va="bottom", fontsize=8)
        row[1].set_title("landing recovery (J)", fontsize=9)
    axes[-1][0].set_xlabel("time from jump trigger (s)")
    fig.suptitle(title, y=1.02)
    return _save(fig, path)


def _between(cum: np.ndarray, ts: np.ndarray, t0: float, t1: float) -> np.ndarray:
    """Energy gained by each leg between t0 and t1 on a cumulative curve."""
    def at(t: float) -> np.ndarray:
        k = int(np.searchsorted(ts, t, side="right")) - 1
        return cum[k] if k >= 0 else np.zeros(cum.shape[1])

    return at(t1) - at(t0)


def plot_roll_pitch(traces: Mapping[str, tuple[TrialTrace, Phases]], path: str | Path,
                    title: str = "Base roll and pitch") -> Path:
    """Fig. 9 / 10: roll and pitch over time, one line per policy, landing recovery shaded (first trace's)."""
    if not traces:
        raise ValueError("no traces to plot")
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(7, 4.8))
    first = True
    for label, (tr, ph) in traces.items():
        rp = roll_pitch(tr.base_quat)
        if first:
            for ax in axes:
                _shade(ax, ph, ph.trigger, which=("landing",))
            first = False
        for k, ax in enumerate(axes):
            ax.plot(tr.t - ph.trigger, rp[:, k], label=label)
    axes[0].set_ylabel("roll (rad)")
    axes[1].set_ylabel("pitch (rad)")
    axes[1].set_xlabel("time from jump trigger (s)")
    for ax in axes:
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(title, y=1.02)
    return _save(fig, path)


# ---------------------------------------------------------------------------------------- all figures
def _phases(ph: dict) -> Phases:
    """The phases of a kept trace, as :func:`~legged_jump.eval.records.trial_phases` stored them."""
    return Phases(ph["trigger"], ph["takeoff"], ph["touchdown"], ph["recovery_end"], bool(ph["measured"]))


def draw_figures(runs: dict[str, tuple[dict, dict]], fig_dir: str | Path, joint_tracking: bool = True
                 ) -> dict[str, Path]:
    """The paper's figures for one or several policies: ``{label: (results dict, traces)}``.

    Joint tracking (one figure per suite and policy) is skipped with ``joint_tracking=False``: a comparison only
    draws the figures that overlay policies (polar, energy, roll / pitch).
    """
    fig_dir = Path(fig_dir)
    paths: dict[str, Path] = {}
    first_res = next(iter(runs.values()))[0]
    grids = grid_suites(first_res["cells"])  # the plank grid (landing): one polar each, named apart when several
    for name in grids:
        land = [c for c in first_res["cells"] if c["suite"] == name and c["groups"]]
        if not land:
            continue
        scen = list(dict.fromkeys(c["scenario"] for c in land))
        heights = sorted({c["height"] for c in land})

        def per_cell(res: dict, key: str, suite: str = name) -> dict:
            return {(c["scenario"], c["height"]): c[key] for c in res["cells"]
                    if c["suite"] == suite and c.get(key) is not None}

        rates = {label: per_cell(res, "success_rate") for label, (res, _) in runs.items()}
        misses = {label: per_cell(res, "miss_rate") for label, (res, _) in runs.items()}
        tag = f"_{name}" if len(grids) > 1 else ""
        paths[f"polar{tag}"] = plot_success_polar(rates, scen, heights, fig_dir / f"success_polar{tag}.png",
                                                  miss_rates=misses)
    for label, (res, traces) in runs.items() if joint_tracking else ():
        tag = safe_name(label) if len(runs) > 1 else ""
        seen: set[str] = set()
        for c in res["cells"]:
            key = f"{c['key']}#0"
            if c["suite"] in seen or key not in traces:
                continue
            seen.add(c["suite"])
            tr, ph = traces[key]
            leg = c["feet"][0] if c["feet"] else "RL"
            name = f"joint_tracking_{c['suite']}{'_' + tag if tag else ''}.png"
            paths[f"joint_tracking_{c['suite']}{tag}"] = plot_joint_tracking(
                tr, _phases(ph), fig_dir / name, leg=leg, title=f"{label}: {c['key']}, {leg} leg")
    # Fig. 8's cell: the paper's right feet on 10 cm planks, else the first grid cell kept
    energy_key = _pick_cell(first_res, [f"{g}/right@0.10" for g in grids] + [f"{g}/" for g in grids],
                            require_trace=runs)
    if energy_key:
        sel = {label: (tr[energy_key][0], _phases(tr[energy_key][1])) for label, (_, tr) in runs.items()
               if energy_key in tr}
        paths["energy"] = plot_energy(sel, fig_dir / "energy.png", legs=FEET,
                                            title=f"Cumulative joint energy: {energy_key.split('#')[0]}")
    for suite in dict.fromkeys(c["suite"] for c in first_res["cells"]):
        if not report_form(suite).roll_pitch_figure:
            continue
        key = _pick_cell(first_res, (f"{suite}/",), require_trace=runs)
        if key:
            sel = {label: (tr[key][0], _phases(tr[key][1])) for label, (_, tr) in runs.items() if key in tr}
            paths[f"roll_pitch_{suite}"] = plot_roll_pitch(sel, fig_dir / f"roll_pitch_{suite}.png",
                                                                 title=f"Base roll and pitch: {key.split('#')[0]}")
    return paths


def _pick_cell(res: dict, prefixes: Sequence[str], require_trace: dict) -> str | None:
    """The first kept trace key whose cell key starts with one of ``prefixes`` (in preference order)."""
    keys = [f"{c['key']}#0" for c in res["cells"]]
    for p in prefixes:
        for k in keys:
            if k.startswith(p) and all(k in tr for _, tr in require_trace.values()):
                return k
    return None

