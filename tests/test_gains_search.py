"""The feedback-gains search: scenario sets walked as one batch, per-robot bodies and terrain,
the search over the gains' box, the robustness report, and their bad input."""

import json

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjx_cpg import (cli, controller, evolve, feedback, ga, objectives, robot, robustness,
                     rollout, scenarios, tables, world)

ITEMS = ["slope:8", "push:30,0.1,90,0.5", "body:1", "workspace"]


def test_a_scenario_batch_equals_the_same_walks_one_by_one():
    """One batched C MuJoCo walk of four cases (slope, push, perturbed body, each with the
    workspace off, and the workspace on) gives every case's walk alone, up to float rounding
    (XLA vectorises the controller of a batch of four otherwise than one: 1e-8 m after 1 s):
    each robot's own model fields are its own in the batch. The cases differ from each other
    by centimetres. (MJX against C MuJoCo with these fields: tests/test_world.py.)"""
    m = robot.load_model(terrain="workspace", imu=True)
    idx = robot.RobotIndex.resolve(m)
    cases = scenarios.parse(ITEMS, m.nbody)
    assert (cases.terrain, cases.vary_body) == ("workspace", True)
    e = tables.paper_table().entry(5.0)
    inds = cases.individuals(e.genes, e.xi, e.K_f, m.nbody, gains=feedback.gains())
    sc = rollout.Scenario(duration=1.0, feedback=feedback.Switches.parse("all"),
                          terrain=cases.terrain, vary_body=True)
    batch, _ = rollout.walk_mujoco(m, idx, inds, sc, threads=2)
    for k in range(len(cases)):
        alone, _ = rollout.rollout_mujoco(m, idx, jax.tree.map(lambda a: a[k], inds), sc)
        for a, b in zip(jax.tree.leaves(alone), jax.tree.leaves(batch)):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b)[k], rtol=1e-5, atol=1e-6)
    x = np.asarray(batch.max_x)
    assert len(set(np.round(x[:3], 6))) == 3  # slope, push, body all walk differently


def test_terrain_off_is_the_floor_and_masses_weigh_on_the_fsrs():
    """Two robots set down on the workspace's top: with it on, the soles stand on it; off, they
    drop to the floor (the difference is the workspace's rise). Masses scaled by 1.1 weigh 1.1
    times as much on the FSRs of a robot standing on the flat floor."""
    from mujoco import batch

    m = robot.load_model(terrain="workspace")
    idx = robot.RobotIndex.resolve(m)
    e = tables.paper_table().entry(5.0)
    two = controller.Individual.build(
        np.tile(np.asarray(e.genes, np.float32), (2, 1)), e.xi, e.K_f,
        ground=world.Ground(slope_deg=jnp.zeros(2), friction=jnp.ones(2),
                            terrain_on=jnp.asarray([1.0, 0.0])),
        mass_scale=jnp.asarray([[1.0], [1.1]]))
    own = rollout.robot_fields(jax.tree.map(np.asarray, two), m, idx,
                               rollout.Scenario(terrain="workspace", vary_body=True), xp=np)

    def run(x):
        b = batch.Batch(m, nsim=2, nthread=1)
        b.reset(keyframe=idx.stand_key)
        qpos, sensordata = b.bind("qpos"), b.bind("sensordata")  # bound before the call
        qpos[:, 0] += x
        qpos[:, 2] += world.WORKSPACE.rise if x else 0.0
        for name, value in own.items():
            field = b.expand(name)
            field[:] = np.broadcast_to(value, field.shape)
        b.step(nstep=400)
        return np.array(qpos[:, 2]), np.array(sensordata)[:, list(idx.fsr_adr)].sum(1)

    z, _ = run(0.8)
    assert z[0] - z[1] == pytest.approx(world.WORKSPACE.rise, abs=0.01)
    _, fsr = run(0.0)
    assert fsr[1] / fsr[0] == pytest.approx(1.1, rel=0.02)
    gv = [world.view("workspace", jax.tree.map(lambda a: a[k], two.ground),
                     robot.Truth(torso_pos=jnp.asarray([0.8, 0.0, 0.4]),
                                 torso_mat=jnp.eye(3),
                                 sole_pos=jnp.asarray([[0.8, 0.05, 0.1], [0.8, -0.05, 0.1]]),
                                 sole_mat=jnp.tile(jnp.eye(3), (2, 1, 1)),
                                 corners=jnp.zeros((8, 3))))
          for k in range(2)]
    assert float(gv[1].torso_height - gv[0].torso_height) == pytest.approx(
        world.WORKSPACE.rise, abs=1e-5)


