"""train.py -> play.py round trip on a tiny run: checkpoints, resume, export that matches the actor."""

from __future__ import annotations

import argparse
import os

import numpy as np
import pytest
import torch

import envs  # noqa: F401
from legged_jump.rl.export import load_exported_policy
from legged_jump.rl.playback import load_run, policy_from_checkpoint
from legged_jump.utils.task_registry import task_registry

TASK = "a1_jump_flat"


def _args(**kw) -> argparse.Namespace:
    base = dict(task=TASK, num_envs=8, max_iterations=2, seed=3, headless=True, resume=False, load_run=None,
                checkpoint=None, experiment_name=None, run_name="test", device="cpu", no_video=True, viewer=False,
                json="", min_distance=0.6)
    base.update(kw)
    return argparse.Namespace(**base)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    logs = tmp_path_factory.mktemp("logs")
    old = os.environ.get("LEGGED_JUMP_LOGS")
    os.environ["LEGGED_JUMP_LOGS"] = str(logs)
    import train

    train.train(_args())
    yield logs
    if old is None:
        os.environ.pop("LEGGED_JUMP_LOGS")
    else:
        os.environ["LEGGED_JUMP_LOGS"] = old


def test_run_folder_has_configs_reference_and_checkpoints(trained):
    runs = list((trained / TASK).iterdir())
    assert len(runs) == 1
    names = {p.name for p in runs[0].iterdir()}
    assert {"env_cfg.yaml", "train_cfg.yaml", "reference.npz", "model_1.pt"} <= names
    assert any(n.startswith("events.out.tfevents") for n in names)


def test_resume_continues_from_saved_iteration(trained):
    import train

    train.train(_args(resume=True, max_iterations=4, run_name="resumed"))
    resumed = [r for r in (trained / TASK).iterdir() if r.name.endswith("resumed")][0]
    saved = sorted(int(p.stem.split("_")[1]) for p in resumed.glob("model_*.pt"))
    assert saved[0] >= 1 and saved[-1] == 3  # picked up at iteration 1, stopped at the total of 4
    ckpt = torch.load(resumed / "model_3.pt", weights_only=False)
    assert ckpt["iter"] == 3


def test_a_resume_runs_at_the_learning_rate_it_is_given(trained):
    """rsl-rl's load takes the learning rate from the checkpoint's optimizer; a rate on the command line (or a fixed
    schedule's) is the one the resumed run trains and saves with."""
    import train

    train.train(_args(resume=True, max_iterations=5, run_name="lr", overrides=[
        "train.algorithm.learning_rate=3.3e-5", "train.algorithm.schedule=fixed"]))
    resumed = [r for r in (trained / TASK).iterdir() if r.name.endswith("_lr")][0]
    ckpt = torch.load(sorted(resumed.glob("model_*.pt"))[-1], weights_only=False)
    assert [g["lr"] for g in ckpt["optimizer_state_dict"]["param_groups"]] == [3.3e-5]


def test_the_critic_trains_at_its_own_rate_and_the_run_resumes_without_it(trained):
    """train.runner.critic_lr_scale: the critic's parameters get their own Adam group at that multiple of PPO's rate,
    under the adaptive schedule too; the checkpoint resumes into a run without the option (one group again)."""
    import train

    train.train(_args(resume=True, max_iterations=7, run_name="clr", overrides=[
        "train.runner.critic_lr_scale=10", "train.algorithm.learning_rate=3e-5"]))
    run = [r for r in (trained / TASK).iterdir() if r.name.endswith("_clr")][0]
    ckpt = torch.load(sorted(run.glob("model_*.pt"))[-1], weights_only=False)
    groups = ckpt["optimizer_state_dict"]["param_groups"]
    critic = sum(1 for k in ckpt["critic_state_dict"] if not k.startswith("obs_normalizer"))
    assert len(groups) == 2 and len(groups[1]["params"]) == critic
    assert groups[1]["lr"] == pytest.approx(10 * groups[0]["lr"])  # the adaptive schedule moved the rate, not the ratio
    train.train(_args(resume=True, max_iterations=9, run_name="plain"))
    again = [r for r in (trained / TASK).iterdir() if r.name.endswith("_plain")][0]
    ckpt = torch.load(sorted(again.glob("model_*.pt"))[-1], weights_only=False)
    assert len(ckpt["optimizer_state_dict"]["param_groups"]) == 1


