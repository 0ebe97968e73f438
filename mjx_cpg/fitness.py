"""The paper's fitness (section II.B): four terms, summed, and two restrictions plus falls.

    fitness = velocity + distance + deviation + stability          (each term a named function)

* velocity: Gaussian of (forward velocity - requested velocity), width VELOCITY_WIDTH x request.
* distance: Gaussian of (straight-line distance from start to end - request x duration), width
  DISTANCE_WIDTH x that distance. Measured as the straight start-to-end distance (not the forward
  component) so that, beside the velocity term, it is largest for a straight walk.
* deviation: -|lateral deviation| at the end (m), clipped at -MAX_DEVIATION_M.
* stability: fraction of samples whose ZMP stability margin exceeds
  metrics.ZMP_MARGIN_THRESHOLD_M (1 cm: a quarter of the foot's half width, well above the
  millimetre errors of a measured centre of pressure).

docs/design.md: the terms are summed, not averaged: the paper's acceptance threshold 2.4 is only
reachable by a sum, whose best value is 3.0. The widths are ours: a Gaussian relative to the
request (a quarter of it) tells apart Table IV's speeds, 2 cm/s apart: at 3 cm/s, walking at
1 or 5 scores 0.03 on the velocity term, and a robot that stands still scores exp(-8) whatever
the request; passing 2.4 needs |v - request| < 0.21 request even with a perfect stability
term and no drift (2 exp(-8 d^2) >= 1.4).

Rejected individuals get FLOOR (below every valid score, which is at least -MAX_DEVIATION_M) and a
reason, first that applies: diverged (non-finite state before any fall), fell, torso inclination
(the sustained lean, metrics.max_posture_tilt, over MAX_INCLINATION_DEG), swing foot (under
MIN_SWING_GOOD_FRACTION of swing samples clear of the floor by 1 cm and parallel to it, or no swing
at all: a robot that shuffles or stands never lifts a foot). Never NaN.
"""

from __future__ import annotations

import jax.numpy as jnp

from mjx_cpg import metrics as metrics_lib

VELOCITY_WIDTH = 0.25
DISTANCE_WIDTH = 0.25
MAX_DEVIATION_M = 1.0
MAX_INCLINATION_DEG = 16.0
MIN_SWING_GOOD_FRACTION = 0.5
FLOOR = -2.0
REASONS = ("ok", "diverged", "fell", "torso_inclination", "swing_foot")
TERMS = ("velocity", "distance", "deviation", "stability")


def velocity_term(velocity_cm_s, speed_cm_s):
    width = VELOCITY_WIDTH * speed_cm_s
    return jnp.exp(-0.5 * ((velocity_cm_s - speed_cm_s) / width) ** 2)


def distance_term(straight_distance_m, speed_cm_s, duration_s):
    target = speed_cm_s / 100.0 * duration_s
    return jnp.exp(-0.5 * ((straight_distance_m - target) / (DISTANCE_WIDTH * target)) ** 2)


def deviation_term(lateral_deviation_m):
    return -jnp.minimum(lateral_deviation_m, MAX_DEVIATION_M)


def stability_term(zmp_margin_ok_fraction):
    return zmp_margin_ok_fraction


def reason(q: dict) -> jnp.ndarray:
    """Reason code (index into REASONS) from metrics.derived values; 0 = accepted."""
    swing_bad = (q["swing_fraction"] <= 0) | (q["swing_good_fraction"] < MIN_SWING_GOOD_FRACTION)
    code = jnp.where(swing_bad, 4, 0)
    code = jnp.where(q["max_posture_inclination_deg"] > MAX_INCLINATION_DEG, 3, code)
    code = jnp.where(q["fell"], 2, code)
    return jnp.where(q["diverged"], 1, code)


def decided(m: metrics_lib.Metrics, lean: bool = True):
    """True where a walk's score can no longer change, whatever happens next (survivor
    compaction stops walking it): it diverged or fell (the floor, and the fall time that the
    survival term reads), or, with `lean`, its sustained lean passed MAX_INCLINATION_DEG (a
    running maximum: the floor too). Its reason is the one it has now."""
    out = m.diverged | jnp.isfinite(m.fall_time)
    if lean:
        out = out | (jnp.rad2deg(m.max_posture_tilt) > MAX_INCLINATION_DEG)
    return out