def test_gain_genes_round_trip_and_seeds_lie_in_the_box():
    g = feedback.gains(k1=-0.7, k3=0.001, reset_phase_deg=(10.0, 200.0, 300.0, 45.0))
    genes = feedback.genes_from_gains(g)
    back = feedback.gains_from_genes(genes)
    for k in feedback.FIELDS:
        np.testing.assert_allclose(np.asarray(getattr(back, k)), np.asarray(getattr(g, k)),
                                   rtol=1e-6)
    _, low, high = map(np.asarray, zip(*feedback.GAIN_GENES))
    for seed in (feedback.gains(), feedback.gains(**feedback.NEUTRAL_GAINS)):
        x = np.asarray(feedback.genes_from_gains(seed))
        assert np.all((x >= low) & (x <= high))


def test_the_search_improves_on_its_first_population():
    """The GA over the gains' box (not Table VI's) on a known landscape: the best after ten
    generations is nearer the optimum than the first population's best."""
    _, low, high = zip(*feedback.GAIN_GENES)
    cfg = ga.GAConfig(population=48, generations=10, low=low, high=high)
    target = jnp.linspace(0.2, 0.8, len(low))
    score = lambda g: -jnp.sum((ga.to_unit(g, cfg) - target) ** 2, axis=1)  # noqa: E731
    state = ga.init(jax.random.key(3), cfg)
    assert state.population.shape == (48, len(low))
    ask = jax.jit(ga.ask, static_argnames="cfg")
    first = None
    for k in range(cfg.generations):
        genes = ask(jax.random.key(10 + k), state, cfg)
        assert np.all((np.asarray(genes) >= np.asarray(low) - 1e-6)
                      & (np.asarray(genes) <= np.asarray(high) + 1e-6))
        state = ga.tell(state, genes, score(genes), cfg)
        first = float(state.best_fitness) if first is None else first
    assert float(state.best_fitness) > first + 0.05


