"""Bad input and faults lose nothing: checkpoints, Ctrl-C, CLI counts, --set values, run folders, diverged physics.

Each test drives the real component (rsl-rl's runner, MuJoCo, the scripts as subprocesses) into the fault and checks
both the message and that nothing half-written is left behind.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
import yaml

import envs  # noqa: F401  (registers the tasks)
from legged_jump import RESOURCES_DIR
from legged_jump.rl.playback import load_run, policy_from_checkpoint
from legged_jump.utils.config import update_from_dict, validate_config
from legged_jump.utils.helpers import get_load_path, parse_overrides
from legged_jump.utils.task_registry import task_registry

ROOT = Path(__file__).resolve().parent.parent
TASK = "a1_jump_flat"
SHIPPED = RESOURCES_DIR / "policies" / "a1_jump_flat"


def _args(**kw) -> argparse.Namespace:
    base = dict(task=TASK, num_envs=8, max_iterations=2, seed=3, headless=True, resume=False, load_run=None,
                checkpoint=None, experiment_name=None, run_name="robust", device="cpu", no_video=True, viewer=False,
                json="", min_distance=0.6, overrides=[], init_from=None)
    base.update(kw)
    return argparse.Namespace(**base)


def _script(*argv: str, logs: Path, timeout: float = 120) -> subprocess.CompletedProcess:
    env = dict(os.environ, LEGGED_JUMP_LOGS=str(logs), OMP_NUM_THREADS="1")
    return subprocess.run([sys.executable, *argv], cwd=ROOT, env=env, capture_output=True, text=True,
                          timeout=timeout)


@pytest.fixture(scope="module")
def logs(tmp_path_factory):
    """A log root with one tiny trained run of TASK (iterations 0..1)."""
    root = tmp_path_factory.mktemp("logs")
    old = os.environ.get("LEGGED_JUMP_LOGS")
    os.environ["LEGGED_JUMP_LOGS"] = str(root)
    import train

    train.train(_args())
    yield root
    if old is None:
        os.environ.pop("LEGGED_JUMP_LOGS")
    else:
        os.environ["LEGGED_JUMP_LOGS"] = old


def _run_dir(logs: Path) -> Path:
    return next(d for d in (logs / TASK).iterdir() if d.name.endswith("robust"))


def _copy_run(logs: Path, name: str) -> Path:
    dst = logs / TASK / name
    shutil.copytree(_run_dir(logs), dst)
    return dst


# ---------------------------------------------------------------- checkpoints
def test_failed_save_leaves_no_checkpoint(logs, monkeypatch):
    """A disk-full torch.save must not leave a truncated model file that would become 'the latest'."""
    run = load_run(TASK, str(_run_dir(logs)))
    cfg = run.env_cfg
    cfg.env.num_envs = 4
    env, _ = task_registry.make_env(TASK, env_cfg=cfg, reference=run.reference)
    _, runner = policy_from_checkpoint(env, run.train_cfg, run.checkpoint)
    target = logs / "save_test" / "model_7.pt"
    target.parent.mkdir()

    def disk_full(obj, f, *a, **k):
        Path(f).write_bytes(b"PK\x03\x04 partial")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(torch, "save", disk_full)
    with pytest.raises(OSError, match="No space"):
        runner.save(str(target))
    assert list(target.parent.iterdir()) == []


def test_truncated_latest_checkpoint_is_skipped_and_named(logs):
    run = _copy_run(logs, "Jan01_00-00-00_truncated")
    good = run / "model_1.pt"
    bad = run / "model_9.pt"
    bad.write_bytes(good.read_bytes()[:1000])  # what a killed write leaves
    with pytest.warns(UserWarning, match="skipping checkpoint .*model_9.pt"):
        assert get_load_path(logs / TASK, run.name) == good
    with pytest.raises(ValueError, match=r"model_9\.pt is unusable"):
        get_load_path(logs / TASK, run.name, 9)
    (run / "model_1.pt").write_bytes(b"garbage")
    (run / "model_0.pt").write_bytes(b"")
    with pytest.raises(ValueError, match="no readable checkpoint"), pytest.warns(UserWarning):
        get_load_path(logs / TASK, run.name)
    shutil.rmtree(run)


def test_checkpoint_of_another_network_is_refused_with_its_name(logs):
    run = load_run(TASK, str(_run_dir(logs)))
    cfg = run.env_cfg
    cfg.env.num_envs = 4
    env, _ = task_registry.make_env(TASK, env_cfg=cfg, reference=run.reference)
    train_cfg = run.train_cfg
    train_cfg.actor.hidden_dims = [32, 32]
    with pytest.raises(ValueError, match=r"model_1\.pt does not fit this task's network"):
        policy_from_checkpoint(env, train_cfg, run.checkpoint)


# ---------------------------------------------------------------- CLI counts and --set
@pytest.mark.parametrize("flag", ["--num_envs=0", "--max_iterations=0", "--num_envs=-3"])
def test_train_refuses_non_positive_counts(tmp_path, flag):
    out = _script("train.py", f"--task={TASK}", flag, logs=tmp_path)
    assert out.returncode == 2
    assert "must be at least 1" in out.stderr
    assert not (tmp_path / TASK).exists()


def test_set_values_are_numbers_and_finite():
    assert parse_overrides(["algorithm.learning_rate=3e-4"]) == {"algorithm": {"learning_rate": 3e-4}}
    for raw in (".nan", ".inf", "-.inf", "[1, .nan]", "nan"):
        with pytest.raises(ValueError, match="not a finite number"):
            parse_overrides([f"rewards.scales.base_pos={raw}"])


def test_integer_fields_refuse_fractions_and_config_refuses_non_finite():
    cfg, _ = task_registry.get_cfgs(TASK)
    schema, _ = task_registry.get_cfgs(TASK)
    update_from_dict(cfg, {"env": {"num_envs": 4.0}})
    assert cfg.env.num_envs == 4 and isinstance(cfg.env.num_envs, int)
    update_from_dict(cfg, {"env": {"num_envs": 4.5}})
    with pytest.raises(ValueError, match=r"'env.num_envs' is 4.5 \(float\), expected an integer"):
        validate_config(cfg, schema)
    cfg.env.num_envs = 4
    cfg.rewards.scales.base_pos = float("nan")
    with pytest.raises(ValueError, match="rewards.scales.base_pos' is nan: numbers must be finite"):
        validate_config(cfg, schema)


def test_set_nan_on_the_command_line_is_one_line_error(tmp_path):
    out = _script("train.py", f"--task={TASK}", "--num_envs=4", "--set", "rewards.scales.base_pos=.nan",
                  logs=tmp_path)
    assert out.returncode == 1
    assert out.stderr.strip().splitlines()[-1].startswith("error: --set rewards.scales.base_pos=.nan")
    assert "Traceback" not in out.stderr


# ---------------------------------------------------------------- Ctrl-C
def test_ctrl_c_saves_the_last_iteration_and_resumes_from_it(tmp_path):
    env = dict(os.environ, LEGGED_JUMP_LOGS=str(tmp_path), OMP_NUM_THREADS="1")
    proc = subprocess.Popen([sys.executable, "train.py", f"--task={TASK}", "--num_envs=8", "--max_iterations=5000",
                             "--run_name=sigint", "--seed=1"], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 90
    first = None
    while time.time() < deadline and first is None:
        runs = list((tmp_path / TASK).glob("*_sigint/model_0.pt"))
        first = runs[0] if runs else None
        time.sleep(0.2)
    assert first is not None, "training never saved iteration 0"
    time.sleep(3.0)  # a few more iterations (none of them checkpointed: save_interval is 50)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    saved = sorted(first.parent.glob("model_*.pt"), key=lambda p: int(p.stem.split("_")[1]))
    last = saved[-1]
    it = int(last.stem.split("_")[1])
    assert it > 0 and torch.load(last, weights_only=False)["iter"] == it
    assert not list(first.parent.glob(".*.tmp"))
    assert "Resume with:" in err and "--resume" in err
    resume = err.strip().splitlines()[-1].split()
    assert resume[:2] == ["python", "train.py"]
    total = it + 2
    resume = [a if not a.startswith("--max_iterations") else f"--max_iterations={total}" for a in resume]
    out = subprocess.run([sys.executable, *resume[1:], "--run_name=resumed"], cwd=ROOT, env=env,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    resumed = next((tmp_path / TASK).glob("*_resumed"))
    its = sorted(int(p.stem.split("_")[1]) for p in resumed.glob("model_*.pt"))
    assert its[-1] == total - 1 and its[0] >= it  # continued from the interrupted iteration


# ---------------------------------------------------------------- run folders
def test_run_of_another_task_is_refused(logs):
    with pytest.raises(ValueError, match="was trained as task 'a1_jump_flat', not 'a1_jump_rough'"):
        load_run("a1_jump_rough", str(_run_dir(logs)))


def test_resume_into_another_task_is_refused(logs, tmp_path):
    out = _script("train.py", "--task=a1_jump_rough", "--num_envs=4", "--resume", "--load_run",
                  str(_run_dir(logs)), "--max_iterations=4", logs=tmp_path)
    assert out.returncode == 1 and "was trained as task 'a1_jump_flat'" in out.stderr
    assert "Traceback" not in out.stderr
    assert not (tmp_path / "a1_jump_rough").exists()  # nothing written for a refused resume


def test_init_from_another_task_fine_tunes_from_its_weights(logs, tmp_path):
    """--init_from is the fine-tune a refused cross-task resume points to: weights only, a new run at iteration 0."""
    import train

    source = get_load_path(logs / "a1_jump_flat", str(_run_dir(logs)), None)
    os.environ["LEGGED_JUMP_LOGS"] = str(tmp_path)
    try:
        train.train(_args(task="a1_jump_rough", num_envs=4, max_iterations=1, run_name="tuned",
                          init_from=str(_run_dir(logs))))
    finally:
        os.environ["LEGGED_JUMP_LOGS"] = str(logs)
    run = next((tmp_path / "a1_jump_rough").iterdir())
    info = yaml.safe_load((run / "run.yaml").read_text())
    assert info["task"] == "a1_jump_rough" and info["init_from"] == str(source)
    assert sorted(p.name for p in run.glob("model_*.pt")) == ["model_0.pt"]  # counted from 0, not from the source
    with pytest.raises(ValueError, match="pass one of them"):
        train.train(_args(resume=True, init_from=str(source)))
    with pytest.raises(FileNotFoundError, match="--init_from .*no such run folder"):
        train.train(_args(init_from=str(tmp_path / "nowhere")))


def test_init_from_into_a_wider_critic_loads_the_actor_and_warms_the_critic_up(logs, tmp_path):
    """A task whose critic sees more (the foothold terms) starts from another run's actor alone; during
    train.runner.critic_warmup the actor does not move, the fresh critic does."""
    import torch

    import train

    source = get_load_path(logs / "a1_jump_flat", str(_run_dir(logs)), None)
    before = torch.load(source, weights_only=False)
    os.environ["LEGGED_JUMP_LOGS"] = str(tmp_path)
    try:
        train.train(_args(task="a1_jump_rough", num_envs=4, max_iterations=1, run_name="wider",
                          init_from=str(source), overrides=["observations.critic_footholds=true",
                                                            "train.runner.critic_warmup=1"]))
    finally:
        os.environ["LEGGED_JUMP_LOGS"] = str(logs)
    after = torch.load(next((tmp_path / "a1_jump_rough").iterdir()) / "model_0.pt", weights_only=False)
    for name, value in before["actor_state_dict"].items():
        assert torch.equal(after["actor_state_dict"][name], value), name  # frozen through the warm-up
    first = next(k for k in after["critic_state_dict"] if k.endswith("weight"))
    assert after["critic_state_dict"][first].shape[1] > before["critic_state_dict"][first].shape[1]


def test_resume_with_a_changed_config_warns(logs, monkeypatch):
    import train

    with pytest.warns(UserWarning, match=r"changed config \(.*rewards.scales.base_pos"):
        train.train(_args(resume=True, load_run=str(_run_dir(logs)), max_iterations=3, run_name="changed",
                          overrides=["rewards.scales.base_pos=2.5"]))


def test_broken_run_files_name_the_file_and_field(logs):
    run = _copy_run(logs, "Jan02_00-00-00_broken")
    cfg_file = run / "env_cfg.yaml"
    text = cfg_file.read_text()
    cfg_file.write_text(text.replace("kd: ", "kd: abc #", 1))
    with pytest.raises(ValueError, match=r"env_cfg.yaml: .*'control.kd' is 'abc'"):
        load_run(TASK, str(run))
    cfg_file.write_text("env: [unclosed\n")
    with pytest.raises(ValueError, match=r"env_cfg.yaml is not valid YAML"):
        load_run(TASK, str(run))
    cfg_file.unlink()
    with pytest.warns(UserWarning, match="env_cfg.yaml is missing"):
        load_run(TASK, str(run))
    shutil.rmtree(run)


# ---------------------------------------------------------------- shipped files
def _digest(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_play_on_the_shipped_policy_leaves_resources_untouched(tmp_path):
    before = _digest(SHIPPED)
    out = _script("play.py", f"--task={TASK}", "--load_run", str(SHIPPED), "--num_envs=2", "--no_video",
                  logs=tmp_path, timeout=300)
    assert out.returncode == 0, out.stderr
    assert _digest(SHIPPED) == before
    assert (tmp_path / "play" / SHIPPED.name / "exported" / "policy.onnx").is_file()


# ---------------------------------------------------------------- diverged physics
def test_mujoco_auto_reset_is_detected_reset_and_counted(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo writes its warning to MUJOCO_LOG.TXT in the working folder
    cfg, _ = task_registry.get_cfgs(TASK)
    cfg.env.num_envs = 4
    env, _ = task_registry.make_env(TASK, env_cfg=cfg)
    qpos, qvel = env.state.qpos.clone(), env.state.qvel.clone()
    qvel[1, 6:] = 1e11  # finite, but beyond MuJoCo's bound: mj_step warns and silently resets the world to qpos0
    env.sim.reset(torch.tensor([1]), qpos[1:2], qvel[1:2])
    _, _, dones, extras = env.step(torch.zeros(4, 12))
    assert dones.tolist() == [False, True, False, False]
    assert env.sim.diverged_count == 1
    assert extras["episode"]["nan_resets"].item() == 1
    assert not env.state.diverged.any()  # the reset world starts clean


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the message of a CPU-only torch")
def test_cuda_device_on_a_cpu_only_torch_is_one_line_error(tmp_path):
    out = _script("train.py", f"--task={TASK}", "--num_envs=4", "--device=cuda:0", logs=tmp_path)
    assert out.returncode == 1 and "Traceback" not in out.stderr
    assert "has no usable CUDA" in out.stderr.strip().splitlines()[-1]
    assert not (tmp_path / TASK).exists()
