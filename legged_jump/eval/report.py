"""Writing an evaluation's results: ``results.json``, the Markdown report, traces, figures, clips; comparing runs.

Every output goes into a hidden stage folder first (:func:`staged_out_dir`) that replaces ``--out`` in one rename
when all of it is written, so a failed or interrupted evaluation never leaves half a result; every file in it is
itself written whole (:func:`legged_jump.utils.io.atomic_write`).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from legged_jump.eval.records import rescore
from legged_jump.eval.scenarios import FEET, Cell, Trial
from legged_jump.eval.scene import trial_boxes
from legged_jump.eval.scoring import OUTCOMES
from legged_jump.eval.stats import ALPHA, cell_differences
from legged_jump.eval.suites import grid_suites
from legged_jump.eval.traces import load_traces, save_traces
from legged_jump.utils.io import atomic_write, jsonable, safe_name

if TYPE_CHECKING:
    from legged_jump.eval.suite import EvalRun

__all__ = [
    "ENTRY_LEGEND",
    "OutputDirError",
    "check_out_dir",
    "compare_results",
    "comparison_table",
    "markdown_report",
    "moved_paths",
    "staged_out_dir",
    "write_cell_clips",
    "write_outputs",
]


def write_outputs(run: EvalRun, out_dir: str | Path, label: str = "policy", figures: bool = True) -> dict[str, Path]:
    """Write results.json, results.md, traces.npz and figures/ into ``out_dir``; return the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    run.meta.setdefault("label", label)
    paths = {"json": out / "results.json", "markdown": out / "results.md", "traces": out / "traces.npz"}
    with atomic_write(paths["json"]) as f:  # strict JSON: an undefined number (NaN) is null
        f.write(json.dumps(jsonable(run.to_dict()), indent=1, allow_nan=False))
    with atomic_write(paths["markdown"]) as f:
        f.write(markdown_report({label: run.to_dict()}))
    save_traces(run.traces, paths["traces"])
    if figures:
        from legged_jump.eval.plots import draw_figures  # matplotlib only when figures are drawn

        paths.update(draw_figures({label: (run.to_dict(), run.traces)}, out / "figures"))
    return paths


def write_cell_clips(run: EvalRun, cells: Sequence[Cell], trials: Sequence[Trial], reference, out_dir: Path,
                     camera: str = "side", fps: int = 25, robot_xml: str | Path | None = None) -> dict[str, Path]:
    """One MP4 per cell from its first trial's kept trace: the trial's planks, the plan's footholds and trunk path
    drawn in (:mod:`legged_jump.sim.render`). Rendering happens after scoring, from the traces: it cannot change a
    result, and nothing is rendered unless asked for. ``robot_xml``: the task's robot (default: the A1)."""
    from legged_jump.sim.model import build_model
    from legged_jump.sim.render import JumpOverlay, RenderCfg, colour_platform, render_trace, save_frames

    paths: dict[str, Path] = {}
    for trial in trials:
        key = f"{cells[trial.cell_index].key}#{trial.trial_index}"
        if trial.trial_index != 0 or key not in run.traces:
            continue
        tr, _ = run.traces[key]
        boxes = trial_boxes(trial)
        overlay = JumpOverlay.from_reference(reference, tr.origin, boxes=boxes, dt=float(tr.dt))
        every = max(1, int(round(1.0 / (fps * tr.dt))))
        scene = build_model(boxes=boxes) if robot_xml is None else build_model(boxes=boxes, xml_path=robot_xml)
        model = colour_platform(scene, len(trial.planks))
        frames = render_trace(model, tr, overlay, RenderCfg(camera=camera), every=every)
        name = safe_name(key.split("#")[0].replace("/", "_").replace("@", "_"))
        paths[f"video_{name}"] = save_frames(frames, out_dir / f"{name}.mp4", fps=1.0 / (every * tr.dt))
    return paths


class OutputDirError(ValueError):
    """The output folder cannot be used: it exists (and ``--overwrite`` was not given), or it is not writable."""


_OUTPUT_NAMES = frozenset({"results.json", "results.md", "traces.npz", "figures", "comparison.md", "videos"})


