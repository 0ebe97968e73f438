"""`python -m mjx_cpg.evolve`: the run folder, resume after kill -9, bad input, table entries."""

import hashlib
import json
import re
import pathlib
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from mjx_cpg import campaign, cli, evolution, evolve, gait, objectives, population, tables
from mjx_cpg.runfolder import RunFolder

# Small enough for a 2-core CPU, large enough that a generation takes a few tenths of a second:
# four GA runs (two speeds, two repeats) walked together in each generation.
SMALL = ["--speed", "3", "5", "--repeats", "2", "--population", "12", "--generations", "3",
         "--duration", "2",
         "--backend", "mujoco", "--seed", "3", "--video-seconds", "0", "--quiet"]


def run(argv, capsys):
    code = cli.run(evolve.main, argv)
    out, err = capsys.readouterr()
    return code, out, err


def snapshot(folder: pathlib.Path) -> dict:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    out = tmp_path_factory.mktemp("evolve") / "full"
    assert cli.run(evolve.main, SMALL + ["--out", str(out)]) == 0
    return out


def lines(folder: pathlib.Path, name: str = "log.jsonl") -> list[dict]:
    return [json.loads(x) for x in (folder / name).read_text().splitlines()]


def by_run(log: list[dict]) -> dict:
    """(speed, repeat) -> that GA run's log lines, in order."""
    out = {}
    for r in log:
        out.setdefault((r["speed_cm_s"], r["repeat"]), []).append(r)
    return out


def test_run_folder_holds_config_log_checkpoints_table_and_plot(uninterrupted):
    d = uninterrupted
    config = json.loads((d / "config.json").read_text())
    assert config["settings"]["population"] == 12 and config["backend"] == "mujoco"
    runs = by_run(lines(d))
    assert sorted(runs) == [(3.0, 0), (3.0, 1), (5.0, 0), (5.0, 1)]
    for (v, rep), log in runs.items():
        assert [r["generation"] for r in log] == list(range(1, len(log) + 1))
        for r in log:
            assert set(r["terms_of_best"]) == {"velocity", "distance", "deviation", "stability"}
            assert r["best"] >= r["median"] and sum(r["reasons"].values()) == 12
            assert r["seconds"] > 0 and r["robot_seconds_per_second"] > 0
            assert r["runs_together"] >= 1 and 0 < r["simulated_fraction"] <= 1
        best = [r["best"] for r in log]  # each generation's own walks
        assert best == sorted(best)  # elitism: the elite walks again the same (C MuJoCo)
        assert [r["best_so_far"] for r in log] == list(np.maximum.accumulate(best))
        assert (d / "checkpoints" / f"v{v:g}_r{rep}" / str(len(log))).is_dir()
    assert runs[(3.0, 0)][0]["runs_together"] == 4  # the first generation: all four at once
    assert runs[(3.0, 0)][0]["simulated_fraction"] < 0.9  # the fallen stopped early
    table = tables.load_table(str(d / "table.json"))
    e = table.entry(3.0)
    assert (e.K_f, e.xi) == pytest.approx(tables.kf_xi_for_speed(3.0))
    assert e.extra["best_fitness"] == max(r[-1]["best_so_far"] for k, r in runs.items()
                                          if k[0] == 3.0)
    assert e.extra["check_reason_c_mujoco"] in ("ok", "fell", "torso_inclination", "swing_foot")
    assert tables.load_table(str(d / "table.csv")).entry(3.0).genes == pytest.approx(e.genes,
                                                                                     abs=1e-5)
    assert (d / "fitness.png").stat().st_size > 1000
    # best-table: each speed's best run's genes, checked in C MuJoCo on its own
    best = tables.load_table(str(d / "best-table.json"))
    done = lines(d, "runs.jsonl")
    for v in (3.0, 5.0):
        top = max((r for r in done if r["speed_cm_s"] == v), key=lambda r: r["best_fitness"])
        b = best.entry(v)
        assert b.genes == pytest.approx([top["best_genes"][g] for g in gait.GENES])
        assert b.extra["gait"] == f"the best run's (repeat {top['repeat']})"
        assert b.extra["best_fitness"] == pytest.approx(top["best_fitness"])
        # the same walk as the GA's last generation scored it (C MuJoCo is deterministic)
        assert b.extra["check_fitness_c_mujoco"] == pytest.approx(top["best_fitness"], abs=1e-4)
    assert tables.load_table(str(d / "best-table.csv")).entry(5.0).genes == pytest.approx(
        best.entry(5.0).genes, abs=1e-5)


