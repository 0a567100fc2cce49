"""The A1 jump tasks of the paper: baseline, ablation, proposed, and the two landing-polygon jumps.

Each differs from its parent in a handful of fields; that is the whole point of the nested-class style.

``JumpTaskCfg`` (envs/base) reads as the paper: actions around the homing posture, no help. ``A1JumpCfg`` adds
the training aids that make the jump learnable on a CPU budget (see docs/training.md for the runs behind each):
actions as residuals around the plan with the plan's torques and joint speeds fed through the PD target, half
of the episodes started on the planned motion, an end to episodes 0.25 m off the plan or tilted over 1 rad, and legged_gym's wider
tracking kernel. ``A1JumpPaperFlatCfg`` is the baseline with none of them, for comparison.
"""

from __future__ import annotations

from envs.base.jump_config import JumpTaskCfg, JumpTrainCfg
from legged_jump.planning.config import CARRIED_STANCE, PLANK_GRID_CLEARANCE


class A1JumpCfg(JumpTaskCfg):
    """The A1 jump with the training aids on (the paper's reward table, PD gains and episode otherwise)."""

    class sim(JumpTaskCfg.sim):
        cone = "elliptic"  # feet that do not creep (docs/benchmarks.md "Contact model")
        impratio = 10.0

    class control(JumpTaskCfg.control):
        action_offset = "reference"
        feedforward = True
        feedforward_model = "inverse_dynamics"  # the torques the MJCF needs, not the centroidal -J^T f
        reference_sampling = "physics_rate"  # the plan's targets and impulse reach the PD at every substep

    class init_state(JumpTaskCfg.init_state):
        reference_init_prob = 0.5

    class reference(JumpTaskCfg.reference):
        # the landing grid's highest planks are 16 cm: the plain swing's feet peak at 14.6 cm and meet them at their
        # side; drawn up to 24 cm (16 + 8 cm for tracking error) the planks reach 24 cm back from the footholds
        flight_foot_clearance = PLANK_GRID_CLEARANCE

    class rewards(JumpTaskCfg.rewards):
        tracking_form = "legged_gym"

        class scales(JumpTaskCfg.rewards.scales):
            # the jump the robot makes is the jump that was planned: without it the policies learnt to land 10-14 cm
            # off the footholds; with weight 10 and sigma 0.10 m the shipped one lands 2.6 cm off (docs/training.md)
            feet_landing = 10.0

    class termination(JumpTaskCfg.termination):
        # 0.25 m: at 0.5 m (or none) the policy learnt to land by jumping shorter (0.86 -> 0.50 m in 100 iterations)
        max_base_pos_error = 0.25
        # 1 rad: without it 93 % of the robots of the first policy that 'landed' ended on their side (trunk clear)
        max_tilt = 1.0
        # ... and the tracking termination only until 0.2 s after the planned touch-down (H3/H4 in the training doc)
        tracking_window_after_touchdown = 0.2


class A1JumpFlatCfg(A1JumpCfg):
    """The paper's baseline: flat ground, no reward relaxation (deployed with Kd = 0.8)."""

    class control(A1JumpCfg.control):
        kd = 0.8

    class terrain(A1JumpCfg.terrain):
        kind = "flat"

    class rewards(A1JumpCfg.rewards):
        relaxation = False

        class scales(A1JumpCfg.rewards.scales):
            # trunk orientation weighted 5 instead of Table I's 2: from scratch at 2 both seeds of session 3 learnt to
            # land on the footholds and then pitch forward onto the trunk; at 5 both of session 5 landed upright from
            # it. 250 on. With the exploration ceiling (FLAT_STD_CAP) four seeds: docs/training.md, session 6. The
            # shipped flat policy was trained at 2 (its env_cfg.yaml).
            base_rot = 5.0


