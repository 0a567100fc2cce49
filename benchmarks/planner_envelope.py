"""Where the planner's envelope ends: solve a grid of targets and record, per target, what happened.

    python benchmarks/planner_envelope.py                 # full grid: distance 0..1.2 (0.1), lateral -0.6..0.6 (0.1),
                                                          # height -0.2..0.25 (0.05): 13 x 13 x 10 = 1690 targets
    python benchmarks/planner_envelope.py --coarse        # steps 0.2 / 0.2 / 0.1: 7 x 7 x 5 = 245 targets
    python benchmarks/planner_envelope.py --coarse --plot-only   # redraw the figure from the CSV
    python benchmarks/planner_envelope.py --shard 1/2 & python benchmarks/planner_envelope.py --shard 2/2   # 2 cores
    python benchmarks/planner_envelope.py --retry-infeasible [--shard K/N]   # the sweep's IPOPT failures again, at
                                                          # the planner's own CPU limit (60 s), into *_retry.csv

Every target is solved from the analytic guess (no warm start: the map says what the planner solves on its own) by
one planner, so the NLP is built once. Each row is appended to the CSV (flushed and synced) as soon as its target is
done, and a rerun skips the targets already in the file: a killed sweep loses at most the target it was solving.
``--shard K/N`` takes every N-th of the targets still to do, from the K-th on: N processes, one a core, share the
sweep and its CSV (each row is one appended write; the header is written by whichever creates the file).

Outcomes:
* ``solved``: IPOPT converged, the landing is within tolerance and no body is below the terrain (the after-check);
* ``refused``: the planner said no for a stated reason -- before IPOPT (``Target_Out_Of_Reach``: beyond the reach
  bound; ``Footholds_Overlap``: start and landing footholds on two grounds closer than the step's ramp) or after it
  (``Target_Out_Of_Reach``: the closest jump the robot can make misses the landing; ``Below_Ground``);
* ``infeasible``: IPOPT failed (its status: CPU limit, restoration failure, ...) -- no statement about the robot.

``--max-cpu`` bounds IPOPT's CPU time per target (both attempts together, default 20 s) so that a failing target
does not cost the default minute; a target that needs more is reported as infeasible with IPOPT's CPU-limit status.
Such a row says what the sweep's budget allowed, not what the planner does: ``--retry-infeasible`` solves the
infeasible targets again with the planner's own limit (``IpoptCfg.max_cpu_time``, unless ``--max-cpu`` is given) and
appends them to ``<csv>_retry.csv`` (resumable and shardable the same way). The table and the figure read a retried
target's row from there (marked ``*`` in the figure, counted in the table's last column).
"""

from __future__ import annotations

import argparse
import csv
import os
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from legged_jump import ROOT_DIR
from legged_jump.planning import InfeasibleJumpError, JumpPlanner, JumpTarget, PlannerCfg

FIGURES = ROOT_DIR / "docs" / "figures"
FIELDS = ("distance", "lateral", "height", "outcome", "status", "iterations", "cpu_s", "wall_s", "reason")
RETRY_FIELDS = (*FIELDS, "max_cpu_s")
REFUSALS = {"Target_Out_Of_Reach", "Footholds_Overlap", "Below_Ground", "unreachable_landing", "unreachable_clearance"}


def grid(coarse: bool) -> list[JumpTarget]:
    """The sweep's targets; lateral 0 and the positive side first, so a partial sweep already covers one half."""
    step_d, step_y, step_z = (0.2, 0.2, 0.1) if coarse else (0.1, 0.1, 0.05)
    dist = np.round(np.arange(0.0, 1.2 + 1e-9, step_d), 3)
    lat = np.round(np.arange(0.0, 0.6 + 1e-9, step_y), 3)
    lat = np.concatenate([lat, -lat[1:]])
    top = 0.2 if coarse else 0.25
    heights = np.round(np.arange(-0.2, top + 1e-9, step_z), 3)
    heights = heights[np.argsort(np.abs(heights), kind="stable")]
    return [
        JumpTarget(distance=float(d), lateral=float(y), height=float(z)) for z in heights for y in lat for d in dist
    ]


def _key(distance: float, lateral: float, height: float) -> tuple[float, float, float]:
    return round(float(distance), 3), round(float(lateral), 3), round(float(height), 3)


def done_targets(path: Path) -> set[tuple[float, float, float]]:
    return {_key(r["distance"], r["lateral"], r["height"]) for r in read_rows(path)}


def solve_one(planner: JumpPlanner, target: JumpTarget) -> dict:
    c0, t0 = time.process_time(), time.perf_counter()
    row = {"distance": target.distance, "lateral": target.lateral, "height": target.height}
    try:
        ref = planner.solve(target)
        s = ref.meta["solver"]
        row |= {"outcome": "solved", "status": s["status"], "iterations": s["iterations"], "reason": ""}
    except InfeasibleJumpError as exc:
        outcome = "refused" if exc.status in REFUSALS else "infeasible"
        reason = str(exc).replace("\n", " ")
        row |= {"outcome": outcome, "status": exc.status, "iterations": exc.stats.get("iterations", 0), "reason": reason}
    row |= {"cpu_s": round(time.process_time() - c0, 3), "wall_s": round(time.perf_counter() - t0, 3)}
    return row


