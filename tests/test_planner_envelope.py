"""benchmarks/planner_envelope.py's bookkeeping: shards, the retry of the sweep's IPOPT failures and how the table
reads a retried target. The solves here are refusals the planner makes before building its NLP (footholds on two
grounds overlapping), so the real planner runs and the test stays fast."""

from __future__ import annotations

import argparse
import csv
import importlib.util
from pathlib import Path

import pytest

from legged_jump import ROOT_DIR

_SPEC = importlib.util.spec_from_file_location("planner_envelope", ROOT_DIR / "benchmarks" / "planner_envelope.py")
envelope = importlib.util.module_from_spec(_SPEC)
_SPEC.loader.exec_module(envelope)


def _write(path: Path, rows: list[dict], fields=envelope.FIELDS) -> None:
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)


def _row(d: float, y: float, z: float, outcome: str, status: str, iterations: int = 0) -> dict:
    return {"distance": d, "lateral": y, "height": z, "outcome": outcome, "status": status,
            "iterations": iterations, "cpu_s": 1.0, "wall_s": 1.0, "reason": ""}


def test_parse_shard() -> None:
    assert envelope.parse_shard("1/2") == (0, 2)
    assert envelope.parse_shard("2/2") == (1, 2)
    for bad in ("0/2", "3/2", "a/b", "2"):
        with pytest.raises(argparse.ArgumentTypeError):
            envelope.parse_shard(bad)


def test_retry_solves_the_infeasible_rows_and_the_table_reads_them(tmp_path: Path) -> None:
    sweep = tmp_path / "env.csv"
    # two targets the sweep's CPU cap stopped (the fixture says so; the planner refuses both before IPOPT), one solved
    _write(sweep, [
        _row(0.0, 0.0, -0.05, "infeasible", "Maximum_CpuTime_Exceeded", 80),
        _row(0.2, 0.0, -0.05, "infeasible", "Maximum_CpuTime_Exceeded", 80),
        _row(0.8, 0.0, 0.0, "solved", "Solve_Succeeded", 33),
    ])
    assert [t.distance for t in envelope.retry_targets(sweep)] == [0.0, 0.2]

    envelope.retry(sweep, max_cpu=5.0, shard=(1, 2))  # the second shard: only the 0.2 m target
    out = envelope.retry_path(sweep)
    assert out.name == "env_retry.csv"
    done = envelope.read_rows(out)
    assert [(float(r["distance"]), r["outcome"], r["status"], float(r["max_cpu_s"])) for r in done] == [
        (0.2, "refused", "Footholds_Overlap", 5.0)]
    assert [t.distance for t in envelope.retry_targets(sweep)] == [0.0]  # resumable: the done one is skipped

    envelope.retry(sweep, max_cpu=5.0)
    assert envelope.retry_targets(sweep) == []
    merged = {float(r["distance"]): r for r in envelope.merged_rows(sweep)}
    assert merged[0.0]["outcome"] == merged[0.2]["outcome"] == "refused"
    assert merged[0.0]["retried"] == "5.0" and merged[0.8]["retried"] == ""
    assert merged[0.8]["outcome"] == "solved"  # the sweep's own rows are untouched
    assert len(envelope.read_rows(sweep)) == 3

    table = envelope.summary(sweep)
    assert "| -0.05 | 2 | 0 | - | Footholds_Overlap: 2 | 0 | 0 / 2 / 0 |" in table
    assert "| +0.00 | 1 | 1 | 33 / 1.0 | 0 | 0 | - |" in table
    png = envelope.plot(sweep, tmp_path / "env.png")
    assert png.stat().st_size > 0
