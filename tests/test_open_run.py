"""One way to open a run (legged_jump/utils/run_folder.py: open_run / RunFolder.open): task, configs, checkpoint, plan
and exported policies in one call, the task name looked up once; every shipped run folder opens, and a shipped run
resumes."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

import envs  # noqa: F401  (registers the tasks)
from legged_jump import ROOT_DIR
from legged_jump.utils.run_folder import OpenedRun, RunFolder, WrongTaskError, open_run
from legged_jump.utils.task_registry import TaskRegistry, task_registry

SHIPPED = sorted(p.parent for p in (ROOT_DIR / "resources").glob("*/*/env_cfg.yaml"))


class CountingRegistry(TaskRegistry):
    """The shared registry's tasks, counting how often a task name is looked up."""

    def __init__(self) -> None:
        super().__init__()
        self.tasks = dict(task_registry.tasks)
        self.lookups: list[str] = []

    def get(self, name: str):
        self.lookups.append(name)
        return super().get(name)


def _task(folder: Path) -> str:
    import yaml

    return yaml.safe_load((folder / "run.yaml").read_text())["task"]


@pytest.mark.parametrize("folder", SHIPPED, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_every_shipped_run_opens_in_one_call(folder: Path) -> None:
    registry = CountingRegistry()
    run = RunFolder.open(_task(folder), str(folder), registry=registry)
    assert isinstance(run, OpenedRun) and registry.lookups == [run.task]
    assert run.run_dir == folder and run.checkpoint.parent == folder and run.checkpoint.name.startswith("model_")
    assert run.env_cfg.init_state.default_joint_angles == [0.0, 0.896, -1.791] * 4  # recorded: the run's own
    assert run.train_cfg.runner.experiment_name  # its train config, read from train_cfg.yaml
    assert run.reference.num_samples > 0  # its reference.npz, without planning
    if (folder / "exported").is_dir():
        assert set(run.exported) == {"torchscript", "onnx"}
    assert registry.lookups == [run.task]  # the plan and exports came from the run, not the registry


def test_play_builds_its_env_from_the_opened_run_without_another_lookup() -> None:
    registry = CountingRegistry()
    folder = ROOT_DIR / "resources" / "policies" / "a1_jump_flat"
    run = open_run("a1_jump_flat", folder, registry=registry)
    cfg = run.env_cfg.deployment()
    cfg.runtime(num_envs=2)
    args = argparse.Namespace(num_envs=2, seed=None, threads=1, device=None, overrides=[], sim_device=None)
    env, _ = run.make_env(args, env_cfg=cfg)
    try:
        assert registry.lookups == ["a1_jump_flat"]
        assert env.num_envs == 2 and env.reference is run.reference
        assert not env.cfg.observations.add_noise
    finally:
        env.sim.close()


def test_a_run_of_another_task_is_refused_by_name() -> None:
    folder = ROOT_DIR / "resources" / "policies" / "a1_jump_flat"
    with pytest.raises(WrongTaskError, match="trained as task 'a1_jump_flat'"):
        open_run("a1_jump_rough", folder)


def test_a_folder_without_checkpoints_opens_for_its_configs(tmp_path: Path) -> None:
    folder = ROOT_DIR / "resources" / "policies" / "a1_jump_flat"
    for name in ("run.yaml", "env_cfg.yaml", "train_cfg.yaml", "reference.npz"):
        (tmp_path / name).write_bytes((folder / name).read_bytes())
    run = open_run("a1_jump_flat", tmp_path, need_checkpoint=False)
    assert run.checkpoint is None and run.exported == {}
    assert run.env_cfg.control.kd == open_run("a1_jump_flat", folder).env_cfg.control.kd
    with pytest.raises(FileNotFoundError):
        open_run("a1_jump_flat", tmp_path)


def test_a_shipped_run_resumes(tmp_path: Path) -> None:
    """train.py --resume on the shipped baseline: the run opens (task, configs, checkpoint), the checkpoint loads
    into the task's network, and at its own iteration there is nothing to train (no folder is made)."""
    from legged_jump.rl.runner import NothingToTrain, make_task_runner

    folder = ROOT_DIR / "resources" / "policies" / "a1_jump_flat"
    args = argparse.Namespace(num_envs=2, seed=None, threads=1, device=None, overrides=[], sim_device=None,
                              resume=True, load_run=str(folder), checkpoint=None, max_iterations=149,
                              experiment_name=None, run_name=None, init_from=None)
    env, _ = task_registry.make_env("a1_jump_flat", args)
    try:
        with pytest.raises(NothingToTrain, match="iteration 149"):
            make_task_runner(env, "a1_jump_flat", args, log_root=tmp_path)
        assert not any(tmp_path.iterdir())
    finally:
        env.sim.close()


def test_init_from_opens_a_run_folder_the_one_way(tmp_path: Path) -> None:
    """--init_from RUN or RUN/model_<it>.pt opens that run with open_run under the task it recorded (one lookup, its
    configs checked: a broken one fails by file name); a checkpoint file outside a run folder is taken as it is."""
    import shutil

    from legged_jump.rl.runner import init_checkpoint

    shipped = ROOT_DIR / "resources" / "policies" / "a1_jump_flat"
    registry = CountingRegistry()
    assert init_checkpoint(shipped, registry=registry) == shipped / "model_149.pt"
    assert registry.lookups == ["a1_jump_flat"]  # the run's own task, not the one being trained
    assert init_checkpoint(shipped / "model_149.pt", registry=registry) == shipped / "model_149.pt"
    alone = tmp_path / "alone"
    alone.mkdir()
    shutil.copy(shipped / "model_149.pt", alone / "weights.pt")
    assert init_checkpoint(alone / "weights.pt", registry=registry) == alone / "weights.pt"
    assert registry.lookups == ["a1_jump_flat"] * 2  # a file standing alone opens no run
    broken = tmp_path / "broken"
    shutil.copytree(shipped, broken, ignore=shutil.ignore_patterns("exported"))
    (broken / "env_cfg.yaml").write_text("control: [unclosed\n")
    with pytest.raises(ValueError, match="env_cfg.yaml is not valid YAML"):
        init_checkpoint(broken / "model_149.pt", registry=registry)
    (broken / "env_cfg.yaml").write_text((shipped / "env_cfg.yaml").read_text())
    (broken / "run.yaml").write_text("task: a1_jump_gone\n")
    with pytest.raises(ValueError, match="trained as task 'a1_jump_gone', which is not registered"):
        init_checkpoint(broken, registry=registry)
