"""The deploy loop on a plain ``mujoco.MjData``: the simulated robot behind the controller's two interfaces.

:class:`MujocoRobot` is the stand-in for a robot's SDK: :meth:`MujocoRobot.state` is the state estimate (IMU and
encoders) and :meth:`MujocoRobot.send` the joint command; everything else in :func:`run_jump` is what a robot's
loop runs too. The scene is the task's MJCF built as the task builds it (``legged_jump.sim.build_model``: the PD
gains in the actuators, the task's contact model), one world, one ``mj_step`` per tick, no ``JumpEnv``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from legged_jump.conventions import LEGS
from legged_jump.deploy.config import DeployConfig, load_deploy_config
from legged_jump.deploy.controller import JointCommand, JumpController, RobotState
from legged_jump.deploy.policy import load_policy

__all__ = ["DeployTrace", "MujocoRobot", "load_controller", "run_jump"]


class MujocoRobot:
    """One simulated A1: its MJCF on flat ground (or ``boxes`` on it), physics step ``dt``, ground ``friction``."""

    def __init__(self, cfg: DeployConfig, dt: float, friction: float = 1.0, boxes: Sequence = (),
                 robot_mjcf: str | Path | None = None) -> None:
        from legged_jump.sim import build_model, robot_file

        contact = cfg.contact or {}
        self.model = build_model(boxes=list(boxes), kp=cfg.kp, kd=cfg.kd, timestep=float(dt), friction=float(friction),
                                 xml_path=robot_mjcf or robot_file(cfg.robot_mjcf), visuals=False,
                                 cone=contact.get("cone") or None, impratio=contact.get("impratio") or None)
        self.data = mujoco.MjData(self.model)
        m = self.model
        names = [m.joint(int(m.actuator_trnid[i, 0])).name for i in range(m.nu)]
        if names != list(cfg.joint_names):
            raise ValueError(f"the MJCF's actuated joints {names} are not the deployment config's {cfg.joint_names}")
        self._foot_sites = [m.site(f"{leg}_foot").id for leg in LEGS]
        self._foot_contact = [m.sensor(f"{leg}_foot_contact").adr[0] for leg in LEGS]
        self._trunk_contact = m.sensor("trunk_contact").adr[0]
        self._leg_contact = [m.sensor(f"{leg}_{part}_contact").adr[0] for part in ("thigh", "calf") for leg in LEGS]
        self._torque = [m.sensor(f"{m.actuator(i).name}_torque").adr[0] for i in range(m.nu)]

    def reset(self, base_pos: Sequence[float], joint_pos: Sequence[float]) -> None:
        """Stand still at ``base_pos`` (trunk origin, level) with ``joint_pos``, as the env's reset does."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        d.qpos[:3] = base_pos
        d.qpos[3:7] = (1.0, 0.0, 0.0, 0.0)
        d.qpos[7:] = joint_pos
        d.ctrl[:] = joint_pos
        mujoco.mj_forward(m, d)

    # ---------------------------------------------------------- the two lines a robot's SDK replaces
    def state(self) -> RobotState:
        """State estimate in: trunk orientation and body-frame angular velocity, joint angles and speeds."""
        d = self.data
        return RobotState(d.qpos[3:7].copy(), d.qvel[3:6].copy(), d.qpos[7:].copy(), d.qvel[6:].copy())

    def send(self, cmd: JointCommand) -> None:
        """Joint command out: MuJoCo's position actuators take the equivalent set-point (gains are in the model)."""
        self.data.ctrl[:] = cmd.position_target()

    # ---------------------------------------------------------- simulation only
    def step(self) -> None:
        mujoco.mj_step(self.model, self.data)

    def foot_pos(self) -> np.ndarray:
        """Foot-sphere centres (4, 3) of the current qpos (kinematics rerun: ``site_xpos`` lags one step)."""
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[self._foot_sites].copy()

    def contacts(self) -> tuple[np.ndarray, bool, np.ndarray]:
        """(feet (4,), trunk, thighs and calves (8,)) in contact during the last step."""
        s = self.data.sensordata
        return s[self._foot_contact] > 0, bool(s[self._trunk_contact] > 0), s[self._leg_contact] > 0

    def torque(self) -> np.ndarray:
        return self.data.sensordata[self._torque].copy()


