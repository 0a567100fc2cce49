"""JumpReference: a planned jump as a time-indexed record the RL task tracks.

The record spans the whole motion: stance (the TO's knots), flight (the ballistic CoM with a smooth joint path to the
landing posture) and a hold of the landing posture after touch-down. The TO's own arrays are kept in ``knots`` so that
the plan can be checked against physics without the planner. Files are ``.npz`` (no pickles) with the metadata as
readable JSON strings.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from .config import ReferenceFileError

FORMAT_VERSION = 1

#: Per-sample arrays and their trailing shapes (the leading dimension is the number of samples T).
SAMPLE_FIELDS: dict[str, tuple[int, ...]] = {
    "com_pos": (3,),
    "com_vel": (3,),
    "base_pos": (3,),
    "base_quat": (4,),
    "joint_pos": (12,),
    "foot_pos": (4, 3),
    "grf": (4, 3),
    "contact": (4,),
}
#: Per-sample arrays a file may lack (older files): ``joint_tau`` is the inverse-dynamics feedforward [N m], the
#: joint torques the compiled MJCF needs to follow the plan under its ground forces (``RobotModel.inverse_dynamics``).
OPTIONAL_SAMPLE_FIELDS: dict[str, tuple[int, ...]] = {"joint_tau": (12,)}
_KNOT_PREFIX = "knots__"


def _nlerp(q0: np.ndarray, q1: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Normalised linear interpolation of wxyz quaternions (sign-aligned); exact for the planner's constant pose."""
    q1 = np.where((np.sum(q0 * q1, axis=-1) < 0.0)[..., None], -q1, q1)
    q = (1.0 - s)[..., None] * q0 + s[..., None] * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


