import sys, time, numpy as np, mjx_cpg
from mjx_cpg import feedback
sys.path.insert(0, "/work/main/benchmarks/diag")
from onset_sweep import cases, WALK_S
table, speed, azs = sys.argv[1], float(sys.argv[2]), [int(a) for a in sys.argv[3].split(",")]
over = dict(kv.split("=") for kv in sys.argv[4:])
walks, onsets = cases(16)
walks = [w for w in walks if int(w.split(",")[2]) in azs]
own = feedback.gains_to_json(feedback.entry_gains(mjx_cpg.load_table(table).entry(speed)))
import json; g = dict(own, **{k: json.loads(v) for k, v in over.items()})
r = mjx_cpg.walk_many(table, speed, walks, feedback="all", gains=g, backend="mujoco", duration=WALK_S)
stood = ~np.asarray(r["fell"]).reshape(len(azs), 16)
print(speed, over, "az", azs, "stood", stood.sum(1).tolist(), flush=True)
