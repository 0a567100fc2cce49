"""JumpEnv: the jump-tracking task over the batched MuJoCo backend, with the interface of rsl-rl's ``VecEnv``.

One class, legged_gym style: reward terms are ``_reward_<name>`` methods, found by name and weighted by
``cfg.rewards.scales`` (the paper's Table I). The policy sees proprioception, the previous action, the
reference's desired joint angles at the current time and a jump-trigger bit. The episode starts standing;
at a random trigger step the reference clock starts, and after the planned touch-down the joint-tracking
sigma is relaxed (0.2 -> 2) so that the policy may land compliantly on terrain the plan never saw.

rsl-rl collects rollouts under ``torch.inference_mode()``: all buffers are allocated once here and only
updated in place afterwards.

JumpEnv does not inherit rsl-rl's ``VecEnv`` (an abstract class with no code; rsl-rl's runner only reads the
attributes and methods it declares, and :class:`~legged_jump.rl.runner.JumpRunner` registers JumpEnv as a virtual
subclass), and its observations are a ``TensorDict`` only where rsl-rl needs one: importing rsl-rl's ``VecEnv`` or
tensordict imports ``torch._dynamo``, 1-2 s that an evaluation, which reads ``obs["policy"]`` only, never uses.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from envs.base.jump_config import JumpTaskCfg
from legged_jump.conventions import LEGS
from legged_jump.sim import (
    SimBackend,
    Terrain,
    build_task_model,
    check_backend,
    friction_bank,
    home_posture,
    make_backend,
    robot_file,
)
from legged_jump.task import JumpTask
from legged_jump.utils.config import class_to_dict, validate_config
from legged_jump.utils.math import quat_error, quat_rotate_inverse, quat_to_euler_xyz, spring_pull

if TYPE_CHECKING:
    from tensordict import TensorDict

    from legged_jump.planning import JumpReference

    #: What ``reset``, ``step`` and ``get_observations`` return: a TensorDict (``tensordict_obs``) or a plain dict of
    #: the same tensors, keyed ``policy`` and ``privileged``.
    Observations = TensorDict | dict[str, torch.Tensor]

#: The policy's observation, term by term in order: (name, size); "joints" is the robot's joint count (the model's
#: actuators). The layout is spelled here only: the env builds the vector, its noise and its size from it.
POLICY_OBS: tuple[tuple[str, int | str], ...] = (
    ("ang_vel", 3),  # base angular velocity, body frame
    ("gravity", 3),  # gravity direction, body frame
    ("joint_pos", "joints"),  # joint angles minus the homing posture
    ("joint_vel", "joints"),
    ("actions", "joints"),  # the previous action
    ("ref_joint_pos", "joints"),  # the plan's joint angles now, minus the homing posture
    ("trigger", 1),  # 1 once the jump is triggered
)
#: The critic's extra (privileged) observation, in the same form; "feet" is the robot's foot count.
PRIVILEGED_OBS: tuple[tuple[str, int | str], ...] = (
    ("lin_vel", 3),  # base linear velocity, body frame
    ("height", 1),  # trunk height above the spawn point
    ("base_pos_error", 3),  # plan's trunk position minus the trunk's (world frame)
    ("phase", 1),  # reference clock / plan length
    ("friction", 1),
    ("foot_contact", "feet"),
)
#: What the critic also sees with ``observations.critic_footholds`` (not in the paper): each foot's xy offset from its
#: planned touch-down foothold (metres, world frame; "feet_xy" = 2 per foot, FR x, FR y, FL x, ...) and the ground
#: height under each planned foothold relative to the spawn (the terrain the landing meets). The value of a landing
#: depends on both, and neither is in the observations above.
FOOTHOLD_OBS: tuple[tuple[str, int | str], ...] = (
    ("foothold_offset", "feet_xy"),
    ("foothold_height", "feet"),
)
#: How each observation term maps under the left-right mirror (envs/base/symmetry.py): "polar" vectors flip y
#: (velocities, positions, gravity), "axial" ones flip x and z (angular velocity), "joints" and "feet" swap the
#: left and right legs (joints also flip the abduction angles' sign, read from the MJCF), "scalar" stays.
OBS_MIRROR: dict[str, str] = {
    "ang_vel": "axial", "gravity": "polar", "joint_pos": "joints", "joint_vel": "joints", "actions": "joints",
    "ref_joint_pos": "joints", "trigger": "scalar",
    "lin_vel": "polar", "height": "scalar", "base_pos_error": "polar", "phase": "scalar", "friction": "scalar",
    "foot_contact": "feet", "foothold_offset": "feet_xy", "foothold_height": "feet",
}


def obs_layout(terms: tuple[tuple[str, int | str], ...], sizes: dict[str, int]) -> dict[str, slice]:
    """Each term's slice of the observation vector, in order (``sizes`` gives the symbolic sizes)."""
    out: dict[str, slice] = {}
    start = 0
    for name, size in terms:
        n = sizes[size] if isinstance(size, str) else int(size)
        out[name] = slice(start, start + n)
        start += n
    return out


def as_tensor(a: np.ndarray, device: torch.device) -> torch.Tensor:
    """A float32 tensor on ``device`` from array-likes (the reference tables)."""
    return torch.as_tensor(np.asarray(a), dtype=torch.float, device=device)


def make_terrain(cfg: JumpTaskCfg, reference: JumpReference | None = None) -> Terrain:
    """Build the terrain the config asks for (flat, or the paper's discrete obstacles, with landing planks under the
    ``reference``'s footholds where ``terrain.landing_planks.fraction`` > 0)."""
    t = cfg.terrain
    if t.kind == "flat":
        return Terrain.flat()
    if t.kind == "discrete_obstacles":
        terrain = Terrain.discrete_obstacles(
            seed=cfg.env.seed_terrain,
            heights=t.heights,
            grid=t.grid,
            pad_jitter=t.pad_jitter,
            spawn_jitter=tuple(t.spawn_jitter),
            levels=int(t.num_levels) if t.curriculum else 1,
            max_height=t.max_height,
            num_obstacles=t.num_obstacles,
            min_size=t.min_size,
            max_size=t.max_size,
            platform_size=t.platform_size,
            size=tuple(t.size),
            resolution=t.resolution,
            pad_size=tuple(t.pad_size),
            pad_spacing=t.pad_spacing,
        )
        if t.landing_planks.fraction > 0:
            if reference is None:
                raise ValueError("terrain.landing_planks needs the planned jump (make_terrain(cfg, reference))")
            from envs.base.landing_terrain import with_landing_planks  # only rough tasks that ask for planks

            rng = np.random.default_rng([cfg.env.seed_terrain, 1])  # its own stream: the blocks stay as they were
            terrain = with_landing_planks(terrain, reference, t.landing_planks, rng)
        return terrain
    raise ValueError(f"unknown terrain.kind '{t.kind}': use 'flat' or 'discrete_obstacles'")


