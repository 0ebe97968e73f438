"""The closed loop centred on the gait (feedback.py) and gait and gains evolved together
(`evolve --evolve closed-loop`, objectives.ClosedLoop): the genome, the lean reference, the
phase-locked push detector, the search and its bad input."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_cpg import (cli, controller, evolution, evolve, feedback, gait, objectives, robot,
                     rollout, scenarios, tables)

from table_checks import c_mujoco_checks

SMALL_SET = ["flat", "slope:6", "push:20,0.1,90,1.5"]


def settings(**kw) -> dict:
    return {**evolution.DEFAULTS, "evolve": "closed-loop", "worlds": SMALL_SET, "duration": 3.0,
            "speed": [5.0], **kw}


@pytest.mark.parametrize("tau_gene, warmup_gene, hold_genes",
                         [(False, False, False), (True, False, False), (True, True, True)])
def test_the_genome_decodes_into_the_gait_and_gains_it_encodes(tau_gene, warmup_gene, hold_genes):
    """Robot i * S + s walks genome i's ten gait genes with its gains in case s; theta_ref is
    the genome's measured lean, not a gene; the table's gains block carries them all. With
    --search-posture-tau the posture loop's averaging time is one more gene, else 1 s; with
    --search-posture-warmup the average's warm-up one more, else none; with
    --search-posture-hold the hold's time and threshold two more, else no hold."""
    nbody = robot.load_model().nbody
    obj = objectives.ClosedLoop(settings(search_posture_tau=tau_gene,
                                         search_posture_warmup=warmup_gene,
                                         search_posture_hold=hold_genes), nbody)
    assert obj.gene_names[:10] == gait.GENES and "theta_ref" not in obj.gene_names
    names = ([n for n, _, _ in feedback.CLOSED_LOOP_GAIN_GENES] + ["posture_tau_s"] * tau_gene
             + ["posture_warmup_s"] * warmup_gene
             + ["posture_hold_s", "posture_hold_threshold"] * hold_genes)
    assert list(obj.gene_names[10:]) == names
    low, high = map(np.asarray, obj.box())
    assert (low[-1], high[-1]) == ((3.0, 12.0) if hold_genes else (0.5, 5.0) if tau_gene
                                   else (0.0, 360.0))
    genes = jnp.asarray(low + (high - low) * np.random.default_rng(0).uniform(size=(3, len(low))),
                        jnp.float32)
    state = objectives.ga.GAState(population=genes, fitness=jnp.zeros(3),
                                  evaluations=jnp.ones(3, jnp.int32), best_genes=genes[0],
                                  best_fitness=jnp.asarray(-2.0),
                                  history=jnp.zeros(8), generation=jnp.asarray(1))
    inds = obj.individuals(obj.template(None, state, 5.0), genes)
    inds = obj.with_reference(inds, jnp.asarray([0.1, 0.2, 0.3]))
    s = len(SMALL_SET)
    for i in range(3):
        for c in range(s):
            r = i * s + c
            np.testing.assert_array_equal(np.asarray(inds.gait.genes())[r], genes[i, :10])
            for j, name in enumerate(names):
                got = (np.asarray(inds.gains.reset_phase_deg)[r][
                    feedback.PUSH_DIRECTIONS.index(name.removeprefix("reset_phase_"))]
                       if name.startswith("reset_phase_") else np.asarray(getattr(inds.gains,
                                                                                  name))[r])
                assert got == pytest.approx(float(genes[i, 10 + j]))
            assert float(inds.gains.theta_ref[r]) == pytest.approx(0.1 * (i + 1))
        np.testing.assert_allclose(np.asarray(inds.ground.slope_deg)[i * s:(i + 1) * s],
                                   [0, 6, 0])
    back = feedback.gains_from_json(obj.gains_json(np.asarray(genes[1]), 0.25))
    assert float(back.theta_ref) == pytest.approx(0.25)
    assert float(back.k1) == pytest.approx(float(genes[1, 10]))
    assert float(back.kappa_cm) == pytest.approx(float(genes[1, 14]))
    tau = genes[1, 10 + names.index("posture_tau_s")] if tau_gene else 1.0
    assert float(back.posture_tau_s) == pytest.approx(float(tau))
    warmup = genes[1, 10 + names.index("posture_warmup_s")] if warmup_gene else 0.0
    assert float(back.posture_warmup_s) == pytest.approx(float(warmup))
    hold = genes[1, 10 + names.index("posture_hold_s")] if hold_genes else 0.0
    assert float(back.posture_hold_s) == pytest.approx(float(hold))


