"""The paper's tables as data (IV, VI, VII) and the parameter-table file format.

A parameter table maps walking speeds to the 12 numbers a gait needs: K_f and xi (Table IV) and
the 10 genes a..f, bias1..bias4 (Table VII). Two file forms, both read and written here:

* JSON, schema `mjx_cpg.table/1`:
  `{"schema": "mjx_cpg.table/1", "source": "...", "speeds": [{"speed_cm_s": 5.0, "K_f": ...,
  "xi": ..., "a": ..., ..., "bias4": ...}, ...]}`; an entry may carry more fields (fitness, runs,
  ...), which are kept in `TableEntry.extra`.
* CSV in the paper's Table VII layout: first row `Velocity [cm/s],1,3,...`, then one row per
  parameter (`K_f`, `xi`, `a`, ..., `bias4`), one column per speed.

The paper's own table (Tables IV + VII) is available as `load_table("paper")`; a gait for any
speed in range as `load_table("fitted")` / `gait_for_speed(v)` (a speed fit, `FittedTable`,
which speedfit.py fits).
"""

from __future__ import annotations

import csv
import dataclasses
import functools
import json
import math
import pathlib

import numpy as np

from mjx_cpg import cli
from mjx_cpg.gait import GENES

SCHEMA = "mjx_cpg.table/1"
FIELDS = ("K_f", "xi") + GENES

# Table IV: speed (cm/s) -> (K_f, xi).
TABLE_IV_SPEEDS = (1.0, 3.0, 5.0, 7.0, 9.0)
TABLE_IV_KF = (1.0010, 0.8546, 0.7410, 0.6583, 0.6046)
TABLE_IV_XI = (1.1318, 1.3445, 1.5760, 1.8262, 2.0950)

# Table VI: the GA's search box, gene -> (low, high).
TABLE_VI = {
    "a": (0.1, 0.5), "b": (0.4, 0.9), "c": (0.1, 0.5), "d": (0.95, 2.15), "e": (0.95, 2.15),
    "f": (0.0, 2.0), "bias1": (-1.7, 0.5), "bias2": (0.5, 2.0), "bias3": (-1.0, -0.2),
    "bias4": (1.35, 1.43),
}
GENE_LOW = np.array([TABLE_VI[g][0] for g in GENES])
GENE_HIGH = np.array([TABLE_VI[g][1] for g in GENES])

# Table VII: speed (cm/s) -> genes in GENES order.
TABLE_VII = {
    1.0: (0.19016, 0.40524, 0.20877, 1.68173, 2.14299, 0.73806, -0.99668, 1.68364, -0.74073, 1.37688),
    3.0: (0.28748, 0.58164, 0.20030, 1.84968, 2.07704, 0.85100, -0.88754, 1.47947, -0.68465, 1.37644),
    5.0: (0.33363, 0.67348, 0.22286, 1.93682, 1.93374, 0.93300, -1.02878, 1.47344, -0.62478, 1.36787),
    7.0: (0.36681, 0.72823, 0.28086, 1.94680, 1.83895, 1.21052, -1.08941, 1.41980, -0.54938, 1.35089),
    9.0: (0.40146, 0.90000, 0.35967, 2.01228, 1.67558, 1.28011, -1.09422, 1.50161, -0.54021, 1.42999),
}


class TableError(cli.UserError):
    """A bad speed, a missing table entry or a malformed table file (message is user-facing)."""


def kf_xi_for_speed(speed: float, extrapolate: bool = False) -> tuple[float, float]:
    """(K_f, xi) for a speed in cm/s: Table IV, linearly interpolated between its speeds.

    Outside 1..9 cm/s this refuses unless `extrapolate`, which extends the end segments linearly.
    """
    if not math.isfinite(speed):
        raise TableError(f"speed must be a number, got {speed}")
    lo, hi = TABLE_IV_SPEEDS[0], TABLE_IV_SPEEDS[-1]
    if not (lo <= speed <= hi):
        if not extrapolate:
            raise TableError(f"speed {speed:g} cm/s is outside Table IV's range {lo:g}..{hi:g} cm/s "
                             "(pass --extrapolate to extend it linearly)")
        if speed <= 0:
            raise TableError(f"speed must be positive, got {speed:g} cm/s")
        seg = 0 if speed < lo else len(TABLE_IV_SPEEDS) - 2
        s0, s1 = TABLE_IV_SPEEDS[seg], TABLE_IV_SPEEDS[seg + 1]
        w = (speed - s0) / (s1 - s0)
        kf = TABLE_IV_KF[seg] + w * (TABLE_IV_KF[seg + 1] - TABLE_IV_KF[seg])
        xi = TABLE_IV_XI[seg] + w * (TABLE_IV_XI[seg + 1] - TABLE_IV_XI[seg])
        if kf <= 0:
            raise TableError(f"speed {speed:g} cm/s extrapolates to a non-positive K_f")
        return float(kf), float(xi)
    return (float(np.interp(speed, TABLE_IV_SPEEDS, TABLE_IV_KF)),
            float(np.interp(speed, TABLE_IV_SPEEDS, TABLE_IV_XI)))


