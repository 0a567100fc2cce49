"""One run folder type, written by training and read by play, evaluation and resume.

A run folder ``logs/<experiment>/<date_time>_<run_name>/`` describes itself:

* ``run.yaml``: which task it trained (so a flat run is never evaluated or resumed as a rough one), when, how;
* ``env_cfg.yaml`` / ``train_cfg.yaml``: the resolved configs (network sizes, gains, reward table);
* ``reference.npz``: the plan it tracked;
* ``model_<it>.pt``: checkpoints (rsl-rl's), found by :func:`legged_jump.utils.helpers.get_load_path`.

Reading checks what can be checked and says which file and field is wrong: a YAML that does not parse or holds a
value of the wrong type is an error; a missing ``env_cfg.yaml`` or ``run.yaml`` (runs older than these files) is a
warning, and the task's current defaults fill in.
"""

from __future__ import annotations

import shutil
import sys
import warnings
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from legged_jump.utils.config import class_to_dict, config_schema, update_from_dict, validate_config
from legged_jump.utils.io import WriteError, atomic_target, atomic_write

if TYPE_CHECKING:
    from legged_jump.utils.helpers import RunArgs
    from legged_jump.utils.task_registry import TaskEntry, TaskRegistry

RUN_FILE = "run.yaml"
ENV_CFG_FILE = "env_cfg.yaml"
TRAIN_CFG_FILE = "train_cfg.yaml"
REFERENCE_FILE = "reference.npz"
EXPORT_DIR = "exported"
#: The exported policy files play.py writes into ``<run>/exported/`` (:mod:`legged_jump.rl.export`), by role.
EXPORTED_POLICIES = {"torchscript": "policy.pt", "onnx": "policy.onnx"}


class WrongTaskError(ValueError):
    """A run folder recorded another task than the one asked for (``path``: the folder)."""

    def __init__(self, message: str, path: Path) -> None:
        super().__init__(message)
        self.path = path


