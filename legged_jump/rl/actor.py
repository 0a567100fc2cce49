"""A trained actor as a plain torch module, read from a run's checkpoint without rsl-rl.

Why: rsl-rl's runner, algorithms and models all import tensordict, and tensordict imports ``torch._dynamo``: 1-2 s
of a one-trial evaluation's start-up, for a network that is a few ``Linear`` layers. The evaluation needs the actor's
deterministic output only, so where the train config asks for rsl-rl's plain ``MLPModel`` (an optional empirical
observation normaliser, an MLP, a Gaussian or no output distribution: what every task here trains) the same layers
are built here from torch modules, with the same parameter names, and the checkpoint's ``actor_state_dict`` is loaded
into them strictly. The forward pass is rsl-rl's, operation by operation (concatenate the actor's observation
groups, normalise, the MLP, the distribution's mean = the MLP output), so the actions are bit-identical
(tests/test_eval.py compares them with rsl-rl's actor). Any other actor config (another model class, a recurrent or
CNN model, another distribution) returns None and the caller builds rsl-rl's runner as before.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import torch
from torch import nn

from legged_jump.utils.config import class_to_dict

__all__ = ["PlainActor", "plain_actor_from_checkpoint"]

#: rsl-rl's activation names (``rsl_rl.utils.resolve_nn_activation``) -> the torch module it uses.
_ACTIVATIONS: dict[str, type[nn.Module]] = {
    "elu": nn.ELU, "selu": nn.SELU, "relu": nn.ReLU, "crelu": nn.CELU, "lrelu": nn.LeakyReLU, "tanh": nn.Tanh,
    "sigmoid": nn.Sigmoid, "softplus": nn.Softplus, "gelu": nn.GELU, "swish": nn.SiLU, "mish": nn.Mish,
    "identity": nn.Identity,
}
#: The output distributions whose deterministic output is the MLP output itself (rsl-rl's mean action).
_MEAN_IS_OUTPUT = ("GaussianDistribution",)
#: The actor config keys this module knows; any other key means a model it does not rebuild.
_KNOWN_KEYS = {"class_name", "hidden_dims", "activation", "obs_normalization", "distribution_cfg"}


class _EmpiricalNormalizer(nn.Module):
    """The inference half of rsl-rl's ``EmpiricalNormalization``: the same buffers (so the checkpoint loads) and
    the same expression, ``(x - mean) / (std + eps)``, with its default eps."""

    def __init__(self, dim: int, eps: float = 1e-2) -> None:
        super().__init__()
        self.eps = eps
        self.register_buffer("_mean", torch.zeros(dim).unsqueeze(0))
        self.register_buffer("_var", torch.ones(dim).unsqueeze(0))
        self.register_buffer("_std", torch.ones(dim).unsqueeze(0))
        self.register_buffer("count", torch.tensor(0, dtype=torch.long))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self._mean) / (self._std + self.eps)


class PlainActor(nn.Module):
    """rsl-rl's ``MLPModel`` actor at inference: observation groups -> normaliser -> MLP -> mean action."""

    def __init__(self, obs_groups: Sequence[str], obs_dim: int, num_actions: int, hidden_dims: Sequence[int],
                 activation: str = "elu", obs_normalization: bool = False) -> None:
        super().__init__()
        self.obs_groups = list(obs_groups)
        self.obs_normalizer: nn.Module = _EmpiricalNormalizer(obs_dim) if obs_normalization else nn.Identity()
        act = _ACTIVATIONS[activation.lower()]()
        dims = [obs_dim if d == -1 else int(d) for d in hidden_dims]  # rsl-rl: -1 = the input size
        layers: list[nn.Module] = []
        for i, d in enumerate(dims):
            layers += [nn.Linear(obs_dim if i == 0 else dims[i - 1], d), act]
        layers.append(nn.Linear(dims[-1], num_actions))
        self.mlp = nn.Sequential(*layers)  # parameter names mlp.<i>.weight / .bias, as rsl-rl's MLP

    def forward(self, obs: Mapping[str, torch.Tensor]) -> torch.Tensor:
        latent = torch.cat([obs[group] for group in self.obs_groups], dim=-1)
        return self.mlp(self.obs_normalizer(latent))


def plain_actor_from_checkpoint(checkpoint: str | Path, train_cfg: Any, obs: Mapping[str, torch.Tensor],
                                num_actions: int, device: str | torch.device = "cpu") -> PlainActor | None:
    """The actor of ``checkpoint`` as a :class:`PlainActor` in eval mode on ``device``, or None where the train
    config names an actor it does not rebuild.

    ``train_cfg``: the task's train config (its ``actor`` section and ``runner.obs_groups["actor"]``, the two that
    :func:`legged_jump.rl.runner.train_cfg_to_dict` hands rsl-rl for the actor; read here directly, because that
    module imports rsl-rl). ``obs`` (the env's observations) gives each actor group's size, as rsl-rl sizes the
    model from them.

    Raises:
        RuntimeError: torch's ``load_state_dict`` error ("size mismatch", "Missing key(s)", "Unexpected key(s)")
            when the checkpoint's actor does not fit the task or the config, as rsl-rl's load raises it.
    """
    cfg = class_to_dict(train_cfg)
    actor_cfg = dict(cfg.get("actor") or {})
    groups = ((cfg.get("runner") or {}).get("obs_groups") or {}).get("actor")
    dist = actor_cfg.get("distribution_cfg")
    if (actor_cfg.get("class_name") != "MLPModel" or set(actor_cfg) - _KNOWN_KEYS or not groups
            or any(g not in obs or obs[g].dim() != 2 for g in groups)
            or str(actor_cfg.get("activation", "elu")).lower() not in _ACTIVATIONS
            or not actor_cfg.get("hidden_dims")
            or (dist is not None and dist.get("class_name") not in _MEAN_IS_OUTPUT)):
        return None
    obs_dim = sum(int(obs[g].shape[-1]) for g in groups)
    actor = PlainActor(groups, obs_dim, int(num_actions), actor_cfg["hidden_dims"],
                       str(actor_cfg.get("activation", "elu")), bool(actor_cfg.get("obs_normalization", False)))
    state = torch.load(str(checkpoint), weights_only=False, map_location=str(device))["actor_state_dict"]
    if dist is not None:  # the distribution's parameters (the exploration std) do not enter the mean action
        state = {k: v for k, v in state.items() if not k.startswith("distribution.")}
    actor.load_state_dict(state, strict=True)
    return actor.to(device).eval()
