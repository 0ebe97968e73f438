"""Open-loop baselines the feedback must beat, per gait, each sweep one batched walk:
the steepest ascent and descent walked for 30 s without a fall (slopes in 1-degree steps), the
smallest head push at the paper's event that makes the gait fall, per azimuth, and how far it
gets on the paper's workspace.

    python benchmarks/open_loop_baselines.py --tables paper runs/v5/table.json --speed 5

Writes benchmarks/results/open-loop-baselines-<device>-<date>.json (records.py) and prints a
summary.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import numpy as np

import records  # benchmarks/ is the script's folder
from mjx_cpg import cli, controller, metrics, population, rollout, tables, world

RESULTS = pathlib.Path(__file__).resolve().parent / "results"


def slope_sweep(entry, slopes, duration, impl):
    genes = np.tile(np.asarray(entry.genes, np.float32), (len(slopes), 1))
    inds = controller.Individual.build(genes, entry.xi, entry.K_f,
                                       slope_deg=np.asarray(slopes, np.float32))
    ev = population.PopulationEvaluator(rollout.Scenario(duration=duration), impl=impl)
    q = metrics.derived(ev.evaluate(inds, entry.speed_cm_s).metrics, duration)
    fell = np.asarray(q["fell"])
    ok = [float(s) for s, f in zip(slopes, fell) if not f]

    def steepest(sign):  # the steepest slope of that sign reached without a fall on the way
        best = 0.0
        for s in sorted((s for s in slopes if s * sign >= 0), key=abs):
            if s not in ok:
                break
            best = s
        return best

    return {"slopes_deg": [float(s) for s in slopes], "fell": fell.tolist(),
            "velocity_cm_s": np.asarray(q["velocity_cm_s"]).tolist(),
            "steepest_ascent_deg": steepest(1), "steepest_descent_deg": steepest(-1)}


def push_sweep(entry, forces, azimuths, impl, duration=0.1, after=10.0, survive=5.0):
    cases = [(f, a) for a in azimuths for f in forces]
    n = len(cases)
    push = world.Push(force_n=np.array([[f] for f, _ in cases], np.float32),
                      duration_s=np.full((n, 1), duration, np.float32),
                      azimuth_deg=np.array([[a] for _, a in cases], np.float32),
                      start_s=np.full((n, 1), after, np.float32),
                      rectangular=np.zeros((n, 1), np.float32),
                      at_support=np.ones((n, 1), np.float32))
    genes = np.tile(np.asarray(entry.genes, np.float32), (n, 1))
    inds = controller.Individual.build(genes, entry.xi, entry.K_f, push=push)
    sc = rollout.Scenario(duration=after + world.support_wait_s(entry.K_f) + survive)
    acc = population.PopulationEvaluator(sc, impl=impl).evaluate(inds, entry.speed_cm_s).metrics
    fell = np.isfinite(np.asarray(acc.fall_time))
    impulse = np.asarray(acc.push_impulse)[:, 0]
    out = {}
    for a in azimuths:
        idx = [i for i, (_, aa) in enumerate(cases) if aa == a]
        falls = [i for i in idx if fell[i]]
        out[f"{a:g}"] = ({"smallest_falling_force_n": cases[falls[0]][0],
                          "impulse_Ns": float(impulse[falls[0]])} if falls else None)
    return {"forces_n": list(forces), "push_duration_s": duration, "profile": "half-sine",
            "event": f"left single support, right foot highest, first after {after:g} s",
            "onset_s": float(np.asarray(acc.push_onset)[0, 0]), "by_azimuth": out}


def workspace(entry, duration, impl):
    ind = controller.Individual.build(np.asarray(entry.genes, np.float32)[None], entry.xi,
                                      entry.K_f)
    ev = population.PopulationEvaluator(rollout.Scenario(duration=duration, terrain="workspace"),
                                        impl=impl)
    q = metrics.summary(jax_first(ev.evaluate(ind, entry.speed_cm_s).metrics), duration)
    return {"duration_s": duration, "fell": q["fell"], "fall_time_s": q["fall_time_s"],
            "farthest_x_m": q["farthest_x_m"], "finish_x_m": world.WORKSPACE.finish_x,
            "crossed": world.WORKSPACE.crossed(q["farthest_x_m"])}


def jax_first(tree):
    import jax

    return jax.tree.map(lambda a: a[0], tree)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tables", nargs="+", default=["paper"],
                   help="parameter tables (.json/.csv files, run folders' table.json, 'paper')")
    p.add_argument("--speed", type=float, default=5.0, help="the table entry, cm/s (default 5)")
    p.add_argument("--impl", default="mujoco", choices=population.IMPLS,
                   help="engine (default mujoco: C MuJoCo)")
    p.add_argument("--slope-duration", type=float, default=30.0,
                   help="seconds a slope walk must stay up (default 30)")
    p.add_argument("--workspace-duration", type=float, default=60.0,
                   help="seconds of the workspace walk (default 60)")
    p.add_argument("--out", type=pathlib.Path, default=RESULTS, help=records.OUT_HELP)
    args = p.parse_args(argv)
    records.positive(p, slope_duration=args.slope_duration,
                     workspace_duration=args.workspace_duration)
    entries = [(name, tables.load_table(name).entry(args.speed))  # a bad table: before any walk
               for name in args.tables]
    records.out_folder(args.out)
    rows = []
    for name, entry in entries:
        print(f"{name}: slopes ...", file=sys.stderr, flush=True)
        slopes = slope_sweep(entry, np.arange(-20.0, 21.0, 1.0), args.slope_duration, args.impl)
        print(f"{name}: pushes ...", file=sys.stderr, flush=True)
        pushes = push_sweep(entry, np.arange(5.0, 62.5, 2.5), (0.0, 90.0, 180.0, 270.0),
                            args.impl)
        print(f"{name}: workspace ...", file=sys.stderr, flush=True)
        ws = workspace(entry, args.workspace_duration, args.impl)
        rows.append({"table": name, "speed_cm_s": args.speed, "slopes": slopes,
                     "pushes": pushes, "workspace": ws})
        print(f"{name}: steepest ascent {slopes['steepest_ascent_deg']:+g} deg, descent "
              f"{slopes['steepest_descent_deg']:+g} deg; smallest falling push "
              + ", ".join(f"az {a}: " + (f"{v['smallest_falling_force_n']:g} N "
                                         f"({v['impulse_Ns']:.2f} N s)" if v else "none")
                          for a, v in pushes["by_azimuth"].items())
              + f"; workspace: farthest x {ws['farthest_x_m']:.2f} of {ws['finish_x_m']:.2f} m, "
              f"{'crossed' if ws['crossed'] else 'not crossed'}"
              + (f", fell at {ws['fall_time_s']:.1f} s" if ws["fell"] else ""))
    rec = records.record(population.device_name(), impl=args.impl, rows=rows)
    records.write(args.out, records.stem("open-loop-baselines", rec), rec)
    return 0


if __name__ == "__main__":
    sys.exit(cli.run(main))