@dataclasses.dataclass(frozen=True)
class TableEntry:
    """One speed's gait: K_f, xi and the 10 genes; `extra` holds any other recorded fields."""

    speed_cm_s: float
    K_f: float
    xi: float
    genes: tuple[float, ...]
    extra: dict = dataclasses.field(default_factory=dict)

    def as_dict(self) -> dict:
        return {"speed_cm_s": self.speed_cm_s, "K_f": self.K_f, "xi": self.xi,
                **dict(zip(GENES, self.genes)), **self.extra}


@dataclasses.dataclass(frozen=True)
class ParamTable:
    entries: tuple[TableEntry, ...]
    source: str = ""

    @property
    def speeds(self) -> tuple[float, ...]:
        return tuple(e.speed_cm_s for e in self.entries)

    def entry(self, speed: float) -> TableEntry:
        for e in self.entries:
            if abs(e.speed_cm_s - speed) < 1e-6:
                return e
        have = ", ".join(f"{s:g}" for s in self.speeds)
        raise TableError(f"table has no entry for {speed:g} cm/s (it has: {have})")


# Blocks shipped with the paper's gaits (files in data/, each with its provenance): `feedback`,
# the gains found by `evolve --evolve feedback`; `feedback_worlds`, gains found for one world
# (the workspace's by hand, as the paper's were); `turning`, the k5-curvature curve measured by
# `python -m mjx_cpg.turning`.
PAPER_EXTRA = {5.0: {"feedback": "paper-gains-v5.json",
                     "feedback_worlds": {"workspace": "paper-workspace-gains-v5.json"},
                     "turning": "paper-turning-v5.json"}}


def paper_table() -> ParamTable:
    data = pathlib.Path(__file__).resolve().parent / "data"

    def load(name):  # a file name, or a dict of them
        if isinstance(name, dict):
            return {k: load(v) for k, v in name.items()}
        return json.loads((data / name).read_text())

    extra = {s: load(blocks) for s, blocks in PAPER_EXTRA.items()}
    entries = tuple(
        TableEntry(s, kf, xi, TABLE_VII[s], extra.get(s, {}))
        for s, kf, xi in zip(TABLE_IV_SPEEDS, TABLE_IV_KF, TABLE_IV_XI)
    )
    return ParamTable(entries, source="Cristiano et al., Tables IV and VII")


def _number(value, where: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise TableError(f"{where}: expected a number, got {value!r}") from None
    if not math.isfinite(x):
        raise TableError(f"{where}: expected a finite number, got {value!r}")
    return x


def _entry_from_dict(d: dict, where: str) -> TableEntry:
    if not isinstance(d, dict):
        raise TableError(f"{where}: expected an object")
    missing = [k for k in ("speed_cm_s",) + FIELDS if k not in d]
    if missing:
        raise TableError(f"{where}: missing field(s) {', '.join(missing)}")
    num = {k: _number(d[k], f"{where}.{k}") for k in ("speed_cm_s",) + FIELDS}
    extra = {k: v for k, v in d.items() if k not in num}
    return TableEntry(num["speed_cm_s"], num["K_f"], num["xi"], tuple(num[g] for g in GENES), extra)


def from_json(doc) -> ParamTable:
    if not isinstance(doc, dict) or doc.get("schema") != SCHEMA:
        raise TableError(f'not a parameter table: expected "schema": "{SCHEMA}"')
    speeds = doc.get("speeds")
    if not isinstance(speeds, list) or not speeds:
        raise TableError('parameter table has no "speeds" list')
    entries = tuple(_entry_from_dict(d, f"speeds[{i}]") for i, d in enumerate(speeds))
    return ParamTable(entries, source=str(doc.get("source", "")))


def to_json(table: ParamTable) -> dict:
    return {"schema": SCHEMA, "source": table.source, "speeds": [e.as_dict() for e in table.entries]}


def write_json(table: ParamTable, path) -> None:
    pathlib.Path(path).write_text(json.dumps(to_json(table), indent=2) + "\n")


def write_csv(table: ParamTable, path) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["Velocity [cm/s]"] + [f"{s:g}" for s in table.speeds])
        for k in FIELDS:
            w.writerow([k] + [f"{e.as_dict()[k]:.5f}" for e in table.entries])


