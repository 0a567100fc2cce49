"""The evaluation's start-up (issue 24 item 5), guarded without timing: a one-trial evaluation imports nothing it
does not use (no tensordict / rsl-rl / torch._dynamo, no CasADi, no matplotlib without figures), and what replaced
rsl-rl there computes the same actions.

Timings: ``python benchmarks/eval_startup.py`` (docs/benchmarks.md).
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest
import torch

import envs  # noqa: F401  (registers the tasks, as evaluate.py does)
from legged_jump import RESOURCES_DIR, ROOT_DIR
from legged_jump.rl.actor import PlainActor, plain_actor_from_checkpoint
from legged_jump.rl.playback import deployment_cfg, policy_from_checkpoint, read_run_dir
from legged_jump.utils.task_registry import task_registry

SHIPPED = RESOURCES_DIR / "policies" / "a1_jump_flat"
#: What a no-figures flat evaluation of a checkpoint must not import, and why each is heavy.
NOT_IMPORTED = (
    "tensordict",  # imports torch._dynamo: 1-2 s
    "torch._dynamo",
    "rsl_rl",  # its runner, algorithms and models import tensordict (and tensorboard)
    "casadi",  # the planner; the shipped plans are .npz files
    "matplotlib",  # figures only when asked
    "onnxruntime",  # only for an exported .onnx policy
)


def test_a_one_trial_flat_and_landing_evaluation_imports_nothing_it_does_not_use(tmp_path):
    """evaluate.py's imports and a whole no-figures evaluation of the shipped baseline's checkpoint (one flat trial,
    one trial on a front plank) in a fresh interpreter, then sys.modules."""
    code = textwrap.dedent(f"""
        import json, sys
        sys.argv = ["evaluate.py"]
        import envs
        from legged_jump.eval.cli import main
        main(["--task", "a1_jump_flat", "--load_run", {str(SHIPPED)!r}, "--suite", "flat,landing",
              "--scenarios", "front", "--heights", "0.05", "--trials", "1", "--nthread", "1", "--no_figures",
              "--out", {str(tmp_path / "out")!r}])
        print(json.dumps(sorted(m for m in {list(NOT_IMPORTED)!r} if m in sys.modules)))
    """)
    env = {"LEGGED_JUMP_LOGS": str(tmp_path / "logs"), "PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT_DIR),
           "OMP_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT_DIR, env=env,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    imported = json.loads(out.stdout.strip().splitlines()[-1])
    assert imported == [], f"a no-figures evaluation imported {imported}"
    res = json.loads((tmp_path / "out" / "results.json").read_text())
    assert res["meta"]["policy"]["kind"] == "checkpoint" and len(res["cells"]) == 2


def _shipped_env(num_envs: int = 8, tensordict_obs: bool = True):
    env_cfg, train_cfg, reference = read_run_dir("a1_jump_flat", SHIPPED)
    env_cfg = deployment_cfg(env_cfg)
    env_cfg.env.num_envs = num_envs
    env_cls = task_registry.get("a1_jump_flat").env_class
    return env_cls(env_cfg, reference, tensordict_obs=tensordict_obs), train_cfg


def test_plain_actor_gives_rsl_rl_actor_actions_bit_for_bit():
    """The shipped checkpoint through rsl-rl's runner and through PlainActor: the same actions on the env's
    observations and on wide random ones, to the bit."""
    env, train_cfg = _shipped_env()
    ckpt = next(SHIPPED.glob("model_*.pt"))
    plain = plain_actor_from_checkpoint(ckpt, train_cfg, env.get_observations(), env.num_actions)
    assert isinstance(plain, PlainActor)
    rsl_policy, _ = policy_from_checkpoint(env, train_cfg, ckpt)
    gen = torch.Generator().manual_seed(0)
    for obs in (env.get_observations(), {"policy": torch.randn(64, env.num_obs, generator=gen) * 3}):
        with torch.inference_mode():
            a, b = plain(obs), rsl_policy(obs)
        assert a.dtype == b.dtype and torch.equal(a, b)


def test_plain_actor_normaliser_matches_rsl_rl(tmp_path):
    """An actor with rsl-rl's empirical observation normaliser (not what the tasks train, but the config allows it):
    its statistics load and the actions are rsl-rl's to the bit."""
    from rsl_rl.models import MLPModel

    obs = {"policy": torch.randn(32, 7)}
    train_cfg = task_registry.get_cfgs("a1_jump_flat")[1]
    train_cfg.actor.obs_normalization = True
    train_cfg.actor.hidden_dims = [16, 8]
    model = MLPModel(obs, {"actor": ["policy"]}, "actor", 3, hidden_dims=[16, 8], activation="elu",
                     obs_normalization=True, distribution_cfg={"class_name": "GaussianDistribution", "init_std": 0.5})
    model.obs_normalizer.train()
    for _ in range(3):
        model.obs_normalizer.update(torch.randn(32, 7) * 2 + 1)
    torch.save({"actor_state_dict": model.state_dict()}, tmp_path / "model_0.pt")
    plain = plain_actor_from_checkpoint(tmp_path / "model_0.pt", train_cfg, obs, 3)
    model.eval()
    with torch.inference_mode():
        assert torch.equal(plain(obs), model(obs))


