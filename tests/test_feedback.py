"""The feedback controllers (section II.C-E) on hand-made sensor readings, and closed-loop walks
on both backends."""

import json
import pathlib
import subprocess
import sys

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjx_cpg import controller, cpg, feedback, metrics, robot, rollout, stability, tables

DT = 0.01
G = 9.81


def sensors(fsr=None, accel=(0.0, 0.0, G), gyro=(0.0, 0.0, 0.0), corners=None):
    """A reading: by default a robot standing level on both feet, 25 N on each."""
    fsr = np.full(8, 6.25) if fsr is None else np.asarray(fsr, float)
    if corners is None:  # two soles side by side, x from -0.05 to 0.10 (torso frame)
        foot = np.array([[0.10, 0.03, -0.3], [0.10, -0.02, -0.3], [-0.05, 0.03, -0.3],
                         [-0.05, -0.02, -0.3]])
        corners = np.concatenate([foot + [0, 0.05, 0], foot - [0, 0.05, 0]])
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return robot.Sensors(fsr=f(fsr), accel=f(accel), gyro=f(gyro), encoders=jnp.zeros(21),
                         corners_body=f(corners))


def tilted_gravity(pitch, roll=0.0):
    """The accelerometer of a robot at rest with that attitude: R^T (0, 0, g)."""
    return G * np.array([-np.sin(pitch), np.cos(pitch) * np.sin(roll),
                         np.cos(pitch) * np.cos(roll)])


def test_switches_parse_and_refuse_unknown_names():
    assert feedback.Switches.parse("all").names() == feedback.CONTROLLERS
    assert feedback.Switches.parse("none") == feedback.Switches()
    assert feedback.Switches.parse("posture, reset").names() == ("posture", "reset")
    assert feedback.Switches.parse("stepping").needs_imu is False
    with pytest.raises(ValueError, match="unknown controller walk"):
        feedback.Switches.parse("posture,walk")


def test_attitude_from_the_accelerometer_and_the_filter_converges():
    for pitch, roll in ((0.2, 0.0), (-0.1, 0.15)):
        p, r = feedback.tilt_from_accel(jnp.asarray(tilted_gravity(pitch, roll)))
        assert float(p) == pytest.approx(pitch, abs=1e-6) and float(r) == pytest.approx(roll,
                                                                                        abs=1e-6)
    # a robot held at 0.2 rad that started estimating at 0: the filter follows the accelerometer
    st = feedback.init(sensors(), feedback.gains())
    s = sensors(accel=tilted_gravity(0.2))
    for _ in range(int(5 * feedback.ATTITUDE_TAU_S / DT)):
        p, r, _ = feedback.estimate_attitude(st, s, 10.0, DT)  # walking: the slow filter
        st = feedback.State(**{**st.__dict__, "pitch": p, "roll": r})
    assert float(st.pitch) == pytest.approx(0.2, abs=0.2 * np.exp(-4.5))
    # the gyro carries fast motion: one tick of 1 rad/s pitch rate moves the estimate ~0.01 rad
    p, _, rate = feedback.estimate_attitude(st, sensors(accel=tilted_gravity(0.2),
                                                        gyro=(0, 1.0, 0)), 10.0, DT)
    assert float(rate) == pytest.approx(1.0, rel=1e-3)
    assert float(p - st.pitch) == pytest.approx(DT / (1 + DT / feedback.ATTITUDE_TAU_S), rel=0.02)


