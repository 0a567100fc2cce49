"""The deploy loop (legged_jump/deploy): the shipped baseline exported as play.py exports it, run on a plain MjData
with only the exported files, against the env that trained it.

What is asserted: at the env's own physics step the deploy loop's trunk path is the env's (within 1 cm over the whole
episode: the same observations, the same PD law, the same start); at 1 kHz the feet land on the planned footholds;
the deployment config is strict JSON and refuses a folder whose files belong to different exports; every shipped
policy's ``exported/`` folder is such a deployment as shipped (``python -m legged_jump.deploy`` runs it directly).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

import envs  # noqa: F401  (registers the tasks)
from legged_jump import ROOT_DIR
from legged_jump.deploy import (
    DeployConfigError,
    JumpController,
    MujocoRobot,
    load_controller,
    load_deploy_config,
    load_policy,
    run_jump,
)
from legged_jump.deploy.__main__ import main as deploy_main
from legged_jump.deploy.__main__ import touchdown_foot_errors
from legged_jump.deploy.config import file_sha256
from legged_jump.rl.export import export_policy
from legged_jump.rl.playback import deployment_cfg, load_run, policy_from_checkpoint, rollout_jump
from legged_jump.utils.task_registry import task_registry

POLICIES = ROOT_DIR / "resources" / "policies"
POLICY_DIR = POLICIES / "a1_jump_flat"
SHIPPED_TASKS = ("a1_jump_flat", "a1_jump_narrow", "a1_jump_wide", "a1_jump_rough", "a1_jump_rough_norelax")
pytestmark = pytest.mark.skipif(not (POLICY_DIR / "run.yaml").is_file(), reason="no shipped baseline")
FRICTION = 0.85


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """The shipped baseline in a 1-world env (no observation or start noise, one ground friction, the earliest
    trigger), exported with its deployment as play.py does; the env's trunk path over one episode."""
    run = load_run("a1_jump_flat", str(POLICY_DIR))
    cfg = deployment_cfg(run.env_cfg)
    cfg.env.num_envs = 1
    cfg.init_state.joint_noise = 0.0
    cfg.sim.nthread = 1
    cfg.domain_rand.friction_range = [FRICTION, FRICTION]
    cfg.domain_rand.num_friction_variants = 1
    cfg.domain_rand.trigger_jitter = False
    env, _ = task_registry.make_env("a1_jump_flat", env_cfg=cfg, reference=run.reference)
    policy, runner = policy_from_checkpoint(env, run.train_cfg, run.checkpoint)
    out = tmp_path_factory.mktemp("deploy") / "exported"
    paths = export_policy(runner.alg.get_policy(), env.num_obs, out, env=env, task="a1_jump_flat")
    path: list[np.ndarray] = []
    rollout_jump(env, policy, on_step=lambda e: path.append(e.state.base_pos[0].numpy().copy()))
    return {"dir": out, "paths": paths, "env_path": np.array(path), "trigger_step": int(env.trigger_step[0]),
            "origin": env.env_origins[0].numpy().copy(), "reference": run.reference, "num_obs": env.num_obs}


def test_export_writes_a_whole_deployment(exported):
    """deploy.json is strict JSON with the env's layout, law and gains, and lists the files with their digests."""
    text = (exported["dir"] / "deploy.json").read_text()
    data = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    assert data["task"] == "a1_jump_flat" and data["kd"] == [0.8] * 12 and data["kp"] == [20.0] * 12
    assert [t["name"] for t in data["obs_terms"]][-1] == "trigger"
    assert sum(t["size"] for t in data["obs_terms"]) == exported["num_obs"]
    assert data["reference_sampling"] == "physics_rate" and data["feedforward_model"] == "inverse_dynamics"
    assert set(data["sha256"]) == {"policy.pt", "policy.onnx", "reference.npz"}
    cfg, _ = load_deploy_config(exported["dir"])
    assert cfg.torque_limit == [33.5] * 12


def test_deploy_loop_reproduces_the_env_at_its_own_dt(exported):
    """Issue 26: same trunk path within 1 cm over the whole episode (trigger, push, flight, landing, standing)."""
    ctrl, cfg = load_controller(exported["dir"], dt=0.005, trigger_step=exported["trigger_step"])
    env_path = exported["env_path"]
    trace = run_jump(ctrl, MujocoRobot(cfg, 0.005, friction=FRICTION), len(env_path) * cfg.policy_dt,
                     origin=exported["origin"])
    gap = np.linalg.norm(trace["base_pos"] - env_path, axis=-1)
    assert env_path[-1, 0] > 0.7  # it jumped
    assert gap.max() < 0.01, f"max {gap.max():.4f} m at step {gap.argmax()}"


