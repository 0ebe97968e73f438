"""The shipped `closed-loop` table from the GPU search of patience40/ (cut by the 10-minute
device call after 13 generations, before any GA run finished, so runs.jsonl was never written):
each speed's best genome of any generation (log.jsonl's genes_of_best where best is highest),
made into a table entry exactly as evolve does at a run's end (campaign.table_entry, best run),
with theta_ref measured again here in C MuJoCo. Run from the project root:
    python benchmarks/results/closed-loop-gpu-H100-8968634/make_table.py
"""

import json
import pathlib

from mjx_cpg import campaign, tables

HERE = pathlib.Path(__file__).parent
config = json.loads((HERE / "patience40" / "config.json").read_text())
s = dict(config["settings"], table="benchmarks/results/closed-loop-seeds/"
         "best-of-proto-H200-952d9d0.json")  # the seeds, here (config.json: the GPU's path)
obj = campaign.objective_of(s)
lines = [json.loads(x) for x in (HERE / "patience40" / "log.jsonl").read_text().splitlines()]
entries = []
for v in s["speed"]:
    best = max((r for r in lines if r["speed_cm_s"] == v), key=lambda r: r["best"])
    run = {"speed_cm_s": v, "repeat": 0, "best_fitness": best["best"],
           "passed": best["best"] >= s["threshold"], "best_genes": best["genes_of_best"]}
    e = campaign.table_entry(v, [run], s, obj, "best")
    gens = max(r["generation"] for r in lines if r["speed_cm_s"] == v)
    e.extra["closed_loop_search"].update(
        generations_walked=gens, best_generation=best["generation"], device=config["device"],
        run="benchmarks/results/closed-loop-gpu-H100-8968634/patience40",
        note="the call's time limit cut the run after this many generations")
    entries.append(e)
table = tables.ParamTable(tuple(entries), source=(
    "evolve --closed-loop on one H100 (2026-12-22, the tree of commit 8968634), population 400 x "
    "28 worlds x 30 s, 13 generations; each speed's best genome (make_table.py)"))
tables.write_json(table, "mjx_cpg/data/closed-loop.json")
for e in entries:
    print(e.speed_cm_s, round(e.extra["best_fitness"], 3), e.extra["passed"],
          {k: round(x, 3) for k, x in e.extra["feedback"].items() if isinstance(x, float)})
