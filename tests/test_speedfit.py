"""The speed fit: genes as smooth functions of speed, a table with an entry for any speed."""

import json
import re

import numpy as np
import pytest

from mjx_cpg import cli, speedfit, tables
from mjx_cpg.gait import GENES

SPEEDS = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0)


def truth(v):
    """A known quadratic per gene inside Table VI's box."""
    u = 0.2 + 0.6 * ((np.asarray(v)[..., None] - 1) / 8) ** 2 * np.linspace(0.2, 1, len(GENES))
    return tables.GENE_LOW + u * (tables.GENE_HIGH - tables.GENE_LOW)


def run_folder(path, speeds, noise, seed=0, passed=True):
    rng = np.random.default_rng(seed)
    path.mkdir()
    (path / "config.json").write_text(json.dumps({"settings": {"evolve": "gait"},
                                                  "device": "cpu", "backend": "mujoco"}))
    rows = []
    for i, v in enumerate(speeds):
        g = truth(v) + noise * rng.normal(size=len(GENES)) * (tables.GENE_HIGH - tables.GENE_LOW)
        rows.append({"speed_cm_s": v, "repeat": i, "passed": passed,
                     "best_genes": dict(zip(GENES, map(float, g)))})
    (path / "runs.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    return path


def test_fit_recovers_smooth_genes_and_gives_any_speed_in_range(tmp_path):
    a = run_folder(tmp_path / "a", SPEEDS, 0.01, seed=1)
    b = run_folder(tmp_path / "b", SPEEDS + (3.0, 3.0), 0.01, seed=2)  # 3 cm/s has 4 runs
    failed = run_folder(tmp_path / "c", (5.0,), 0.0, passed=False)
    out = tmp_path / "fit.json"
    assert cli.run(speedfit.main, [str(a), str(b), str(failed), "--hold-out", "6",
                                   "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["held_out_cm_s"] == [6.0] and 6.0 not in doc["fit_speeds_cm_s"]
    assert doc["points"] == 2 * 9 + 2 - 2  # failed runs and the held-out speed left out
    assert doc["errors"]["rms_residual_unit_box"] < 0.02  # the noise is 1 % of the box
    assert all(e < 0.05 * (tables.TABLE_VI[g][1] - tables.TABLE_VI[g][0])
               for g, e in doc["errors"]["leave_one_speed_out_rms"].items())
    t = tables.load_table(str(out))
    e = t.entry(6.3)  # any speed in range, the held-out one too
    np.testing.assert_allclose(e.genes, truth(6.3), atol=0.03 * (tables.GENE_HIGH -
                                                                 tables.GENE_LOW).max())
    assert (e.K_f, e.xi) == pytest.approx(tables.kf_xi_for_speed(6.3))
    assert (out.with_suffix(".png")).stat().st_size > 10_000
    with pytest.raises(tables.TableError, match="outside the fitted range"):
        t.entry(9.5)


def test_fitted_gaits_stay_in_the_box():
    coef = np.zeros((len(GENES), 3))
    coef[:, 0] = 1.0  # u = v^2: far outside [0, 1] at 9 cm/s
    g = tables.evaluate_unit(coef, 9.0)
    np.testing.assert_allclose(g, tables.GENE_HIGH)


def damaged(path):
    folder = run_folder(path / "x", SPEEDS, 0.0)
    (folder / "config.json").write_text("{not json")
    return folder


@pytest.mark.parametrize("make, message", [
    (lambda p: p, "not an evolve run folder"),
    (damaged, "is damaged"),
    (lambda p: run_folder(p / "x", (1.0, 5.0), 0.0), "needs more than 2 speeds"),
    (lambda p: run_folder(p / "x", SPEEDS, 0.0, passed=False), "no passing GA run"),
])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, make, message):
    folder = make(tmp_path)
    assert cli.run(speedfit.main, [str(folder), "--out", str(tmp_path / "f.json")]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not (tmp_path / "f.json").exists()


def test_validation_walks_the_fitted_gait_and_judges_it_by_its_measured_speed(tmp_path):
    """Each row is the walk of the fitted entry at that speed (the same as walking it alone),
    and `ok` is "within 10 % of the request and upright"."""
    from mjx_cpg import controller, metrics, robot, rollout

    folder = run_folder(tmp_path / "a", SPEEDS, 0.0)
    table = tables.FittedTable(speedfit.fit_document([folder]), "")
    rows = speedfit.validate(table, [2.5, 6.5], ["mujoco"], duration=2.0)
    assert [(r["speed_cm_s"], r["backend"]) for r in rows] == [(2.5, "mujoco"), (6.5, "mujoco")]
    m = robot.load_model(lean=True)  # the batched walks' model (no body-ground contacts)
    for r in rows:
        e = table.entry(r["speed_cm_s"])
        ind = controller.Individual.build(e.genes, e.xi, e.K_f)
        alone, _ = rollout.rollout_mujoco(m, robot.RobotIndex.resolve(m), ind,
                                          rollout.Scenario(duration=2.0))
        s = metrics.summary(alone, 2.0)
        assert r["measured_cm_s"] == pytest.approx(s["velocity_cm_s"], abs=1e-3)
        assert r["fell"] == s["fell"]
        assert r["error"] == pytest.approx(s["velocity_cm_s"] / r["speed_cm_s"] - 1, abs=1e-3)
        assert r["ok"] == (abs(r["error"]) <= 0.10 and not r["fell"])


@pytest.mark.parametrize("extra, out, message", [
    (["--validate"], "f.json", "name some"),
    (["--hold-out", "9.5", "--validate", "mujoco"], "f.json", "outside the fitted range"),
    ([], "f.png", "ending in .json"),  # the plot would have overwritten the fit
])
def test_bad_requests_are_refused_before_writing(tmp_path, capsys, extra, out, message):
    folder = run_folder(tmp_path / "a", SPEEDS, 0.0)
    assert cli.run(speedfit.main, [str(folder), *extra, "--out", str(tmp_path / out)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1
    assert not (tmp_path / out).exists()


def test_the_shipped_fitted_table_walks_a_held_out_speed(capsys):
    """data/fitted.json: `evaluate fitted` takes any speed in range, and at a speed left out of
    the fit its gait walks within 10 % of the request for 30 s without falling (C MuJoCo)."""
    from mjx_cpg import evaluate

    doc = tables.load_table("fitted").doc
    held = doc["held_out_cm_s"]
    assert held and not set(held) & set(doc["fit_speeds_cm_s"])
    assert doc["provenance"][0]["commit"] and doc["fitted_by"]["versions"]["mujoco"]
    v = 6.5 if 6.5 in held else held[-1]
    assert cli.run(evaluate.main, ["fitted", "--speed", str(v), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert not r["fell"] and abs(r["velocity_cm_s"] / v - 1) <= 0.10
    assert r["fitness_reason"] == "ok" and r["fitness"] > 2.0  # and the fitness accepts it
    assert tables.gait_for_speed(6.3).genes == tables.load_table("fitted").entry(6.3).genes


def test_knots_give_the_polynomial_through_them():
    ks = speedfit.knot_speeds(1.0, 9.0, 2)
    u = np.random.default_rng(0).uniform(size=(len(GENES), 3))
    coef = speedfit.coef_from_knots(u, ks)
    np.testing.assert_allclose(np.stack([np.polyval(c, ks) for c in coef]), u, atol=1e-9)


def test_the_curve_search_keeps_the_best_curve_and_the_table_uses_it(tmp_path, capsys):
    """Seeded with the least-squares curve and elitist, the search ends no worse than that
    curve, and its best never drops from one generation to the next; its score is the mean
    over the fit speeds; the written table walks the searched curve. Points: the paper's Table
    VII gaits, so that some walks are accepted."""
    folder = tmp_path / "paper"
    folder.mkdir()
    (folder / "config.json").write_text(json.dumps({"settings": {"evolve": "gait"}}))
    rows = [{"speed_cm_s": e.speed_cm_s, "repeat": 0, "passed": True,
             "best_genes": dict(zip(GENES, map(float, e.genes)))}
            for e in tables.paper_table().entries]
    (folder / "runs.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    out = tmp_path / "fit.json"
    assert cli.run(speedfit.main, [str(folder), "--search", "2", "--search-population", "4",
                                   "--backend", "mujoco", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    gens = [re.search(r"best mean fitness (\S+) \(so far (\S+)\)", line).groups()
            for line in err.splitlines() if "search generation" in line]
    now, so_far = np.asarray(gens, float).T
    assert len(now) == 2
    # elitism, on each generation's own walks (C MuJoCo: the elite walks again the same)
    assert now[1] >= now[0] - 1e-3
    written = json.loads(out.read_text())
    found = written["curve_search"]
    # the first generation walks the least-squares curve itself among its candidates
    assert now[0] >= found["least_squares_mean_fitness"] - 1e-3
    assert found["mean_fitness"] == pytest.approx(so_far[-1], abs=1e-3)
    assert so_far[-1] == pytest.approx(now.max(), abs=1e-3)
    assert found["mean_fitness"] == pytest.approx(np.mean(found["fitness_per_speed"]), abs=1e-3)
    assert found["speeds_cm_s"] == written["fit_speeds_cm_s"] == [1.0, 3.0, 5.0, 7.0, 9.0]
    lsq = speedfit.fit_document([folder])["coefficients_unit_box"]
    assert written["least_squares_coefficients_unit_box"] == lsq
    coef = np.asarray([written["coefficients_unit_box"][g] for g in GENES])
    np.testing.assert_allclose(tables.load_table(str(out)).entry(4.2).genes,
                               tables.evaluate_unit(coef, 4.2), rtol=1e-6)
