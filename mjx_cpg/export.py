"""`python -m mjx_cpg.export TABLE --speed V --seconds S --format csv|naoqi|json --out FILE`:
a table gait's open-loop joint-angle trajectory at 100 Hz (the NAO's 10 ms cycle), for other
tools.

Computed by the numpy controller (standalone.py): the stand pose at t = 0, blended into the gait
over the first second, one row per 10 ms tick.
* csv: header `t,<joint>,...` (NAOqi joint names), one row per tick, radians.
* naoqi: JSON with `names`, `angleLists` and `timeLists` (seconds, from 0.01: NAOqi wants them
  positive) for `ALMotion.angleInterpolation(names, angleLists, timeLists, True)`.
* json: the same trajectory with the gait's parameters (genes, xi, K_f, k5), its source and,
  where the entry has them, its feedback gains (`feedback`: the arguments of
  standalone.ClosedLoop, which runs the closed loop from the robot's own readings; the
  trajectory itself is the open loop's).
The output is written whole to a temporary file and then renamed, so a failed export leaves any
earlier file as it was.
"""

from __future__ import annotations

import argparse
import json
import math
import pathlib
import sys

import numpy as np

from mjx_cpg import cli, standalone, tables

FORMATS = ("csv", "naoqi", "json")


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m mjx_cpg.export",
        description="Write a table gait's open-loop joint-angle trajectory at 100 Hz under the "
                    "NAO's joint names, for NAOqi, a spreadsheet or another simulator.")
    cli.add_table_speed(p)
    p.add_argument("--seconds", type=float, default=10.0,
                   help="length of the trajectory (default 10 s; at most 3600)")
    p.add_argument("--format", choices=FORMATS, default="csv",
                   help="csv (a row per tick), naoqi (names, angleLists, timeLists for "
                        "ALMotion.angleInterpolation) or json (the same with the gait's "
                        "parameters); default csv")
    p.add_argument("--turn", type=float, default=0.0, metavar="K5",
                   help="turning gain k5 (HipYawPitch = k5 (y1 - y3); + = counterclockwise)")
    p.add_argument("--out", required=True, metavar="FILE", help="the file to write")
    return p


def max_turn_k5() -> float:
    from mjx_cpg import controller, robot

    return controller.max_turn_k5(robot.RobotIndex.resolve(robot.load_model()))


def trajectory(entry, seconds: float, k5: float = 0.0):
    """(t (n,), angles (n, len(JOINTS))) of the entry's open-loop gait, 10 ms apart from 0."""
    c = standalone.Controller(entry.genes, entry.xi, entry.K_f, k5=k5)
    q = c.trajectory(seconds)
    return np.arange(len(q)) * c.dt, q


def render(fmt: str, t, q, entry, table: str, k5: float) -> str:
    names = list(standalone.NAOQI_NAMES)
    if fmt == "csv":
        rows = [",".join(["t", *names])]
        rows += [",".join([f"{ti:.2f}", *(f"{a:.6f}" for a in qi)]) for ti, qi in zip(t, q)]
        return "\n".join(rows) + "\n"
    doc = {"names": names,
           "angleLists": [[round(float(a), 6) for a in q[:, j]] for j in range(len(names))],
           "timeLists": [[round(float(ti) + 0.01, 2) for ti in t]] * len(names),
           "isAbsolute": True}
    if fmt == "json":
        doc = {"schema": "mjx_cpg.trajectory/1", "table": table,
               "speed_cm_s": entry.speed_cm_s, "K_f": entry.K_f, "xi": entry.xi, "k5": k5,
               "genes": dict(zip(standalone.GENES, entry.genes)), "dt_s": 0.01,
               "note": "the stand pose at t = 0 (timeLists start at 0.01 s), blended into the "
                       "gait over the first second; radians; open loop", **doc}
        if "feedback" in entry.extra:  # the closed loop's gains, for standalone.ClosedLoop
            doc["feedback"] = entry.extra["feedback"]
    return json.dumps(doc) + "\n"


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if not (math.isfinite(args.seconds) and 0.01 <= args.seconds <= cli.MAX_SECONDS):
        raise cli.UserError(f"--seconds must be within 0.01 (one tick) and {cli.MAX_SECONDS:g} "
                            f"(got {args.seconds:g})")
    limit = max_turn_k5()
    if not (math.isfinite(args.turn) and abs(args.turn) <= limit):
        raise cli.UserError(f"--turn must be within +/-{limit:.3f} (HipYawPitch's range)")
    out = pathlib.Path(args.out)
    if out.is_dir():
        raise cli.UserError(f"--out {out} is a folder; give a file name")
    cli.writable_file(out)
    entry = tables.load_table(args.table).entry(args.speed)  # TableError: one line
    t, q = trajectory(entry, args.seconds, args.turn)
    cli.write_atomic(out, render(args.format, t, q, entry, args.table, args.turn))
    print(f"wrote {out}: {len(t)} ticks x {q.shape[1]} joints, {args.format}")
    return 0


if __name__ == "__main__":
    sys.exit(cli.run(main))
