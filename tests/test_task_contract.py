"""The task contract (legged_jump/task.py): JumpEnv and the task configs satisfy it, the library writes no task-config
field by name, and the values the contract moved to the task side (planner request, start posture, seed) resolve
to what they were before."""

from __future__ import annotations

import argparse
import ast
from pathlib import Path

import pytest
import yaml

import envs  # noqa: F401  (registers the tasks)
from envs.base.jump_env import JumpEnv
from legged_jump import ROOT_DIR
from legged_jump.planning.config import PLANK_GRID_CLEARANCE, PlannerCfg
from legged_jump.task import JumpTask, JumpTaskConfig, JumpTrainConfig, PlannerRequest
from legged_jump.utils.task_registry import task_registry

#: The start posture every shipped run recorded (the literal the config held before the keyframe was the source).
A1_HOME = [0.0, 0.896, -1.791] * 4
A1_HOME_HEIGHT = 0.27


def _protocol_members(proto: type) -> set[str]:
    own = set(vars(proto).get("__annotations__", {}))
    methods = {k for k, v in vars(proto).items() if callable(v) and not k.startswith("_")}
    return own | methods


def _args(**kw) -> argparse.Namespace:
    base = {"num_envs": 2, "seed": None, "threads": 1, "device": None, "overrides": [], "sim_device": None}
    base.update(kw)
    return argparse.Namespace(**base)


@pytest.fixture(scope="module")
def flat_env():
    env, cfg = task_registry.make_env("a1_jump_flat", _args())
    yield env
    env.sim.close()


def test_jump_env_declares_and_satisfies_the_contract(flat_env) -> None:
    assert JumpTask in JumpEnv.__mro__  # declared, not only structurally equal
    assert isinstance(flat_env, JumpTask)
    missing = [m for m in _protocol_members(JumpTask) if not hasattr(flat_env, m)]
    assert not missing, f"JumpEnv lacks what the contract declares: {missing}"


def test_every_registered_task_config_satisfies_the_contract() -> None:
    for name in task_registry.tasks:
        env_cfg, train_cfg = task_registry.get_cfgs(name)
        assert isinstance(env_cfg, JumpTaskConfig), name
        assert isinstance(train_cfg, JumpTrainConfig), name
        assert isinstance(env_cfg.planner_request(), PlannerRequest), name


def test_library_reads_only_what_the_contract_declares() -> None:
    """Every ``env.<name>`` the evaluation, playback and export read is a member of JumpTask (or rsl-rl's VecEnv)."""
    declared = _protocol_members(JumpTask) | {"size", "get", "num_privileged_obs"}
    files = [*sorted((ROOT_DIR / "legged_jump" / "eval").glob("*.py")),
             ROOT_DIR / "legged_jump" / "rl" / "playback.py", ROOT_DIR / "legged_jump" / "rl" / "export.py",
             ROOT_DIR / "legged_jump" / "deploy" / "export.py"]
    undeclared = set()
    for path in files:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "env":
                if node.attr not in declared:
                    undeclared.add(f"{path.relative_to(ROOT_DIR)}: env.{node.attr}")
    assert not undeclared, sorted(undeclared)


#: Names a task config or train config goes by in the library.
_CFG_NAMES = {"cfg", "env_cfg", "train_cfg", "task_cfg", "ecfg", "schema"}
#: Writes that are not to a task config: deploy/export.py's ``cfg`` is its own DeployConfig dataclass.
_NOT_TASK_CONFIGS = {("legged_jump/deploy/export.py", "cfg.files"), ("legged_jump/deploy/export.py", "cfg.sha256")}


def _dotted(node: ast.AST) -> str | None:
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if isinstance(node, ast.Name):
        return ".".join([node.id, *reversed(parts)])
    return None


def test_library_writes_no_task_config_field_by_name() -> None:
    """The transforms are the task's (envs/base/jump_config.py): the library assigns no attribute of a config and
    calls no setattr on one. Planning's and the deploy loop's own dataclasses are not task configs."""
    found = []
    for path in sorted((ROOT_DIR / "legged_jump").rglob("*.py")):
        rel = path.relative_to(ROOT_DIR).as_posix()
        if rel.startswith(("legged_jump/planning/", "legged_jump/deploy/config.py")):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            targets: list[ast.AST] = []
            if isinstance(node, (ast.Assign, ast.AugAssign, ast.AnnAssign)):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                targets = [e for t in targets for e in (t.elts if isinstance(t, ast.Tuple) else [t])]
            elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "setattr"
                  and node.args):
                targets = [ast.Attribute(value=node.args[0], attr="<setattr>")]
            for t in targets:
                name = _dotted(t) if isinstance(t, ast.Attribute) else None
                if name is None:
                    continue
                parts = name.split(".")
                if (parts[0] in _CFG_NAMES or "cfg" in parts[1:-1]) and (rel, name) not in _NOT_TASK_CONFIGS:
                    found.append(f"{rel}:{node.lineno}: {name}")
    assert not found, found


