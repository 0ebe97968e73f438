"""Which summary of a speed's GA runs gives a gait that walks? For each run folder given, each of
evolve's tables (campaign.TABLES: the passing run nearest the median that walks, the median,
the best run) is remade from runs.jsonl and checked as evolve checks it at the end (C MuJoCo, the
run's duration: evolution.check_and_render), and so is each passing run's own best gait.
Writes a markdown table (--out) and prints it.

    python benchmarks/table_summaries.py benchmarks/results/evolve-proto-H200-952d9d0 ... \
        --out benchmarks/results/table-summaries.md
"""

import argparse
import collections
import pathlib

from mjx_cpg import campaign, cli, evolution, tables
from mjx_cpg.runfolder import RunFolder


def cell(extra: dict, speed: float) -> tuple[bool, str]:
    """(walks, 'fitness (reason, cm/s)') of an entry's C MuJoCo check."""
    ok = evolution.walks(extra, speed)
    return ok, (("" if ok else "**fails** ") + f"{extra['check_fitness_c_mujoco']:.3f} "
                f"({extra['check_reason_c_mujoco']}, {extra['check_velocity_cm_s_c_mujoco']:.2f})")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("folders", nargs="+", help="evolve run folders (with runs.jsonl)")
    p.add_argument("--out", help="markdown file to write")
    args = p.parse_args(argv)
    rows = ["| run folder | speed | runs passed | " + " | ".join(campaign.TABLES)
            + " | passing runs' own gaits that walk |", "|" + "---|" * (4 + len(campaign.TABLES))]
    walked = collections.Counter()
    for folder in map(pathlib.Path, args.folders):
        if not ((folder / "config.json").is_file() and (folder / "runs.jsonl").is_file()):
            raise cli.UserError(f"{folder}: not an evolve run folder with finished runs (no "
                                "config.json or runs.jsonl)")
        rf = RunFolder(folder, writer=False)
        s = rf.read_config(evolution.RUN_OPTIONS, evolution.OLDER_RUNS)["settings"]
        obj, runs = campaign.objective_of(s), rf.read_lines("runs.jsonl")
        speeds = sorted({r["speed_cm_s"] for r in runs})
        of = lambda rs, how: tables.ParamTable(tuple(  # noqa: E731
            campaign.table_entry(v, [r for r in rs if r["speed_cm_s"] == v], s, obj, how)
            for v in sorted({r["speed_cm_s"] for r in rs})))
        made = {name: of(runs, summary.how) for name, summary in campaign.TABLES.items()}
        own = {f"run{i}": of([r], "best") for i, r in enumerate(runs) if r["passed"]}
        made.update(own)  # each passing run's own gait, as a one-run table per run
        checked = evolution.check_and_render(rf, made,
                                             {**s, "speed": speeds, "video_seconds": 0})
        for v in speeds:
            mine = [r for r in runs if r["speed_cm_s"] == v]
            cells = []
            for name in campaign.TABLES:
                e = checked[name].entry(v)
                ok, text = cell(e.extra, v)
                walked[name] += ok
                cells.append(text + (f" [{e.extra['gait']}]" if name == "median-run-table"
                                     else ""))
            ok = [cell(checked[name].entries[0].extra, v)[0] for name, t in own.items()
                  if t.entries[0].speed_cm_s == v]
            walked["own"] += sum(ok)
            walked["own of"] += len(ok)
            rows.append(f"| {folder.name} | {v:g} | {len(ok)}/{len(mine)} | "
                        + " | ".join(cells) + f" | {sum(ok)}/{len(ok)} |")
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