def test_adam_betas_reach_the_optimizer_and_survive_a_resume(trained):
    """train.runner.adam_betas: every parameter group steps with them, also after the checkpoint's optimizer state
    (torch's betas) was loaded."""
    import train

    train.train(_args(resume=True, max_iterations=11, run_name="betas", overrides=[
        "train.runner.adam_betas=[0.99,0.999]"]))
    run = [r for r in (trained / TASK).iterdir() if r.name.endswith("_betas")][0]
    ckpt = torch.load(sorted(run.glob("model_*.pt"))[-1], weights_only=False)
    assert [tuple(g["betas"]) for g in ckpt["optimizer_state_dict"]["param_groups"]] == [(0.99, 0.999)]


def test_masked_advantages_leave_the_stance_without_a_gradient(trained, monkeypatch):
    """train.runner.advantage_mask=before_takeoff: every update sees zero advantages on the samples before the
    planned take-off and the stored ones elsewhere."""
    import train
    from legged_jump.rl.runner import JumpRunner

    seen = []
    plain = JumpRunner._mask_advantages

    def spy(self):
        before = self.alg.storage.advantages.clone()
        plain(self)
        keep = self.env.advantage_mask(self.alg.storage.observations, "before_takeoff").reshape(before.shape)
        seen.append((before, self.alg.storage.advantages.clone(), keep))

    monkeypatch.setattr(JumpRunner, "_mask_advantages", spy)
    train.train(_args(resume=True, max_iterations=13, run_name="mask", overrides=[
        "train.runner.advantage_mask=before_takeoff"]))
    assert len(seen) >= 2
    for before, after, keep in seen:
        assert 0 < keep.mean() < 1  # the rollout holds both kinds
        assert torch.equal(after, before * keep)


def _stance_drift(trained, name: str, start: dict) -> float:
    """Mean |change| of the actor's mean action on standing observations (all before the take-off: masked) between
    ``start`` (an actor state dict) and the last checkpoint of run ``name``."""
    run = [r for r in (trained / TASK).iterdir() if r.name.endswith(f"_{name}")][0]
    env, _ = task_registry.make_env(TASK, env_cfg=load_run(TASK, str(run)).env_cfg)
    _, train_cfg = task_registry.get_cfgs(TASK)
    ckpt = sorted(run.glob("model_*.pt"), key=lambda p: int(p.stem.split("_")[1]))[-1]
    policy, runner = policy_from_checkpoint(env, train_cfg, ckpt)
    obs = env.get_observations()
    with torch.no_grad():
        after = policy(obs)
        runner.alg.actor.load_state_dict(start)
        before = runner.alg.actor(obs)
    return float((after - before).abs().mean())


def test_the_stance_anchor_holds_the_masked_samples_to_the_starting_actor(trained):
    """train.runner.stance_anchor: with the take-off's advantages masked, the actor's mean action on those samples
    stays by the actor the run resumed from (at a rate that moves it without the anchor), and the update reports the
    anchor's loss; without the mask, or without the mirror loss it rides on, the option is refused."""
    import train
    from legged_jump.rl.runner import JumpRunner

    start = torch.load(sorted((trained / TASK).glob("*_test/model_1.pt"))[0], weights_only=False)["actor_state_dict"]
    common = ["train.runner.advantage_mask=before_takeoff", "train.algorithm.learning_rate=1e-3",
              "train.algorithm.schedule=fixed", "train.algorithm.symmetry_cfg.use_mirror_loss=true",
              "train.algorithm.symmetry_cfg.mirror_loss_coeff=1.0"]
    losses = []
    plain = JumpRunner._install_stance_anchor

    def spy(self):
        plain(self)
        inner = self.alg.symmetry.compute_loss
        self.alg.symmetry.compute_loss = lambda *a: (losses.append(1), inner(*a))[1]

    JumpRunner._install_stance_anchor = spy
    try:
        train.train(_args(resume=True, load_run=str(sorted((trained / TASK).glob("*_test"))[0]), max_iterations=5,
                          run_name="anchored", overrides=[*common, "train.runner.stance_anchor=100"]))
    finally:
        JumpRunner._install_stance_anchor = plain
    train.train(_args(resume=True, load_run=str(sorted((trained / TASK).glob("*_test"))[0]), max_iterations=5,
                      run_name="unanchored", overrides=common))
    assert losses  # the anchor's loss was computed on the mini-batches
    held, free = _stance_drift(trained, "anchored", start), _stance_drift(trained, "unanchored", start)
    assert held < 0.5 * free, (held, free)
    with pytest.raises(ValueError, match="advantage_mask"):
        train.train(_args(resume=True, max_iterations=6, run_name="nomask", overrides=["train.runner.stance_anchor=1"]))
    with pytest.raises(ValueError, match="mirror loss"):
        train.train(_args(resume=True, max_iterations=6, run_name="nomirror", overrides=[
            "train.runner.advantage_mask=before_takeoff", "train.runner.stance_anchor=1"]))


