"""Command-line flags (legged_gym's names), seeding, and finding runs and checkpoints."""

from __future__ import annotations

import argparse
import os
import random
import re
from pathlib import Path

import numpy as np
import torch


def get_args(description: str = "legged_jump", extra: list[dict] | None = None) -> argparse.Namespace:
    """Parse legged_gym-style flags: --task, --num_envs, --max_iterations, --seed, --resume, ..."""
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--task", type=str, default="a1_jump_rough", help="registered task name")
    p.add_argument("--num_envs", type=int, default=None, help="number of parallel worlds")
    p.add_argument("--max_iterations", type=int, default=None, help="PPO iterations")
    p.add_argument("--seed", type=int, default=None, help="random seed")
    p.add_argument("--headless", action="store_true", help="no viewer (always true without a display)")
    p.add_argument("--resume", action="store_true", help="resume training from a checkpoint")
    p.add_argument("--load_run", type=str, default=None, help="run folder name (default: the latest)")
    p.add_argument("--checkpoint", type=int, default=None, help="checkpoint iteration (default: the latest)")
    p.add_argument("--experiment_name", type=str, default=None, help="log folder name under logs/")
    p.add_argument("--run_name", type=str, default=None, help="suffix of the run folder")
    p.add_argument("--device", type=str, default=None, help="torch device, e.g. cpu or cuda:0")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                   help="override a config field, e.g. --set rewards.tracking_form=legged_gym; a train. prefix addresses "
                        "the train config: --set train.algorithm.entropy_coef=0.005 (repeatable)")
    for spec in extra or []:
        spec = dict(spec)
        name = spec.pop("name")
        p.add_argument(name, **spec)
    return p.parse_args()


def set_seed(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    os.environ["PYTHONHASHSEED"] = str(seed)


def _iteration(name: str) -> int:
    m = re.fullmatch(r"model_(\d+)\.pt", name)
    return int(m.group(1)) if m else -1


def get_load_path(root: str | Path, load_run: str | None = None, checkpoint: int | None = None) -> Path:
    """The checkpoint file of a run: the latest run and latest checkpoint unless named.

    Raises:
        FileNotFoundError: saying where it looked and what it found there.
    """
    root = Path(root)
    if load_run is not None and Path(load_run).is_dir():
        run_dir = Path(load_run)
    else:
        if not root.is_dir():
            raise FileNotFoundError(f"no runs: the log folder {root} does not exist (train first, or pass --load_run)")
        runs = sorted(d for d in root.iterdir() if d.is_dir() and any(_iteration(f.name) >= 0 for f in d.iterdir()))
        if not runs:
            raise FileNotFoundError(f"no run with checkpoints (model_<it>.pt) in {root}")
        if load_run in (None, "", "-1"):
            run_dir = runs[-1]
        else:
            run_dir = root / load_run
            if not run_dir.is_dir():
                names = ", ".join(d.name for d in runs)
                raise FileNotFoundError(f"run '{load_run}' not found in {root}; runs there: {names}")
    ckpts = sorted((f for f in run_dir.iterdir() if _iteration(f.name) >= 0), key=lambda f: _iteration(f.name))
    if not ckpts:
        raise FileNotFoundError(f"no checkpoints (model_<it>.pt) in {run_dir}")
    if checkpoint in (None, -1):
        return ckpts[-1]
    path = run_dir / f"model_{checkpoint}.pt"
    if not path.is_file():
        have = ", ".join(str(_iteration(f.name)) for f in ckpts)
        raise FileNotFoundError(f"checkpoint {path} does not exist; iterations saved there: {have}")
    return path


def parse_overrides(items: list[str]) -> dict:
    """``["rewards.scales.base_pos=3", ...]`` -> nested dict; values are parsed as YAML (numbers, lists, bools)."""
    import yaml

    out: dict = {}
    for item in items:
        if "=" not in item:
            raise ValueError(f"--set expects SECTION.FIELD=VALUE, got '{item}'")
        key, raw = item.split("=", 1)
        node = out
        *path, last = key.strip().split(".")
        for part in path:
            node = node.setdefault(part, {})
        node[last] = yaml.safe_load(raw)
    return out


def run_cli(main, args) -> None:
    """Run a script's main; a user error (unknown task, missing run, bad config) exits with its message, no traceback."""
    import sys

    from legged_jump.planning import InfeasibleJumpError, ReferenceFileError

    try:
        main(args)
    except (KeyError, FileNotFoundError, ValueError, InfeasibleJumpError, ReferenceFileError) as exc:
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
        sys.exit(f"error: {msg}")
