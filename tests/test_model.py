"""models/nao.xml against docs/nao-facts.md, and the robot standing in C MuJoCo and in MJX."""

import json
import pathlib
import subprocess
import sys

import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjx_cpg import gait, robot

MODELS = pathlib.Path(__file__).resolve().parents[1] / "models"
sys.path.insert(0, str(MODELS))
import build_nao  # noqa: E402


@pytest.fixture(scope="module")
def model():
    return robot.load_model()


def test_generated_xml_is_up_to_date():
    r = subprocess.run([sys.executable, str(MODELS / "build_nao.py"), "--check"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_structure_is_the_papers_21_dof_nao(model):
    hinges = [model.joint(j).name for j in range(model.njnt) if model.jnt_type[j] == 3]
    assert model.nu == 21 and len(hinges) == 22  # L/R HipYawPitch: two joints, one motor
    assert sorted(model.actuator(k).name for k in range(model.nu)) == sorted(gait.JOINTS)
    assert model.body_subtreemass[model.body("torso").id] == pytest.approx(5.30535, abs=1e-4)
    assert model.body_mass[model.body("LForeArm").id] == pytest.approx(0.07761 + 0.18533)
    for name, (lo, hi) in build_nao.RANGES.items():
        np.testing.assert_allclose(model.joint(name).range, (lo, hi), atol=1e-6, err_msg=name)
    np.testing.assert_allclose(model.joint("LHipYawPitch").axis, [0, 0.7071, -0.7071], atol=1e-4)
    np.testing.assert_allclose(model.joint("RHipYawPitch").axis, [0, 0.7071, 0.7071], atol=1e-4)
    for name, axis in (("LKneePitch", [0, 1, 0]), ("RHipRoll", [1, 0, 0]),
                       ("LElbowRoll", [0, 0, 1]), ("RElbowYaw", [1, 0, 0])):
        np.testing.assert_allclose(model.joint(name).axis, axis, err_msg=name)
    eq = model.equality("HipYawPitch_coupling")
    assert {model.joint(eq.obj1id[0]).name, model.joint(eq.obj2id[0]).name} == {
        "LHipYawPitch", "RHipYawPitch"}


def test_right_side_mirrors_left(model):
    for left in ("LThigh", "LTibia", "LFoot", "LBiceps", "LPelvis"):
        lb, rb = model.body(left), model.body("R" + left[1:])
        np.testing.assert_allclose(rb.ipos, lb.ipos * [1, -1, 1], atol=1e-9)
        assert rb.mass == lb.mass
        np.testing.assert_allclose(rb.inertia, lb.inertia, rtol=1e-9)


def test_leg_offsets_and_sole(model):
    d = mujoco.MjData(model)
    mujoco.mj_kinematics(model, d)  # zero pose: straight legs
    torso = d.body("torso").xpos
    for side, y in (("L", 0.05), ("R", -0.05)):
        np.testing.assert_allclose(d.body(side + "Pelvis").xpos - torso, [0, y, -0.085], atol=1e-9)
        sole = d.site(side + "Sole").xpos - torso
        assert sole[2] == pytest.approx(-0.3331, abs=1e-4)  # 85 + 100 + 102.9 + 45.19 mm


def test_fsr_sites_at_published_positions(model):
    for side, table in (("L", build_nao.FSR_LEFT), ("R", build_nao.FSR_RIGHT)):
        for name, (x, y) in table.items():
            np.testing.assert_allclose(model.site(f"{side}Fsr{name}").pos,
                                       [x, y, -0.04519], atol=1e-9)


def test_batched_walks_touch_the_floor_with_the_soles_alone(model):
    lean = robot.load_model(lean=True)
    assert lean.npair == 8
    assert np.all(lean.geom_contype == 0) and np.all(lean.geom_conaffinity == 0)
    floor = lean.geom("floor").id
    assert set(lean.pair_geom1) == {floor}
    assert all("Foot" in lean.geom(g).name for g in lean.pair_geom2)
    # the recorded walks' model adds every geom outside the feet (12), none of the feet's
    assert model.npair == 8 + 12 and set(model.pair_geom1) == {floor}
    spheres = {lean.geom(g).name for g in lean.pair_geom2}
    others = [g for g in model.pair_geom2 if model.geom(g).name not in spheres]
    bodies = {model.body(model.geom_bodyid[g]).name for g in others}
    assert len(bodies) == 12 and not bodies & set(robot.FOOT_BODIES)


def test_a_fallen_robot_lies_on_the_floor_and_the_walk_before_is_unchanged(model):
    """A gait that falls (the paper's 5 cm/s one at K_f 0.5), 4 s in C MuJoCo: the soles-only
    model lets the torso sink through the floor after the fall, the recorded walks' model holds
    it on the floor; up to the fall both walk the same."""
    from mjx_cpg import controller, rollout, tables

    e = tables.paper_table().entry(5.0)
    ind = controller.Individual.build(e.genes, e.xi, 0.5)
    sc = rollout.Scenario(duration=4.0)
    walks = [rollout.rollout_mujoco(m, robot.RobotIndex.resolve(m), ind, sc, record=True)
             for m in (model, robot.load_model(lean=True))]
    (acc, rec), (acc_lean, rec_lean) = walks
    fall = float(acc.fall_time)
    assert 1.0 < fall < 3.0 and float(acc_lean.fall_time) == fall
    k = int(round(fall / sc.control_dt)) - 1  # the record's row of the fall tick
    np.testing.assert_array_equal(np.asarray(rec.qpos)[:k], np.asarray(rec_lean.qpos)[:k])
    torso_z, lean_z = np.asarray(rec.qpos)[:, 2], np.asarray(rec_lean.qpos)[:, 2]
    assert torso_z.min() > 0.03 and lean_z.min() < 0.0


def test_actuator_order_mapping(model):
    idx = robot.RobotIndex.resolve(model)
    values = jnp.arange(len(gait.JOINTS), dtype=jnp.float32)
    ctrl = np.asarray(idx.ctrl_from_targets(values))
    for k in range(model.nu):
        assert ctrl[k] == gait.JOINTS.index(model.actuator(k).name)


def test_servos_follow_a_1hz_sine():
    r = subprocess.run([sys.executable, str(MODELS / "servo_check.py"), "--json"],
                       capture_output=True, text=True, check=True)
    for row in json.loads(r.stdout):
        assert abs(row["amplitude_ratio"] - 1) < 0.06, row
        assert 0 < row["lag_deg"] < 10, row


def stand_check(trajectory_z, tilt_deg, fsr_sum, weight):
    assert np.ptp(trajectory_z) < 0.005  # torso moved less than 5 mm vertically in 5 s
    assert tilt_deg.max() - tilt_deg.min() < 1.0
    assert fsr_sum == pytest.approx(weight, rel=0.02)  # the feet carry the whole robot


def test_holds_stand_for_5s_in_c_mujoco(model):
    idx = robot.RobotIndex.resolve(model)
    d = robot.stand_data(model, idx)
    zs, tilts = [], []
    for _ in range(1000):
        mujoco.mj_step(model, d)
        zs.append(d.qpos[2])
        tilts.append(np.degrees(np.arccos(d.xmat[1][8])))
    weight = model.body_subtreemass[1] * 9.81
    stand_check(np.array(zs), np.array(tilts), d.sensordata[list(idx.fsr_adr)].sum(), weight)
    assert abs(d.qpos[0] - model.key("stand").qpos[0]) < 0.005


def test_lean_model_keeps_the_fsrs_and_the_physics(model):
    lean = robot.load_model(lean=True)
    names = {lean.sensor(k).name for k in range(lean.nsensor)}
    assert not names & set(robot.IMU_SENSORS + robot.TRUTH_SENSORS)
    assert model.ncam and model.nlight and lean.ncam == lean.nlight == 0
    assert lean.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS
    assert lean.nsensor == model.nsensor - len(robot.IMU_SENSORS + robot.TRUTH_SENSORS)
    with_imu = robot.load_model(lean=True, imu=True)  # for the posture and reset controllers
    assert with_imu.nsensor == lean.nsensor + len(robot.IMU_SENSORS)
    idx, lean_idx = robot.RobotIndex.resolve(model), robot.RobotIndex.resolve(lean)
    assert lean_idx.accel_adr == lean_idx.gyro_adr == -1
    datas = []
    for m, i in ((model, idx), (lean, lean_idx)):
        d = robot.stand_data(m, i)
        d.ctrl[:] += 0.05  # move every servo: contacts shift, so the FSRs change
        mujoco.mj_step(m, d, nstep=200)
        datas.append((d, robot.observe_data(i, d).sensors))
    (d_full, obs_full), (d_lean, obs_lean) = datas
    np.testing.assert_array_equal(d_full.qpos, d_lean.qpos)
    np.testing.assert_array_equal(obs_full.fsr, obs_lean.fsr)
    assert obs_lean.accel is None and obs_lean.gyro is None
    assert obs_full.accel.shape == (3,) and float(jnp.linalg.norm(obs_full.accel)) > 0.1

