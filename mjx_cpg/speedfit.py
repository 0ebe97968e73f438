"""Gaits for any speed in range: each gene a smooth function of the walking speed.

    python -m mjx_cpg.speedfit RUN_DIR [RUN_DIR ...] [--hold-out 2.5 6.5] [--search 12]
                               [--validate] [--out FILE]

The points are the best genes of every GA run that passed its threshold (runs.jsonl of evolve
run folders), each speed weighted alike whatever its number of passing runs. Per gene, a
polynomial of `--degree` (default 2) in the speed is fitted by weighted least squares in the
unit box (each gene's Table VI range mapped to [0, 1], so that one error scale fits every gene);
K_f and xi stay Table IV's (linear between its speeds). The fit error is reported twice, per gene
in its own units: the RMS residual over the points, and the RMS error at each speed of a fit
made without that speed (leave one speed out). `--hold-out` keeps speeds out of the fit entirely.
`--search` then tunes the curve for walking rather than closeness (`search_curve`: the GA over
its values at the knots, scored by eq. (3) at every fit speed); `--validate` walks the fitted
gait at each held-out speed for 30 s on each physics backend named and records its measured
speed and whether it stayed up. A gait is clipped to Table VI's box.

The file written (default `fitted.json`, schema `mjx_cpg.speedfit/1`) holds the coefficients,
the speed range fitted, the errors, the search and validation results and the provenance (run
folders, their commit and device; the fit's commit and library versions), with a plot beside
it; shipped as data/fitted.json it is the built-in table `fitted`
(`tables.gait_for_speed`).
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import pathlib
import sys

import numpy as np

from mjx_cpg import cli, provenance, tables
from mjx_cpg.tables import FIT_SCHEMA, FittedTable, evaluate_unit
from mjx_cpg.gait import GENES

DEGREE = 2
WALK_S = 30.0  # the walks of the search and the validation: the paper's evaluation period


def passed_runs(folders) -> tuple[np.ndarray, np.ndarray, list[dict]]:
    """(speeds (N,), genes (N, 10), provenance per folder) of the passing GA runs."""
    from mjx_cpg.runfolder import RunFolder

    speeds, genes, prov = [], [], []
    for folder in map(pathlib.Path, folders):
        if not (folder / "runs.jsonl").is_file() or not (folder / "config.json").is_file():
            raise cli.UserError(f"{folder}: not an evolve run folder with finished runs "
                                "(runs.jsonl, config.json)")
        try:
            cfg = json.loads((folder / "config.json").read_text())
            if cfg["settings"].get("evolve", "gait") != "gait":
                raise cli.UserError(f"{folder}: a feedback-gains search, not a gait run")
            rows = RunFolder(folder, writer=False).read_lines("runs.jsonl")
            ok = [r for r in rows if r["passed"]]
            speeds += [float(r["speed_cm_s"]) for r in ok]
            genes += [[float(r["best_genes"][g]) for g in GENES] for r in ok]
        except (KeyError, TypeError, ValueError, AttributeError) as e:  # JSONDecodeError too
            raise cli.UserError(f"{folder}: config.json or runs.jsonl is damaged "
                                f"({type(e).__name__}: {e})") from None
        prov.append({"folder": str(folder), "runs": len(rows), "passed": len(ok),
                     "device": cfg.get("device"), "backend": cfg.get("backend"),
                     "command": cfg.get("command"), "commit": cfg.get("commit")})
    return np.asarray(speeds, float), np.asarray(genes, float).reshape(-1, len(GENES)), prov


def _unit(genes):
    return (genes - tables.GENE_LOW) / (tables.GENE_HIGH - tables.GENE_LOW)


def _weights(speeds: np.ndarray) -> np.ndarray:
    """Each speed weighs alike: 1 / (its number of points)."""
    _, inverse, counts = np.unique(speeds, return_inverse=True, return_counts=True)
    return 1.0 / counts[inverse]


def fit_unit(speeds: np.ndarray, genes: np.ndarray, degree: int) -> np.ndarray:
    """Coefficients (10, degree + 1), highest power first, of each gene in the unit box."""
    if len(np.unique(speeds)) <= degree:
        raise cli.UserError(f"a degree-{degree} fit needs more than {degree} speeds with "
                            f"passing runs (got {len(np.unique(speeds))})")
    w = np.sqrt(_weights(speeds))
    vander = np.vander(speeds, degree + 1) * w[:, None]
    coef, *_ = np.linalg.lstsq(vander, _unit(genes) * w[:, None], rcond=None)
    return coef.T


def residuals(coef: np.ndarray, speeds, genes) -> tuple[np.ndarray, float]:
    """RMS distance of the curve from the points: per gene in its own units, and over all genes
    in the unit box (each speed weighing alike)."""
    w = _weights(speeds)
    resid = evaluate_unit(coef, speeds) - genes
    rms = np.sqrt((w[:, None] * resid ** 2).sum(0) / w.sum())
    unit = resid / (tables.GENE_HIGH - tables.GENE_LOW)
    return rms, float(np.sqrt((w[:, None] * unit ** 2).sum() / (w.sum() * len(GENES))))


def fit_errors(speeds, genes, degree: int) -> dict:
    """Per gene, in its own units: RMS residual, and leave-one-speed-out RMS error."""
    rms, rms_unit = residuals(fit_unit(speeds, genes, degree), speeds, genes)
    loo = []
    for v in np.unique(speeds):
        keep = speeds != v
        if len(np.unique(speeds[keep])) <= degree:
            continue
        c = fit_unit(speeds[keep], genes[keep], degree)
        loo.append(((evaluate_unit(c, v) - genes[~keep]) ** 2).mean(0))
    cv = np.sqrt(np.mean(loo, 0)) if loo else np.full(len(GENES), np.nan)
    return {"rms_residual": dict(zip(GENES, rms.round(5).tolist())),
            "leave_one_speed_out_rms": dict(zip(GENES, np.round(cv, 5).tolist())),
            "rms_residual_unit_box": rms_unit}


def fit_document(folders, hold_out=(), degree: int = DEGREE) -> dict:
    speeds, genes, prov = passed_runs(folders)
    held = np.isin(np.round(speeds, 6), np.round(np.asarray(hold_out, float), 6))
    s, g = speeds[~held], genes[~held]
    if not len(s):
        raise cli.UserError("no passing GA run in those folders (outside --hold-out)")
    coef = fit_unit(s, g, degree)
    lo, hi = float(s.min()), float(s.max())
    return {"schema": FIT_SCHEMA, "degree": degree, "speed_range_cm_s": [lo, hi],
            "coefficients_unit_box": {name: c.tolist() for name, c in zip(GENES, coef)},
            "fit_speeds_cm_s": sorted(set(map(float, s))), "points": int(len(s)),
            "held_out_cm_s": sorted(set(map(float, speeds[held]))),
            "errors": fit_errors(s, g, degree), "provenance": prov,
            "fitted_by": {"commit": provenance.commit(), "versions": provenance.versions()},
            "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}


def knot_speeds(lo: float, hi: float, degree: int) -> np.ndarray:
    """Where the curve search places its knots: degree + 1 speeds spread over the range."""
    return np.linspace(lo, hi, degree + 1) if degree else np.asarray([(lo + hi) / 2])


def coef_from_knots(u: np.ndarray, ks: np.ndarray) -> np.ndarray:
    """Coefficients (10, degree + 1) of the polynomials through unit-box values u (10, k) at ks."""
    return np.linalg.solve(np.vander(ks, len(ks)), u.T).T


def curve_walks(coefs, speeds):
    """(Individuals, requested speeds) of every curve's gait at every speed, curve by curve:
    genes from the curve, K_f and xi from Table IV."""
    from mjx_cpg import controller

    speeds = np.asarray(speeds, float)
    genes = np.concatenate([evaluate_unit(c, speeds) for c in coefs]).astype(np.float32)
    v = np.tile(speeds, len(coefs))
    kf_xi = np.asarray([tables.kf_xi_for_speed(float(x)) for x in v], np.float32)
    return controller.Individual.build(genes, kf_xi[:, 1], kf_xi[:, 0]), v.astype(np.float32)


def search_curve(doc: dict, speeds, genes, generations: int, population: int, impl=None,
                 seed: int = 0, report=None) -> dict:
    """The polynomial curve searched for walking, not only for closeness to the points: the
    paper's GA over its values at the knots (unit box), each candidate scored by the mean
    fitness (eq. (3)) of its gaits walked 30 s (WALK_S) at every fit speed. Seeded with the
    least-squares curve, each passing run's genes held flat over the range, and the
    least-squares curve jittered. `report(generation, its best, the best so far)` after every
    generation."""
    import jax
    import jax.numpy as jnp

    from mjx_cpg import ga, population as pop_mod, rollout

    lo, hi = doc["speed_range_cm_s"]
    ks = knot_speeds(lo, hi, doc["degree"])
    fit_v = np.asarray(doc["fit_speeds_cm_s"], float)
    lsq = np.asarray([doc["coefficients_unit_box"][g] for g in GENES])
    u_lsq = np.clip(np.stack([np.polyval(c, ks) for c in lsq]), 0, 1)  # (10, k)
    flat = [np.repeat(u[:, None], len(ks), 1) for u in _unit(genes)]
    rng = np.random.default_rng(seed)
    seeds = [u_lsq, *flat][:population]
    while len(seeds) < population:
        seeds.append(np.clip(u_lsq + 0.05 * rng.normal(size=u_lsq.shape), 0, 1))
    n = u_lsq.size
    cfg = ga.GAConfig(population=population, generations=generations, low=(0.0,) * n,
                      high=(1.0,) * n, patience=generations)  # every generation: no early stop
    state = dataclasses.replace(ga.init(jax.random.key(seed), cfg), population=jnp.asarray(
        np.stack(seeds).reshape(population, n), jnp.float32))  # the seeds as generation 0
    ev = pop_mod.PopulationEvaluator(rollout.Scenario(duration=WALK_S), impl=impl)
    compaction = pop_mod.Compaction()
    key = jax.random.key(seed)
    per_speed = None
    for g in range(generations):
        key, k = jax.random.split(key)
        cand = np.asarray(ga.ask(k, state, cfg))
        coefs = [coef_from_knots(c.reshape(len(GENES), len(ks)), ks) for c in cand]
        inds, v = curve_walks(coefs, fit_v)
        fit = np.asarray(ev.evaluate(inds, v, compaction=compaction).fitness).reshape(
            population, len(fit_v))
        if g == 0:
            seed_fit = fit[0]
        best_before = float(state.best_fitness)
        state = ga.tell(state, jnp.asarray(cand), jnp.asarray(fit.mean(1)), cfg)
        if float(state.best_fitness) > best_before:
            per_speed = fit[int(np.argmax(fit.mean(1)))]
        if report:
            report(g + 1, float(fit.mean(1).max()), float(state.best_fitness))
        if ga.should_stop(state, cfg)[0]:
            break
    best = coef_from_knots(np.asarray(state.best_genes).reshape(len(GENES), len(ks)), ks)
    rms, rms_unit = residuals(best, speeds, genes)
    return {"coefficients_unit_box": best, "knots_cm_s": ks.tolist(),
            "generations": int(state.generation), "population": population,
            "backend": ev.impl, "device": pop_mod.walk_device(ev.impl),
            "speeds_cm_s": fit_v.tolist(),
            "fitness_per_speed": np.round(per_speed.astype(float), 3).tolist(),
            "mean_fitness": round(float(state.best_fitness), 4),
            "least_squares_fitness_per_speed": np.round(seed_fit.astype(float), 3).tolist(),
            "least_squares_mean_fitness": round(float(seed_fit.mean()), 4),
            "rms_residual": dict(zip(GENES, rms.round(5).tolist())),
            "rms_residual_unit_box": rms_unit}


TOLERANCE = 0.10  # validation: a held-out gait must walk within 10 % of the request, upright


def validate(table: FittedTable, speeds, impls, duration: float = WALK_S) -> list[dict]:
    """Walk the fitted gait at each speed on each backend (one batch per backend): the
    measured speed, its error against the request, and whether the robot stayed up."""
    import jax

    from mjx_cpg import fitness, metrics, population, rollout

    for v in speeds:
        table.entry(float(v))  # refuses a speed outside the fitted range
    inds, requested = curve_walks([table.coef], speeds)
    rows = []
    for impl in impls:
        ev = population.PopulationEvaluator(rollout.Scenario(duration=duration), impl=impl)
        r = ev.evaluate(inds, requested)
        q = jax.tree.map(np.asarray, metrics.derived(r.metrics, duration))
        for i, v in enumerate(map(float, speeds)):
            measured = float(q["velocity_cm_s"][i])
            error = (measured - v) / v
            rows.append({"speed_cm_s": v, "backend": impl,
                         "device": population.walk_device(impl),
                         "measured_cm_s": round(measured, 3), "error": round(error, 4),
                         "fell": bool(q["fell"][i]), "fitness": round(float(r.fitness[i]), 3),
                         "reason": fitness.REASONS[int(r.reason[i])],
                         "ok": bool(abs(error) <= TOLERANCE and not q["fell"][i])})
    return rows


def plot(doc: dict, folders, path) -> None:
    """Each gene against speed: the passing runs' points, the least-squares curve and (after a
    search) the searched one with its knots."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    speeds, genes, _ = passed_runs(folders)
    table = FittedTable(doc, "")
    v = np.linspace(*table.range, 100)
    curve = evaluate_unit(table.coef, v)
    lsq = doc.get("least_squares_coefficients_unit_box")
    if lsq:
        lsq = evaluate_unit(np.asarray([lsq[g] for g in GENES]), v)
        ks = np.asarray(doc["curve_search"]["knots_cm_s"])
        knots = evaluate_unit(table.coef, ks)
    fig, axes = plt.subplots(2, 5, figsize=(16, 6), sharex=True)
    held = np.isin(speeds, doc["held_out_cm_s"])
    for i, (ax, name) in enumerate(zip(axes.flat, GENES)):
        ax.plot(speeds[~held], genes[~held, i], "o", ms=3, alpha=0.5, label="passing runs")
        ax.plot(speeds[held], genes[held, i], "x", ms=5, color="C3", label="held out")
        if lsq is not None:
            ax.plot(v, lsq[:, i], "k--", lw=0.8, label="least squares")
            ax.plot(v, curve[:, i], "C2-", lw=1.6, label="searched for walking")
            ax.plot(ks, knots[:, i], "s", color="C2", ms=4)
        else:
            ax.plot(v, curve[:, i], "k-", label=f"degree-{doc['degree']} fit")
        ax.set_title(name)
        ax.set_ylim(tables.TABLE_VI[name])
    for ax in axes[1]:
        ax.set_xlabel("speed (cm/s)")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m mjx_cpg.speedfit",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("folders", nargs="+", metavar="RUN_DIR", help="evolve run folders")
    p.add_argument("--hold-out", type=float, nargs="*", default=[], metavar="V",
                   help="speeds left out of the fit and the search (validate gaits there)")
    p.add_argument("--degree", type=int, default=DEGREE, help="polynomial degree (default 2)")
    p.add_argument("--search", type=int, default=0, metavar="G",
                   help="then search the curve for walking: at most G generations of the GA "
                        "over its knot values, each candidate scored by the mean fitness of "
                        "its gaits walked 30 s at every fit speed (default 0: least squares "
                        "only; 8 is the paper's generation limit)")
    p.add_argument("--search-population", type=int, default=64, metavar="P",
                   help="candidate curves per search generation (default 64; each is walked "
                        "at every fit speed)")
    p.add_argument("--backend", choices=("auto", "warp", "jax", "mujoco"), default="auto",
                   help="physics of the search (auto: MJX-Warp on an NVIDIA GPU, else C MuJoCo)")
    p.add_argument("--validate", nargs="*", choices=("mujoco", "jax", "warp"), metavar="IMPL",
                   help="walk the fitted gait at every --hold-out speed for 30 s on these "
                        "physics backends (mujoco, jax, warp; none named: mujoco and jax) and "
                        "record the measured speeds in the file")
    p.add_argument("--seed", type=int, default=0, help="random seed of the search (default 0)")
    p.add_argument("--out", default="fitted.json", metavar="FILE.json",
                   help="the fit to write (default fitted.json in the working directory), its "
                        "plot beside it (the same name, .png)")
    args = p.parse_args(argv)
    if not 0 <= args.degree <= 5:
        raise cli.UserError("--degree must be within 0..5")
    if args.validate is not None and not args.hold_out:
        raise cli.UserError("--validate walks the --hold-out speeds: name some")
    if args.search < 0 or args.search_population < 4:
        raise cli.UserError("--search must be >= 0 and --search-population >= 4")
    out = pathlib.Path(args.out)
    cli.writable_file(out, (".json",))
    doc = fit_document(args.folders, args.hold_out, args.degree)
    lo, hi = doc["speed_range_cm_s"]
    outside = [v for v in args.hold_out if not lo <= v <= hi]
    if args.validate is not None and outside:
        raise cli.UserError(f"--hold-out {outside[0]:g} is outside the fitted range "
                            f"{lo:g}..{hi:g} cm/s: nothing to validate there")
    write = lambda: cli.write_atomic(out, json.dumps(doc, indent=2) + "\n")  # noqa: E731
    write()  # the least-squares fit is kept if the search is stopped
    e = doc["errors"]
    print(f"fitted {doc['points']} runs over {len(doc['fit_speeds_cm_s'])} speeds "
          f"({lo:g}..{hi:g} cm/s), degree {doc['degree']}: RMS residual "
          f"{e['rms_residual_unit_box']:.3f} of the box")
    for g in GENES:
        print(f"  {g:6} residual {e['rms_residual'][g]:.4f}  leave-one-speed-out "
              f"{e['leave_one_speed_out_rms'][g]:.4f}")
    if args.search:
        from mjx_cpg.population import resolve_backend

        impl = resolve_backend(args.backend)
        speeds, genes, _ = passed_runs(args.folders)
        held = np.isin(np.round(speeds, 6), np.round(np.asarray(args.hold_out, float), 6))
        print(f"searching the curve: {args.search_population} candidates x "
              f"{len(doc['fit_speeds_cm_s'])} speeds x 30 s a generation", file=sys.stderr)
        found = search_curve(doc, speeds[~held], genes[~held], args.search,
                             args.search_population, impl, args.seed,
                             lambda g, now, best: print(
                                 f"  search generation {g}: best mean fitness {now:.3f} (so "
                                 f"far {best:.3f})", file=sys.stderr))
        coef = found.pop("coefficients_unit_box")
        doc["least_squares_coefficients_unit_box"] = doc["coefficients_unit_box"]
        doc["coefficients_unit_box"] = {g: c.tolist() for g, c in zip(GENES, coef)}
        doc["curve_search"] = found
        print(f"searched curve: mean fitness {found['mean_fitness']:.3f} over the fit speeds "
              f"(least squares {found['least_squares_mean_fitness']:.3f}); RMS distance from "
              f"the points {found['rms_residual_unit_box']:.3f} of the box")
    if args.validate is not None:
        doc["validation"] = validate(FittedTable(doc, ""), sorted(args.hold_out),
                                     args.validate or ("mujoco", "jax"))
    write()
    plot(doc, args.folders, out.with_suffix(".png"))
    for r in doc.get("validation", []):
        print(f"  held out {r['speed_cm_s']:g} cm/s on {r['backend']:6}: walked "
              f"{r['measured_cm_s']:.2f} cm/s ({100 * r['error']:+.1f} %), "
              f"{'fell' if r['fell'] else 'stayed up'}{'' if r['ok'] else '  NOT OK'}; fitness "
              f"{r['fitness']:.3f} ({r['reason']})")
    print(f"wrote {out} and {out.with_suffix('.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(cli.run(main))
