"""The policies an evaluation runs: a run's checkpoint, an exported TorchScript / ONNX file, or a built-in one
(``zero``, ``init``, ``reference``), each checked against the task before any rollout.

Apart from the rollout (:mod:`legged_jump.eval.runner`): the rollout only calls a policy (observation TensorDict ->
actions) and binds it to each batch's env when it has ``bind``; where the policy comes from is decided here.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch

from legged_jump.rl.actor import plain_actor_from_checkpoint
from legged_jump.rl.playback import policy_from_checkpoint
from legged_jump.task import JumpTask

__all__ = [
    "ExportedPolicy",
    "Policy",
    "PolicyFileError",
    "PolicyMismatchError",
    "ReferenceReplay",
    "ZeroActions",
    "check_policy",
    "load_policy",
    "open_exported_policy",
    "zero_policy",
]

Policy = Callable[[Any], torch.Tensor]
#: An exported file loaded (:func:`open_exported_policy`): observation vectors (N, D) -> actions, ``obs_dim`` set.
ExportedPolicy = Callable[[torch.Tensor], torch.Tensor]


class PolicyMismatchError(ValueError):
    """The policy does not fit the task (observation or action size)."""


class PolicyFileError(ValueError):
    """An exported policy file that does not load (not TorchScript / ONNX, truncated, or a training checkpoint)."""


class ZeroActions:
    """Zero actions: the PD target is the env's action offset. With actions around the homing posture the robot
    stands and never jumps (a pipeline check); with residual actions (the A1 tasks) it replays the plan with its
    feedforward. The action count comes from the env it is bound to (``rollout_batch`` binds it), not the A1's 12."""

    def __init__(self) -> None:
        self.num_actions: int | None = None

    def bind(self, env: JumpTask) -> None:
        self.num_actions = int(env.num_actions)

    def __call__(self, obs: Any) -> torch.Tensor:
        if self.num_actions is None:
            raise RuntimeError("ZeroActions is not bound to an env")
        return torch.zeros(obs["policy"].shape[0], self.num_actions, device=obs["policy"].device)


zero_policy = ZeroActions()


class ReferenceReplay:
    """Open-loop replay of the plan: PD targets = the reference joint angles at the robot's reference clock.

    Not a learned policy: it shows what the TO's joint trajectory does on the simulated robot without RL (the
    kind of baseline that motivates the paper), and gives the pipeline a policy that actually leaves the ground.
    It reads the reference from the env it is bound to (``rollout_batch`` binds it to every batch's env).
    """

    def __init__(self) -> None:
        self.env: JumpTask | None = None

    def bind(self, env: JumpTask) -> None:
        self.env = env

    def __call__(self, obs: Any) -> torch.Tensor:
        env = self.env
        if env is None:
            raise RuntimeError("ReferenceReplay is not bound to an env")
        return (env.ref_joint_pos[env.ref_step] - env.action_offset()) / float(env.cfg.control.action_scale)


def load_policy(spec: str, env: JumpTask, train_cfg: Any, checkpoint: Path | None = None,
                exported: ExportedPolicy | None = None) -> tuple[Policy, dict]:
    """Resolve a policy for ``env``: ``zero``, ``init`` (a freshly initialised rsl-rl actor), ``reference``
    (open-loop replay of the plan's joint angles), an exported ``.onnx`` / ``.pt`` file (``exported``: the file
    ``spec`` names, already loaded by :func:`open_exported_policy`; None: loaded here), or ``checkpoint`` (a run's
    ``model_<it>.pt``, when ``spec`` is ``checkpoint``).

    Returns the policy (observation TensorDict -> actions) and a description for the results' metadata.

    Raises:
        PolicyMismatchError: the policy's observation or action size does not fit the task.
        FileNotFoundError / ValueError: from the loaders, with the path.
    """
    if spec == "zero":
        # a fresh one, bound here: check_policy runs it before any batch binds it (the module-level instance is
        # bound only once a batch ran, which made the check depend on what ran before in the process)
        policy, info = ZeroActions(), {"kind": "zero"}
        policy.bind(env)
    elif spec == "reference":
        policy, info = ReferenceReplay(), {"kind": "reference_replay"}
        policy.bind(env)
    elif spec == "init":
        from legged_jump.rl.runner import make_runner, train_cfg_to_dict

        runner = make_runner(env, train_cfg_to_dict(train_cfg), log_dir=None, device=str(env.device))
        actor = runner.get_inference_policy(device=str(env.device))
        policy, info = actor, {"kind": "init", "seed": int(train_cfg.seed)}
    elif spec == "checkpoint":
        policy, info = _checkpoint_policy(env, train_cfg, checkpoint), {"kind": "checkpoint", "path": str(checkpoint)}
    else:
        policy, info = _exported_policy(spec, env.num_obs, exported), {"kind": "exported", "path": str(spec)}
    check_policy(policy, env)
    return policy, info


