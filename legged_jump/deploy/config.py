"""The deployment config: everything a control loop needs besides the policy file and the plan, in one JSON file.

Why a file of its own: the observation layout, its scales, the action scale and offset, the PD gains, the
feedforward law and the trigger live inside ``JumpEnv`` and its task config, which a robot's computer should not
need to import (no rsl-rl, no batched simulator, no task registry). Export (``play.py``,
:func:`legged_jump.rl.export.export_policy`) writes ``deploy.json`` next to ``policy.pt`` / ``policy.onnx`` and
copies the run's ``reference.npz`` there, so the folder ``exported/`` is a complete deployment.

The file records the SHA-256 of the policy files and of the plan it was written with: a folder whose files come
from two different exports (a policy retrained, a plan swapped) is refused with the file's name instead of
running a policy against a plan it never saw.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from legged_jump.utils.io import atomic_write

__all__ = [
    "DEPLOY_FILE",
    "FORMAT",
    "DeployConfig",
    "DeployConfigError",
    "ObsTerm",
    "file_sha256",
    "load_deploy_config",
]

DEPLOY_FILE = "deploy.json"
FORMAT = "legged_jump.deploy/1"
#: The observation terms a control loop knows how to build (the layout of envs/base/jump_env.py POLICY_OBS).
KNOWN_TERMS = ("ang_vel", "gravity", "joint_pos", "joint_vel", "actions", "ref_joint_pos", "trigger")


class DeployConfigError(ValueError):
    """A deployment config that cannot be used: says which file and which field."""


@dataclass(frozen=True)
class ObsTerm:
    """One term of the policy's observation vector, in order: ``(value - offset) * scale``.

    ``minus_default``: the homing posture is subtracted first (joint angles and the plan's joint angles)."""

    name: str
    size: int
    scale: float = 1.0
    minus_default: bool = False


@dataclass
class DeployConfig:
    """What the env feeds the policy and the PD, written once at export (see the module docstring)."""

    task: str
    joint_names: list[str]
    default_joint_pos: list[float]
    obs_terms: list[ObsTerm]
    policy_dt: float  # s: the policy's period (50 Hz)
    train_sim_dt: float  # s: the physics step it was trained at (the PD ran at this rate)
    action_scale: float
    action_clip: float
    action_offset: str  # "reference" (residual around the plan) | "default" (around the homing posture)
    kp: list[float]
    kd: list[float]
    torque_limit: list[float]  # N m, per joint (the MJCF's actuator forcerange)
    feedforward: bool
    feedforward_model: str  # "inverse_dynamics" | "quasi_static"
    reference_sampling: str  # "physics_rate": the law a loop at any rate runs
    trigger_window: list[float]  # s after the start the jump was triggered in training (first = the deterministic one)
    base_height: float  # m: trunk origin above the ground in the start posture
    robot_mjcf: str  # the task's asset.file (relative to the repository root, or absolute)
    contact: dict[str, Any] = field(default_factory=dict)  # simulation only: cone, impratio of the task
    # the task's control.landing_reflex ({gain, pitch_weight, lead[, retract, retract_pitch_weight]}); {} (and files
    # written before it): off
    landing_reflex: dict[str, float] = field(default_factory=dict)
    files: dict[str, str] = field(default_factory=dict)  # role -> file name in the same folder
    sha256: dict[str, str] = field(default_factory=dict)  # file name -> digest at export
    format: str = FORMAT

    @property
    def num_obs(self) -> int:
        return sum(t.size for t in self.obs_terms)

    @property
    def num_actions(self) -> int:
        return len(self.joint_names)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["obs_terms"] = [asdict(t) for t in self.obs_terms]
        return d

    def save(self, path: str | Path) -> Path:
        """Strict JSON (no NaN), whole or not at all."""
        path = Path(path)
        lines = [f" {json.dumps(k)}: {json.dumps(v, allow_nan=False)}" for k, v in self.to_dict().items()]
        with atomic_write(path) as f:  # one field a line: short, and a diff of two exports reads field by field
            f.write("{\n" + ",\n".join(lines) + "\n}\n")
        return path

    @classmethod
    def from_dict(cls, data: Any, source: str = DEPLOY_FILE) -> DeployConfig:
        """Build and check a config; every problem names ``source`` and the field."""
        if not isinstance(data, dict):
            raise DeployConfigError(f"{source}: expected a JSON object, got {type(data).__name__}")
        if data.get("format") != FORMAT:
            raise DeployConfigError(f"{source}: format {data.get('format')!r}, this code reads {FORMAT!r}")
        names = {f.name for f in fields(cls)}
        required = {f.name for f in fields(cls) if f.default is MISSING and f.default_factory is MISSING}
        missing = sorted(required - set(data))
        if missing:
            raise DeployConfigError(f"{source}: missing field(s) {', '.join(missing)}")
        unknown = sorted(set(data) - names)
        if unknown:
            raise DeployConfigError(f"{source}: unknown field(s) {', '.join(unknown)}")
        terms = []
        for i, t in enumerate(_as_list(data["obs_terms"], source, "obs_terms")):
            if not isinstance(t, dict) or set(t) - {"name", "size", "scale", "minus_default"} or "name" not in t:
                raise DeployConfigError(f"{source}: obs_terms[{i}] must be {{name, size, scale, minus_default}}")
            if t["name"] not in KNOWN_TERMS:
                raise DeployConfigError(f"{source}: obs_terms[{i}].name {t['name']!r} is not a term this loop "
                                        f"builds ({', '.join(KNOWN_TERMS)})")
            terms.append(ObsTerm(str(t["name"]), _pos_int(t.get("size"), source, f"obs_terms[{i}].size"),
                                 _finite(t.get("scale", 1.0), source, f"obs_terms[{i}].scale"),
                                 bool(t.get("minus_default", False))))
        cfg = cls(**{**data, "obs_terms": terms})
        cfg.check(source)
        return cfg

    def check(self, source: str = DEPLOY_FILE) -> None:
        """Field values a loop relies on: sizes agree, numbers are finite, the law is one this loop runs."""
        n = len(self.joint_names)
        for name in ("default_joint_pos", "kp", "kd", "torque_limit"):
            values = _as_list(getattr(self, name), source, name)
            if len(values) != n:
                raise DeployConfigError(f"{source}: {name} has {len(values)} entries, joint_names {n}")
            for v in values:
                _finite(v, source, name)
        if any(float(k) <= 0 for k in self.kp):
            raise DeployConfigError(f"{source}: kp must be positive on every joint (the feedforward divides by it)")
        for name in ("policy_dt", "train_sim_dt", "action_scale", "action_clip", "base_height"):
            if not _finite(getattr(self, name), source, name) > 0:
                raise DeployConfigError(f"{source}: {name} must be positive, got {getattr(self, name)}")
        if self.action_offset not in ("reference", "default"):
            raise DeployConfigError(f"{source}: action_offset must be 'reference' or 'default', got "
                                    f"{self.action_offset!r}")
        if self.feedforward_model not in ("inverse_dynamics", "quasi_static"):
            raise DeployConfigError(f"{source}: feedforward_model must be 'inverse_dynamics' or 'quasi_static', got "
                                    f"{self.feedforward_model!r}")
        if self.action_offset == "reference" and self.reference_sampling != "physics_rate":
            raise DeployConfigError(
                f"{source}: reference_sampling {self.reference_sampling!r}: this loop runs the plan at its own rate "
                "('physics_rate', the A1 tasks' law, docs/training.md); a policy trained with another sampling is "
                "evaluated in JumpEnv (evaluate.py) instead")
        window = _as_list(self.trigger_window, source, "trigger_window")
        if len(window) != 2 or not 0 <= _finite(window[0], source, "trigger_window") <= _finite(
                window[1], source, "trigger_window"):
            raise DeployConfigError(f"{source}: trigger_window must be [earliest, latest] seconds, got {window}")
        if not isinstance(self.landing_reflex, dict) or set(self.landing_reflex) - {
                "gain", "pitch_weight", "lead", "retract", "retract_pitch_weight"}:
            raise DeployConfigError(f"{source}: landing_reflex must be {{}} or {{gain, pitch_weight, lead[, retract, "
                                    f"retract_pitch_weight]}}, got {self.landing_reflex!r}")
        for key, value in self.landing_reflex.items():
            _finite(value, source, f"landing_reflex.{key}")
        for i, t in enumerate(self.obs_terms):
            if t.name in ("joint_pos", "joint_vel", "actions", "ref_joint_pos") and t.size != n:
                raise DeployConfigError(f"{source}: obs_terms[{i}] ({t.name}) has size {t.size}, the robot {n} joints")
            want = {"ang_vel": 3, "gravity": 3, "trigger": 1}.get(t.name)
            if want is not None and t.size != want:
                raise DeployConfigError(f"{source}: obs_terms[{i}] ({t.name}) has size {t.size}, expected {want}")

    def decimation(self, dt: float) -> int:
        """Control ticks per policy step at the loop's ``dt``; refuses a ``dt`` that does not divide the period."""
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"loop dt must be a positive number of seconds, got {dt}")
        dec = int(round(self.policy_dt / dt))
        if dec < 1 or abs(dec * dt - self.policy_dt) > 1e-9:
            raise ValueError(f"loop dt {dt} s does not divide the policy period {self.policy_dt} s")
        return dec


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def load_deploy_config(folder_or_file: str | Path, verify: bool = True) -> tuple[DeployConfig, Path]:
    """Read ``deploy.json`` (a folder holding it, or the file itself); returns (config, its folder).

    ``verify``: every file it lists must be there with the digest it had at export.
    """
    path = Path(folder_or_file)
    if path.is_dir():
        path = path / DEPLOY_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no deployment config (play.py writes it next to exported/policy.pt)")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DeployConfigError(f"{path}: not valid JSON ({exc})") from None
    cfg = DeployConfig.from_dict(data, str(path))
    folder = path.parent
    if verify:
        for name, digest in cfg.sha256.items():
            f = folder / name
            if not f.is_file():
                raise FileNotFoundError(f"{f}: listed in {path} but missing")
            if file_sha256(f) != digest:
                raise DeployConfigError(f"{f} is not the file {path} was written with (its SHA-256 differs): "
                                        "export again (play.py) so that policy, plan and config belong together")
    return cfg, folder


def _as_list(value: Any, source: str, name: str) -> list:
    if not isinstance(value, (list, tuple)):
        raise DeployConfigError(f"{source}: {name} must be a list, got {type(value).__name__}")
    return list(value)


def _finite(value: Any, source: str, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise DeployConfigError(f"{source}: {name} must be a finite number, got {value!r}")
    return float(value)


def _pos_int(value: Any, source: str, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise DeployConfigError(f"{source}: {name} must be a positive integer, got {value!r}")
    return value
