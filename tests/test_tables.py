"""Tables IV, VI, VII as data; speed -> (K_f, xi); the JSON and CSV table formats."""

import json
import pathlib

import pytest

from mjx_cpg import tables
from mjx_cpg.tables import TableError


def test_table_speeds_give_table_iv_exactly():
    for s, kf, xi in zip(tables.TABLE_IV_SPEEDS, tables.TABLE_IV_KF, tables.TABLE_IV_XI):
        assert tables.kf_xi_for_speed(s) == (kf, xi)


def test_interpolates_between_table_speeds():
    kf, xi = tables.kf_xi_for_speed(6.0)  # halfway between 5 and 7 cm/s
    assert kf == pytest.approx((0.7410 + 0.6583) / 2)
    assert xi == pytest.approx((1.5760 + 1.8262) / 2)
    kf, xi = tables.kf_xi_for_speed(1.5)  # a quarter of the way from 1 to 3
    assert kf == pytest.approx(1.0010 + 0.25 * (0.8546 - 1.0010))


@pytest.mark.parametrize("speed", [0.5, 9.01, -3.0, 20.0])
def test_refuses_outside_one_to_nine(speed):
    with pytest.raises(TableError, match="outside Table IV's range 1..9"):
        tables.kf_xi_for_speed(speed)


def test_extrapolates_linearly_when_asked():
    kf, xi = tables.kf_xi_for_speed(10.0, extrapolate=True)
    assert kf == pytest.approx(0.6046 + 0.5 * (0.6046 - 0.6583))
    assert xi == pytest.approx(2.0950 + 0.5 * (2.0950 - 1.8262))
    with pytest.raises(TableError):
        tables.kf_xi_for_speed(-1.0, extrapolate=True)


def test_paper_table_holds_tables_iv_and_vii():
    t = tables.load_table("paper")
    assert t.speeds == (1.0, 3.0, 5.0, 7.0, 9.0)
    e = t.entry(7.0)
    assert (e.K_f, e.xi) == (0.6583, 1.8262)
    assert dict(zip(tables.GENES, e.genes))["bias4"] == 1.35089
    with pytest.raises(TableError, match="no entry for 4 cm/s"):
        t.entry(4.0)


def test_paper_genes_lie_in_the_table_vi_box():
    for e in tables.paper_table().entries:
        for g, x in zip(tables.GENES, e.genes):
            lo, hi = tables.TABLE_VI[g]
            assert lo <= x <= hi, (e.speed_cm_s, g)


def test_json_round_trip_keeps_extra_fields(tmp_path):
    t = tables.paper_table()
    entries = (tables.TableEntry(5.0, 0.741, 1.576, t.entry(5.0).genes, {"fitness": 2.61}),)
    path = tmp_path / "t.json"
    tables.write_json(tables.ParamTable(entries, "test"), path)
    doc = json.loads(path.read_text())
    assert doc["schema"] == "mjx_cpg.table/1"
    assert doc["speeds"][0]["speed_cm_s"] == 5.0 and doc["speeds"][0]["a"] == 0.33363
    back = tables.load_table(str(path))
    assert back.entries == entries


def test_csv_round_trip_in_table_vii_layout(tmp_path):
    path = tmp_path / "t.csv"
    tables.write_csv(tables.paper_table(), path)
    lines = path.read_text().splitlines()
    assert lines[0] == "Velocity [cm/s],1,3,5,7,9"
    assert lines[3] == "a,0.19016,0.28748,0.33363,0.36681,0.40146"
    back = tables.load_table(str(path))
    for a, b in zip(back.entries, tables.paper_table().entries):
        assert a.speed_cm_s == b.speed_cm_s and a.genes == pytest.approx(b.genes)


@pytest.mark.parametrize("content, message", [
    ("{not json", "not valid JSON"),
    ('{"schema": "other"}', "not a parameter table"),
    ('{"schema": "mjx_cpg.table/1", "speeds": []}', "no \\\"speeds\\\" list"),
    ('{"schema": "mjx_cpg.table/1", "speeds": [{"speed_cm_s": 5}]}', "missing field"),
    ('{"schema": "mjx_cpg.table/1", "speeds": [{"speed_cm_s": 5, "K_f": "x", "xi": 1, "a": 1, '
     '"b": 1, "c": 1, "d": 1, "e": 1, "f": 1, "bias1": 1, "bias2": 1, "bias3": 1, "bias4": 1}]}',
     "K_f: expected a number"),
])
def test_bad_json_files_give_clear_errors(tmp_path, content, message):
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(TableError, match=message):
        tables.load_table(str(path))


def test_bad_csv_and_missing_file(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("Velocity [cm/s],5\nK_f,0.7\n")
    with pytest.raises(TableError, match="missing row"):
        tables.load_table(str(path))
    with pytest.raises(TableError, match="no such table file"):
        tables.load_table(str(tmp_path / "absent.json"))


def test_the_shipped_protocol_table_walks_at_every_speed_in_c_mujoco():
    """`protocol` (built in): the GPU protocol's median-run table, with its provenance; each of
    its five gaits, walked together in C MuJoCo for 30 s, passes eq. (3) with both restrictions
    (>= 2.4) within 10 % of its speed, as `evaluate protocol --speed V` does."""
    from mjx_cpg import evolution
    from table_checks import c_mujoco_checks

    t = tables.load_table("protocol")
    assert t.speeds == tables.TABLE_IV_SPEEDS
    path = pathlib.Path(tables.__file__).parent / "data" / tables.BUILTIN["protocol"]
    provenance = json.loads(path.read_text())["provenance"]
    assert provenance["device"].startswith("NVIDIA") and provenance["command"]
    for e in t.entries:
        assert e.extra["runs"] == 50 and e.extra["runs_passed"] >= 1
        # Table IV's K_f and xi, as the protocol walks them
        assert (e.K_f, e.xi) == tables.kf_xi_for_speed(e.speed_cm_s)
    for e, check in zip(t.entries, c_mujoco_checks(t)):
        assert evolution.walks(check, e.speed_cm_s), (e.speed_cm_s, check)