@pytest.mark.parametrize("policy_file", ["policy.onnx", "policy.pt"])
def test_deploy_loop_at_1khz_lands_on_the_footholds(exported, policy_file):
    """PD and feedforward at 1 kHz, policy at 50 Hz, from either exported file: no trunk contact, every foot down
    within 8 cm of its planned foothold, mean <= 5 cm (the env at 200 Hz: 2.6 cm over 100 trials)."""
    ctrl, cfg = load_controller(exported["dir"], dt=0.001, trigger_step=exported["trigger_step"],
                                policy_file=policy_file)
    trace = run_jump(ctrl, MujocoRobot(cfg, 0.001, friction=FRICTION), 3.0)
    err = touchdown_foot_errors(trace, exported["reference"])
    assert not trace["trunk_contact"].any()
    assert np.isfinite(err).all() and err.max() < 0.08 and err.mean() < 0.05, err
    assert abs(trace["base_pos"][-1, 0] - 0.8) < 0.1


def test_controller_tick_law(exported):
    """Before the trigger the command is the plan's standing row; the trigger bit turns on at the trigger step; the
    position set-point equals q* + (tau + kd dq*) / kp."""
    ctrl, cfg = load_controller(exported["dir"], dt=0.001, trigger_step=2)
    robot = MujocoRobot(cfg, 0.001, friction=FRICTION)
    robot.reset([0, 0, cfg.base_height], cfg.default_joint_pos)
    cmds, actions = [], []
    for _ in range(60):
        cmds.append(ctrl.step(robot.state()))
        actions.append(ctrl.action.copy())
        robot.send(cmds[-1])
        robot.step()
    assert ctrl.last_obs[-1] == 1.0  # policy step 2 (tick 40) saw the trigger
    assert np.all(cmds[0].dq == 0)
    np.testing.assert_allclose(cmds[0].q, ctrl.law_q[0] + cfg.action_scale * actions[0])  # standing row
    np.testing.assert_allclose(cmds[0].tau, cmds[39].tau)  # before the trigger the torque is the standing one
    assert np.any(cmds[41].dq != 0)  # ticks after the trigger follow the plan's speed
    c = cmds[50]
    np.testing.assert_allclose(c.position_target(), c.q + (c.tau + c.kd * c.dq) / c.kp)


def test_a_mixed_folder_is_refused(exported, tmp_path):
    """A policy file from another export (here: truncated) is refused naming the file, before anything runs."""
    import shutil

    folder = tmp_path / "exported"
    shutil.copytree(exported["dir"], folder)
    (folder / "policy.onnx").write_bytes((folder / "policy.onnx").read_bytes()[:-10])
    with pytest.raises(DeployConfigError, match="policy.onnx"):
        load_deploy_config(folder)
    data = json.loads((folder / "deploy.json").read_text())
    data["kp"] = data["kp"][:5]
    (folder / "deploy.json").write_text(json.dumps(data))
    with pytest.raises(DeployConfigError, match="kp has 5 entries"):
        load_deploy_config(folder, verify=False)
    data = json.loads((exported["dir"] / "deploy.json").read_text())
    data["reference_sampling"] = "end_sample"
    (folder / "deploy.json").write_text(json.dumps(data))
    with pytest.raises(DeployConfigError, match="reference_sampling"):
        load_deploy_config(folder, verify=False)


def test_policy_loaders_agree(exported):
    """TorchScript and ONNX Runtime give the same actions on the same observation."""
    obs = np.random.default_rng(0).normal(size=(3, exported["num_obs"])).astype(np.float32)
    a = load_policy(exported["dir"] / "policy.pt")(obs)
    b = load_policy(exported["dir"] / "policy.onnx", exported["num_obs"])(obs)
    np.testing.assert_allclose(a, b, atol=1e-5)
    with pytest.raises(ValueError, match="takes observations of size"):
        load_policy(exported["dir"] / "policy.onnx", exported["num_obs"] + 1)


def test_cli_one_jump_writes_strict_json(exported, tmp_path):
    out = tmp_path / "jump.json"
    res = deploy_main([str(exported["dir"]), "--dt", "0.005", "--seconds", "2.5", "--json", str(out)])
    assert json.loads(out.read_text())["foot_error_touchdown_mean"] == pytest.approx(res["foot_error_touchdown_mean"])
    assert res["jump_distance"] > 0.7


def test_controller_refuses_a_dt_that_does_not_divide_the_period(exported):
    cfg, folder = load_deploy_config(exported["dir"])
    with pytest.raises(ValueError, match="does not divide"):
        JumpController(cfg, lambda o: np.zeros((1, 12)), exported["reference"], dt=0.003)


