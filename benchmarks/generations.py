"""Real GA generations: how long one generation's walk takes when most robots fall.

    python benchmarks/generations.py --runs 1 4 16 50 --uncompacted-runs 1 4
    python benchmarks/generations.py --late runs/<evolve run folder> --runs 1 4

Workloads, at 7 cm/s (Table IV's K_f and xi), `--population` robots per GA run:
* `first`: random Table VI populations, a first generation (one seed per run);
* `late`: the population of the newest checkpoint of an evolve run folder (`--late`), the
  same for every run (a late generation: most robots still fall, fewer than at first).
Each row walks R runs' populations together in one batched call, with survivor compaction
(`--segment`, default 1 s) and, for R in `--uncompacted-runs`, without. A row's walk is timed
once; its compile time is measured and reported apart (`compile_s`, outside `walk_s`).
`--check N` first walks N robots of the first workload whole, compacted, and whole in the
reverse order, and reports how far the compacted and the reordered walks score from the whole
walk: the second is the tolerance batch composition alone causes.

Writes benchmarks/results/generations-<device>-<date>.json after every row.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

import jax
import numpy as np

import records  # benchmarks/ is the script's folder
from mjx_cpg import cli, fitness, markdown, physics_steps, population, rollout, tables

RESULTS = pathlib.Path(__file__).resolve().parent / "results"
SPEED = 7.0


def first_generation(pop: int, runs: int) -> np.ndarray:
    """(runs * pop, 10) genes drawn uniformly from Table VI, one seed per run."""
    return np.concatenate([np.random.default_rng(r).uniform(
        tables.GENE_LOW, tables.GENE_HIGH, (pop, len(tables.GENE_LOW))) for r in range(runs)]
    ).astype(np.float32)


def late_generation(folder: pathlib.Path, pop: int, runs: int) -> np.ndarray:
    """The newest checkpointed population of an evolve run folder's first GA run, tiled."""
    import orbax.checkpoint as ocp

    path = sorted(p for p in (folder / "checkpoints").iterdir() if p.is_dir())[0]
    mgr = ocp.CheckpointManager(path.absolute())
    state = mgr.restore(mgr.latest_step(), args=ocp.args.StandardRestore())
    genes = np.asarray(state["population"], np.float32)
    if len(genes) != pop:
        raise SystemExit(f"--late: its population is {len(genes)}, not --population {pop}")
    return np.tile(genes, (runs, 1))


def walk_row(ev, genes, compaction, label: str, runs: int) -> dict:
    inds = ev.individuals(genes, SPEED)
    if ev.impl == "mujoco":  # its jitted controller compiles in the first walk, untracked
        ev.walk(inds, compaction)
    graphs, t0 = physics_steps.warp_graph_count(), time.perf_counter()
    m, _ = ev.walk(inds, compaction)
    seconds = time.perf_counter() - t0
    walk_s = seconds - ev.compile_s
    code = np.asarray(fitness.score(m, SPEED, ev.scenario.duration)[1])
    return {"workload": label, "runs": runs, "robots": len(genes),
            "compaction_segment_s": compaction.segment_s if compaction else None,
            "walk_s": walk_s, "compile_s": ev.compile_s,
            "walk_s_per_run": walk_s / runs,
            "simulated_fraction": ev.simulated_fraction,
            "robot_seconds_per_second": len(genes) * ev.scenario.duration / walk_s,
            "fell_fraction": float((code == 2).mean()), "chunk": ev.chunk_used,
            # where a compacted walk's time goes, segment by segment (PopulationEvaluator)
            "segments_call_s": sum(s["call_s"] for s in ev.segments),
            "segments_host_s": sum(s["host_s"] for s in ev.segments),
            # Warp captures a graph for each new set of buffer addresses: > 0 in a timed walk
            # means captures were paid inside it
            "warp_graphs_captured": physics_steps.warp_graph_count() - graphs,
            "warp_graphs_fullest_cache": max(physics_steps.warp_graph_counts(), default=0),
            "segments": ev.segments}


def differences(a, b) -> dict:
    """How far two walks of the same robots score apart."""
    fa, fb = np.asarray(a.fitness), np.asarray(b.fitness)
    ra, rb = np.asarray(a.reason), np.asarray(b.reason)
    ta, tb = np.asarray(a.metrics.fall_time), np.asarray(b.metrics.fall_time)
    ok = (ra == 0) & (rb == 0)
    fell = np.isfinite(ta) & np.isfinite(tb)
    dt = np.abs(ta[fell] - tb[fell])
    return {"accepted_both": int(ok.sum()), "accepted_either": int(((ra == 0) | (rb == 0)).sum()),
            "max_abs_fitness_diff_accepted": float(np.abs(fa - fb)[ok].max()) if ok.any() else None,
            "floor_agrees": float(((fa == fitness.FLOOR) == (fb == fitness.FLOOR)).mean()),
            "reason_agrees": float((ra == rb).mean()),
            "fell_both": int(fell.sum()),
            "max_abs_fall_time_diff_s": float(dt.max()) if fell.any() else None,
            "fall_time_equal_fraction": float((dt == 0).mean()) if fell.any() else None}