@dataclass
class DeployTrace:
    """Per policy step (T rows, the state after the step) and per tick (T * decimation rows) records."""

    dt: float  # policy step
    physics_dt: float
    trigger_time: float
    origin: np.ndarray
    arrays: dict[str, np.ndarray] = field(default_factory=dict)

    def __getitem__(self, name: str) -> np.ndarray:
        return self.arrays[name]


def load_controller(folder: str | Path, dt: float, trigger_step: int | None = None,
                    policy_file: str = "policy.onnx") -> tuple[JumpController, DeployConfig]:
    """The controller of an export folder (``deploy.json``, the policy, ``reference.npz``) at loop period ``dt``."""
    from legged_jump.planning import JumpReference

    cfg, where = load_deploy_config(folder)
    role = {"policy.onnx": "onnx", "policy.pt": "torchscript"}.get(policy_file, policy_file)
    name = cfg.files.get(role, policy_file)
    policy = load_policy(where / name, cfg.num_obs)
    reference = JumpReference.load(where / cfg.files.get("reference", "reference.npz"))
    return JumpController(cfg, policy, reference, dt, trigger_step=trigger_step), cfg


def run_jump(controller: JumpController, robot: MujocoRobot, seconds: float,
             origin: Sequence[float] = (0.0, 0.0, 0.0)) -> DeployTrace:
    """Stand at ``origin``, run ``seconds`` of the loop (the trigger as the controller holds it), record it."""
    cfg, dec = controller.cfg, controller.decimation
    origin = np.asarray(origin, dtype=float)
    robot.reset(origin + np.array([0.0, 0.0, cfg.base_height]), cfg.default_joint_pos)
    controller.reset()
    steps = int(round(seconds / cfg.policy_dt))
    nj = cfg.num_actions
    rec = {k: np.zeros((steps, *shape)) for k, shape in (
        ("base_pos", (3,)), ("base_quat", (4,)), ("base_lin_vel", (3,)), ("base_ang_vel", (3,)),
        ("joint_pos", (nj,)), ("foot_pos", (4, 3)), ("joint_target", (nj,)), ("ref_joint_pos", (nj,)))}
    for k in ("foot_contact", "trunk_contact", "leg_contact", "finite"):
        rec[k] = np.zeros((steps, *{"foot_contact": (4,), "leg_contact": (8,)}.get(k, ())), bool)
    rec["substep_torque"] = np.zeros((steps * dec, nj))
    rec["substep_joint_vel"] = np.zeros((steps * dec, nj))
    d = robot.data
    for k in range(steps):
        for s in range(dec):
            robot.send(controller.step(robot.state()))
            robot.step()
            rec["substep_torque"][k * dec + s] = robot.torque()
            rec["substep_joint_vel"][k * dec + s] = d.qvel[6:]
        rec["base_pos"][k], rec["base_quat"][k] = d.qpos[:3], d.qpos[3:7]
        rec["base_lin_vel"][k], rec["base_ang_vel"][k] = d.qvel[:3], d.qvel[3:6]
        rec["joint_pos"][k] = d.qpos[7:]
        rec["foot_pos"][k] = robot.foot_pos()
        rec["foot_contact"][k], rec["trunk_contact"][k], rec["leg_contact"][k] = robot.contacts()
        rec["finite"][k] = bool(np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all())
        rec["joint_target"][k] = np.asarray(cfg.default_joint_pos) + cfg.action_scale * controller.action
        trig = controller.trigger_step
        ref_k = 0 if trig is None or k + 1 < trig else min(k + 1 - trig, len(controller.ref_obs_q) - 1)
        rec["ref_joint_pos"][k] = controller.ref_obs_q[ref_k]
    rec["t"] = np.arange(1, steps + 1) * cfg.policy_dt
    trigger_time = (controller.trigger_step or 0) * cfg.policy_dt
    return DeployTrace(cfg.policy_dt, controller.dt, trigger_time, origin, rec)