def test_the_fitness_is_eq_3_on_flat_ground_plus_survival_and_progress_elsewhere():
    """Two genomes x three worlds: the flat walk's paper fitness (its restrictions apply there
    only), the mean standing fraction and the mean progress (velocity / request, in 0..1) of
    the other worlds, each genome's cases kept apart (individual-major)."""
    from tests.test_fitness import walk

    walks = [walk(), walk(v_cm_s=2.5, lean_deg=25), walk(fell=True),  # genome 0
             walk(lean_deg=25), walk(v_cm_s=7.0), walk(v_cm_s=5.0)]  # genome 1
    m = jax.tree.map(lambda *a: jnp.stack(a), *walks)
    f, terms, code = objectives.fitness.closed_loop_score(m, 5.0, 30.0, 3, 0)
    assert terms["flat_fitness"][0] == pytest.approx(3.0, abs=1e-5)
    assert terms["flat_fitness"][1] == objectives.fitness.FLOOR  # leaning on flat ground
    assert terms["survival"][0] == pytest.approx((1.0 + 12.0 / 30.0) / 2)  # fell at 12 s
    assert terms["survival"][1] == pytest.approx(1.0)
    assert terms["progress"][0] == pytest.approx((0.5 + 1.0) / 2, abs=1e-5)  # leaning counts
    assert terms["progress"][1] == pytest.approx(1.0, abs=1e-5)  # 7 cm/s: at most the request
    np.testing.assert_allclose(f, [sum(float(t[0]) for t in terms.values()),
                                   sum(float(t[1]) for t in terms.values())], rtol=1e-6)
    assert [objectives.fitness.REASONS[c] for c in np.asarray(code)[0]] == [
        "ok", "torso_inclination", "fell"]


def test_posture_acts_from_the_first_tick_on_the_stand_pose():
    """A robot that read the stand pose on flat ground and then finds itself tipped back (an
    ascent) moves its stand pose's hip pitch at once by the posture loop's correction, in the
    direction that leans the torso forward (smaller HipPitch); on flat ground it does nothing."""
    m = robot.load_model(imu=True)
    idx = robot.RobotIndex.resolve(m)
    e = tables.paper_table().entry(5.0)
    g = feedback.gains(theta_ref=0.2, k1=-0.8, k2=0.0, posture_tau_s=0.5)
    ind = controller.Individual.build(e.genes, e.xi, e.K_f, gains=g)
    sw = feedback.Switches(posture=True)
    from tests.test_feedback import sensors, tilted_gravity

    flat_reading = sensors(accel=tilted_gravity(0.18))
    hips = np.flatnonzero(np.asarray(idx.hip_pitch_mask))
    uphill = sensors(accel=tilted_gravity(0.18 - np.deg2rad(10)))

    def walk(switches, later):
        st = controller.init(ind, flat_reading)
        out = []
        for k in range(21):  # the standing robot's filter settles within 0.2 s
            st, ctrl, tr = controller.tick(ind, st, later if k else flat_reading, k * 0.01, idx,
                                           switches, 0.01, 1.0)
            out.append((np.asarray(ctrl), tr, st))
        return out

    on_flat, open_loop = walk(sw, flat_reading), walk(feedback.Switches(), uphill)
    np.testing.assert_allclose(on_flat[0][0], np.asarray(idx.stand_ctrl), atol=1e-6)
    for (a, _, _), (b, _, _) in zip(on_flat, walk(feedback.Switches(), flat_reading)):
        np.testing.assert_allclose(a, b, atol=5e-3)  # flat: the reference moves off 0.18 only
    ctrl, tr, st = walk(sw, uphill)[-1]
    assert float(tr.theta_hat) == pytest.approx(0.18 - np.deg2rad(10), abs=0.005)
    # the loop regulates the lean averaged over the gains' posture_tau_s, 0.2 s into the walk
    slow = float(st.feedback.slow_pitch)
    settled = 1 - np.exp(-0.2 / 0.5)
    assert slow == pytest.approx(0.18 - np.deg2rad(10) * settled, abs=0.01)
    ref = 0.18 + 0.2 * (0.2 - 0.18)  # the reference 0.2 s into the 1 s ramp
    delta = ctrl - open_loop[-1][0]  # the same CPG, the same blend: only the correction
    np.testing.assert_allclose(delta[hips], -0.8 * (ref - slow), atol=1e-5)
    assert np.all(delta[hips] < -0.02)
    np.testing.assert_array_equal(np.delete(delta, hips), 0.0)