# ---------------------------------------------------------------- the shipped export folders, as shipped
@pytest.mark.parametrize("task", SHIPPED_TASKS)
def test_shipped_export_folder_is_a_whole_deployment(task):
    """resources/policies/<task>/exported is what play.py exports, so the deploy CLI runs it without play.py first:
    deploy.json names the task, its digests match the three files (checked by the loader), the plan is the run's
    own, the gains are the run's config's, and both policy files load at the config's observation size."""
    folder = POLICIES / task / "exported"
    cfg, where = load_deploy_config(folder)  # verify=True: a file that is not the exported one is refused by name
    assert where == folder and cfg.task == task
    assert set(cfg.sha256) == {"policy.pt", "policy.onnx", "reference.npz"}
    assert file_sha256(folder / "reference.npz") == file_sha256(folder.parent / "reference.npz")
    control = yaml.safe_load((folder.parent / "env_cfg.yaml").read_text())["control"]
    assert cfg.kp == [control["kp"]] * 12 and cfg.kd == [control["kd"]] * 12
    assert cfg.action_scale == control["action_scale"] and cfg.action_offset == control["action_offset"]
    obs = np.zeros((1, cfg.num_obs), np.float32)
    for name in ("policy.onnx", "policy.pt"):
        ctrl, _ = load_controller(folder, dt=0.005, policy_file=name)
        assert ctrl.policy(obs).shape == (1, cfg.num_actions)


def test_shipped_baseline_export_jumps_at_the_env_dt():
    """The shipped baseline's folder, straight from resources/, in the deploy loop at the env's 5 ms step: it jumps
    the planned 0.8 m, no trunk contact, every foot down within 8 cm of its foothold (the CLI's numbers on it:
    0.775 m, 3.0 cm mean)."""
    from legged_jump.planning import JumpReference

    folder = POLICY_DIR / "exported"
    cfg, _ = load_deploy_config(folder)
    trigger_step = int(round(cfg.trigger_window[0] / cfg.policy_dt))  # the CLI's default: the earliest trained one
    ctrl, cfg = load_controller(folder, dt=0.005, trigger_step=trigger_step)
    trace = run_jump(ctrl, MujocoRobot(cfg, 0.005, friction=FRICTION), 2.5)
    err = touchdown_foot_errors(trace, JumpReference.load(folder / "reference.npz"))
    assert not trace["trunk_contact"].any()
    assert np.isfinite(err).all() and err.max() < 0.08, err
    assert abs(trace["base_pos"][-1, 0] - 0.8) < 0.1



def test_deploy_loop_runs_the_landing_reflex_as_the_env(tmp_path):
    """control.landing_reflex (gain 4, pitch weight 1, retract 0.5 at pitch weight 0.25) reaches deploy.json, and the loop at the env's dt runs the
    same PD targets: the trunk path within 1 cm of the env's over the episode, with the reflex active (the targets
    move by it after the planned touch-down)."""
    run = load_run("a1_jump_flat", str(POLICY_DIR))
    cfg = deployment_cfg(run.env_cfg)
    cfg.env.num_envs = 1
    cfg.init_state.joint_noise = 0.0
    cfg.sim.nthread = 1
    cfg.domain_rand.friction_range = [FRICTION, FRICTION]
    cfg.domain_rand.num_friction_variants = 1
    cfg.domain_rand.trigger_jitter = False
    cfg.control.landing_reflex.gain = 4.0
    cfg.control.landing_reflex.pitch_weight = 1.0
    cfg.control.landing_reflex.retract = 0.5
    cfg.control.landing_reflex.retract_pitch_weight = 0.25
    env, _ = task_registry.make_env("a1_jump_flat", env_cfg=cfg, reference=run.reference)
    policy, runner = policy_from_checkpoint(env, run.train_cfg, run.checkpoint)
    out = tmp_path / "exported"
    export_policy(runner.alg.get_policy(), env.num_obs, out, env=env, task="a1_jump_flat")
    path, reflex = [], []
    rollout_jump(env, policy, on_step=lambda e: (path.append(e.state.base_pos[0].numpy().copy()),
                                                 reflex.append(e.reflex_offset[0].numpy().copy())))
    assert np.abs(np.array(reflex)).max() > 0.05  # the reflex acted in the env
    ctrl, dcfg = load_controller(out, dt=0.005, trigger_step=int(env.trigger_step[0]))
    assert dcfg.landing_reflex == {"gain": 4.0, "pitch_weight": 1.0, "lead": 0.1, "retract": 0.5,
                                   "retract_pitch_weight": 0.25}
    trace = run_jump(ctrl, MujocoRobot(dcfg, 0.005, friction=FRICTION), len(path) * dcfg.policy_dt,
                     origin=env.env_origins[0].numpy().copy())
    gap = np.linalg.norm(trace["base_pos"] - np.array(path), axis=-1)
    assert gap.max() < 0.01, f"max {gap.max():.4f} m at step {gap.argmax()}"
