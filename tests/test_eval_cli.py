"""evaluate.py on bad input: one line, no traceback, exit status 1, checked before anything is simulated or
written; results never half-written and never written next to a shipped policy; earlier results scored again.

The CLI runs in-process through ``main`` (fast) where the exception is what matters, and as a real subprocess
where the user-facing line and exit status are.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

import envs  # noqa: F401  (registers the tasks, as evaluate.py does)
from legged_jump import RESOURCES_DIR, ROOT_DIR
from legged_jump.eval import OutputDirError, PolicyFileError
from legged_jump.eval import cli as cli_mod
from legged_jump.eval.cli import main
from legged_jump.eval.report import compare_results, staged_out_dir
from legged_jump.eval.runner import BandCfg
from legged_jump.eval.scenarios import PlankCfg
from legged_jump.eval.suite import EvalCfg

SHIPPED = RESOURCES_DIR / "policies" / "a1_jump_flat"
FAST = ["--task", "a1_jump_flat", "--policy", "zero", "--suite", "flat", "--trials", "1", "--nthread", "1",
        "--no_figures"]


@pytest.fixture
def no_simulation(monkeypatch):
    """Fail the test if the evaluation itself starts: the error must come before any rollout."""
    def forbidden(*args, **kwargs):
        raise AssertionError("the evaluation ran although the input was bad")

    monkeypatch.setattr(cli_mod, "evaluate", forbidden)


def _cli(args: list[str], tmp_path: Path) -> subprocess.CompletedProcess:
    env = {"LEGGED_JUMP_LOGS": str(tmp_path / "logs"), "PATH": "/usr/bin:/bin", "PYTHONPATH": str(ROOT_DIR)}
    return subprocess.run([sys.executable, str(ROOT_DIR / "evaluate.py"), *args], capture_output=True, text=True,
                          cwd=tmp_path, env=env, timeout=300)


# ------------------------------------------------------------------------------------------- --out
def test_existing_out_is_refused_before_simulating_unless_overwrite(tmp_path, no_simulation):
    out = tmp_path / "res"
    out.mkdir()
    (out / "results.json").write_text("{}")
    with pytest.raises(OutputDirError, match="already holds results.*--overwrite"):
        main(FAST + ["--out", str(out)])
    assert (out / "results.json").read_text() == "{}"  # untouched
    run_dir = tmp_path / "run"  # a folder with anything else (a run's checkpoints) is never replaced
    run_dir.mkdir()
    (run_dir / "model_10.pt").write_bytes(b"x")
    with pytest.raises(OutputDirError, match="other files than results.*model_10.pt"):
        main(FAST + ["--out", str(run_dir), "--overwrite"])
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(OutputDirError, match="is a file"):
        main(FAST + ["--out", str(blocker)])
    with pytest.raises(OutputDirError, match="is a file, so no folder"):  # unwritable: a file on the path
        main(FAST + ["--out", str(blocker / "sub" / "res")])
    assert not (blocker.parent / "sub").exists()


def test_overwrite_replaces_old_results_whole(tmp_path, monkeypatch):
    monkeypatch.setenv("LEGGED_JUMP_LOGS", str(tmp_path / "logs"))
    out = tmp_path / "res"
    (out / "figures").mkdir(parents=True)
    (out / "figures" / "stale.png").write_bytes(b"old")
    (out / "results.md").write_text("old")
    paths = main(FAST + ["--out", str(out), "--overwrite"])
    assert paths["json"] == out / "results.json" and paths["json"].is_file()
    assert not (out / "figures").exists()  # a stale figure of the old run does not survive next to new results
    assert (out / "results.md").read_text() != "old"
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []  # no staging left over


def test_a_run_that_fails_half_way_writes_nothing(tmp_path):
    out = tmp_path / "res"
    with pytest.raises(RuntimeError, match="interrupted"), staged_out_dir(out) as stage:
        (stage / "results.json").write_text("{}")
        raise RuntimeError("interrupted")
    assert not out.exists() and list(tmp_path.iterdir()) == []
    out.mkdir()
    (out / "results.json").write_text("kept")
    with pytest.raises(RuntimeError), staged_out_dir(out, overwrite=True) as stage:
        (stage / "results.json").write_text("new")
        raise RuntimeError("interrupted")
    assert (out / "results.json").read_text() == "kept"  # the previous results stay whole


# --------------------------------------------------------------------------------- flag values
@pytest.mark.parametrize("dt, match", [("0", "must be a positive number"), ("-0.001", "must be a positive number"),
                                       ("nan", "must be a positive number"), ("0.003", "does not divide")])
def test_bad_sim_dt_is_refused_clearly(tmp_path, no_simulation, dt, match):
    with pytest.raises(ValueError, match=match):
        main(FAST + ["--sim_dt", dt, "--out", str(tmp_path / "res")])
    assert not (tmp_path / "res").exists()


@pytest.mark.parametrize("flag, value, match", [("--trials", "0", "--trials"), ("--max_envs", "0", "--max_envs"),
                                                ("--nthread", "0", "--nthread")])
def test_bad_counts_are_refused_clearly(tmp_path, no_simulation, flag, value, match):
    with pytest.raises(ValueError, match=match):
        main([*FAST, flag, value, "--out", str(tmp_path / "res")])


@pytest.mark.parametrize("flag, value, match", [
    ("--band_anchor", "nan,0,0", "--band_anchor needs three finite numbers"),
    ("--band_anchor", "0.4,inf,0.1", "--band_anchor needs three finite numbers"),
    ("--band_anchor", "0.4,-1", "--band_anchor needs three finite numbers"),
    ("--band_anchor", "0.4,-1,0.1,0", "--band_anchor needs three finite numbers"),
    ("--band_anchor", "x,y,z", "--band_anchor needs three finite numbers"),
    ("--band_stiffness", "nan", "--band_stiffness must be"), ("--band_stiffness", "inf", "--band_stiffness must be"),
    ("--band_stiffness", "-40", "--band_stiffness must be"),
    ("--band_rest_length", "nan", "--band_rest_length must be"), ("--band_rest_length", "inf", "--band_rest_length"),
    ("--band_rest_length", "-0.8", "--band_rest_length must be"),
    ("--start_platform", "nan", "--start_platform must be"), ("--start_platform", "inf", "--start_platform must be"),
    ("--start_platform", "-0.1", "--start_platform must be"), ("--start_platform", "10", "0.10 is 10 cm"),
    ("--action_noise", "nan", "--action_noise must be"), ("--action_noise", "inf", "--action_noise must be"),
    ("--action_noise", "-0.3", "--action_noise must be"),
    ("--heights", "nan", "--heights: height nan"), ("--heights", "0.05,inf", "--heights: height inf"),
    ("--heights", "-0.05", "--heights: height -0.05"),
    ("--seed", "-1", r"\(--seed\) must be non-negative"),
])
def test_non_finite_or_negative_numbers_are_refused_by_flag(tmp_path, no_simulation, flag, value, match):
    """argparse's float() takes 'nan' and 'inf': a NaN band anchor ran the suite and scored the policy as failed
    (sim_diverged). Every such value is refused by its flag's name, before anything is loaded or written."""
    with pytest.raises(ValueError, match=match):
        main([*FAST, flag, value, "--out", str(tmp_path / "res")])
    assert list(tmp_path.iterdir()) == []