@pytest.fixture(scope="module")
def walks():
    """The paper's 5 cm/s gait, posture and phase resetting on with the default gains and its
    own lean as theta_ref, in C MuJoCo: 60 s on flat ground and on the workspace, 30 s on
    slopes it walks open loop, and the paper's push from each azimuth; and its open-loop
    calibration walk."""
    e = tables.paper_table().entry(5.0)
    lean = objectives.measured_lean(tuple(e.genes), e.xi, e.K_f)
    m = robot.load_model(terrain="workspace", imu=True)
    idx = robot.RobotIndex.resolve(m)
    items = ["flat", "workspace", "slope:8", "slope:-5",
             *(f"push:25,0.1,{az},support" for az in (0, 90, 180, 270))]
    cases = scenarios.parse(items, m.nbody)
    inds = cases.individuals(e.genes, e.xi, e.K_f, m.nbody, gains=feedback.gains(theta_ref=lean))
    sc = rollout.Scenario(duration=60.0, feedback=feedback.Switches.parse("posture,reset"),
                          terrain="workspace")
    acc, rec = rollout.walk_mujoco(m, idx, inds, sc, record=True)
    return {"entry": e, "lean": lean, "names": cases.names, "metrics": acc,
            "trace": jax.tree.map(np.asarray, rec.trace)}


def test_the_lean_reference_is_the_walks_own_and_the_posture_loop_keeps_it(walks):
    """The measured lean is what the attitude estimate reads of the open-loop walk (within
    0.6 degrees), and with it as theta_ref the posture loop's correction of bias1 averages zero
    over 60 s of flat walking: the loop leaves a good walk alone."""
    tr = jax.tree.map(lambda a: a[0], walks["trace"])
    after = slice(200, None)
    assert float(np.mean(tr.theta_hat[after])) == pytest.approx(walks["lean"], abs=0.01)
    correction = tr.bias1[after] - walks["entry"].genes[6]
    assert abs(float(np.mean(correction))) < 0.005
    assert float(np.std(correction)) > 1e-3  # the loop does act


def test_no_push_is_detected_while_walking_and_the_papers_push_within_50_ms(walks):
    """The phase-locked detector stays below the default threshold for 60 s of flat walking,
    60 s on the workspace and 30 s on the slopes (walked standing), and catches the paper's push
    (25 N, 0.1 s, at its event) from each azimuth within 50 ms, in its sector."""
    acc, tr = walks["metrics"], walks["trace"]
    thr = float(feedback.gains().reset_threshold)
    for k, name in enumerate(walks["names"]):
        if name.startswith("push"):
            onset = float(acc.push_onset[k][0])
            first = np.flatnonzero(tr.detected[k])[0] * 0.01
            assert onset <= first <= onset + 0.05 + 1e-6, name
        else:
            seconds = 30.0 if name.startswith("slope") else 60.0
            assert float(acc.fall_time[k]) > seconds, name
            ticks = int(seconds * 100)
            assert not tr.detected[k][:ticks].any(), name
            assert float(tr.push_signal[k][400:ticks].max()) < thr - 0.3, name


