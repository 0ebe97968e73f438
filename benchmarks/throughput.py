"""Throughput of one GA generation: robots walked for `duration` s, per engine and population size.

    python benchmarks/throughput.py --impls warp jax mujoco --populations 1000 4000 12000
    python benchmarks/throughput.py --impls warp --populations 12000 48000 --devices 1 2 4 8
    python benchmarks/throughput.py --impls warp --populations 12000 --feedback none all

Workload: the paper's 5 cm/s gait (Table VII) with every gene perturbed by Gaussian noise of 1 %
of its Table VI range (seeded), so every robot walks and makes and breaks contacts as a real
population does. Each row times one full evaluation (walk + fitness) after compiling it
separately (compile time is reported on its own, never inside a timing). `mujoco` is C MuJoCo on
every CPU core (`mujoco.batch`) with the same controller and metrics, the baseline a user would
otherwise pick; `--cpu-population` sets its (smaller) population, since its throughput does not
depend on population size once every thread is busy. `mujoco-physics` is C MuJoCo's physics
alone (`mujoco.rollout` on every core, controls precomputed, no metrics): an upper bound of C
MuJoCo for this work, since `mujoco` pays a jax controller and metrics call every control tick.
`--feedback` times each row once per controller setting (none = open loop, all = the paper's
five feedback controllers, reading the IMU and FSRs every tick), the cost of the closed loop.
`--warp-variants` times each MJX-Warp row once per way of running the physics step (issue 22,
item 6): `fused` / `unfused` (a tick's physics steps in one Warp call or one call each,
physics_steps.py), `unroll=N` (ticks per iteration of the walk's scan loop), `unpacked` (the
model's fields an FFI buffer each in every Warp call, as MJX passes them) and MJX-Warp
options (`graph_mode=WARP_STAGED`, `deterministic=ALL`), joined by "+"; each row reports how far
its fitnesses are from the first variant's at that size.

Writes benchmarks/results/throughput-<device>-<date>.json (device, date, commit, command, rows),
the same rows as a markdown table (.md, also printed) and a plot (.png), after every row.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import platform
import resource
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

import records  # benchmarks/ is the script's folder
from mjx_cpg import feedback, fitness, physics_steps, plots, population, rollout, tables
from mjx_cpg import markdown as md  # this module has its own markdown()

RESULTS = pathlib.Path(__file__).resolve().parent / "results"


def workload(pop: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    base = np.asarray(tables.paper_table().entry(5.0).genes)
    noise = rng.normal(size=(pop, base.size)) * 0.01 * (tables.GENE_HIGH - tables.GENE_LOW)
    genes = np.clip(base + noise, tables.GENE_LOW, tables.GENE_HIGH)
    genes[0] = base  # individual 0 is the paper's gait itself: a cross-engine check
    return genes.astype(np.float32)


def warp_mempool_peak(devices) -> int | None:
    """Warp's own high-water mark on the busiest CUDA device: MuJoCo-Warp's scratch arrays come
    from Warp's memory pool, not XLA's allocator, so XLA's figure alone would miss them. None
    off CUDA, or where the device has no memory pool (Warp then allocates outside any pool)."""
    if not devices or devices[0].platform != "gpu":
        return None
    import warp as wp
    try:
        return max(wp.get_mempool_used_mem_high(f"cuda:{d.local_hardware_id}") for d in devices)
    except RuntimeError:  # "does not support memory pools"
        return None


def peak_memory(impl: str, devices, warp_pool: int | None = None) -> int | None:
    """Process-wide peaks (rows run smallest population first): C MuJoCo the process's peak RSS;
    MJX XLA's peak bytes on the busiest device used, plus `warp_pool` (warp_mempool_peak)."""
    if impl == "mujoco":
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    peaks = [(d.memory_stats() or {}).get("peak_bytes_in_use") for d in devices]
    return None if None in peaks else max(peaks) + (warp_pool or 0)