def test_compaction_changes_no_score(uninterrupted, tmp_path):
    """The same campaign with every robot walked the whole time (--segment 0): C MuJoCo gives
    the same table and the same generations, bit for bit."""
    out = tmp_path / "whole"
    assert cli.run(evolve.main, SMALL + ["--out", str(out), "--segment", "0"]) == 0
    assert lines(out, "runs.jsonl") and all(r["simulated_fraction"] == 1 for r in lines(out))
    a, b = (tables.load_table(str(d / "table.json")) for d in (out, uninterrupted))
    for v in (3.0, 5.0):
        assert a.entry(v).genes == b.entry(v).genes
        assert a.entry(v).extra["best_fitness"] == b.entry(v).extra["best_fitness"]
    key = lambda r: (r["speed_cm_s"], r["repeat"], r["generation"], r["best"])  # noqa: E731
    assert sorted(map(key, lines(out))) == sorted(map(key, lines(uninterrupted)))


def assert_a_rolling_window_of_two(folder: pathlib.Path) -> None:
    """Never more than two runs live, each next run starting only when one has finished, every
    walk full until the last."""
    log, finished = lines(folder), [(r["speed_cm_s"], r["repeat"])
                                    for r in lines(folder, "runs.jsonl")]
    last = {(r["speed_cm_s"], r["repeat"]): i for i, r in enumerate(log)}
    first = {}
    for i, r in enumerate(log):
        first.setdefault((r["speed_cm_s"], r["repeat"]), i)
        assert sum(first[t] <= i <= last[t] for t in first) <= 2
    order = sorted(first, key=first.get)
    assert order == [(3.0, 0), (3.0, 1), (5.0, 0), (5.0, 1)]
    for k, t in enumerate(order[2:]):  # a run starts right after the k-th run to finish
        assert first[t] > last[finished[k]]
    assert {r["runs_together"] for r in log[:last[finished[-2]]]} == {2}


def test_resume_after_kill_9_gives_the_same_table(uninterrupted, tmp_path, capsys):
    """Killed once its first GA run has finished, in a rolling window of two runs
    (--batch-robots 24: the window's runs resume from their checkpoints, the rest start
    afresh): the same generations and tables as the four runs walked together (C MuJoCo)."""
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "mjx_cpg.evolve", *SMALL, "--batch-robots", "24",
           "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    later = out / "checkpoints" / "v5_r0" / "1"  # a run that started when one had finished
    deadline = time.time() + 300
    while not later.is_dir() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = {(r["speed_cm_s"], r["repeat"]) for r in lines(out, "runs.jsonl")}
    assert 1 <= len(done) < 4 and (5.0, 0) not in done, "killed too early or too late"
    live = "v5_r0"

    damaged = tmp_path / "damaged"  # a copy whose live run's newest checkpoint is garbled
    subprocess.run(["cp", "-a", str(out), str(damaged)], check=True)
    steps = sorted(int(p.name) for p in (damaged / "checkpoints" / live).iterdir()
                   if p.name.isdigit())
    for f in (damaged / "checkpoints" / live / str(steps[-1])).rglob("*"):
        if f.is_file():
            f.write_bytes(b"\x00garbage")
    before = snapshot(damaged)
    code, _, err = run(["--resume", str(damaged)], capsys)
    assert code == 2 and "checkpoint" in err and "damaged" in err and "Traceback" not in err
    assert snapshot(damaged) == before

    code, summary, _ = run(["--resume", str(out)], capsys)
    assert code == 0
    for name in campaign.TABLES:
        a, b = (json.loads((d / f"{name}.json").read_text())["speeds"]
                for d in (out, uninterrupted))
        assert len(a) == len(b) == 2
        for x, y in zip(a, b):
            assert [x[g] for g in gait.GENES] == [y[g] for g in gait.GENES]
            assert x["best_fitness"] == y["best_fitness"]
    # one line a speed with every table's check, as the tables hold them
    best = tables.load_table(str(out / "best-table.json")).entry(5.0).extra
    row = next(x for x in summary.splitlines() if x.split("|")[0].strip() == "5")
    assert row.count("(") == len(campaign.TABLES) and row.rstrip().endswith(
        f"{best['check_fitness_c_mujoco']:6.3f} ({best['check_reason_c_mujoco']})")
    assert "best-table.json" in summary
    key = lambda r: (r["speed_cm_s"], r["repeat"], r["generation"], r["best"])  # noqa: E731
    assert sorted(map(key, lines(out))) == sorted(map(key, lines(uninterrupted)))
    assert_a_rolling_window_of_two(out)