def parse_shard(text: str) -> tuple[int, int]:
    """``K/N`` (1 <= K <= N) -> (K - 1, N)."""
    try:
        k, n = (int(v) for v in text.split("/"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"--shard needs K/N with integers, got {text!r}") from None
    if not 1 <= k <= n:
        raise argparse.ArgumentTypeError(f"--shard K/N needs 1 <= K <= N, got {text!r}")
    return k - 1, n


def retry_path(path: Path) -> Path:
    """Where ``--retry-infeasible`` writes: next to the sweep's CSV."""
    return path.with_name(f"{path.stem}_retry{path.suffix}")


def read_rows(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def merged_rows(path: Path) -> list[dict]:
    """The sweep's rows, each infeasible one replaced by its retry where one was run (``retried`` = its CPU limit)."""
    retried = {_key(r["distance"], r["lateral"], r["height"]): r for r in read_rows(retry_path(path))}
    out = []
    for r in read_rows(path):
        again = retried.get(_key(r["distance"], r["lateral"], r["height"]))
        out.append(dict(again, retried=again["max_cpu_s"]) if again is not None else dict(r, retried=""))
    return out


def _append_rows(path: Path, fields: tuple[str, ...], planner: JumpPlanner, todo: list[JumpTarget],
                 extra: dict | None = None) -> None:
    """Solve ``todo`` one by one, appending each row (flushed and synced) as soon as it is done."""
    path.parent.mkdir(parents=True, exist_ok=True)
    try:  # exclusive create: of several shards started together, one writes the header
        with path.open("x", newline="") as fh:
            csv.DictWriter(fh, fieldnames=fields).writeheader()
    except FileExistsError:
        pass
    with path.open("a", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields)
        for i, target in enumerate(todo):
            row = solve_one(planner, target) | (extra or {})
            writer.writerow(row)
            fh.flush()
            os.fsync(fh.fileno())
            print(f"[{i + 1}/{len(todo)}] {target.name()}: {row['outcome']} {row['status']} "
                  f"{row['iterations']} it {row['cpu_s']:.1f} s CPU", flush=True)


def _planner(max_cpu: float) -> JumpPlanner:
    base = PlannerCfg()
    return JumpPlanner(replace(base, ipopt=replace(base.ipopt, max_cpu_time=max_cpu)))


def sweep(path: Path, coarse: bool, max_cpu: float, shard: tuple[int, int] = (0, 1)) -> None:
    k, n = shard
    todo = [t for t in grid(coarse) if _key(t.distance, t.lateral, t.height) not in done_targets(path)][k::n]
    print(f"{len(todo)} targets to go ({path}, shard {k + 1}/{n}); load average {os.getloadavg()[0]:.1f}", flush=True)
    _append_rows(path, FIELDS, _planner(max_cpu), todo)


def retry_targets(path: Path) -> list[JumpTarget]:
    """The sweep's infeasible targets not yet in the retry file, in the sweep's order."""
    done = done_targets(retry_path(path))
    return [
        JumpTarget(distance=float(r["distance"]), lateral=float(r["lateral"]), height=float(r["height"]))
        for r in read_rows(path)
        if r["outcome"] == "infeasible" and _key(r["distance"], r["lateral"], r["height"]) not in done
    ]


def retry(path: Path, max_cpu: float, shard: tuple[int, int] = (0, 1)) -> None:
    k, n = shard
    todo = retry_targets(path)[k::n]
    out = retry_path(path)
    print(f"{len(todo)} infeasible targets to retry at {max_cpu:g} s CPU ({out}, shard {k + 1}/{n})", flush=True)
    _append_rows(out, RETRY_FIELDS, _planner(max_cpu), todo, {"max_cpu_s": max_cpu})


def plot(path: Path, out: Path) -> Path:
    """One heat map per landing height: distance across, lateral up; colour = outcome, text = IPOPT iterations."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    rows = merged_rows(path)
    heights = sorted({float(r["height"]) + 0.0 for r in rows})  # + 0.0: -0.0 is 0.0
    dists = sorted({float(r["distance"]) for r in rows})
    lats = sorted({float(r["lateral"]) for r in rows})
    codes = {"solved": 0, "refused": 1, "infeasible": 2}
    colors = ["#4caf50", "#ffb74d", "#e57373"]
    cols = max(min(len(heights), 5), 2)
    nrows = int(np.ceil(len(heights) / cols))
    fig, axes = plt.subplots(nrows, cols, figsize=(3.6 * cols, 3.4 * nrows), squeeze=False)
    for ax, z in zip(axes.ravel(), heights, strict=False):
        img = np.full((len(lats), len(dists)), np.nan)
        for r in rows:
            if float(r["height"]) != z:
                continue
            i, j = lats.index(float(r["lateral"])), dists.index(float(r["distance"]))
            img[i, j] = codes[r["outcome"]]
            label = r["iterations"] if r["outcome"] == "solved" else {"Footholds_Overlap": "ov", "Target_Out_Of_Reach": "far",
                                                                      "Below_Ground": "bg"}.get(r["status"], "x")
            label += "*" if r["retried"] else ""
            ax.text(dists[j], lats[i], label, ha="center", va="center", fontsize=6)
        step_d = dists[1] - dists[0] if len(dists) > 1 else 0.1
        step_y = lats[1] - lats[0] if len(lats) > 1 else 0.1
        ax.imshow(img, origin="lower", cmap=ListedColormap(colors), vmin=0, vmax=2, aspect="auto",
                  extent=(dists[0] - step_d / 2, dists[-1] + step_d / 2, lats[0] - step_y / 2, lats[-1] + step_y / 2))
        ax.set(title=f"landing height {z:+.2f} m", xlabel="distance [m]", ylabel="lateral [m]")
    for ax in axes.ravel()[len(heights):]:
        ax.axis("off")
    fig.legend(
        handles=[Patch(color=c, label=k) for k, c in zip(codes, colors, strict=True)],
        loc="lower center",
        ncol=3,
        fontsize=8,
        title="numbers: IPOPT iterations; ov: footholds overlap, far: out of reach, bg: below ground, x: IPOPT failed; "
        "*: retried at the planner's own CPU limit",
        title_fontsize=7,
    )
    fig.suptitle(f"planner envelope: {len(rows)} targets, analytic guess", fontsize=10)
    fig.tight_layout(rect=(0, 0.14 if nrows == 1 else 0.06, 1, 0.95))
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def summary(path: Path) -> str:
    """A markdown table per landing height: targets done, solved (median iterations, CPU), refused by reason,
    infeasible (IPOPT status), and how many of the sweep's infeasible ones were retried (with what outcome)."""
    rows = merged_rows(path)
    lines = [
        "| height [m] | targets | solved | median it. / CPU [s] of the solved | refused (reason: count) | infeasible "
        "| retried: solved / refused / infeasible |",
        "|---|---|---|---|---|---|---|",
    ]
    for z in sorted({float(r["height"]) for r in rows}, key=abs):
        sub = [r for r in rows if float(r["height"]) == z]
        ok = [r for r in sub if r["outcome"] == "solved"]
        ref: dict[str, int] = {}
        bad: dict[str, int] = {}
        for r in sub:
            if r["outcome"] == "refused":
                ref[r["status"]] = ref.get(r["status"], 0) + 1
            elif r["outcome"] == "infeasible":
                bad[r["status"]] = bad.get(r["status"], 0) + 1
        med = (
            f"{np.median([float(r['iterations']) for r in ok]):.0f} / {np.median([float(r['cpu_s']) for r in ok]):.1f}"
            if ok
            else "-"
        )
        fmt = lambda d: ", ".join(f"{k}: {v}" for k, v in d.items()) or "0"  # noqa: E731
        again = [r for r in sub if r["retried"]]
        tally = " / ".join(str(sum(r["outcome"] == o for r in again)) for o in ("solved", "refused", "infeasible"))
        lines.append(f"| {z + 0.0:+.2f} | {len(sub)} | {len(ok)} | {med} | {fmt(ref)} | {fmt(bad)} | "
                     f"{tally if again else '-'} |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--coarse", action="store_true", help="steps 0.2 / 0.2 / 0.1 m instead of 0.1 / 0.1 / 0.05")
    ap.add_argument("--out", type=Path, default=None, help="CSV (default docs/figures/planner_envelope[_coarse].csv)")
    ap.add_argument("--max-cpu", type=float, default=None,
                    help="IPOPT CPU seconds per target, both attempts (default 20; with --retry-infeasible the "
                    "planner's own limit)")
    ap.add_argument("--retry-infeasible", action="store_true",
                    help="solve the sweep's infeasible targets again into <csv>_retry.csv")
    ap.add_argument("--plot-only", action="store_true", help="only redraw the figure from the CSV")
    ap.add_argument("--shard", type=parse_shard, default=(0, 1), metavar="K/N",
                    help="solve every N-th target still to do, from the K-th (N processes share one CSV)")
    args = ap.parse_args()
    name = "planner_envelope_coarse" if args.coarse else "planner_envelope"
    path = args.out or FIGURES / f"{name}.csv"
    if args.retry_infeasible and not args.plot_only:
        retry(path, PlannerCfg().ipopt.max_cpu_time if args.max_cpu is None else args.max_cpu, args.shard)
    elif not args.plot_only:
        sweep(path, args.coarse, 20.0 if args.max_cpu is None else args.max_cpu, args.shard)
    print(f"wrote {plot(path, path.with_suffix('.png'))}")
    print(summary(path))


if __name__ == "__main__":
    main()
