"""Worlds: slopes by rotated gravity against the geometric slope, the workspace, pushes."""

import json
import subprocess
import sys

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjx_cpg import controller, metrics, robot, rollout, tables, world

PAPER5 = tables.paper_table().entry(5.0)


def walk_c(seconds, slope=0.0, push=None, record=False, terrain="flat"):
    m = robot.load_model(terrain=terrain)
    idx = robot.RobotIndex.resolve(m)
    ind = controller.Individual.build(PAPER5.genes, PAPER5.xi, PAPER5.K_f, push=push,
                                      slope_deg=slope)
    sc = rollout.Scenario(duration=seconds, terrain=terrain)
    return rollout.rollout_mujoco(m, idx, ind, sc, record=record)


def test_standing_on_a_slope_weighs_the_same_and_leans_the_same_against_gravity():
    """The stand pose on a 10-degree ascent (rotated gravity), its ankles turned by the slope so
    that the body stands as it does on flat ground: the FSRs carry the weight (the normal load,
    weight x cos 10: friction carries the rest), and the inclination measured against gravity
    is the flat ground's; against the ground's normal (metrics.torso_ground_tilt) it is the same
    on flat ground and 10 degrees off on the slope."""
    m = robot.load_model()
    idx = robot.RobotIndex.resolve(m)
    weight = m.body_subtreemass[1] * world.GRAVITY
    out = {}
    for slope in (0.0, 10.0):
        g = world.ground(slope)
        m.opt.gravity[:] = world.gravity(g, xp=np)
        d = robot.stand_data(m, idx)
        for name in ("LAnklePitch", "RAnklePitch"):
            d.ctrl[m.actuator(name).id] -= np.radians(slope)
        mujoco.mj_step(m, d, nstep=300)
        obs = robot.observe_data(idx, d)
        gv = world.view("flat", g, obs.truth)
        tilt, ground = metrics.torso_tilt(obs, gv), metrics.torso_ground_tilt(obs, gv)
        out[slope] = (float(obs.sensors.fsr.sum()), float(np.degrees(tilt)),
                      float(np.degrees(ground)))
        # 0.6 %: the load still sways by 0.25 % after 1.5 s; the full weight is 1.5 % off on
        # 10 degrees (1 / cos 10 - 1)
        assert out[slope][0] == pytest.approx(weight * np.cos(np.radians(slope)), rel=0.006)
    assert out[10.0][1] == pytest.approx(out[0.0][1], abs=1.0)
    assert out[0.0][2] == pytest.approx(out[0.0][1], abs=1e-4)
    assert abs(out[10.0][2] - 10.0) <= out[10.0][1] + 0.5, out


def test_rotated_gravity_is_the_geometric_slope():
    """The same 2 s walk on a 10-degree slope two ways in C MuJoCo: gravity rotated on the flat
    scene, and the floor tilted under normal gravity (world.tilted_scene, the robot's start pose
    turned with it): the same trajectory in the slope's frame."""
    slope = 10.0
    _, rec = walk_c(2.0, slope, record=True)
    tilted = world.tilted_scene(slope)
    idx = robot.RobotIndex.resolve(tilted)
    d = robot.stand_data(tilted, idx)
    d.qpos[:] = world.to_tilted(d.qpos, slope)
    mujoco.mj_forward(tilted, d)
    q = []
    for c in np.asarray(rec_controls(slope)):
        d.ctrl[:] = c
        mujoco.mj_step(tilted, d, nstep=2)
        q.append(d.qpos.copy())
    expected = world.to_tilted(rec.qpos, slope)
    assert np.abs(expected[-1, :3] - expected[0, :3]).max() > 0.02  # it walked
    np.testing.assert_allclose(np.array(q)[:, :3], expected[:, :3], atol=2e-3)


