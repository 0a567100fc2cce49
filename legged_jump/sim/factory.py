"""One way from a task's settings to its physics: the scene model, the backend, and the device it runs on.

Why one module: the env (training, play), the task registry (``--sim_device``) and the evaluation (one scene per
trial) all need the same three answers, and each used to work them out itself: the evaluation built its scenes
without the task's contact model and always on the CPU rollout, so a run trained on ``sim.backend=warp`` was
evaluated on another physics. Everything here reads the task config's ``sim`` section (``backend``,
``decimation``, ``nthread``, ``dt``, ``cone``, ``impratio``) plus its PD gains and robot file, and nothing else.

    model = build_task_model(cfg, terrain)                       # the task's robot, PD, physics step, contacts
    sim = make_backend(cfg.sim, friction_bank(model, mus), num_worlds=4096, device="cuda:0")
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import mujoco
import torch

from legged_jump.sim.backend import MujocoBackend
from legged_jump.sim.interface import SimBackend
from legged_jump.sim.model import build_model, robot_file
from legged_jump.sim.terrain import Box, Terrain
from legged_jump.sim.warp_backend import WarpBackend, warp_available, warp_device

__all__ = ["BACKENDS", "build_task_model", "check_backend", "default_device", "env_device", "make_backend"]

#: ``sim.backend`` values: the rollout-threaded CPU backend, and MuJoCo Warp (a GPU, or warp's CPU device).
BACKENDS: tuple[str, ...] = ("mujoco", "warp")


def check_backend(name: str) -> str:
    """``name`` when it is a known ``sim.backend``, else a ValueError that lists the known ones."""
    if name not in BACKENDS:
        raise ValueError(f"unknown sim.backend '{name}': use 'mujoco' (CPU rollout) or 'warp' "
                         "(MuJoCo Warp, GPU or warp's CPU device)")
    return name


def build_task_model(cfg: Any, terrain: Terrain | None = None, boxes: Sequence[Box] = (),
                     friction: float = 1.0) -> mujoco.MjModel:
    """The task's scene on ``terrain`` with ``boxes``: its robot file (``asset.file``), PD gains
    (``control.kp`` / ``kd``), physics step (``sim.dt``) and contact model (``sim.cone`` / ``sim.impratio``; empty
    keeps the MJCF's). Training and evaluation build their scenes here, so both simulate the same robot and contacts.
    """
    return build_model(terrain=terrain, boxes=boxes, kp=cfg.control.kp, kd=cfg.control.kd, timestep=cfg.sim.dt,
                       friction=friction, xml_path=robot_file(cfg.asset.file), cone=cfg.sim.cone or None,
                       impratio=cfg.sim.impratio or None)


def make_backend(sim_cfg: Any, models: mujoco.MjModel | Sequence[mujoco.MjModel], num_worlds: int,
                 device: str | torch.device = "cpu", nthread: int | None = None) -> SimBackend:
    """The backend ``sim_cfg.backend`` names, stepping ``num_worlds`` worlds of ``models`` ``sim_cfg.decimation``
    physics steps per policy step, its state tensors on ``device``.

    Args:
        sim_cfg: a task config's ``sim`` section (``backend``, ``decimation``, ``nthread``).
        models: one compiled model or variants of one scene (a friction bank, one scene per evaluation trial).
        device: where the state tensors live; for ``warp`` also where the physics runs (``cpu``: warp's CPU device).
        nthread: rollout threads of the ``mujoco`` backend; None takes ``sim_cfg.nthread``; 0 (there or here) is one
            per available core. The warp backend has no thread count.
    """
    name = check_backend(sim_cfg.backend)
    decimation = int(sim_cfg.decimation)
    if name == "warp":
        return WarpBackend(models, num_worlds=num_worlds, decimation=decimation, device=device)
    threads = int(sim_cfg.nthread or 0) if nthread is None else int(nthread)
    return MujocoBackend(models, num_worlds=num_worlds, decimation=decimation, nthread=threads or None, device=device)


def env_device(backend: str, sim_device: str, device: str | None, flag: str = "--sim_device") -> str:
    """The env's torch device for ``--sim_device`` (where the physics runs) and ``--device`` (None: not given).

    The warp backend keeps the state tensors where it simulates, so there the env (and, when ``--device`` is not
    given, the policy) lives on ``sim_device``; the rollout backend simulates on the CPU only. Conflicting flags
    raise a one-line ValueError instead of silently copying every step; ``flag`` is the name the messages give
    ``sim_device`` (evaluate.py's is ``--device``).
    """
    sim = torch.device(sim_device)
    if check_backend(backend) == "warp":
        warp_device(sim)  # cpu or cuda only
        if sim.type == "cuda" and not torch.cuda.is_available():
            raise ValueError(f"{flag} {sim_device}: this torch build sees no CUDA device "
                             f"(torch {torch.__version__}); install a CUDA torch wheel or use {flag} cpu")
        if device is not None and torch.device(device) != sim:
            raise ValueError(f"--device {device} and {flag} {sim_device} differ: the warp backend keeps the env's "
                             "tensors on its simulation device (give one of them)")
        return str(sim)
    if sim.type != "cpu":
        raise ValueError(f"{flag} {sim_device}: sim.backend={backend!r} simulates on the CPU; "
                         "use --set sim.backend=warp for GPU physics")
    return device or "cpu"


def default_device(backend: str) -> str:
    """Where a run of ``backend`` simulates when no device is named: the rollout backend on the CPU; MuJoCo Warp on
    the first GPU when torch and warp both see one (where such a run trains), else on warp's CPU device.

    Why a guess: a run folder records ``sim.backend`` but not the device it trained on; a GPU run is evaluated on
    a GPU where there is one, and on warp's CPU device (slow but the same physics) where there is none.
    """
    if check_backend(backend) == "mujoco":
        return "cpu"
    if torch.cuda.is_available() and warp_available() is None:
        import warp as wp

        if wp.get_cuda_device_count() > 0:
            return "cuda:0"
    return "cpu"
