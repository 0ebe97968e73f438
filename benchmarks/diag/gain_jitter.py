"""How much a survival count turns on the last digits of the gains: a set's cases walked in C
MuJoCo with a table entry's own gains and with COPIES copies of them, each gain multiplied by
1 + REL * u (u uniform in -1..1, seed 0); prints each walk's count and the cases whose outcome
differs between them (each with how many of the walks it stood).

    python benchmarks/diag/gain_jitter.py TABLE SPEED [--set held-out] [--copies 4] [--rel 1e-4]
"""

import argparse

import numpy as np

import mjx_cpg
from mjx_cpg import feedback, scenarios

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("table")
p.add_argument("speed", type=float)
p.add_argument("--set", default="held-out", choices=sorted(scenarios.SETS))
p.add_argument("--copies", type=int, default=4)
p.add_argument("--rel", type=float, default=1e-4, help="relative size of the change (1e-4)")
args = p.parse_args()
table = mjx_cpg.load_table(args.table)
own = feedback.gains_to_json(feedback.entry_gains(table.entry(args.speed)))
rng = np.random.default_rng(0)
walks = []
for k in range(args.copies + 1):
    g = dict(own)
    if k:
        for name in feedback.FIELDS:
            g[name] = (np.asarray(own[name]) * (1 + args.rel * rng.uniform(-1, 1, np.shape(
                own[name])))).tolist()
    r = mjx_cpg.walk_many(table, args.speed, [args.set], feedback="all", gains=g,
                          backend="mujoco")
    walks.append(r["fell"])
    print(f"{'own gains' if k == 0 else f'copy {k}'}: survived {r['fell'].count(False)} of "
          f"{len(r['fell'])}", flush=True)
stood = (~np.asarray(walks)).sum(0)
flips = [f"{c} ({s} of {len(walks)})" for c, s in zip(r["case"], stood) if 0 < s < len(walks)]
counts = [w.count(False) for w in walks]
print(f"{args.table} {args.speed:g} cm/s, {args.set}, rel {args.rel:g}: survived "
      f"{min(counts)} to {max(counts)} of {len(r['case'])}; {len(flips)} cases differ: "
      f"{', '.join(flips) or 'none'}")