def test_posture_rights_a_forward_lean():
    """A forward lean (theta_hat > theta) raises bias1 with the default gains, and a larger
    HipPitch turns this NAO's torso backwards (checked on the standing robot in C MuJoCo)."""
    g = feedback.gains()
    lean = feedback.posture_bias1(-1.0, g, error=g.theta_ref - 0.2, error_rate=0.0)
    assert float(lean) == pytest.approx(-1.0 + float(g.k1) * (float(g.theta_ref) - 0.2))
    assert float(lean) > -1.0
    falling = feedback.posture_bias1(-1.0, g, error=0.0, error_rate=-1.0)  # leaning on, 1 rad/s
    assert float(falling) > -1.0
    assert float(feedback.posture_bias1(0.45, g, -1.0, 0.0)) == feedback.BIAS1_RANGE[1]

    m = robot.load_model()
    idx = robot.RobotIndex.resolve(m)
    pitch = {}
    for delta in (0.0, 0.1):
        d = robot.stand_data(m, idx)
        for name in ("LHipPitch", "RHipPitch"):
            d.ctrl[m.actuator(name).id] += delta
        mujoco.mj_step(m, d, nstep=100)
        pitch[delta] = float(feedback.tilt_from_accel(jnp.asarray(
            d.xmat[idx.torso_body].reshape(3, 3).T @ [0, 0, G]))[0])
    assert pitch[0.1] < pitch[0.0] - 0.03  # hip pitch up: the torso leans back


def test_stepping_input_from_the_foot_loads():
    g = feedback.gains(k3=0.001)
    fsr = [10.0, 10.0, 5.0, 5.0, 2.0, 3.0, 2.0, 3.0]  # 30 N left, 10 N right
    f_left, f_right = stability.foot_loads(jnp.asarray(fsr))
    assert (float(f_left), float(f_right)) == (30.0, 10.0)
    f = np.asarray(feedback.stepping_input(g, f_left, f_right))
    np.testing.assert_allclose(f, [-0.02, -0.02, 0.02, 0.02], rtol=1e-6)


def test_stride_keeps_xi_above_kappa_and_scales_it_below():
    g = feedback.gains(k4=0.5, kappa_cm=3.0)
    assert float(feedback.stride_xi(1.5, g, 4.0)) == 1.5
    assert float(feedback.stride_xi(1.5, g, 2.0)) == pytest.approx(1.0)
    assert float(feedback.stride_xi(1.5, g, -1.0)) == 0.0  # never reversed
    # mu_X from the FSRs: the load on the front corners puts the ZMP 1 cm behind the front edge
    front = np.array([1, 1, 0, 0, 1, 1, 0, 0], float) * 9.0 + np.array([0, 0, 1, 1] * 2) * 1.5
    mu = float(feedback.sagittal_margin_cm(sensors(fsr=front), 0.0, 0.0))
    x_zmp = (9.0 * 0.10 + 1.5 * -0.05) / 10.5
    assert mu == pytest.approx(100 * (0.10 - x_zmp), abs=1e-4)


def test_phase_reset_lands_on_its_target_after_the_delay_and_not_before():
    """A spike of 10 m/s^2 forward at tick 450 (armed from 4 s): detected there; the CPG jumps to
    the front target phase at the first tick at least reset_delay_s later (tick 454), not
    before."""
    e = tables.paper_table().entry(5.0)
    g = feedback.gains(reset_phase_deg=(123.0, 0.0, 0.0, 0.0))
    ind = controller.Individual.build(e.genes, e.xi, e.K_f, gains=g)
    idx = robot.RobotIndex.resolve(robot.load_model())
    sw = feedback.Switches(reset=True)
    step = jax.jit(lambda st, s, t: controller.tick(ind, st, s, t, idx, sw, DT, 1.0))
    quiet, push = sensors(), sensors(accel=(10.0, 0.0, G))
    st = controller.init(ind, quiet)
    target = np.asarray(cpg.state_at_phase(123.0).y)
    traces = []
    for k in range(460):
        st, _, tr = step(st, push if k == 450 else quiet, k * DT)
        traces.append(tr)
    assert [k for k, tr in enumerate(traces) if tr.detected] == [450]
    assert [k for k, tr in enumerate(traces) if tr.reset] == [454]
    np.testing.assert_allclose(traces[454].y, target, atol=1e-6)
    assert np.abs(np.asarray(traces[453].y) - target).max() > 0.01
    assert int(st.feedback.resets) == 1