@pytest.mark.parametrize("argv, message", [
    (["--speed", "12"], "outside Table IV"),
    (["--speed", "5", "--population", "3"], "at least 4"),
    (["--speed", "5", "--duration", "0"], "positive"),
    (["--speed", "5", "--duration", "-2"], "positive"),
    (["--population", "8"], "--speed"),
    (["--paper", "--speed", "3"], "drop --speed"),
    (["--paper", "--repeats", "3"], "drop --repeats"),
    (["--speed", "5", "--segment", "-1"], "--segment"),
    (["--speed", "5", "--batch-robots", "0"], "--batch-robots"),
    (["--resume", "."], "not a run folder"),
    (["--speed", "5", "--devices", "0"], "--devices must be within"),
    (["--speed", "5", "--devices", "99"], "--devices must be within"),
    (["--speed", "5", "--coordinator", "nonsense", "--num-processes", "2", "--process-id", "0"],
     "is not HOST:PORT"),
])
def test_bad_input_is_one_line_and_exit_2(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, _, err = run(argv, capsys)
    assert code == 2
    assert message in err and err.count("\n") == 1 and err.startswith("error:")
    assert not (tmp_path / "runs").exists()


def test_existing_output_is_never_overwritten(tmp_path, capsys):
    out = tmp_path / "taken"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    code, _, err = run(["--speed", "5", "--out", str(out)], capsys)
    assert code == 2 and "not empty" in err
    assert [p.name for p in out.iterdir()] == ["keep.txt"]
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, _, err = run(["--speed", "5", "--out", str(blocker / "run")], capsys)
    assert code == 2 and "cannot write" in err and blocker.read_text() == "x"


def test_resume_refuses_new_settings(uninterrupted, capsys):
    code, _, err = run(["--resume", str(uninterrupted), "--population", "99"], capsys)
    assert code == 2 and "--population" in err


def test_real_cli_reports_bad_input_without_traceback():
    r = subprocess.run([sys.executable, "-m", "mjx_cpg.evolve", "--speed", "0.5"],
                       capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip().startswith("error:") and "Traceback" not in r.stderr


def test_help_explains_every_option():
    text = evolve.parser().format_help()
    for opt in ("--speed", "--population", "--generations", "--duration", "--repeats",
                "--threshold", "--seed", "--out", "--resume", "--backend", "--chunk",
                "--video-seconds", "--extrapolate", "--quiet", "--paper", "--segment",
                "--batch-robots"):
        assert opt in text


def test_table_entry_is_the_median_of_passing_runs_or_the_best_run():
    s = {"extrapolate": False}

    def run_(fit, value, repeat):
        return {"best_fitness": fit, "passed": fit >= 2.4, "repeat": repeat,
                "best_genes": {g: value for g in gait.GENES}}

    obj = objectives.Gait(s, "flat", 0.0)
    runs = [run_(2.5, 1.0, 0), run_(1.0, 9.0, 1), run_(2.6, 2.5, 2), run_(2.45, 4.0, 3)]
    e = campaign.table_entry(5.0, runs, s, obj)
    assert e.genes == pytest.approx([2.5] * 10)  # median of 1, 2.5, 4; the failed run ignored
    assert e.extra["passed"] and e.extra["runs_passed"] == 3 and e.extra["runs"] == 4
    assert e.extra["gait"] == "the median of 3 passing runs'"
    runs[2]["best_genes"]["a"] = 3.0  # the best run's genes, not the median's
    best = campaign.table_entry(5.0, runs, s, obj, "best")
    assert best.genes == pytest.approx([3.0] + [2.5] * 9)
    assert best.extra["gait"] == "the best run's (repeat 2)" and best.extra["runs_passed"] == 3
    for how in ("median", "median-run", "best"):
        none = campaign.table_entry(5.0, [run_(1.0, 1.0, 0), run_(2.0, 3.0, 1)], s, obj, how)
        assert not none.extra["passed"] and none.genes == pytest.approx([3.0] * 10)


def test_median_run_is_the_passing_run_nearest_the_median_in_the_box_units():
    """Genes at fractions u of the search box: the median is u = 0.4 except a = 0.6, which no
    run has; the run with one outlying gene is nearest it (0.35^2 against 9 x 0.2^2 and
    0.4^2 + 9 x 0.2^2), in box units though its gene a is far off in its own."""
    s = {"extrapolate": False}
    obj = objectives.Gait(s, "flat", 0.0)

    def run_(fit, u, repeat, u_a=None):
        x = tables.GENE_LOW + np.where(np.arange(10) == 0, u if u_a is None else u_a, u) * (
            tables.GENE_HIGH - tables.GENE_LOW)
        return {"best_fitness": fit, "passed": fit >= 2.4, "repeat": repeat,
                "best_genes": dict(zip(gait.GENES, map(float, x)))}

    runs = [run_(2.5, 0.2, 0), run_(2.9, 0.6, 1), run_(2.6, 0.4, 2, u_a=0.95), run_(1.0, 0.4, 3)]
    e = campaign.table_entry(5.0, runs, s, obj, "median-run")
    assert e.genes == pytest.approx(tuple(runs[2]["best_genes"].values()))
    assert e.extra["gait"] == "the passing run nearest the median of 3 (repeat 2)"
    median = campaign.table_entry(5.0, runs, s, obj, "median")
    assert median.genes[0] == pytest.approx(runs[1]["best_genes"]["a"])  # a: u = 0.6
    assert median.genes[1] == pytest.approx(runs[2]["best_genes"]["b"])  # the rest: u = 0.4


def test_a_median_run_that_does_not_walk_in_c_mujoco_gives_way_to_the_next_nearest(tmp_path):
    """The nearest run's check fails, the second's too, the third walks: the third is the entry.
    A speed where no tried run walks keeps the nearest; one with a single passing run is not
    walked again."""
    s = {**evolution.DEFAULTS, "speed": [3.0, 5.0, 7.0], "evolve": "gait"}
    obj = campaign.objective_of(s)
    folder = RunFolder(tmp_path)

    def run_(v, u, repeat, fit=2.6):
        x = tables.GENE_LOW + u * (tables.GENE_HIGH - tables.GENE_LOW)
        return {"speed_cm_s": v, "repeat": repeat, "best_fitness": fit, "passed": fit >= 2.4,
                "best_genes": dict(zip(gait.GENES, map(float, x)))}

    runs = [run_(3.0, u, i) for i, u in enumerate((0.5, 0.44, 0.7, 0.2, 0.57))]
    runs += [run_(5.0, u, i) for i, u in enumerate((0.5, 0.6, 0.3))]
    runs += [run_(7.0, 0.3, 0), run_(7.0, 0.9, 1, fit=1.0)]
    for r in runs:
        folder.append_line("runs.jsonl", r)
    walking = {3.0: 0.7}  # the one gait that walks, as u

    def check(e):
        u = (e.genes[0] - tables.GENE_LOW[0]) / (tables.GENE_HIGH[0] - tables.GENE_LOW[0])
        checked.append((e.speed_cm_s, round(float(u), 3)))
        ok = walking.get(e.speed_cm_s) == round(float(u), 3)
        return {"check_reason_c_mujoco": "ok" if ok else "swing_foot",
                "check_fitness_c_mujoco": 2.9 if ok else -2.0,
                "check_velocity_cm_s_c_mujoco": e.speed_cm_s}

    checked = []
    table = tables.ParamTable(tuple(campaign.table_entry(v, [r for r in runs if r["speed_cm_s"]
                                                             == v], s, obj, "median-run")
                                    for v in (3.0, 5.0, 7.0)))
    out = evolution.walking_median_run(folder, table, s, check)
    # 3 cm/s: the median is u = 0.5; 0.5, 0.44 and 0.57 fail, 0.7 walks; 5 cm/s: none does
    assert checked == [(3.0, 0.5), (3.0, 0.44), (3.0, 0.57), (3.0, 0.7),
                       (5.0, 0.5), (5.0, 0.6), (5.0, 0.3)]
    assert out.entry(3.0).genes == pytest.approx(
        tuple(runs[2]["best_genes"].values()))
    assert out.entry(3.0).extra["gait"].endswith("(repeat 2), the 3 nearer failing their "
                                                 "C MuJoCo check")
    assert out.entry(5.0) == table.entry(5.0)  # none walks: the nearest stays
    assert out.entry(7.0) == table.entry(7.0) and (7.0, 0.3) not in checked  # one passing run


def test_summary_names_the_speeds_whose_median_gait_fails_its_check(tmp_path):
    def entry(v, reason, runs_passed):
        check = {"check_velocity_cm_s_c_mujoco": v, "check_fitness_c_mujoco":
                 2.9 if reason == "ok" else -2.0, "check_reason_c_mujoco": reason}
        return tables.TableEntry(v, 1.0, 1.0, (0.5,) * 10, {
            "passed": True, "runs": 4, "runs_passed": runs_passed, "best_fitness": 2.9, **check})

    s = {"speed": [1.0, 3.0, 5.0], "threshold": 2.4}
    checked = {"table": tables.ParamTable((entry(1.0, "swing_foot", 4), entry(3.0, "ok", 4),
                                           entry(5.0, "fell", 1))),
               "best-table": tables.ParamTable((entry(1.0, "ok", 4), entry(3.0, "ok", 4),
                                                entry(5.0, "fell", 1))),
               "median-run-table": tables.ParamTable((entry(1.0, "torso_inclination", 4),
                                                      entry(3.0, "ok", 4),
                                                      entry(5.0, "fell", 1)))}
    text = evolution.summary_text(checked, RunFolder(tmp_path), s)
    assert text.splitlines()[1].endswith("median-run-table | table | best-table")
    rows = [x for x in text.splitlines() if x.split("|")[0].strip() in ("1", "3", "5")]
    checks = [c.strip() for c in rows[0].split("|")[4:]]
    assert [c.split()[-1] for c in checks] == ["(torso_inclination)", "(swing_foot)", "(ok)"]
    # 5 cm/s: one passing run, so its median is that run's gait: no note for it
    assert "note: the median gait of 1 cm/s fails its check" in text


def config_handed_to_campaign(monkeypatch, backend: str, argv: list[str]) -> dict:
    """The config evolve.main gives its Campaign on `backend`, the campaign itself not run."""
    class Stop(Exception):
        pass

    def stop(folder, config, **_):
        raise Stop(config)

    monkeypatch.setattr(population, "resolve_backend", lambda name: backend)
    monkeypatch.setattr(campaign, "Campaign", stop)
    with pytest.raises(Stop) as stop:
        evolve.main(argv)
    return stop.value.args[0]


@pytest.mark.parametrize("given, expected", [([], 1.0), (["--segment", "0"], 0.0),
                                             (["--segment", "2.5"], 2.5)])
def test_mjx_warp_compacts_unless_told_not_to(given, expected, tmp_path, monkeypatch):
    """Survivor compaction is on by default on MJX-Warp too (checked on a GPU: NOTES 35), off
    with --segment 0; the run folder records what was walked with."""
    config = config_handed_to_campaign(monkeypatch, "warp",
                                       ["--speed", "5", "--out", str(tmp_path / "run"), *given])
    assert config["settings"]["segment"] == expected
    assert json.loads((tmp_path / "run" / "config.json").read_text())["settings"]["segment"] \
        == expected


@pytest.mark.parametrize("backend, device", [("mujoco", "cpu"), ("warp", "NVIDIA H100")])
def test_config_names_the_device_the_walks_run_on(backend, device, tmp_path, monkeypatch):
    """C MuJoCo walks on the CPU even where jax's default device is a GPU."""
    monkeypatch.setattr(population, "device_name", lambda: "NVIDIA H100")
    config = config_handed_to_campaign(monkeypatch, backend,
                                       ["--speed", "5", "--out", str(tmp_path / "run"), "--quiet"])
    assert config["device"] == device


@pytest.mark.parametrize("kwargs, words", [
    ({}, "give the speeds"),
    ({"speeds": [3.0], "popul": 8}, "unknown setting(s) popul"),
    ({"speeds": [3.0], "population": 2}, "--population must be at least 4"),
    ({"speeds": [3.0], "population": 8, "elite": 8}, "--elite must be 0"),
    ({"speeds": [3.0], "search_posture_tau": True}, "--search-posture-tau: for --evolve closed"),
    ({"speeds": [3.0], "evolve": "feedback", "search_posture_tau": True},
     "--search-posture-tau: for --evolve closed"),
    ({"speeds": [3.0], "search_posture_hold": True}, "--search-posture-hold: for --evolve closed"),
    ({"speeds": [3.0], "search_posture_warmup": True},
     "--search-posture-warmup: for --evolve closed"),
    ({"speeds": [3.0], "evolve": "legs"}, "evolve must be one of gait"),
    ({"speeds": [3.0], "resume": "elsewhere"}, "takes its settings from the run folder"),
])
def test_run_evolution_refuses_bad_settings_before_making_a_folder(kwargs, words, tmp_path):
    from mjx_cpg import api

    out = None if "resume" in kwargs else tmp_path / "run"
    with pytest.raises(cli.UserError, match=re.escape(words)):
        api.run_evolution(out=out, **kwargs)
    assert not (tmp_path / "run").exists()


def test_table_summaries_remakes_and_checks_each_table_as_evolve_did(uninterrupted, tmp_path):
    """benchmarks/table_summaries.py on a run folder: each table remade from runs.jsonl and
    checked again gives the check evolve wrote into it."""
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "benchmarks"))
    import table_summaries

    out = tmp_path / "summaries.md"
    assert cli.run(table_summaries.main, [str(tmp_path), "--out", str(out)]) == 2  # no run
    assert not out.exists()
    assert table_summaries.main([str(uninterrupted), "--out", str(out)]) == 0
    rows = [r.split(" | ") for r in out.read_text().splitlines()[2:]]
    assert [r[1] for r in rows[:-1]] == ["3", "5"] and rows[-1][0].startswith("| walked")
    for row in rows[:-1]:
        v = float(row[1])
        for name, text in zip(campaign.TABLES, row[3:]):
            x = tables.load_table(str(uninterrupted / f"{name}.json")).entry(v).extra
            assert text.removeprefix("**fails** ").startswith(
                f"{x['check_fitness_c_mujoco']:.3f} ({x['check_reason_c_mujoco']}, "
                f"{x['check_velocity_cm_s_c_mujoco']:.2f})")