def rec_controls(slope):
    """The open-loop controls of the paper's gait (they do not depend on the ground)."""
    idx = robot.RobotIndex.resolve(robot.load_model())
    ind = controller.Individual.build(PAPER5.genes, PAPER5.xi, PAPER5.K_f, slope_deg=slope)
    return rollout.open_loop_controls(ind, idx, rollout.Scenario(duration=2.0))


@pytest.fixture(scope="module")
def batch():
    """Three slopes, a push (30 N rectangular to the left for 0.1 s at 1.5 s on flat ground) and
    a perturbed body (sole friction 0.8, link masses within +/-10 %) walked for 2 s, recorded, in
    one MJX batch and in one C MuJoCo batch."""
    from mjx_cpg import scenarios

    slopes = np.array([-6.0, 0.0, 6.0, 0.0, 0.0], np.float32)
    pushes = [world.push()] * 3 + [world.push(30.0, 0.1, 90.0, 1.5, "rectangular"), world.push()]
    push = jax.tree.map(lambda *a: jnp.stack(a), *pushes)
    genes = np.tile(np.asarray(PAPER5.genes, np.float32), (5, 1))
    m = robot.load_model()
    mass = np.ones((5, m.nbody), np.float32)
    mass[4] = scenarios.bodies(1, m.nbody)[0][0]
    ground = world.Ground(slope_deg=jnp.asarray(slopes),
                          friction=jnp.asarray([1.0, 1.0, 1.0, 1.0, 0.8]), terrain_on=jnp.ones(5))
    inds = controller.Individual.build(genes, PAPER5.xi, PAPER5.K_f, push=push, ground=ground,
                                       mass_scale=mass)
    idx = robot.RobotIndex.resolve(m)
    sc = rollout.Scenario(duration=2.0, vary_body=True)
    acc_c, rec_c = rollout.walk_mujoco(m, idx, inds, sc, threads=2, record=True)
    mx, d0 = robot.import_mjx().put_model(m), rollout.mjx_initial_data(m, idx)
    walk = jax.jit(jax.vmap(lambda ind: rollout.rollout_mjx(mx, d0, idx, ind, sc, 2,
                                                            record=True)))
    acc_j, _, rec_j = jax.device_get(walk(inds))
    return slopes, (acc_c, rec_c), (acc_j, rec_j)


def test_a_batched_slope_sweep_equals_the_walks_one_by_one(batch):
    """The slopes of one batch (per-robot gravity) walk as three C MuJoCo walks one by one."""
    slopes, (acc_c, _), (acc_j, _) = batch
    for i, s in enumerate(slopes[:3]):
        alone, _ = walk_c(2.0, float(s))
        np.testing.assert_array_equal(alone.last_pos, acc_c.last_pos[i])
        np.testing.assert_allclose(acc_j.last_pos[i], alone.last_pos, atol=2e-3)
    x = np.asarray(acc_c.last_pos[:3, 0] - acc_c.start_pos[:3, 0])
    assert x[0] > x[1] > x[2]  # downhill goes farther than flat, uphill less


def test_mjx_follows_c_mujoco_for_the_first_second(batch):
    """Same controller tick, both physics engines: the nominal flat walk of the batch (robot 1:
    the paper's 5 cm/s gait) agrees to 0.1 mm / 1e-4 rad over the first second. MJX runs in
    float32 and C MuJoCo in float64; on this model the trajectories differ by about 2e-6 after
    1 s of walking (200 steps with contacts making and breaking), so 1e-4 leaves a 50x margin
    while still catching any real modelling difference (a changed contact, solver option or
    sensor moves the torso by millimetres within 1 s)."""
    _, (acc_c, rec_c), (acc_j, rec_j) = batch
    q_c, q_j = np.asarray(rec_c.qpos[1])[:100], np.asarray(rec_j.qpos[1])[:100]
    assert np.abs(q_c - q_c[0]).max() > 0.1  # the robot really moved (the gait ramped in)
    np.testing.assert_allclose(q_j[:, :3], q_c[:, :3], atol=1e-4)  # torso position, m
    np.testing.assert_allclose(q_j[:, 3:], q_c[:, 3:], atol=1e-4)  # orientation, joint angles
    one = [metrics.summary(jax.tree.map(lambda a: np.asarray(a)[1], acc), 2.0)
           for acc in (acc_j, acc_c)]
    assert one[0]["distance_m"] == pytest.approx(one[1]["distance_m"], abs=2e-4)


