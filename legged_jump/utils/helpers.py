"""Command-line flags (legged_gym's names), seeding, and finding runs and checkpoints.

The scripts parse their flags with :func:`get_args` and turn the run's part of them into one :class:`RunArgs`
(``RunArgs.from_namespace``), which is all the library is handed: the argparse ``Namespace`` stays in the script.
"""

from __future__ import annotations

import argparse
import errno
import math
import os
import random
import re
import warnings
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch


def positive_int(text: str) -> int:
    """argparse type for counts that must be at least 1 (worlds, iterations): 0 would silently mean "default"."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got '{text}'") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


class DefaultsHelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """``--help`` with each flag's default, except where there is none to show (None, off, empty): the help text
    says what happens then."""

    def _get_help_string(self, action: argparse.Action) -> str:
        if action.default in (None, False, "", []) or action.default is argparse.SUPPRESS:
            return action.help or ""
        return super()._get_help_string(action) or ""


def get_args(description: str = "legged_jump", extra: list[dict] | None = None) -> argparse.Namespace:
    """Parse legged_gym-style flags: --task, --num_envs, --max_iterations, --seed, --resume, ..."""
    p = argparse.ArgumentParser(description=description, formatter_class=DefaultsHelpFormatter)
    p.add_argument("--task", type=str, default="a1_jump_rough", help="registered task name")
    p.add_argument("--num_envs", type=positive_int, default=None,
                   help="number of parallel worlds (default: the task's env.num_envs; play: 16)")
    p.add_argument("--max_iterations", type=positive_int, default=None,
                   help="train: PPO iterations in all, a resumed run's included (default: the task's)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: the task's train config)")
    p.add_argument("--headless", action="store_true", help="no viewer (always true without a display)")
    p.add_argument("--resume", action="store_true",
                   help="train: load the latest run's latest checkpoint (or --load_run / --checkpoint) and train on "
                        "up to --max_iterations into a new run folder")
    p.add_argument("--load_run", type=str, default=None,
                   help="run folder name or path (default: the latest run of the task's experiment)")
    p.add_argument("--checkpoint", type=int, default=None,
                   help="checkpoint iteration (default: the latest readable one)")
    p.add_argument("--init_from", type=str, default=None, metavar="RUN_OR_CHECKPOINT",
                   help="fine-tune: start a new run (iteration 0) from the actor/critic weights of another run, "
                        "of any task with the same network (a run folder = its latest checkpoint, or a model_<it>.pt)")
    p.add_argument("--experiment_name", type=str, default=None,
                   help="log folder name under logs/ (default: the task's train.runner.experiment_name)")
    p.add_argument("--run_name", type=str, default=None,
                   help="train: suffix of the run folder <date_time>_<run_name> (letters, digits, . _ + = @ -)")
    p.add_argument("--device", type=str, default=None, help="torch device, e.g. cpu or cuda:0 (default: cpu)")
    p.add_argument("--threads", type=positive_int, default=None,
                   help="CPU threads of this process, for torch's intra-op pool and MuJoCo's rollout alike (default: "
                        "sim.nthread when set, else $OMP_NUM_THREADS when set, else every core this process may use). "
                        "Runs side by side: give each cores / runs, e.g. --threads 1 for two runs on 2 cores")
    p.add_argument("--sim_device", type=str, default=None,
                   help="where the physics runs: cpu, or cuda:N with --set sim.backend=warp (the env's tensors too)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                   help="override a config field, e.g. --set rewards.tracking_form=legged_gym; a train. prefix addresses "
                        "the train config: --set train.algorithm.entropy_coef=0.005 (repeatable)")
    for spec in extra or []:
        spec = dict(spec)
        name = spec.pop("name")
        p.add_argument(name, **spec)
    return p.parse_args()


@dataclass(frozen=True)
class RunArgs:
    """The command line of train.py / play.py, resolved once: which run, how many worlds, where, which seed.

    Why one object: the env's command-line handling (device, threads, seed, ``--set``) used to be read out of the
    argparse ``Namespace`` by whichever function needed a flag (the registry, the runner, the run folder), so a
    flag's meaning was spread over several files. A script builds this once (:meth:`from_namespace`); ``--device``
    is checked and ``--set`` parsed here, before any run is opened or world built, and :meth:`configure_env` is the
    one place that applies the rest to an env config. ``None`` means "not given" (the task's default) throughout.
    """

    task: str = "a1_jump_rough"
    load_run: str | None = None
    checkpoint: int | None = None
    experiment: str | None = None  # --experiment_name
    num_envs: int | None = None
    seed: int | None = None
    device: str | None = None
    sim_device: str | None = None
    threads: int | None = None
    overrides: tuple[str, ...] = ()  # --set, as typed (recorded in resume commands)
    # train.py only (play.py refuses them)
    resume: bool = False
    max_iterations: int | None = None
    init_from: str | None = None
    run_name: str | None = None
    #: ``overrides`` parsed: (task config part, train config part), see :func:`split_overrides`
    env_overrides: dict = field(init=False, repr=False, compare=False)
    train_overrides: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        check_torch_device(self.device or "cpu")  # a bad --device fails before any planning or world building
        object.__setattr__(self, "overrides", tuple(self.overrides))
        env_part, train_part = split_overrides(list(self.overrides))  # a bad --set fails here, by its text
        object.__setattr__(self, "env_overrides", env_part)
        object.__setattr__(self, "train_overrides", train_part)

    @classmethod
    def from_namespace(cls, args: argparse.Namespace) -> RunArgs:
        """The run's flags out of :func:`get_args`' namespace (or any object with some of its attributes: absent
        ones are "not given"); script-only flags (``--json``, ``--no_video``, ...) stay with the script."""
        def get(name: str, default: Any = None) -> Any:
            value = getattr(args, name, default)
            return default if value is None else value

        return cls(task=get("task", cls.task), load_run=get("load_run"), checkpoint=get("checkpoint"),
                   experiment=get("experiment_name"), num_envs=get("num_envs"), seed=get("seed"),
                   device=get("device"), sim_device=get("sim_device"), threads=get("threads"),
                   overrides=tuple(get("overrides", ())), resume=bool(get("resume", False)),
                   max_iterations=get("max_iterations"), init_from=get("init_from"), run_name=get("run_name"))

    @classmethod
    def of(cls, args: RunArgs | argparse.Namespace | None) -> RunArgs:
        """``args`` as a RunArgs: itself, a namespace converted (callers such as tests and benchmarks that build
        one by hand), or the defaults for None."""
        if isinstance(args, RunArgs):
            return args
        return cls() if args is None else cls.from_namespace(args)

    def configure_env(self, env_cfg: Any, default_seed: int) -> tuple[str, int]:
        """Apply the command line to ``env_cfg`` in place and to this process; return the env's (device, seed).

        In this order: ``--num_envs`` sizes the config, ``--set`` overrides its fields (so ``--set sim.backend=warp``
        or ``sim.nthread`` count below), the backend is checked, ``--threads`` sets the rollout's and torch's thread
        count together (:func:`configure_threads` says why), the process is seeded with ``--seed`` else
        ``default_seed`` (the task's train config's: env draws and torch's weights from one seed), and
        ``--sim_device`` decides the env's device (:func:`legged_jump.sim.factory.env_device`).
        """
        from legged_jump.sim.factory import check_backend, env_device
        from legged_jump.utils.config import update_from_dict

        env_cfg.runtime(num_envs=self.num_envs)
        if self.env_overrides:
            update_from_dict(env_cfg, self.env_overrides)
        check_backend(env_cfg.sim.backend)  # a misspelt --set sim.backend fails before any planning
        env_cfg.runtime(nthread=self.threads)
        configure_threads(self.threads, int(env_cfg.sim.nthread or 0))
        seed = int(self.seed) if self.seed is not None else int(default_seed)
        set_seed(seed)
        device = self.device or "cpu"
        if self.sim_device:  # where the physics runs; for sim.backend=warp also the env's device
            device = env_device(env_cfg.sim.backend, self.sim_device, self.device)
        return device, seed


def check_torch_device(spec: str, cpu_only: str | None = None) -> None:
    """Refuse a device this torch cannot use, in one line, before any world is built.

    ``cpu_only``: why the caller runs on the CPU alone (e.g. evaluate.py's MuJoCo C backend); any other device is
    then refused with that reason, after the checks that say what is wrong with the device itself.
    """
    try:
        dev = torch.device(spec)
    except (RuntimeError, ValueError):
        example = "cpu" if cpu_only else "cpu, cuda:0"
        raise ValueError(f"--device {spec!r} is not a torch device (e.g. {example})") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"--device {spec}: this torch ({torch.__version__}) has no usable CUDA "
                         "(torch.cuda.is_available() is False); use --device cpu")
    if cpu_only and dev.type != "cpu":
        raise ValueError(f"--device {spec}: {cpu_only}; use --device cpu")
    if dev.type == "cuda" and dev.index is not None and dev.index >= torch.cuda.device_count():
        raise ValueError(f"--device {spec}: only {torch.cuda.device_count()} CUDA device(s) visible")


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity on Linux, else all of them)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def configure_threads(requested: int | None = None, sim_nthread: int = 0) -> int:
    """Set torch's intra-op threads for this process and return the count.

    Why: torch starts one intra-op thread per core in every process. Two trainings side by side on 2 cores then run
    4 busy threads, and every small op waits on a descheduled partner: the same iteration took 2.9x longer than with
    one thread each (docs/benchmarks.md, "Threads"). So the process takes ``requested`` threads, else the MuJoCo
    rollout's ``sim_nthread`` (the physics and torch take turns, never run together, so one count fits both), else
    ``$OMP_NUM_THREADS`` if the user set it, else every core it may use.
    """
    if requested is not None and requested < 1:
        raise ValueError(f"--threads must be at least 1, got {requested}")
    if requested:
        n = int(requested)
    elif sim_nthread and sim_nthread > 0:
        n = int(sim_nthread)
    elif os.environ.get("OMP_NUM_THREADS", "").strip().isdigit() and int(os.environ["OMP_NUM_THREADS"]) > 0:
        n = int(os.environ["OMP_NUM_THREADS"])
    else:
        n = available_cores()
    if torch.get_num_threads() != n:
        torch.set_num_threads(n)
    return n


def set_seed(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)
    os.environ["PYTHONHASHSEED"] = str(seed)


def _iteration(name: str) -> int:
    m = re.fullmatch(r"model_(\d+)\.pt", name)
    return int(m.group(1)) if m else -1


def checkpoint_problem(path: str | Path) -> str | None:
    """Why ``path`` is not a readable torch checkpoint (None if it is): a cheap structural check, no unpickling.

    ``torch.save`` writes a zip archive whose directory sits at the end, so a truncated file (disk full, a kill
    mid-write) or a file of another kind fails here, and a flipped byte fails the archive's CRC check.
    """
    path = Path(path)
    try:
        if path.stat().st_size == 0:
            return "the file is empty"
        with zipfile.ZipFile(path) as z:
            bad = z.testzip()
        if bad is not None:
            return f"its entry {bad} is corrupt"
    except zipfile.BadZipFile:
        return "not a torch checkpoint (truncated, or not written by torch.save)"
    except OSError as exc:
        return f"cannot be read ({exc.strerror or exc})"
    return None


def get_load_path(root: str | Path, load_run: str | None = None, checkpoint: int | None = None) -> Path:
    """The checkpoint file of a run: the latest run and its latest *readable* checkpoint unless named.

    A truncated or corrupt checkpoint is never picked as the latest: it is skipped with a warning naming it.
    A checkpoint named with ``checkpoint`` that is unreadable is an error naming the file.

    Raises:
        FileNotFoundError: saying where it looked and what it found there.
        ValueError: the named checkpoint, or every checkpoint of the run, is unreadable.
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
    if checkpoint not in (None, -1):
        path = run_dir / f"model_{checkpoint}.pt"
        if not path.is_file():
            have = ", ".join(str(_iteration(f.name)) for f in ckpts)
            raise FileNotFoundError(f"checkpoint {path} does not exist; iterations saved there: {have}")
        problem = checkpoint_problem(path)
        if problem:
            raise ValueError(f"checkpoint {path} is unusable: {problem}; pick another with --checkpoint")
        return path
    for path in reversed(ckpts):
        problem = checkpoint_problem(path)
        if problem is None:
            return path
        warnings.warn(f"skipping checkpoint {path}: {problem}", stacklevel=2)
    raise ValueError(f"no readable checkpoint in {run_dir}: every model_<it>.pt there is truncated or corrupt")


def parse_overrides(items: list[str]) -> dict:
    """``["rewards.scales.base_pos=3", ...]`` -> nested dict; values are parsed as YAML (numbers, lists, bools).

    YAML 1.1 reads ``3e-4`` (no dot) as a string; such a value is taken as the number it spells. NaN and inf are
    refused: a NaN reward weight silently zeroes its term, an inf learning rate passes every type check.
    """
    import yaml

    out: dict = {}
    for item in items:
        if "=" not in item:
            raise ValueError(f"--set expects SECTION.FIELD=VALUE, got '{item}'")
        key, raw = item.split("=", 1)
        key = key.strip()
        if not key or any(not part for part in key.split(".")):
            raise ValueError(f"--set expects SECTION.FIELD=VALUE, got '{item}'")
        try:
            value = _numeric(yaml.safe_load(raw))
        except yaml.YAMLError as exc:
            raise ValueError(f"--set {key}: cannot parse '{raw}' ({exc.problem or exc})") from None
        bad = _non_finite(value)
        if bad is not None:
            raise ValueError(f"--set {key}={raw}: {bad} is not a finite number")
        node = out
        *path, last = key.split(".")
        for part in path:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ValueError(f"--set {key}: '{part}' is set to a value and used as a section")
        node[last] = value
    return out


def split_overrides(items: list[str]) -> tuple[dict, dict]:
    """``--set`` items as (task config dict, train config dict): a ``train.`` prefix addresses the train config,
    e.g. ``--set train.actor.distribution_cfg.init_std=0.5``; everything else the task config."""
    overrides = parse_overrides(items)
    return {k: v for k, v in overrides.items() if k != "train"}, overrides.get("train", {})


def _numeric(value):
    """A string that spells a number (``3e-4``, ``1E5``) as that number; lists element-wise."""
    if isinstance(value, list):
        return [_numeric(v) for v in value]
    if isinstance(value, str):
        try:
            return int(value) if re.fullmatch(r"[+-]?\d+", value.strip()) else float(value)
        except ValueError:
            return value
    return value


def _non_finite(value):
    """The first NaN/inf inside ``value`` (a number or a nested list), else None."""
    if isinstance(value, float) and not math.isfinite(value):
        return value
    if isinstance(value, (list, tuple)):
        for v in value:
            bad = _non_finite(v)
            if bad is not None:
                return bad
    return None


def os_error_message(exc: OSError) -> str:
    """One line for an OS error at a read or write: what failed on which file, and what usually helps."""
    from legged_jump.utils.io import WriteError

    if isinstance(exc, WriteError):
        return str(exc)
    where = exc.filename if exc.filename is not None else "a file"
    reason = exc.strerror or str(exc) or type(exc).__name__
    hint = {errno.ENOSPC: " (the disk is full: free space, or point $LEGGED_JUMP_LOGS / --out elsewhere)",
            errno.EDQUOT: " (disk quota exceeded)",
            errno.EACCES: " (no permission: pick a folder you can write, e.g. with $LEGGED_JUMP_LOGS or --out)",
            # what root gets from a folder or file marked immutable (chattr +i), where file modes do not stop it
            errno.EPERM: " (not permitted: a read-only or immutable folder or file, see lsattr; pick a folder you can "
                         "write, e.g. with $LEGGED_JUMP_LOGS or --out)",
            errno.EROFS: " (a read-only file system)",
            errno.ENOTDIR: " (a part of the path is a file, not a folder)"}.get(exc.errno or 0, "")
    return f"{reason}: {where}{hint}"


def run_cli(main, args) -> None:
    """Run a script's main; a user error (unknown task, missing run, bad config) and an OS error at a read or write
    (permission, not a folder, disk full) exit with one line, no traceback."""
    import sys

    from legged_jump.planning import InfeasibleJumpError, ReferenceFileError

    try:
        main(args)
    except (KeyError, FileNotFoundError, ValueError, InfeasibleJumpError, ReferenceFileError) as exc:
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
        sys.exit(f"error: {msg}")
    except OSError as exc:
        sys.exit(f"error: {os_error_message(exc)}")
    except KeyboardInterrupt:  # train.py handles its own (it saves first); elsewhere nothing is half-written
        print("\ninterrupted", file=sys.stderr)
        sys.exit(130)