def test_the_closed_loop_search_improves_and_writes_gait_and_gains(tmp_path, capsys):
    """A tiny `evolve --closed-loop` in C MuJoCo (8 genomes x 3 worlds x 3 s): the best of its
    last generation beats the best of its first (the seeds among it), every log line names the
    terms and the best genome's measured reference, and the table entry carries the best
    genome's gait with its gains, theta_ref the gait's lean measured again; a resume whose
    world set changed is refused in one line."""
    out = tmp_path / "run"
    assert evolve.main(["--closed-loop", "--speed", "5", "--population", "8", "--generations",
                        "3", "--duration", "3", "--worlds", *SMALL_SET, "--backend", "mujoco",
                        "--video-seconds", "0", "--quiet", "--out", str(out)]) == 0
    log = [json.loads(x) for x in (out / "log.jsonl").read_text().splitlines()]
    assert [r["generation"] for r in log] == [1, 2, 3]
    assert log[-1]["best"] > log[0]["best"] + 0.01
    for r in log:
        assert set(r["terms_of_best"]) == {"flat_fitness", "survival", "progress"}
        assert r["best"] == pytest.approx(sum(r["terms_of_best"].values()), abs=1e-5)
        assert set(r["metrics_of_best"]) == set(scenarios.parse(SMALL_SET, 1).names)
        assert 0.0 < r["theta_ref_of_best"] < 0.4
    e = tables.load_table(str(out / "best-table.json")).entry(5.0)
    run = json.loads((out / "runs.jsonl").read_text())
    best = [run["best_genes"][g] for g in objectives.ClosedLoop.gene_names]
    assert list(e.genes) == pytest.approx(best[:10])
    g = feedback.entry_gains(e)
    assert float(g.k1) == pytest.approx(best[10]) and float(g.reset_threshold) == pytest.approx(
        best[16])
    assert float(g.theta_ref) == pytest.approx(objectives.measured_lean(
        tuple(e.genes), e.xi, e.K_f))
    assert e.extra["closed_loop_search"]["cases"] == len(SMALL_SET)
    config = json.loads((out / "config.json").read_text())
    config["cases"] = config["cases"][:-1]
    (out / "config.json").write_text(json.dumps(config))
    capsys.readouterr()
    assert cli.run(evolve.main, ["--resume", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no longer the one it was started with" in err[0], err


def test_onset_jitter_moves_each_timed_push_alike_for_the_whole_population():
    """--onset-jitter S: each generation's key moves every timed push by one draw per world
    within +/- S s, the same for every genome; pushes at the paper's event, worlds without a
    push and the GA's own draws stay as they are; another generation, another draw."""
    nbody = robot.load_model().nbody
    worlds = ["flat", "push:25,0.1,90,1.5", "push:25,0.1,0,support", "push:20,0.1,180,2.0"]
    plain = objectives.ClosedLoop(settings(worlds=worlds), nbody)
    moved = objectives.ClosedLoop(settings(worlds=worlds, onset_jitter=0.3), nbody)
    cfg = evolution.ga_config(settings(population=5), plain)
    assert not cfg.noisy and evolution.ga_config(settings(population=5, onset_jitter=0.3),
                                                 moved).noisy
    assert cfg.n_elite() == 1 and evolution.ga_config(settings(population=5, elite=3),
                                                      plain).n_elite() == 3
    state = objectives.ga.init(jax.random.key(0), cfg)
    template = plain.template(None, state, 5.0)
    given = np.asarray(template.push.start_s)[:, 0].reshape(5, 4)
    ask0, ask = objectives.steps(plain, cfg)[0], objectives.steps(moved, cfg)[0]
    starts = []
    for generation in (1, 2):
        key = jax.random.fold_in(jax.random.key(1), generation)
        genes0, inds0 = ask0(key, state, template)
        genes, inds = ask(key, state, template)
        np.testing.assert_array_equal(genes, genes0)
        np.testing.assert_array_equal(np.asarray(inds0.push.start_s)[:, 0].reshape(5, 4), given)
        start = np.asarray(inds.push.start_s)[:, 0].reshape(5, 4)
        assert (start == start[0]).all()  # one draw per world for every genome
        np.testing.assert_array_equal(start[:, [0, 2]], given[:, [0, 2]])
        shift = start[0, [1, 3]] - given[0, [1, 3]]
        assert (np.abs(shift) <= 0.3 + 1e-6).all() and (np.abs(shift) > 1e-4).all()
        starts.append(start[0])
    assert not np.allclose(starts[0], starts[1])
    # the duration must hold a timed push moved S later; worlds without one take any S
    evolution.settings(settings(worlds=["flat", "push:25,0.1,0,support"], duration=30.0,
                                onset_jitter=40.0))
    with pytest.raises(cli.UserError, match="ends before the push of world 'push 25,0.1,90,1.5'"):
        evolution.settings(settings(worlds=worlds, duration=3.0, onset_jitter=1.5))


def test_the_log_names_the_onsets_each_generation_walked_under_onset_jitter(tmp_path):
    """`evolve --closed-loop --onset-jitter 0.4` in C MuJoCo: each log line has the onset the
    generation walked each timed push at (within 0.4 s of the given one, another each
    generation); the flat world has none. The run's best genome is generation 1's best, the
    one walked twice (a noisy search's best is chosen among the re-walked elite)."""
    out = tmp_path / "run"
    assert evolve.main(["--closed-loop", "--speed", "5", "--population", "4", "--generations",
                        "2", "--duration", "3", "--worlds", *SMALL_SET, "--onset-jitter", "0.4",
                        "--backend", "mujoco", "--video-seconds", "0", "--quiet",
                        "--out", str(out)]) == 0
    log = [json.loads(x) for x in (out / "log.jsonl").read_text().splitlines()]
    onsets = [r["push_onsets_s"] for r in log]
    assert [set(o) for o in onsets] == [{"push 20,0.1,90,1.5"}] * 2
    walked = [o["push 20,0.1,90,1.5"] for o in onsets]
    assert all(abs(t - 1.5) <= 0.4 + 1e-6 for t in walked) and walked[0] != walked[1]
    (run,) = [json.loads(x) for x in (out / "runs.jsonl").read_text().splitlines()]
    assert run["best_genes"] == pytest.approx(log[0]["genes_of_best"])
    assert log[1]["best_so_far"] == pytest.approx(run["best_fitness"])


@pytest.mark.parametrize("args, message", [
    (["--onset-jitter", "-0.2"], "--onset-jitter must be 0 s or more"),
    (["--worlds", "moon"], "unknown world 'moon'"),
    (["--worlds"], "the scenario set is empty"),
    (["--worlds", "slope:5", "workspace"], "needs the flat world and at least one other"),
    (["--worlds", "flat"], "needs the flat world and at least one other"),
    (["--evolve", "feedback"], "--closed-loop is --evolve closed-loop"),
    (["--world", "slope:5"], "drop --world"),
])
def test_evolve_closed_loop_bad_input_is_one_line_and_exit_2(tmp_path, args, message, capsys):
    out = tmp_path / "run"
    assert cli.run(evolve.main, ["--closed-loop", "--speed", "5", *args,
                                 "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not out.exists()


def test_the_shipped_closed_loop_table_walks_flat_ground_at_every_speed():
    """`closed-loop` (built in): five speeds, each with one gains block whose theta_ref is its
    gait's measured lean; walked together in C MuJoCo with every controller for 30 s on flat
    ground, each passes eq. (3) with both restrictions (>= 2.4) within 10 % of its speed."""
    t = tables.load_table("closed-loop")
    assert t.speeds == (1.0, 3.0, 5.0, 7.0, 9.0)
    gains = [feedback.entry_gains(e) for e in t.entries]
    for e, g in zip(t.entries, gains):
        search = e.extra["closed_loop_search"]
        assert search["cases"] == len(scenarios.parse(search["worlds"], 4).cases)
        assert float(g.theta_ref) == pytest.approx(
            objectives.measured_lean(tuple(e.genes), e.xi, e.K_f), abs=1e-6)
    for e, check in zip(t.entries, c_mujoco_checks(t, closed_loop=True)):
        assert evolution.walks(check, e.speed_cm_s), (e.speed_cm_s, check)


def test_the_held_out_cases_are_none_of_the_searched_ones():
    """The held-out set shares no case with the closed-loop search's: its slopes are the
    integers within +/-15 degrees the search skips, its pushes come at other onsets or forces
    and from at least 15 degrees off a sector centre (or on a slope), its bodies from another
    seed; 54 cases in all."""
    searched = scenarios.parse(["closed-loop"], 25)
    held = scenarios.parse(["held-out"], 25)
    assert len(held) == 54 and not set(held.names) & set(searched.names)
    slopes = sorted(float(c.ground.slope_deg) for c in held.cases if c.group == "slope")
    assert slopes == [d for d in range(-15, 16) if d not in (0, 4, 8, 12, -4, -8, -12)]
    for c in held.cases:
        if c.group == "push":
            az = float(np.asarray(c.push.azimuth_deg)[0]) % 90
            assert 15 <= az <= 75, c.name
    assert {c.group for c in held.cases} == {"slope", "push", "body", "slope+push"}


def test_a_fresh_held_out_draw_changes_only_its_pushes_and_bodies():
    """`held-out:SEED` draws the random pushes and bodies from SEED: the default seed gives the
    set `held-out` case for case, another seed the same slopes and slopes with a push but other
    pushes and bodies, none of them a searched case; the search's body seed and a seed that is
    not a whole number are refused."""
    held = scenarios.parse(["held-out"], 25)
    assert scenarios.parse([f"held-out:{scenarios.HELD_OUT_SEED}"], 25).names == held.names
    fresh = scenarios.parse(["held-out:7"], 25)
    assert len(fresh) == len(held)
    same = {"slope", "slope+push"}
    for a, b in zip(held.cases, fresh.cases):
        assert a.group == b.group
        assert (a.name == b.name) == (a.group in same), (a.name, b.name)
    assert not set(fresh.names) & set(scenarios.parse(["closed-loop"], 25).names)
    for bad, why in ((f"held-out:{scenarios.BODY_SEED}", "searched bodies' seed"),
                     ("held-out:x", "needs a whole number")):
        with pytest.raises(ValueError, match=why):
            scenarios.parse([bad], 25)