@dataclass(frozen=True)
class RunFolder:
    """A run folder on disk."""

    path: Path

    # ------------------------------------------------------------------ writing (train)
    @classmethod
    def create(cls, root: str | Path, name: str) -> RunFolder:
        """A new, empty run folder ``root/name``, made exclusively: where the name is taken (a second training started
        in the same second with the same ``--run_name``, or a folder left by an earlier run) the next free
        ``name_1``, ``name_2``, ... is used. ``mkdir`` either creates the folder or fails, so two processes can never
        both get the same one, and neither writes into the other's checkpoints or tensorboard files."""
        root = Path(root)
        if root.exists() and not root.is_dir():
            raise WriteError(root, "it is a file, not a folder (the log root: see $LEGGED_JUMP_LOGS)")
        root.mkdir(parents=True, exist_ok=True)
        for k in range(10_000):
            path = root / (name if k == 0 else f"{name}_{k}")
            try:
                path.mkdir()
            except FileExistsError:
                continue
            return cls(path)
        raise WriteError(root / name, "10000 folders of that name exist")

    def write(self, task: str, env_cfg: Any, train_cfg: Any, reference: Any, init_from: str | None = None) -> None:
        """Record the task, the resolved configs and the reference, each file atomically (``init_from``: the
        checkpoint a fine-tune started from, so the chain behind a policy can be read from its folder)."""
        self.path.mkdir(parents=True, exist_ok=True)
        info = {"task": task, "created": datetime.now().isoformat(timespec="seconds"), "argv": list(sys.argv)}
        if init_from:
            info["init_from"] = init_from
        for name, data in ((RUN_FILE, info), (ENV_CFG_FILE, class_to_dict(env_cfg)),
                           (TRAIN_CFG_FILE, class_to_dict(train_cfg))):
            with atomic_write(self.path / name) as f:
                yaml.safe_dump(data, f, sort_keys=False)
        src = getattr(reference, "source_path", None)
        target = self.path / REFERENCE_FILE
        if src and Path(src).is_file():
            tmp = atomic_target(target)
            try:
                shutil.copyfile(src, tmp)
                tmp.replace(target)
            finally:
                tmp.unlink(missing_ok=True)
        else:
            reference.save(target)

    # ------------------------------------------------------------------ reading (play, evaluate, resume)
    def info(self) -> dict:
        """``run.yaml`` as a dict (empty for runs older than the file)."""
        path = self.path / RUN_FILE
        if not path.is_file():
            return {}
        data = _load_yaml(path)
        if not isinstance(data, dict):
            raise ValueError(f"{path}: expected a mapping with 'task', got {type(data).__name__}")
        return data

    def check_task(self, task: str) -> None:
        """Refuse a run of another task: its scores or its continuation would carry the wrong name."""
        recorded = self.info().get("task")
        if recorded is None:
            warnings.warn(f"{self.path} has no {RUN_FILE} (an older run): cannot check that it is a '{task}' run",
                          stacklevel=2)
        elif recorded != task:
            raise WrongTaskError(f"run {self.path} was trained as task '{recorded}', not '{task}': "
                                 f"pass --task {recorded} (or pick a run of '{task}')", self.path)

    def read_configs(self, env_cfg: Any, train_cfg: Any) -> None:
        """Overwrite ``env_cfg`` / ``train_cfg`` (the task's current configs) with what the run recorded.

        A field newer than the run takes its config family's base value, which is the behaviour before the field
        existed (every training aid is off there), not the task's current default. Fields the run has but the
        config no longer knows are ignored with a warning.
        """
        for cfg, name in ((env_cfg, ENV_CFG_FILE), (train_cfg, TRAIN_CFG_FILE)):
            path = self.path / name
            if not path.is_file():
                warnings.warn(f"{path} is missing: using the task's current {name[:-5]} instead", stacklevel=2)
                continue
            saved = _load_yaml(path)
            if not isinstance(saved, dict):
                raise ValueError(f"{path}: expected a mapping of config sections, got {type(saved).__name__}")
            schema = config_schema(cfg)
            update_from_dict(cfg, _missing(class_to_dict(schema), saved), strict=False)
            skipped = update_from_dict(cfg, saved, strict=False)
            if skipped:
                warnings.warn(f"{path}: fields no longer in the config were ignored: {', '.join(skipped)}",
                              stacklevel=2)
            try:
                validate_config(cfg, schema)
            except ValueError as exc:
                problems = "; ".join(line.strip() for line in str(exc).splitlines()[1:]) or str(exc)
                raise ValueError(f"{path}: {problems}") from None

    def changed_fields(self, env_cfg: Any, train_cfg: Any) -> list[str]:
        """Dotted names whose value in the given configs differs from the run's recorded ones."""
        out: list[str] = []
        for cfg, name, prefix in ((env_cfg, ENV_CFG_FILE, ""), (train_cfg, TRAIN_CFG_FILE, "train.")):
            path = self.path / name
            if path.is_file():
                saved = _load_yaml(path)
                if isinstance(saved, dict):
                    out += [prefix + k for k in _diff(class_to_dict(cfg), saved)]
        return out

    def reference(self) -> Any:
        """The run's plan, or None for a run without ``reference.npz``."""
        from legged_jump.planning import JumpReference

        path = self.path / REFERENCE_FILE
        return JumpReference.load(path) if path.is_file() else None

    def exported(self) -> dict[str, Path]:
        """The exported policy files of the run (``exported/policy.pt``, ``policy.onnx``) that exist, by role."""
        return {role: self.path / EXPORT_DIR / name for role, name in EXPORTED_POLICIES.items()
                if (self.path / EXPORT_DIR / name).is_file()}

    @staticmethod
    def open(task: str, load_run: str | Path | None = None, checkpoint: int | None = None,
             experiment: str | None = None, registry: TaskRegistry | None = None, root: str | Path | None = None,
             need_checkpoint: bool = True) -> OpenedRun:
        """Open a run of ``task`` in one call: :func:`open_run`."""
        return open_run(task, load_run, checkpoint, experiment=experiment, registry=registry, root=root,
                        need_checkpoint=need_checkpoint)