def check_out_dir(out: Path, overwrite: bool) -> None:
    """Refuse an output folder before anything runs: a file, a folder with results (unless ``overwrite``), or a
    folder holding anything else (never replaced: it might be a run folder with checkpoints)."""
    if out.exists() and not out.is_dir():
        raise OutputDirError(f"--out {out} is a file, not a folder")
    if not out.is_dir():
        return
    entries = sorted(p.name for p in out.iterdir())
    if not entries:
        return
    foreign = [e for e in entries if e not in _OUTPUT_NAMES]
    if foreign:
        raise OutputDirError(f"--out {out} already exists and holds other files than results "
                             f"({', '.join(foreign[:4])}{', ...' if len(foreign) > 4 else ''}); give a new folder")
    if not overwrite:
        raise OutputDirError(f"--out {out} already holds results ({', '.join(entries)}); pass --overwrite to "
                             f"replace them, or give another --out")


def _claim_out_dir(out: Path) -> Path:
    """Take ``out`` for this process: an exclusive lock file ``.<name>.lock`` beside it holding our pid.

    Two evaluations into the same new ``--out`` would both pass :func:`check_out_dir` (it does not exist yet) and
    the second's rename would silently replace the first's results; with the lock the second is refused at once. A
    lock whose process is gone (killed) is taken over.
    """
    lock = out.parent / f".{out.name}.lock"
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                pid = int(lock.read_text().strip() or 0)
            except (OSError, ValueError):
                pid = 0
            if pid and _alive(pid):
                raise OutputDirError(f"--out {out} is being written by another evaluation (pid {pid}); wait for it "
                                     "to finish, or give another --out") from None
            lock.unlink(missing_ok=True)  # left by a process that no longer runs
            continue
        with os.fdopen(fd, "w") as f:
            f.write(str(os.getpid()))
        return lock
    raise OutputDirError(f"--out {out}: cannot take its lock {lock}")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


@contextmanager
def staged_out_dir(out: str | Path, overwrite: bool = False) -> Iterator[Path]:
    """A fresh hidden folder next to ``out`` to write into; on success it replaces ``out`` in one rename.

    Checked, locked (:func:`_claim_out_dir`: one evaluation per ``out`` at a time) and created *before* the evaluation
    runs, so an unwritable or taken ``out`` fails in a second, not after the whole suite; and a run that fails
    half-way (or is interrupted) leaves ``out`` as it was, never half-written.
    """
    out = Path(out)
    check_out_dir(out, overwrite)
    above = next(p for p in out.absolute().parents if p.exists())
    if not above.is_dir():
        raise OutputDirError(f"--out {out}: {above} is a file, so no folder can be made under it")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        lock = _claim_out_dir(out)
    except OSError as exc:
        raise OutputDirError(f"--out {out}: cannot create it ({exc.strerror or exc})") from None
    try:
        check_out_dir(out, overwrite)  # again under the lock: an evaluation that just finished may have filled it
        if out.is_dir() and not os.access(out, os.W_OK | os.X_OK):
            # an existing folder that cannot be renamed aside (read-only, or immutable: chattr +i stops root too)
            # would fail only at the end, after the whole suite
            raise OutputDirError(f"--out {out}: it cannot be replaced (the folder is not writable); give another "
                                 "--out")
        stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.parent))
    except BaseException:
        lock.unlink(missing_ok=True)
        raise
    kept = False
    try:
        yield stage
        old = None
        try:
            if out.exists():
                old = out.with_name(f".{out.name}.old-{os.getpid()}")
                out.rename(old)
            stage.rename(out)
        except OSError as exc:  # the swap failed after the work: keep the results where they are, say where
            if old is not None and old.exists() and not out.exists():
                old.rename(out)
            kept = True
            raise OutputDirError(f"--out {out}: cannot put the results in place ({exc.strerror or exc}); they are "
                                 f"in {stage}") from None
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    finally:
        if stage.exists() and not kept:
            shutil.rmtree(stage, ignore_errors=True)
        lock.unlink(missing_ok=True)


