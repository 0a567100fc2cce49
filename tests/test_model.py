"""The compiled A1 scene: geometry, mass, PD actuators, terrain attachment, friction bank, errors."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from legged_jump import A1_XML
from legged_jump.sim import LEGS, Box, Terrain, build_model, environment_geoms, friction_bank, set_pd_gains


@pytest.fixture(scope="module")
def flat_model() -> mujoco.MjModel:
    return build_model(kp=20.0, kd=0.5)


def _home_data(m: mujoco.MjModel) -> mujoco.MjData:
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home"))
    mujoco.mj_forward(m, d)
    return d


def test_home_keyframe_puts_feet_below_hips(flat_model: mujoco.MjModel) -> None:
    m = flat_model
    d = _home_data(m)
    trunk = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "trunk")
    assert d.xpos[trunk][2] == pytest.approx(0.27, abs=1e-9)
    signs = {"FR": (1, -1), "FL": (1, 1), "RR": (-1, -1), "RL": (-1, 1)}
    for leg in LEGS:
        foot = d.geom_xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{leg}_foot")] - d.xpos[trunk]
        sx, sy = signs[leg]
        assert foot[2] == pytest.approx(-0.25, abs=0.002), leg
        assert foot[0] == pytest.approx(sx * 0.1805, abs=0.002), leg
        assert foot[1] == pytest.approx(sy * 0.131, abs=0.002), leg


def test_total_mass(flat_model: mujoco.MjModel) -> None:
    assert mujoco.mj_getTotalmass(flat_model) == pytest.approx(12.45, abs=0.01)


def test_gains_are_set_at_load() -> None:
    m = build_model(kp=35.0, kd=[0.1 * i for i in range(12)])
    np.testing.assert_allclose(m.actuator_gainprm[:, 0], 35.0)
    np.testing.assert_allclose(m.actuator_biasprm[:, :3], np.c_[np.zeros(12), -35.0 * np.ones(12),
                                                                 -0.1 * np.arange(12)])
    with pytest.raises(ValueError, match=r"shape \(12,\)"):
        set_pd_gains(m, kp=[1.0, 2.0], kd=0.5)


def test_actuator_force_is_clipped_pd_law() -> None:
    """Random states and targets, gains large enough that many torques hit the +-33.5 N m limit."""
    kp, kd = 80.0, 2.0
    m = build_model(kp=kp, kd=kd)
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    lo, hi = m.jnt_range[1:, 0], m.jnt_range[1:, 1]
    sensors = [m.sensor(f"{m.actuator(i).name}_torque").adr[0] for i in range(m.nu)]
    clipped = 0
    for _ in range(50):
        mujoco.mj_resetDataKeyframe(m, d, 0)
        d.qpos[7:] = rng.uniform(lo, hi)
        d.qvel[:] = rng.normal(0.0, 3.0, m.nv)
        d.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_forward(m, d)
        expected = np.clip(kp * (d.ctrl - d.qpos[7:]) - kd * d.qvel[6:], -33.5, 33.5)
        np.testing.assert_allclose(d.actuator_force, expected, atol=1e-10)
        np.testing.assert_allclose(d.sensordata[sensors], expected, atol=1e-10)
        clipped += int(np.sum(np.abs(expected) == 33.5))
    assert clipped > 50  # the limit was really exercised


def test_missing_model_file_names_the_path(tmp_path) -> None:
    missing = tmp_path / "nope" / "a1.xml"
    with pytest.raises(FileNotFoundError, match="nope/a1.xml"):
        build_model(xml_path=missing)
    assert A1_XML.is_file()


def test_environment_geoms_decide_contact_parameters() -> None:
    m = build_model(terrain=Terrain.discrete_obstacles(seed=1, size=(8.0, 8.0), num_obstacles=20),
                    boxes=[Box.on_ground(1.0, 0.0, 0.1, 0.1, 0.05)])
    env = environment_geoms(m)
    assert [m.geom(i).name for i in env] == ["terrain", "box_0"]
    robot = np.setdiff1d(np.arange(m.ngeom), env)
    assert np.all(m.geom_priority[env] > m.geom_priority[robot].max())


@pytest.mark.parametrize("bad", [0.0, -0.3, 5.01, float("nan")])
def test_friction_outside_range_is_rejected(flat_model: mujoco.MjModel, bad: float) -> None:
    with pytest.raises(ValueError, match=r"friction must lie in \(0, 5"):
        friction_bank(flat_model, [1.0, bad])
    with pytest.raises(ValueError, match="friction"):
        build_model(friction=bad)


def test_friction_bank_changes_contact_friction(flat_model: mujoco.MjModel) -> None:
    """Every contact's sliding friction equals the variant's ground friction, whatever the robot geoms say."""
    frictions = [0.3, 0.75, 1.25, 5.0]
    bank = friction_bank(flat_model, frictions)
    assert flat_model.geom_friction[environment_geoms(flat_model), 0] == pytest.approx(1.0)  # source untouched
    for mu, m in zip(frictions, bank, strict=True):
        d = _home_data(m)
        d.qpos[2] = 0.265  # press the feet into the floor
        mujoco.mj_forward(m, d)
        assert d.ncon >= 4
        np.testing.assert_allclose([d.contact[i].friction[0] for i in range(d.ncon)], mu)


def test_boxes_become_geoms() -> None:
    box = Box.on_ground(0.5, -0.2, 0.15, 0.1, 0.08)
    m = build_model(boxes=[box])
    g = m.geom("box_0")
    np.testing.assert_allclose(m.geom_pos[g.id], [0.5, -0.2, 0.04])
    np.testing.assert_allclose(m.geom_size[g.id], [0.15, 0.1, 0.04])
    assert box.top == pytest.approx(0.08)