def test_state_at_phase_is_on_the_limit_cycle():
    np.testing.assert_allclose(np.concatenate([cpg.state_at_phase(0.0).u, cpg.state_at_phase(
        0.0).v]), cpg.LIMIT_CYCLE_START, atol=1e-6)
    for i, phase in enumerate((0.0, 90.0, 180.0, 270.0)):  # each neuron peaks a quarter later
        assert int(np.argmax(cpg.state_at_phase(phase).y)) == i
    # a quarter period of free running from phase 0 lands on phase 90
    s = cpg.initial_state()
    for _ in range(100):
        s = cpg.step(s, cpg.PERIOD_KF1 / 4 / 100, 1.0)
    np.testing.assert_allclose(s.u, cpg.state_at_phase(90.0).u, atol=2e-4)


def test_posture_warmup_grows_the_average_from_the_start_and_leaves_it_after():
    """Without a warm-up the lean is averaged over posture_tau_s from t = 0; with one the time
    grows as posture_tau_s * t / posture_warmup_s from ATTITUDE_START_TAU_S, so a robot that
    stood up on flat ground and finds itself on a slope has the loop see the slope's lean within
    a fraction of a second, not after posture_tau_s."""
    plain, warm = feedback.gains(posture_tau_s=0.8), feedback.gains(posture_tau_s=0.8,
                                                                    posture_warmup_s=2.0)
    times = jnp.asarray([0.0, 0.5, 1.0, 2.0, 3.0])
    np.testing.assert_allclose(feedback.posture_average_s(plain, times), 0.8)
    np.testing.assert_allclose(feedback.posture_average_s(warm, times),
                               [feedback.ATTITUDE_START_TAU_S, 0.2, 0.4, 0.8, 0.8], rtol=1e-6)
    e = tables.paper_table().entry(5.0)
    idx = robot.RobotIndex.resolve(robot.load_model())
    sw = feedback.Switches(posture=True)
    flat, slope = sensors(), sensors(accel=tilted_gravity(-0.17))  # tipped back 10 degrees

    def slow_pitch(g, ticks=40):
        ind = controller.Individual.build(e.genes, e.xi, e.K_f, gains=g)
        step = jax.jit(lambda st, s, t: controller.tick(ind, st, s, t, idx, sw, DT, 1.0)[0])
        st = controller.init(ind, flat)
        for k in range(ticks):
            st = step(st, slope, k * DT)
        return float(st.feedback.slow_pitch)

    pitch_0 = float(feedback.tilt_from_accel(flat.accel)[0])
    after = {w: slow_pitch(feedback.gains(posture_warmup_s=w)) for w in (0.0, 1.0)}
    assert after[1.0] < -0.12  # most of the way to -0.17 in 0.4 s
    assert after[0.0] > pitch_0 - 0.07  # a third of it


def test_posture_hold_leaves_the_gaits_bias1_for_its_time_after_a_jolt():
    """A robot standing leant 0.2 rad forward (the posture loop correcting it) gets a jolt of
    6 m/s^2 forward at tick 450: above the hold's 5 m/s^2, below the reset's 30. From the next
    tick until 0.5 s after it (posture_hold_s: ticks 451-499), bias1 is the gait's own and the
    template does not learn; before and after it the loop corrects as without a hold, and with
    no hold (posture_hold_s = 0) the same readings give the walk the loop gave before the hold
    existed."""
    e = tables.paper_table().entry(5.0)
    idx = robot.RobotIndex.resolve(robot.load_model())
    sw = feedback.Switches(posture=True, reset=True)
    lean = sensors(accel=tilted_gravity(0.2))
    jolt = sensors(accel=tilted_gravity(0.2) + [6, 0, 0])

    def walk(**hold):
        g = feedback.gains(k1=-0.8, reset_threshold=30.0, **hold)
        ind = controller.Individual.build(e.genes, e.xi, e.K_f, gains=g)
        step = jax.jit(lambda st, s, t: controller.tick(ind, st, s, t, idx, sw, DT, 1.0))
        st, out = controller.init(ind, lean), []
        for k in range(560):
            st, _, tr = step(st, jolt if k == 450 else lean, k * DT)
            out.append((float(tr.bias1), np.asarray(st.feedback.accel_template).copy(),
                        bool(tr.posture_held)))
        return out

    held = walk(posture_hold_s=0.5, posture_hold_threshold=5.0)
    free, default = walk(posture_hold_s=0.0), walk()
    bias1_0 = float(np.float32(e.genes[6]))
    assert [k for k, (b, _, _) in enumerate(held) if b == bias1_0] == list(range(451, 500))
    assert [k for k, (_, _, h) in enumerate(held) if h] == list(range(451, 500))  # the trace
    assert not any(h for _, _, h in free)
    assert all(abs(free[k][0] - bias1_0) > 0.05 for k in range(440, 520))  # the loop corrects
    assert [h[0] for h in held[:451]] == [f[0] for f in free[:451]]
    assert [f[0] for f in free] == [d[0] for d in default]
    # the template learns nothing during the hold, and learns again after it
    np.testing.assert_array_equal(held[450][1], held[499][1])
    assert np.abs(held[510][1] - held[499][1]).max() > 0
    assert np.abs(free[500][1] - free[451][1]).max() > 0