def test_an_actor_it_does_not_rebuild_falls_back_to_rsl_rl(tmp_path):
    train_cfg = task_registry.get_cfgs("a1_jump_flat")[1]
    train_cfg.actor.class_name = "RNNModel"
    obs = {"policy": torch.zeros(2, 55)}
    assert plain_actor_from_checkpoint(tmp_path / "absent.pt", train_cfg, obs, 12) is None


def test_plain_observations_become_a_tensordict_for_rsl_rl_without_a_copy():
    """An evaluation env (plain dict observations) still takes rsl-rl's runner (evaluate.py --policy init): the
    runner turns the observations into a TensorDict over the same tensors, and counts JumpEnv as a VecEnv. A step
    returns a new TensorDict over new tensors: rsl-rl keeps the one it acted on (session 11's bug was reusing it)."""
    from rsl_rl.env import VecEnv

    from legged_jump.rl.runner import make_runner, train_cfg_to_dict

    env, train_cfg = _shipped_env(num_envs=4, tensordict_obs=False)
    obs = env.get_observations()
    assert type(obs) is dict and set(obs) == {"policy", "privileged"}
    policy_buf = obs["policy"]
    runner = make_runner(env, train_cfg_to_dict(train_cfg), log_dir=None)
    td = env.get_observations()
    assert type(td).__name__ == "TensorDict" and td["policy"] is policy_buf
    assert isinstance(env, VecEnv)
    with torch.inference_mode():
        actions = runner.get_inference_policy()(td)
    nxt = env.step(actions)[0]
    assert type(nxt).__name__ == "TensorDict" and nxt["policy"] is not policy_buf
    assert nxt["policy"].data_ptr() != policy_buf.data_ptr()


@pytest.mark.parametrize("name", ["JumpReference", "robot_from_file", "PlannerCfg"])
def test_planning_names_load_without_the_planner(name):
    """The planning package's names load on first use; the plan record, the robot model and the configs do not
    need the planner's modules (the solver, the cache)."""
    code = (f"import sys; from legged_jump.planning import {name}; "
            "print([m for m in ('casadi', 'legged_jump.planning.planner', 'legged_jump.planning.cache') "
            "if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT_DIR, timeout=120,
                         env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT_DIR)})
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "[]"


def test_robot_model_builds_without_casadi_and_uses_it_on_demand():
    """Reading the robot (the env's feedforward) needs MuJoCo only; a kinematic function imports CasADi then."""
    code = ("import sys; from legged_jump.planning.robot import default_robot; r = default_robot(); "
            "a = 'casadi' in sys.modules; f = r.feet(r.q_home); print(a, 'casadi' in sys.modules, f.shape)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT_DIR, timeout=120,
                         env={"PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT_DIR)})
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "False True (4, 3)"