def check(ev, n: int, compaction) -> dict:
    """Scores of n robots walked whole, compacted, and whole in the reverse order: the
    compacted walk's differences beside those a change of batch composition alone causes."""
    genes = first_generation(n, 1)
    plain = ev.evaluate(genes, SPEED)
    comp = ev.evaluate(genes, SPEED, compaction=compaction)
    simulated = ev.simulated_fraction
    rev = ev.evaluate(genes[::-1], SPEED)
    rev = jax.tree.map(lambda x: np.asarray(x)[::-1], rev)
    return {"robots": n, "simulated_fraction": simulated,
            "compacted": differences(plain, comp), "reordered": differences(plain, rev)}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--population", type=int, default=12000,
                   help="robots per GA run (default 12000)")
    p.add_argument("--duration", type=float, default=30.0, help="simulated seconds (default 30)")
    p.add_argument("--runs", type=int, nargs="+", default=[1, 4, 16, 50],
                   help="GA runs walked together, one row each")
    p.add_argument("--uncompacted-runs", type=int, nargs="*", default=[1, 4],
                   help="of those, the rows also walked without compaction")
    p.add_argument("--segment", type=float, default=1.0, help="compaction segment, s (default 1)")
    p.add_argument("--late", type=pathlib.Path, help="evolve run folder: also its late "
                                                     "generation")
    p.add_argument("--check", type=int, default=0, metavar="N",
                   help="first compare scores of N robots walked whole, compacted and reordered")
    p.add_argument("--impl", default=None, help="warp (default on a GPU), jax or mujoco")
    p.add_argument("--variant", default="default",
                   help="how MJX-Warp runs the step: default, or items joined by +: fused, "
                        "unfused, unroll=N, donate (segments hand their buffers on), "
                        "unpacked (the model's fields an FFI buffer each, as MJX passes them), "
                        "MJX-Warp options such as deterministic=ALL")
    p.add_argument("--out", type=pathlib.Path, default=RESULTS,
                   help="folder for the JSON record and its .md table (default "
                        "benchmarks/results/)")
    args = p.parse_args(argv)
    records.positive(p, duration=args.duration, segment=args.segment)
    if args.population < 4 or min(args.runs) < 1 or args.check < 0:
        p.error("--population must be at least 4, --runs at least 1, --check 0 or more")
    records.out_folder(args.out)
    try:
        variant = records.evaluator_variant(args.variant)
    except (ValueError, KeyError, ImportError) as e:
        p.error(f"--variant: {e}")
    ev = population.PopulationEvaluator(rollout.Scenario(duration=args.duration), impl=args.impl,
                                        **variant)
    compaction = population.Compaction(segment_s=args.segment)
    rec = records.record(population.device_name(), impl=ev.impl, variant=args.variant,
                         fused_steps=ev.fused_steps, population=args.population,
                         duration_s=args.duration, speed_cm_s=SPEED, rows=[])
    name = records.stem("generations", rec)
    if args.check:
        rec["check"] = check(ev, args.check, compaction)
        print(rec["check"], file=sys.stderr, flush=True)
        records.write(args.out, name, rec)
    loads = [("first", lambda r: first_generation(args.population, r))]
    if args.late:
        loads.append(("late", lambda r: late_generation(args.late, args.population, r)))
    for label, make in loads:
        for runs in args.runs:
            genes = make(runs)
            for comp in ([compaction, None] if runs in args.uncompacted_runs else [compaction]):
                rec["rows"].append(walk_row(ev, genes, comp, label, runs))
                print(rec["rows"][-1], file=sys.stderr, flush=True)
                records.write(args.out, name, rec)
    text = markdown.table(
        ["workload", "runs", "robots", "compaction", "walk s", "s per run", "simulated",
         "robot-s / s", "compile s", "segments: calls s", "host s", "graphs captured"],
        [[r["workload"], r["runs"], f"{r['robots']:,}",
          "off" if r["compaction_segment_s"] is None else f"{r['compaction_segment_s']} s",
          f"{r['walk_s']:.2f}", f"{r['walk_s_per_run']:.2f}", f"{r['simulated_fraction']:.3f}",
          f"{r['robot_seconds_per_second']:,.0f}", f"{r['compile_s']:.1f}",
          f"{r['segments_call_s']:.2f}", f"{r['segments_host_s']:.2f}",
          r["warp_graphs_captured"]] for r in rec["rows"]])
    print(text)
    (args.out / f"{name}.md").write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(cli.run(main))