class A1JumpRoughBaseCfg(A1JumpCfg):
    """What the ablation and the proposed task share: Table III's obstacles as legged_gym builds them (the base
    terrain's defaults: four height levels, a new spawn every reset), and the training that learns landings on them
    (docs/training.md, session 7): 30 % of episodes start in the planned flight, and a fall on the hips pays what a
    fall on the trunk pays."""

    class terrain(A1JumpCfg.terrain):
        kind = "discrete_obstacles"

        class landing_planks(A1JumpCfg.terrain.landing_planks):
            # planks under the planned footholds of half the pads, the one-sided scenarios twice, up to 18 cm (above
            # the grid's 16): Table III's blocks alone put a one-sided step >= 10 cm under 2-3 % of the landings,
            # and the policies trained on them fell on every one-sided plank from 10 cm (sessions 10-16,
            # docs/training.md; the s16 chains' recipe, from 6 cm since session 16)
            fraction = 0.5
            scenarios = ["right", "left", "right", "left", "front", "hind", "front_left", "front_right", "hind_left",
                         "hind_right"]
            heights = [0.06, 0.18]

    class control(A1JumpCfg.control):
        class landing_reflex(A1JumpCfg.control.landing_reflex):
            # the tilt reflex under the policy (docs/training.md, sessions 11-16): with it the rough chains land
            # every one of the eight scenarios at 10 cm (s15_proposed it. 200, 20 trials a cell: 1.00 / 0.87 / 0.62
            # at 10 / 13 / 16 cm), without it `right` @ 10 cm stayed at 0/20 whatever the training
            gain = 2.0
            pitch_weight = 0.3
            retract = 0.5
            retract_pitch_weight = 0.0

    class reference(A1JumpCfg.reference):
        # the stance that carries the trunk (CARRIED_STANCE) with each foot's floor at 0.15 body weights: on the
        # planner's default stance every PPO chain learnt a hop before the jump, on this one none did and the hind
        # feet stop stepping back (docs/training.md, sessions 12-13; the shipped
        # jump_forward_0.8_clear0.24_carried_floor0.15.npz)
        stance_support = CARRIED_STANCE["support"]
        force_rate = CARRIED_STANCE["force_rate"]
        stance_min_normal_force = 0.15

    class init_state(A1JumpCfg.init_state):
        # session 7's A/B (same seed, same wall time, 20 trials a cell at 10 cm): with these starts and the early end
        # below at 0.5 s the 5-scenario mean was 0.70 / 0.65 / 0.72 / 0.62 at it. 50-200 against 0.31 / 0.44 / 0.52 /
        # 0.23 without either
        landing_init_prob = 0.3

    class termination(A1JumpCfg.termination):
        # off: at 0.5 s (the A/B's B) the feet drifted from their footholds after it. 200 (flat, 20 trials: 3.8 cm at
        # it. 200, 5.8-6.9 cm at it. 250 on three continuations); without it the same continuation held 3.8 cm at it.
        # 250 and drifted later (4.5 / 6.8 / 8.6 cm at it. 300 / 350 / 400), so the early end is one cause, not the only
        # one (docs/training.md, session 7). The critic sees no foot position unless observations.critic_footholds
        end_after_landing = 0.0
        early_takeoff = 0.04  # s: all four feet off this long before the planned lift-off ends the episode (session 12)

    class observations(A1JumpCfg.observations):
        # the critic sees the feet against their footholds and the ground under them (session 8, docs/training.md):
        # from the same proposed checkpoint the 10 cm five-scenario mean was 0.65 / 0.70 / 0.36 at +50 / +100 / +150
        # iterations with it against 0.56 / 0.14 / 0.11 without, the flat foot error 3.8 / 3.5 / 4.7 against 4.5 /
        # 6.8 / 8.6 cm; both shipped rough policies trained with it. A checkpoint without it starts with --init_from
        # (the actor alone, train.runner.critic_warmup) or resumes with --set observations.critic_footholds=false
        critic_footholds = True

    class rewards(A1JumpCfg.rewards):
        class scales(A1JumpCfg.rewards.scales):
            fall = -10.0  # = base_collision
            base_rot_landing = 2.0  # the trunk's orientation after the touch-down (sessions 10-11, docs/training.md)
            # with the adaptive lr PPO learnt a 1-3 cm hop before the jump within 25-75 iterations (20/20 flat
            # trials); this term alone did not stop it, with the early take-off's end below it 1-5/20 (session 12)
            stance_contact = -5.0
            early_takeoff = -10.0


class A1JumpRoughNoRelaxCfg(A1JumpRoughBaseCfg):
    """The ablation: discrete obstacles (Table III), no reward relaxation (Kd = 1.0)."""

    class control(A1JumpRoughBaseCfg.control):
        kd = 1.0

    class rewards(A1JumpRoughBaseCfg.rewards):
        relaxation = False


class A1JumpRoughCfg(A1JumpRoughBaseCfg):
    """The proposed method: discrete obstacles and reward relaxation (Kd = 0.95)."""

    class control(A1JumpRoughBaseCfg.control):
        kd = 0.95

    class rewards(A1JumpRoughBaseCfg.rewards):
        relaxation = True


class A1JumpNarrowCfg(A1JumpFlatCfg):
    """Baseline setup, landing polygon 12 cm narrower with the rear feet 6 cm forward."""

    class reference(A1JumpFlatCfg.reference):
        landing = "narrow"
        # the feet drawn up to 24 cm as in the forward plan the policy is fine-tuned from (jump_narrow_0.8_clear0.24)

    class rewards(A1JumpFlatCfg.rewards):
        class scales(A1JumpFlatCfg.rewards.scales):
            # trunk orientation weighted 5 instead of Table I's 2: at 2 the narrow fine-tune (seed 1) drifted into
            # 1.0-1.2 m overshoots that end on the trunk (5/20 upright at it. 200); at 5 the same seed stayed 20/20 at
            # every checkpoint and ships (it. 200); seeds 2 and 3 did less well (14-20/20, 6-7 cm; seed 2 overshoots
            # after it. 200): docs/training.md, session 5
            base_rot = 5.0


