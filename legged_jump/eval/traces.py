"""Recorded trial traces on disk: ``traces.npz`` (plain arrays and a JSON index, no pickles).

The suite keeps a few full traces per cell (:attr:`~legged_jump.eval.suite.EvalCfg.keep_traces`) so that the figures
can be drawn again, and compared across policies, without simulating.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from legged_jump.eval.scoring import TrialTrace
from legged_jump.utils.io import atomic_write, jsonable

__all__ = ["compact_trace", "load_traces", "save_traces"]


def compact_trace(tr: TrialTrace) -> TrialTrace:
    """A copy of a trace safe to keep after its batch is gone (slices of the batch arrays would pin them)."""
    kw = {k: (np.array(v) if isinstance(v, np.ndarray) else v) for k, v in tr.__dict__.items()}
    return TrialTrace(**kw)


def save_traces(traces: dict[str, tuple[TrialTrace, dict]], path: Path) -> None:
    """Kept traces as one .npz (no pickles): arrays under ``<n>__<field>`` plus a JSON index."""
    arrays: dict[str, np.ndarray] = {}
    index = []
    for n, (key, (tr, ph)) in enumerate(traces.items()):
        scalars = {"dt": tr.dt, "physics_dt": tr.physics_dt, "trigger_time": tr.trigger_time}
        index.append({"key": key, "n": n, "phases": ph, **scalars})
        for name, value in tr.__dict__.items():
            if isinstance(value, np.ndarray):
                arrays[f"{n}__{name}"] = value
    arrays["index_json"] = np.array(json.dumps(jsonable(index)))
    with atomic_write(path, "wb") as f:  # a file object: numpy adds no ".npz" to the temporary name
        np.savez_compressed(f, **arrays)


def load_traces(path: str | Path) -> dict[str, tuple[TrialTrace, dict]]:
    """Read :func:`save_traces` output back."""
    with np.load(path, allow_pickle=False) as z:
        index = json.loads(str(z["index_json"]))
        out = {}
        for item in index:
            n = item["n"]
            fields = {k.split("__", 1)[1]: z[k] for k in z.files if k.startswith(f"{n}__")}
            out[item["key"]] = (TrialTrace(dt=item["dt"], physics_dt=item["physics_dt"],
                                           trigger_time=item["trigger_time"], **fields), item["phases"])
    return out