def read_csv(path) -> ParamTable:
    with open(path, newline="") as fh:
        rows = [r for r in csv.reader(fh) if r]
    if not rows or not rows[0][0].strip().lower().startswith("velocity"):
        raise TableError(f"{path}: first row must be 'Velocity [cm/s],<speeds...>'")
    speeds = [_number(x, f"{path}: velocity") for x in rows[0][1:]]
    by_name = {r[0].strip(): r[1:] for r in rows[1:]}
    missing = [k for k in FIELDS if k not in by_name]
    if missing:
        raise TableError(f"{path}: missing row(s) {', '.join(missing)}")
    entries = []
    for j, s in enumerate(speeds):
        vals = {}
        for k in FIELDS:
            if len(by_name[k]) != len(speeds):
                raise TableError(f"{path}: row {k} has {len(by_name[k])} values for {len(speeds)} speeds")
            vals[k] = _number(by_name[k][j], f"{path}: {k} at {s:g} cm/s")
        entries.append(TableEntry(s, vals["K_f"], vals["xi"], tuple(vals[g] for g in GENES)))
    return ParamTable(tuple(entries), source=str(path))


# A speed fit (speedfit.py writes it): each gene a polynomial of the speed in the unit box.
FIT_SCHEMA = "mjx_cpg.speedfit/1"


def evaluate_unit(coef: np.ndarray, speed) -> np.ndarray:
    """Genes (..., 10) at `speed` from unit-box coefficients, clipped to Table VI's box."""
    u = np.stack([np.polyval(c, np.asarray(speed, float)) for c in coef], -1)
    return GENE_LOW + np.clip(u, 0.0, 1.0) * (GENE_HIGH - GENE_LOW)


class FittedTable(ParamTable):
    """A table with an entry for any speed within its fitted range (tables.load_table)."""

    def __init__(self, doc: dict, source: str):
        set_ = functools.partial(object.__setattr__, self)  # ParamTable is frozen
        set_("doc", doc)
        set_("range", tuple(doc["speed_range_cm_s"]))
        set_("coef", np.asarray([doc["coefficients_unit_box"][g] for g in GENES]))
        super().__init__(tuple(self.entry(v) for v in doc["fit_speeds_cm_s"]), source)

    def entry(self, speed: float) -> TableEntry:
        lo, hi = self.range
        if not (lo - 1e-9 <= speed <= hi + 1e-9):
            raise TableError(f"{speed:g} cm/s is outside the fitted range "
                                    f"{lo:g}..{hi:g} cm/s")
        k_f, xi = kf_xi_for_speed(speed)
        genes = tuple(map(float, evaluate_unit(self.coef, speed)))
        return TableEntry(float(speed), k_f, xi, genes, {"fitted": True})


def load_fit(path) -> FittedTable:
    doc = json.loads(pathlib.Path(path).read_text())
    if doc.get("schema") != FIT_SCHEMA:
        raise TableError(f"{path}: not a speed fit (schema {FIT_SCHEMA})")
    return FittedTable(doc, f"speed fit {pathlib.Path(path).name}")


BUILTIN = {  # the built-in tables load_table knows by name, beside "paper": their data/ files
    "fitted": "fitted.json",  # the speed fit (speedfit.py)
    "protocol": "protocol.json",  # the paper's protocol run on a GPU (evolve --paper): each
    #                               speed's passing run nearest the median of its 50 runs
    "closed-loop": "closed-loop.json",  # gait and feedback gains evolved together (evolve
    #                                     --closed-loop), one set of gains a speed for every world
}
NAMES = ("paper", *BUILTIN)


def load_table(name_or_path: str) -> ParamTable:
    """`paper`, `fitted` (a gait for any speed in the fitted range, speedfit.py), `protocol`
    (the paper's protocol run to its end on a GPU), `closed-loop` (gaits with their feedback
    gains), or a .json / .csv parameter-table file (a speed fit's file too)."""
    if name_or_path == "paper":
        return paper_table()
    if name_or_path in BUILTIN:
        path = pathlib.Path(__file__).resolve().parent / "data" / BUILTIN[name_or_path]
        if not path.is_file():
            raise TableError(f"this install ships no {name_or_path} table (data/{path.name})")
    else:
        path = pathlib.Path(name_or_path)
    if not path.is_file():
        raise TableError(f"no such table file: {name_or_path} (or use a name: "
                         f"{', '.join(NAMES)})")
    if path.suffix.lower() == ".csv":
        return read_csv(path)
    try:
        doc = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise TableError(f"{path}: not valid JSON ({e})") from None
    if isinstance(doc, dict) and doc.get("schema") == FIT_SCHEMA:
        return load_fit(path)
    return from_json(doc)


def gait_for_speed(speed_cm_s: float) -> TableEntry:
    """The built-in speed fit's gait for any speed in its range (TableError outside it)."""
    return load_table("fitted").entry(speed_cm_s)