def score(m: metrics_lib.Metrics, speed_cm_s: float, duration_s: float):
    """(fitness, reason code, {term: value}) from (batched) Metrics."""
    q = metrics_lib.derived(m, duration_s)
    terms = {
        "velocity": velocity_term(q["velocity_cm_s"], speed_cm_s),
        "distance": distance_term(q["straight_distance_m"], speed_cm_s, duration_s),
        "deviation": deviation_term(q["lateral_deviation_m"]),
        "stability": stability_term(q["zmp_margin_ok_fraction"]),
    }
    code = reason(q)
    total = sum(terms.values())
    fitness = jnp.where((code == 0) & jnp.isfinite(total), total, FLOOR)
    terms = {k: jnp.where(jnp.isfinite(v), v, 0.0) for k, v in terms.items()}
    return fitness, code, terms


# ---------------------------------------------------------------------------------------------
# Over a scenario set (the feedback-gains search, scenarios.py): docs/design.md, "Gains search".

def survival_term(fall_time_s, duration_s):
    """Mean over scenarios (last axis) of the fraction of the walk spent standing: 1 for a
    robot that never fell; a later fall scores more than an early one."""
    return jnp.mean(jnp.minimum(fall_time_s, duration_s) / duration_s, axis=-1)


def scenario_fitness_term(fitness):
    """Mean over scenarios (last axis) of the paper's fitness, each with its restrictions
    (a rejected walk counts FLOOR)."""
    return jnp.mean(fitness, axis=-1)


def robust_score(m: metrics_lib.Metrics, speed_cm_s: float, duration_s: float, n_cases: int):
    """(fitness (P,), {term: (P,)}, per-walk fitness (P, S), per-walk reason (P, S)) of P
    individuals each walked in n_cases scenarios (Metrics with leading axis P * S,
    individual-major). Fitness = scenario_fitness + survival, at best 4.0."""
    fit, code, _ = score(m, speed_cm_s, duration_s)
    fit, code = fit.reshape(-1, n_cases), code.reshape(-1, n_cases)
    standing = jnp.where(m.diverged, 0.0, m.fall_time)  # a diverged walk stood for nothing
    terms = {"scenario_fitness": scenario_fitness_term(fit),
             "survival": survival_term(standing.reshape(-1, n_cases), duration_s)}
    return terms["scenario_fitness"] + terms["survival"], terms, fit, code


# ---------------------------------------------------------------------------------------------
# Gait and gains evolved together over a world set (`evolve --evolve closed-loop`):
# docs/design.md, "Closed-loop search".

def progress_term(advance_m, speed_cm_s, duration_s):
    """Mean over scenarios (last axis) of the forward advance while standing (the farthest x
    reached before any fall) as a fraction of the request's distance, within 0..1: walking on
    at the asked speed. Frozen at a fall, so survivor compaction cannot change it."""
    return jnp.mean(jnp.clip(advance_m / (speed_cm_s / 100.0 * duration_s), 0.0, 1.0), axis=-1)


def closed_loop_score(m: metrics_lib.Metrics, speed_cm_s: float, duration_s: float,
                      n_cases: int, flat: int):
    """(fitness (P,), {term: (P,)}, per-walk reason (P, S)) of P genomes each walked in n_cases
    worlds (individual-major), case `flat` being flat ground: the paper's fitness there, eq. (3)
    with both restrictions (the gait the paper asks for), plus survival and progress over the
    other worlds, where only a fall counts against a walk (the restrictions are the flat walk's,
    as in the paper's search). At best 5.0."""
    fit, code, _ = score(m, speed_cm_s, duration_s)
    fit, code = fit.reshape(-1, n_cases), code.reshape(-1, n_cases)
    others = jnp.asarray([s for s in range(n_cases) if s != flat], jnp.int32)
    per_case = lambda a: a.reshape(-1, n_cases)[:, others]  # noqa: E731
    standing = per_case(jnp.where(m.diverged, 0.0, m.fall_time))
    advance = per_case(jnp.where(m.diverged, 0.0, jnp.nan_to_num(m.max_x - m.start_pos[..., 0])))
    terms = {"flat_fitness": fit[:, flat], "survival": survival_term(standing, duration_s),
             "progress": progress_term(advance, speed_cm_s, duration_s)}
    return sum(terms.values()), terms, code
