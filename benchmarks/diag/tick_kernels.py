"""How many XLA kernels a control tick runs (diagnostic, NOTES 37): compiles a 1 s walk segment
of 8 robots on MJX-Warp (Warp's CPU device off a GPU) and counts the fusions, dots and
custom calls in the body of each loop with a known trip count (100: the ticks; 2: a tick's
physics steps when they are not fused). The CPU's fusion decisions, so an indication of the
GPU's, not a count of it.

    python benchmarks/diag/tick_kernels.py [--fused]
"""
import collections
import re
import sys

import jax
import numpy as np

from mjx_cpg import population, rollout, tables

KINDS = ("fusion", "dot", "custom-call")


def loop_bodies(hlo: str) -> dict[str, list[str]]:
    """Instruction lines of every while body, keyed by its trip count."""
    comps, cur = {}, None
    for line in hlo.split("\n"):
        if line and not line.startswith(" ") and line.rstrip().endswith("{"):
            cur = line.split()[0]
            comps[cur] = []
        elif cur and line.startswith("  "):
            comps[cur].append(line)
    loops = re.findall(r"body=(%[\w.]+).*?known_trip_count\":\{\"n\":\"(\d+)\"", hlo)
    return {n: comps[body] for body, n in loops}


def main() -> None:
    fused = "--fused" in sys.argv[1:]
    ev = population.PopulationEvaluator(rollout.Scenario(duration=1.0), impl="warp",
                                        fused_steps=fused)
    genes = np.tile(np.asarray(tables.paper_table().entry(5.0).genes, np.float32), (8, 1))
    inds = ev.individuals(genes, 5.0)
    hlo = jax.jit(lambda i, d0: ev._advance(i, None, d0, 0, 8, 100)).lower(
        inds, ev._initial(8)).compile().as_text()
    for n, lines in sorted(loop_bodies(hlo).items(), key=lambda kv: -int(kv[0])):
        c = collections.Counter(m.group(1) for m in (re.search(r"\s(fusion|dot|custom-call)\(", l)
                                                     for l in lines) if m)
        print(f"loop of {n} iterations ({'fused' if fused else 'unfused'} steps): "
              + ", ".join(f"{c[k]} {k}" for k in KINDS))


if __name__ == "__main__":
    main()
