"""Left-right mirrored samples for rsl-rl's ``Symmetry`` extension (``JumpTrainCfg.algorithm.symmetry_cfg``).

A jump straight ahead onto a symmetric landing polygon is its own mirror image, so each sample PPO collects also
stands for the mirrored one: same advantage, mirrored observation and action. With data augmentation on, the
policy and value losses see both, so the policy cannot learn a one-sided habit of its own; it cannot undo a plan
that is itself one-sided (the A1's: docs/planner.md, and the narrow runs in docs/training.md). Each observation term
says how it mirrors (``OBS_MIRROR`` in jump_env); the joints' partners and signs come from the robot's MJCF
(:func:`legged_jump.sim.mirror.mirror_joint_map`).
"""

from __future__ import annotations

import argparse
import copy
import functools
import weakref
from pathlib import Path

import torch
from tensordict import TensorDict

from envs.base.jump_env import OBS_MIRROR
from legged_jump.conventions import LEGS
from legged_jump.sim.mirror import mirror_joint_map, mirror_leg_order

__all__ = ["JumpMirror", "mirror_checkpoint", "mirror_samples", "write_symmetric_robot"]

#: Largest left-right difference of the plan's joint angles (rad) for which the task counts as symmetric. The
#: planner's solutions of symmetric targets are not exactly symmetric (0.06-0.08 rad at the deepest crouch on the
#: shipped forward, narrow and wide plans; the trunk's centre of mass sits 2 mm left of its origin).
PLAN_ASYMMETRY_TOL = 0.1


class JumpMirror:
    """The mirror of one env's observation groups and actions, as index-and-sign maps (one gather, one multiply).

    Built from the env's observation layouts, the robot's model and its plan; refuses a task that is not
    left-right symmetric (a lateral or turning target, an asymmetric default posture).
    """

    def __init__(self, env) -> None:
        perm, sign = mirror_joint_map(env.sim.model, LEGS)
        dev = env.device
        self.joint_perm = torch.as_tensor(perm, device=dev)
        self.joint_sign = torch.as_tensor(sign, dtype=torch.float, device=dev)
        self.feet_perm = torch.as_tensor(mirror_leg_order(LEGS), device=dev)
        self._check_task(env)
        self.groups = {
            "policy": self._term_maps(env.policy_obs_layout, dev),
            "privileged": self._term_maps(env.privileged_obs_layout, dev),
        }

    def _check_task(self, env) -> None:
        q0 = env.default_joint_pos
        if not torch.allclose(self.joints(q0), q0, atol=1e-6):
            raise ValueError("symmetry needs a left-right symmetric default posture (init_state.default_joint_angles)")
        target = env.reference.target
        if abs(target.get("lateral", 0.0)) > 1e-9 or abs(target.get("yaw", 0.0)) > 1e-9:
            raise ValueError(f"symmetry needs a jump straight ahead (lateral 0, yaw 0); the plan's target is {target}: "
                             "set train.algorithm.symmetry_cfg.use_data_augmentation = False for it")
        ref_q = env.ref_joint_pos
        asym = float((self.joints(ref_q) - ref_q).abs().max())
        if asym > PLAN_ASYMMETRY_TOL:
            raise ValueError(f"the plan is not left-right symmetric ({asym:.3f} rad > {PLAN_ASYMMETRY_TOL}); "
                             "symmetry would teach the policy a different jump")

    def joints(self, q: torch.Tensor) -> torch.Tensor:
        """A joint-space vector (..., joints) of the mirrored robot."""
        return q[..., self.joint_perm] * self.joint_sign

    def _term_maps(self, layout: dict[str, slice], dev: torch.device) -> tuple[torch.Tensor, torch.Tensor]:
        index, sign = [], []
        for name, sl in layout.items():
            idx = torch.arange(sl.start, sl.stop, device=dev)
            kind = OBS_MIRROR[name]
            if kind == "joints":
                idx, s = idx[self.joint_perm], self.joint_sign
            elif kind == "feet":
                idx, s = idx[self.feet_perm], torch.ones(len(idx), device=dev)
            elif kind == "feet_xy":  # an (x, y) per foot: the partner foot's, y flipped
                idx = idx.reshape(-1, 2)[self.feet_perm].flatten()
                s = torch.tensor([1.0, -1.0], device=dev).repeat(len(self.feet_perm))
            elif kind in ("polar", "axial"):
                s = torch.tensor([1.0, -1.0, 1.0] if kind == "polar" else [-1.0, 1.0, -1.0], device=dev)
            elif kind == "scalar":
                s = torch.ones(len(idx), device=dev)
            else:
                raise ValueError(f"observation term '{name}': unknown mirror kind '{kind}'")
            index.append(idx)
            sign.append(s)
        return torch.cat(index), torch.cat(sign)

    def observations(self, obs: TensorDict) -> TensorDict:
        """The mirrored observation groups (every key of ``obs`` must be one of the env's groups)."""
        out = {}
        for key, value in obs.items():
            idx, sign = self.groups[key]
            out[key] = value[..., idx] * sign
        return TensorDict(out, batch_size=obs.batch_size, device=obs.device)


