"""Issue 26's faults: each one gets the right behaviour or a one-line error naming the file or field, nothing
half-written, nothing lost. Real components throughout: train.py / evaluate.py / play.py as subprocesses where the
exit status and the one-line boundary are the point, rsl-rl's runner and MuJoCo in-process elsewhere; a full disk is
a real write failure (the process's file-size limit, RLIMIT_FSIZE, makes the kernel refuse the write).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
import torch

import envs  # noqa: F401  (registers the tasks)
from legged_jump import RESOURCES_DIR
from legged_jump.eval.report import OutputDirError, staged_out_dir
from legged_jump.planning import JumpReference
from legged_jump.rl.playback import JumpMetrics
from legged_jump.rl.runner import NothingToTrain, make_task_runner
from legged_jump.utils.io import jsonable
from legged_jump.utils.run_folder import RunFolder
from legged_jump.utils.task_registry import task_registry
from tests.conftest import set_fields

ROOT = Path(__file__).resolve().parent.parent
TASK = "a1_jump_flat"
SHIPPED = RESOURCES_DIR / "policies" / "a1_jump_flat"


def _args(**kw) -> argparse.Namespace:
    base = dict(task=TASK, num_envs=8, max_iterations=2, seed=3, headless=True, resume=False, load_run=None,
                checkpoint=None, experiment_name=None, run_name="faults", device="cpu", overrides=[], init_from=None,
                threads=1, sim_device=None)
    base.update(kw)
    return argparse.Namespace(**base)


def _env(logs: Path) -> dict:
    return dict(os.environ, LEGGED_JUMP_LOGS=str(logs), OMP_NUM_THREADS="1")


def _script(*argv: str, logs: Path, timeout: float = 180, fsize: int | None = None) -> subprocess.CompletedProcess:
    """Run a script; ``fsize``: the largest file (bytes) it may write, beyond which the kernel fails the write."""

    def limit() -> None:
        if fsize is not None:
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a failed write (EFBIG), not a killed process
            resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))

    return subprocess.run([sys.executable, *argv], cwd=ROOT, env=_env(logs), capture_output=True, text=True,
                          timeout=timeout, preexec_fn=limit)


def _one_line_error(out: subprocess.CompletedProcess, *fragments: str) -> str:
    assert out.returncode == 1, (out.returncode, out.stderr[-2000:])
    assert "Traceback" not in out.stderr, out.stderr[-2000:]
    last = out.stderr.strip().splitlines()[-1]
    assert last.startswith("error: "), last
    for frag in fragments:
        assert frag in last, last
    return last


@pytest.fixture
def logs(tmp_path, monkeypatch):
    monkeypatch.setenv("LEGGED_JUMP_LOGS", str(tmp_path / "logs"))
    return tmp_path / "logs"


def _env_for(args: argparse.Namespace, **cfg_overrides):
    env_cfg, _ = task_registry.get_cfgs(TASK)
    env_cfg.env.num_envs = 8
    env_cfg.sim.nthread = 1
    env, _ = task_registry.make_env(TASK, env_cfg=set_fields(env_cfg, cfg_overrides, sep="."))
    return env


@pytest.fixture(scope="module")
def flat_env():
    return _env_for(_args())


# ---------------------------------------------------------------- SIGTERM = SIGINT
def test_sigterm_saves_the_last_iteration_like_ctrl_c(tmp_path):
    proc = subprocess.Popen([sys.executable, "train.py", f"--task={TASK}", "--num_envs=8", "--max_iterations=5000",
                             "--run_name=sigterm", "--seed=1", "--threads=1"], cwd=ROOT, env=_env(tmp_path),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline, first = time.time() + 120, None
    while time.time() < deadline and first is None:
        found = list((tmp_path / TASK).glob("*_sigterm/model_0.pt"))
        first = found[0] if found else None
        time.sleep(0.2)
    assert first is not None, "training never saved iteration 0"
    time.sleep(3.0)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM, err[-2000:]
    assert "Interrupted (SIGTERM)" in err and "--resume" in err
    last = max(first.parent.glob("model_*.pt"), key=lambda p: int(p.stem.split("_")[1]))
    it = int(last.stem.split("_")[1])
    assert it > 0 and torch.load(last, weights_only=False)["iter"] == it
    assert not list(first.parent.glob(".*.tmp"))


# ---------------------------------------------------------------- the planner: Ctrl-C / SIGTERM at any moment
#: A 20 m target on the 8-knot grid: the NLP builds in ~0.3 s and IPOPT runs its 300 iterations (~5 s CPU) unless
#: stopped, so a signal within the first seconds lands in the build, nlpsol's construction or IPOPT, never after.
_PLAN = ["-m", "legged_jump.planning", "--distance", "20", "--knots", "8", "--no-cache", "--cold"]


def _interrupt_plan(tmp: Path, signum: int, after: str, delay: float) -> subprocess.CompletedProcess:
    """Start the planner CLI, wait for the line starting with ``after`` ("planning": the signal guard is up, the build
    starts; "  solving": IPOPT starts), ``delay`` s more, send ``signum``; returns the finished run."""
    tmp.mkdir()
    proc = subprocess.Popen([sys.executable, *_PLAN, "--out", str(tmp / "plan.npz")], cwd=ROOT,
                            env=dict(os.environ, LEGGED_JUMP_CACHE=str(tmp / "cache"), OMP_NUM_THREADS="1"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # as in a terminal
    try:
        seen = []
        while not (seen and seen[-1].startswith(after)):
            line = proc.stdout.readline()
            assert line, f"the planner ended before {after!r}: {proc.stderr.read()[-2000:]}"
            seen.append(line)
        time.sleep(delay)
        proc.send_signal(signum)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    return subprocess.CompletedProcess(proc.args, proc.returncode, "".join(seen) + out, err)


def test_planner_signal_at_any_moment_ends_in_the_one_line_message(tmp_path):
    """Issue 26: SIGINT (and SIGTERM) at random moments of a real solve -- the NLP's build, nlpsol's construction,
    IPOPT -- always ends in the same line and 130 / 143, never a traceback (casadi's SystemError came about 1 in 45
    before the flag-only handler), and writes nothing. Five runs side by side, delays drawn afresh each time (the
    seed is in the failure message)."""
    from concurrent.futures import ThreadPoolExecutor

    seed = int(time.time_ns() % 2**32)
    rng = np.random.default_rng(seed)
    runs = [(signal.SIGINT, "planning", 0.0), (signal.SIGINT, "planning", float(rng.uniform(0.0, 0.4))),
            (signal.SIGINT, "planning", float(rng.uniform(0.0, 1.5))),
            (signal.SIGINT, "  solving", float(rng.uniform(0.0, 1.0))),
            (signal.SIGTERM, "planning", float(rng.uniform(0.0, 1.5)))]
    with ThreadPoolExecutor(len(runs)) as pool:
        done = list(pool.map(lambda i: _interrupt_plan(tmp_path / f"run{i}", *runs[i]), range(len(runs))))
    for (signum, after, delay), res in zip(runs, done, strict=True):
        name = "Ctrl-C" if signum == signal.SIGINT else "SIGTERM"
        where = f"seed {seed}: {signal.Signals(signum).name} {delay:.3f} s after {after.strip()!r}"
        assert res.returncode == 128 + signum, (where, res.returncode, res.stdout[-1000:], res.stderr[-2000:])
        assert res.stderr.strip() == f"interrupted ({name}) while planning; nothing written", (where, res.stderr)
        assert "wrote" not in res.stdout, (where, res.stdout)
    assert not [p for p in tmp_path.rglob("*") if p.is_file()]  # no plan, no cache file, no temporary file


# ---------------------------------------------------------------- run folders
def test_run_folders_are_created_exclusively(tmp_path):
    a = RunFolder.create(tmp_path, "Dec15_10-00-00_same")
    b = RunFolder.create(tmp_path, "Dec15_10-00-00_same")
    assert a.path != b.path and b.path.name == "Dec15_10-00-00_same_1" and a.path.is_dir() and b.path.is_dir()


def test_two_trainings_with_one_name_get_two_folders(logs, flat_env):
    """Two runners made back to back (the same second, the same --run_name): each writes its own folder."""
    dirs = [make_task_runner(flat_env, TASK, _args(run_name="twin"))[2] for _ in range(2)]
    assert dirs[0] != dirs[1]
    assert all((d / "run.yaml").is_file() and (d / "reference.npz").is_file() for d in dirs)


@pytest.mark.parametrize("name", ["r/../x", "../up", "a b", ".."])
def test_run_name_that_is_a_path_is_refused_before_anything_is_written(logs, flat_env, name):
    with pytest.raises(ValueError, match="--run_name"):
        make_task_runner(flat_env, TASK, _args(run_name=name))
    assert not logs.exists() or not any(logs.rglob("run.yaml"))


@pytest.mark.parametrize("field", ["train.runner.save_interval=0", "train.algorithm.num_learning_epochs=0",
                                   "train.algorithm.num_mini_batches=0"])
def test_zero_counts_are_refused_by_name_and_leave_no_folder(logs, flat_env, field):
    with pytest.raises(ValueError, match=field.split("=")[0].replace(".", r"\.")):
        make_task_runner(flat_env, TASK, _args(overrides=[field]))
    assert not logs.exists() or not any(p.is_dir() for p in logs.rglob("*"))


def test_load_run_without_resume_is_refused(logs, flat_env):
    with pytest.raises(ValueError, match="add --resume"):
        make_task_runner(flat_env, TASK, _args(load_run="somewhere", checkpoint=5))


def test_resume_at_the_final_iteration_makes_no_folder(logs, flat_env):
    import train

    train.train(_args(run_name="done", max_iterations=2))
    before = sorted(p.name for p in (logs / TASK).iterdir())
    with pytest.raises(NothingToTrain, match="nothing to train"):
        make_task_runner(flat_env, TASK, _args(resume=True, max_iterations=1, run_name="again"))
    train.train(_args(resume=True, max_iterations=1, run_name="again"))  # the script: a message, exit 0
    assert sorted(p.name for p in (logs / TASK).iterdir()) == before
    run = logs / TASK / before[0]
    assert not (run / "git").is_dir() or any((run / "git").iterdir())  # no empty git/ folder


# ---------------------------------------------------------------- the plan and the episode
def test_episode_shorter_than_the_touchdown_is_refused(logs):
    env = _env_for(_args(), **{"env.episode_length_s": 0.5})
    with pytest.raises(ValueError, match="env.episode_length_s"):
        make_task_runner(env, TASK, _args())


def test_plan_whose_joints_disagree_with_its_feet_is_refused(logs, tmp_path):
    ref = JumpReference.load(SHIPPED / "reference.npz")
    ref.joint_pos[120, 1] += 0.3  # a hand edit: one thigh, one sample
    path = ref.save(tmp_path / "edited.npz")
    env = _env_for(_args(), **{"reference.file": str(path)})
    with pytest.raises(ValueError, match=r"edited\.npz: its joint_pos and foot_pos disagree"):
        make_task_runner(env, TASK, _args())
    assert not logs.exists() or not any(logs.rglob("run.yaml"))


# ---------------------------------------------------------------- OS errors: one line, nothing half-written
def test_logs_root_that_is_a_file_is_one_line(tmp_path):
    root = tmp_path / "logs_file"
    root.write_text("not a folder")
    out = _script("train.py", f"--task={TASK}", "--num_envs=8", "--max_iterations=1", "--threads=1", logs=root)
    _one_line_error(out, str(root))


def test_disk_full_at_a_checkpoint_is_one_line_and_leaves_no_partial_file(tmp_path):
    """A 1 MB file-size limit: the configs and the plan are written, the 4.7 MB checkpoint is not."""
    out = _script("train.py", f"--task={TASK}", "--num_envs=8", "--max_iterations=3", "--threads=1",
                  "--run_name=full", logs=tmp_path, fsize=1 << 20)
    _one_line_error(out, "cannot write", "model_0.pt", "no checkpoint of this run was saved")
    run = next((tmp_path / TASK).glob("*_full"))
    assert not list(run.glob("model_*.pt")) and not list(run.glob(".*.tmp"))


def test_disk_full_at_the_end_of_evaluate_is_one_line_and_leaves_out_untouched(tmp_path):
    out_dir = tmp_path / "eval_out"
    out = _script("evaluate.py", f"--task={TASK}", "--load_run", str(SHIPPED), "--policy", "zero", "--suite", "flat",
                  "--trials", "1", "--no_figures", "--nthread", "1", "--out", str(out_dir), logs=tmp_path,
                  fsize=16 << 10)
    _one_line_error(out, "eval_out")
    assert not out_dir.exists() and not list(tmp_path.glob(".eval_out*"))
    # the work is not lost: the cell scores were printed before the first result file was written
    assert "# Landing evaluation: zero" in out.stdout, out.stdout[-2000:]
    assert "| flat | flat/flat | " in out.stdout and "Results written" not in out.stdout


# ---------------------------------------------------------------- permission denied: chattr +i, which stops root too
#: Seconds a script may take here: each is a few seconds of CPU, but the suite also runs beside trainings at low
#: priority, where the imports alone took minutes.
_SLOW = 900


def _chattr(flag: str, path: Path) -> subprocess.CompletedProcess:
    return subprocess.run(["chattr", flag, str(path)], capture_output=True, text=True)


def _immutable_base(tmp_path: Path) -> Path | None:
    """A folder where ``chattr +i`` works and really stops a write by this user (root ignores file modes, so the
    immutable flag is the way to an unwritable folder): tmp_path, else a folder under the repository (tmpfs and
    overlay file systems do not support the flag). None where neither does."""
    for base in (tmp_path, ROOT / ".cache" / "test_immutable"):
        base.mkdir(parents=True, exist_ok=True)
        probe = Path(tempfile.mkdtemp(prefix="probe.", dir=base))
        try:
            if _chattr("+i", probe).returncode != 0:
                continue
            try:
                (probe / "x").write_text("x")
            except PermissionError:
                return base
        finally:
            _chattr("-i", probe)
            shutil.rmtree(probe, ignore_errors=True)
    return None


@pytest.fixture
def immutable(tmp_path):
    """``(work, mark)``: a folder to build the test's paths in, and ``mark(path)``, which makes a folder or file
    immutable (no file created, renamed or removed in a marked folder; a marked file not rewritten). Every mark is
    taken off again at teardown, whatever the test did, so nothing is left undeletable."""
    if shutil.which("chattr") is None:
        pytest.skip("chattr is not installed (e2fsprogs): no way to make a folder unwritable for root")
    base = _immutable_base(tmp_path)
    if base is None:
        pytest.skip("chattr +i is not supported (or does not stop root) under tmp_path nor under the repository "
                    "(tmpfs / overlayfs?): the permission-denied writes cannot be made")
    work = Path(tempfile.mkdtemp(prefix="immutable.", dir=base))
    marked: list[Path] = []

    def mark(path: Path) -> None:
        res = _chattr("+i", path)
        assert res.returncode == 0, res.stderr
        marked.append(path)

    try:
        yield work, mark
    finally:
        for path in reversed(marked):
            _chattr("-i", path)
        if base != tmp_path:
            shutil.rmtree(work, ignore_errors=True)


def _no_temporaries(folder: Path) -> None:
    left = [p for p in folder.rglob(".*") if ".tmp" in p.name or p.name.endswith(".lock")]
    assert not left, left


def test_unwritable_logs_root_is_one_line_naming_it(immutable):
    work, mark = immutable
    logs = work / "logs"
    logs.mkdir()
    mark(logs)
    out = _script("train.py", f"--task={TASK}", "--num_envs=8", "--max_iterations=1", "--threads=1", logs=logs, timeout=_SLOW)
    _one_line_error(out, str(logs), "not permitted")
    assert not any(logs.iterdir())


def test_run_folder_made_unwritable_mid_training_is_one_line_and_keeps_the_checkpoints(immutable):
    """The run folder turns unwritable once the run has written its configs and plan (as a full quota or a remount
    would): the next write -- a checkpoint, or the tensorboard file -- stops the run with one line naming the file in
    the run folder; the checkpoints saved before it stay whole, no temporary file is left."""
    work, mark = immutable
    logs = work / "logs"
    proc = subprocess.Popen([sys.executable, "train.py", f"--task={TASK}", "--num_envs=8", "--max_iterations=200",
                             "--run_name=ro", "--threads=1", "--set", "train.runner.save_interval=1"], cwd=ROOT,
                            env=_env(logs), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline, run = time.time() + _SLOW, None
        while time.time() < deadline and run is None and proc.poll() is None:
            found = list((logs / TASK).glob("*_ro/reference.npz"))  # the last file the run folder gets at the start
            run = found[0].parent if found else None
            time.sleep(0.05)
        assert run is not None, "the run folder was never written"
        mark(run)
        out, err = proc.communicate(timeout=_SLOW)
    finally:
        proc.kill()
    res = subprocess.CompletedProcess(proc.args, proc.returncode, out, err)
    _one_line_error(res, str(run), "not permitted")
    _no_temporaries(run)
    for ckpt in run.glob("model_*.pt"):
        assert torch.load(ckpt, weights_only=False)["iter"] == int(ckpt.stem.split("_")[1])


def test_unwritable_evaluate_out_is_one_line_before_any_trial(immutable):
    """--out in a folder that cannot be written: refused naming it before a trial runs; an existing --out that
    cannot be replaced (--overwrite onto an immutable results folder) likewise, not after the whole suite."""
    work, mark = immutable
    parent = work / "results"
    parent.mkdir()
    mark(parent)
    out = _script("evaluate.py", f"--task={TASK}", "--load_run", str(SHIPPED), "--policy", "zero", "--suite", "flat",
                  "--trials", "1", "--no_figures", "--nthread", "1", "--out", str(parent / "eval"), logs=work / "logs", timeout=_SLOW)
    _one_line_error(out, str(parent / "eval"))
    assert "| flat |" not in out.stdout  # refused before the trials, not after them
    assert not any(parent.iterdir())
    old = work / "old_results"
    old.mkdir()
    (old / "results.json").write_text("{}")
    mark(old)
    out = _script("evaluate.py", f"--task={TASK}", "--load_run", str(SHIPPED), "--policy", "zero", "--suite", "flat",
                  "--trials", "1", "--no_figures", "--nthread", "1", "--out", str(old), "--overwrite",
                  logs=work / "logs", timeout=_SLOW)
    _one_line_error(out, str(old))
    assert "| flat |" not in out.stdout
    assert (old / "results.json").read_text() == "{}"
    _no_temporaries(work)


@pytest.mark.parametrize("which", ["folder", "file"])
def test_unwritable_play_json_is_one_line_before_the_rollout(immutable, which):
    """play --json into a folder that cannot be written, or onto an immutable file: one line naming it, before the
    rollout (and before the export), the old file untouched."""
    work, mark = immutable
    folder = work / "summaries"
    folder.mkdir()
    target = folder / "play.json"
    if which == "file":
        target.write_text("{}")
        mark(target)
    else:
        mark(folder)
    out = _script("play.py", f"--task={TASK}", "--load_run", str(SHIPPED), "--no_video", "--num_envs=1",
                  "--json", str(target), logs=work / "logs", timeout=_SLOW)
    _one_line_error(out, str(target))
    assert "survival_rate" not in out.stdout  # no rollout ran
    assert sorted(p.name for p in folder.iterdir()) == (["play.json"] if which == "file" else [])
    if which == "file":
        assert target.read_text() == "{}"


def test_unwritable_play_export_folder_is_one_line(immutable):
    """play.py writes the export under the logs root for a shipped policy: an unwritable logs root is one line
    naming the folder, nothing half-written."""
    work, mark = immutable
    logs = work / "logs"
    logs.mkdir()
    mark(logs)
    out = _script("play.py", f"--task={TASK}", "--load_run", str(SHIPPED), "--no_video", "--num_envs=1", logs=logs, timeout=_SLOW)
    _one_line_error(out, str(logs))
    assert not any(logs.iterdir())


# ---------------------------------------------------------------- evaluate --out: one writer at a time
def test_two_evaluations_into_one_new_out_the_second_is_refused(tmp_path):
    out_dir = tmp_path / "shared_out"
    with staged_out_dir(out_dir) as stage:
        with pytest.raises(OutputDirError, match="being written by another evaluation"):
            with staged_out_dir(out_dir):
                pass
        second = _script("evaluate.py", f"--task={TASK}", "--policy", "zero", "--suite", "flat", "--trials", "1",
                         "--no_figures", "--nthread", "1", "--out", str(out_dir), logs=tmp_path)
        _one_line_error(second, "being written by another evaluation")
        (stage / "results.json").write_text("{}")
    assert (out_dir / "results.json").read_text() == "{}"  # the first one's result is there, whole
    assert not list(tmp_path.glob(".shared_out*"))  # lock and stage gone
    with pytest.raises(OutputDirError, match="already holds results"):  # a later one, without --overwrite
        with staged_out_dir(out_dir):
            pass


# ---------------------------------------------------------------- strict JSON
def _strict(text: str):
    return json.loads(text, parse_constant=lambda c: pytest.fail(f"not JSON: {c}"))


def test_results_json_is_strict_json(tmp_path):
    out_dir = tmp_path / "strict"
    out = _script("evaluate.py", f"--task={TASK}", "--load_run", str(SHIPPED), "--policy", "zero", "--suite", "flat",
                  "--trials", "1", "--no_figures", "--nthread", "1", "--out", str(out_dir), logs=tmp_path)
    assert out.returncode == 0, out.stderr[-2000:]
    _strict((out_dir / "results.json").read_text())


def test_play_summary_with_undefined_numbers_is_strict_json():
    """No robot landed: the landed minimum is undefined, written null (play.py passes its summary through jsonable)."""
    m = JumpMetrics(np.array([0.1, 0.2]), np.zeros(2), np.ones(2), np.ones(2), np.zeros(2, bool))
    summary = jsonable(m.summary())
    assert summary["landed_distance_min"] is None and summary["trunk_clear_rate"] is None
    _strict(json.dumps(summary, allow_nan=False))


# ---------------------------------------------------------------- play takes no training flags
@pytest.mark.parametrize("flag", ["--resume", "--max_iterations=5", "--init_from=x", "--run_name=y"])
def test_play_refuses_training_flags(tmp_path, flag):
    out = _script("play.py", f"--task={TASK}", "--load_run", str(SHIPPED), "--no_video", flag, logs=tmp_path)
    _one_line_error(out, flag.split("=")[0], "train.py's flag")
