"""Left-right mirrored samples for rsl-rl's ``Symmetry`` extension (``JumpTrainCfg.algorithm.symmetry_cfg``).

A jump straight ahead onto a symmetric landing polygon is its own mirror image, so each sample PPO collects also
stands for the mirrored one: same advantage, mirrored observation and action. With data augmentation on, the
policy and value losses see both, so the policy cannot learn a one-sided habit of its own; it cannot undo a plan
that is itself one-sided (the A1's: docs/planner.md, and the narrow runs in docs/training.md). Each observation term
says how it mirrors (``OBS_MIRROR`` in jump_env); the joints' partners and signs come from the robot's MJCF
(:func:`legged_jump.sim.mirror.mirror_joint_map`).
"""

from __future__ import annotations

import weakref

import torch
from tensordict import TensorDict

from envs.base.jump_env import OBS_MIRROR
from legged_jump.conventions import LEGS
from legged_jump.sim.mirror import mirror_joint_map, mirror_leg_order

__all__ = ["JumpMirror", "mirror_samples"]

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
