"""Fitness terms, restrictions and the ZMP/support-polygon metrics on synthetic inputs."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_cpg import fitness, metrics, stability

T = 30.0


def walk(v_cm_s=5.0, drift_m=0.0, margin_ok=1.0, fell=False, lean_deg=10.0, swing_good=0.8,
         n_swing=600, nan=False):
    """Metrics of a synthetic 30 s walk at v cm/s (3000 samples)."""
    n = 3000
    last = jnp.array([v_cm_s / 100 * T, drift_m, np.nan if nan else 0.27])
    return metrics.Metrics(
        start_pos=jnp.array([0.0, 0.0, 0.27]), last_pos=last, min_height=jnp.array(0.26),
        max_tilt=jnp.deg2rad(lean_deg + 2), posture_tilt=jnp.deg2rad(lean_deg),
        max_posture_tilt=jnp.deg2rad(lean_deg), ground_posture_tilt=jnp.deg2rad(lean_deg),
        max_ground_posture_tilt=jnp.deg2rad(lean_deg),
        fall_time=jnp.array(12.0 if fell else jnp.inf), diverged=jnp.array(nan),
        n=jnp.array(n), n_margin_ok=jnp.array(int(margin_ok * n)), sum_margin=jnp.array(0.02 * n),
        min_margin=jnp.array(0.005), sum_sagittal_margin=jnp.array(0.04 * n),
        n_swing=jnp.array(n_swing), n_swing_good=jnp.array(int(swing_good * n_swing)),
        yaw=jnp.array(0.0), heading_change=jnp.array(0.0), path_sums=jnp.zeros(9),
        max_x=last[0], smooth_xy=last[:2], path_length=jnp.array(v_cm_s / 100 * T),
        push_onset=jnp.full(1, jnp.inf), push_impulse=jnp.zeros(1),
        sum_lean=jnp.array(0.1 * n), n_lean=jnp.array(n))


def score(**kw):
    f, code, terms = fitness.score(walk(**kw), 5.0, T)
    return float(f), fitness.REASONS[int(code)], {k: float(v) for k, v in terms.items()}


def test_perfect_walk_scores_three():
    f, reason, terms = score()
    assert reason == "ok"
    assert terms == pytest.approx({"velocity": 1.0, "distance": 1.0, "deviation": 0.0,
                                   "stability": 1.0})
    assert f == pytest.approx(3.0)


def test_wrong_speed_lowers_the_velocity_term():
    _, _, t_slow = score(v_cm_s=4.0)
    _, _, t_slower = score(v_cm_s=2.5)
    assert t_slower["velocity"] < t_slow["velocity"] < 1.0
    # width 0.25 x request: 1 cm/s short of 5 is 0.8 sigma
    assert t_slow["velocity"] == pytest.approx(np.exp(-0.5 * 0.8 ** 2), rel=1e-5)
    assert t_slow["deviation"] == 0.0 and t_slow["stability"] == 1.0


def test_sideways_drift_lowers_the_deviation_and_distance_terms():
    f0, _, t0 = score()
    f1, _, t1 = score(drift_m=0.3)
    assert t1["deviation"] == pytest.approx(-0.3, abs=1e-6)
    assert t1["distance"] < t0["distance"]  # the straight start-to-end distance grew
    assert t1["velocity"] == t0["velocity"]  # forward velocity is unchanged
    assert f1 < f0
    assert score(drift_m=5.0)[2]["deviation"] == pytest.approx(-fitness.MAX_DEVIATION_M)
    # drifting to -y is penalised exactly like +y (the deviation is |y|), clipped alike
    f2, _, t2 = score(drift_m=-0.3)
    assert t2["deviation"] == pytest.approx(-0.3, abs=1e-6)
    assert t2 == pytest.approx(t1) and f2 == pytest.approx(f1)
    assert score(drift_m=-5.0)[2]["deviation"] == pytest.approx(-fitness.MAX_DEVIATION_M)


def test_stability_term_is_the_good_margin_fraction():
    assert score(margin_ok=0.4)[2]["stability"] == pytest.approx(0.4)


@pytest.mark.parametrize("kw, reason", [
    ({"fell": True}, "fell"),
    ({"lean_deg": 17.0}, "torso_inclination"),
    ({"swing_good": 0.3}, "swing_foot"),
    ({"n_swing": 0}, "swing_foot"),
    ({"nan": True}, "diverged"),
    ({"nan": True, "fell": True}, "diverged"),
])
def test_restrictions_give_the_floor_and_a_reason(kw, reason):
    f, r, terms = score(**kw)
    assert r == reason and f == fitness.FLOOR
    assert all(np.isfinite(v) for v in terms.values())


@pytest.mark.parametrize("kw, reason", [
    # the sustained lean just under and just over MAX_INCLINATION_DEG (16)
    ({"lean_deg": 15.9}, "ok"),
    ({"lean_deg": 16.1}, "torso_inclination"),
    # good swing samples just under, at and just over MIN_SWING_GOOD_FRACTION (0.5 of 600)
    ({"swing_good": 0.49}, "swing_foot"),
    ({"swing_good": 0.5}, "ok"),
    ({"swing_good": 0.51}, "ok"),
])
def test_restriction_thresholds_sit_where_the_paper_puts_them(kw, reason):
    f, r, _ = score(**kw)
    assert r == reason
    assert (f == fitness.FLOOR) == (reason != "ok")


def test_floor_is_below_every_valid_score():
    worst_valid = score(v_cm_s=0.0, drift_m=10.0, margin_ok=0.0)[0]
    assert fitness.FLOOR < worst_valid


def test_batched_metrics_score_elementwise():
    batch = metrics.Metrics(*[jnp.stack([getattr(walk(), f.name), getattr(walk(fell=True), f.name)])
                              for f in dataclasses.fields(metrics.Metrics)])
    f, code, _ = fitness.score(batch, 5.0, T)
    assert f.shape == (2,) and float(f[0]) == pytest.approx(3.0) and float(f[1]) == fitness.FLOOR


def test_robust_score_is_the_mean_over_each_individuals_cases_individual_major():
    """3 individuals x 4 cases, every walk different (speed, falls at different times, a
    divergence): individual i's cases are rows i*4 .. i*4+3; its fitness is the mean of their
    paper fitness (FLOOR when rejected) plus the mean fraction of the walk they stood."""
    p, s = 3, 4
    walks = []
    for k in range(p * s):
        w = walk(v_cm_s=3.0 + 0.3 * k, drift_m=0.02 * k, margin_ok=1.0 - 0.05 * k)
        if k in (1, 6, 7):  # falls at 3, 18 and 21 s
            w = dataclasses.replace(w, fall_time=jnp.array(3.0 * k if k > 1 else 3.0))
        if k == 10:
            w = walk(nan=True)
        walks.append(w)
    batch = metrics.Metrics(*[jnp.stack([getattr(w, f.name) for w in walks])
                              for f in dataclasses.fields(metrics.Metrics)])
    one_walk = jax.jit(fitness.score, static_argnums=(1, 2))  # each walk on its own
    one = [one_walk(w, 5.0, T) for w in walks]
    fit1 = np.array([float(f) for f, _, _ in one])
    code1 = np.array([int(c) for _, c, _ in one])
    stood = np.array([0.0 if bool(w.diverged) else min(float(w.fall_time), T) / T for w in walks])
    assert len(set(fit1.round(6))) >= 8 and set(stood) == {0.0, 0.1, 0.6, 0.7, 1.0}
    total, terms, fit, code = fitness.robust_score(batch, 5.0, T, s)
    assert fit.shape == code.shape == (p, s) and total.shape == (p,)
    np.testing.assert_allclose(fit, fit1.reshape(p, s), rtol=1e-6)
    np.testing.assert_array_equal(code, code1.reshape(p, s))
    for i in range(p):
        rows = slice(i * s, i * s + s)
        assert float(terms["scenario_fitness"][i]) == pytest.approx(fit1[rows].mean(), rel=1e-6)
        assert float(terms["survival"][i]) == pytest.approx(stood[rows].mean(), rel=1e-6)
        assert float(total[i]) == pytest.approx(fit1[rows].mean() + stood[rows].mean(), rel=1e-6)


RECT = np.array([[0.10, 0.05], [0.10, -0.039], [-0.05, 0.05], [-0.05, -0.039]])  # one sole


def points(*feet):
    return jnp.asarray(np.concatenate(feet))


def test_support_margin_of_one_foot():
    pts = points(RECT, RECT + [0.0, 1.0])  # the other foot far away and unloaded
    active = jnp.array([True] * 4 + [False] * 4)
    centre = jnp.array([0.025, 0.0055])
    assert float(stability.support_margin(pts, active, centre)) == pytest.approx(0.0445, abs=1e-6)
    near_front = jnp.array([0.09, 0.0])
    assert float(stability.support_margin(pts, active, near_front)) == pytest.approx(0.01, abs=1e-6)
    outside = jnp.array([0.13, 0.0])
    assert float(stability.support_margin(pts, active, outside)) == pytest.approx(-0.03, abs=1e-6)
    assert float(stability.sagittal_margin(pts, active, near_front)) == pytest.approx(0.01, abs=1e-6)


def test_support_margin_of_two_feet_is_their_hull():
    left, right = RECT + [0.0, 0.05], RECT + [0.10, -0.05]  # right foot a step ahead
    pts, active = points(left, right), jnp.ones(8, bool)
    c = jnp.array([0.075, 0.0])  # between the feet, inside the hull but on neither sole
    m = float(stability.support_margin(pts, active, c))
    assert m > 0
    # the hull of both soles, by hand, and the brute-force distance to its nearest edge
    hull = [(0.10, 0.10), (-0.05, 0.10), (-0.05, 0.011), (0.05, -0.089), (0.20, -0.089),
            (0.20, 0.0)]
    def seg(p, a, b):
        a, b, p = map(np.asarray, (a, b, p))
        t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0, 1)
        return np.linalg.norm(p - (a + t * (b - a)))
    brute = min(seg(np.asarray(c), hull[k], hull[(k + 1) % len(hull)]) for k in range(len(hull)))
    assert m == pytest.approx(brute, abs=1e-6)


def test_no_polygon_with_fewer_than_three_loaded_corners():
    pts = points(RECT, RECT + [0.0, 0.1])
    active = jnp.array([True, True] + [False] * 6)
    assert float(stability.support_margin(pts, active, jnp.zeros(2))) == pytest.approx(
        stability.NO_SUPPORT_MARGIN_M)