def moved_paths(paths: dict[str, Path], stage: Path, out: Path) -> dict[str, Path]:
    """Paths written into a :func:`staged_out_dir` stage, as they read once the stage has become ``out``."""
    return {k: out / Path(p).relative_to(stage) for k, p in paths.items()}


def _fmt_rate(c: dict) -> str:
    """``score / miss rate (S/WS/M/F: falls f, touches t)``; the miss rate is ``–`` for a cell without planks."""
    n = c["counts"]
    rate = "–" if c["success_rate"] is None else f"{c['success_rate']:.2f}"
    miss = c.get("miss_rate")
    miss_s = "–" if miss is None else f"{miss:.2f}"
    text = f"{rate} / {miss_s} ({'/'.join(str(n.get(k, 0)) for k in OUTCOMES)}"
    fails = c.get("fails")
    if fails and n.get("F", 0):
        text += f": {fails['fall']}f {fails['touch']}t" + (f" {fails['other']}o" if fails["other"] else "")
    return text + ")"


ENTRY_LEGEND = ("- entries: score / miss rate (S/WS/M/F counts: the failures split into f falls, tipped over or "
                "never stabilised, t trunk touches after which the robot stabilised, o others). Score = mean over "
                "trials of S = 1, WS = 0.8 (the named feet touched the plank, hopped off, the robot stabilised), M = 0 "
                "(stabilised, but a named foot never touched its plank: the jump missed its obstacle), F = 0 (a touch "
                "too: the headline score is the strict one). Miss rate = share of trials in which a named foot never "
                "touched its plank, failed ones included (– without planks)")


def markdown_report(results: dict[str, dict]) -> str:
    """Markdown tables: landing success (scenario x height), other suites, reasons, accuracy and energy."""
    lines: list[str] = []
    for label, res in results.items():
        m = res["meta"]
        lines += [f"# Landing evaluation: {label}", "",
                  f"- policy: `{json.dumps(m.get('policy', {}))}`; task: `{m.get('task', '?')}`",
                  f"- trials per cell: {m['num_trials']}, seed {m['seed']}; sim dt {m['sim_dt']} s, decimation "
                  f"{m['decimation']} (policy {1 / m['policy_dt']:.0f} Hz); Kp {m['kp']}, Kd {m['kd']}"
                  + (f"; action noise std {m['action_noise']:g}" if m.get("action_noise") else ""),
                  ENTRY_LEGEND, ""]
        grids = grid_suites(res["cells"])
        for k, name in enumerate(grids):  # the plank grid (landing), and any other suite reported as a grid
            if len(grids) > 1:
                lines += ([""] if k else []) + [f"**{name}**", ""]
            lines += _grid_table([c for c in res["cells"] if c["suite"] == name])
        other = [c for c in res["cells"] if c["suite"] not in grids]
        if other:
            lines += ["", "| suite | cell | score / miss (S/WS/M/F) | reasons | max roll | max pitch |",
                      "|---|---|---|---|---|---|"]
            for c in other:
                lines.append(f"| {c['suite']} | {c['key']} | {_fmt_rate(c)} | {_reasons(c)} | "
                             f"{_num(c['mean']['max_abs_roll'])} | {_num(c['mean']['max_abs_pitch'])} |")
        lines += ["", "## Reasons per cell", "", "| cell | reasons |", "|---|---|"]
        lines += [f"| {c['key']} | {_reasons(c)} |" for c in res["cells"]]
        lines += ["", "## Landing accuracy (xy error vs the plan, m)", "",
                  "| cell | jump distance | landing error | foot error at touch-down FR/FL/RR/RL | final foot error |",
                  "|---|---|---|---|---|"]
        for c in res["cells"]:
            mm = c["mean"]
            lines.append(f"| {c['key']} | {_num(mm['jump_distance'])} | {_num(mm['landing_error'])} | "
                         f"{_feet(mm['foot_error_touchdown'])} | {_feet(mm['foot_error_final'])} |")
        lines += ["", "## Energy per leg (J, mean over trials)", "",
                  "| cell | take-off FR/FL/RR/RL | landing recovery FR/FL/RR/RL | landing share FR/FL/RR/RL |",
                  "|---|---|---|---|"]
        for c in res["cells"]:
            mm = c["mean"]
            share = " / ".join("–" if mm["energy_landing_share"][f] is None else f"{100 * mm['energy_landing_share'][f]:.1f}%"
                               for f in FEET)
            lines.append(f"| {c['key']} | {_feet(mm['energy_takeoff'], 2)} | {_feet(mm['energy_landing'], 2)} | "
                         f"{share} |")
        lines.append("")
    return "\n".join(lines)