def test_each_tables_gait_is_rendered_once_under_its_tables_name(uninterrupted, tmp_path):
    """The end-of-run check with videos on: a gait in several tables is walked and rendered
    once, under the name of the first table that holds it (the median run's: walk_v3.mp4); a
    different gait in best-table gets best-walk_v3.mp4."""
    config = json.loads((uninterrupted / "config.json").read_text())
    s = {**config["settings"], "speed": [3.0], "video_seconds": 0.3}
    made = {name: tables.load_table(str(uninterrupted / f"{name}.json"))
            for name in campaign.TABLES}
    other = tables.paper_table().entry(3.0)
    made["best-table"] = tables.ParamTable((other,))
    checked = evolution.check_and_render(RunFolder(tmp_path), made, s)
    assert [checked[n].entry(3.0).extra["video"] for n in campaign.TABLES] == [
        "walk_v3.mp4", "walk_v3.mp4", "best-walk_v3.mp4"]
    assert sorted(p.name for p in tmp_path.glob("*.mp4")) == ["best-walk_v3.mp4", "walk_v3.mp4"]
    assert all(p.stat().st_size > 1000 for p in tmp_path.glob("*.mp4"))


def test_a_checkpoint_of_before_the_elite_walk_counts_resumes(tmp_path):
    """A run folder written before ga.GAState.evaluations (the committed GPU runs) resumes: its
    state comes back as saved, every row counted as walked once."""
    import dataclasses

    import jax

    from mjx_cpg import ga
    from mjx_cpg.runfolder import Checkpoints, _as_numpy

    cfg = ga.GAConfig(population=12, generations=4)
    s0 = ga.init(jax.random.key(0), cfg)
    s = ga.tell(s0, s0.population, np.arange(12.0, dtype=np.float32), cfg)
    old = Checkpoints(tmp_path / "c")
    saved = {k: v for k, v in _as_numpy(s).items() if k != "evaluations"}
    old.manager.save(1, args=old._ocp.args.StandardSave(saved))
    old.manager.wait_until_finished()
    back = Checkpoints(tmp_path / "c").latest(s0)
    np.testing.assert_array_equal(back.evaluations, np.ones(12))
    for f in dataclasses.fields(s):
        if f.name != "evaluations":
            np.testing.assert_array_equal(getattr(back, f.name), getattr(s, f.name))
