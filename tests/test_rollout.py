"""Rollouts: the tick, metrics and the evaluate command (MJX against C MuJoCo: test_world)."""

import dataclasses
import json
import subprocess
import sys

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjx_cpg import controller, evaluate, fitness, metrics, robot, rollout, tables, world


@pytest.fixture(scope="module")
def setup():
    m = robot.load_model()
    idx = robot.RobotIndex.resolve(m)
    e = tables.paper_table().entry(5.0)
    return m, idx, controller.Individual.build(e.genes, e.xi, e.K_f)


def test_open_loop_controls_are_the_open_loop_walk_bit_for_bit(setup):
    """Every controller off is the open loop of before the closed loop: the controls computed
    from the CPG alone (no sensor, `open_loop_controls`), stepped in C MuJoCo, give exactly the
    walk of the closed-loop tick with every switch off, reading the robot's sensors."""
    m, idx, ind = setup
    scenario = rollout.Scenario(duration=1.5)
    ctrls = np.asarray(jax.jit(rollout.open_loop_controls, static_argnums=(1, 2))(
        ind, idx, scenario), np.float64)
    assert ctrls.shape == (150, m.nu)
    np.testing.assert_allclose(ctrls[0], idx.stand_ctrl, atol=1e-6)  # the ramp starts at stand
    d = robot.stand_data(m, idx)
    qpos = []
    for c in ctrls:
        d.ctrl[:] = c
        mujoco.mj_step(m, d, nstep=scenario.n_substeps(m))
        qpos.append(d.qpos.copy())
    _, rec = rollout.rollout_mujoco(m, idx, ind, scenario, record=True)
    np.testing.assert_array_equal(rec.qpos, np.array(qpos))
    assert np.abs(rec.qpos[-1] - rec.qpos[0]).max() > 0.05  # it walked


def test_paper_gait_walks_forward_upright(setup):
    m, idx, ind = setup
    acc, _ = rollout.rollout_mujoco(m, idx, ind, rollout.Scenario(duration=6.0))
    s = metrics.summary(acc, 6.0)
    assert not s["fell"] and not s["diverged"]
    assert s["velocity_cm_s"] > 1.5  # forward, not backwards (the CPG's direction matters)
    assert s["max_torso_inclination_deg"] < 16.0


PUSHES = world.PushState(onset=jnp.full(1, jnp.inf), right_z=jnp.zeros(2),
                         impulse=jnp.zeros(1))


def _obs(z=0.28, tilt_deg=0.0, nan=False):
    c, s = np.cos(np.radians(tilt_deg)), np.sin(np.radians(tilt_deg))
    pos = np.array([0.1, 0.02, np.nan if nan else z])
    truth = robot.Truth(torso_pos=jnp.asarray(pos), torso_mat=jnp.asarray(
        [[c, 0, s], [0, 1, 0], [-s, 0, c]]), sole_pos=jnp.zeros((2, 3)),
        sole_mat=jnp.tile(jnp.eye(3), (2, 1, 1)), corners=jnp.zeros((8, 3)))
    sensors = robot.Sensors(fsr=jnp.zeros(8), accel=jnp.zeros(3), gyro=jnp.zeros(3),
                            encoders=jnp.zeros(21), corners_body=jnp.zeros((8, 3)))
    return robot.Observation(sensors=sensors, truth=truth)


def _update(acc, obs, t):
    return metrics.update(acc, obs, world.view("flat", world.ground(), obs.truth), PUSHES, t, 0.01)


def _init(obs):
    return metrics.init(obs, world.view("flat", world.ground(), obs.truth), PUSHES)


