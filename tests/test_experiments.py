"""Every experiment at its --quick size writes its files, and shows what the paper shows."""

import csv
import json

import numpy as np
import pytest

from mjx_cpg import cli, experiments


def run(name, tmp_path):
    out = tmp_path / name
    assert experiments.main([name, "--quick", "--backend", "mujoco", "--out", str(out)]) == 0
    result = json.loads((out / "result.json").read_text())
    assert result["experiment"] == name and result["quick"]
    return out, result


def test_cpg_writes_the_outputs(tmp_path):
    out, r = run("cpg", tmp_path)
    rows = np.loadtxt(out / "cpg.csv", delimiter=",", skiprows=1)
    assert rows.shape == (2001, 5) and (out / "cpg.png").read_bytes()[:4] == b"\x89PNG"
    assert r["period_s"] == pytest.approx(1.60658 * 0.741, rel=1e-6)
    # the period of the simulated outputs written (cpg.simulate at the entry's K_f 0.741):
    # y1 - y3 crosses zero upwards once a cycle (instants interpolated between samples)
    t, s = rows[:, 0], rows[:, 1] - rows[:, 3]
    up = np.nonzero((s[:-1] < 0) & (s[1:] >= 0))[0]
    crossings = t[up] - s[up] * (t[up + 1] - t[up]) / (s[up + 1] - s[up])
    assert len(crossings) >= 7
    assert np.diff(crossings) == pytest.approx(np.full(len(up) - 1, 1.60658 * 0.741), rel=5e-4)


def test_velocity_rises_with_xi_across_the_walking_range(tmp_path):
    out, r = run("xi-sweep", tmp_path)
    xi, v, fell = (np.asarray(r[k]) for k in ("xi", "velocity_cm_s", "fell"))
    assert len(xi) == 26 and (out / "xi-sweep.png").exists() and (out / "xi-sweep.csv").exists()
    walked = ~fell
    assert walked.sum() >= 10
    assert np.corrcoef(xi[walked], v[walked])[0, 1] > 0.8


def test_velocity_rises_as_kf_falls(tmp_path):
    out, r = run("kf-sweep", tmp_path)
    k_f, v, fell = (np.asarray(r[k]) for k in ("kf", "velocity_cm_s", "fell"))
    walked = ~fell
    assert walked.sum() >= 5 and (out / "kf-sweep.png").exists()
    # faster steps, the same stride: faster walking (it flattens past K_f 0.8, 10 s walks)
    assert np.corrcoef(k_f[walked], v[walked])[0, 1] < -0.6
    assert v[walked][0] > 1.3 * v[walked][-1]


def test_footprints_alternate_left_and_right(tmp_path):
    out, r = run("footsteps", tmp_path)
    sides = r["sides"]
    assert len(sides) >= 10 and (out / "footsteps.png").exists()
    assert all(a != b for a, b in zip(sides, sides[1:])), sides
    assert r["step_length_m_after"] > r["step_length_m_before"]  # the longer stride


def test_heading_increases_for_positive_k5_and_decreases_for_negative(tmp_path):
    out, r = run("turning", tmp_path)
    k5, rate, fell = (np.asarray(r[k]) for k in ("k5", "turning_rate_deg_s", "fell"))
    strong = (np.abs(k5) >= 0.25) & ~fell
    assert strong.sum() >= 4
    assert np.all(np.sign(rate[strong]) == np.sign(k5[strong]))
    assert r["heading_after_walk_deg"] > 90 and (out / "turning.png").exists()