_MIRRORS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def env_mirror(env) -> JumpMirror:
    """The env's :class:`JumpMirror`, built (and the task checked) on first use."""
    if env not in _MIRRORS:
        _MIRRORS[env] = JumpMirror(env)
    return _MIRRORS[env]


def mirror_samples(env, obs: TensorDict | None = None, actions: torch.Tensor | None = None):
    """rsl-rl's ``data_augmentation_func``: each batch followed by its mirror image, ``[original; mirrored]``."""
    m = env_mirror(env)
    if obs is not None:
        obs = torch.cat([obs, m.observations(obs)], dim=0)
    if actions is not None:
        actions = torch.cat([actions, m.joints(actions)], dim=0)
    return obs, actions


def _input_map(m: JumpMirror, groups: list[str]) -> tuple[torch.Tensor, torch.Tensor]:
    """Index and sign of a network input that concatenates the observation ``groups`` (rsl-rl's obs_groups)."""
    index, sign, start = [], [], 0
    for g in groups:
        idx, s = m.groups[g]
        index.append(start + idx)
        sign.append(s)
        start += idx.numel()
    return torch.cat(index), torch.cat(sign)


def _mirror_parameter(m: JumpMirror, role: str, idx: torch.Tensor, sign: torch.Tensor, v: torch.Tensor,
                      signed: bool) -> torch.Tensor:
    """One parameter (or its Adam moment; ``signed=False`` for the second moment, a square) of the mirrored net."""
    if role == "input":  # W' o = W (M o): column idx[j] of W' is column j of W, signed
        w = torch.empty_like(v)
        w[:, idx] = v * (sign if signed else sign.abs())
        return w
    if role == "output":  # a' = M a: rows permuted and signed
        s = m.joint_sign if signed else m.joint_sign.abs()
        return v[m.joint_perm] * (s[:, None] if v.dim() == 2 else s)
    if role == "std":
        return v[m.joint_perm]
    return v.clone()