class JumpEnv(JumpTask):
    """A batch of robots (the task's ``asset.file``: the A1) each tracking the same planned jump.

    rsl-rl's ``VecEnv`` interface for PPO, and the library's :class:`~legged_jump.task.JumpTask` (declared here) for
    evaluation, playback and export: what those read from it is listed there (tests/test_task_contract.py checks)."""

    def __init__(
        self,
        cfg: JumpTaskCfg,
        reference: JumpReference,
        device: str = "cpu",
        seed: int = 0,
        backend: SimBackend | None = None,
        terrain: Terrain | None = None,
        tensordict_obs: bool = True,
    ) -> None:
        """``tensordict_obs``: the observations as a ``TensorDict`` (what rsl-rl's runner and storage take), else a
        plain dict of the same two tensors (``policy``, ``privileged``), all a rollout outside rsl-rl reads; the
        evaluation builds its envs so, since importing tensordict costs 1-2 s (it imports ``torch._dynamo``).
        :meth:`observations_as_tensordict` turns a plain one into a TensorDict later (JumpRunner calls it)."""
        validate_config(cfg, JumpTaskCfg(), open_sections=("rewards.scales",))
        if cfg.control.action_offset not in ("default", "reference"):
            raise ValueError(f"control.action_offset must be 'default' or 'reference', got '{cfg.control.action_offset}'")
        if cfg.control.feedforward_model not in ("quasi_static", "inverse_dynamics"):
            raise ValueError(
                f"control.feedforward_model must be 'quasi_static' or 'inverse_dynamics', got "
                f"'{cfg.control.feedforward_model}'"
            )
        if cfg.control.reference_sampling not in ("end_sample", "interval_mean", "physics_rate"):
            raise ValueError(
                f"control.reference_sampling must be 'end_sample', 'interval_mean' or 'physics_rate', got "
                f"'{cfg.control.reference_sampling}'"
            )
        lo, hi = cfg.init_state.landing_init_window
        if not 0 <= lo <= hi or not 0 <= cfg.init_state.landing_init_prob <= 1:
            raise ValueError(f"init_state.landing_init_window must be [lo, hi] seconds before touch-down with 0 <= lo <= "
                             f"hi (got {list(cfg.init_state.landing_init_window)}) and landing_init_prob in [0, 1] "
                             f"(got {cfg.init_state.landing_init_prob})")
        if cfg.control.landing_reflex.retract < 0:
            raise ValueError(f"control.landing_reflex.retract is the raised legs' share of the reflex and must be >= 0, "
                             f"got {cfg.control.landing_reflex.retract}")
        rpw = cfg.control.landing_reflex.retract_pitch_weight
        if rpw is not None and not (isinstance(rpw, (int, float)) and rpw >= 0):
            raise ValueError(f"control.landing_reflex.retract_pitch_weight is the pitch's weight in the raised legs' "
                             f"flexion and must be None (pitch_weight) or >= 0, got {rpw!r}")
        if cfg.control.landing_reflex.lead < 0:
            raise ValueError(f"control.landing_reflex.lead is the rate's lead in seconds and must be >= 0, got "
                             f"{cfg.control.landing_reflex.lead}")
        if cfg.rewards.tracking_form not in ("paper", "legged_gym"):
            raise ValueError(f"rewards.tracking_form must be 'paper' or 'legged_gym', got '{cfg.rewards.tracking_form}'")
        self.cfg = cfg
        self._tensordict_obs = bool(tensordict_obs)
        self.device = torch.device(device)
        self.num_envs = int(cfg.env.num_envs)
        self.step_dt = cfg.sim.dt * cfg.sim.decimation
        self.max_episode_length = int(math.ceil(cfg.env.episode_length_s / self.step_dt))
        self._rng = np.random.default_rng(seed)
        # torch's draws (noise, jitter, friction variant, trigger, reference starts) come from a generator on the env's
        # device, so a GPU env draws on the GPU instead of drawing on the host and copying every step; on the CPU
        # this is the same CPU generator and seed as always, so every draw is unchanged
        self._torch_gen = torch.Generator(device=self.device).manual_seed(seed)

        self.terrain = terrain if terrain is not None else make_terrain(cfg, reference)
        self.frictions = np.linspace(*cfg.domain_rand.friction_range, cfg.domain_rand.num_friction_variants)
        self.sim = backend if backend is not None else self._make_backend()
        #: Reset the worlds that ended with masks over all worlds (``_reset_where``) instead of reading their ids on
        #: the host (``_reset_idx``): no host sync in ``step`` on a GPU. The CPU keeps the index path, whose draws
        #: (k values for k resets, numpy spawns) every CPU result so far was made with; tests switch it on there.
        self.sync_free = self.device.type == "cuda"
        self._device_terrain = None  # the terrain's queries on the device, built on first use by the mask path
        self._friction_table: torch.Tensor | None = None  # the bank's frictions on the device (the mask path)
        self.state = self.sim.state
        self._init_sizes()
        self._init_reference(reference)
        self._init_buffers()
        self._prepare_reward_functions()
        self.reset()

    # ------------------------------------------------------------------ setup
    def _make_backend(self) -> SimBackend:
        """The task's scene on its terrain, as a friction bank, on the backend ``sim.backend`` names
        (:func:`legged_jump.sim.make_backend`: the one place a backend is chosen)."""
        check_backend(self.cfg.sim.backend)  # before the scene is compiled
        models = friction_bank(build_task_model(self.cfg, self.terrain), [float(f) for f in self.frictions])
        return make_backend(self.cfg.sim, models, num_worlds=self.num_envs, device=self.device)

    def _init_sizes(self) -> None:
        """The robot's sizes from its compiled model: joints (one actuator each), qpos / qvel (a free base first),
        feet; and the observation layouts built from them."""
        m = self.sim.model
        self.num_actions = int(m.nu)
        self.nq, self.nv = int(m.nq), int(m.nv)
        if self.nq != 7 + self.num_actions or self.nv != 6 + self.num_actions:
            raise ValueError(f"the robot model must be a free base plus one actuated hinge per joint: nq {self.nq}, "
                             f"nv {self.nv} for {self.num_actions} actuators")
        feet = int(self.state.foot_contact.shape[1])
        sizes = {"joints": self.num_actions, "feet": feet, "feet_xy": 2 * feet}
        self.policy_obs_layout = obs_layout(POLICY_OBS, sizes)
        privileged = PRIVILEGED_OBS + (FOOTHOLD_OBS if self.cfg.observations.critic_footholds else ())
        self.privileged_obs_layout = obs_layout(privileged, sizes)
        self.num_obs = list(self.policy_obs_layout.values())[-1].stop
        self.num_privileged_obs = list(self.privileged_obs_layout.values())[-1].stop

    def _init_reference(self, reference: JumpReference) -> None:
        """Resample the plan to the policy step and keep it as lookup tables indexed by reference step."""
        self.reference = reference
        ref = reference.resample(self.step_dt)
        as_t = lambda a: as_tensor(a, self.device)  # noqa: E731
        self.ref_base_pos = as_t(ref.base_pos)
        self.ref_base_quat = as_t(ref.base_quat)
        self.ref_joint_pos = as_t(ref.joint_pos)
        self.ref_contact = as_t(ref.contact)
        # planned velocities for reference state initialisation: central differences at the policy step
        self.ref_base_vel = torch.gradient(self.ref_base_pos, spacing=self.step_dt, dim=0)[0]
        self.ref_joint_vel = torch.gradient(self.ref_joint_pos, spacing=self.step_dt, dim=0)[0]
        self.ref_len = self.ref_base_pos.shape[0]
        self.touchdown_step = int(round(reference.t_touchdown / self.step_dt))
        self.takeoff_step = int(round(reference.t_takeoff / self.step_dt))
        self.mid_flight_step = (self.takeoff_step + self.touchdown_step) // 2
        if self.cfg.rewards.relaxation_from not in ("plan", "contact"):
            raise ValueError(f"rewards.relaxation_from must be 'plan' or 'contact', got "
                             f"{self.cfg.rewards.relaxation_from!r}")
        self._init_control_tables(reference)
        self.ref_touchdown_feet_xy = as_t(reference.at(reference.t_touchdown)["foot_pos"][:, :2])
        self.ref_stance_feet_xy = as_t(reference.foot_pos[0, :, :2])  # the start stance's foot spots (plan frame)
        window = self.cfg.termination.tracking_window_after_touchdown
        self.tracking_window_step = self.touchdown_step + int(round(window / self.step_dt))  # last checked step

    def _init_control_tables(self, reference: JumpReference) -> None:
        """What the PD receives on top of the action: the plan's joint targets, speeds and feedforward torques.

        ``control.reference_sampling`` decides how the plan reaches the 200 Hz PD (see JumpTaskCfg.control):
        ``end_sample`` (the original law) holds the plan's sample at the end of each 20 ms step and a central-difference
        speed; ``interval_mean`` holds, per 20 ms step, the mean feedforward torque over that step (its impulse) and
        the step's mean speed; ``physics_rate`` gives every physics substep its own target q*(t_i), mean speed
        (q*(t_i + dt) - q*(t_i)) / dt and mean torque over [t_i, t_i + dt]. Row 0 of the substep tables is the
        standing state before the trigger (no speed), row i + 1 the i-th substep after the trigger.
        """
        c = self.cfg.control
        dt_sim, dec = self.cfg.sim.dt, self.cfg.sim.decimation
        torque_ref = replace(reference, joint_tau=self._plan_torques(reference))
        self.ref_joint_tau = as_tensor(self._plan_torques(reference.resample(self.step_dt)), self.device)
        self.ref_joint_vel_ff = self.ref_joint_vel
        if c.reference_sampling == "interval_mean":
            t0 = np.arange(self.ref_len) * self.step_dt - self.step_dt  # sample k ends the step [t_k - dt, t_k]
            tau = torque_ref.interval_mean("joint_tau", t0, self.step_dt)
            tau[0] = torque_ref.joint_tau[0]
            self.ref_joint_tau = as_tensor(tau, self.device)
            vel = torch.zeros_like(self.ref_joint_pos)
            vel[1:] = (self.ref_joint_pos[1:] - self.ref_joint_pos[:-1]) / self.step_dt
            self.ref_joint_vel_ff = vel
        if c.reference_sampling == "physics_rate":
            n_sub = int(np.ceil(reference.duration / dt_sim)) + dec
            ts = np.arange(n_sub) * dt_sim
            q0 = reference.at(ts)["joint_pos"]
            q1 = reference.at(ts + dt_sim)["joint_pos"]
            tau = torque_ref.interval_mean("joint_tau", ts, dt_sim)
            stand = reference.at(0.0)["joint_pos"][None]
            self.sub_joint_pos = as_tensor(np.concatenate([stand, q0]), self.device)
            self.sub_joint_vel = as_tensor(np.concatenate([np.zeros((1, self.num_actions)), (q1 - q0) / dt_sim]), self.device)
            self.sub_joint_tau = as_tensor(np.concatenate([torque_ref.joint_tau[:1], tau]), self.device)
            self.sub_offsets = torch.arange(dec, device=self.device)

    def _plan_torques(self, ref: JumpReference) -> np.ndarray:
        """The plan's feedforward joint torques per sample of ``ref`` (one per joint).

        ``quasi_static``: -J(q*)^T f* at the foot centres (the centroidal model's torques); after touch-down the
        standing forces of the start. ``inverse_dynamics``: the reference's ``joint_tau`` (``mj_inverse`` on the
        MJCF along the plan with its forces at the real contact points: armature, legs' inertia, damping); a
        reference written before that field existed gets it computed here.
        """
        from legged_jump.planning import robot_from_file

        robot = robot_from_file(robot_file(self.cfg.asset.file))
        if self.cfg.control.feedforward_model == "inverse_dynamics":
            if ref.joint_tau is not None:
                return np.asarray(ref.joint_tau, dtype=float)
            tau, _ = robot.inverse_dynamics(ref.t, ref.base_pos, ref.joint_pos, ref.grf, (ref.t_takeoff, ref.t_touchdown))
            return tau
        forces = np.array(ref.grf, dtype=float)
        landed = np.asarray(ref.t) >= ref.t_touchdown
        forces[landed] = forces[0]  # the landing posture is the homing posture: hold the body weight there
        return np.stack([robot.torques(q, f) for q, f in zip(ref.joint_pos, forces, strict=True)])

    def _init_buffers(self) -> None:
        n, dev = self.num_envs, self.device
        f = lambda *shape: torch.zeros(*shape, dtype=torch.float, device=dev)  # noqa: E731
        # the start posture: the MJCF keyframe 'home' unless the config overrides it (init_state; None = keyframe)
        ist = self.cfg.init_state
        if ist.default_joint_angles is None or ist.base_height is None:
            home_q, home_z = home_posture(self.sim.model)
        q = home_q if ist.default_joint_angles is None else ist.default_joint_angles
        self.home_joint_angles = [float(v) for v in q]
        self.home_base_height = float(home_z if ist.base_height is None else ist.base_height)
        # recorded resolved: the run folder's env_cfg.yaml says which posture ran, whatever the MJCF says later
        ist.default_joint_angles, ist.base_height = list(self.home_joint_angles), self.home_base_height
        self.default_joint_pos = torch.tensor(self.home_joint_angles, dtype=torch.float, device=dev)
        if self.default_joint_pos.shape != (self.num_actions,):
            raise ValueError(f"init_state.default_joint_angles must have {self.num_actions} entries (the robot's "
                             f"joints), got {tuple(self.default_joint_pos.shape)}")
        self.actions = f(n, self.num_actions)
        self.last_actions = f(n, self.num_actions)
        self.last_last_actions = f(n, self.num_actions)
        self.rew_buf = f(n)
        self.reset_buf = torch.zeros(n, dtype=torch.bool, device=dev)
        self.time_out_buf = torch.zeros(n, dtype=torch.bool, device=dev)
        self.nan_buf = torch.zeros(n, dtype=torch.bool, device=dev)
        self.fall_buf = torch.zeros(n, dtype=torch.bool, device=dev)  # ended by tilt without a trunk contact
        self.early_takeoff_buf = torch.zeros(n, dtype=torch.bool, device=dev)  # ended by a hop before the jump
        self.tracking_lost_buf = torch.zeros(n, dtype=torch.bool, device=dev)  # ended max_base_pos_error off the plan
        self.collision_buf = torch.zeros(n, dtype=torch.bool, device=dev)  # ended by a trunk contact
        self.stance_air_steps = torch.zeros(n, dtype=torch.long, device=dev)  # steps in the air during the stance
        self.settled_buf = torch.zeros(n, dtype=torch.bool, device=dev)  # ended early after a settled landing
        self.landed_buf = torch.zeros(n, dtype=torch.bool, device=dev)  # a foot touched after mid-flight (latched)
        self.episode_length_buf = torch.zeros(n, dtype=torch.long, device=dev)
        self.trigger_step = torch.zeros(n, dtype=torch.long, device=dev)
        self.ref_step = torch.zeros(n, dtype=torch.long, device=dev)
        self.reflex_offset = f(n, self.num_actions)  # the landing reflex's share of the last PD targets
        # domain_rand.foot_pull: per world, the spring's stiffness (0 = no pull this episode), foot and anchor
        self.pull_stiffness = f(n)
        self.pull_foot = torch.zeros(n, dtype=torch.long, device=dev)
        self.pull_anchor = f(n, 3)
        self._foot_bodies = [f"{leg}_foot" for leg in LEGS]
        # (x, y) sign of each leg's hip corner, legs in the project's order: front/hind, left/right
        self._corner_sign = torch.tensor([[1.0 if leg[0] == "F" else -1.0, 1.0 if leg[1] == "L" else -1.0]
                                          for leg in LEGS], device=dev)
        self.env_origins = f(n, 3)
        self.foothold_height = f(n, self.state.foot_contact.shape[1])  # ground under the planned footholds - spawn
        self.friction = f(n)
        self.gravity_b = f(n, 3)
        self.gravity_w = torch.tensor([0.0, 0.0, -1.0], device=dev).expand(n, 3)
        self.extras: dict[str, Any] = {"episode": {}, "log": {}}
        t = self.cfg.terrain
        top = max(int(t.num_levels) - 1, 0)
        self.terrain_level = torch.as_tensor(  # the curriculum band of each world (0 without the curriculum)
            self._rng.integers(0, min(int(t.max_init_level), top) + 1, size=n) if self._curriculum else np.zeros(n),
            dtype=torch.long, device=dev)
        spawn = torch.as_tensor(self.terrain.spawn_points(n, self._rng, self._levels_np(torch.arange(n))),
                                dtype=torch.float, device=dev)
        self.env_origins[:] = spawn
        self.obs_noise = self._noise_vector()
        self._obs: Observations = {"policy": f(n, self.num_obs), "privileged": f(n, self.num_privileged_obs)}
        if self._tensordict_obs:
            self.observations_as_tensordict()

    def observations_as_tensordict(self) -> None:
        """From now on return the observations as a ``TensorDict`` (the current ones over the same tensors, no
        copy): the form rsl-rl's runner, storage and models take. Idempotent."""
        self._tensordict_obs = True
        self._obs = self._pack_observations(self._obs["policy"], self._obs["privileged"])

    def _prepare_reward_functions(self) -> None:
        """Find ``_reward_<name>`` for every non-zero weight; weights are per second (scaled by the step dt)."""
        self.reward_scales: dict[str, float] = {}
        for name, weight in class_to_dict(self.cfg.rewards.scales).items():
            if weight == 0:
                continue
            if not hasattr(self, f"_reward_{name}"):
                terms = sorted(k[len("_reward_"):] for k in dir(self) if k.startswith("_reward_"))
                raise ValueError(f"rewards.scales.{name} has no method _reward_{name}; known terms: {terms}")
            self.reward_scales[name] = float(weight) * self.step_dt
        self.reward_functions = [getattr(self, f"_reward_{name}") for name in self.reward_scales]
        self.episode_sums = {
            name: torch.zeros(self.num_envs, dtype=torch.float, device=self.device) for name in self.reward_scales
        }

    # --------------------------------------------------------- observations
    def _noise_vector(self) -> torch.Tensor:
        """Uniform noise amplitude per policy observation entry (zero for the terms that carry none)."""
        n = self.cfg.observations.noise
        s = self.cfg.observations.scales
        vec = torch.zeros(self.num_obs, device=self.device)
        if not self.cfg.observations.add_noise:
            return vec
        lvl = self.cfg.observations.noise_level
        at = self.policy_obs_layout
        vec[at["ang_vel"]] = n.ang_vel * s.ang_vel * lvl
        vec[at["gravity"]] = n.gravity * lvl
        vec[at["joint_pos"]] = n.joint_pos * s.joint_pos * lvl
        vec[at["joint_vel"]] = n.joint_vel * s.joint_vel * lvl
        return vec

    def _compute_observations(self) -> None:
        st, s = self.state, self.cfg.observations.scales
        self.gravity_b[:] = quat_rotate_inverse(st.base_quat, self.gravity_w)
        ref_q = self.ref_joint_pos[self.ref_step]
        triggered = (self.episode_length_buf >= self.trigger_step).float().unsqueeze(-1)
        terms = {
            "ang_vel": st.base_ang_vel * s.ang_vel,
            "gravity": self.gravity_b,
            "joint_pos": (st.joint_pos - self.default_joint_pos) * s.joint_pos,
            "joint_vel": st.joint_vel * s.joint_vel,
            "actions": self.actions,
            "ref_joint_pos": (ref_q - self.default_joint_pos) * s.joint_pos,
            "trigger": triggered,
        }
        # New tensors every step, never written in place: rsl-rl's PPO.act keeps a reference to the observation it
        # acted on and copies it into its storage only after env.step; an in-place update would store the next
        # step's observation with this step's action (every run before session 11 trained so: the update saw
        # pi(a_t | o_t+1), a KL of 0.15-0.25 between the rollout's and the update's action distributions with no
        # parameter change, which pinned the adaptive learning rate at its 1e-5 floor).
        policy = torch.cat([terms[name] for name in self.policy_obs_layout], dim=-1)
        if self.cfg.observations.add_noise:
            noise = torch.rand(policy.shape, generator=self._torch_gen, device=self.device) * 2 - 1
            policy = policy + noise * self.obs_noise
        base_lin_vel_b = quat_rotate_inverse(st.base_quat, st.base_lin_vel)
        pos_err = self.ref_base_pos[self.ref_step] + self.env_origins - st.base_pos
        phase = (self.ref_step.float() / max(self.ref_len - 1, 1)).unsqueeze(-1)
        terms = {
            "lin_vel": base_lin_vel_b * s.lin_vel,
            "height": st.base_pos[:, 2:3] - self.env_origins[:, 2:3],
            "base_pos_error": pos_err,
            "phase": phase,
            "friction": self.friction.unsqueeze(-1),
            "foot_contact": st.foot_contact.float(),
        }
        if self.cfg.observations.critic_footholds:
            terms["foothold_offset"] = (st.foot_pos[..., :2] - self._foothold_targets()).flatten(1)
            terms["foothold_height"] = self.foothold_height
        privileged = torch.cat([terms[name] for name in self.privileged_obs_layout], dim=-1)
        self._obs = self._pack_observations(policy, privileged)

    def _pack_observations(self, policy: torch.Tensor, privileged: torch.Tensor) -> Observations:
        """The two observation sets in the form this env returns (a TensorDict for rsl-rl, else a plain dict)."""
        obs = {"policy": policy, "privileged": privileged}
        if not self._tensordict_obs:
            return obs
        from tensordict import TensorDict

        return TensorDict(obs, batch_size=[self.num_envs], device=self.device)

    def get_observations(self) -> Observations:
        return self._obs

    # ------------------------------------------------------------------ step
    def step(self, actions: torch.Tensor) -> tuple[Observations, torch.Tensor, torch.Tensor, dict]:
        clip = self.cfg.control.clip_actions
        self.actions[:] = torch.clamp(actions.to(self.device), -clip, clip)
        if self.cfg.domain_rand.foot_pull_prob > 0:
            self._apply_foot_pull()
        self.sim.step(self._joint_targets())
        self.episode_length_buf += 1
        self._update_ref_step()
        if self.cfg.rewards.relaxation_from == "contact":  # the only reader of landed_buf
            self._update_landed()
        self._check_termination()
        self._compute_reward()
        self.extras["time_outs"] = self.time_out_buf.clone()
        if self.sync_free:
            self._reset_where(self.reset_buf)
        else:
            env_ids = self.reset_buf.nonzero(as_tuple=False).flatten()  # the one host sync of the CPU path
            if len(env_ids) > 0:
                self._reset_idx(env_ids)
        self._compute_observations()
        self.last_last_actions[:] = self.last_actions
        self.last_actions[:] = self.actions
        return self._obs, self.rew_buf, self.reset_buf, self.extras

    def _draw_foot_pull(self, k: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One episode's foot pull for ``k`` worlds: stiffness (k,) (0 where this episode has none), foot (k,) and
        the anchor's offset from the spawn (k, 3): x along the jump, a random side, a fixed height."""
        dr, gen, dev = self.cfg.domain_rand, self._torch_gen, self.device

        def uniform(lo_hi: list[float]) -> torch.Tensor:
            return lo_hi[0] + (lo_hi[1] - lo_hi[0]) * torch.rand(k, generator=gen, device=dev)

        on = torch.rand(k, generator=gen, device=dev) < dr.foot_pull_prob
        stiffness = torch.where(on, uniform(dr.foot_pull_stiffness), torch.zeros(k, device=dev))
        foot = torch.randint(0, len(LEGS), (k,), generator=gen, device=dev)
        side = torch.where(torch.rand(k, generator=gen, device=dev) < 0.5, -1.0, 1.0)
        anchor = torch.stack([uniform(dr.foot_pull_anchor_x), side * uniform(dr.foot_pull_anchor_side),
                              torch.full((k,), float(dr.foot_pull_anchor_height), device=dev)], dim=-1)
        return stiffness, foot, anchor

    def _apply_foot_pull(self) -> None:
        """The foot pull's spring force from the feet where this step starts, held over its physics substeps (the
        evaluation's band is applied the same way): k * max(0, L - L0) toward the anchor, on the drawn foot only."""
        rows = torch.arange(self.num_envs, device=self.device)
        force = spring_pull(self.state.foot_pos[rows, self.pull_foot], self.pull_anchor, self.pull_stiffness[:, None],
                            self.cfg.domain_rand.foot_pull_rest_length)
        no_torque = torch.zeros_like(force)
        for i, body in enumerate(self._foot_bodies):
            on_foot = (self.pull_foot == i).unsqueeze(-1)
            self.sim.set_external_wrench(body, torch.cat([torch.where(on_foot, force, no_torque), no_torque], -1))

    def _joint_targets(self) -> torch.Tensor:
        """PD targets: the scaled actions around ``action_offset()`` (N, 12), or around ``substep_offsets()``
        (N, decimation, 12: one target per physics substep) with ``control.reference_sampling = "physics_rate"``."""
        scaled = self.cfg.control.action_scale * self.actions
        if self.cfg.control.landing_reflex.gain:
            self.reflex_offset = self.landing_reflex()
            scaled = scaled + self.reflex_offset
        if self.cfg.control.action_offset == "reference" and self.cfg.control.reference_sampling == "physics_rate":
            return self.substep_offsets() + scaled.unsqueeze(1)
        return self.action_offset() + scaled

    def landing_reflex(self) -> torch.Tensor:
        """The tilt reflex's joint offsets (N, 12; ``control.landing_reflex``): zero before the planned touch-down
        and, unless ``retract`` is set, for legs the tilt raises (their tilt weighs the pitch by
        ``retract_pitch_weight``). Computed from the state at the start of the step, as
        the policy's action."""
        c = self.cfg.control.landing_reflex
        rpy = quat_to_euler_xyz(self.state.base_quat)
        plan_pitch = quat_to_euler_xyz(self.ref_base_quat[self.ref_step])[:, 1]
        rate = self.state.base_ang_vel
        roll = rpy[:, 0] + c.lead * rate[:, 0]
        pitch = (rpy[:, 1] - plan_pitch) + c.lead * rate[:, 1]
        # how far each hip corner drops (unit lever arms): +y roll lifts the left side, +pitch lowers the nose
        def corner_drop(pitch_weight: float) -> torch.Tensor:
            return -(self._corner_sign[:, 1] * roll[:, None] - pitch_weight * self._corner_sign[:, 0] * pitch[:, None])

        rpw = c.pitch_weight if c.retract_pitch_weight is None else c.retract_pitch_weight
        ext = c.gain * (torch.clamp(corner_drop(c.pitch_weight), min=0.0)
                        - c.retract * torch.clamp(-corner_drop(rpw), min=0.0))
        ext = ext * self._after_planned_touchdown().unsqueeze(1)
        out = torch.zeros(self.num_envs, 4, 3, device=self.device)
        out[:, :, 1] = -0.5 * ext  # thigh back
        out[:, :, 2] = ext  # calf straighter
        return out.reshape(self.num_envs, self.num_actions)

    def joint_setpoint(self) -> torch.Tensor:
        """The joint angles the PD steered to over the last step (N, 12): the scaled action around the homing posture,
        or around the plan at the end of the step in residual mode, without the feedforward's torque term (which
        ``action_offset`` folds into the PD target as an angle). What a tracking figure compares with the measured
        and the planned angles."""
        scaled = self.cfg.control.action_scale * self.actions
        if self.cfg.control.landing_reflex.gain:
            scaled = scaled + self.reflex_offset
        if self.cfg.control.action_offset != "reference":
            return self.default_joint_pos + scaled
        end = torch.clamp(self.episode_length_buf - self.trigger_step, 0, self.ref_len - 1)
        return self.ref_joint_pos[end] + scaled

    def substep_offsets(self) -> torch.Tensor:
        """Per-substep PD targets of a zero action (N, decimation, 12): q*(t_i) + (tau*_i + kd qd*_i) / kp with the
        interval-mean torque and speed of each physics substep i of this policy step (``physics_rate`` sampling)."""
        c = self.cfg.control
        clock = (self.episode_length_buf - self.trigger_step).unsqueeze(1)  # policy steps since the trigger
        idx = torch.clamp(clock * self.cfg.sim.decimation + self.sub_offsets + 1, 0, self.sub_joint_pos.shape[0] - 1)
        offset = self.sub_joint_pos[idx]
        if c.feedforward:
            offset = offset + (self.sub_joint_tau[idx] + c.kd * self.sub_joint_vel[idx]) / c.kp
        return offset

    def action_offset(self) -> torch.Tensor:
        """The PD target of a zero action: the homing posture, or the plan at the end of this step (residual
        mode), plus its torque and speed feedforward if enabled. With ``physics_rate`` sampling the PD gets
        ``substep_offsets()`` instead; this returns its last substep (the one ending the step)."""
        c = self.cfg.control
        if c.action_offset != "reference":
            return self.default_joint_pos.expand(self.num_envs, self.num_actions)
        if c.reference_sampling == "physics_rate":
            return self.substep_offsets()[:, -1]
        nxt = torch.clamp(self.episode_length_buf + 1 - self.trigger_step, 0, self.ref_len - 1)
        offset = self.ref_joint_pos[nxt]
        if c.feedforward:
            offset = offset + (self.ref_joint_tau[nxt] + c.kd * self.ref_joint_vel_ff[nxt]) / c.kp
        return offset

    def _update_ref_step(self) -> None:
        """Reference clock: 0 until the trigger, then one reference sample per policy step (clamped at the end)."""
        self.ref_step[:] = torch.clamp(self.episode_length_buf - self.trigger_step, 0, self.ref_len - 1)

    def _update_landed(self) -> None:
        """Latch ``landed_buf`` at the first foot contact after the middle of the planned flight (the landing the
        robot makes, which may come before or after the planned touch-down)."""
        airborne_phase = (self.ref_step >= self.mid_flight_step) & (self.episode_length_buf > self.trigger_step)
        self.landed_buf |= airborne_phase & self.state.foot_contact.bool().any(dim=-1)

    def _check_termination(self) -> None:
        st = self.state
        finite = torch.isfinite(st.qpos).all(dim=-1) & torch.isfinite(st.qvel).all(dim=-1)
        self.nan_buf[:] = ~finite | st.diverged  # NaN, or MuJoCo's own reset of a blown-up world
        collided = st.trunk_contact.bool() if self.cfg.termination.base_collision else torch.zeros_like(self.reset_buf)
        self.time_out_buf[:] = self.episode_length_buf >= self.max_episode_length
        if self.cfg.termination.end_after_landing > 0:
            self.settled_buf[:] = self.settled_after_landing()
            self.time_out_buf |= self.settled_buf
        self.collision_buf[:] = collided
        self.reset_buf[:] = collided | self.time_out_buf | self.nan_buf
        max_err = self.cfg.termination.max_base_pos_error
        if max_err > 0:
            err = torch.linalg.norm(self.ref_base_pos[self.ref_step] + self.env_origins - st.base_pos, dim=-1)
            in_window = (self.episode_length_buf > self.trigger_step) & (self.ref_step <= self.tracking_window_step)
            self.tracking_lost_buf[:] = (err > max_err) & in_window & ~self.reset_buf
            self.reset_buf |= self.tracking_lost_buf
        if self.cfg.termination.max_tilt > 0:
            tilted = self.tilted()
            self.fall_buf[:] = tilted & ~collided & ~self.reset_buf
            self.reset_buf |= tilted
        if getattr(self.cfg.termination, "early_takeoff", 0.0) > 0:
            self.early_takeoff_buf[:] = self.hopped_before_takeoff() & ~self.reset_buf
            self.reset_buf |= self.early_takeoff_buf
        if not self.cfg.env.send_timeouts:
            self.time_out_buf.zero_()

    def hopped_before_takeoff(self) -> torch.Tensor:
        """Worlds that have had ``termination.early_takeoff_feet`` feet (default all four) off the ground for
        ``termination.early_takeoff`` seconds while the plan is in stance and at least that long before its
        take-off. Counts the steps in ``stance_air_steps``, so it is called once per env step (only while the option
        is on)."""
        steps = max(1, int(round(self.cfg.termination.early_takeoff / self.step_dt)))
        stance = self.ref_step < self.takeoff_step - steps
        lifted = (~self.state.foot_contact.bool()).sum(dim=-1)
        airborne = lifted >= int(getattr(self.cfg.termination, "early_takeoff_feet", 4))
        self.stance_air_steps[:] = torch.where(stance & airborne, self.stance_air_steps + 1, 0)
        return self.stance_air_steps >= steps

    def settled_after_landing(self) -> torch.Tensor:
        """Worlds ``termination.end_after_landing`` or longer past the planned touch-down that stand still upright
        on all feet (the settled thresholds of ``termination``): their episode has nothing left to teach."""
        t = self.cfg.termination
        clock = self.episode_length_buf - self.trigger_step  # steps since the trigger (ref_step stops at the plan's end)
        after = clock >= self.touchdown_step + int(round(t.end_after_landing / self.step_dt))
        still = torch.linalg.norm(self.state.base_lin_vel, dim=-1) < t.settled_speed
        upright = ~self.tilted(t.settled_tilt)
        return after & still & upright & self.state.foot_contact.bool().all(dim=-1)

    def advantage_mask(self, observations: Any, name: str) -> torch.Tensor:
        """1 where PPO's advantage of a stored sample counts, 0 where it is dropped (``train.runner.advantage_mask``),
        read from the critic's observations (``observations["privileged"]``, any leading shape). ``before_takeoff``
        drops the samples taken before the planned take-off: the standing wait and the stance (the reference
        clock's phase below the take-off's), so a fine-tune on rough ground leaves the flat take-off it was given."""
        if name != "before_takeoff":
            raise ValueError(f"train.runner.advantage_mask: unknown mask '{name}' (known: before_takeoff)")
        phase = observations["privileged"][..., self.privileged_obs_layout["phase"].start]
        takeoff = self.takeoff_step / max(self.ref_len - 1, 1)
        return (phase >= takeoff - 1e-6).float()

    def tilted(self, limit: float | None = None) -> torch.Tensor:
        """Worlds whose |roll| or |pitch| exceeds ``limit`` (default: ``termination.max_tilt``)."""
        limit = self.cfg.termination.max_tilt if limit is None else limit
        euler = quat_to_euler_xyz(self.state.base_quat)
        return (euler[:, :2].abs() > limit).any(dim=-1)

    def _compute_reward(self) -> None:
        self.rew_buf.zero_()
        for name, fn in zip(self.reward_scales, self.reward_functions, strict=True):
            term = fn() * self.reward_scales[name]
            term = torch.nan_to_num(term, nan=0.0, posinf=0.0, neginf=0.0)
            self.rew_buf += term
            self.episode_sums[name] += term

    # ----------------------------------------------------------------- reset
    def reset(self) -> tuple[Observations, dict]:
        """Reset every world (rsl-rl never calls this; play and evaluation do)."""
        self._reset_idx(torch.arange(self.num_envs, device=self.device), log=False)
        self._compute_observations()
        return self._obs, self.extras

    def _reset_idx(self, env_ids: torch.Tensor, log: bool = True) -> None:
        if log:
            self._log_episodes(env_ids)
        k = len(env_ids)
        if log and self._curriculum:
            self._update_terrain_levels(env_ids)
        if self.cfg.terrain.redraw_spawn and not self.terrain.is_flat:  # a new landing every episode
            spawn = self.terrain.spawn_points(k, self._rng, self._levels_np(env_ids))
            self.env_origins[env_ids] = torch.as_tensor(spawn, dtype=torch.float, device=self.device)
        if self.cfg.observations.critic_footholds:
            self._update_foothold_height(env_ids)
        qpos = torch.zeros(k, self.nq, device=self.device)
        qpos[:, :3] = self.env_origins[env_ids]
        qpos[:, 2] += self.home_base_height
        qpos[:, 3] = 1.0
        noise = self.cfg.init_state.joint_noise
        jitter = (torch.rand(k, self.num_actions, generator=self._torch_gen, device=self.device) * 2 - 1) * noise
        qpos[:, 7:] = self.default_joint_pos + jitter
        qvel = torch.zeros(k, self.nv, device=self.device)
        if self.cfg.domain_rand.randomize_friction:
            bank = torch.randint(0, len(self.frictions), (k,), generator=self._torch_gen, device=self.device)
            self.sim.set_model_index(env_ids, bank)
            self.friction[env_ids] = torch.as_tensor(self.frictions, dtype=torch.float, device=self.device)[bank]
        self.sim.reset(env_ids, qpos, qvel)
        lo, hi = (int(round(t / self.step_dt)) for t in self.cfg.trigger.time_range)
        if self.cfg.domain_rand.trigger_jitter and hi > lo:
            trig = torch.randint(lo, hi + 1, (k,), generator=self._torch_gen, device=self.device)
        else:
            trig = torch.full((k,), lo, dtype=torch.long, device=self.device)
        self.trigger_step[env_ids] = trig
        if self.cfg.domain_rand.foot_pull_prob > 0:
            stiffness, foot, anchor = self._draw_foot_pull(k)
            self.pull_stiffness[env_ids], self.pull_foot[env_ids] = stiffness, foot
            self.pull_anchor[env_ids] = self.env_origins[env_ids] + anchor
        self.episode_length_buf[env_ids] = 0
        self.landed_buf[env_ids] = False
        self.ref_step[env_ids] = 0
        p_rsi, p_land = self.cfg.init_state.reference_init_prob, self.cfg.init_state.landing_init_prob
        if p_rsi > 0 or p_land > 0:
            self._reference_init(env_ids, qpos, p_rsi, p_land)
        self.actions[env_ids] = 0.0
        self.last_actions[env_ids] = 0.0
        self.last_last_actions[env_ids] = 0.0

    def _reset_where(self, mask: torch.Tensor) -> None:
        """``_reset_idx`` over all worlds with ``mask`` (N,) saying which ended: every draw is made for every world
        and applied with ``torch.where``, and the backend takes the mask (``reset_where``), so nothing is read on
        the host. It computes what ``_reset_idx`` does (tests/test_jump_env.py: identical states, observations,
        rewards and episode logs where no draw is involved); its random draws are other samples from the same
        distributions, and the spawns come from :class:`~legged_jump.sim.device_terrain.DeviceTerrain`. One
        backend reset carries both the standing and the reference starts. The episode log before the first
        world ever ended holds zeros where the index path logs nothing."""
        n, dev, gen = self.num_envs, self.device, self._torch_gen
        rows = mask.unsqueeze(-1)
        self._log_episodes_where(mask)
        if self._curriculum:
            self._update_terrain_levels_where(mask)
        if self.cfg.terrain.redraw_spawn and not self.terrain.is_flat:
            levels = self.terrain_level if self._curriculum else None
            spawn = self._dev_terrain.spawn_points(n, gen, levels).to(torch.float)
            self.env_origins[:] = torch.where(rows, spawn, self.env_origins)
        if self.cfg.observations.critic_footholds:
            self.foothold_height[:] = torch.where(rows, self._foothold_height_all(), self.foothold_height)
        qpos = torch.zeros(n, self.nq, device=dev)
        qpos[:, :3] = self.env_origins
        qpos[:, 2] += self.home_base_height
        qpos[:, 3] = 1.0
        noise = self.cfg.init_state.joint_noise
        jitter = (torch.rand(n, self.num_actions, generator=gen, device=dev) * 2 - 1) * noise
        qpos[:, 7:] = self.default_joint_pos + jitter
        qvel = torch.zeros(n, self.nv, device=dev)
        if self.cfg.domain_rand.randomize_friction:
            bank = torch.randint(0, len(self.frictions), (n,), generator=gen, device=dev)
            self.sim.set_model_index_where(mask, bank)
            if self._friction_table is None:  # once: a host-to-device copy waits for the device on a GPU
                self._friction_table = torch.as_tensor(self.frictions, dtype=torch.float, device=dev)
            self.friction[:] = torch.where(mask, self._friction_table[bank], self.friction)
        lo, hi = (int(round(t / self.step_dt)) for t in self.cfg.trigger.time_range)
        if self.cfg.domain_rand.trigger_jitter and hi > lo:
            trig = torch.randint(lo, hi + 1, (n,), generator=gen, device=dev)
        else:
            trig = torch.full((n,), lo, dtype=torch.long, device=dev)
        self.trigger_step[:] = torch.where(mask, trig, self.trigger_step)
        if self.cfg.domain_rand.foot_pull_prob > 0:
            stiffness, foot, anchor = self._draw_foot_pull(n)
            self.pull_stiffness[:] = torch.where(mask, stiffness, self.pull_stiffness)
            self.pull_foot[:] = torch.where(mask, foot, self.pull_foot)
            self.pull_anchor[:] = torch.where(rows, self.env_origins + anchor, self.pull_anchor)
        self.episode_length_buf.masked_fill_(mask, 0)
        self.landed_buf.masked_fill_(mask, False)
        self.ref_step.masked_fill_(mask, 0)
        p_rsi, p_land = self.cfg.init_state.reference_init_prob, self.cfg.init_state.landing_init_prob
        if p_rsi > 0 or p_land > 0:
            qpos, qvel = self._reference_init_where(mask, qpos, qvel, p_rsi, p_land)
        self.sim.reset_where(mask, qpos, qvel)
        for buf in (self.actions, self.last_actions, self.last_last_actions):
            buf.masked_fill_(rows, 0.0)

    @property
    def _dev_terrain(self):
        """The terrain's height and spawn queries on the env's device (built once)."""
        if self._device_terrain is None:
            from legged_jump.sim.device_terrain import DeviceTerrain

            self._device_terrain = DeviceTerrain(self.terrain, self.device)
        return self._device_terrain

    def _foothold_height_all(self) -> torch.Tensor:
        """``_update_foothold_height``'s ground under the planned footholds minus the spawn, for every world, on the
        device (the same float32 sums, the same float64 height query)."""
        feet = self.env_origins[:, None, :2] + self.ref_touchdown_feet_xy[None]
        height = self._dev_terrain.height_at(feet) - self.env_origins[:, None, 2].double()
        return height.to(torch.float)

    def _update_terrain_levels_where(self, mask: torch.Tensor) -> None:
        """``_update_terrain_levels`` on the worlds of ``mask``: the wrapped ones' random band drawn for all worlds."""
        top = self.terrain.num_levels - 1
        lv = self.terrain_level
        up = (self.episode_length_buf >= self.max_episode_length) | self.settled_buf
        new = torch.where(up, lv + 1, lv - 1)
        drawn = torch.randint(0, top + 1, (self.num_envs,), generator=self._torch_gen, device=self.device)
        new = torch.clamp(torch.where(new > top, drawn, new), 0, top)
        self.terrain_level[:] = torch.where(mask, new, lv)

    def _reference_init_where(self, mask: torch.Tensor, qpos: torch.Tensor, qvel: torch.Tensor, prob: float,
                              landing_prob: float) -> tuple[torch.Tensor, torch.Tensor]:
        """``_reference_init`` on the worlds of ``mask``: the start states (qpos, qvel) with the chosen worlds moved
        onto the plan, for the one backend reset that follows."""
        n, dev, gen = self.num_envs, self.device, self._torch_gen
        u = torch.rand(n, generator=gen, device=dev)
        chosen = mask & (u < landing_prob + (1.0 - landing_prob) * prob)
        k = torch.randint(1, max(self.touchdown_step, 2), (n,), generator=gen, device=dev)
        if landing_prob > 0:
            lo, hi = (int(round(w / self.step_dt)) for w in self.cfg.init_state.landing_init_window)
            k_lo, k_hi = max(self.touchdown_step - hi, 1), max(self.touchdown_step - lo, 1)
            late = torch.randint(k_lo, k_hi + 1, (n,), generator=gen, device=dev)
            k = torch.where(u < landing_prob, late, k)
        q = qpos.clone()
        q[:, :3] = self.env_origins + self.ref_base_pos[k]
        q[:, 3:7] = self.ref_base_quat[k]
        q[:, 7:] = self.ref_joint_pos[k]
        v = torch.zeros_like(qvel)
        v[:, :3] = self.ref_base_vel[k]
        v[:, 6:] = self.ref_joint_vel[k]
        rows = chosen.unsqueeze(-1)
        self.trigger_step[:] = torch.where(chosen, -k, self.trigger_step)
        self.ref_step[:] = torch.where(chosen, k, self.ref_step)
        return torch.where(rows, q, qpos), torch.where(rows, v, qvel)

    def _log_episodes_where(self, mask: torch.Tensor) -> None:
        """``_log_episodes`` on the worlds of ``mask``: masked means, and the previous values kept when no world
        ended (as the index path leaves its last log in place). A new dict every step: rsl-rl's logger keeps a
        reference to each step's."""
        count = mask.sum()
        ended = count > 0
        denom = count.clamp(min=1).float()
        prev = self.extras.get("episode", {})

        def mean(x: torch.Tensor) -> torch.Tensor:  # where, not a product: a diverged world's NaN stays out
            return torch.sum(torch.where(mask, x, 0.0)) / denom

        def keep(name: str, value: torch.Tensor) -> torch.Tensor:
            old = prev.get(name)
            return torch.where(ended, value, old if isinstance(old, torch.Tensor) else torch.zeros_like(value))

        ep: dict[str, torch.Tensor] = {}
        for name, total in self.episode_sums.items():
            ep[f"rew_{name}"] = keep(f"rew_{name}", mean(total) / self.cfg.env.episode_length_s)
            total.masked_fill_(mask, 0.0)
        ep["jump_distance"] = keep("jump_distance", mean(self.state.base_pos[:, 0] - self.env_origins[:, 0]))
        ep["base_collision_rate"] = keep("base_collision_rate", mean(self.state.trunk_contact.float()))
        ep["fall_rate"] = keep("fall_rate", mean(self.fall_buf.float()))
        ep["early_takeoff_rate"] = keep("early_takeoff_rate", mean(self.early_takeoff_buf.float()))
        ep["tracking_lost_rate"] = keep("tracking_lost_rate", mean(self.tracking_lost_buf.float()))
        ep["settled_rate"] = keep("settled_rate", mean(self.settled_buf.float()))
        if self._curriculum:
            ep["terrain_level"] = keep("terrain_level", torch.mean(self.terrain_level.float()))
        ep["nan_resets"] = keep("nan_resets", torch.sum((self.nan_buf & mask).float()))
        self.extras["episode"] = ep

    def _foothold_targets(self) -> torch.Tensor:
        """Each world's planned touch-down footholds in the world frame, xy (N, feet, 2)."""
        return self.ref_touchdown_feet_xy.unsqueeze(0) + self.env_origins[:, None, :2]

    def _update_foothold_height(self, env_ids: torch.Tensor) -> None:
        """The ground under each planned foothold of ``env_ids`` relative to its spawn (the terrain's own query)."""
        origins = self.env_origins[env_ids].cpu().numpy()
        feet = origins[:, None, :2] + self.ref_touchdown_feet_xy.cpu().numpy()[None]
        height = self.terrain.height_at(feet) - origins[:, None, 2]
        self.foothold_height[env_ids] = torch.as_tensor(height, dtype=torch.float, device=self.device)

    @property
    def _curriculum(self) -> bool:
        return bool(self.cfg.terrain.curriculum) and not self.terrain.is_flat and self.terrain.num_levels > 1

    def _levels_np(self, env_ids: torch.Tensor) -> np.ndarray | None:
        """The curriculum bands of ``env_ids`` for the terrain's spawn draw (None without the curriculum)."""
        return self.terrain_level[env_ids].cpu().numpy() if self._curriculum else None

    def _update_terrain_levels(self, env_ids: torch.Tensor) -> None:
        """legged_gym's rule on the episodes ending now: up one band after a time-out (it landed and stood), down one
        after any other end (a fall, a trunk contact, a jump far off the plan); from the top band to a random one."""
        top = self.terrain.num_levels - 1
        lv = self.terrain_level[env_ids]
        up = (self.episode_length_buf[env_ids] >= self.max_episode_length) | self.settled_buf[env_ids]
        lv = torch.where(up, lv + 1, lv - 1)
        wrapped = lv > top
        if wrapped.any():
            lv[wrapped] = torch.randint(0, top + 1, (int(wrapped.sum()),), generator=self._torch_gen, device=self.device)
        self.terrain_level[env_ids] = torch.clamp(lv, 0, top)

    def _reference_init(self, env_ids: torch.Tensor, qpos: torch.Tensor, prob: float, landing_prob: float = 0.0) -> None:
        """Move a random subset of ``env_ids`` to a random planned state before touch-down, already triggered: a
        share ``landing_prob`` into the flight (``init_state.landing_init_window`` before the planned touch-down),
        a share ``prob`` of the others anywhere from the first step on."""
        u = torch.rand(len(env_ids), generator=self._torch_gen, device=self.device)
        chosen = u < landing_prob + (1.0 - landing_prob) * prob
        if not chosen.any():
            return
        ids = env_ids[chosen]
        k = torch.randint(1, max(self.touchdown_step, 2), (len(ids),), generator=self._torch_gen, device=self.device)
        if landing_prob > 0:
            lo, hi = (int(round(w / self.step_dt)) for w in self.cfg.init_state.landing_init_window)
            k_lo, k_hi = max(self.touchdown_step - hi, 1), max(self.touchdown_step - lo, 1)
            late = torch.randint(k_lo, k_hi + 1, (len(ids),), generator=self._torch_gen, device=self.device)
            k = torch.where(u[chosen] < landing_prob, late, k)
        q = qpos[chosen]
        q[:, :3] = self.env_origins[ids] + self.ref_base_pos[k]
        q[:, 3:7] = self.ref_base_quat[k]
        q[:, 7:] = self.ref_joint_pos[k]
        v = torch.zeros(len(ids), self.nv, device=self.device)
        v[:, :3] = self.ref_base_vel[k]  # free joint: world-frame linear velocity; the plan keeps attitude fixed
        v[:, 6:] = self.ref_joint_vel[k]
        self.sim.reset(ids, q, v)
        self.trigger_step[ids] = -k  # the reference clock then reads k at episode step 0
        self.ref_step[ids] = k

    def _log_episodes(self, env_ids: torch.Tensor) -> None:
        ep: dict[str, torch.Tensor] = {}
        for name, total in self.episode_sums.items():
            ep[f"rew_{name}"] = torch.mean(total[env_ids]) / self.cfg.env.episode_length_s
            total[env_ids] = 0.0
        dist = self.state.base_pos[env_ids, 0] - self.env_origins[env_ids, 0]
        ep["jump_distance"] = torch.mean(dist)
        ep["base_collision_rate"] = torch.mean(self.state.trunk_contact[env_ids].float())
        ep["fall_rate"] = torch.mean(self.fall_buf[env_ids].float())  # ended by tilt, trunk clear
        ep["early_takeoff_rate"] = torch.mean(self.early_takeoff_buf[env_ids].float())  # ended by a hop before the jump
        ep["tracking_lost_rate"] = torch.mean(self.tracking_lost_buf[env_ids].float())  # ended off the plan
        ep["settled_rate"] = torch.mean(self.settled_buf[env_ids].float())  # ended early, landed and settled
        if self._curriculum:
            ep["terrain_level"] = torch.mean(self.terrain_level.float())
        ep["nan_resets"] = torch.sum(self.nan_buf[env_ids].float())  # diverged worlds (NaN or MuJoCo's auto-reset)
        self.extras["episode"] = ep

    # --------------------------------------------------------------- rewards
    def _after_planned_touchdown(self) -> torch.Tensor:
        """(N,) bool: the world's jump is triggered and its plan is past the planned touch-down (the landing phase
        the relaxation and the landing terms count from)."""
        return (self.ref_step >= self.touchdown_step) & (self.episode_length_buf >= self.trigger_step)

    def _joint_sigma(self) -> torch.Tensor:
        """sigma of the joint tracking term: relaxed from the planned touch-down step on, if enabled."""
        sig = self.cfg.rewards.sigmas
        if self.cfg.rewards.relaxation_from == "contact":
            landing = self.landed_buf & (self.episode_length_buf >= self.trigger_step)
        else:
            landing = self._after_planned_touchdown()
        if not self.cfg.rewards.relaxation:
            landing = torch.zeros_like(landing)
        return torch.where(landing, sig.joint_pos_landing, sig.joint_pos)

    def _tracking(self, err: torch.Tensor, sigma: float | torch.Tensor) -> torch.Tensor:
        """The tracking kernel exp(-||err / sigma||^2) (or legged_gym's exp(-||err||^2 / sigma)), per world."""
        sq = torch.sum(torch.square(err), dim=-1)
        if self.cfg.rewards.tracking_form == "legged_gym":
            return torch.exp(-sq / sigma)
        return torch.exp(-sq / (sigma * sigma))

    def _reward_base_pos(self) -> torch.Tensor:
        err = self.ref_base_pos[self.ref_step] + self.env_origins - self.state.base_pos
        return self._tracking(err, self.cfg.rewards.sigmas.base_pos)

    def _reward_base_rot(self) -> torch.Tensor:
        err = quat_error(self.ref_base_quat[self.ref_step], self.state.base_quat)
        return self._tracking(err, self.cfg.rewards.sigmas.base_rot)

    def _reward_base_rot_landing(self) -> torch.Tensor:
        """The trunk orientation against the plan after the planned touch-down, with the wide kernel
        ``sigmas.base_rot_landing``: ``base_rot``'s 0.01 rad kernel is 0 for any trunk tilted by a plank under one
        side, so without it nothing but the fall says which of two failing landings tipped less."""
        landing = self._after_planned_touchdown()
        err = quat_error(self.ref_base_quat[self.ref_step], self.state.base_quat)
        return landing.float() * self._tracking(err, self.cfg.rewards.sigmas.base_rot_landing)

    def _reward_joint_pos(self) -> torch.Tensor:
        err = self.ref_joint_pos[self.ref_step] - self.state.joint_pos
        return self._tracking(err, self._joint_sigma())

    def _reward_action_rate(self) -> torch.Tensor:
        return torch.sum(torch.square(self.actions - self.last_actions), dim=-1)

    def _reward_action_smoothness(self) -> torch.Tensor:
        return torch.sum(torch.square(self.actions - 2 * self.last_actions + self.last_last_actions), dim=-1)

    def _reward_joint_power(self) -> torch.Tensor:
        return torch.sum(torch.abs(self.state.joint_torque * self.state.joint_vel), dim=-1)

    def _reward_joint_torque(self) -> torch.Tensor:
        return torch.sum(torch.square(self.state.joint_torque), dim=-1)

    def _reward_ang_vel_xy(self) -> torch.Tensor:
        """Roll and pitch rate of the trunk (body frame), squared: the plan keeps the attitude fixed, and a landing
        that tips over the front feet starts as a pitch rate long before the orientation kernel notices."""
        return torch.sum(torch.square(self.state.base_ang_vel[:, :2]), dim=-1)

    def _reward_base_collision(self) -> torch.Tensor:
        return self.state.trunk_contact.float()

    def _reward_fall(self) -> torch.Tensor:
        """1 on the step an episode ends by tilt (``termination.max_tilt``) with the trunk clear of the ground."""
        return self.fall_buf.float()

    def _reward_early_takeoff(self) -> torch.Tensor:
        """1 on the step an episode ends by ``termination.early_takeoff`` (a hop before the planned take-off)."""
        return self.early_takeoff_buf.float()

    def _reward_tracking_lost(self) -> torch.Tensor:
        """1 on the step an episode ends by ``termination.max_base_pos_error`` (the trunk that far off the plan).
        Why: it was the one failure end without a term of its own, unpriced while a fall costs ``fall``. Session 14
        suspected it of paying for jumps cut short; the measured cause of that decline was the stance's own gradient
        (docs/training.md), so the term stays off in every task."""
        return self.tracking_lost_buf.float()

    def _reward_stance_contact(self) -> torch.Tensor:
        """Before the planned take-off: the share of the feet the plan has on the ground that are in the air. Why:
        nothing else in the table says the stance is a stance, and with PPO's learning rate free to adapt (session 12)
        both rough chains learnt within 40 iterations to hop all four feet off the ground for 40-80 ms right after the
        trigger, then jump; the evaluation reads that hop as the take-off and the landing as not settled in time."""
        planned = (self.ref_contact[self.ref_step] > 0.5) & (self.ref_step < self.takeoff_step)[:, None]
        return (planned & ~self.state.foot_contact.bool()).float().mean(dim=-1)

    def _reward_stance_slip(self) -> torch.Tensor:
        """Before the planned take-off: the mean over the feet of each foot's horizontal distance (m) from its spot
        in the planned stance. Why: the plan's feet do not move until take-off, but nothing in the table says so;
        on the carried-stance plan (session 13) both rough chains learnt within 75-150 iterations to lift the hind feet
        and set them up to 10 cm further back in the crouch, which flat ground forgives and the grid's 10 cm start
        platform (8 cm behind the hind feet) does not: the hind feet stepped off it and the jump fell short."""
        stance = (self.ref_step < self.takeoff_step).float()
        spots = self.ref_stance_feet_xy.unsqueeze(0) + self.env_origins[:, None, :2]
        return torch.linalg.vector_norm(self.state.foot_pos[..., :2] - spots, dim=-1).mean(dim=-1) * stance

    def _reward_feet_landing(self) -> torch.Tensor:
        """After the planned touch-down: feet in contact on their planned footholds (xy), mean over the feet."""
        landing = self._after_planned_touchdown()
        sq = torch.sum(torch.square(self.state.foot_pos[..., :2] - self._foothold_targets()), dim=-1)
        sigma = self.cfg.rewards.sigmas.feet_landing
        per_foot = torch.exp(-sq / (sigma * sigma)) * self.state.foot_contact.float()
        return per_foot.mean(dim=-1) * landing.float()
