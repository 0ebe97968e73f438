"""The numpy controller against the jax one, and the trajectory export."""

import json
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_cpg import cli, controller, export, gait, robot, rollout, standalone, tables

E5 = tables.paper_table().entry(5.0)


def f32(x):
    """The jax controller holds gait parameters in float32: the numpy one gets the same values."""
    return np.float64(np.float32(x))


def test_standalone_imports_neither_jax_nor_mujoco():
    code = ("import sys; import mjx_cpg.standalone; "
            "print(any(m.split('.')[0] in ('jax', 'mujoco') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "False", out.stderr


def test_the_numpy_closed_loop_refuses_a_posture_average_of_no_time():
    """posture_tau_s <= 0 would divide by zero in the lean's average: refused in one line."""
    from mjx_cpg import feedback

    gains = {**feedback.gains_to_json(feedback.gains()), "posture_tau_s": -0.01}
    with pytest.raises(ValueError, match="posture_tau_s must be above 0 s, got -0.01"):
        standalone.ClosedLoop(list(E5.genes), E5.xi, E5.K_f, gains)


def test_stand_pose_is_the_models_keyframe():
    idx = robot.RobotIndex.resolve(robot.load_model())
    model = {gait.JOINTS[j]: v for j, v in zip(idx.joint_of_actuator, idx.stand_ctrl)}
    assert model == pytest.approx(standalone.STAND_POSE, abs=1e-9)


def test_open_loop_matches_the_jax_controller_over_30_s():
    """30 s of the jax controller's ticks (controller.tick through rollout.open_loop_controls,
    in float64) and of the numpy controller agree within 1e-6 rad at every tick."""
    idx = robot.RobotIndex.resolve(robot.load_model())
    sc = rollout.Scenario(duration=30.0)
    with jax.enable_x64(True):
        ind = controller.Individual.build(E5.genes, E5.xi, E5.K_f)
        ctrl = np.asarray(jax.jit(rollout.open_loop_controls, static_argnums=(1, 2))(
            ind, idx, sc))
    c = standalone.Controller([f32(g) for g in E5.genes], f32(E5.xi), f32(E5.K_f))
    q = c.trajectory(30.0)[:, list(idx.joint_of_actuator)]
    assert q.shape == ctrl.shape == (3000, 21)
    assert np.abs(q - ctrl).max() < 1e-6
    assert np.ptp(q[1000:, list(idx.joint_of_actuator).index(gait.JOINTS.index("LHipPitch"))]) > 0.1


def test_feedback_inputs_act_as_in_the_jax_controller(monkeypatch):
    """Neuron inputs f, a modulated bias1 (moving the stand pose's hip pitch too) and xi,
    turning (k5 0.2) and a phase reset at tick 1500, given to both: the numpy controller and the
    package's jax controller (controller.tick, float64, its feedback controllers replaced by
    these modulations: what tick does with an Effect is under test) agree within 1e-6 rad at
    every tick over 30 s."""
    from mjx_cpg import feedback

    n = 3000
    k = np.arange(n)
    f = 0.05 * np.sin(2 * np.pi * k / 173.0)
    bias1 = f32(E5.genes[6]) + 0.05 * np.sin(2 * np.pi * k / 611.0)
    xi = f32(E5.xi) * (0.8 + 0.2 * np.cos(2 * np.pi * k / 997.0))
    reset = k == 1500
    idx = robot.RobotIndex.resolve(robot.load_model())
    order = [gait.JOINTS[j] for j in idx.joint_of_actuator]
    c = standalone.Controller([f32(g) for g in E5.genes], f32(E5.xi), f32(E5.K_f), k5=f32(0.2))
    mine = np.array([[row[j] for j in order] for row in (
        c.step(f=[f[i], f[i], -f[i], -f[i]], bias1=bias1[i], xi=xi[i],
               reset_phase_deg=120.0 if reset[i] else None) for i in range(n))])
    with jax.enable_x64(True):
        ind = jax.tree.map(lambda a: jnp.asarray(a, jnp.float64),
                           controller.Individual.build(E5.genes, E5.xi, E5.K_f, k5=0.2))
        mods = jax.tree.map(jnp.asarray, (f, bias1, xi, reset))
        zero = jnp.zeros((), jnp.float64)

        def modulated(sw, st, s, g, bias1_0, xi_0, phase_deg, t, ramp, ramp_rate, dt):
            i = jnp.round(t / dt).astype(jnp.int32)
            fi, b1, x, r = (a[i] for a in mods)
            return st, feedback.Effect(
                bias1=b1, stand_hip_pitch=b1 - bias1_0, xi=x, f=jnp.stack([fi, fi, -fi, -fi]),
                reset_to=jnp.asarray(120.0, jnp.float64), reset_now=r,
                detected=jnp.asarray(False), held=jnp.asarray(False), push_signal=zero,
                mu_x_cm=zero, f_left=zero,
                f_right=zero)

        monkeypatch.setattr(feedback, "update", modulated)
        s = robot.Sensors(fsr=jnp.zeros(8), accel=jnp.zeros(3), gyro=jnp.zeros(3),
                          encoders=jnp.zeros(len(order)), corners_body=jnp.zeros((8, 3)))
        sw = feedback.Switches(turn=True)
        step = jax.jit(lambda st, t: controller.tick(ind, st, s, t, idx, sw, 0.01, 1.0)[:2])
        _, ref = jax.lax.scan(lambda st, i: step(st, i * 0.01), controller.init(ind, s),
                              jnp.arange(n))
    ref = np.asarray(ref)
    assert mine.shape == ref.shape == (n, 21)
    assert np.abs(mine - ref).max() < 1e-6


def test_the_numpy_closed_loop_matches_the_jax_controller_on_recorded_readings():
    """A 15 s C MuJoCo walk of the paper's 5 cm/s gait with every controller on and the paper's
    push, its readings recorded (FSRs, accelerometer, gyro, sole corners): replayed into the
    jax controller (controller.tick, float64) and into standalone.ClosedLoop, the joint targets
    agree within 1e-5 rad at every tick; the walk exercised every controller (a reset, a
    shortened stride, posture corrections with a warm-up, stepping inputs, a posture hold after
    the push)."""
    from mjx_cpg import feedback, objectives, world

    lean = objectives.measured_lean(tuple(E5.genes), E5.xi, E5.K_f)
    g = feedback.gains(theta_ref=lean, kappa_cm=4.0, posture_tau_s=0.7, posture_warmup_s=1.0,
                       posture_hold_s=1.0, posture_hold_threshold=5.0)
    sw = feedback.Switches.parse("all")
    m = robot.load_model(imu=True)
    idx = robot.RobotIndex.resolve(m)
    ind = controller.Individual.build(E5.genes, E5.xi, E5.K_f, gains=g,
                                      push=world.parse_push("paper"))
    sc = rollout.Scenario(duration=15.0, feedback=sw)
    _, rec = rollout.rollout_mujoco(m, idx, ind, sc, record=True)
    readings = jax.tree.map(np.asarray, rec.sensors)
    assert rec.trace.reset.sum() >= 1 and (rec.trace.xi < f32(E5.xi) - 1e-3).any()
    with jax.enable_x64(True):
        ind64 = jax.tree.map(lambda a: jnp.asarray(a, jnp.float64), ind)
        cast = lambda a: jnp.asarray(a, jnp.float64)  # noqa: E731
        first = jax.tree.map(lambda a: cast(a[0]), readings)
        step = jax.jit(lambda st, s, t: controller.tick(ind64, st, s, t, idx, sw, 0.01, 1.0))

        def tick(st, a):
            k, s = a
            st, ctrl, tr = step(st, s, k * 0.01)
            return st, (ctrl, tr.bias1, tr.f_left)

        _, (ref, bias1, _) = jax.lax.scan(tick, controller.init(ind64, first), (
            jnp.arange(1500), jax.tree.map(cast, readings)))
    gains = {k: v for k, v in feedback.gains_to_json(g).items()}
    c = standalone.ClosedLoop([f32(x) for x in E5.genes], f32(E5.xi), f32(E5.K_f), gains)
    order = [gait.JOINTS[j] for j in idx.joint_of_actuator]
    mine = []
    for k in range(1500):
        out = c.step(readings.fsr[k], readings.accel[k], readings.gyro[k],
                     readings.corners_body[k])
        mine.append([out[j] for j in order])
    mine, ref = np.asarray(mine), np.asarray(ref)
    assert np.abs(mine - ref).max() < 1e-5
    assert standalone.GAIN_FIELDS == feedback.FIELDS
    assert c.resets >= 1 and np.ptp(np.asarray(bias1)) > 0.02
    assert np.sum(np.asarray(bias1) == np.float64(f32(E5.genes[6]))) >= 90  # held a second


def test_export_writes_csv_naoqi_and_json(tmp_path):
    t, q = export.trajectory(E5, 2.0)
    for fmt in export.FORMATS:
        out = tmp_path / f"walk.{fmt}"
        assert export.main(["paper", "--speed", "5", "--seconds", "2", "--format", fmt,
                            "--out", str(out)]) == 0
        if fmt == "csv":
            rows = np.loadtxt(out, delimiter=",", skiprows=1)
            header = out.read_text().splitlines()[0].split(",")
            assert header[0] == "t" and "LHipYawPitch" in header and len(header) == 22
            assert rows.shape == (200, 22)
            np.testing.assert_allclose(rows[:, 1:], q, atol=1e-6)
            np.testing.assert_allclose(np.diff(rows[:, 0]), 0.01, atol=1e-9)
        else:
            doc = json.loads(out.read_text())
            assert doc["names"] == list(standalone.NAOQI_NAMES)
            assert len(doc["angleLists"]) == 21 and len(doc["angleLists"][0]) == 200
            times = np.asarray(doc["timeLists"][0])
            assert times[0] == pytest.approx(0.01) and np.all(np.diff(times) > 0)
            np.testing.assert_allclose(np.asarray(doc["angleLists"]).T, q, atol=1e-6)
            if fmt == "json":
                assert doc["K_f"] == E5.K_f and doc["genes"]["bias1"] == E5.genes[6]
                assert doc["feedback"] == E5.extra["feedback"]  # ClosedLoop's gains
                standalone.ClosedLoop(doc["genes"], doc["xi"], doc["K_f"], doc["feedback"])


@pytest.mark.parametrize("args, message", [
    (["--speed", "4"], "no entry for 4 cm/s"),
    (["--seconds", "0.004"], "--seconds must be within"),
    (["--turn", "5"], "--turn must be within"),
    (["--out", "/nonexistent/walk.csv"], "does not exist"),
])
def test_export_bad_input_is_one_line_exit_2_and_overwrites_nothing(tmp_path, args, message,
                                                                     capsys):
    out = tmp_path / "walk.csv"
    out.write_text("keep me\n")
    argv = ["paper", "--speed", "5", "--out", str(out), *args]
    assert cli.run(export.main, argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert out.read_text() == "keep me\n"


def test_export_unknown_format_exits_2(tmp_path):
    r = subprocess.run([sys.executable, "-m", "mjx_cpg.export", "paper", "--speed", "5",
                        "--format", "bvh", "--out", str(tmp_path / "x")], capture_output=True,
                       text=True)
    assert r.returncode == 2 and "invalid choice: 'bvh'" in r.stderr
    assert "Traceback" not in r.stderr