def mirror_checkpoint(env, checkpoint: dict, obs_groups: dict[str, list[str]]) -> dict:
    """The mirror image of an rsl-rl checkpoint of MLP actor and critic: ``pi'(o) = M pi(M o)``, ``V'(o) = V(M o)``.

    The first layer's columns and the actor's last layer's rows are permuted and signed, the std is permuted, and
    Adam's moments follow their parameters (the second moments permuted only), so resuming the mirrored checkpoint
    trains the mirror image of the original run on a symmetric task. Used to ask whether a one-sided drift comes
    from the task or from the policy's own asymmetry (docs/training.md, session 9).
    """
    m = env_mirror(env)
    out = copy.deepcopy(checkpoint)
    maps = []  # per parameter, in the optimizer's order (actor's, then critic's)
    for part, groups in (("actor", obs_groups["actor"]), ("critic", obs_groups["critic"])):
        idx, sign = _input_map(m, groups)
        sd = checkpoint[f"{part}_state_dict"]
        layers = sorted({int(k.split(".")[1]) for k in sd if k.startswith("mlp.")})
        for key, value in sd.items():
            if value.dim() > 2 or (key.startswith("mlp.") and not key.endswith((".weight", ".bias"))):
                raise ValueError(f"{part} parameter '{key}': only MLP actors and critics can be mirrored")
            if key == f"mlp.{layers[0]}.weight":
                role = "input"
            elif part == "actor" and key in (f"mlp.{layers[-1]}.weight", f"mlp.{layers[-1]}.bias"):
                role = "output"
            else:
                role = "std" if key == "distribution.std_param" else "hidden"
            fn = functools.partial(_mirror_parameter, m, role, idx, sign)
            out[f"{part}_state_dict"][key] = fn(value, True)
            maps.append(fn)
    state = out.get("optimizer_state_dict", {}).get("state", {})
    if state and len(state) != len(maps):
        raise ValueError(f"the optimizer holds {len(state)} parameters, the networks {len(maps)}")
    for i, fn in enumerate(maps):
        if i in state:
            state[i]["exp_avg"] = fn(state[i]["exp_avg"], True)
            state[i]["exp_avg_sq"] = fn(state[i]["exp_avg_sq"], False)
    return out


def write_symmetric_robot(src: str | Path, dst: str | Path) -> Path:
    """Write the left-right symmetric twin of the MJCF ``src`` (:func:`legged_jump.sim.mirror.symmetric_robot_spec`)
    to ``dst``, for a task's ``asset.file``; the file is written whole or not at all."""
    import mujoco

    from legged_jump.sim.mirror import symmetric_robot_spec
    from legged_jump.utils.io import atomic_write

    spec = symmetric_robot_spec(mujoco.MjSpec.from_file(str(src)), LEGS)
    spec.compile()
    with atomic_write(dst) as f:
        f.write(spec.to_xml())
    return Path(dst)


def main(argv: list[str] | None = None) -> None:
    """``python -m envs.base.symmetry robot OUT.xml`` | ``checkpoint TASK RUN_DIR MODEL.pt OUT.pt``."""
    parser = argparse.ArgumentParser(prog="python -m envs.base.symmetry", description=main.__doc__)
    sub = parser.add_subparsers(dest="what", required=True)
    robot = sub.add_parser("robot", help="the symmetric twin of a robot MJCF")
    robot.add_argument("out")
    robot.add_argument("--src", default=None, help="the MJCF (default: the A1's)")
    ck = sub.add_parser("checkpoint", help="the mirror image of a run's checkpoint")
    for name in ("task", "run_dir", "model", "out"):
        ck.add_argument(name)
    args = parser.parse_args(argv)
    if args.what == "robot":
        from legged_jump import A1_XML

        print(write_symmetric_robot(args.src or A1_XML, args.out))
        return
    import envs  # noqa: F401  (registers the tasks)
    from legged_jump.rl.playback import deployment_cfg, read_run_dir
    from legged_jump.rl.runner import train_cfg_to_dict
    from legged_jump.utils.io import atomic_write
    from legged_jump.utils.task_registry import task_registry

    env_cfg, train_cfg, reference = read_run_dir(args.task, Path(args.run_dir))
    cfg = deployment_cfg(env_cfg)
    cfg.env.num_envs, cfg.terrain.kind, cfg.sim.nthread = 1, "flat", 1
    env, _ = task_registry.make_env(args.task, env_cfg=cfg, reference=reference)
    mirrored = mirror_checkpoint(env, torch.load(args.model, weights_only=False),
                                 train_cfg_to_dict(train_cfg)["obs_groups"])
    with atomic_write(args.out, "wb") as f:
        torch.save(mirrored, f)
    print(args.out)


if __name__ == "__main__":
    main()
