"""What the posture loop's averaging time does to a table gait: its entry's gains with
posture_tau_s (the lean the posture loop's proportional term acts on is averaged over it; 1 s
unless a search set it) at each TAU, then the onset sweep's 128 pushes
(benchmarks/diag/onset_sweep.py: the paper's 25 N push from 8 azimuths at 16 onsets in 10..12
s, 16 s walks) and the workspace, +/-10 and +/-12 degrees and the paper's push walked 60 s,
every controller on, C MuJoCo. One line of JSON a TAU:

    python benchmarks/diag/posture_tau_probe.py TABLE SPEED TAU [TAU ...]
"""

import argparse
import json
import pathlib
import sys

import numpy as np

import mjx_cpg
from mjx_cpg import feedback, tables

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import onset_sweep  # noqa: E402 (this folder)

WORLDS = ("workspace", "slope:10", "slope:-10", "slope:12", "slope:-12", "push:paper")

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("table")
p.add_argument("speed", type=float)
p.add_argument("tau", type=float, nargs="+",
               help="seconds the posture loop averages the lean over")
args = p.parse_args()
pushes, _ = onset_sweep.cases()
entry = tables.load_table(args.table).entry(args.speed)
block = feedback.gains_to_json(feedback.entry_gains(entry))
for tau in args.tau:
    g = {**block, "posture_tau_s": tau}
    sweep = mjx_cpg.walk_many(args.table, args.speed, pushes, feedback="all", gains=g,
                              backend="mujoco", duration=onset_sweep.WALK_S)
    w = mjx_cpg.walk_many(args.table, args.speed, WORLDS, feedback="all", gains=g,
                          backend="mujoco", duration=60.0)
    print(json.dumps({"table": args.table, "speed_cm_s": args.speed, "posture_tau_s": tau,
                      "sweep_survived": int((~np.asarray(sweep["fell"])).sum()),
                      "sweep_walks": len(pushes),
                      "fall_time_s": {k: None if t is None else round(float(t), 2)
                                      for k, t in zip(WORLDS, w["fall_time_s"])}}), flush=True)
