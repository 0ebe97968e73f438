"""Which summary of a speed's GA runs gives a gait that walks? For each run folder given, each of
evolve's tables (campaign.TABLES: the passing run nearest the median, the median, the best run)
is remade from runs.jsonl and walked 30 s in C MuJoCo (evaluate's check), and so is each passing
run's own best gait. Writes a markdown table (--out) and prints it.

    python benchmarks/table_summaries.py benchmarks/results/evolve-proto-H200-952d9d0 ... \
        --out benchmarks/results/table-summaries.md
"""

import argparse
import collections
import json
import pathlib

from mjx_cpg import api, campaign, cli, tables


def check(entry: tables.TableEntry) -> tuple[bool, str]:
    """(walks, 'fitness (reason, cm/s)') of a 30 s C MuJoCo walk of the entry."""
    r = api.walk(tables.ParamTable((entry,), source="summary"), entry.speed_cm_s).result
    ok = r["fitness_reason"] == "ok" and r["fitness"] >= 2.4 and (
        abs(r["velocity_cm_s"] - entry.speed_cm_s) <= 0.1 * entry.speed_cm_s)
    return ok, f"{r['fitness']:.3f} ({r['fitness_reason']}, {r['velocity_cm_s']:.2f})"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("folders", nargs="+", help="evolve run folders (with runs.jsonl)")
    p.add_argument("--out", help="markdown file to write")
    args = p.parse_args(argv)
    rows = ["| run folder | speed | runs passed | " + " | ".join(campaign.TABLES)
            + " | passing runs' own gaits that walk |", "|" + "---|" * (4 + len(campaign.TABLES))]
    walked = collections.Counter()
    for folder in map(pathlib.Path, args.folders):
        config = json.loads((folder / "config.json").read_text())
        s, obj = config["settings"], campaign.objective_of(config["settings"])
        runs = [json.loads(x) for x in (folder / "runs.jsonl").read_text().splitlines()]
        for v in sorted({r["speed_cm_s"] for r in runs}):
            mine = [r for r in runs if r["speed_cm_s"] == v]
            cells = []
            for name, how in campaign.TABLES.items():
                ok, text = check(campaign.table_entry(v, mine, s, obj, how))
                walked[name] += ok
                cells.append(("" if ok else "**fails** ") + text)
            own = [check(campaign.table_entry(v, [r], s, obj, "best"))[0]
                   for r in mine if r["passed"]]
            walked["own"] += sum(own)
            walked["own of"] += len(own)
            rows.append(f"| {folder.name} | {v:g} | {len(own)}/{len(mine)} | "
                        + " | ".join(cells) + f" | {sum(own)}/{len(own)} |")
            print(rows[-1], flush=True)
    n = len(rows) - 2
    rows.append("| walked (fitness >= 2.4, ok, speed within 10 %) | | | "
                + " | ".join(f"{walked[k]}/{n}" for k in campaign.TABLES)
                + f" | {walked['own']}/{walked['own of']} |")
    print(rows[-1])
    if args.out:
        pathlib.Path(args.out).write_text("\n".join(rows) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(cli.run(main))
