"""JumpReference: file round trip, validation on load, interpolation and the shipped default plans."""

from __future__ import annotations

import json
import os
import stat

import numpy as np
import pytest

from legged_jump import REFERENCES_DIR
from legged_jump.planning import (
    DEFAULT_PLANS,
    JumpReference,
    ReferenceFileError,
    default_plan_cfg,
    default_robot,
)
from legged_jump.planning.config import plan_hash
from legged_jump.planning.reference import SAMPLE_FIELDS

FIELDS = ["t", *SAMPLE_FIELDS]


@pytest.fixture(scope="module")
def ref() -> JumpReference:
    return JumpReference.load(REFERENCES_DIR / "jump_forward_0.8.npz")


def _rewrite(src, dst, **changes):
    """Copy a reference file with some raw arrays replaced (None deletes the entry)."""
    with np.load(src, allow_pickle=False) as npz:
        data = {k: npz[k] for k in npz.files}
    for k, v in changes.items():
        if v is None:
            data.pop(k)
        else:
            data[k] = v
    np.savez(dst, **data)
    return dst


@pytest.mark.parametrize("name", list(DEFAULT_PLANS))
def test_shipped_plans_load_and_are_current(name):
    """The shipped files are what the planner would produce now (same hash); else regenerate them with
    ``python -m legged_jump.planning --regenerate-defaults``."""
    shipped = JumpReference.load(REFERENCES_DIR / name)
    expected = plan_hash(DEFAULT_PLANS[name], default_plan_cfg(name), default_robot().fingerprint())
    assert shipped.meta["cfg_hash"] == expected, "stale shipped plan: run --regenerate-defaults"
    assert shipped.meta["solver"]["status"] == "Solve_Succeeded"
    assert shipped.target["landing"] == DEFAULT_PLANS[name].landing


def test_contract_fields(ref):
    n = ref.num_samples
    assert ref.t[0] == 0.0 and np.all(np.diff(ref.t) > 0)
    assert ref.com_pos.shape == ref.com_vel.shape == ref.base_pos.shape == (n, 3)
    assert ref.base_quat.shape == (n, 4) and ref.joint_pos.shape == (n, 12)
    assert ref.foot_pos.shape == ref.grf.shape == (n, 4, 3)
    assert ref.contact.shape == (n, 4) and ref.contact.dtype == bool
    assert 0.0 < ref.t_takeoff < ref.t_touchdown < ref.duration
    assert ref.duration == pytest.approx(ref.t_touchdown + 1.0)  # default hold time
    assert {"cfg_hash", "robot", "solver", "cfg"} <= set(ref.meta)
    assert {"status", "solve_time", "iterations"} <= set(ref.meta["solver"])
    assert ref.meta["robot"]["mass"] == pytest.approx(default_robot().mass)
    for key in ("stance_t", "stance_com_pos", "stance_q", "stance_grf", "flight_t", "flight_com_pos"):
        assert key in ref.knots


def test_save_load_round_trip(ref, tmp_path):
    path = ref.save(tmp_path / "sub" / "plan.npz")
    back = JumpReference.load(path)
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(back, name), getattr(ref, name))
    assert back.meta == ref.meta and back.target == ref.target
    assert back.t_takeoff == ref.t_takeoff and back.t_touchdown == ref.t_touchdown
    assert set(back.knots) == set(ref.knots)
    for k in ref.knots:
        np.testing.assert_array_equal(back.knots[k], ref.knots[k])
    # atomic write leaves no temporary file behind, with ordinary permissions
    assert [p.name for p in path.parent.iterdir()] == ["plan.npz"]
    assert stat.S_IMODE(os.stat(path).st_mode) & 0o044


def test_metadata_is_readable_json(ref, tmp_path):
    path = ref.save(tmp_path / "plan.npz")
    with np.load(path, allow_pickle=False) as npz:
        meta = json.loads(str(npz["meta_json"]))
    assert meta["solver"]["status"] == "Solve_Succeeded"


def test_resample_uniform_keeps_knots(ref):
    r = ref.resample(0.02)
    assert np.allclose(np.diff(r.t), 0.02)
    assert r.t[0] == 0.0 and r.duration <= ref.duration + 1e-12 and r.duration > ref.duration - 0.02
    assert r.knots is ref.knots or set(r.knots) == set(ref.knots)
    assert r.meta["cfg_hash"] == ref.meta["cfg_hash"] and r.meta["resampled_dt"] == 0.02
    assert r.t_takeoff == ref.t_takeoff and r.t_touchdown == ref.t_touchdown
    np.testing.assert_allclose(np.linalg.norm(r.base_quat, axis=1), 1.0)
    np.testing.assert_array_equal(r.contact[:, 0], (r.t <= ref.t_takeoff) | (r.t >= ref.t_touchdown))
    # linear interpolation: samples lie between the neighbouring original samples
    i = 10
    j = np.searchsorted(ref.t, r.t[i]) - 1
    s = (r.t[i] - ref.t[j]) / (ref.t[j + 1] - ref.t[j])
    np.testing.assert_allclose(r.joint_pos[i], (1 - s) * ref.joint_pos[j] + s * ref.joint_pos[j + 1])
    with pytest.raises(ValueError):
        ref.resample(0.0)


