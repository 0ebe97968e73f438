"""How much a survival count turns on the batch: a set's cases walked in C MuJoCo in one batch
and item by item (a batch of one, or of an item's bodies); every case whose outcome differs is
listed.

    python benchmarks/diag/batch_noise.py TABLE SPEED [SET]

SET: a scenarios set name (default held-out)."""

import argparse

import mjx_cpg
from mjx_cpg import scenarios

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("table")
p.add_argument("speed", type=float)
p.add_argument("set", nargs="?", default="held-out")
args = p.parse_args()
items = scenarios.SETS[args.set]
whole = mjx_cpg.walk_many(args.table, args.speed, list(items), feedback="all", backend="mujoco")
fell_alone = [f for item in items  # an item may be several cases (body:N): walked together
              for f in mjx_cpg.walk_many(args.table, args.speed, [item], feedback="all",
                                         backend="mujoco")["fell"]]
print(f"{args.table} {args.speed:g} cm/s, {args.set}: survived {whole['fell'].count(False)} of "
      f"{len(whole['case'])} in one batch, {fell_alone.count(False)} walked item by item")
flips = [f"{c} ({'fell' if a else 'stood'} alone)" for c, b, a in
         zip(whole["case"], whole["fell"], fell_alone) if a != b]
print(f"{len(flips)} differ: {', '.join(flips) or 'none'}")
