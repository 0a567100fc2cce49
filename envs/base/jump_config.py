"""Base configuration of the jump task and of its PPO training (legged_gym style).

Every number a user may want to change lives here, in one place: the reward table (the paper's Table I),
the reference jump, the terrain, PD gains, noise and randomisation. A new jump is a subclass that changes
a few fields, for example::

    class A1JumpLongCfg(A1JumpFlatCfg):
        class reference(A1JumpFlatCfg.reference):
            distance = 1.0
"""

from __future__ import annotations

import copy
from dataclasses import replace

from legged_jump.planning.config import CostWeights, PlannerCfg
from legged_jump.task import PlannerRequest
from legged_jump.utils.config import BaseConfig


class JumpTaskCfg(BaseConfig):
    """The environment side: robot (``asset``), terrain, reference, observations, rewards."""

    _open_sections = ("rewards.scales",)  # a new reward term is a new key there (validate_config)

    class env:
        num_envs = 4096
        episode_length_s = 3.0  # paper: 3 s episodes
        send_timeouts = True  # report time-outs to PPO for value bootstrapping
        seed_terrain = 0

    class asset:
        """The robot. Its MJCF is the one source of its masses, inertia, geometry, joint limits, PD actuators and
        sensors; the env takes its sizes (joints, qpos, qvel) from the compiled model. A second robot is a new
        ``envs/<robot>/`` config that names its own file (with the same joint, site and sensor names)."""

        file = "resources/robots/a1/a1.xml"  # relative to the repository root, or absolute

    class sim:
        dt = 0.005  # physics step (s)
        decimation = 4  # physics steps per policy step -> 50 Hz policy
        nthread = 0  # rollout threads; 0 = one per available core
        backend = "mujoco"  # the batched physics backend (legged_jump.sim)
        # Contact model: "" / 0 keep the MJCF's (pyramidal cone, impratio 1). "elliptic" with impratio 10 holds a
        # loaded foot where the soft pyramidal cone lets it creep during the push (docs/benchmarks.md).
        cone = ""
        impratio = 0.0

    class control:
        kp = 20.0  # paper: Kp = 20 on every joint
        kd = 0.95  # paper: Kd 0.8 / 1.0 / 0.95 (baseline / ablation / proposed)
        action_scale = 0.25  # target = action_scale * action + default posture
        # What the action is an offset from. "default": the homing posture (the paper, legged_gym).
        # "reference": the plan's joint angles at the end of the step (a residual policy; not in the paper): an
        # untrained policy then replays the plan, which already leaves the ground, so learning starts from a jump.
        action_offset = "default"
        # With action_offset = "reference": feed the plan forward through the PD target,
        # q* + (tau* + kd qd*) / kp, so that the PD gives tau* + kp (q* - q) + kd (qd* - qd): the plan's
        # quasi-static joint torques tau* = -J^T f* (its ground forces; standing forces before the trigger and
        # after touch-down, none in flight) and its joint speeds. Kp 20 needs 1.5 rad of error for the launch's
        # 30 N m and Kd 0.8 brakes a 21 rad/s joint with 17 N m; without this the policy must learn both first.
        # The policy still only sets PD targets (not in the paper, which leaves all of it to the policy).
        feedforward = False
        # Which torques the feedforward carries. "quasi_static": the centroidal plan's -J^T f* at the foot centres
        # (leaves out the rotors' armature x qdd, the legs' inertia and the contact point: the open-loop replay of
        # the 0.8 m plan lifted off at 81 % of the planned speed). "inverse_dynamics": the reference's joint_tau,
        # mj_inverse on the MJCF along the plan with its forces at the real contact points (docs/training.md).
        feedforward_model = "quasi_static"
        # How the plan reaches the PD, which runs at every physics substep. "end_sample": each 20 ms step holds the
        # plan's sample at its end and a central-difference speed (starves the end of the push: 57 N fed in the last
        # interval before lift-off against a 239 N mean). "interval_mean": per 20 ms step the feedforward's mean
        # torque over the step (its impulse) and the step's mean speed. "physics_rate": every substep t_i gets
        # q*(t_i), (q*(t_i + dt) - q*(t_i)) / dt and the mean torque over [t_i, t_i + dt]; the action is still held
        # for the whole 20 ms step. The law a robot's 1 kHz loop runs is the last one at its own dt (docs/training.md).
        reference_sampling = "end_sample"
        clip_actions = 10.0

        class landing_reflex:
            """Beyond the paper: a tilt reflex added to the PD targets after the planned touch-down. Each leg whose
            hip corner the trunk's tilt lowers extends, ``gain`` rad per rad of tilt (calf straighter by that, thigh
            back by half of it); the tilt is roll and ``pitch_weight`` x the pitch away from the plan's, each led by
            ``lead`` s of its rate. Why: on a one-sided step the blind policy lets the low side fold (calf -1.8 ->
            -2.7 rad, PD error 0.8 rad at Kp 20) and never reacts; the correction that lands it (about 1 rad) is
            ~16 x PPO's exploration (std 0.25 x action_scale 0.25 rad), so PPO does not find it. The policy's
            action stays a residual on top; the IMU and the clock are all it needs on a robot. 0: off (the paper)."""

            gain = 0.0  # rad of leg extension per rad of tilt
            pitch_weight = 0.0  # 0: roll only
            lead = 0.1  # s
            # The raised legs flex by this fraction of what the lowered ones extend (calf more bent, thigh forward by
            # half). Why: on a one-sided 16 cm step extending the low side alone runs the low calves to -0.9 rad while
            # the high legs stay bent and lift off as the trunk rolls over them (docs/training.md, session 15). 0: the
            # low side only, as the policies trained before session 15.
            retract = 0.0
            # The pitch's weight in the raised legs' flexion (None: pitch_weight, the session 15 law). Why: flexing
            # the legs the pitch raises folds the front pair on a 16 cm front plank (s15_proposed it. 200, `front`
            # @ 16 cm, 10 trials: retract 0.5 0.30, 0.25 1.00, 0 1.00) while the roll's flexion is what lands the
            # one-sided planks (`right` / `left` @ 16 cm: 1.00 / 1.00 at 0.5, 0.00 / 0.00 at 0); 0 flexes for roll only.
            retract_pitch_weight = None

    class init_state:
        # The start (homing) posture: None = the robot's MJCF keyframe 'home' (its trunk height qpos[2] and joint
        # angles qpos[7:]), the one source; a value overrides it. The A1's keyframe is the paper's homing posture,
        # 0.27 m and [0, 0.896, -1.791] per leg, which runs recorded here before the keyframe was the source.
        base_height = None  # m: trunk origin above the ground at home (foot centres 0.25 below on the A1)
        default_joint_angles = None  # rad, MJCF order
        joint_noise = 0.02  # uniform +- rad on the start posture
        # Reference state initialisation (DeepMimic's RSI, not in the paper): this fraction of episodes starts
        # at a random point of the planned motion before touch-down, already triggered, in the planned pose
        # and velocity. It lets the policy practise flight and landing before it can take off well.
        reference_init_prob = 0.0
        # Landing-focused starts (not in the paper): this fraction of episodes starts in the planned flight, between
        # landing_init_window[1] and [0] seconds before the planned touch-down (drawn before, and apart from,
        # reference_init_prob). The landing is what the rough terrain changes; a standing start spends 1.2-1.9 s of
        # samples before it (trigger wait, push, flight).
        landing_init_prob = 0.0
        landing_init_window = [0.04, 0.3]

    class terrain:
        kind = "flat"  # "flat" | "discrete_obstacles"
        # How the obstacles are drawn (legged_jump.sim.Terrain.discrete_obstacles): "levels" as legged_gym builds
        # Table III (heights from {-h, -h/2, +h/2, +h}, sides and corners on a `grid` lattice, later blocks overwrite
        # earlier ones); "uniform": heights U[0, h] anywhere, the generator of the policies shipped before (use it with
        # pad_jitter = 0 and spawn_jitter = [0, 0] to rebuild their terrain exactly).
        heights = "levels"
        grid = 0.4  # m: legged_gym's 4 cells of 0.1 m
        max_height = 0.1  # Table III
        num_obstacles = 1500
        min_size = 0.4
        max_size = 2.0
        platform_size = 5.0
        size = [40.0, 40.0]  # heightfield extent (m)
        resolution = 0.05  # heightfield cell (m)
        # Robots spawn on small flat pads (x, y full size) on a grid; the landing zone 0.8 m ahead stays rough.
        # (A 5 m flat platform around the spawn, read literally from Table III, would make every landing flat.)
        pad_size = [0.6, 0.45]
        pad_spacing = 2.0
        pad_jitter = 0.3  # m: each pad moved off the grid by up to this (x and y), once at construction
        spawn_jitter = [0.1, 0.1]  # m: a spawn lies anywhere within this (x, y) of its pad's centre (pads widened)
        # Draw a new spawn (pad and offset) at every reset, from the whole terrain; False: each world keeps the spawn
        # it drew at construction (the policies shipped before trained so: 273 landings in all).
        redraw_spawn = True
        # legged_gym's terrain curriculum (not in the paper): the map cut into num_levels bands of growing obstacle
        # height (band k at (k + 1) / num_levels of max_height); a robot starts on a band up to max_init_level, moves up
        # one after an episode that lands and stands (a time-out), down one after a fall or a trunk contact; one that
        # stands on the top band goes to a random band (as legged_gym does), so no band is forgotten
        curriculum = False
        num_levels = 10
        max_init_level = 4

        class landing_planks:
            """Beyond the paper (envs/base/landing_terrain.py): on ``fraction`` of the pads the landing area ahead
            (``margin`` beyond the planned footholds) is levelled and planks stand under a random subset of the
            planned touch-down feet (one of ``scenarios``, the landing grid's names), height U[heights], raised
            above the take-off or (``lower_prob``) level with it with the rest of the landing lower; ``jitter``
            shifts each plank, ``spawn_jitter_scale`` shrinks the spawn jitter on those pads so the feet meet their
            planks. Only pads whose landing area is clear of the other pads take planks (322 of the 361 on the 2 m
            grid's). 0: Table III's terrain alone."""

            fraction = 0.0
            scenarios = ["front", "hind", "right", "left", "front_right", "front_left", "hind_right", "hind_left"]
            heights = [0.03, 0.16]
            lower_prob = 0.5
            jitter = 0.02
            spawn_jitter_scale = 0.3
            margin = 0.3

    class reference:
        """The planned jump the policy tracks (solved by the TO, or loaded from ``file``)."""

        distance = 0.8  # forward (m)
        lateral = 0.0  # left (m)
        height = 0.0  # landing height relative to take-off (m)
        yaw = 0.0  # rad
        landing = "default"  # "default" | "narrow" | "wide" landing feet polygon
        # Shortest flight the planner may choose (s). PlannerCfg's default, so that the shipped plans are used;
        # shorter flights land faster (2.4 m/s at 0.1 s for 0.8 m) and the A1 pitches over on landing.
        min_flight_time = PlannerCfg.t_flight_bounds[0]
        # Lowest peak of every foot's bottom above the landing ground in flight (m; PlannerCfg.flight_foot_clearance).
        # 0 = the planner's plain swing (feet peak 0.146 m on the 0.8 m jump: a 16 cm obstacle under a foothold is
        # met at its side).
        flight_foot_clearance = PlannerCfg.flight_foot_clearance
        # The stance's force costs (PlannerCfg.weights). support: weight on the distance of the four normal forces'
        # sum from the body weight; force_rate: on how fast the forces change. At the planner's defaults (0, 1) the
        # 0.8 m stance carries 0.2-0.4 body weights for 60-100 ms after a 2.1-body-weight front push, which every
        # PPO chain turned into a hop (docs/planner.md); CARRIED_STANCE (3, 10) carries >= 0.78 throughout.
        stance_support = CostWeights.support
        force_rate = CostWeights.force_rate
        # Each foot's least normal force in the stance (body weights; PlannerCfg.min_normal_force). On the carried
        # stance the front pair rides the 0.05 floor for 0.3 s with the CoM 9 cm behind the trunk origin, over the
        # hind feet, and the chains learnt to step the hind feet back (docs/training.md, session 13); 0.15 keeps
        # 0.3 body weights on the front pair and the CoM within 6 cm.
        stance_min_normal_force = PlannerCfg.min_normal_force
        file = ""  # a .npz JumpReference to use instead of planning

    class trigger:
        """The episode starts standing; the jump starts at a random step within this window."""

        time_range = [0.3, 1.0]  # s after the episode start

    class observations:
        add_noise = True
        noise_level = 1.0
        # The critic also sees each foot's offset from its planned foothold and the ground under the footholds
        # (FOOTHOLD_OBS in envs/base/jump_env.py; not in the paper). Without them the value bootstrapped at an early end
        # (termination.end_after_landing) cannot tell feet on their footholds from feet 10 cm off (docs/training.md,
        # session 7). Changes the critic's input size: a checkpoint trained without it does not resume with it.
        critic_footholds = False

        class scales:
            ang_vel = 0.25
            joint_pos = 1.0
            joint_vel = 0.05
            lin_vel = 2.0

        class noise:  # uniform +- (before scaling), legged_gym's levels
            ang_vel = 0.2
            gravity = 0.05
            joint_pos = 0.01
            joint_vel = 1.5

    class rewards:
        relaxation = True  # the paper's reward relaxation: joint sigma 0.2 -> 2 after the planned touch-down
        # When the relaxation starts. "plan": at the planned touch-down step. "contact" (not in the paper): at the
        # first foot contact after the middle of the planned flight, so that a foot still in the air past the planned
        # touch-down keeps tracking its planned swing, and one meeting a raised plank early is relaxed when it lands.
        relaxation_from = "plan"
        # How sigma enters the tracking terms. "paper": exp(-||e / sigma||^2), the paper's eq. (6).
        # "legged_gym": exp(-||e||^2 / sigma), legged_gym's tracking_sigma convention, which is the same kernel
        # with sigma_eff = sqrt(sigma) (wider: 0.14 m for base position instead of 0.02 m).
        tracking_form = "paper"

        class scales:  # Table I weights; a term with weight 0 is skipped
            base_pos = 5.0
            base_rot = 2.0
            joint_pos = 2.0
            action_rate = -0.01
            action_smoothness = -0.02
            joint_power = -2e-5
            joint_torque = -1e-5
            base_collision = -10.0
            # Not in the paper (0 = off): the trunk's roll and pitch rate squared (legged_gym's ang_vel_xy, -0.05 there)
            ang_vel_xy = 0.0
            # Not in the paper (0 = off): 1 on the step an episode ends by tilt (termination.max_tilt) without a trunk
            # contact, so that a fall on the hips pays what base_collision pays for a fall on the trunk
            fall = 0.0
            # Not in the paper (0 = off): feet on their planned footholds after the planned touch-down, the mean over
            # the four feet of exp(-||xy - xy*||^2 / sigma^2) for each foot in contact (0 for a foot in the air).
            feet_landing = 0.0
            # Not in the paper (0 = off): the trunk orientation after the planned touch-down with the wide kernel
            # sigmas.base_rot_landing, a graded signal for staying upright on a landing the plan never saw
            base_rot_landing = 0.0
            # Not in the paper (0 = off): before the planned take-off, the share of the feet the plan has on the ground
            # that are in the air (a hop before the jump)
            stance_contact = 0.0
            # Not in the paper (0 = off): 1 on the step an episode ends by termination.early_takeoff (a hop before
            # the jump), so that it pays what a fall pays
            early_takeoff = 0.0
            # Not in the paper (0 = off): 1 on the step an episode ends by termination.max_base_pos_error (the trunk
            # too far off the plan), so that a jump cut short pays what a fall pays instead of nothing
            tracking_lost = 0.0
            # Not in the paper (0 = off): before the planned take-off, the mean horizontal distance (m) of the feet
            # from their planned stance spots (feet lifted and set back in the crouch; docs/training.md, session 13)
            stance_slip = 0.0

        class sigmas:  # Table I parameters of exp(-||(x* - x)/sigma||^2)
            base_pos = 0.02
            base_rot = 0.01
            joint_pos = 0.2  # stance and flight
            joint_pos_landing = 2.0  # landing, only with relaxation on
            base_rot_landing = 0.25  # rad, the landing orientation term
            feet_landing = 0.10  # m, the foothold term (always the paper's kernel form; 0.05 gave no gradient at 10 cm)

    class termination:
        base_collision = True  # end the episode when the trunk touches anything
        # End the episode once the trunk is this far (m) from the planned trunk position after the trigger
        # (0 = never; not in the paper). Without it, standing still is a strong local optimum of tracking.
        max_base_pos_error = 0.0
        # ... checked only until this long after the planned touch-down (s): it is there to end jumps that fall short,
        # not to end a robot that landed 0.3 m long and stands (which would never let it practise standing).
        tracking_window_after_touchdown = 100.0  # (longer than any episode = the whole episode)
        # End the episode once |roll| or |pitch| exceeds this (rad; 0 = never; not in the paper). Trunk contact alone
        # lets a robot lie on its side on its hips and thighs without "colliding", which PPO finds (measured).
        max_tilt = 0.0
        # End the episode (as a time-out: PPO bootstraps its value) this long after the planned touch-down once the
        # robot has settled: |roll| and |pitch| below settled_tilt, trunk speed below settled_speed, every foot on
        # the ground (s; 0 = never; not in the paper). The rest of a 3 s episode is standing, which teaches little.
        end_after_landing = 0.0
        # End the episode once early_takeoff_feet feet have been off the ground for this long (s) while the plan is
        # still in stance, more than this long before the planned take-off (0 = never; not in the paper): a hop before
        # the jump. With PPO's learning rate free to adapt, both rough chains learnt it within 40 iterations (session
        # 12, docs/training.md): the plan carries 0.2-0.4 body weights 0.07-0.13 s after the start, every foot near its
        # 5 % minimum force, and the policy turned that into 40-80 ms in the air. 0.04 s: the evaluation's shortest
        # flight.
        early_takeoff = 0.0
        early_takeoff_feet = 4  # ... counted once at least this many feet are in the air (4: a hop; 2: a pair lifted)
        settled_tilt = 0.2  # rad
        settled_speed = 0.25  # m/s

    class domain_rand:
        randomize_friction = True  # False: the env never changes a world's model variant (evaluation sets its own)
        friction_range = [0.5, 1.25]  # terrain friction, drawn per episode from a bank of model variants
        num_friction_variants = 8
        trigger_jitter = True  # random trigger time inside trigger.time_range
        # A band on one foot (legged_gym's push_robots, as the paper's disturbance experiment pulls): in this
        # fraction of the episodes one foot, drawn per episode, is pulled by a spring that only pulls, from the
        # whole episode's start, toward an anchor on a random side. 0 = off (the paper trains without); the
        # evaluation's band suite keeps its own fixed band (legged_jump.eval.BandCfg).
        foot_pull_prob = 0.0
        foot_pull_stiffness = [10.0, 50.0]  # N/m, drawn per episode (the evaluation's band: 40)
        foot_pull_rest_length = 0.8  # m
        foot_pull_anchor_x = [-0.2, 1.0]  # m along the jump from the start trunk, drawn per episode
        foot_pull_anchor_side = [0.8, 1.2]  # m to the left or right (side drawn per episode)
        foot_pull_anchor_height = 0.1  # m above the spawn

    # ------------------------------------------------------------------ the transforms the library asks for
    # (legged_jump.task.JumpTaskConfig): which fields each one touches is decided here, next to the fields, so the
    # library edits none by name and a new training aid is switched off where it is added.

    def deployment(self) -> JumpTaskCfg:
        """A copy in its deployment form: the training aids off, the task itself unchanged.

        Play and the evaluation both run a policy as it would run on the robot, so both start here:

        * no observation noise (``observations.add_noise``): it models sensor noise for robustness in training;
        * every robot starts standing (``init_state.reference_init_prob = 0``, ``landing_init_prob = 0``):
          reference-state initialisation drops robots mid-plan, which a deployed policy never sees;
        * no early end after a settled landing (``termination.end_after_landing``): it saves training samples, but a
          deployed robot must be watched standing to the end;
        * no episode end for leaving the plan (``termination.max_base_pos_error``), for tilting
          (``termination.max_tilt``) or for a hop before the jump (``termination.early_takeoff``): they cut hopeless
          training episodes short, but a deployed robot that tilts or drifts keeps going, and it must be *measured* doing so (the evaluation scores a tilted robot; a reset would
          hide it). One transform makes play and the evaluation read the same policy the same way;
        * no foot pull (``domain_rand.foot_pull_prob``): a training disturbance (the evaluation has its own band).

        Fields an older run's config lacks are left alone (a run read from disk is this class with its values).
        """
        cfg = copy.deepcopy(self)
        cfg.observations.add_noise = False
        for name in ("reference_init_prob", "landing_init_prob"):
            if hasattr(cfg.init_state, name):
                setattr(cfg.init_state, name, 0.0)
        for name in ("max_base_pos_error", "max_tilt", "end_after_landing", "early_takeoff"):
            if hasattr(cfg.termination, name):
                setattr(cfg.termination, name, 0.0)
        if hasattr(cfg.domain_rand, "foot_pull_prob"):
            cfg.domain_rand.foot_pull_prob = 0.0  # a training disturbance; the evaluation applies its own band
        return cfg

    def evaluation(self, num_envs: int, episode_length_s: float, physics_dt: float | None = None,
                   decimation: int | None = None) -> JumpTaskCfg:
        """A copy for the evaluation: the deployment form, ``num_envs`` worlds, episodes of ``episode_length_s``
        (the evaluation makes them longer than a trial, so nothing times out inside one), and nothing the trial
        record does not define: no start-posture noise (a trial is the same whatever batch it runs in), no friction
        draws (each trial's scene has its own), base collisions recorded for the scorer instead of resetting the
        robot. ``physics_dt`` with ``decimation``: another physics step at the same policy period (sim-to-sim)."""
        cfg = self.deployment()
        if physics_dt is not None:
            cfg.sim.dt, cfg.sim.decimation = float(physics_dt), int(decimation)
        cfg.env.num_envs = int(num_envs)
        cfg.env.episode_length_s = episode_length_s
        cfg.init_state.joint_noise = 0.0
        cfg.domain_rand.randomize_friction = False
        cfg.termination.base_collision = False
        return cfg

    def planner_request(self) -> PlannerRequest:
        """The plan this task tracks: ``reference.file`` when set, else the jump of ``reference`` (distance,
        lateral, height, yaw, landing polygon) under PlannerCfg with this task's shortest flight and flight
        clearance, for the task's own robot (``asset.file``), so a task on another MJCF is planned for the body it
        simulates."""
        from legged_jump.planning import JumpTarget
        from legged_jump.sim.model import robot_file

        r = self.reference
        if r.file:
            return PlannerRequest(file=r.file)
        planner = PlannerCfg()
        weights = replace(planner.weights, support=float(r.stance_support), force_rate=float(r.force_rate))
        planner = replace(planner, t_flight_bounds=(float(r.min_flight_time), planner.t_flight_bounds[1]),
                          flight_foot_clearance=float(r.flight_foot_clearance), weights=weights,
                          min_normal_force=float(r.stance_min_normal_force))
        target = JumpTarget(distance=r.distance, lateral=r.lateral, height=r.height, yaw=r.yaw, landing=r.landing)
        return PlannerRequest(target=target, planner=planner, robot_file=robot_file(self.asset.file))

    def runtime(self, num_envs: int | None = None, nthread: int | None = None) -> None:
        """The command line's sizes, in place: ``--num_envs`` worlds, ``--threads`` rollout threads."""
        if num_envs:
            self.env.num_envs = int(num_envs)
        if nthread:
            self.sim.nthread = int(nthread)


