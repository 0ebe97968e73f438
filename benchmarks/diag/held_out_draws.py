"""The held-out share on fresh draws: a table's gaits at each speed, open loop and with every
controller on (the entry's own gains), on the held-out set drawn from each SEED
(`held-out:SEED`, scenarios.held_out_items: the pushes and bodies change with the seed, the
slopes and slopes with a push do not), C MuJoCo, 30 s walks. Counts the cases within the
search's slopes (closed_loop_targets.within_searched_slopes) and, apart, the 24 drawn ones.
Prints one line per speed and seed; --json writes every walk.

    python benchmarks/diag/held_out_draws.py TABLE --speeds 1 3 5 7 9 --seeds 20261224 ...
"""

import argparse
import json
import pathlib
import sys

import mjx_cpg

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
from closed_loop_targets import within_searched_slopes  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("table")
    p.add_argument("--speeds", type=float, nargs="+", default=[1, 3, 5, 7, 9])
    p.add_argument("--seeds", type=int, nargs="+", required=True)
    p.add_argument("--json", metavar="FILE")
    a = p.parse_args()
    rows = []
    for v in a.speeds:
        for seed in a.seeds:
            row = {"speed_cm_s": v, "seed": seed}
            for name, fb in (("closed", "all"), ("open", "none")):
                w = mjx_cpg.walk_many(a.table, v, [f"held-out:{seed}"], feedback=fb,
                                      backend="mujoco", duration=30.0)
                kept = [(c, f) for c, f in zip(w["case"], w["fell"]) if within_searched_slopes(c)]
                drawn = [(c, f) for c, f in kept if c.startswith(("push", "body"))]
                row[name] = {"survived": sum(not f for _, f in kept), "cases": len(kept),
                             "drawn_survived": sum(not f for _, f in drawn),
                             "drawn_cases": len(drawn),
                             "fell_in": [c for c, f in kept if f]}
            rows.append(row)
            c, o = row["closed"], row["open"]
            print(f"v{v:g} seed {seed}: closed {c['survived']}/{c['cases']} (drawn "
                  f"{c['drawn_survived']}/{c['drawn_cases']}), open {o['survived']}/{o['cases']} "
                  f"(drawn {o['drawn_survived']}/{o['drawn_cases']})", flush=True)
            if a.json:
                with open(a.json, "w") as f:
                    json.dump({"table": a.table, "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