def run_row(impl: str, pop: int, duration: float, threads: int | None, repeats: int,
            n_devices: int | None = None, switches: str = "none", variant: str = "default",
            fitness_out: dict | None = None) -> dict:
    """One timed row; MJX rows spread the population over the first `n_devices` devices;
    `switches`: the feedback controllers that run (feedback.Switches.parse); `variant`: how
    MJX-Warp runs the step (records.evaluator_variant). `fitness_out`: {(impl, population,
    switches, n_devices): fitness of the first variant timed}, filled and compared against."""
    scenario = rollout.Scenario(duration=duration, feedback=feedback.Switches.parse(switches))
    devices = jax.devices()[:n_devices] if impl != "mujoco" else []
    variant_kw = records.evaluator_variant(variant) if impl == "warp" else {}
    ev = population.PopulationEvaluator(scenario, impl=impl, threads=threads, devices=devices,
                                        **variant_kw)
    genes = workload(pop)
    t0 = time.perf_counter()
    ev.evaluate(genes, 5.0)  # compiles (MJX) or warms up (C): not timed as a generation
    first = time.perf_counter() - t0
    compile_s = ev.compile_s
    times, graphs = [], physics_steps.warp_graph_count()
    for _ in range(repeats):
        t0 = time.perf_counter()
        r = ev.evaluate(genes, 5.0)
        times.append(time.perf_counter() - t0)
    sec = min(times)
    steps = pop * round(duration / ev.model.opt.timestep)
    v0 = float(100 * (r.metrics.last_pos[0, 0] - r.metrics.start_pos[0, 0]) / duration)
    pool = warp_mempool_peak(ev.devices) if impl == "warp" else None
    fit = np.asarray(r.fitness)
    first_fit = (fit if fitness_out is None
                 else fitness_out.setdefault((impl, pop, switches, n_devices), fit))
    return {
        "backend": {"warp": "mjx-warp", "jax": "mjx-jax", "mujoco": "mujoco-c"}[impl],
        "feedback": ",".join(scenario.feedback.names()) or "none",
        "variant": variant if impl == "warp" else "default",
        "fused_steps": ev.fused_steps,
        "max_fitness_diff_vs_first_variant": float(np.max(np.abs(fit - first_fit))),
        "population": pop,
        "duration_s": duration,
        "seconds_per_generation": sec,
        "robot_seconds_per_second": pop * duration / sec,
        "steps_per_second": steps / sec,
        "peak_memory_bytes": peak_memory(impl, ev.devices, pool),
        "warp_mempool_peak_bytes": pool,
        "devices": len(ev.devices) or None,
        "compile_s": compile_s if impl != "mujoco" else 0.0,
        "first_call_s": first,
        "repeat_s": times,
        # Warp captures a graph for each new set of buffer addresses: > 0 means the timed
        # repeats paid captures
        "warp_graphs_captured_in_repeats": physics_steps.warp_graph_count() - graphs,
        "threads": ev.threads if impl == "mujoco" else None,
        "chunk": ev.chunk_used if impl != "mujoco" else None,
        "paper_gait_velocity_cm_s": v0,
        "accepted_fraction": float(np.mean(np.asarray(r.reason) == 0)),
        "fell_fraction": float(np.mean(np.asarray(r.reason) == fitness.REASONS.index("fell"))),
        "mean_fitness": float(np.mean(np.asarray(r.fitness))),
    }