def _checkpoint_policy(env: JumpTask, train_cfg: Any, checkpoint: Path | None) -> Policy:
    if checkpoint is None:
        raise ValueError("no checkpoint given")
    try:
        # the actor as plain torch layers where the config allows (every task here): rsl-rl's runner would import
        # tensordict and torch._dynamo (1-2 s) to compute the same actions
        actor = plain_actor_from_checkpoint(checkpoint, train_cfg, env.get_observations(), env.num_actions,
                                            device=env.device)
        if actor is None:
            policy, _ = policy_from_checkpoint(env, train_cfg, checkpoint)
        else:
            def policy(obs: Any) -> torch.Tensor:
                with torch.inference_mode():
                    return actor(obs)
    except RuntimeError as exc:  # torch's load_state_dict size mismatch
        if "size mismatch" in str(exc) or "Missing key" in str(exc) or "Unexpected key" in str(exc):
            raise PolicyMismatchError(
                f"checkpoint {checkpoint} does not fit task observations of size {env.num_obs} "
                f"(or the configured network): {str(exc).splitlines()[0]}") from None
        raise
    return policy


def open_exported_policy(path: str | Path) -> ExportedPolicy:
    """:func:`legged_jump.rl.export.load_exported_policy`, with a file that does not load refused by name.

    The loaders fail in their own words (TorchScript: "PytorchStreamReader failed reading zip archive",
    onnxruntime: "INVALID_PROTOBUF"), with tracebacks from C++; this says which file and what it should be.

    Raises:
        FileNotFoundError: no such file. ValueError: an unknown suffix. PolicyFileError: the file does not load.
    """
    from legged_jump.rl.export import load_exported_policy

    path = Path(path)
    if path.is_file() and path.suffix in (".pt", ".onnx"):
        try:
            return load_exported_policy(path)
        except Exception as exc:  # noqa: BLE001  (torch.jit / onnxruntime raise RuntimeError or their own types)
            kind = "TorchScript (.pt from play.py's exported/)" if path.suffix == ".pt" else "ONNX"
            hint = (" A training checkpoint (model_<it>.pt) is evaluated with --load_run RUN --checkpoint IT, not "
                    "--policy." if path.suffix == ".pt" else "")
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0].split(". ")[0][:160]
            raise PolicyFileError(f"--policy {path}: not a loadable {kind} policy ({first}).{hint}") from None
    return load_exported_policy(path)


def _exported_policy(path: str, num_obs: int, fn: ExportedPolicy | None = None) -> Policy:
    if fn is None:
        fn = open_exported_policy(path)
    want = getattr(fn, "obs_dim", None)
    if isinstance(want, int) and want != num_obs:
        raise PolicyMismatchError(f"policy {path} takes observations of size {want}, but the task gives {num_obs}")

    def policy(obs: Any) -> torch.Tensor:
        # the exported file runs on the CPU (TorchScript / onnxruntime, as a robot runs it); its actions go back to
        # the env's device (a host round trip per step only for an exported policy on a GPU evaluation)
        return fn(obs["policy"]).to(obs["policy"].device)

    policy.source = path  # type: ignore[attr-defined]
    return policy


def check_policy(policy: Policy, env: JumpTask) -> None:
    """Run the policy once on the env's observations; refuse it clearly if sizes do not fit."""
    obs = env.get_observations()
    try:
        with torch.inference_mode():
            out = policy(obs)
    except (RuntimeError, ValueError) as exc:  # matmul shape errors (torch, TorchScript, onnxruntime)
        if isinstance(exc, PolicyMismatchError):
            raise
        raise PolicyMismatchError(
            f"the policy failed on the task's observations of size {env.num_obs}: {str(exc).splitlines()[0]}"
        ) from None
    shape = tuple(torch.as_tensor(out).shape)
    if shape != (env.num_envs, env.num_actions):
        raise PolicyMismatchError(f"the policy returned actions of shape {shape}, the task needs "
                                  f"{(env.num_envs, env.num_actions)}")