@dataclass
class OpenedRun:
    """A run as every reader needs it: its task (looked up once), its folder, checkpoint, configs, plan and exports.

    Built by :func:`open_run` for play (``legged_jump.rl.playback``), evaluate (``legged_jump.eval.cli``) and train's
    ``--resume`` (``legged_jump.rl.runner``). ``env_cfg`` / ``train_cfg`` are the task's config classes filled from
    the run's YAML files (a field newer than the run takes its family's base value: :meth:`RunFolder.read_configs`);
    ``reference`` is the run's ``reference.npz``, else the plan the task config asks for (resolved on first use:
    a resume that never needs it plans nothing).
    """

    task: str
    entry: TaskEntry
    folder: RunFolder
    checkpoint: Path | None
    env_cfg: Any
    train_cfg: Any
    _reference: Any = field(default=None, repr=False)

    @property
    def run_dir(self) -> Path:
        return self.folder.path

    @property
    def reference(self) -> Any:
        if self._reference is None:
            self._reference = self.folder.reference()
            if self._reference is None:
                self._reference = self.entry.reference_loader(self.env_cfg)
        return self._reference

    @property
    def exported(self) -> dict[str, Path]:
        """The run's exported policy files (:meth:`RunFolder.exported`)."""
        return self.folder.exported()

    def make_env(self, args: RunArgs | None = None, env_cfg: Any = None) -> tuple[Any, Any]:
        """The task's env on this run's plan, from ``env_cfg`` (default: the run's own config; play and evaluation
        pass its deployment form) and the command line resolved in ``args`` (:meth:`TaskEntry.make_env`)."""
        return self.entry.make_env(args, env_cfg=self.env_cfg if env_cfg is None else env_cfg,
                                   reference=self.reference)


def open_run(task: str, load_run: str | Path | None = None, checkpoint: int | None = None, *,
             experiment: str | None = None, registry: TaskRegistry | None = None, root: str | Path | None = None,
             need_checkpoint: bool = True) -> OpenedRun:
    """The run of ``task`` that ``--load_run`` / ``--checkpoint`` name (default: the latest run under ``root``, by
    default ``logs/<experiment or the task's experiment_name>/``, and its latest readable checkpoint).

    ``load_run`` is a run folder's name under ``root`` or a path to one; ``need_checkpoint=False`` opens a folder
    without checkpoints (an export standing in a run folder: its configs and plan). The folder must be of ``task``
    (``run.yaml``), its configs must read and validate; every error names the file.

    Raises:
        KeyError: an unknown task. FileNotFoundError: no such run or checkpoint. ValueError: a run of another task,
        an unreadable file.
    """
    from legged_jump import logs_dir
    from legged_jump.utils.helpers import get_load_path

    if registry is None:
        from legged_jump.utils.task_registry import task_registry as registry
    entry = registry.get(task)  # the one lookup of the task name
    env_cfg, train_cfg = entry.task_cfg(), entry.train_cfg()
    if need_checkpoint:
        base = Path(root) if root is not None else logs_dir() / (experiment or train_cfg.runner.experiment_name)
        ckpt: Path | None = get_load_path(base, None if load_run is None else str(load_run), checkpoint)
        folder = RunFolder(ckpt.parent)
    else:
        if load_run is None:
            raise ValueError("open_run without a checkpoint needs the run folder (load_run)")
        ckpt, folder = None, RunFolder(Path(load_run))
    folder.check_task(task)
    folder.read_configs(env_cfg, train_cfg)
    return OpenedRun(task, entry, folder, ckpt, env_cfg, train_cfg)


def _load_yaml(path: Path) -> Any:
    try:
        with open(path) as f:
            return yaml.safe_load(f)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1})" if mark is not None else ""
        raise ValueError(f"{path} is not valid YAML{where}: {getattr(exc, 'problem', None) or exc}") from None
    except UnicodeDecodeError:
        raise ValueError(f"{path} is not a text YAML file") from None


def _missing(full: dict, saved: dict) -> dict:
    """The entries of ``full`` whose keys ``saved`` lacks (nested)."""
    out = {}
    for key, value in full.items():
        if key not in saved:
            out[key] = value
        elif isinstance(value, dict) and isinstance(saved[key], dict):
            sub = _missing(value, saved[key])
            if sub:
                out[key] = sub
    return out


def _diff(now: dict, saved: dict, path: str = "") -> list[str]:
    out = []
    for key in sorted(set(now) | set(saved)):
        where = f"{path}.{key}" if path else key
        a, b = now.get(key), saved.get(key)
        if isinstance(a, dict) and isinstance(b, dict):
            out += _diff(a, b, where)
        elif a != b and not (isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)) and list(a) == list(b)):
            out.append(where)
    return out