def _grid_table(land: list[dict]) -> list[str]:
    """One grid suite's cells as scenario x height, with a mean per scenario and one per height."""
    if not land:
        return []
    heights = sorted({c["height"] for c in land if c["groups"]})
    scen = list(dict.fromkeys(c["scenario"] for c in land))
    lines = ["| scenario | " + " | ".join(f"{h * 100:.0f} cm" for h in heights) + " | mean score / miss, falls |",
             "|---" * (len(heights) + 2) + "|"]
    for s in scen:
        row = {c["height"]: c for c in land if c["scenario"] == s}
        cols = [_fmt_rate(row[h]) if h in row else "" for h in heights]
        lines.append(f"| {s} | " + "".join(f"{c} | " for c in cols) + f"{_mean_pair(list(row.values()))} |")
    if len(scen) > 1:  # the paper's Fig. 4 in one line: per height, the mean over the scenarios
        cols = [_mean_pair([c for c in land if c["height"] == h and c["groups"]]) for h in heights]
        lines.append("| mean | " + "".join(f"{c} | " for c in cols) + f"{_mean_pair([c for c in land if c['groups']])} |")
    return lines


def _mean_pair(cells: list[dict]) -> str:
    """Mean score / mean miss rate of some cells, and their mean fall rate (``–`` where none has a value)."""
    def mean(key: str) -> str:
        v = [c.get(key) for c in cells if c.get(key) is not None]
        return f"{np.mean(v):.2f}" if v else "–"

    falls = mean("fall_rate")
    return f"{mean('success_rate')} / {mean('miss_rate')}" + ("" if falls == "–" else f", falls {falls}")


def _reasons(c: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in c["reasons"].items())


def _num(x: float | None, d: int = 3) -> str:
    return "–" if x is None else f"{x:.{d}f}"


def _feet(d: dict, digits: int = 3) -> str:
    return " / ".join(_num(d[f], digits) for f in FEET)


def compare_results(dirs: Sequence[str | Path], out_dir: str | Path, labels: Sequence[str] | None = None,
                    figures: bool = True) -> dict:
    """Several result folders (policies, or one policy at two sim dts) in one table and one set of figures."""
    dirs = [Path(d) for d in dirs]
    labels = list(labels) if labels else []
    if labels and len(labels) != len(dirs):  # cut or padded with the runs' own labels, a table would misname runs
        raise ValueError(f"{len(labels)} labels for {len(dirs)} result folders: give one label per folder, or none")
    runs: dict[str, tuple[dict, dict]] = {}
    for k, d in enumerate(dirs):
        f = d / "results.json"
        if not f.is_file():
            raise FileNotFoundError(f"{f} does not exist (run evaluate.py --out {d} first)")
        try:
            res = rescore(json.loads(f.read_text()))
        except (json.JSONDecodeError, KeyError, TypeError, AttributeError) as exc:
            raise ValueError(f"{f} is not a results.json written by evaluate.py ({type(exc).__name__}: {exc})") from None
        label = labels[k] if k < len(labels) else res["meta"].get("label", d.name)
        if label in runs:
            label = f"{label} ({d.name})"
        traces = load_traces(d / "traces.npz") if (d / "traces.npz").is_file() else {}
        runs[label] = (res, traces)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    table = comparison_table({k: v[0] for k, v in runs.items()})
    with atomic_write(out / "comparison.md") as f:
        f.write(table)
    paths = {"markdown": out / "comparison.md"}
    if figures:
        from legged_jump.eval.plots import draw_figures  # matplotlib only when figures are drawn

        paths.update(draw_figures(runs, out / "figures", joint_tracking=False))
    return paths