def test_play_exports_policies_that_match_the_actor(trained):
    import play

    summary = play.play(_args(num_envs=4, load_run=None))
    assert summary["num_trials"] == 4
    run = load_run(TASK)
    cfg = run.env_cfg
    cfg.env.num_envs = 4
    env, _ = task_registry.make_env(TASK, env_cfg=cfg, reference=run.reference)
    _, train_cfg = task_registry.get_cfgs(TASK)
    policy, _ = policy_from_checkpoint(env, train_cfg, run.checkpoint)
    obs = env.get_observations()
    obs["policy"][:] = torch.randn_like(obs["policy"])
    expected = policy(obs)
    for name in ("policy.pt", "policy.onnx"):
        exported = load_exported_policy(run.run_dir / "exported" / name)
        for batch in (1, 4):  # the ONNX batch axis is dynamic
            got = exported(obs["policy"][:batch])
            np.testing.assert_allclose(got.numpy(), expected[:batch].numpy(), atol=1e-5)


def test_play_hands_the_library_one_resolved_object(trained, monkeypatch):
    """play.py's namespace stays in the script: the env is built from one RunArgs, the task looked up once."""
    import play
    from legged_jump.utils.helpers import RunArgs
    from legged_jump.utils.task_registry import TaskEntry, TaskRegistry

    seen, lookups = [], []
    make_env, get = TaskEntry.make_env, TaskRegistry.get

    def spy_make_env(self, args=None, env_cfg=None, reference=None):
        seen.append(args)
        return make_env(self, args, env_cfg=env_cfg, reference=reference)

    def spy_get(self, name):
        lookups.append(name)
        return get(self, name)

    monkeypatch.setattr(TaskEntry, "make_env", spy_make_env)
    monkeypatch.setattr(TaskRegistry, "get", spy_get)
    summary = play.play(_args(num_envs=2, load_run=None))
    assert summary["num_trials"] == 2
    assert len(seen) == 1 and type(seen[0]) is RunArgs and seen[0].num_envs == 2 and seen[0].seed == 3
    assert lookups == [TASK]


def test_missing_run_says_where_it_looked(tmp_path, monkeypatch):
    monkeypatch.setenv("LEGGED_JUMP_LOGS", str(tmp_path))
    with pytest.raises(FileNotFoundError, match=str(tmp_path / TASK)):
        load_run(TASK)


def test_video_recorder_writes_an_mp4(tmp_path):
    os.environ.setdefault("MUJOCO_GL", "egl")
    from legged_jump.rl.playback import VideoRecorder, rollout_jump

    cfg, _ = task_registry.get_cfgs(TASK)
    cfg.env.num_envs = 2
    env, _ = task_registry.make_env(TASK, env_cfg=cfg)
    try:
        recorder = VideoRecorder(env.sim.model, width=160, height=120)
    except Exception as exc:  # no EGL / GL on this machine
        pytest.skip(f"headless rendering unavailable: {exc}")
    rollout_jump(env, lambda obs: torch.zeros(2, 12), num_steps=10, on_step=recorder)
    assert len(recorder.frames) == 10 and recorder.frames[0].shape == (120, 160, 3)
    assert recorder.frames[0].std() > 0  # not a blank image
    path = recorder.save(tmp_path / "jump.mp4", fps=50)
    assert path.is_file() and path.stat().st_size > 1000


def test_fields_newer_than_a_run_take_the_base_value_not_the_tasks(tmp_path):
    """A run saved before a training aid existed replays without it, not with today's task default."""
    import yaml

    from legged_jump.rl.playback import read_run_dir
    from legged_jump.utils.config import class_to_dict

    env_cfg, train_cfg = task_registry.get_cfgs(TASK)
    saved = class_to_dict(env_cfg)
    del saved["termination"]["max_tilt"], saved["control"]["feedforward"]
    (tmp_path / "env_cfg.yaml").write_text(yaml.safe_dump(saved))
    (tmp_path / "train_cfg.yaml").write_text(yaml.safe_dump(class_to_dict(train_cfg)))
    loaded, _, _ = read_run_dir(TASK, tmp_path)
    assert env_cfg.termination.max_tilt > 0 and env_cfg.control.feedforward  # today's task defaults
    assert loaded.termination.max_tilt == 0.0 and loaded.control.feedforward is False
    assert loaded.termination.max_base_pos_error == env_cfg.termination.max_base_pos_error  # saved fields kept


