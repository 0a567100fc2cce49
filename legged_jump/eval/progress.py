"""A training run's checkpoints side by side: the evaluation's scores against iteration, as a table and a figure.

A learning claim is measured against the plan at the checkpoints along the way, not only at the last one. Evaluate
each checkpoint into its own folder (``evaluate.py --load_run RUN --checkpoint N --out DIR/<label>_it<N>``), then::

    python -m legged_jump.eval.progress logs/eval_s7 --labels A,B --out docs/figures/ab.png

reads every ``<label>_it<N>/results.json`` below the folder and prints, per label and checkpoint, the flat cell's
S count and touch-down foot error, each landing cell's score, and the landing cells' mean score and fall rate; the
figure draws the last two (and the foot error) against iteration, one line per label.
"""

from __future__ import annotations

import argparse
import json
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

_NAME = re.compile(r"(?P<label>.+)_it(?P<it>\d+)$")


def checkpoint_rows(root: str | Path, labels: Sequence[str] | None = None) -> dict[str, list[dict]]:
    """{label: rows sorted by iteration}; a row holds the iteration, the flat cell and the landing cells' numbers."""
    out: dict[str, list[dict]] = {}
    for res in sorted(Path(root).glob("*_it*/results.json")):
        m = _NAME.match(res.parent.name)
        if m is None or (labels and m["label"] not in labels):
            continue
        cells = json.loads(res.read_text())["cells"]
        row: dict = {"iteration": int(m["it"]), "cells": {}}
        for c in cells:
            feet = [v for v in c["mean"]["foot_error_touchdown"].values() if v is not None]
            entry = {"score": c["success_rate"], "fall_rate": c.get("fall_rate"), "counts": c["counts"],
                     "foot_error": float(np.mean(feet)) if feet else None}
            row["cells"][c["key"]] = entry
        landing = [v for k, v in row["cells"].items() if k.startswith("landing/")]
        row["landing_mean"] = float(np.mean([v["score"] for v in landing])) if landing else None
        falls = [v["fall_rate"] for v in landing if v["fall_rate"] is not None]
        row["landing_falls"] = float(np.mean(falls)) if falls else None
        out.setdefault(m["label"], []).append(row)
    for rows in out.values():
        rows.sort(key=lambda r: r["iteration"])
    if not out:
        raise FileNotFoundError(f"no <label>_it<N>/results.json below {root}")
    return out


def progress_table(rows: dict[str, list[dict]]) -> str:
    """Markdown: one line per label and checkpoint."""
    keys = list(dict.fromkeys(k for rs in rows.values() for r in rs for k in r["cells"] if k.startswith("landing/")))
    head = ["run", "it.", "flat S", "flat foot error"] + [k.removeprefix("landing/") for k in keys]
    lines = ["| " + " | ".join(head + ["landing mean", "falls"]) + " |", "|" + "---|" * (len(head) + 2)]
    for label, rs in rows.items():
        for r in rs:
            flat = r["cells"].get("flat/flat")
            n = sum(flat["counts"].values()) if flat else 0
            fs = f"{flat['counts']['S']}/{n}" if flat else "–"
            fe = f"{100 * flat['foot_error']:.1f} cm" if flat and flat["foot_error"] is not None else "–"
            cols = [f"{r['cells'][k]['score']:.2f}" if k in r["cells"] else "" for k in keys]
            mean = "–" if r["landing_mean"] is None else f"{r['landing_mean']:.2f}"
            falls = "–" if r["landing_falls"] is None else f"{r['landing_falls']:.2f}"
            lines.append("| " + " | ".join([label, str(r["iteration"]), fs, fe] + cols + [mean, falls]) + " |")
    return "\n".join(lines)


def plot_progress(rows: dict[str, list[dict]], out: str | Path, title: str = "") -> Path:
    """Landing mean score, fall rate and flat foot error against iteration, one line per label."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    for label, rs in rows.items():
        it = [r["iteration"] for r in rs]
        axes[0].plot(it, [r["landing_mean"] for r in rs], "o-", label=label)
        axes[1].plot(it, [r["landing_falls"] for r in rs], "o-", label=label)
        fe = [100 * r["cells"]["flat/flat"]["foot_error"] if "flat/flat" in r["cells"] else np.nan for r in rs]
        axes[2].plot(it, fe, "o-", label=label)
    for ax, name in zip(axes, ("landing cells: mean score", "landing cells: fall rate",
                               "flat: foot error at touch-down (cm)"), strict=True):
        ax.set_xlabel("iteration")
        ax.set_title(name, fontsize=10)
        ax.grid(alpha=0.3)
    axes[0].set_ylim(-0.02, 1.02)
    axes[1].set_ylim(-0.02, 1.02)
    axes[0].legend(fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: Sequence[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("root", help="folder holding <label>_it<N>/results.json")
    p.add_argument("--labels", default=None, help="comma-separated labels to keep (default: all)")
    p.add_argument("--out", default=None, help="figure path (PNG); none: the table only")
    p.add_argument("--title", default="")
    args = p.parse_args(argv)
    rows = checkpoint_rows(args.root, args.labels.split(",") if args.labels else None)
    print(progress_table(rows))
    if args.out:
        print(f"figure: {plot_progress(rows, args.out, args.title)}")


if __name__ == "__main__":
    main()