def comparison_table(results: dict[str, dict]) -> str:
    """Success rate per cell and policy; with two inputs, their difference (e.g. sim-to-sim: dt 1 ms - 5 ms)."""
    labels = list(results)
    keys = list(dict.fromkeys(c["key"] for r in results.values() for c in r["cells"]))
    by = {lab: {c["key"]: c for c in r["cells"]} for lab, r in results.items()}
    pair = len(labels) == 2
    head = "| cell | " + " | ".join(labels) + (" | Δ score (2nd − 1st) | p: S / falls |" if pair else " |")
    lines = ["# Comparison", "", ", ".join(f"{lab}: sim dt {r['meta']['sim_dt']} s" for lab, r in results.items()),
             "", ENTRY_LEGEND, "", head, "|---" * (len(labels) + 1 + 2 * pair) + "|"]
    beyond = {"success": [], "falls": []}
    for k in keys:
        cols = [_fmt_rate(by[lab][k]) if k in by[lab] else "" for lab in labels]
        row = f"| {k} | " + " | ".join(cols)
        if pair:
            a, b = (by[lab].get(k) for lab in labels)
            row += " | " + ("" if a is None or b is None else f"{b['success_rate'] - a['success_rate']:+.2f}")
            row += " | " + ("" if a is None or b is None else _p_column(k, cell_differences(a, b), beyond, labels))
        lines.append(row + " |")
    for name in grid_suites(c for r in results.values() for c in r["cells"]):
        heights = sorted({c["height"] for r in results.values() for c in r["cells"]
                          if c["suite"] == name and c["groups"]})
        for h in heights:  # the paper's Fig. 4 per height: mean over the grid's scenarios
            cols = [_mean_pair([c for c in results[lab]["cells"] if c["suite"] == name and c["groups"]
                                and c["height"] == h]) for lab in labels]
            lines.append(f"| {name} mean @ {h * 100:.0f} cm | " + " | ".join(cols)
                         + (" | | |" if pair else " |"))
    if pair:
        lines += ["", f"p: Fisher's exact test, two-sided, on the strict successes (S) and on the falls of the two "
                  f"policies in each cell (`legged_jump.eval.stats`); * = p < {ALPHA} (beyond the trial noise). "
                  f"Beyond it on S: {', '.join(beyond['success']) or 'none'}; on falls: "
                  f"{', '.join(beyond['falls']) or 'none'} (the policy named is the better one)."]
    lines += ["", "Means per cell: jump distance / landing error (m), max |roll| (rad), landing-recovery energy of all "
              "legs (J)", "", "| cell | " + " | ".join(labels) + " |", "|---" * (len(labels) + 1) + "|"]
    for k in keys:
        lines.append(f"| {k} | " + " | ".join(_metrics(by[lab].get(k)) for lab in labels) + " |")
    return "\n".join(lines) + "\n"


def _p_column(key: str, diff: dict, beyond: dict[str, list[str]], labels: Sequence[str]) -> str:
    """``p_S / p_falls`` of one cell, starred below ALPHA; the starred keys go into ``beyond`` with the better
    policy's label (more successes, fewer falls)."""
    parts = []
    for what in ("success", "falls"):
        d = diff.get(what)
        if d is None:
            parts.append("–")
            continue
        parts.append(f"{d.p:.3f}{'*' if d.beyond_noise else ''}")
        if d.beyond_noise:
            second_better = (d.second / d.trials_second > d.first / d.trials_first) == (what == "success")
            beyond[what].append(f"{key} ({labels[int(second_better)]})")
    return " / ".join(parts)


def _metrics(cell: dict | None) -> str:
    if cell is None:
        return ""
    m = cell["mean"]
    energy = [v for v in m["energy_landing"].values() if v is not None]
    total = f"{sum(energy):.1f}" if energy else "–"
    return f"{_num(m['jump_distance'], 2)} / {_num(m['landing_error'], 2)}, {_num(m['max_abs_roll'], 2)}, {total}"

