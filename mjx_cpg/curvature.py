"""The measured relation between the turning gain k5 (HipYawPitch = k5 (y1 - y3), section II.D) and
the curvature of the path a gait walks.

One batched walk of the gait with the omnidirectional controller alone (`turn`), one robot per
k5 of `K5_GRID` (both signs), 30 s each: per k5 the heading change and the radius of the circle
walked (metrics.path_radius: through the chord up to 300 degrees of turn, Kasa's fit past it),
signed (+ = counterclockwise), and the curvature 1 / radius (0 for a walk that turned by 10
degrees or less). Heading change over path length would count the sideways sway of every step (a
1.05 m walk has a 1.47 m smoothed path). `k5_for_radius` inverts the curve by linear
interpolation over the k5 range, from 0 outwards, where the walks stood and the curvature grows
monotonically; `evaluate --radius R` uses it. The paper table's 5 cm/s entry ships its curve (a
`turning` block, data/paper-turning-v5.json); for other entries `evaluate --radius` measures it
first (`python -m mjx_cpg.turning` draws it).
"""

from __future__ import annotations

import sys

import numpy as np

K5_GRID = (-1.0, -0.75, -0.5, -0.35, -0.2, -0.1, -0.05, 0.0, 0.05, 0.1, 0.2, 0.35, 0.5, 0.75,
           1.0)
DURATION_S = 30.0


def measure(entry, impl: str = "mujoco", k5s=K5_GRID, duration: float = DURATION_S) -> dict:
    """The curve of one table entry: k5 -> heading change, radius, curvature, fell."""
    from mjx_cpg import controller, feedback, metrics, population, rollout

    k5 = np.asarray(k5s, np.float32)
    genes = np.tile(np.asarray(entry.genes, np.float32), (len(k5), 1))
    inds = controller.Individual.build(genes, entry.xi, entry.K_f, k5)
    sc = rollout.Scenario(duration=duration, feedback=feedback.Switches(turn=True))
    q = metrics.derived(population.PopulationEvaluator(sc, impl=impl).evaluate(
        inds, entry.speed_cm_s).metrics, duration)
    heading = np.nan_to_num(np.asarray(q["heading_change_deg"], float))  # diverged: 0
    sign = np.where(heading >= 0, 1.0, -1.0)
    radius = sign * np.asarray(q["path_radius_m"], float)  # inf: no turn
    radius = np.where(np.isfinite(radius), radius, np.inf)
    fell = np.asarray(q["fell"]) | np.asarray(q["diverged"])
    return {"k5": [float(x) for x in k5], "heading_change_deg": heading.round(3).tolist(),
            "radius_m": [float(r) if np.isfinite(r) else None for r in radius.round(4)],
            "curvature_per_m": (1.0 / radius).round(5).tolist(), "fell": fell.tolist(),
            "duration_s": duration, "speed_cm_s": entry.speed_cm_s, "K_f": entry.K_f,
            "xi": entry.xi, "backend": impl}


def usable(curve: dict) -> tuple[np.ndarray, np.ndarray]:
    """(curvature, k5), sorted, over the range around k5 = 0 where every walk stood and the
    curvature rises with k5."""
    k5, kappa = np.asarray(curve["k5"]), np.asarray(curve["curvature_per_m"])
    ok = ~np.asarray(curve["fell"])
    order = np.argsort(k5)
    k5, kappa, ok = k5[order], kappa[order], ok[order]
    zero = int(np.argmin(np.abs(k5)))
    if not ok[zero]:
        return kappa[:0], k5[:0]
    lo = hi = zero
    while hi + 1 < len(k5) and ok[hi + 1] and kappa[hi + 1] > kappa[hi]:
        hi += 1
    while lo > 0 and ok[lo - 1] and kappa[lo - 1] < kappa[lo]:
        lo -= 1
    return kappa[lo:hi + 1], k5[lo:hi + 1]


def k5_for_radius(curve: dict, radius_m: float) -> float:
    """The k5 whose path has this radius (m; + = counterclockwise); ValueError outside the
    measured range."""
    if not np.isfinite(radius_m) or radius_m == 0:
        raise ValueError("the radius must be a non-zero number of metres (+ = counterclockwise)")
    kappa, k5 = usable(curve)
    target = 1.0 / radius_m
    if not len(k5):
        raise ValueError("this gait fell without turning (k5 = 0): it has no turning curve")
    if not kappa[0] <= target <= kappa[-1]:
        side = kappa[-1] if target > 0 else kappa[0]
        tight = f"{abs(1 / side):.2f} m" if side else "no turn"
        raise ValueError(f"radius {radius_m:g} m is tighter than this gait turns "
                         f"{'counterclockwise' if target > 0 else 'clockwise'} (tightest "
                         f"measured: {tight})")
    return float(np.interp(target, kappa, k5))


CURVE_FIELDS = ("k5", "curvature_per_m", "fell")


def entry_curve(entry, impl: str = "mujoco") -> dict:
    """The entry's `turning` block (ValueError if it is malformed or was measured with another
    xi or K_f), else measured now."""
    if "turning" in entry.extra:
        c = entry.extra["turning"]
        try:
            n = {len(c[k]) for k in CURVE_FIELDS}
            same = abs(c["xi"] - entry.xi) < 1e-6 and abs(c["K_f"] - entry.K_f) < 1e-6
        except (KeyError, TypeError):
            raise ValueError(f"the {entry.speed_cm_s:g} cm/s entry's turning block is not a "
                             f"curve ({', '.join(CURVE_FIELDS)}, xi, K_f)") from None
        if len(n) != 1 or not same:
            raise ValueError(f"the {entry.speed_cm_s:g} cm/s entry's turning block is not this "
                             "gait's (lengths differ, or another xi or K_f)")
        return c
    print(f"measuring the k5-curvature curve of the {entry.speed_cm_s:g} cm/s gait (one batched "
          f"walk of {len(K5_GRID)} robots, {DURATION_S:g} s) ...", file=sys.stderr, flush=True)
    return measure(entry, impl)