def test_a_perturbed_body_walks_alike_in_mjx_and_c_mujoco(batch):
    """Per-robot sole friction and link masses act in both engines, and alike: the engines
    differ on the perturbed robot by much less than it differs from the nominal one (over 2 s,
    mostly the blend from the stand pose, a fraction of a millimetre)."""
    _, (acc_c, _), (acc_j, _) = batch
    effect = np.abs(np.asarray(acc_c.last_pos[4] - acc_c.last_pos[1])).max()
    engines = np.abs(np.asarray(acc_j.last_pos[4]) - np.asarray(acc_c.last_pos[4])).max()
    assert engines < 0.5 * effect  # 6.8e-5 against 2.9e-4 here (jax 0.10.2)


def test_the_same_push_changes_the_torso_velocity_alike_in_mjx_and_c_mujoco(batch):
    """The push (3 N s on a 5.3 kg robot) changes the torso's sideways velocity over the push
    alike in both engines (within 10 %)."""
    _, (acc_c, rec_c), (acc_j, rec_j) = batch

    def dy(q):  # change of sideways torso velocity over the push (ticks 149..160)
        v = np.diff(q[:, 1]) / 0.01
        return v[159] - v[148]

    np.testing.assert_allclose(np.linalg.norm(rec_c.push_force[3], axis=1).sum() * 0.01, 3.0,
                               rtol=1e-5)
    np.testing.assert_allclose(acc_c.push_impulse[3], 3.0, rtol=1e-5)
    a, b = dy(rec_c.qpos[3]), dy(np.asarray(rec_j.qpos[3]))
    assert a > 0.1 and b == pytest.approx(a, rel=0.1)
    assert abs(dy(rec_c.qpos[1])) < 0.3 * a  # the same walk without the push


def test_support_push_comes_in_left_single_support_with_the_right_foot_up():
    push = world.push(0.0, 0.1, 0.0, 3.0, at_support=True)  # 0 N: only its onset matters
    acc, rec = walk_c(5.0, push=push, record=True)
    t = float(acc.push_onset[0])
    assert 3.0 <= t <= 3.0 + world.support_wait_s(PAPER5.K_f)  # within one CPG period
    k = int(round(t / 0.01))
    assert rec.trace.f_right[k] < 1.0 and rec.trace.f_left[k] > 20.0
    m = robot.load_model()
    d = mujoco.MjData(m)
    z = []
    for q in rec.qpos[k - 30:k + 30]:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        z.append(d.site_xpos[m.site("RSole").id, 2])
    assert np.argmax(z) in (28, 29, 30)  # the right sole's highest point, within a tick


def test_a_support_push_whose_event_never_comes_comes_at_the_deadline():
    """A robot standing in double support never meets the paper's event; its push comes at
    start_s + support_wait_s instead of never (a gait cannot dodge its push), and a timed push
    is not moved."""
    m = robot.load_model()
    idx = robot.RobotIndex.resolve(m)
    d = robot.stand_data(m, idx)
    mujoco.mj_step(m, d, nstep=100)
    obs = robot.observe_data(idx, d)
    assert float(obs.sensors.fsr.sum()) > 40.0  # standing on both feet
    wait = world.support_wait_s(PAPER5.K_f)
    p = world.pushes(world.push(25.0, 0.1, 90.0, 3.0, at_support=True),
                     world.push(25.0, 0.1, 90.0, 5.0))
    st = world.push_init(p, obs.truth)
    for t in (2.0, 3.0, 3.0 + wait - 0.01):
        st, force = world.push_step(p, st, obs.truth, obs.sensors.fsr, t, 0.01, wait)
        assert np.isinf(float(st.onset[0])) and not np.any(np.asarray(force)), t
    t = 3.0 + wait
    st, _ = world.push_step(p, st, obs.truth, obs.sensors.fsr, t, 0.01, wait)
    assert float(st.onset[0]) == pytest.approx(t) and float(st.onset[1]) == 5.0
    _, force = world.push_step(p, st, obs.truth, obs.sensors.fsr, t + 0.045, 0.01, wait)
    assert float(np.linalg.norm(force)) == pytest.approx(25.0, rel=1e-4)  # the peak, mid-tick