class A1JumpWideCfg(A1JumpFlatCfg):
    """Baseline setup, landing polygon 16 cm wider with the front feet 6 cm forward."""

    class reference(A1JumpFlatCfg.reference):
        landing = "wide"
        flight_foot_clearance = 0.0  # flat-ground experiment: the plain swing (its shipped policy was trained on it)

    class rewards(A1JumpFlatCfg.rewards):
        class scales(A1JumpFlatCfg.rewards.scales):
            base_rot = 2.0  # Table I: the weight its shipped policy was fine-tuned with (5 is untried here)


class A1JumpPaperFlatCfg(JumpTaskCfg):
    """The baseline exactly as the paper trains it: flat ground, no relaxation, none of the training aids."""

    class control(JumpTaskCfg.control):
        kd = 0.8

    class rewards(JumpTaskCfg.rewards):
        relaxation = False


#: The flat task's ceiling on PPO's exploration std (train.runner.std_cap): none until iteration 200, then 0.5 -> 0.2
#: by iteration 300. The noise makes the practised jump shorter than the deployed one (0.69 against 0.78 m for the
#: shipped flat policy at its std 0.54); with the ceiling seeds 1 and 2 from scratch met issue 11's landing goals in
#: 26-29 minutes here, where without it seed 2 learnt to pitch forward onto its trunk after landing; seed 3 still
#: does (docs/training.md, session 6).
FLAT_STD_CAP = {"start_iteration": 200, "end_iteration": 300, "start": 0.5, "end": 0.2}
#: The rough tasks' ceiling, for their fine-tune from the flat policy (its std 0.54): 0.45 -> 0.25 over the first 200
#: iterations. Without one, 250 iterations of the earlier rough fine-tunes held the std at 0.58 and drifted the front
#: feet 7-16 cm off their footholds (issue 22). With it session 7's runs kept them within 4 cm to it. 200-300 and
#: then drifted too (a ceiling of 0.15 as well): docs/training.md, session 7.
ROUGH_STD_CAP = {"start_iteration": 0, "end_iteration": 200, "start": 0.45, "end": 0.25}
#: The rough tasks' mirror loss (rsl-rl's Symmetry extension, train.algorithm.symmetry_cfg): the actor's mean action
#: on a mirrored observation is pulled to the mirror of its mean action. Without it PPO amplified whatever asymmetry
#: the policy started with, and every rough run drifted sideways and off its footholds within 50-150 iterations; with
#: it (weight 5, from the shipped policies) both held their footholds for the 220-315 iterations they ran (2.6-3.8 cm,
#: lateral < 1 cm) while their eight-scenario landing means rose (0.48 -> 0.60-0.62, 0.57 -> 0.70-0.71):
#: docs/training.md, session 9.
#: A loss, not mirrored samples: rsl-rl gives a mirrored sample the original's old log-probability, which is wrong
#: for a one-sided checkpoint.
ROUGH_MIRROR_LOSS = 5.0


def train_cfg(experiment: str, init_std: float = 0.5, std_cap: dict | None = None,
              mirror_loss: float = 0.0) -> type[JumpTrainCfg]:
    """The paper's PPO (Table II) logging to ``logs/<experiment>``; the initial action std is 0.5 (rsl-rl's
    default 1.0 is 0.25 rad of noise per joint around a plan that already jumps); ``std_cap`` fills
    ``runner.std_cap`` (default: none); ``mirror_loss`` > 0 turns on rsl-rl's mirror loss with that weight."""

    class _Cfg(JumpTrainCfg):
        class runner(JumpTrainCfg.runner):
            experiment_name = experiment

            class std_cap(JumpTrainCfg.runner.std_cap):
                pass

        class actor(JumpTrainCfg.actor):
            class distribution_cfg(JumpTrainCfg.actor.distribution_cfg):
                pass

        class algorithm(JumpTrainCfg.algorithm):
            class symmetry_cfg(JumpTrainCfg.algorithm.symmetry_cfg):
                pass

    _Cfg.actor.distribution_cfg.init_std = init_std
    for key, value in (std_cap or {}).items():
        if not hasattr(_Cfg.runner.std_cap, key):
            raise KeyError(f"std_cap: unknown field '{key}' (fields: start_iteration, end_iteration, start, end)")
        setattr(_Cfg.runner.std_cap, key, value)
    if mirror_loss > 0:
        _Cfg.algorithm.symmetry_cfg.use_mirror_loss = True
        _Cfg.algorithm.symmetry_cfg.mirror_loss_coeff = float(mirror_loss)
    _Cfg.__name__ = f"TrainCfg_{experiment}"
    return _Cfg