def test_deployment_and_evaluation_forms_are_the_task_configs() -> None:
    from legged_jump.eval.runner import eval_env_cfg
    from legged_jump.rl.playback import deployment_cfg

    cfg, _ = task_registry.get_cfgs("a1_jump_rough")
    dep = deployment_cfg(cfg)
    assert dep is not cfg and cfg.observations.add_noise and cfg.init_state.reference_init_prob == 0.5
    assert (dep.observations.add_noise, dep.init_state.reference_init_prob, dep.init_state.landing_init_prob,
            dep.termination.max_tilt, dep.termination.max_base_pos_error, dep.termination.end_after_landing) == (
        False, 0.0, 0.0, 0.0, 0.0, 0.0)
    ev = eval_env_cfg(cfg, 3, 10, sim_dt=0.001)
    assert (ev.env.num_envs, ev.sim.dt, ev.sim.decimation, ev.init_state.joint_noise,
            ev.domain_rand.randomize_friction, ev.termination.base_collision, ev.observations.add_noise) == (
        3, 0.001, 20, 0.0, False, False, False)
    assert ev.env.episode_length_s == pytest.approx(12 * 0.02)


def test_planner_request_is_what_load_reference_planned(tmp_path: Path) -> None:
    """The request carries the task's target, its flight settings in PlannerCfg and its own robot."""
    cfg, _ = task_registry.get_cfgs("a1_jump_rough")
    req = cfg.planner_request()
    assert req.file is None and req.target.distance == 0.8 and req.target.landing == "default"
    assert req.planner.flight_foot_clearance == PLANK_GRID_CLEARANCE
    assert req.planner.t_flight_bounds == PlannerCfg().t_flight_bounds
    assert req.robot_file == (ROOT_DIR / "resources" / "robots" / "a1" / "a1.xml").resolve()
    ref = task_registry.get("a1_jump_rough").reference_loader(cfg)  # the shipped plan, from the cache
    path = ref.save(tmp_path / "plan.npz")
    cfg.reference.file = str(path)
    assert cfg.planner_request() == PlannerRequest(file=str(path))
    assert (task_registry.get("a1_jump_rough").reference_loader(cfg).joint_pos == ref.joint_pos).all()


def test_home_posture_comes_from_the_mjcf_keyframe(flat_env) -> None:
    """One source: the keyframe 'home'; it resolves to the literal every shipped run recorded, and the env records the
    resolved posture in its config (so env_cfg.yaml still says which posture ran)."""
    cfg, _ = task_registry.get_cfgs("a1_jump_flat")
    assert cfg.init_state.default_joint_angles is None and cfg.init_state.base_height is None
    assert flat_env.home_joint_angles == A1_HOME and flat_env.home_base_height == A1_HOME_HEIGHT
    assert flat_env.cfg.init_state.default_joint_angles == A1_HOME
    assert flat_env.default_joint_pos.tolist() == pytest.approx(A1_HOME)


def test_home_posture_override() -> None:
    crouch = [0.0, 1.0, -2.0] * 4
    env, _ = task_registry.make_env("a1_jump_flat", _args(overrides=["init_state.default_joint_angles="
                                                                      + str(crouch).replace(" ", ""),
                                                                      "init_state.base_height=0.25",
                                                                      "init_state.reference_init_prob=0.0"]))
    try:
        assert env.home_joint_angles == crouch and env.home_base_height == 0.25
        assert float(env.state.base_pos[0, 2] - env.env_origins[0, 2]) == pytest.approx(0.25, abs=1e-6)
    finally:
        env.sim.close()


@pytest.mark.parametrize("folder", sorted(p.parent for p in (ROOT_DIR / "resources").glob("*/*/env_cfg.yaml")))
def test_shipped_runs_resolve_the_posture_and_seed_they_ran_with(folder: Path) -> None:
    from legged_jump.rl.playback import read_run_dir

    task = (folder / "run.yaml").read_text().split("task:")[1].split()[0]
    env_cfg, train_cfg, _ = read_run_dir(task, folder)
    assert env_cfg.init_state.default_joint_angles == A1_HOME
    assert env_cfg.init_state.base_height == A1_HOME_HEIGHT
    recorded = yaml.safe_load((folder / "train_cfg.yaml").read_text())["seed"]
    assert train_cfg.seed == recorded  # what they recorded, not the task's default


def test_one_seed_for_the_env_and_ppo() -> None:
    """Without --seed the env and the train config take the train config's default (0: what runs without --seed were
    seeded with); with --seed both take it."""
    from legged_jump.rl.runner import _apply_train_args

    _, train_cfg = task_registry.get_cfgs("a1_jump_flat")
    assert task_registry.seed("a1_jump_flat") == train_cfg.seed == 0
    _apply_train_args(train_cfg, _args())
    assert train_cfg.seed == task_registry.seed("a1_jump_flat", _args().seed) == 0
    _apply_train_args(train_cfg, _args(seed=3))
    assert train_cfg.seed == task_registry.seed("a1_jump_flat", _args(seed=3).seed) == 3