def test_at_interpolates_and_clamps(ref):
    first, last = ref.at(-1.0), ref.at(ref.duration + 5.0)
    np.testing.assert_array_equal(first["base_pos"], ref.base_pos[0])
    np.testing.assert_array_equal(last["joint_pos"], ref.joint_pos[-1])
    mid = ref.at(ref.t[5])
    np.testing.assert_allclose(mid["com_pos"], ref.com_pos[5])
    assert mid["com_pos"].shape == (3,) and mid["foot_pos"].shape == (4, 3) and mid["contact"].shape == (4,)
    assert mid["contact"].all() and not ref.at(0.5 * (ref.t_takeoff + ref.t_touchdown))["contact"].any()
    many = ref.at(np.array([0.0, 0.1, 0.2]))
    assert many["joint_pos"].shape == (3, 12)


def test_load_missing_file(tmp_path):
    with pytest.raises(ReferenceFileError, match="no such reference file"):
        JumpReference.load(tmp_path / "nope.npz")


def test_load_corrupt_file(tmp_path, ref):
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"this is not a zip archive")
    with pytest.raises(ReferenceFileError, match="not a readable"):
        JumpReference.load(garbage)
    good = ref.save(tmp_path / "good.npz")
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(ReferenceFileError):
        JumpReference.load(truncated)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"joint_pos": None}, "missing fields"),
        ({"joint_pos": np.zeros((5, 12))}, "joint_pos has shape"),
        ({"t": None}, "missing fields"),
        ({"format_version": np.array(99)}, "format version"),
        ({"meta_json": np.array("{not json")}, "not valid JSON"),
        ({"contact": np.zeros((10, 4))}, "contact"),
        ({"t_touchdown": np.array(-1.0)}, "t_takeoff"),
    ],
)
def test_load_rejects_mismatched_content(tmp_path, changes, message):
    path = _rewrite(REFERENCES_DIR / "jump_forward_0.8.npz", tmp_path / "bad.npz", **changes)
    with pytest.raises(ReferenceFileError, match=message):
        JumpReference.load(path)


def test_load_rejects_bad_values(tmp_path, ref):
    t = ref.t.copy()
    t[3] = t[2]
    with pytest.raises(ReferenceFileError, match="increase strictly"):
        JumpReference.load(_rewrite(REFERENCES_DIR / "jump_forward_0.8.npz", tmp_path / "a.npz", t=t))
    com = ref.com_pos.copy()
    com[4, 0] = np.nan
    with pytest.raises(ReferenceFileError, match="non-finite"):
        JumpReference.load(_rewrite(REFERENCES_DIR / "jump_forward_0.8.npz", tmp_path / "b.npz", com_pos=com))
    quat = ref.base_quat * 2.0
    with pytest.raises(ReferenceFileError, match="unit quaternions"):
        JumpReference.load(_rewrite(REFERENCES_DIR / "jump_forward_0.8.npz", tmp_path / "c.npz", base_quat=quat))


def test_load_rejects_wrong_hash():
    with pytest.raises(ReferenceFileError, match="does not match"):
        JumpReference.load(REFERENCES_DIR / "jump_forward_0.8.npz", expect_hash="0" * 16)


# ---------------------------------------------------------------- the inverse-dynamics feedforward (issue 11)
def test_shipped_plans_carry_the_inverse_dynamics_feedforward(ref, tmp_path):
    """``joint_tau`` is on every sample, survives the round trip and resampling, and exceeds -J^T f where the
    motion needs it: the calves near lift-off (rotor armature x qdd and the legs' inertia)."""
    assert ref.joint_tau is not None and ref.joint_tau.shape == (ref.num_samples, 12)
    back = JumpReference.load(ref.save(tmp_path / "plan.npz"))
    np.testing.assert_array_equal(back.joint_tau, ref.joint_tau)
    assert ref.resample(0.02).joint_tau.shape[1] == 12
    n_s = ref.knots["stance_t"].size
    extra = np.abs(ref.joint_tau[:n_s]) - np.abs(ref.knots["stance_tau"])
    assert extra[:, 2::3].max() > 2.0  # the calves need N m more than the centroidal torques near lift-off
    assert np.abs(ref.joint_tau[:n_s]).max() <= 33.5  # and the plan still fits the motors with all of it