def test_evolve_feedback_writes_the_gains_into_the_table(tmp_path, capsys):
    """A tiny search in C MuJoCo: the table it writes is the whole input table, the searched
    entry carrying a `feedback` block that evaluate can load; its log names every case."""
    out = tmp_path / "run"
    assert cli.run(evolve.main, [
        "--evolve", "feedback", "--speed", "5", "--worlds", "flat", "slope:5",
        "--population", "4", "--generations", "1", "--duration", "0.5", "--backend", "mujoco",
        "--video-seconds", "0", "--quiet", "--out", str(out)]) == 0
    t = tables.load_table(str(out / "table.json"))
    assert t.speeds == tables.paper_table().speeds
    e = t.entry(5.0)
    g = feedback.entry_gains(e)
    best = json.loads((out / "runs.jsonl").read_text())["best_genes"]
    assert float(g.k1) == pytest.approx(best["k1"], rel=1e-5)
    assert e.extra["feedback_search"]["cases"] == 2
    assert "feedback_worlds" not in e.extra  # the input's workspace gains are superseded
    assert feedback.entry_gains_and_source(e, "workspace")[1] == "feedback"
    log = json.loads((out / "log.jsonl").read_text().splitlines()[0])
    assert set(log["metrics_of_best"]) == {"flat", "slope +5 deg"}
    assert set(log["terms_of_best"]) == {"scenario_fitness", "survival"}
    assert sum(log["reasons"].values()) == 8  # 4 gain sets x 2 cases
    # the run folder names its cases; a resume whose scenario set differs is refused
    config = json.loads((out / "config.json").read_text())
    assert config["cases"] == ["flat", "slope +5 deg"]
    config["cases"] = ["flat"]
    (out / "config.json").write_text(json.dumps(config))
    capsys.readouterr()
    assert cli.run(evolve.main, ["--resume", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is no longer the one it was started with" in err[0], err


@pytest.mark.parametrize("args, message", [
    (["--worlds", "moon"], "unknown world 'moon'"),
    (["--worlds"], "the scenario set is empty"),
    (["--worlds", "body:0"], "body:N[:SEED] needs whole numbers"),
    (["--worlds", "push:5,0,0,1"], "duration > 0"),
    (["--worlds", "quick", "--duration", "10"], "ends before the push of world 'push paper'"),
    (["--world", "slope:5"], "drop --world"),
    (["--table", "nonexistent.json"], "nonexistent.json"),
    (["--feedback", "turn"], "no controller with gains to search"),
])
def test_evolve_feedback_bad_input_is_one_line_and_exit_2(tmp_path, args, message, capsys):
    out = tmp_path / "run"
    assert cli.run(evolve.main, ["--evolve", "feedback", "--speed", "5", *args,
                                 "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not out.exists()


def test_evolve_gait_refuses_the_options_of_a_feedback_search(tmp_path, capsys):
    out = tmp_path / "run"
    assert cli.run(evolve.main, ["--speed", "5", "--worlds", "flat", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--worlds: for --evolve feedback or closed-loop only" in err[0], err
    assert not out.exists()


def test_robustness_bad_gains_file_is_one_line_and_exit_2(tmp_path, capsys):
    bad = tmp_path / "gains.json"
    bad.write_text(json.dumps({"schema": "mjx_cpg.table/1"}))
    out = tmp_path / "report"
    assert cli.run(robustness.main, ["paper", "--speed", "5", "--gains", str(bad),
                                     "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "is not \"mjx_cpg.gains/1\"" in err[0], err
    assert not out.exists()


def test_robustness_bad_held_out_seed_is_one_line_and_exit_2(tmp_path, capsys):
    out = tmp_path / "report"
    assert cli.run(robustness.main, ["paper", "--speed", "5", "--held-out-seed",
                                     str(scenarios.BODY_SEED), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--held-out-seed: held-out seed" in err[0], err
    assert not out.exists()
    # the report's title names a draw that is not the default one
    assert robustness.set_title({"held_out_seed": 7}, "held-out") == (
        "held out (never searched, seed 7)")
    assert robustness.set_title({}, "held-out") == robustness.SET_TITLES["held-out"]


def test_robustness_set_panel_draws_each_share():
    """The figure's world-set panel: one bar per controller and group and one for the whole
    set, each as high as the share survived and labelled survived/cases."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def share(by_group):
        return {"survived": sum(a for a, _ in by_group.values()),
                "cases": sum(n for _, n in by_group.values()),
                "by_group": {g: {"survived": a, "cases": n} for g, (a, n) in by_group.items()}}
    report = {"controllers": {
        "open loop": {"summary": {"sets": {"held-out": share({"slope": (3, 4), "push": (0, 2)})}}},
        "searched": {"summary": {"sets": {"held-out": share({"slope": (4, 4), "push": (1, 2)})}}}}}
    fig, ax = plt.subplots()
    robustness.plot_set(ax, report, "held-out")
    heights = [b.get_height() for b in ax.patches]
    centres = [b.get_x() + b.get_width() / 2 for b in ax.patches]
    plt.close(fig)
    assert heights == pytest.approx([3 / 4, 0, 3 / 6, 1, 1 / 2, 5 / 6])
    assert centres == pytest.approx([-0.2, 0.8, 1.8, 0.2, 1.2, 2.2])  # side by side per group
    assert [t.get_text() for t in ax.texts] == ["3/4", "0/2", "3/6", "4/4", "1/2", "5/6"]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["slope", "push", "all"]
    assert ax.get_title() == robustness.SET_TITLES["held-out"]


def test_robustness_quick_writes_its_report(tmp_path):
    """The report at a smoke size: four controllers (the paper table's 5 cm/s gait ships
    searched gains and gains for the workspace), every walk in the JSON (the sweeps, then the
    search's worlds), the share of those survived, in all and per group, a PNG and a markdown
    table; a walk shorter than a set's last push is refused."""
    out = tmp_path / "report"
    args = ["paper", "--speed", "5", "--quick", "--duration", "12.5", "--workspace-duration",
            "5", "--max-force", "15", "--backend", "mujoco"]
    assert cli.run(robustness.main, [*args, "--out", str(tmp_path / "no")]) == 2  # held out:
    assert not (tmp_path / "no").exists()  # pushes to 20 s
    assert robustness.main([*args, "--sets", "search", "--out", str(out)]) == 0
    r = json.loads((out / "robustness.json").read_text())
    assert list(r["controllers"]) == ["open loop", "hand-set", "searched", "workspace gains"]
    searched = scenarios.parse(["closed-loop"], 1)
    assert r["sets"] == {"closed-loop": list(scenarios.CLOSED_LOOP_ITEMS)}
    for c in r["controllers"].values():
        n_sweep = len(r["slopes_deg"]) + 4 * len(r["push_forces_n"])
        assert len(c["walks"]["fell"]) == n_sweep + len(searched)
        assert c["summary"]["pushes"].keys() == robustness.AZIMUTHS.keys()
        share = c["summary"]["sets"]["closed-loop"]
        fell = c["walks"]["fell"][n_sweep:]
        assert share["survived"] == fell.count(False) and share["cases"] == len(searched)
        assert sum(g["cases"] for g in share["by_group"].values()) == len(searched)
        assert len(share["fell_in"]) == fell.count(True)
    assert (out / "robustness.png").read_bytes()[:4] == b"\x89PNG"
    md = (out / "robustness.md").read_text()
    assert "| searched |" in md and "the search's worlds, survived by group" in md