def test_metrics_fall_tilt_and_divergence():
    acc = _init(_obs())
    acc = _update(acc, _obs(tilt_deg=20.0), 0.5)
    assert not np.isfinite(acc.fall_time) and np.degrees(acc.max_tilt) == pytest.approx(20, abs=1e-3)
    acc = _update(acc, _obs(z=0.1), 1.5)
    acc = _update(acc, _obs(z=0.05), 2.0)
    assert float(acc.fall_time) == 1.5 and float(acc.min_height) == pytest.approx(0.05)
    # non-finite after the fall: the walk was decided at the fall (a compacted walk no longer
    # simulates the robot), so it fell and did not diverge, and no running value goes NaN
    acc = _update(acc, _obs(nan=True), 2.5)
    s = metrics.summary(acc, 3.0)
    assert not s["diverged"] and s["fell"] and s["fall_time_s"] == 1.5
    assert np.isfinite(s["min_torso_height_m"]) and np.isfinite(s["velocity_cm_s"])
    # non-finite while standing: diverged, at that tick, and the gains search's survival is 0
    up = _update(_update(_init(_obs()), _obs(), 0.5), _obs(nan=True), 1.0)
    assert bool(up.diverged) and float(up.fall_time) == 1.0
    both = jax.tree.map(lambda a, b: jnp.stack([a, b]), acc, up)
    _, terms, _, _ = fitness.robust_score(both, 5.0, 3.0, 1)
    np.testing.assert_allclose(terms["survival"], [0.5, 0.0])
    acc = _update(_init(_obs()), _obs(tilt_deg=60.0), 0.7)
    assert float(acc.fall_time) == pytest.approx(0.7)


def test_path_length_follows_a_swaying_arc_not_its_sway():
    """A torso going round a quarter circle of 1 m radius in 30 s while swaying 2 cm sideways
    every 1.2 s: the path length is the arc's (pi/2 m, less the smoothing's lag), not the
    sway's, and the circle fit finds the radius."""
    def at(t):
        a = (np.pi / 2) * t / 30.0
        sway = 0.02 * np.sin(2 * np.pi * t / 1.2)
        r = 1.0 + sway
        o = _obs()
        yaw = np.array([[np.cos(a + np.pi / 2), -np.sin(a + np.pi / 2), 0],
                        [np.sin(a + np.pi / 2), np.cos(a + np.pi / 2), 0], [0, 0, 1]])
        truth = dataclasses.replace(o.truth, torso_pos=jnp.asarray([r * np.cos(a) - 1.0,
                                                                   r * np.sin(a), 0.28]),
                                    torso_mat=jnp.asarray(yaw))
        return robot.Observation(sensors=o.sensors, truth=truth)

    acc = _init(at(0.0))
    step = jax.jit(_update)
    for k in range(1, 3001):
        acc = step(acc, at(k * 0.01), k * 0.01)
    q = metrics.summary(acc, 30.0)
    assert q["path_length_m"] == pytest.approx(np.pi / 2, rel=0.06)
    assert q["heading_change_deg"] == pytest.approx(90.0, abs=0.5)
    assert q["path_radius_m"] == pytest.approx(1.0, rel=0.03)


@pytest.mark.parametrize("side", [1.0, -1.0])  # left (counterclockwise) and right turns
def test_path_radius_is_the_chord_up_to_300_degrees_and_kasas_fit_past_them(side):
    """Metrics of a torso going round a circle of 0.5 m radius in 30 s, swaying 2 cm sideways
    every 1.2 s, its heading at the end 6 degrees off the path's (a swaying torso yaws): walked
    290 degrees the radius is the chord's, c / (2 sin(theta / 2)) with the heading's theta
    (here 8 % off the circle's); walked 330 degrees, where that formula is 24 % off, it is
    Kasa's circle fitted to the path's running sums, within 3 %."""
    r0, n = 0.5, 3000
    start = np.array([0.1, 0.02, 0.28])

    def walked(turn_deg):
        t = np.arange(1, n + 1) * 0.01
        a = np.radians(turn_deg) * t / 30.0
        r = r0 + 0.02 * np.sin(2 * np.pi * t / 1.2)  # centre at (0, side r0) from the start
        x, y = r * np.sin(a), side * (r0 - r * np.cos(a))
        sums = [x.sum(), y.sum(), (x * x).sum(), (y * y).sum(), (x * y).sum(), (x ** 3).sum(),
                (y ** 3).sum(), (x * y * y).sum(), (x * x * y).sum()]  # Metrics.path_sums' order
        theta = np.radians(turn_deg + 6.0)
        acc = dataclasses.replace(
            _init(_obs()), start_pos=jnp.asarray(start, jnp.float32),
            last_pos=jnp.asarray(start + [x[-1], y[-1], 0.0], jnp.float32),
            heading_change=jnp.asarray(side * theta, jnp.float32),
            path_sums=jnp.asarray(sums, jnp.float32), n=jnp.asarray(n, jnp.int32))
        chord = np.hypot(x[-1], y[-1]) / (2 * np.sin(theta / 2))
        return float(metrics.path_radius(acc)), chord

    got, chord = walked(290.0)
    assert abs(chord / r0 - 1) > 0.05  # the chord's radius, not the circle's
    assert got == pytest.approx(chord, rel=1e-5)
    got, chord = walked(330.0)
    assert abs(chord / r0 - 1) > 0.2
    assert got == pytest.approx(r0, rel=0.03)


