"""Writing a deployment at export time: ``deploy.json`` and ``reference.npz`` next to the exported policy files.

Called by :func:`legged_jump.rl.export.export_policy` with the env the policy was played in, so the config is read
from the objects that ran the policy (the env's observation layout, its compiled model's joints and torque limits,
its task config), not re-derived from defaults.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from legged_jump.deploy.config import DEPLOY_FILE, KNOWN_TERMS, DeployConfig, ObsTerm, file_sha256
from legged_jump.task import JumpTask

__all__ = ["deploy_config_from_env", "write_deployment"]

#: Each policy observation term's scale field in ``observations.scales`` (None: unscaled) and whether the homing
#: posture is subtracted first: the reading of ``JumpEnv._compute_observations``.
_TERM_SCALE: dict[str, tuple[str | None, bool]] = {
    "ang_vel": ("ang_vel", False), "gravity": (None, False), "joint_pos": ("joint_pos", True),
    "joint_vel": ("joint_vel", False), "actions": (None, False), "ref_joint_pos": ("joint_pos", True),
    "trigger": (None, False),
}


def deploy_config_from_env(env: JumpTask, task: str) -> DeployConfig:
    """The deployment config of ``env`` (a :class:`~legged_jump.task.JumpTask`): what it feeds its policy and its PD;
    the start posture is the one the env resolved (the MJCF keyframe unless the config overrides it)."""
    cfg = env.cfg
    model = env.sim.model
    unknown = [name for name in env.policy_obs_layout if name not in KNOWN_TERMS]
    if unknown:
        raise ValueError(f"the policy observation has terms the deploy loop does not build: {unknown}")
    scales = cfg.observations.scales
    terms = []
    for name, sl in env.policy_obs_layout.items():
        field, minus_default = _TERM_SCALE[name]
        scale = float(getattr(scales, field)) if field else 1.0
        terms.append(ObsTerm(name, int(sl.stop - sl.start), scale, minus_default))
    names = [model.joint(int(model.actuator_trnid[i, 0])).name for i in range(model.nu)]
    limit = np.where(model.actuator_forcelimited.astype(bool), np.abs(model.actuator_forcerange).min(axis=1), np.inf)
    if not np.isfinite(limit).all():
        raise ValueError("the robot's actuators need a force limit (forcerange) for a deployment config")

    def per_joint(value: Any) -> list[float]:
        return [float(v) for v in np.broadcast_to(np.asarray(value, dtype=float), (model.nu,))]

    c = cfg.control
    reflex = getattr(c, "landing_reflex", None)  # tasks without the field run no reflex
    reflex_fields = ({} if reflex is None or float(reflex.gain) == 0.0 else
                     {k: float(getattr(reflex, k, 0.0)) for k in ("gain", "pitch_weight", "lead", "retract")})
    if reflex_fields:  # written resolved (None: the pitch_weight), so the controller needs no default
        rpw = getattr(reflex, "retract_pitch_weight", None)
        reflex_fields["retract_pitch_weight"] = reflex_fields["pitch_weight"] if rpw is None else float(rpw)
    return DeployConfig(
        task=task,
        joint_names=names,
        default_joint_pos=[float(v) for v in env.home_joint_angles],
        obs_terms=terms,
        policy_dt=float(cfg.sim.dt * cfg.sim.decimation),
        train_sim_dt=float(cfg.sim.dt),
        action_scale=float(c.action_scale),
        action_clip=float(c.clip_actions),
        action_offset=str(c.action_offset),
        kp=per_joint(c.kp),
        kd=per_joint(c.kd),
        torque_limit=[float(v) for v in limit],
        feedforward=bool(c.feedforward),
        feedforward_model=str(c.feedforward_model),
        reference_sampling=str(c.reference_sampling),
        trigger_window=[float(v) for v in cfg.trigger.time_range],
        base_height=float(env.home_base_height),
        robot_mjcf=str(cfg.asset.file),
        contact={"cone": str(cfg.sim.cone or ""), "impratio": float(cfg.sim.impratio or 0.0)},
        landing_reflex=reflex_fields,
    )


def write_deployment(out_dir: str | Path, env: JumpTask, task: str, policy_files: dict[str, Path]) -> Path:
    """Copy the env's plan to ``out_dir/reference.npz`` and write ``out_dir/deploy.json`` (last, with the digests of
    the policy files and the plan): a folder whose ``deploy.json`` exists is complete."""
    out_dir = Path(out_dir)
    ref_path = env.reference.save(out_dir / "reference.npz")
    cfg = deploy_config_from_env(env, task)
    cfg.files = {role: Path(p).name for role, p in policy_files.items()}
    cfg.files["reference"] = ref_path.name
    cfg.sha256 = {name: file_sha256(out_dir / name) for name in cfg.files.values()}
    cfg.check(str(out_dir / DEPLOY_FILE))
    return cfg.save(out_dir / DEPLOY_FILE)
