import sys, mjx_cpg
table, speed = sys.argv[1], float(sys.argv[2])
r = {fb: mjx_cpg.walk_many(table, speed, ["held-out"], feedback=fb, backend="mujoco", duration=30.0) for fb in ("none", "all")}
for c, fo, fc in zip(r["all"]["case"], r["none"]["fell"], r["all"]["fell"]):
    if fo or fc: print(f"{c:40s} open {'FELL' if fo else 'ok  '} closed {'FELL' if fc else 'ok'}")