def test_evaluate_json_output(capsys, tmp_path):
    video, plot, strip = tmp_path / "walk.mp4", tmp_path / "walk.png", tmp_path / "strip.png"
    assert evaluate.main(["paper", "--speed", "5", "--duration", "2", "--json",
                          "--video", str(video), "--plot", str(plot), "--strip", str(strip)]) == 0
    r = json.loads(capsys.readouterr().out)
    for key, kind in (("velocity_cm_s", float), ("distance_m", float),
                      ("lateral_deviation_m", float), ("fell", bool),
                      ("min_torso_height_m", float), ("max_torso_inclination_deg", float)):
        assert isinstance(r[key], kind), key
    assert r["fall_time_s"] is None and r["fell"] is False
    # the fitness of the walk: its four terms summed, or the floor with the reason
    total = sum(r["fitness_terms"].values())
    assert r["fitness"] == pytest.approx(total if r["fitness_reason"] == "ok" else -2.0, abs=1e-5)
    assert r["fitness_terms"]["velocity"] == pytest.approx(
        np.exp(-0.5 * ((r["velocity_cm_s"] - 5.0) / (0.25 * 5.0)) ** 2), abs=1e-5)
    assert r["video_frames"] == 50  # 2 s at 25 fps
    assert video.stat().st_size > 10_000 and plot.read_bytes()[:4] == b"\x89PNG"
    assert r["strip"] == str(strip) and strip.stat().st_size > 50_000


@pytest.mark.parametrize("args, message", [
    (["paper", "--speed", "4"], "no entry for 4 cm/s"),
    (["missing.json", "--speed", "5"], "no such table file"),
    (["paper", "--speed", "5", "--duration", "0"], "duration must be positive"),
    (["paper", "--speed", "5", "--video", "/nonexistent/dir/w.mp4"], "does not exist"),
    (["paper", "--speed", "5", "--strip", "/proc/walk.png"], "cannot write /proc/walk.png"),
    (["paper", "--speed", "5", "--plot", "walk.txt"], "ending in .png or .pdf or .svg"),
    (["paper", "--speed", "5", "--duration", "1e9"], "at most 3600 s"),
    (["paper", "--speed", "5", "--backend", "gpu"], "invalid choice"),
])
def test_evaluate_bad_input_is_one_line_and_exit_2(args, message, capsys):
    """In this process (cli.run is what `python -m` runs; an exception other than the one-line
    refusal would fail the test); the entry point itself is the test below."""
    from mjx_cpg import cli, evaluate

    try:
        code = cli.run(evaluate.main, args)
    except SystemExit as e:  # argparse's own refusal: usage line, then the error
        code = e.code
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and message in err[-1], err
    assert len(err) == 1 or err[0].startswith("usage:"), err


def test_python_m_evaluate_refuses_in_one_line_without_a_traceback():
    r = subprocess.run([sys.executable, "-m", "mjx_cpg.evaluate", "paper", "--speed", "4"],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip() == "error: table has no entry for 4 cm/s (it has: 1, 3, 5, 7, 9)"