def test_gains_json_round_trip_and_schema_errors(tmp_path):
    g = feedback.gains(k1=-0.7)
    doc = feedback.gains_to_json(g)
    back = feedback.gains_from_json(json.loads(json.dumps(doc)))
    assert float(back.k1) == pytest.approx(-0.7) and back.reset_phase_deg.shape == (4,)
    bad = {k: v for k, v in doc.items() if k != "k3"}
    with pytest.raises(ValueError, match="missing field"):
        feedback.gains_from_json(bad)
    with pytest.raises(ValueError, match="field k2 must be a number"):
        feedback.gains_from_json({**doc, "k2": "fast"})
    with pytest.raises(ValueError, match="list of 4"):
        feedback.gains_from_json({**doc, "reset_phase_deg": [1.0, 2.0]})
    # a block written before posture_tau_s takes its default; one with it keeps it
    older = {k: v for k, v in doc.items() if k != "posture_tau_s"}
    assert float(feedback.gains_from_json(older).posture_tau_s) == feedback.POSTURE_TAU_S == 1.0
    assert float(feedback.gains_from_json({**doc, "posture_tau_s": 2.5}).posture_tau_s) == 2.5
    with pytest.raises(ValueError, match="posture_tau_s must be above 0 s, got 0"):
        feedback.gains_from_json({**doc, "posture_tau_s": 0.0})
    # a block written before the posture hold and the warm-up has neither
    older = {k: v for k, v in doc.items() if k not in ("posture_hold_s", "posture_warmup_s")}
    assert float(feedback.gains_from_json(older).posture_hold_s) == 0.0
    assert float(feedback.gains_from_json(older).posture_warmup_s) == 0.0
    with pytest.raises(ValueError, match="posture_warmup_s must be 0 s or more, got -0.5"):
        feedback.gains_from_json({**doc, "posture_warmup_s": -0.5})
    with pytest.raises(ValueError, match="posture_hold_s must be 0 s or more, got -1"):
        feedback.gains_from_json({**doc, "posture_hold_s": -1.0})


@pytest.fixture(scope="module")
def turning():
    """The paper's 5 cm/s gait turning in place (xi = 0) with k5 = +0.5 and -0.5 for 2.5 s with
    every controller on, recorded, in C MuJoCo and in MJX (JAX) as one batch each. (Phase
    resetting arms after 4 s; over longer walks turning in place shakes the torso past its push
    threshold.)"""
    e = tables.paper_table().entry(5.0)
    genes = np.tile(np.asarray(e.genes, np.float32), (2, 1))
    inds = controller.Individual.build(genes, 0.0, e.K_f, np.array([0.5, -0.5], np.float32))
    m = robot.load_model()
    idx = robot.RobotIndex.resolve(m)
    sc = rollout.Scenario(duration=2.5, feedback=feedback.Switches.parse("all"))
    acc_c, rec_c = rollout.walk_mujoco(m, idx, inds, sc, threads=2, record=True)
    mx, d0 = robot.import_mjx().put_model(m), rollout.mjx_initial_data(m, idx)
    walk = jax.jit(jax.vmap(lambda ind: rollout.rollout_mjx(mx, d0, idx, ind, sc,
                                                            sc.n_substeps(m), record=True)))
    acc_j, _, rec_j = jax.device_get(walk(inds))
    return {"mujoco": (acc_c, rec_c), "jax": (acc_j, rec_j)}