def c_physics_row(pop: int, duration: float, threads: int, repeats: int) -> dict:
    """C MuJoCo physics alone, as fast as it goes: the population's open-loop controls computed
    first (the package's controller, vmapped over robots and scanned over ticks: the CPG does not
    read the robot), then every robot stepped by `mujoco.rollout` on `threads` threads, in groups
    of 8 robots per thread (trajectory memory); no metrics, no fitness. An upper bound of what C
    MuJoCo could do for this work, against `mujoco`'s tick-by-tick walk with metrics."""
    import mujoco
    from mujoco import rollout as c_rollout

    from mjx_cpg import controller, robot

    scenario = rollout.Scenario(duration=duration)
    m = robot.load_model(lean=True)
    idx = robot.RobotIndex.resolve(m)
    n_sub = scenario.n_substeps(m)
    d = robot.stand_data(m, idx)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state0, spec)
    k_f, xi = tables.kf_xi_for_speed(5.0)

    @jax.jit
    def controls(genes):  # (n, 10) -> (n, ticks, nu)
        inds = controller.Individual.build(genes, xi, k_f)
        return jax.vmap(lambda ind: rollout.open_loop_controls(ind, idx, scenario))(inds)

    genes = workload(pop)
    group = 8 * threads
    datas = [mujoco.MjData(m) for _ in range(threads)]

    def generation():
        """Walk every group; returns robot 0's final torso x (state: time, then qpos)."""
        for i in range(0, pop, group):
            ctrl = np.repeat(np.asarray(controls(genes[i:i + group]), np.float64), n_sub, axis=1)
            state, _ = runner.rollout(m, datas, np.tile(state0, (len(ctrl), 1)), ctrl)
            if i == 0:
                x0 = state[0, -1, 1]
        return x0

    with c_rollout.Rollout(nthread=threads) as runner:
        t0 = time.perf_counter()
        generation()  # compiles the controls (each group size once), warms up
        first = time.perf_counter() - t0
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            x0 = generation()
            times.append(time.perf_counter() - t0)
    sec = min(times)
    return {
        "backend": "mujoco-c-physics", "feedback": "none", "population": pop,
        "duration_s": duration,
        "seconds_per_generation": sec, "robot_seconds_per_second": pop * duration / sec,
        "steps_per_second": pop * round(duration / m.opt.timestep) / sec,
        "peak_memory_bytes": peak_memory("mujoco", []), "devices": None, "compile_s": 0.0,
        "first_call_s": first, "threads": threads, "chunk": group,
        "paper_gait_velocity_cm_s": float(100 * (x0 - state0[1]) / duration),
        "accepted_fraction": None, "fell_fraction": None, "mean_fitness": None,
    }


def markdown(rows: list[dict]) -> str:
    """The rows as a markdown table. `chunk`: robots per vmapped walk (MJX; mujoco-physics:
    robots per rollout call); an MJX chunk below the population means the device ran out of
    memory and the population was walked in parts."""
    header = ["backend", "feedback", "variant", "devices", "population", "duration (s)",
              "s / generation", "robot-s / s", "steps / s", "peak memory (GB)", "compile (s)",
              "threads", "chunk", "paper gait (cm/s)", "fitness diff vs first variant"]
    return md.table(header, [[
        r["backend"], r.get("feedback", "none"), r.get("variant", "default"),
        r.get("devices") or "", r["population"],
        f"{r['duration_s']:g}", f"{r['seconds_per_generation']:.2f}",
        f"{r['robot_seconds_per_second']:,.0f}", f"{r['steps_per_second']:,.0f}",
        "" if r["peak_memory_bytes"] is None else f"{r['peak_memory_bytes'] / 1e9:.2f}",
        f"{r['compile_s']:.1f}", r["threads"] or "", r.get("chunk") or "",
        f"{r['paper_gait_velocity_cm_s']:.3f}",
        "" if r.get("max_fitness_diff_vs_first_variant") is None
        else f"{r['max_fitness_diff_vs_first_variant']:.2g}"] for r in rows])