def test_inverse_dynamics_is_what_mujoco_needs(ref):
    """Forward dynamics check: with the trunk held on its planned path, the planned ground forces at the contact
    points and the feedforward on the joints, MuJoCo's joint accelerations are the plan's (mid-stance)."""
    import mujoco

    robot = default_robot()
    m = robot._id_model
    d = mujoco.MjData(m)
    n_s = ref.knots["stance_t"].size
    t, q = ref.t[:n_s], ref.joint_pos[:n_s]
    qd = np.gradient(q, t, axis=0)
    qdd = np.gradient(qd, t, axis=0)
    base_v = np.gradient(ref.base_pos[:n_s], t, axis=0)
    calves = [int(m.site_bodyid[s]) for s in robot.foot_site_ids]
    for k in (n_s // 4, n_s // 2, 3 * n_s // 4):
        d.qpos[:3], d.qpos[3:7], d.qpos[robot.qpos_adr] = ref.base_pos[k], (1, 0, 0, 0), q[k]
        d.qvel[:] = 0.0
        d.qvel[:3], d.qvel[robot.dof_adr] = base_v[k], qd[k]
        mujoco.mj_forward(m, d)
        frc = np.zeros(m.nv)
        for i, (sid, body) in enumerate(zip(robot.foot_site_ids, calves, strict=True)):
            point = d.site_xpos[sid] - np.array([0.0, 0.0, robot.foot_radius])
            mujoco.mj_applyFT(m, d, ref.grf[k, i], np.zeros(3), point, body, frc)
        tau = ref.joint_tau[k] - robot._frictionloss * np.tanh(qd[k] / 0.1)
        frc[robot.dof_adr] += tau
        # the free trunk's equations: prescribe its planned acceleration, solve the joints' from M qdd = f - c
        mujoco.mj_fullM(m, d, full := np.zeros((m.nv, m.nv)))
        rhs = frc + d.qfrc_passive - d.qfrc_bias
        base_a = np.gradient(base_v, t, axis=0)[k]
        j = robot.dof_adr
        acc_j = np.linalg.solve(full[np.ix_(j, j)], rhs[j] - full[np.ix_(j, [0, 1, 2])] @ base_a)
        np.testing.assert_allclose(acc_j, qdd[k], atol=1.0)  # rad/s^2, against joint accelerations of ~100-300


def test_dynamically_consistent_plan_leaves_the_trunk_balanced(ref):
    """mj_inverse with the trunk level: the ground forces balance the legs' momentum, so mid-stance the trunk
    needs (almost) no external moment (the zero-moment plan of PLANNER_VERSION 2 left up to 5.3 N m)."""
    robot = default_robot()
    _, residual = robot.inverse_dynamics(ref.t, ref.base_pos, ref.joint_pos, ref.grf, (ref.t_takeoff, ref.t_touchdown))
    n_s = ref.knots["stance_t"].size
    assert np.abs(residual[5 : n_s - 5, 3:]).max() < 0.5  # N m
    # N, against 120-450 N of ground force (second differences of the knots' trunk path, not the plan)
    assert np.abs(residual[5 : n_s - 5, :3]).max() < 15.0


def test_interval_mean_preserves_the_impulse(ref):
    """The exact mean of the piecewise-linear record over an interval (the substep feedforward): its integral over
    consecutive intervals is the record's integral (trapezoid), with constant extension outside the record."""
    dt = 0.005
    t0 = np.arange(-0.1, ref.duration + 0.1, dt)
    means = ref.interval_mean("joint_tau", t0, dt)
    inside = (t0 >= 0) & (t0 + dt <= ref.duration + 1e-12)
    total = means[inside].sum(axis=0) * dt
    start, end = t0[inside][0], t0[inside][-1] + dt
    pts = np.unique(np.concatenate([[start, end], ref.t[(ref.t > start) & (ref.t < end)]]))
    vals = np.stack([np.interp(pts, ref.t, ref.joint_tau[:, j]) for j in range(12)], axis=1)
    exact = np.trapezoid(vals, pts, axis=0)
    np.testing.assert_allclose(total, exact, atol=1e-6)
    np.testing.assert_allclose(means[0], ref.joint_tau[0])  # before the record: the first sample
    with pytest.raises(ValueError, match="no 'joint_tau'"):
        JumpReference.load(REFERENCES_DIR / "jump_forward_0.8.npz").__class__.interval_mean(
            _without_tau(ref), "joint_tau", t0, dt)


def _without_tau(ref):
    from dataclasses import replace

    return replace(ref, joint_tau=None)


def test_files_without_joint_tau_still_load(tmp_path, ref):
    """References written before the field (the shipped policy's own plan, for instance) load with None."""
    path = _rewrite(REFERENCES_DIR / "jump_forward_0.8.npz", tmp_path / "old.npz", joint_tau=None)
    assert JumpReference.load(path).joint_tau is None
    bad = _rewrite(REFERENCES_DIR / "jump_forward_0.8.npz", tmp_path / "bad.npz", joint_tau=np.zeros((3, 12)))
    with pytest.raises(ReferenceFileError, match="joint_tau has shape"):
        JumpReference.load(bad)