@pytest.mark.parametrize("impl", ["mujoco", "jax"])
def test_positive_k5_turns_counterclockwise_and_negative_clockwise(turning, impl):
    q = metrics.derived(turning[impl][0], 2.5)
    assert not np.asarray(q["fell"]).any()
    ccw, cw = np.asarray(q["heading_change_deg"])
    assert ccw > 5 and cw < -5


def test_closed_loop_mjx_matches_c_mujoco(turning):
    """Every controller on, both engines, the same tick: the walks agree to a millimetre over
    2.5 s (float32 against float64 rounding reaches the controller through the sensors, so the
    tolerance is looser than the open-loop oracle's), and so do the controller's signals."""
    (_, rec_c), (_, rec_j) = turning["mujoco"], turning["jax"]
    assert np.abs(rec_c.qpos[:, -1, 3:] - rec_c.qpos[:, 0, 3:]).max() > 0.05  # it moved
    # A push detection is a threshold crossing: where one engine crosses and the other does not,
    # the reset 40 ms later parts the walks, so each robot is compared until its first detection
    # in either engine (or to the end), and never for less than 2 s (detection arms at 4 s).
    n = rec_c.qpos.shape[1]
    for i in range(2):
        first = [np.flatnonzero(np.asarray(r.trace.detected[i])) for r in (rec_c, rec_j)]
        k = min([f[0] + 4 for f in first if len(f)] + [n])
        assert k >= 200
        np.testing.assert_allclose(rec_j.qpos[i, :k, :3], rec_c.qpos[i, :k, :3], atol=1e-3)
        for name, tol in (("theta_hat", 2e-3), ("bias1", 4e-3), ("y", 2e-3)):
            # bias1 carries k2 times the raw gyro rate, whose engine difference no filter damps
            np.testing.assert_allclose(getattr(rec_j.trace, name)[i, :k],
                                       getattr(rec_c.trace, name)[i, :k], atol=tol)


