"""Where a generation's time goes: the full walk (CPG + joint mapping + physics + sensors + metrics
+ fitness) against physics alone (the same number of MJX steps, constant controls), per engine;
the full walk with the full model (lean=False: its IMU, cameras and lights, as before
2026-12-14, and its body-ground contact pairs), which gives the same walks with more work; and on
MJX-Warp, the full walk with MuJoCo-Warp's default block sizes instead of
population.WARP_BLOCK_DIM; and the full walk with every feedback controller on (the closed loop:
IMU and FSRs read every tick).

    python benchmarks/profile_generation.py --impls warp --population 12000 --duration 5

Each variant (--variants picks them) is compiled first and then timed (best of --repeats); the
difference between the "full walk" and "physics only" rows is what the controller and the
running metrics cost. Prints JSON lines and a markdown table; `--out DIR` also writes them as
profile-<device>-<date>.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib
import sys
import time

import jax
import jax.numpy as jnp

from mjx_cpg import cli, feedback, markdown, population, rollout
import records  # benchmarks/ is the script's folder
from throughput import workload


def physics_only(ev: population.PopulationEvaluator, pop: int, n_steps: int):
    """A jitted function walking `pop` robots `n_steps` physics steps at their stand controls,
    each robot's controls offset a little so the worlds differ (as a population's do); in the
    evaluator's chunks, the last one padded, as the walk does."""
    mjx = ev._mjx
    chunk = min(ev.chunk or pop, pop)
    n_chunks = -(-pop // chunk)
    d0 = ev.initial_data(chunk)
    offsets = jnp.linspace(-0.02, 0.02, n_chunks * chunk).reshape(n_chunks, chunk)

    def one(off):
        d = d0.replace(ctrl=d0.ctrl + off)
        d = jax.lax.fori_loop(0, n_steps, lambda _, d: mjx.step(ev._mx, d), d)
        return d.qpos[2]

    return jax.jit(lambda o: jax.lax.map(jax.vmap(one), o)), offsets


def timed(fn, *args, repeats: int) -> tuple[float, float]:
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return first, best


VARIANTS = {  # --variants key -> (row label, PopulationEvaluator arguments)
    "full-model": ("full walk, full model", {"lean": False}),
    "walk": ("full walk", {}),
    "default-blocks": ("full walk, MuJoCo-Warp's block sizes", {"block_dim": {}}),  # warp only
    "closed-loop": ("full walk, every feedback controller on", {"scenario": "all"}),
    "physics": ("physics only", {}),
}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--impls", nargs="+", choices=("warp", "jax"),
                   default=[population.default_impl()],
                   help="MJX engines to profile (default: the best here)")
    p.add_argument("--population", type=int, default=12000, help="robots (default 12000)")
    p.add_argument("--duration", type=float, default=5.0, help="simulated seconds (default 5)")
    p.add_argument("--repeats", type=int, default=2,
                   help="timed calls per row, best kept (default 2)")
    p.add_argument("--variants", nargs="+", choices=VARIANTS, default=list(VARIANTS),
                   help="rows to time (default: all; default-blocks on warp only)")
    p.add_argument("--out", type=pathlib.Path, default=None,
                   help="folder for the JSON record (default: none written)")
    args = p.parse_args(argv)
    records.positive(p, population=args.population, duration=args.duration,
                     repeats=args.repeats)
    if args.out:
        records.out_folder(args.out)
    rows = []
    genes = workload(args.population)
    scenario = rollout.Scenario(duration=args.duration)
    for impl in args.impls:
        timings, evaluators = [], {}  # "walk" and "physics" share one evaluator
        for key in args.variants:
            if key == "default-blocks" and impl != "warp":
                continue
            label, kwargs = VARIANTS[key]
            kw = dict(kwargs)
            sc = dataclasses.replace(scenario, feedback=feedback.Switches.parse(
                kw.pop("scenario", "none")))
            ev = evaluators.get(repr(kwargs)) or population.PopulationEvaluator(
                sc, impl=impl, **kw)
            evaluators[repr(kwargs)] = ev
            n_steps = scenario.n_ticks() * ev.n_substeps
            if key == "physics":
                fn, offsets = physics_only(ev, args.population, n_steps)
                timings.append((label, *timed(fn, offsets, repeats=args.repeats)))
                continue
            inds = ev.individuals(genes, 5.0)
            timings.append((label, *timed(lambda: ev.walk(inds)[0].fall_time,
                                          repeats=args.repeats)))
        for variant, first_s, sec in timings:
            rows.append({"impl": impl, "variant": variant, "population": args.population,
                         "duration_s": args.duration, "seconds": sec,
                         "first_call_s": first_s,
                         "steps_per_second": args.population * n_steps / sec,
                         "robot_seconds_per_second": args.population * args.duration / sec})
            print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    print(markdown.table(
        ["impl", "variant", "population", "sim s", "seconds", "robot-s / s", "steps / s"],
        [[r["impl"], r["variant"], r["population"], f"{r['duration_s']:g}", f"{r['seconds']:.2f}",
          f"{r['robot_seconds_per_second']:,.0f}", f"{r['steps_per_second']:,.0f}"]
         for r in rows]))
    if args.out:
        record = records.record(population.device_name(), rows=rows)
        records.write(args.out, records.stem("profile", record), record)
    return 0


if __name__ == "__main__":
    sys.exit(cli.run(main))