def test_good_band_and_platform_values_pass():
    """The check refuses only what is meaningless: zero (no band pull, no platform) and a negative anchor pass."""
    cfg = cli_mod._eval_cfg_from_args(cli_mod.build_parser().parse_args(
        ["--band_stiffness", "0", "--band_rest_length", "0", "--band_anchor", "0.4,-1.5,-0.1", "--start_platform", "0"]))
    assert (cfg.band.stiffness, cfg.band.rest_length, cfg.band.anchor) == (0.0, 0.0, (0.4, -1.5, -0.1))
    assert cfg.planks.start_platform_height == 0.0


def test_eval_cfg_refuses_a_non_finite_band_or_platform_from_the_api():
    """The library's own entry (EvalCfg) names the field and its flag too: BandCfg / PlankCfg let NaN and inf in."""
    with pytest.raises(ValueError, match="--band_anchor"):
        EvalCfg(band=BandCfg(anchor=(float("nan"), 0.0, 0.0)))
    with pytest.raises(ValueError, match="--band_stiffness"):
        EvalCfg(band=BandCfg(stiffness=float("inf")))
    with pytest.raises(ValueError, match="--start_platform"):
        EvalCfg(planks=PlankCfg(start_platform_height=float("nan")))


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the message of a CPU-only torch")
def test_cuda_device_on_a_cpu_only_torch_is_refused_clearly(tmp_path, no_simulation):
    with pytest.raises(ValueError, match=r"--device cuda:0: this torch .* has no usable CUDA.*--device cpu"):
        main(FAST + ["--device", "cuda:0", "--out", str(tmp_path / "res")])
    with pytest.raises(ValueError, match="not a torch device"):
        main(FAST + ["--device", "gpu", "--out", str(tmp_path / "res")])


