"""Export a trained actor as TorchScript and as a dynamic-batch, single-file ONNX model.

rsl-rl's own ONNX export has a fixed batch of 1 and may write a side ``.data`` file; evaluation runs
hundreds of robots at once, so here the batch axis is dynamic and the weights live inside the file.
Both files are written to a temporary name first and moved into place, so a failed export leaves nothing.
Given the env the policy ran in, the export also writes what a control loop needs besides the policy: the plan
(``reference.npz``) and the deployment config (``deploy.json``: observation layout and scales, action scale and
offset, PD gains, feedforward law, trigger), last, so that a folder with ``deploy.json`` is a whole deployment
(:mod:`legged_jump.deploy`, docs/deploy.md).
"""

from __future__ import annotations

import inspect
import os
from pathlib import Path

import torch

from legged_jump.task import JumpTask
from legged_jump.utils.io import WriteError, atomic_target


def _onnx_module(actor: torch.nn.Module) -> torch.nn.Module:
    """The actor's ONNX-ready copy. rsl-rl-lib 5.5.0/5.5.1 take a required ``verbose`` flag, 5.5.2 takes none,
    so pass it only where the installed version declares it."""
    if "verbose" in inspect.signature(actor.as_onnx).parameters:
        return actor.as_onnx(verbose=False)
    return actor.as_onnx()


def export_policy(actor: torch.nn.Module, obs_dim: int, out_dir: str | Path, env: JumpTask | None = None,
                  task: str | None = None) -> dict[str, Path]:
    """Write ``policy.pt`` (TorchScript) and ``policy.onnx`` for rsl-rl's ``MLPModel`` actor, and with ``env`` the
    deployment (``reference.npz``, ``deploy.json``).

    Args:
        actor: the rsl-rl MLPModel (``runner.alg.get_policy()``); exported deterministically (the mean action).
        obs_dim: size of the actor observation vector.
        out_dir: the run's ``exported/`` folder.
        env: the ``JumpEnv`` the policy runs in (its observation layout, PD, plan); None: the policy files only.
        task: the task's name, recorded in ``deploy.json``.
    """
    out_dir = Path(out_dir)
    if env is not None:  # a run the deploy loop cannot reproduce is refused before anything is written
        from legged_jump.deploy.export import deploy_config_from_env

        deploy_config_from_env(env, task or "").check()
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "deploy.json").unlink(missing_ok=True)  # the old config would vouch for files being replaced
    jit_module = actor.as_jit().to("cpu").eval()
    onnx_module = _onnx_module(actor).to("cpu").eval()

    jit_path = out_dir / "policy.pt"
    scripted = torch.jit.script(jit_module)
    tmp = atomic_target(jit_path)
    try:
        scripted.save(str(tmp))  # a full disk: RuntimeError "PytorchStreamWriter failed writing file"
        os.replace(tmp, jit_path)
    except (OSError, RuntimeError) as exc:
        raise WriteError(jit_path, str(exc).strip().splitlines()[0][:200] if str(exc).strip() else type(exc).__name__
                         ) from exc
    finally:
        tmp.unlink(missing_ok=True)

    onnx_path = out_dir / "policy.onnx"
    tmp = atomic_target(onnx_path)
    dummy = torch.zeros(2, obs_dim)
    try:
        torch.onnx.export(
            onnx_module, (dummy,), str(tmp), input_names=["obs"], output_names=["actions"],
            dynamic_axes={"obs": {0: "batch"}, "actions": {0: "batch"}}, opset_version=18, dynamo=False,
        )
        os.replace(tmp, onnx_path)
    finally:
        if tmp.exists():
            tmp.unlink()
    paths = {"torchscript": jit_path, "onnx": onnx_path}
    if env is not None:
        from legged_jump.deploy.export import write_deployment

        paths["deploy"] = write_deployment(out_dir, env, task or "", paths)
        paths["reference"] = out_dir / "reference.npz"
    return paths


def load_exported_policy(path: str | Path):
    """Load an exported policy as a callable ``obs (N, D) float32 -> actions (N, 12)`` on torch tensors."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"exported policy {path} does not exist (run play.py to export one)")
    if path.suffix == ".pt":
        module = torch.jit.load(str(path), map_location="cpu")
        module.eval()

        def run_jit(obs: torch.Tensor) -> torch.Tensor:
            with torch.no_grad():
                return module(obs.float().cpu())

        run_jit.obs_dim = None  # type: ignore[attr-defined]
        return run_jit
    if path.suffix == ".onnx":
        import onnxruntime as ort

        sess = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
        obs_dim = sess.get_inputs()[0].shape[1]

        def run_onnx(obs: torch.Tensor) -> torch.Tensor:
            out = sess.run(None, {"obs": obs.detach().float().cpu().numpy()})[0]
            return torch.from_numpy(out)

        run_onnx.obs_dim = obs_dim  # type: ignore[attr-defined]
        return run_onnx
    raise ValueError(f"unknown policy file type '{path.suffix}': expected .pt (TorchScript) or .onnx")
