"""Whether any setting of the paper's controllers saves a table gait from the 25 N push from
behind: the search's four such pushes (at the paper's event and at three instants a quarter of
a 5 cm/s period apart) walked in C MuJoCo, 16 s, every controller on, over a grid of the
posture gains k1 and k2, the stride loop's kappa (the entry's, the paper's 3 cm, 6 cm) and the
reset threshold (the entry's, the hand-set 5 m/s^2); the rest of the entry's own gains. Prints
the settings that survive most of the four.

    python benchmarks/diag/back_push_gains.py TABLE SPEED
"""

import argparse
import itertools
import time

import mjx_cpg
from mjx_cpg import feedback

CASES = ("push:25,0.1,180,support", "push:25,0.1,180,10.298", "push:25,0.1,180,10.595",
         "push:25,0.1,180,10.893")
K2 = (0.05, 0.0, -0.02, -0.05, -0.1, -0.2)

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("table")
p.add_argument("speed", type=float)
args = p.parse_args()
table = mjx_cpg.load_table(args.table)
own = feedback.gains_to_json(feedback.entry_gains(table.entry(args.speed)))
t0 = time.perf_counter()
rows = []
for k1, k2, kappa, threshold in itertools.product(
        (own["k1"], -1.5), (own["k2"], *K2), (own["kappa_cm"], 3.0, 6.0),
        (own["reset_threshold"], 5.0)):
    g = dict(own, k1=k1, k2=k2, kappa_cm=kappa, reset_threshold=threshold)
    r = mjx_cpg.walk_many(table, args.speed, list(CASES), feedback="all", gains=g,
                          backend="mujoco", duration=16.0)
    rows.append((r["fell"].count(False), (k1, k2, kappa, threshold), r["fall_time_s"]))
print(f"{args.table} {args.speed:g} cm/s: {len(rows)} settings in "
      f"{time.perf_counter() - t0:.0f} s; survived of {len(CASES)} ({', '.join(CASES)})")
print(f"own gains (k1 {own['k1']:.3f}, k2 {own['k2']:.4f}, kappa {own['kappa_cm']:.2f} cm, "
      f"threshold {own['reset_threshold']:.1f}): {rows[0][0]}")
for n, (k1, k2, kappa, threshold), falls in sorted(rows, key=lambda r: -r[0])[:6]:
    print(f"  {n}: k1 {k1:.3f} k2 {k2:+.3f} kappa {kappa:.2f} threshold {threshold:.1f}; falls "
          + ", ".join("-" if f is None else f"{f:.2f} s" for f in falls))