def test_std_cap_lowers_the_exploration_std_on_schedule(tmp_path, monkeypatch):
    """``train.runner.std_cap``: rsl-rl samples with the std clamped to the schedule's ceiling (0.4 at the start
    iteration, 0.2 from the end one), while the learned std parameter itself keeps its value."""
    from legged_jump.rl.runner import make_task_runner, std_cap_at

    cap = {"start_iteration": 2, "end_iteration": 4, "start": 0.4, "end": 0.2}
    assert [std_cap_at(i, cap) for i in (0, 1, 2, 3, 4, 9)] == [None, None, 0.4, pytest.approx(0.3), 0.2, 0.2]
    assert std_cap_at(5, dict(cap, end=0.0)) is None  # end 0: off
    monkeypatch.setenv("LEGGED_JUMP_LOGS", str(tmp_path))
    overrides = [f"train.runner.std_cap.{k}={v}" for k, v in cap.items()]
    args = _args(max_iterations=5, overrides=overrides, init_from=None)
    env, _ = task_registry.make_env(TASK, args)
    runner, _, _ = make_task_runner(env, TASK, args)
    seen = []
    update = runner.alg.update

    def spy(*a, **kw):
        seen.append(float(runner.alg.actor.distribution.std.mean()))  # the std of this iteration's rollout
        return update(*a, **kw)

    runner.alg.update = spy
    runner.learn(num_learning_iterations=5)
    assert seen[:2] == [pytest.approx(0.5, abs=0.02)] * 2  # init_std 0.5, no ceiling yet
    assert seen[2:] == [pytest.approx(0.4), pytest.approx(0.3), pytest.approx(0.2)]
    assert float(runner.alg.actor.distribution.std_param.detach().min()) > 0.45


def test_ppo_stores_the_observation_it_acted_on(tmp_path, monkeypatch):
    """rsl-rl's PPO.act keeps a reference to the observation and copies it into its storage after env.step: the
    env must hand out new tensors each step, or the storage pairs a_t with o_t+1 (every run before session 11 did,
    and the update's action distribution then differed from the rollout's by a KL of 0.15-0.25 before any update).
    Checked on a real rollout: the stored observations are the ones the actor saw, and the first mini-batch's KL
    between the rollout's distribution and the update's (the same parameters) is zero."""
    from legged_jump.rl.runner import make_task_runner

    monkeypatch.setenv("LEGGED_JUMP_LOGS", str(tmp_path))
    args = _args(max_iterations=1, overrides=["train.runner.num_steps_per_env=6"], init_from=None)
    env, _ = task_registry.make_env(TASK, args)
    runner, _, _ = make_task_runner(env, TASK, args)
    alg = runner.alg
    acted: list[torch.Tensor] = []
    act = alg.act

    def spy_act(obs):
        acted.append(obs["policy"].clone())
        return act(obs)

    kls: list[float] = []
    kl_of = alg.actor.get_kl_divergence

    def spy_kl(old, new):
        kl = kl_of(old, new)
        kls.append(float(kl.mean()))
        return kl

    stored: list[torch.Tensor] = []
    update = alg.update

    def spy_update(*a, **kw):
        stored.append(alg.storage.observations["policy"].clone())
        return update(*a, **kw)

    alg.act, alg.update = spy_act, spy_update
    alg.actor.get_kl_divergence = spy_kl
    runner.learn(num_learning_iterations=1)
    assert len(acted) == 6 and stored[0].shape[0] == 6
    for t in range(6):
        torch.testing.assert_close(stored[0][t], acted[t], atol=0, rtol=0)
    assert kls[0] == pytest.approx(0.0, abs=1e-9)


def test_compiled_training_writes_checkpoints_that_load_without_compile(tmp_path, monkeypatch):
    """train.runner.compile runs the MLPs through torch.compile in place: a real iteration trains, the actions match
    the plain module's, and the checkpoint's names are the plain ones, so play, evaluation and export load it with
    compile off (strict load)."""
    from legged_jump.rl.runner import make_task_runner

    monkeypatch.setenv("LEGGED_JUMP_LOGS", str(tmp_path))
    args = _args(max_iterations=1, overrides=["train.runner.num_steps_per_env=4", "train.runner.compile=true"],
                 init_from=None)
    env, _ = task_registry.make_env(TASK, args)
    runner, _, _ = make_task_runner(env, TASK, args)
    assert runner.compiled
    runner.learn(num_learning_iterations=1)
    path = tmp_path / "compiled.pt"
    runner.save(str(path))
    saved = torch.load(path, weights_only=False)
    names = [k for part in ("actor_state_dict", "critic_state_dict") for k in saved[part]]
    assert names and not any("_orig_mod" in k for k in names)

    plain_args = _args(max_iterations=1, overrides=["train.runner.num_steps_per_env=4"], init_from=None)
    plain, _, _ = make_task_runner(env, TASK, plain_args)
    assert not plain.compiled
    plain.load(str(path))  # strict
    obs = env.get_observations()
    with torch.inference_mode():
        torch.testing.assert_close(plain.alg.actor(obs), runner.alg.actor(obs), atol=1e-5, rtol=1e-5)
