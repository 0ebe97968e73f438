import sys, json, mjx_cpg
from mjx_cpg import feedback
speed=float(sys.argv[1]); over={k: json.loads(v) for k, v in (kv.split("=") for kv in sys.argv[2:])}
own = feedback.gains_to_json(feedback.entry_gains(mjx_cpg.load_table("closed-loop").entry(speed)))
cs=[f"push:{f},0.1,{az},support" for f in (25,30,35) for az in (0,90,180,270)]
r = mjx_cpg.walk_many("closed-loop", speed, cs, feedback="all", gains=dict(own,**over), backend="mujoco", duration=30.0)
print(speed, over, "".join("." if not f else "X" for f in r["fell"]), "(25N 0/90/180/270, 30N, 35N)", flush=True)