@pytest.mark.parametrize("name", ["garbage.onnx", "garbage.pt", "checkpoint"])
def test_unloadable_policy_file_is_refused_by_name(tmp_path, no_simulation, name):
    """Garbage bytes, and a training checkpoint passed as an exported policy."""
    if name == "checkpoint":
        (checkpoint,) = SHIPPED.glob("model_*.pt")
        path = tmp_path / checkpoint.name
        path.write_bytes(checkpoint.read_bytes())
    else:
        path = tmp_path / name
        path.write_bytes(b"not a policy\n")
    with pytest.raises(PolicyFileError, match=rf"--policy {path}: not a loadable") as exc:
        main(["--task", "a1_jump_flat", "--policy", str(path), "--out", str(tmp_path / "res")])
    if path.suffix == ".pt":
        assert "--load_run" in str(exc.value)  # the way to evaluate a checkpoint
    assert not (tmp_path / "res").exists()


@pytest.mark.parametrize("extra, words", [
    (["--sim_dt", "0"], "--sim_dt must be a positive number"),
    (["--policy", "BAD"], "not a loadable ONNX policy"),
    (["--band_anchor", "nan,0,0"], "--band_anchor needs three finite numbers x,y,z"),
    (["--compare", "A,B", "--labels", "x"], "--labels: 1 label given for 2 --compare folders"),
])
def test_script_prints_one_line_and_exits_1(tmp_path, extra, words):
    if "BAD" in extra:
        (tmp_path / "bad.onnx").write_bytes(b"\x00garbage")
        extra = ["--policy", str(tmp_path / "bad.onnx")]
    proc = _cli(FAST + extra + ["--out", str(tmp_path / "res")], tmp_path)
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().count("\n") == 0 and proc.stderr.startswith("error: ") and words in proc.stderr
    assert not (tmp_path / "res").exists()


# ------------------------------------------------------------------------------ shipped policy stays put
def _digest(folder: Path) -> dict[str, str]:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_evaluating_the_shipped_policy_writes_nothing_into_resources(tmp_path, monkeypatch, capsys):
    """The default output of a policy under resources/ goes under logs/, and the shipped files stay byte-identical."""
    monkeypatch.setenv("LEGGED_JUMP_LOGS", str(tmp_path / "logs"))
    before = _digest(SHIPPED)
    listing = sorted(str(p) for p in (RESOURCES_DIR / "policies").rglob("*"))
    paths = main(["--task", "a1_jump_flat", "--load_run", str(SHIPPED), "--suite", "flat", "--trials", "1",
                  "--nthread", "1", "--no_figures"])
    out = tmp_path / "logs" / "eval" / "a1_jump_flat_a1_jump_flat" / "flat"
    assert paths["json"] == out / "results.json" and paths["json"].is_file()
    printed = capsys.readouterr().out
    assert f"Results written to {out.resolve()}" in printed
    assert printed.index("| flat | flat/flat | ") < printed.index("Results written")  # the scores come first
    assert _digest(SHIPPED) == before
    assert sorted(str(p) for p in (RESOURCES_DIR / "policies").rglob("*")) == listing
    res = json.loads(paths["json"].read_text())
    assert res["meta"]["scoring"] == "S/WS/M/F" and res["cells"][0]["counts"]["S"] == 1  # it lands on flat ground


def test_an_exported_policy_file_is_opened_once(tmp_path, monkeypatch):
    """--policy FILE: the file loaded to check it up front is the one the trials run; it is not opened again."""
    from legged_jump.rl import export

    monkeypatch.setenv("LEGGED_JUMP_LOGS", str(tmp_path / "logs"))
    opened = []
    load = export.load_exported_policy

    def counting(path):
        opened.append(Path(path))
        return load(path)

    monkeypatch.setattr(export, "load_exported_policy", counting)
    policy = SHIPPED / "exported" / "policy.onnx"
    paths = main(["--task", "a1_jump_flat", "--policy", str(policy), "--suite", "flat", "--trials", "1",
                  "--nthread", "1", "--no_figures", "--out", str(tmp_path / "res")])
    assert opened == [policy]
    res = json.loads(paths["json"].read_text())
    assert res["meta"]["policy"] == {"kind": "exported", "path": str(policy)}


