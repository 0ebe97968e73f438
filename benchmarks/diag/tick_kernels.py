"""How many XLA kernels a control tick runs (diagnostic, NOTES 37 and 39): compiles a 1 s walk
segment of 8 robots on MJX-Warp (on a GPU if there is one, else Warp's CPU device) and counts
the fusions, dots and custom calls in the body of each loop with a known trip count (100: the
ticks; 2: a tick's physics steps when they are not fused), each by the part of the tick it
comes from (the named scopes of rollout.tick and rollout.mjx_advance: observation, metrics,
controller, pushes, physics; "mixed" when XLA fused ops of several parts into one kernel).
Off a GPU these are the CPU compiler's fusion decisions, an indication of the GPU's.

    python benchmarks/diag/tick_kernels.py [--fused] [--out counts.json]
"""
import argparse
import collections
import json
import pathlib
import re
import sys

import jax
import numpy as np

from mjx_cpg import cli, population, rollout, tables

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))
import records  # noqa: E402 (benchmarks/, the folder above)

KINDS = ("fusion", "dot", "custom-call")
PARTS = ("observation", "metrics", "controller", "pushes", "physics")


def computations(hlo: str) -> dict[str, list[str]]:
    """Instruction lines of every computation of an HLO module's text, keyed by its name."""
    comps, cur = {}, None
    for line in hlo.split("\n"):
        if line and not line.startswith(" ") and line.rstrip().endswith("{"):
            words = line.split()
            cur = (words[1] if words[0] == "ENTRY" else words[0]).lstrip("%")
            comps[cur] = []
        elif cur and line.startswith("  "):
            comps[cur].append(line)
    return comps


def loop_bodies(hlo: str, comps: dict[str, list[str]]) -> dict[str, list[str]]:
    """Instruction lines of every while body, keyed by its trip count."""
    loops = re.findall(r"body=%?([\w.\-]+).*?known_trip_count\":\{\"n\":\"(\d+)\"", hlo)
    return {n: comps[body] for body, n in loops}


def part_of(line: str, comps: dict[str, list[str]]) -> str:
    """The tick part(s) whose ops a kernel holds, read from the op names of its instructions."""
    called = re.search(r"calls=%?([\w.\-]+)", line)
    text = "\n".join([line] + comps.get(called.group(1), []) if called else [line])
    found = {p for name in re.findall(r'op_name="([^"]+)"', text) for p in PARTS
             if f"/{p}/" in name}
    return found.pop() if len(found) == 1 else ("mixed" if found else "other")


def count(hlo: str) -> dict[str, dict[str, dict[str, int]]]:
    """{trip count: {kind: {part: kernels}}} for every loop body of a compiled program."""
    comps = computations(hlo)
    out = {}
    for n, lines in loop_bodies(hlo, comps).items():
        c = collections.defaultdict(collections.Counter)
        for line in lines:
            m = re.search(r"\s(fusion|dot|custom-call)\(", line)
            if m:
                c[m.group(1)][part_of(line, comps)] += 1
        out[n] = {k: dict(c[k]) for k in KINDS}
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--fused", action="store_true", help="a tick's physics steps in one Warp call")
    p.add_argument("--out", help="also write the counts to this JSON file")
    a = p.parse_args(argv)
    if a.out:
        cli.writable_file(a.out, (".json",))
    ev = population.PopulationEvaluator(rollout.Scenario(duration=1.0), impl="warp",
                                        fused_steps=a.fused)
    genes = np.tile(np.asarray(tables.paper_table().entry(5.0).genes, np.float32), (8, 1))
    inds = ev.individuals(genes, 5.0)
    hlo = jax.jit(lambda i, d0, mx: ev._advance(i, None, d0, mx, 0, 8, 100)).lower(
        inds, ev._initial(8), ev._mx).compile().as_text()
    counts = count(hlo)
    for n, kinds in sorted(counts.items(), key=lambda kv: -int(kv[0])):
        print(f"loop of {n} iterations ({'fused' if a.fused else 'unfused'} steps, "
              f"{jax.devices()[0].platform}):")
        for k in KINDS:
            parts = ", ".join(f"{v} {part}" for part, v in sorted(kinds[k].items()))
            print(f"  {sum(kinds[k].values())} {k}: {parts}")
    if a.out:
        rec = records.record(population.device_name(), fused_steps=a.fused, loops=counts)
        pathlib.Path(a.out).write_text(json.dumps(rec, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(cli.run(main))
