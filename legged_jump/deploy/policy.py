"""The exported policy as a plain ``numpy (N, obs) float32 -> numpy (N, 12)`` function: TorchScript or ONNX Runtime.

Either file is enough; neither needs rsl-rl or the task code. ONNX Runtime is the lighter runtime on a robot's
computer (no torch install); TorchScript needs torch only.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

__all__ = ["load_policy"]


def load_policy(path: str | Path, num_obs: int | None = None) -> Callable[[np.ndarray], np.ndarray]:
    """Load ``policy.pt`` (TorchScript) or ``policy.onnx``; ``num_obs`` is checked against the file where it says.

    Raises FileNotFoundError / ValueError naming the file (a file that does not load, a wrong observation size).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such policy file")
    if path.suffix == ".onnx":
        try:
            import onnxruntime as ort
        except ImportError:
            raise ValueError(f"{path}: ONNX Runtime is not installed (pip install onnxruntime), or use policy.pt"
                             ) from None
        try:
            sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        except Exception as exc:  # noqa: BLE001  (onnxruntime raises its own exception types)
            raise ValueError(f"{path}: not a loadable ONNX policy ({str(exc).splitlines()[0][:160]})") from None
        inp = sess.get_inputs()[0]
        width = inp.shape[1] if len(inp.shape) == 2 else None
        if num_obs is not None and isinstance(width, int) and width != num_obs:
            raise ValueError(f"{path} takes observations of size {width}, the deployment config gives {num_obs}")

        def run_onnx(obs: np.ndarray) -> np.ndarray:
            return sess.run(None, {inp.name: np.asarray(obs, dtype=np.float32)})[0]

        return run_onnx
    if path.suffix == ".pt":
        import torch

        try:
            module = torch.jit.load(str(path), map_location="cpu").eval()
        except Exception as exc:  # noqa: BLE001  (torch.jit raises RuntimeError from C++)
            raise ValueError(f"{path}: not a loadable TorchScript policy ({str(exc).splitlines()[0][:160]}); a "
                             "training checkpoint (model_<it>.pt) is exported with play.py first") from None

        def run_jit(obs: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                return module(torch.from_numpy(np.asarray(obs, dtype=np.float32))).numpy()

        return run_jit
    raise ValueError(f"{path}: unknown policy file type {path.suffix!r} (policy.pt or policy.onnx)")