# -------------------------------------------------------------------------------- scoring again
def test_rescore_turns_an_old_missed_plank_ws_into_a_miss(tmp_path, monkeypatch):
    """A results.json of the S/WS/F scheme (a stable landing beside the plank counted WS, 0.8): --rescore (and
    --compare) score it again from its per-trial records, without simulating."""
    monkeypatch.setenv("LEGGED_JUMP_LOGS", str(tmp_path / "logs"))
    new = main(["--task", "a1_jump_flat", "--policy", "zero", "--suite", "landing", "--scenarios", "front",
                "--heights", "0.05", "--trials", "1", "--nthread", "1", "--no_figures", "--out", str(tmp_path / "a")])
    res = json.loads(new["json"].read_text())
    cell, trial = res["cells"][0], res["cells"][0]["trials"][0]
    assert set(trial["feet_touched_plank"]) == {"FR", "FL"} and "missed_plank" in trial
    # make it the old scheme's record of a stable landing in front of the plank (whatever this trial really did)
    trial.update(outcome="WS", score=0.8, reason="missed_plank", reasons=[],
                 feet_touched_plank={"FR": False, "FL": False}, feet_on_plank_final={"FR": False, "FL": False})
    del trial["missed_plank"], cell["miss_rate"], res["meta"]["scoring"], res["meta"]["thresholds"]["score_missed"]
    cell.update(success_rate=0.8, counts={"S": 0, "WS": 1, "F": 0}, reasons={"missed_plank": 1})
    old = tmp_path / "old"
    old.mkdir()
    (old / "results.json").write_text(json.dumps(res))

    monkeypatch.setattr(cli_mod, "evaluate", lambda *a, **k: pytest.fail("rescoring must not simulate"))
    paths = main(["--rescore", str(old), "--out", str(tmp_path / "re"), "--no_figures"])
    got = json.loads(paths["json"].read_text())
    c = got["cells"][0]
    assert (c["success_rate"], c["miss_rate"], c["counts"]) == (0.0, 1.0, {"S": 0, "WS": 0, "M": 1, "F": 0})
    assert c["trials"][0]["reason"] == "missed_plank" and c["trials"][0]["outcome"] == "M"
    assert got["meta"]["rescored_from"] == "S/WS/F" and got["meta"]["scoring"] == "S/WS/M/F"
    assert "0.00 / 1.00 (0/0/1/0)" in paths["markdown"].read_text()
    assert json.loads((old / "results.json").read_text())["cells"][0]["success_rate"] == 0.8  # source kept
    cmp = main(["--compare", f"{old},{tmp_path / 'a'}", "--labels", "old,new", "--out", str(tmp_path / "cmp"),
                "--no_figures"])
    table = cmp["markdown"].read_text()
    assert "| landing/front@0.05 | 0.00 / 1.00 (0/0/1/0) | " in table and "| landing mean @ 5 cm | 0.00 / 1.00, falls 0.00 |" in table
    # fewer or more labels than folders: refused with both counts, nothing written (they were cut or padded)
    folders = f"{old},{tmp_path / 'a'}"
    for labels, counts in (("old", "1 label given for 2"), ("old,new,third", "3 labels given for 2"),
                           ("old,", "1 label given for 2")):
        with pytest.raises(ValueError, match=f"--labels: {counts} --compare folders"):
            main(["--compare", folders, "--labels", labels, "--out", str(tmp_path / "cmp2"), "--no_figures"])
    with pytest.raises(ValueError, match="--compare takes --labels"):
        main(["--compare", folders, "--label", "x", "--out", str(tmp_path / "cmp2"), "--no_figures"])
    with pytest.raises(ValueError, match="--labels goes with --compare"):
        main(["--rescore", str(old), "--labels", "x,y", "--out", str(tmp_path / "cmp2")])
    with pytest.raises(ValueError, match="1 labels for 2 result folders"):  # the library function itself
        compare_results([old, tmp_path / "a"], tmp_path / "cmp2", ["old"], figures=False)
    assert not (tmp_path / "cmp2").exists()
    with pytest.raises(ValueError, match="needs --out"):
        main(["--rescore", str(old)])


def test_progress_table_reads_checkpoint_folders(tmp_path):
    """legged_jump.eval.progress: one row per <label>_it<N> results folder, iterations in order, figure drawn."""
    from legged_jump.eval.progress import checkpoint_rows, plot_progress, progress_table

    base = ["--task", "a1_jump_flat", "--policy", "zero", "--suite", "flat,landing", "--scenarios", "front",
            "--heights", "0.05", "--trials", "1", "--nthread", "1", "--no_figures"]
    main([*base, "--out", str(tmp_path / "zero_it10")])
    main([*base, "--out", str(tmp_path / "zero_it2")])
    rows = checkpoint_rows(tmp_path)
    assert [r["iteration"] for r in rows["zero"]] == [2, 10]
    r = rows["zero"][0]
    assert r["cells"]["flat/flat"]["counts"]["S"] == 0 and r["landing_mean"] == 0.0  # the zero policy never jumps
    table = progress_table(rows)
    assert "| zero | 2 | 0/1 |" in table and "front@0.05" in table
    assert plot_progress(rows, tmp_path / "p.png").stat().st_size > 5000
    with pytest.raises(FileNotFoundError, match="results.json"):
        checkpoint_rows(tmp_path / "zero_it2" / "figures")