class JumpTrainCfg(BaseConfig):
    """rsl-rl 5.x OnPolicyRunner configuration (the paper's Table II)."""

    # The run's one seed: the env's draws (triggers, spawns, frictions, noise) and torch's (the network's initial
    # weights, PPO's sampling) both come from it, through --seed or this default (legged_jump.utils.task_registry
    # seeds the process with it). 0: what every run without --seed was seeded with (the env's default) while this
    # field said 1 and nothing read it (rsl-rl 5.5 takes no seed); runs trained with --seed recorded theirs here.
    seed = 0
    device = "cpu"

    class runner:
        num_steps_per_env = 24
        max_iterations = 15000
        save_interval = 50
        experiment_name = "a1_jump"
        run_name = ""
        logger = "tensorboard"
        check_for_nan = True
        obs_groups = {"actor": ["policy"], "critic": ["policy", "privileged"]}
        # Iterations (from the run's first) in which PPO trains the critic alone, the actor frozen and the learning
        # rate held (not in rsl-rl). For --init_from a run whose critic saw other observations (e.g. without
        # observations.critic_footholds): its actor is loaded, the new critic starts from random weights, and its
        # first advantages would be noise the actor follows. 0 = off.
        critic_warmup = 0
        # Run the actor's and critic's MLPs through torch.compile (nn.Module.compile: the weights keep their names,
        # so checkpoints load anywhere without it). Not in rsl-rl. Why: on this CPU the PPO update with the mirror
        # loss is half of a rough iteration, and compiling it saved 16 % of the update (docs/benchmarks.md, "PPO
        # iteration"); it costs a compilation of tens of seconds at the start of each run.
        compile = False
        # The critic's Adam learning rate as a multiple of PPO's (not in rsl-rl, which has one rate for both). Why:
        # at a fine-tuning rate of 2e-5 the critic lags the policy and PPO's bootstrapped advantages carry its stale
        # values (session 14, docs/training.md). 1 = rsl-rl's single rate.
        critic_lr_scale = 1.0
        # Adam's (beta1, beta2) for actor and critic (not in rsl-rl, which keeps torch's (0.9, 0.999)); [] = torch's.
        # Why: Adam moves every weight by about its learning rate per step whatever the gradient's size, so a
        # gradient that is mostly sampling noise still walks the policy; a longer first-moment average (beta1 0.99)
        # keeps less of that noise (session 14, docs/training.md).
        adam_betas = []
        # Samples whose PPO advantage is zeroed before each update (not in rsl-rl), named by the env's
        # advantage_mask: "before_takeoff" = the standing wait and the stance, so that a fine-tune on rough ground
        # leaves the take-off learnt on flat ground alone (its own gradient walked every rough chain off it: session
        # 14, docs/training.md). "" = none.
        advantage_mask = ""
        # Weight of a loss (not in rsl-rl) that holds the actor's mean action on the samples advantage_mask drops to
        # the actor the run started from. Why: with the take-off's advantages dropped, the take-off still moved
        # through the weights it shares with the landing: 50 iterations on, the proposed chain's hind feet landed
        # 9-10 cm off their footholds on flat ground; with it they held 4.9 cm (session 15, docs/training.md).
        # Needs advantage_mask and the mirror loss. 0 = off.
        stance_anchor = 0.0

        class std_cap:
            """A ceiling on PPO's exploration std (not in the paper): none before ``start_iteration``, then lowered
            linearly from ``start`` to ``end`` by ``end_iteration`` and held there (rsl-rl's ``std_range``). Why: the
            deterministic policy is what is deployed and evaluated, and the training's noise shortens the jump (the
            shipped flat policy with its std 0.54 on every action jumps 0.69 m instead of 0.78 m, its feet 15 cm
            instead of 2.6 cm off: ``evaluate.py --action_noise``), so PPO tunes its mean, and the landing it learns to
            absorb, for a jump other than the one deployed. ``end`` = 0: off."""

            start_iteration = 0
            end_iteration = 0
            start = 0.5
            end = 0.0

    class actor:
        class_name = "MLPModel"
        hidden_dims = [512, 256, 128]
        activation = "elu"
        obs_normalization = False

        class distribution_cfg:
            class_name = "GaussianDistribution"
            init_std = 1.0

    class critic:
        class_name = "MLPModel"
        hidden_dims = [512, 256, 128]
        activation = "elu"
        obs_normalization = False

    class algorithm:
        class_name = "PPO"
        value_loss_coef = 1.0
        use_clipped_value_loss = True
        clip_param = 0.2
        entropy_coef = 0.01
        num_learning_epochs = 5
        num_mini_batches = 4
        learning_rate = 1.0e-3
        schedule = "adaptive"
        gamma = 0.99
        lam = 0.95
        desired_kl = 0.01
        max_grad_norm = 1.0

        class symmetry_cfg:
            """rsl-rl's Symmetry extension (not in the paper): every mini-batch also carries its left-right mirror
            image (envs/base/symmetry.py), for jumps straight ahead onto a symmetric polygon. Off unless a task turns
            it on; with both flags off it is not passed to rsl-rl at all (which would compute the mirror loss only to
            log it)."""

            use_data_augmentation = False
            use_mirror_loss = False
            mirror_loss_coeff = 0.0
            data_augmentation_func = "envs.base.symmetry:mirror_samples"

    def apply_flags(self, max_iterations: int | None = None, experiment_name: str | None = None,
                    run_name: str | None = None, seed: int | None = None, device: str | None = None) -> None:
        """train.py's flags in place (legged_jump.task.JumpTrainConfig); None (or an empty name) keeps a field."""
        if max_iterations:
            self.runner.max_iterations = int(max_iterations)
        if experiment_name:
            self.runner.experiment_name = experiment_name
        if run_name:
            self.runner.run_name = run_name
        if seed is not None:
            self.seed = int(seed)
        if device:
            self.device = device
