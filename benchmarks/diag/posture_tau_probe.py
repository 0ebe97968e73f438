"""What the posture loop's averaging time does to a table gait: feedback.POSTURE_TAU_S (the
lean averaged before the proportional term acts on it; one constant in the package, 1 s) set
to TAU for this process only, then the onset sweep's 128 pushes (benchmarks/diag/onset_sweep.py:
the paper's 25 N push from 8 azimuths at 16 onsets in 10..12 s, 16 s walks) and the workspace,
+/-10 and +/-12 degrees and the paper's push walked 60 s, every controller on with the entry's
gains, C MuJoCo. One line of JSON. The constant is read when the controller is traced, so each
TAU takes its own process:

    for t in 1 2 5; do python benchmarks/diag/posture_tau_probe.py TABLE SPEED $t; done
"""

import argparse
import json

import numpy as np

import mjx_cpg
import mjx_cpg.feedback

AZIMUTHS = (0, 45, 90, 135, 180, 225, 270, 315)
WORLDS = ("workspace", "slope:10", "slope:-10", "slope:12", "slope:-12", "push:paper")

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("table")
p.add_argument("speed", type=float)
p.add_argument("tau", type=float, help="seconds the posture loop averages the lean over")
args = p.parse_args()
mjx_cpg.feedback.POSTURE_TAU_S = args.tau
onsets = 10.0 + 2.0 * np.arange(16) / 16
pushes = [f"push:25,0.1,{az},{t:.3f}" for az in AZIMUTHS for t in onsets]
sweep = mjx_cpg.walk_many(args.table, args.speed, pushes, feedback="all", backend="mujoco",
                          duration=16.0)
w = mjx_cpg.walk_many(args.table, args.speed, WORLDS, feedback="all", backend="mujoco",
                      duration=60.0)
print(json.dumps({"table": args.table, "speed_cm_s": args.speed, "posture_tau_s": args.tau,
                  "sweep_survived": int((~np.asarray(sweep["fell"])).sum()),
                  "sweep_walks": len(pushes),
                  "fall_time_s": {k: None if t is None else round(float(t), 2)
                                  for k, t in zip(WORLDS, w["fall_time_s"])}}))
