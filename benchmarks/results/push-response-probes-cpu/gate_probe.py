import sys, time, numpy as np, mjx_cpg
sys.path.insert(0, "/work/main/benchmarks/diag")
from onset_sweep import cases, AZIMUTHS, WALK_S
table, speed, azs = sys.argv[1], float(sys.argv[2]), [int(a) for a in sys.argv[3].split(",")]
walks, onsets = cases(16)
walks = [w for w in walks if int(w.split(",")[2]) in azs]
t0 = time.time()
r = mjx_cpg.walk_many(table, speed, walks, feedback="all", backend="mujoco", duration=WALK_S)
stood = ~np.asarray(r["fell"]).reshape(len(azs), 16)
print(speed, "az", azs, "stood", stood.sum(1).tolist(), f"{time.time()-t0:.0f}s", flush=True)