def test_unknown_experiment_is_one_line_and_exit_2(tmp_path, capsys):
    assert cli.run(experiments.main, ["fig99", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown experiment 'fig99'" in err[0]
    assert not (tmp_path / "x").exists()


def test_table_vii_walks_a_table_beside_the_papers(tmp_path):
    """--table: the paper's table with one gene changed (the 5 cm/s gait's a, 0.8 x): the
    "table" half is that table's gaits, walked (the changed gait walks otherwise, the others
    as the paper's), the "paper" half the paper's; the measured speed rises with the
    requested one."""
    import dataclasses

    from mjx_cpg import tables

    paper_table = tables.paper_table()
    changed = tuple(dataclasses.replace(e, genes=(0.8 * e.genes[0],) + tuple(e.genes[1:]),
                                        extra={}) if e.speed_cm_s == 5.0 else e
                    for e in paper_table.entries)
    mine = tmp_path / "ours.json"
    tables.write_json(tables.ParamTable(changed, source="test"), mine)
    out = tmp_path / "t7"
    assert experiments.main(["table-vii", "--quick", "--backend", "mujoco", "--table",
                             str(mine), "--out", str(out)]) == 0
    rows = json.loads((out / "result.json").read_text())["rows"]
    ours = [r for r in rows if r["from"] == "table"]
    paper = [r for r in rows if r["from"] == "paper"]
    assert len(ours) == len(paper) == 5
    for half, entries in ((ours, changed), (paper, paper_table.entries)):
        for r, e in zip(half, entries, strict=True):
            assert [r[k] for k in ("speed_cm_s", "K_f", "xi", *tables.GENES)] == pytest.approx(
                [e.speed_cm_s, e.K_f, e.xi, *e.genes], rel=1e-12)
    assert ours[2]["a"] == pytest.approx(0.8 * paper[2]["a"]) and ours[2]["speed_cm_s"] == 5.0
    same = [i for i in range(5) if i != 2]
    assert [ours[i]["measured_cm_s"] for i in same] == [paper[i]["measured_cm_s"] for i in same]
    assert ours[2]["measured_cm_s"] != paper[2]["measured_cm_s"]
    v = [r["measured_cm_s"] for r in paper]
    assert v == sorted(v) and v[-1] > 3 * v[0]
    assert (out / "table-vii.png").stat().st_size > 10_000
    assert (out / "table-vii.md").read_text().count("\n") == 2 + len(rows)
    with open(out / "table-vii.csv", newline="") as f:
        back = list(csv.DictReader(f))
    assert [float(r["measured_cm_s"]) for r in back] == [r["measured_cm_s"] for r in rows]
    assert [r["reason"] for r in back] == [r["reason"] for r in rows]


def test_workspace_draws_path_pitch_and_snapshots(tmp_path):
    out, r = run("workspace", tmp_path)
    assert {k: w["gains_source"] for k, w in r["walks"].items()} == {
        "feedback, workspace gains": "feedback_worlds.workspace",
        "feedback, searched gains": "feedback", "open loop": None}
    for label, w in r["walks"].items():
        path = np.loadtxt(out / f"path-{label.replace(',', '').replace(' ', '-')}.csv",
                          delimiter=",", skiprows=1)
        assert path.shape == (1800, 5)
        up = path[:, 0] < (w["fell_s"] if w["fell_s"] is not None else np.inf)
        # the farthest x is the world x the path reached standing, the one the finish line is
        assert abs(w["farthest_x_m"] - path[up, 1].max()) < 1e-3
        if w["fell_s"] is None:  # it reached the ascent: the torso rose with the terrain
            assert w["farthest_x_m"] > 0.4 and path[:, 3].max() > path[0, 3] + 0.015
    assert (out / "workspace.png").stat().st_size > 20_000
    assert (out / "workspace-snapshots.png").stat().st_size > 50_000
    assert r["snapshot_times_s"][0] == 0.0 and len(r["snapshot_times_s"]) == 6


def test_push_is_survived_with_phase_resetting_and_sampled_at_500_hz(tmp_path):
    out, r = run("push", tmp_path)
    w = r["walks"]
    assert not w["no push"]["fell"] and not w["push, phase resetting"]["fell"]
    assert w["push, open loop"]["fell"]  # the paper's Figs. 10 and 11
    onset = r["push_onset_s"]
    det, rst = w["push, phase resetting"]["detected_s"], w["push, phase resetting"]["reset_s"]
    assert det and rst and onset <= det[0] <= rst[0] < onset + 0.3
    a = np.loadtxt(out / "push-accelerometer.csv", delimiter=",", skiprows=1)
    assert np.allclose(np.diff(a[:, 0]), 0.002) and a.shape[1] == 10  # 500 Hz, three walks
    for name in ("push-accelerometer.png", "push-cpg.png", "push-open-loop-snapshots.png",
                 "push-reset-snapshots.png"):
        assert (out / name).stat().st_size > 20_000