@dataclass(frozen=True)
class JumpReference:
    """A planned jump. Times are seconds from the jump trigger (``t[0] = 0``); positions are in the world frame with
    the start trunk origin at x = y = 0 above flat ground z = 0; quaternions are wxyz; joints in MJCF order."""

    t: np.ndarray  # (T,)
    com_pos: np.ndarray  # (T,3)
    com_vel: np.ndarray  # (T,3)
    base_pos: np.ndarray  # (T,3) trunk origin
    base_quat: np.ndarray  # (T,4) wxyz
    joint_pos: np.ndarray  # (T,12)
    foot_pos: np.ndarray  # (T,4,3) foot-sphere centres
    grf: np.ndarray  # (T,4,3) ground reaction forces [N]
    contact: np.ndarray  # (T,4) bool
    t_takeoff: float
    t_touchdown: float
    target: dict = field(default_factory=dict)
    meta: dict = field(default_factory=dict)
    knots: dict = field(default_factory=dict)
    joint_tau: np.ndarray | None = None  # (T,12) inverse-dynamics feedforward, None in files written before it

    # ------------------------------------------------------------------ queries
    @property
    def duration(self) -> float:
        """Length of the record (touch-down plus the hold time)."""
        return float(self.t[-1])

    @property
    def num_samples(self) -> int:
        return int(self.t.shape[0])

    def contact_at(self, t: np.ndarray) -> np.ndarray:
        """Contact flags (len(t),4): all feet on the ground up to take-off and from touch-down on."""
        t = np.asarray(t, dtype=float)
        on = (t <= self.t_takeoff + 1e-9) | (t >= self.t_touchdown - 1e-9)
        return np.repeat(on[..., None], 4, axis=-1)

    def _interp(self, t: np.ndarray) -> dict[str, np.ndarray]:
        t = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), self.t[0], self.t[-1])
        idx = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.num_samples - 2)
        s = (t - self.t[idx]) / (self.t[idx + 1] - self.t[idx])
        s = np.clip(s, 0.0, 1.0)
        out: dict[str, np.ndarray] = {"t": t}
        for name in SAMPLE_FIELDS:
            if name in ("base_quat", "contact"):
                continue
            arr = getattr(self, name)
            sb = s.reshape((-1,) + (1,) * (arr.ndim - 1))
            out[name] = (1.0 - sb) * arr[idx] + sb * arr[idx + 1]
        if self.joint_tau is not None:
            out["joint_tau"] = (1.0 - s[:, None]) * self.joint_tau[idx] + s[:, None] * self.joint_tau[idx + 1]
        out["base_quat"] = _nlerp(self.base_quat[idx], self.base_quat[idx + 1], s)
        out["contact"] = self.contact_at(t)
        return out

    def at(self, t: float | np.ndarray) -> dict[str, np.ndarray]:
        """Interpolated sample(s) at time ``t`` (scalar -> arrays without the leading axis); clamped to the record."""
        out = self._interp(t)
        if np.ndim(t) == 0:
            out = {k: v[0] for k, v in out.items()}
        return out

    def resample(self, dt: float = 0.02) -> JumpReference:
        """The record on a uniform grid ``t_i = i dt`` (e.g. the 50 Hz policy step); knots and metadata are kept."""
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0, got {dt}")
        n = int(np.floor(self.duration / dt + 1e-9)) + 1
        t = np.arange(n) * dt
        samples = self._interp(t)
        meta = dict(self.meta)
        meta["resampled_dt"] = dt
        extra = {"joint_tau": samples["joint_tau"]} if self.joint_tau is not None else {}
        return replace(self, **{k: samples[k] for k in SAMPLE_FIELDS}, **extra, t=samples["t"], meta=meta)

    def interval_mean(self, name: str, t0: np.ndarray, dt: float) -> np.ndarray:
        """Exact mean of the piecewise-linear field ``name`` over ``[t0, t0 + dt]`` (arrays (len(t0), ...)).

        This is the impulse-preserving sample of a force: a torque held for ``dt`` from ``t0`` delivers the same
        impulse as the record over that interval (sampling the record at a point does not: at 50 Hz the last
        interval before take-off fed 57 N of a 239 N mean). Outside the record the field is clamped like ``at``.
        """
        arr = getattr(self, name)
        if arr is None:
            raise ValueError(f"this reference has no {name!r} samples")
        arr = np.asarray(arr, dtype=float)
        if not dt > 0.0:
            raise ValueError(f"dt must be > 0, got {dt}")
        t = self.t
        flat = arr.reshape(t.size, -1)
        cum = np.concatenate([np.zeros((1, flat.shape[1])), np.cumsum(0.5 * np.diff(t)[:, None] * (flat[1:] + flat[:-1]), axis=0)])

        def integral(x: np.ndarray) -> np.ndarray:  # int_{t[0]}^{x} with constant extension outside the record
            xc = np.clip(x, t[0], t[-1])
            idx = np.clip(np.searchsorted(t, xc, side="right") - 1, 0, t.size - 2)
            h = (xc - t[idx])[:, None]
            slope = (flat[idx + 1] - flat[idx]) / (t[idx + 1] - t[idx])[:, None]
            inside = cum[idx] + h * flat[idx] + 0.5 * h * h * slope
            before = np.minimum(x - t[0], 0.0)[:, None] * flat[0]
            after = np.maximum(x - t[-1], 0.0)[:, None] * flat[-1]
            return inside + before + after

        t0 = np.atleast_1d(np.asarray(t0, dtype=float))
        mean = (integral(t0 + dt) - integral(t0)) / dt
        return mean.reshape((t0.size,) + arr.shape[1:])

    # ------------------------------------------------------------------ validation and files
    def validate(self) -> None:
        """Raise ReferenceFileError if the record is inconsistent (shapes, times, finiteness, unit quaternions)."""
        optional = {k: getattr(self, k) for k in OPTIONAL_SAMPLE_FIELDS if getattr(self, k) is not None}
        _validate_arrays(
            {"t": self.t, **{k: getattr(self, k) for k in SAMPLE_FIELDS}, **optional}, self.t_takeoff, self.t_touchdown
        )

    def save(self, path: str | Path) -> Path:
        """Write the record atomically (temporary file in the same folder, then ``os.replace``)."""
        self.validate()
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays: dict[str, np.ndarray] = {"t": self.t, **{k: getattr(self, k) for k in SAMPLE_FIELDS}}
        if self.joint_tau is not None:
            arrays["joint_tau"] = self.joint_tau
        arrays["t_takeoff"] = np.array(self.t_takeoff)
        arrays["t_touchdown"] = np.array(self.t_touchdown)
        arrays["format_version"] = np.array(FORMAT_VERSION)
        arrays["target_json"] = np.array(json.dumps(self.target, sort_keys=True))
        arrays["meta_json"] = np.array(json.dumps(self.meta, sort_keys=True, indent=1, default=_json_default))
        for k, v in self.knots.items():
            arrays[_KNOT_PREFIX + k] = np.asarray(v)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                np.savez_compressed(fh, **arrays)
            os.chmod(tmp, 0o666 & ~_umask())  # mkstemp creates 0600; give the file the usual permissions
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path

    @classmethod
    def load(cls, path: str | Path, expect_hash: str | None = None) -> JumpReference:
        """Read and validate a reference file; ``expect_hash`` also requires a matching plan hash (cache hits)."""
        path = Path(path)
        if not path.is_file():
            raise ReferenceFileError(f"{path}: no such reference file")
        try:
            with np.load(path, allow_pickle=False) as npz:
                data = {k: npz[k] for k in npz.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
            raise ReferenceFileError(f"{path}: not a readable .npz reference ({type(exc).__name__}: {exc})") from exc
        required = ["t", *SAMPLE_FIELDS, "t_takeoff", "t_touchdown", "format_version", "target_json", "meta_json"]
        missing = [k for k in required if k not in data]
        if missing:
            raise ReferenceFileError(f"{path}: missing fields {missing}")
        version = int(data["format_version"])
        if version != FORMAT_VERSION:
            raise ReferenceFileError(f"{path}: format version {version}, this code reads {FORMAT_VERSION}")
        try:
            target = json.loads(str(data["target_json"]))
            meta = json.loads(str(data["meta_json"]))
        except json.JSONDecodeError as exc:
            raise ReferenceFileError(f"{path}: metadata is not valid JSON ({exc})") from exc
        if expect_hash is not None and meta.get("cfg_hash") != expect_hash:
            raise ReferenceFileError(f"{path}: plan hash {meta.get('cfg_hash')!r} does not match {expect_hash!r}")
        t_to, t_td = float(data["t_takeoff"]), float(data["t_touchdown"])
        arrays = {"t": data["t"], **{k: data[k] for k in SAMPLE_FIELDS}}
        arrays.update({k: data[k] for k in OPTIONAL_SAMPLE_FIELDS if k in data})
        try:
            _validate_arrays(arrays, t_to, t_td)
        except ReferenceFileError as exc:
            raise ReferenceFileError(f"{path}: {exc}") from None
        knots = {k[len(_KNOT_PREFIX) :]: v for k, v in data.items() if k.startswith(_KNOT_PREFIX)}
        return cls(
            **{k: np.asarray(v, dtype=bool if k == "contact" else float) for k, v in arrays.items()},
            t_takeoff=t_to,
            t_touchdown=t_td,
            target=target,
            meta=meta,
            knots=knots,
        )


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _json_default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _validate_arrays(arrays: dict[str, np.ndarray], t_takeoff: float, t_touchdown: float) -> None:
    t = np.asarray(arrays["t"])
    if t.ndim != 1 or t.shape[0] < 2:
        raise ReferenceFileError(f"t must be 1-D with >= 2 samples, got shape {t.shape}")
    if not np.all(np.isfinite(t)) or abs(t[0]) > 1e-12 or np.any(np.diff(t) <= 0.0):
        raise ReferenceFileError("t must start at 0 and increase strictly")
    n = t.shape[0]
    for name, tail in SAMPLE_FIELDS.items():
        arr = np.asarray(arrays[name])
        if arr.shape != (n, *tail):
            raise ReferenceFileError(f"{name} has shape {arr.shape}, expected {(n, *tail)}")
        if name == "contact":
            if arr.dtype != bool:
                raise ReferenceFileError(f"contact must be bool, got {arr.dtype}")
        elif not np.all(np.isfinite(arr)):
            raise ReferenceFileError(f"{name} has non-finite values")
    for name, tail in OPTIONAL_SAMPLE_FIELDS.items():
        if name not in arrays:
            continue
        arr = np.asarray(arrays[name])
        if arr.shape != (n, *tail):
            raise ReferenceFileError(f"{name} has shape {arr.shape}, expected {(n, *tail)}")
        if not np.all(np.isfinite(arr)):
            raise ReferenceFileError(f"{name} has non-finite values")
    norms = np.linalg.norm(arrays["base_quat"], axis=-1)
    if np.max(np.abs(norms - 1.0)) > 1e-6:
        raise ReferenceFileError("base_quat rows are not unit quaternions")
    if not (0.0 <= t_takeoff < t_touchdown <= t[-1]):
        raise ReferenceFileError(f"need 0 <= t_takeoff ({t_takeoff}) < t_touchdown ({t_touchdown}) <= t[-1] ({t[-1]})")
