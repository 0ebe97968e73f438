"""Whether a table gait that falls at the start of a steep slope walks it with a longer blend
from the stand pose (rollout.Scenario.ramp_s, 1 s in every search and report): flat ground,
+10, +11, +12, -10, -12 degrees and the workspace, 30 s, every controller on with the entry's
gains, C MuJoCo, once per RAMP. One line of JSON per RAMP (fall times, null: no fall):

    python benchmarks/diag/ramp_probe.py TABLE SPEED RAMP [RAMP ...]
"""

import argparse
import json

import numpy as np

from mjx_cpg import api, feedback, robot, rollout, scenarios

CASES = ("flat", "slope:10", "slope:11", "slope:12", "slope:-10", "slope:-12", "workspace")

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("table")
p.add_argument("speed", type=float)
p.add_argument("ramp", type=float, nargs="+", help="seconds of blend into the gait")
args = p.parse_args()
entry, _ = api.entry_of(args.table, args.speed)
nbody = robot.load_model().nbody
cases = scenarios.parse(list(CASES), nbody)
inds = cases.individuals(entry.genes, entry.xi, entry.K_f, nbody, gains=feedback.entry_gains(entry))
for ramp in args.ramp:
    sc = rollout.Scenario(duration=30.0, feedback=feedback.Switches.parse("all"),
                          terrain=cases.terrain, vary_body=cases.vary_body, ramp_s=ramp)
    acc = api.evaluator(sc, "mujoco").evaluate(inds, entry.speed_cm_s).metrics
    print(json.dumps({"table": args.table, "speed_cm_s": args.speed, "ramp_s": ramp,
                      "fall_time_s": {c: None if not np.isfinite(t) else round(float(t), 2)
                                      for c, t in zip(CASES, np.asarray(acc.fall_time))}}),
          flush=True)
