"""A `closed-loop` table from a GPU closed-loop search's run folder that the device calls' time
limit cut before its last generation: a copy of the folder is resumed on this CPU with its
generation limit set to the generations it walked (the fewest any speed walked: a speed one
generation ahead ends there too; and C MuJoCo as its backend), so that evolve itself ends each
run where it stood, writes its tables and checks them in C MuJoCo; that best
table, with its provenance (the run's device, commit, worlds, search flags, population and
what seeded it),
is written to --out. With --speeds, only those speeds' entries go into the table at --out, in
place of its entries at those speeds (the others stay as they are, with their provenance: the
source keeps each earlier speed group's text for the speeds it still holds), so
that a speed whose new gait meets fewer of issue 42's targets keeps its shipped one. Run from
the project root, e.g.
    python benchmarks/closed_loop_table.py benchmarks/results/closed-loop-back-H100-dbbc272/run \
        --seeded-from "the closed-loop table of benchmarks/results/closed-loop-ws4-H200-4e58bb7"
"""

import argparse
import json
import pathlib
import re
import shutil
import sys
import tempfile

import mjx_cpg
from mjx_cpg import objectives, tables

# "1, 5 cm/s: " opening one speed group's provenance in a merged table's source
SPEED_GROUP = re.compile(r"(?:^|; )((?:\d+(?:\.\d+)?, )*\d+(?:\.\d+)?) cm/s: ")


def source_without(source: str, speeds: set[float], kept: list[float]) -> str:
    """A table's source less the provenance of `speeds`, for the `kept` speeds: a merged source
    ("1, 9 cm/s: ...; 3 cm/s: ...") keeps each group's text for the speeds it still holds; an
    unmerged one is all the kept speeds'."""
    marks = list(SPEED_GROUP.finditer(source))
    if not marks or marks[0].start() != 0:
        return f"{', '.join(f'{v:g}' for v in kept)} cm/s: {source}"
    groups = []
    for m, nxt in zip(marks, [*marks[1:], None]):
        held = [v for v in m.group(1).split(", ") if float(v) not in speeds]
        if held:
            groups.append(f"{', '.join(held)} cm/s: {source[m.end():nxt.start() if nxt else None]}")
    return "; ".join(groups)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("run", help="the run folder (config.json, log.jsonl, checkpoints/)")
    p.add_argument("--seeded-from", required=True,
                   help="what the run's first population was seeded from, for the provenance")
    p.add_argument("--out", default="mjx_cpg/data/closed-loop.json",
                   help="where the table goes (default: the shipped closed-loop table)")
    p.add_argument("--speeds", type=float, nargs="+", metavar="V",
                   help="only these speeds' entries, merged into the table at --out")
    a = p.parse_args(argv)
    run = pathlib.Path(a.run)
    if not (run / "config.json").is_file() or not (run / "log.jsonl").is_file():
        print(f"error: {run} holds no run folder (config.json and log.jsonl)", file=sys.stderr)
        return 2
    try:
        old = tables.load_table(a.out) if a.speeds else None  # before the resume, not after
    except tables.TableError as e:
        print(f"error: --speeds merges into --out: {e}", file=sys.stderr)
        return 2
    log = [json.loads(x) for x in (run / "log.jsonl").read_text().splitlines()]
    walked = {}  # generations each speed walked
    for r in log:
        walked[r["speed_cm_s"]] = max(walked.get(r["speed_cm_s"], 0), r["generation"])
    with tempfile.TemporaryDirectory() as tmp:
        copy = pathlib.Path(tmp) / "run"
        shutil.copytree(run, copy)
        config = json.loads((copy / "config.json").read_text())
        planned = config["settings"]["generations"]
        config["settings"]["generations"], config["backend"] = min(walked.values()), "mujoco"
        (copy / "config.json").write_text(json.dumps(config, indent=2))
        best = mjx_cpg.run_evolution(resume=str(copy), quiet=True).best_table
    s = config["settings"]
    entries = []
    for e in best.entries:
        e.extra["closed_loop_search"].update(
            seeded_from=a.seeded_from, generations_walked=walked[e.speed_cm_s],
            device=config["device"],
            run=str(run), note=f"the calls' time limit cut the run after this many generations "
                               f"(of {planned}); resumable")
        entries.append(e)
    gens = sorted(set(walked.values()))
    flags = [f"--onset-jitter {s['onset_jitter']:g}"] if s.get("onset_jitter") else []
    flags += [f"--{flag.replace('_', '-')}" for flag in objectives.OPTIONAL_GAIN_GENES if s.get(flag)]
    flags += [f"--elite {s['elite']}"] if s.get("elite") else []
    source = (
        f"evolve --closed-loop --worlds {' '.join([*s['worlds'], *flags])} on one {config['device']} "
        f"({config['created'][:10]}, the tree of commit {config['commit']}), population "
        f"{s['population']} x {len(config['cases'])} worlds x {s['duration']:g} s, "
        f"{'-'.join(map(str, gens))} generations seeded from {a.seeded_from}; each speed's best "
        f"genome (benchmarks/closed_loop_table.py)")
    if a.speeds:
        entries = [e for e in entries if any(abs(e.speed_cm_s - v) < 1e-6 for v in a.speeds)]
        if len(entries) != len(a.speeds):
            print(f"error: the run has no entry for some of {a.speeds}", file=sys.stderr)
            return 2
        new = {e.speed_cm_s for e in entries}
        kept = [e for e in old.entries if e.speed_cm_s not in new]
        source = (f"{source_without(old.source, new, [e.speed_cm_s for e in kept])}; "
                  f"{', '.join(f'{v:g}' for v in sorted(new))} cm/s: {source}")
        entries = sorted(kept + entries, key=lambda e: e.speed_cm_s)
    tables.write_json(tables.ParamTable(tuple(entries), source=source), a.out)
    for e in entries:
        print(e.speed_cm_s, round(e.extra["best_fitness"], 3), e.extra["check_fitness_c_mujoco"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
