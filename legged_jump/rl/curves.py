"""Training curves from a run's tensorboard scalars, against iteration and wall time.

    python -m legged_jump.rl.curves logs/a1_jump_flat/<run> --out docs/figures/train_a1_jump_flat.png

The wall time is the event files' own timestamps, so a resumed run (a new folder) can be appended with
several run folders in order.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

DEFAULT_TAGS = (
    "Train/mean_reward",
    "Train/mean_episode_length",
    "Episode/jump_distance",
    "Episode/base_collision_rate",
    "Episode/rew_base_pos",
    "Episode/rew_joint_pos",
    "Episode/rew_feet_landing",
    "Episode/fall_rate",  # ended by tilt with the trunk clear (the rough tasks' falls)
    "Episode/settled_rate",  # ended early after a settled landing (termination.end_after_landing)
    "Policy/mean_std",  # PPO's exploration noise (train.runner.std_cap lowers it)
)


def read_scalars(run_dirs: list[Path], tags: tuple[str, ...] = DEFAULT_TAGS) -> dict[str, np.ndarray]:
    """{tag: array (k, 3) of (iteration, wall seconds of training, value)} over run folders given in order.

    A later folder is a resume: its iterations replace the earlier folders' from its first one on (a run resumed
    from checkpoint 100 re-logs 101...), and its wall clock continues where the earlier run was at that iteration,
    so the time between the two runs (idle, or spent on other runs) is not counted.
    """
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    merged: dict[str, np.ndarray] = {}
    for run in run_dirs:
        if not Path(run).is_dir():
            raise FileNotFoundError(f"run folder {run} does not exist")
        acc = EventAccumulator(str(run), size_guidance={"scalars": 0})
        acc.Reload()
        available = set(acc.Tags().get("scalars", []))
        rows = {t: np.array(sorted((e.step, e.wall_time, e.value) for e in acc.Scalars(t)), dtype=float)
                for t in tags if t in available}
        rows = {t: r for t, r in rows.items() if len(r)}
        if not rows:
            continue
        t_start = min(r[0, 1] for r in rows.values())
        for tag, new in rows.items():
            new[:, 1] -= t_start
            old = merged.get(tag)
            if old is not None:
                old = old[old[:, 0] < new[0, 0]]
                new[:, 1] += old[-1, 1] if len(old) else 0.0
                new = np.concatenate([old, new])
            merged[tag] = new
    if not merged:
        raise ValueError(f"no scalars among {tags} in {', '.join(map(str, run_dirs))}")
    return merged


def plot_curves(scalars: dict[str, np.ndarray], out: Path, title: str = "") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tags = list(scalars)
    fig, axes = plt.subplots(len(tags), 1, figsize=(7, 2.0 * len(tags)), sharex=True)
    axes = np.atleast_1d(axes)
    for ax, tag in zip(axes, tags, strict=True):
        arr = scalars[tag]
        ax.plot(arr[:, 0], arr[:, 2], lw=1.2)
        ax.set_ylabel(tag.split("/")[-1], fontsize=8)
        ax.grid(alpha=0.3)
    last = max(scalars.values(), key=lambda a: a[-1, 0])
    axes[-1].set_xlabel(f"iteration (wall time at the end: {last[-1, 1] / 3600:.2f} h)")
    if title:
        axes[0].set_title(title)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_play_sweep(summaries: list[Path], out: Path, title: str = "") -> Path:
    """Deterministic-policy jump numbers against the checkpoint's iteration, from ``play.py --json`` files: the
    learning curve that counts (the training scalars mix in exploration noise and started-on-the-plan episodes)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = []
    for path in summaries:
        d = json.loads(Path(path).read_text())
        name = Path(d.get("checkpoint", "")).stem
        if not name.startswith("model_"):
            raise ValueError(f"{path}: no checkpoint name model_<it>.pt in its 'checkpoint' field")
        rows.append((int(name.split("_")[1]), d))
    rows.sort(key=lambda r: r[0])
    it = [r[0] for r in rows]
    fig, (a, b) = plt.subplots(2, 1, figsize=(7, 4.5), sharex=True)
    a.plot(it, [100 * r[1]["survival_rate"] for r in rows], "o-", label="landed upright")
    if all("landed_beyond_rate" in r[1] for r in rows):
        a.plot(it, [100 * r[1]["landed_beyond_rate"] for r in rows], "s--",
               label=f"landed upright, >= {rows[0][1]['min_distance']:.2f} m")
    if all("trunk_clear_rate" in r[1] for r in rows):
        a.plot(it, [100 * r[1]["trunk_clear_rate"] for r in rows], "v:", label="no early end (trunk contact, or tilt where the run ends on it)")
    a.set_ylabel("robots [%]", fontsize=8)
    a.legend(fontsize=7)
    b.plot(it, [r[1]["distance_mean"] for r in rows], "o-", label="mean")
    if all("distance_p10" in r[1] for r in rows):
        b.plot(it, [r[1]["distance_p10"] for r in rows], "s--", label="10th percentile")
    b.plot(it, [r[1]["distance_min"] for r in rows], "v:", label="min")
    b.set_ylabel("forward jump [m]", fontsize=8)
    b.legend(fontsize=7)
    b.set_xlabel(f"iteration (checkpoint; {rows[0][1]['num_trials']} robots each)")
    for ax in (a, b):
        ax.grid(alpha=0.3)
    if title:
        a.set_title(title)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("runs", nargs="*", type=Path, help="run folders (in order, for resumed runs)")
    p.add_argument("--play", nargs="+", type=Path, default=None,
                   help="instead of runs: play.py --json files of several checkpoints, plotted against iteration")
    p.add_argument("--out", type=Path, required=True, help="PNG file")
    p.add_argument("--json", type=Path, default=None, help="also dump the scalars as JSON")
    p.add_argument("--title", default="")
    args = p.parse_args()
    if args.play:
        plot_play_sweep(args.play, args.out, args.title)
        print(f"wrote {args.out}")
        return
    if not args.runs:
        p.error("give run folders, or --play JSON files")
    scalars = read_scalars(args.runs)
    plot_curves(scalars, args.out, args.title)
    if args.json:
        args.json.write_text(json.dumps({k: v.tolist() for k, v in scalars.items()}))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
