"""Training curves: a resumed run replaces the earlier run's iterations and continues its wall clock."""

from __future__ import annotations

import time

import numpy as np

from legged_jump.rl.curves import plot_curves, read_scalars


def _write(run_dir, steps, value):
    from torch.utils.tensorboard import SummaryWriter

    w = SummaryWriter(str(run_dir))
    t0 = time.time()
    for i, step in enumerate(steps):
        w.add_scalar("Train/mean_reward", value + step, step, walltime=t0 + 2.0 * i)
    w.close()


def test_resumed_run_replaces_overlap_and_skips_the_gap(tmp_path):
    _write(tmp_path / "a", range(0, 10), 0.0)  # iterations 0..9, 2 s apart
    _write(tmp_path / "b", range(5, 8), 100.0)  # resumed from checkpoint 4, written much later
    data = read_scalars([tmp_path / "a", tmp_path / "b"], tags=("Train/mean_reward",))["Train/mean_reward"]
    np.testing.assert_array_equal(data[:, 0], [0, 1, 2, 3, 4, 5, 6, 7])
    np.testing.assert_allclose(data[:5, 2], [0, 1, 2, 3, 4])
    np.testing.assert_allclose(data[5:, 2], [105, 106, 107])  # the resumed run's values
    np.testing.assert_allclose(data[:, 1], [0, 2, 4, 6, 8, 8, 10, 12], atol=1e-3)  # no gap between the runs
    out = plot_curves({"Train/mean_reward": data}, tmp_path / "c.png")
    assert out.is_file() and out.stat().st_size > 1000


def test_play_sweep_orders_checkpoints_and_rejects_unnamed(tmp_path):
    import json

    import pytest

    from legged_jump.rl.curves import plot_play_sweep

    files = []
    for it, rate in ((100, 0.9), (0, 0.0), (50, 0.3)):
        f = tmp_path / f"{it}.json"
        f.write_text(json.dumps({"checkpoint": f"run/model_{it}.pt", "survival_rate": rate, "distance_mean": 1.0,
                                 "distance_min": 0.5, "distance_p10": 0.8, "num_trials": 100}))
        files.append(f)
    out = plot_play_sweep(files, tmp_path / "sweep.png")
    assert out.stat().st_size > 1000
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"survival_rate": 1.0}))
    with pytest.raises(ValueError, match="model_<it>.pt"):
        plot_play_sweep([bad], tmp_path / "x.png")
