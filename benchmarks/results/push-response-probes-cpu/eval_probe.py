"""Quick target proxies for one table entry, C MuJoCo: search worlds, held-out, slopes -10..10,
workspace 60 s, onset sweep (128 pushes)."""
import sys, json, time, numpy as np, mjx_cpg
sys.path.insert(0, "/work/main/benchmarks/diag")
from onset_sweep import cases, WALK_S
table, speed = sys.argv[1], float(sys.argv[2])
fb = sys.argv[3] if len(sys.argv) > 3 else "all"
from mjx_cpg import feedback
over = {k: json.loads(v) for k, v in (kv.split("=") for kv in sys.argv[4:])}
own = feedback.gains_to_json(feedback.entry_gains(mjx_cpg.load_table(table).entry(speed)))
gains = dict(own, **over)
t0 = time.time()
def n(cs, d):
    r = mjx_cpg.walk_many(table, speed, cs, feedback=fb, gains=gains, backend="mujoco", duration=d)
    return r
s = n(["closed-loop"], 30.0); search = s["fell"].count(False)
h = n(["held-out"], 30.0)
ho = sum(1 for c, f in zip(h["case"], h["fell"]) if not f and not (c.startswith("slope") and abs(int(c.split()[1])) > 12))
hn = sum(1 for c in h["case"] if not (c.startswith("slope") and abs(int(c.split()[1])) > 12))
sl = n([f"slope:{d}" for d in range(-10, 11)], 30.0); slopes = sl["fell"].count(False)
fl = [d for d, f in zip(range(-10, 11), sl["fell"]) if f]
w = n(["workspace"], 60.0)
o = n(cases(16)[0], WALK_S); sweep = o["fell"].count(False)
print(f"{table} v{speed:g} {fb} {over}: search {search}/{len(s['fell'])} held {ho}/{hn} slopes {slopes}/21 (fell {fl}) "
      f"workspace x {w['farthest_x_m'][0]:.2f} fell {w['fell'][0]} sweep {sweep}/128 [{time.time()-t0:.0f}s]", flush=True)