def write_results(out: pathlib.Path, stem: str, record: dict) -> None:
    """out/<stem>.json (the record), out/<stem>.md (its rows as a markdown table) and
    out/<stem>.png (robot-seconds per second against population)."""
    records.write(out, stem, record)
    plots.plot_throughput(record["rows"], f"{record['device']}, {record['date']}, commit "
                          f"{record['commit']}", out / f"{stem}.png")
    (out / f"{stem}.md").write_text(f"{record['device']}, {record['date']}, commit "
                                    f"{record['commit']}\n\n`{record['command']}`\n\n"
                                    f"{markdown(record['rows'])}\n")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--impls", nargs="+", choices=population.IMPLS + ("mujoco-physics",),
                   default=[population.default_impl(), "mujoco"],
                   help="engines to time (default: this machine's MJX default, then C MuJoCo); "
                        "mujoco-physics: C MuJoCo's physics alone with precomputed controls "
                        "(mujoco.rollout, no metrics), an upper bound of C MuJoCo")
    p.add_argument("--populations", nargs="+", type=int, default=[1000, 4000, 12000],
                   help="population sizes for the MJX engines (default 1000 4000 12000)")
    p.add_argument("--cpu-population", type=int, default=None,
                   help="population for C MuJoCo (default 64 per thread)")
    p.add_argument("--duration", type=float, default=30.0, help="simulated seconds (default 30)")
    p.add_argument("--threads", type=int, default=None, help="C MuJoCo threads (default: all cores)")
    p.add_argument("--devices", nargs="+", type=int, default=[None], metavar="N",
                   help="MJX rows on the first N devices, for each N given (e.g. 1 2 4 8 for a "
                        "scaling table; default: all devices jax sees)")
    p.add_argument("--feedback", nargs="+", default=["none"], metavar="LIST",
                   help="time every MJX and C MuJoCo row once per feedback setting: none (open "
                        "loop, default), all, or a comma-separated list of "
                        + ", ".join(feedback.CONTROLLERS))
    p.add_argument("--warp-variants", nargs="+", default=["default"], metavar="VARIANT",
                   help="time every MJX-Warp row once per variant: default (the package's), "
                        "fused or unfused (a tick's physics steps in one Warp call, or one "
                        "call per step), unroll=N (ticks per iteration of the walk's scan "
                        "loop), unpacked (the model's fields an FFI buffer each in every "
                        "Warp call, as MJX passes them), MJX-Warp options such as "
                        "graph_mode=WARP_STAGED or "
                        "deterministic=ALL; join several with +, e.g. fused+deterministic=ALL")
    p.add_argument("--repeats", type=int, default=1, help="timed evaluations per row (best kept)")
    p.add_argument("--out", type=pathlib.Path, default=RESULTS, help="folder for the JSON and .md")
    args = p.parse_args()
    if (args.duration <= 0 or min(args.populations) < 1 or args.repeats < 1
            or (args.cpu_population is not None and args.cpu_population < 1)):
        p.error("duration, populations, --cpu-population and repeats must be positive")
    if any(n is not None and not 1 <= n <= jax.device_count() for n in args.devices):
        p.error(f"--devices must be within 1..{jax.device_count()} (the devices jax sees)")
    for f in args.feedback:
        try:
            feedback.Switches.parse(f)
        except ValueError as e:
            p.error(f"--feedback: {e}")
    for v in args.warp_variants:
        try:
            records.evaluator_variant(v)
        except (ValueError, KeyError, ImportError) as e:
            p.error(f"--warp-variants {v}: {e}")
    threads = args.threads or os.cpu_count()
    rows, fits = [], {}
    record = records.record(population.device_name(), host_cpus=os.cpu_count(),
                            platform=platform.platform(), jax=jax.__version__, rows=rows)
    stem = records.stem("throughput", record)
    for impl in args.impls:
        on_cpu = impl.startswith("mujoco")
        pops = [args.cpu_population or 64 * threads] if on_cpu else args.populations
        for n in [None] if on_cpu else args.devices:
            for pop in pops:
                for fb in ["none"] if impl == "mujoco-physics" else args.feedback:
                    for v in args.warp_variants if impl == "warp" else ["default"]:
                        print(f"{impl}: {pop} robots x {args.duration:g} s on "
                              f"{n or jax.device_count()} device(s), feedback {fb}, {v} ...",
                              file=sys.stderr, flush=True)
                        rows.append(c_physics_row(pop, args.duration, threads, args.repeats)
                                    if impl == "mujoco-physics"
                                    else run_row(impl, pop, args.duration, threads,
                                                 args.repeats, n, fb, v, fits))
                        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
                        write_results(args.out, stem, record)  # a killed run keeps its rows
    print(markdown(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
