"""rsl-rl glue: our nested train config -> rsl-rl 5.x's flat runner dict -> OnPolicyRunner."""

from __future__ import annotations

from typing import Any

from rsl_rl.runners import OnPolicyRunner

from legged_jump.utils.config import class_to_dict


def train_cfg_to_dict(train_cfg: Any) -> dict:
    """rsl-rl 5.x wants one flat dict: runner keys at the top, then algorithm / actor / critic dicts.

    Keys unknown to rsl-rl's classes raise ``TypeError`` inside rsl-rl, so only known sections go in.
    """
    d = class_to_dict(train_cfg)
    out = dict(d["runner"])
    out["seed"] = d["seed"]
    out["algorithm"] = d["algorithm"]
    out["actor"] = d["actor"]
    out["critic"] = d["critic"]
    return out


def make_runner(env: Any, cfg_dict: dict, log_dir: str | None, device: str = "cpu") -> OnPolicyRunner:
    """OnPolicyRunner on ``env``; ``log_dir=None`` means no checkpoints and no tensorboard."""
    return OnPolicyRunner(env, cfg_dict, log_dir=log_dir, device=device)