def test_workspace_surface_height_is_the_built_terrain():
    m = robot.load_model(terrain="workspace")
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    (x0, _), (x1, h), (x2, _), (x3, _) = world.WORKSPACE.knots
    assert h == pytest.approx((x1 - x0) * np.tan(np.radians(10.0)))
    for x in (0.1, x0 + 0.05, (x0 + x1) / 2, x1 + 0.1, (x2 + x3) / 2, x3 + 0.2):
        geom = np.array([-1], np.int32)
        dist = mujoco.mj_ray(m, d, np.array([x, 0.4, 1.0]), np.array([0.0, 0.0, -1.0]), None, 1,
                             -1, geom)
        assert 1.0 - dist == pytest.approx(float(world.surface_height("workspace", x)), abs=1e-6)
    assert float(world.surface_height("workspace", -0.5)) == 0.0


def test_parse_world_and_push():
    assert world.parse_world("slope:-12.5") == ("flat", -12.5)
    assert world.parse_world("workspace") == ("workspace", 0.0)
    p = world.parse_push("20,0.2,270,support,rectangular")
    assert float(p.force_n[0]) == 20 and float(p.at_support[0]) == 1.0
    assert float(p.rectangular[0]) == 1.0 and float(p.start_s[0]) == 10.0
    assert float(world.parse_push("paper").force_n[0]) == world.PAPER_PUSH["force_n"]
    assert float(world.push_magnitude(world.push(10.0, 0.2), jnp.zeros(1), 0.1)[0]) == \
        pytest.approx(10.0)


@pytest.mark.parametrize("args, message", [
    (["--world", "slope:31"], "limited to +/-30"),
    (["--world", "moon"], "unknown world 'moon'"),
    (["--push", "20,0.1,0"], "expected FORCE_N,DURATION_S,AZIMUTH_DEG,WHEN"),
    (["--push", "20,fast,0,3"], "must be numbers"),
    (["--push=-5,0.1,0,3"], "force must be >= 0"),
    (["--push", "-25,0.1,90,support"], "force must be >= 0"),
])
def test_world_bad_input_is_one_line_and_exit_2(args, message, capsys):
    """In-process through cli.run, as `python -m mjx_cpg.evaluate` runs it (test_rollout checks
    the command itself gives exit status 2 and no traceback)."""
    from mjx_cpg import cli, evaluate

    assert cli.run(evaluate.main, ["paper", "--speed", "5", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_evaluate_reports_the_world_and_its_pushes():
    r = subprocess.run([sys.executable, "-m", "mjx_cpg.evaluate", "paper", "--speed", "5",
                        "--duration", "2.5", "--world", "slope:5", "--push", "10,0.2,0,1.5",
                        "--json"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout)
    assert out["world"] == "slope:5"
    (p,) = out["pushes"]
    assert p["time_s"] == pytest.approx(1.5) and p["impulse_Ns"] == pytest.approx(
        10 * 0.2 * 2 / np.pi, rel=0.02)


def test_workspace_crossed_means_the_standing_torso_reached_the_finish():
    """One rule for every report (evaluate, experiments, robustness, baselines): metrics'
    farthest_x_m (it stops growing at a fall) against the finish line."""
    w = world.WORKSPACE
    assert w.crossed(w.finish_x) and w.crossed(w.finish_x + 0.5)
    assert not w.crossed(w.finish_x - 1e-3) and not w.crossed(float("-inf"))