def test_evaluate_closed_loop_writes_trace_plot_and_json(tmp_path):
    trace, plot = tmp_path / "trace.csv", tmp_path / "walk.png"
    r = subprocess.run([sys.executable, "-m", "mjx_cpg.evaluate", "paper", "--speed", "5",
                        "--duration", "2", "--feedback", "all", "--turn", "0.5", "--xi", "0",
                        "--trace", str(trace), "--plot", str(plot), "--json"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout)
    assert out["feedback"] == list(feedback.CONTROLLERS) and out["k5"] == 0.5 and out["xi"] == 0
    assert set(out["gains"]) >= set(feedback.FIELDS) and out["resets"] >= 0
    assert "heading_change_deg" in out and "path_radius_m" in out
    rows = np.loadtxt(trace, delimiter=",", skiprows=1)
    header = trace.read_text().splitlines()[0].split(",")
    assert header[:6] == ["t", "y1", "y2", "y3", "y4", "theta_hat"] and rows.shape == (200, 18)
    assert header[-1] == "posture_held" and not rows[:, -1].any()  # no hold in these gains
    assert np.all(rows[:, header.index("xi")] == 0.0)
    assert plot.read_bytes()[:4] == b"\x89PNG"


@pytest.mark.parametrize("args, message", [
    (["--feedback", "posture,legs"], "unknown controller legs"),
    (["--turn", "5"], "past its range"),
    (["--gains", "GAINS_MISSING"], "missing field"),
    (["--gains", "GAINS_TEXT"], "must be a number"),
    (["--gains", "/nonexistent/gains.json"], "no such gains file"),
    (["--kf", "0"], "k_f must be positive"),
])
def test_evaluate_feedback_bad_input_is_one_line_and_exit_2(tmp_path, args, message, capsys):
    """In-process through cli.run, as `python -m mjx_cpg.evaluate` runs it."""
    from mjx_cpg import cli, evaluate

    doc = feedback.gains_to_json(feedback.gains())
    (tmp_path / "missing.json").write_text(json.dumps({k: v for k, v in doc.items() if k != "k1"}))
    (tmp_path / "text.json").write_text(json.dumps({**doc, "k4": "big"}))
    args = [a.replace("GAINS_MISSING", str(tmp_path / "missing.json"))
            .replace("GAINS_TEXT", str(tmp_path / "text.json")) for a in args]
    assert cli.run(evaluate.main, ["paper", "--speed", "5", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_phase_sweep_choice_is_the_middle_of_the_longest_surviving_run():
    from mjx_cpg import phase_sweep

    phases = np.arange(0.0, 360.0, 30.0)
    ok = np.zeros(12, bool)
    ok[[1, 2, 5, 6, 7, 8]] = True
    assert phase_sweep.choose(phases, ok, np.zeros(12)) == 180.0  # 150..240: the middle
    ok = np.zeros(12, bool)
    ok[[11, 0, 1]] = True  # the run wraps round 360
    assert phase_sweep.choose(phases, ok, np.zeros(12)) == 0.0
    late = np.arange(12.0)[::-1]
    assert phase_sweep.choose(phases, np.zeros(12, bool), late) == 0.0  # none: latest fall


def test_phase_sweep_command_writes_its_sweep(tmp_path):
    r = subprocess.run([sys.executable, "-m", "mjx_cpg.phase_sweep", "--step", "90", "--after",
                        "3", "--survive", "0.5", "--out", str(tmp_path)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads((tmp_path / "sweep.json").read_text())
    assert len(out["walks"]) == 4 * 5 and set(out["chosen_phase_deg"]) == set(
        feedback.PUSH_DIRECTIONS)
    assert out["event_time_s"] >= 3.0 and out["impulse_Ns"] == pytest.approx(
        25 * 0.1 * 2 / np.pi, rel=0.05)
    assert (tmp_path / "sweep.png").read_bytes()[:4] == b"\x89PNG"
    bad = subprocess.run([sys.executable, "-m", "mjx_cpg.phase_sweep", "--force", "-3"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "--force must be positive" in bad.stderr
    from mjx_cpg import cli, phase_sweep

    before = (tmp_path / "sweep.json").read_bytes()
    assert cli.run(phase_sweep.main, ["--out", str(tmp_path)]) == 2  # nothing overwritten
    assert (tmp_path / "sweep.json").read_bytes() == before
    assert cli.run(phase_sweep.main, ["--speed", "-3", "--out", str(tmp_path / "new")]) == 2
    assert not (tmp_path / "new").exists()  # refused before any output


def test_gains_found_for_a_world_are_used_on_that_world_only():
    """The paper table's 5 cm/s entry carries gains found for the workspace beside its searched
    ones: those on the workspace (however it is spelled), the searched ones on every other
    world; an entry without blocks gets the hand-set gains."""
    data = pathlib.Path(tables.__file__).parent / "data"
    entry = tables.paper_table().entry(5.0)
    ws = json.loads((data / tables.PAPER_EXTRA[5.0]["feedback_worlds"]["workspace"]).read_text())
    searched = json.loads((data / tables.PAPER_EXTRA[5.0]["feedback"]).read_text())
    assert ws["theta_ref"] != searched["theta_ref"]
    for w in ("workspace", " Workspace"):
        g, source = feedback.entry_gains_and_source(entry, w)
        assert source == "feedback_worlds.workspace"
        assert float(g.theta_ref) == pytest.approx(ws["theta_ref"])
    for w in ("flat", "slope:5"):
        g, source = feedback.entry_gains_and_source(entry, w)
        assert source == "feedback"
        assert float(g.theta_ref) == pytest.approx(searched["theta_ref"])
    plain = tables.paper_table().entry(3.0)
    assert feedback.entry_gains_and_source(plain, "workspace")[1] == feedback.HAND_SET


def test_world_gains_keys_are_spelled_once_and_survive_a_written_table(tmp_path, capsys):
    """A table's `feedback_worlds` keys match however the world is written (slope:+5.0 is
    slope:5) and come back from a written table; a malformed block is refused in one line by
    evaluate and by a gains search, before any walk."""
    from mjx_cpg import cli, evaluate, evolve

    entry = tables.paper_table().entry(5.0)
    doc = tables.to_json(tables.ParamTable((entry,)))
    doc["speeds"][0]["feedback_worlds"] = {"slope:+5.0": feedback.gains_to_json(
        feedback.gains(k1=-0.7))}
    path = tmp_path / "table.json"
    path.write_text(json.dumps(doc))
    t = tables.load_table(str(path))
    tables.write_json(t, tmp_path / "again.json")
    again = tables.load_table(str(tmp_path / "again.json")).entry(5.0)
    g, source = feedback.entry_gains_and_source(again, "slope:5")
    assert source == "feedback_worlds.slope:5" and float(g.k1) == pytest.approx(-0.7)
    assert feedback.entry_gains_and_source(again, "workspace")[1] == "feedback"
    for bad, words in (([], "expected an object"), ({"workspace": "x"}, "expected an object"),
                       ({"wrkspace": feedback.gains_to_json(feedback.gains())}, "unknown world"),
                       ({"workspace": {"k1": 1.0}}, "missing field")):
        doc["speeds"][0]["feedback_worlds"] = bad
        path.write_text(json.dumps(doc))
        for main, argv in ((evaluate.main, [str(path), "--speed", "5", "--duration", "0.1"]),
                           (evolve.main, ["--evolve", "feedback", "--table", str(path),
                                          "--speed", "5", "--worlds", "flat", "--out",
                                          str(tmp_path / "run")])):
            assert cli.run(main, argv) == 2
            err = capsys.readouterr().err.strip().splitlines()
            assert len(err) == 1 and words in err[0], (argv, err)
    assert not (tmp_path / "run").exists()


def test_an_entry_uses_its_workspace_gains_there_and_gains_overrides_them():
    """The paper table's 5 cm/s entry carries gains found by hand for the workspace: evaluate
    walks the workspace with them and says so; --gains overrides them. (Found for the
    controllers before they were centred on the gait, they no longer cross it: NOTES 43.)"""
    from mjx_cpg import api, evaluate

    r = api.walk("paper", 5.0, world="workspace", feedback="all", duration=0.5).result
    assert r["gains_source"] == "feedback_worlds.workspace"
    assert "gains the table entry's for the workspace" in evaluate.report(r)
    r = api.walk("paper", 5.0, world="workspace", feedback="all", duration=0.1,
                 gains=feedback.gains(k1=-0.9)).result
    assert r["gains_source"] == "--gains" and r["gains"]["k1"] == pytest.approx(-0.9)


def test_a_table_entry_may_carry_its_feedback_gains(tmp_path):
    """evaluate uses a table entry's `feedback` block (tables without one still load), and
    --gains overrides it."""
    entry = tables.paper_table().entry(5.0)
    doc = tables.to_json(tables.ParamTable((entry,)))
    doc["speeds"][0]["feedback"] = feedback.gains_to_json(feedback.gains(k1=-0.9))
    path = tmp_path / "table.json"
    path.write_text(json.dumps(doc))
    loaded = tables.load_table(str(path)).entry(5.0)
    assert float(feedback.entry_gains(loaded).k1) == pytest.approx(-0.9)
    shipped = json.loads((pathlib.Path(tables.__file__).parent / "data" /
                          tables.PAPER_EXTRA[5.0]["feedback"]).read_text())
    assert float(feedback.entry_gains(entry).k1) == pytest.approx(shipped["k1"])  # searched
    plain = tables.paper_table().entry(3.0)  # no block: the hand-set defaults
    assert float(feedback.entry_gains(plain).k1) == pytest.approx(feedback.DEFAULT_GAINS["k1"])
    doc["speeds"][0]["feedback"] = {"k1": 1.0}
    path.write_text(json.dumps(doc))
    r = subprocess.run([sys.executable, "-m", "mjx_cpg.evaluate", str(path), "--speed", "5",
                        "--feedback", "posture", "--duration", "0.1"], capture_output=True,
                       text=True)
    assert r.returncode == 2 and "missing field" in r.stderr and "Traceback" not in r.stderr
