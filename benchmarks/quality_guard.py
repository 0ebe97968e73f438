"""Quality guard on a real evolve run: re-walk the best individual of every generation at a finer
physics step and report fitness changes and ranking (mjx_cpg/quality.py).

    python benchmarks/quality_guard.py benchmarks/results/evolve-v7-H100 --factor 2

Writes benchmarks/results/quality-<run>-<date>.json and prints a markdown table.
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import numpy as np

import records  # benchmarks/ is the script's folder
from mjx_cpg import cli, gait, population, quality

RESULTS = pathlib.Path(__file__).resolve().parent / "results"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run", type=pathlib.Path, help="evolve run folder (config.json, log.jsonl)")
    p.add_argument("--factor", type=int, default=2, help="physics step divided by this (default 2)")
    p.add_argument("--tolerance", type=float, default=0.02,
                   help="relative fitness change allowed (default 0.02)")
    p.add_argument("--backend", choices=population.IMPLS, default="mujoco",
                   help="engine for both walks (default C MuJoCo)")
    p.add_argument("--out", type=pathlib.Path, default=RESULTS, help=records.OUT_HELP)
    args = p.parse_args(argv)
    if args.factor < 2:
        p.error("--factor must be at least 2")
    try:
        config = json.loads((args.run / "config.json").read_text())["settings"]
        log = [json.loads(x) for x in (args.run / "log.jsonl").read_text().splitlines()]
    except (OSError, ValueError, KeyError) as e:
        raise cli.UserError(f"{args.run} is not a readable evolve run folder ({e})") from None
    records.out_folder(args.out)
    rows = []
    for speed in config["speed"]:
        genes = np.unique([[r["genes_of_best"][g] for g in gait.GENES]
                           for r in log if r["speed_cm_s"] == speed], axis=0)
        r = quality.finer_step_check(genes, speed, config["duration"], impl=args.backend,
                                     factor=args.factor, top=len(genes), tolerance=args.tolerance)
        rows.append(r)
        none = "" if r["individuals"] else " (none accepted: nothing to compare)"
        print(f"| {speed:g} cm/s | step {r['timestep_s'] * 1e3:g} -> {r['fine_timestep_s'] * 1e3:g} ms "
              f"| within {args.tolerance:.0%}: {r['within_tolerance']}/{len(r['individuals'])} "
              f"accepted of {len(genes)} bests{none} | swaps: "
              f"{len(r['ranking_swaps'])} |")
        for f0, f1, c, why in zip(r["fitness"], r["fitness_fine"], r["relative_change"],
                                  r["reason_fine"]):
            print(f"|  | {f0:.4f} | {f1:.4f} ({why}) | {c:+.1%} |")
    record = records.record(population.device_name(), run=str(args.run), rows=rows)
    records.write(args.out, f"quality-{args.run.name}-{record['date'][:10]}", record)
    return 0 if all(r["passed"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(cli.run(main))
