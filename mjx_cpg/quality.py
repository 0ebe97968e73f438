"""Quality guard: do the simulation settings change what the GA finds?

`finer_step_check` walks a population at the model's physics step and again at a finer one (same
controller, same 10 ms control tick, more physics substeps), takes the `top` best individuals
accepted at the normal step, and reports for each its fitness at both steps and the relative
change, plus whether their ranking is kept. Pairs whose fitness at the normal step lies within
`tolerance` of each other count as ties: their order at that resolution is noise, not a ranking.

    python benchmarks/quality_guard.py RUN_DIR   # the best of every generation of an evolve run
"""

from __future__ import annotations

import itertools

import numpy as np

from mjx_cpg import fitness, population, rollout


def finer_step_check(genes, speed_cm_s: float, duration: float, impl: str = "mujoco",
                     factor: int = 2, top: int = 8, tolerance: float = 0.02) -> dict:
    genes = np.asarray(genes, np.float32)
    scenario = rollout.Scenario(duration=duration)
    normal = population.PopulationEvaluator(scenario, impl=impl)
    fine = population.PopulationEvaluator(scenario, impl=impl,
                                           timestep=normal.model.opt.timestep / factor)
    a, b = normal.evaluate(genes, speed_cm_s), fine.evaluate(genes, speed_cm_s)
    fa, fb = np.asarray(a.fitness, float), np.asarray(b.fitness, float)
    accepted = np.flatnonzero(np.asarray(a.reason) == 0)
    best = accepted[np.argsort(-fa[accepted], kind="stable")][:top]
    rel = (fb[best] - fa[best]) / np.abs(fa[best])
    swapped = [(int(i), int(j)) for i, j in itertools.combinations(best, 2)
               if abs(fa[i] - fa[j]) > tolerance * abs(fa[i]) and (fa[i] - fa[j]) * (fb[i] - fb[j]) < 0]
    return {
        "timestep_s": float(normal.model.opt.timestep), "fine_timestep_s": float(fine.model.opt.timestep),
        "substeps": (normal.n_substeps, fine.n_substeps), "population": len(genes),
        "speed_cm_s": speed_cm_s, "duration_s": duration, "tolerance": tolerance,
        "individuals": [int(i) for i in best],
        "fitness": fa[best].tolist(), "fitness_fine": fb[best].tolist(),
        "reason_fine": [fitness.REASONS[int(r)] for r in np.asarray(b.reason)[best]],
        "relative_change": rel.tolist(),
        "within_tolerance": int(np.sum(np.abs(rel) <= tolerance)),
        "ranking_swaps": swapped,  # pairs more than `tolerance` apart whose order flipped
        "passed": bool(len(best) and np.all(np.abs(rel) <= tolerance) and not swapped),
    }
