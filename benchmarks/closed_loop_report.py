"""The closed-loop report: turning in place and the posture controller's effect, per gait and
engine, each engine's walks in one batch.

    python benchmarks/closed_loop_report.py --tables paper runs/v5/table.json --speed 5

For every table's gait at `--speed`: turning in place (xi = 0) with k5 in `--k5` under the
turn, stepping and posture controllers (heading change, path radius, fall), and a straight walk
open loop, with posture alone and with every controller on (velocity, sustained lean, drift,
resets). Writes benchmarks/results/closed-loop-<device>-<date>.json (records.py) and prints a
markdown table.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import numpy as np

import records  # benchmarks/ is the script's folder
from mjx_cpg import cli, controller, feedback, markdown, metrics, population, rollout, tables

RESULTS = pathlib.Path(__file__).resolve().parent / "results"
TURN = "turn,stepping,posture"
STRAIGHT = ("none", "posture", "all")


def walks(entry, k5s, duration: float, impl: str) -> list[dict]:
    genes = np.asarray(entry.genes, np.float32)
    rows = []
    cases = [(TURN, 0.0, k) for k in k5s] + [(fb, entry.xi, 0.0) for fb in STRAIGHT]
    for fb in dict.fromkeys(c[0] for c in cases):
        mine = [c for c in cases if c[0] == fb]
        inds = controller.Individual.build(np.tile(genes, (len(mine), 1)),
                                           np.array([c[1] for c in mine], np.float32),
                                           entry.K_f, np.array([c[2] for c in mine], np.float32))
        sc = rollout.Scenario(duration=duration, feedback=feedback.Switches.parse(fb))
        ev = population.PopulationEvaluator(sc, impl=impl)
        q = metrics.derived(ev.evaluate(inds, entry.speed_cm_s).metrics, duration)
        for i, (_, xi, k5) in enumerate(mine):
            r = float(q["path_radius_m"][i])
            rows.append({"feedback": fb, "xi": float(xi), "k5": float(k5), "engine": impl,
                         "fell": bool(q["fell"][i]),
                         "velocity_cm_s": float(q["velocity_cm_s"][i]),
                         "heading_change_deg": float(q["heading_change_deg"][i]),
                         "path_radius_m": r if np.isfinite(r) else None,
                         "max_sustained_lean_deg": float(q["max_posture_inclination_deg"][i]),
                         "lateral_deviation_m": float(q["lateral_deviation_m"][i])})
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tables", nargs="+", default=["paper"], help="parameter tables")
    p.add_argument("--speed", type=float, default=5.0, help="the table entry, cm/s (default 5)")
    p.add_argument("--k5", nargs="+", type=float, default=[0.5, -0.5, 1.0, -1.0],
                   help="turning gains of the turns in place (default 0.5 -0.5 1 -1)")
    p.add_argument("--duration", type=float, default=30.0, help="simulated seconds (default 30)")
    p.add_argument("--impls", nargs="+", choices=population.IMPLS,
                   default=[population.default_impl(), "mujoco"],
                   help="engines, each walking every case in one batch (default: the best here and "
                        "C MuJoCo)")
    p.add_argument("--out", type=pathlib.Path, default=RESULTS, help=records.OUT_HELP)
    args = p.parse_args(argv)
    records.positive(p, duration=args.duration)
    entries = [(name, tables.load_table(name).entry(args.speed))  # a bad table: before any walk
               for name in args.tables]
    records.out_folder(args.out)
    rows = []
    for name, entry in entries:
        for impl in args.impls:
            print(f"{name}: {impl} ...", file=sys.stderr, flush=True)
            rows += [{"table": name, **r} for r in walks(entry, args.k5, args.duration, impl)]
    rec = records.record(population.device_name(), speed_cm_s=args.speed,
                         duration_s=args.duration, rows=rows)
    records.write(args.out, records.stem("closed-loop", rec), rec)
    print(markdown.table(
        ["table", "engine", "feedback", "xi", "k5", "fell", "v (cm/s)", "heading (deg)",
         "radius (m)", "sustained lean (deg)", "drift (m)"],
        [[r["table"], r["engine"], r["feedback"], f"{r['xi']:.3f}", f"{r['k5']:g}",
          "yes" if r["fell"] else "no", f"{r['velocity_cm_s']:.2f}",
          f"{r['heading_change_deg']:.1f}",
          "" if r["path_radius_m"] is None else f"{r['path_radius_m']:.3f}",
          f"{r['max_sustained_lean_deg']:.1f}", f"{r['lateral_deviation_m']:.3f}"]
         for r in rows]))
    return 0


if __name__ == "__main__":
    sys.exit(cli.run(main))
