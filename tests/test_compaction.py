"""Survivor compaction: robots whose score is decided stop being walked, and every score is the
one the whole walk gives (C MuJoCo: bit for bit). MJX-Warp (shared contact buffers taken from
each bucket's initial data): bit for bit on Warp's CPU device here (its scores; its metrics
within 1 ulp at the suite's XLA level), and on a GPU with benchmarks/generations.py --check.
MJX-JAX walks the same segments with another physics call: on a four-device mesh in
test_sharding.py."""

import dataclasses

import jax
import numpy as np
import pytest

from mjx_cpg import fitness, population, rollout, tables

SPEED = 3.0


def genes(n_random: int, seed: int = 7) -> np.ndarray:
    """The paper's 1 and 3 cm/s gaits (they walk), then random Table VI points (most fall)."""
    rng = np.random.default_rng(seed)
    paper = [tables.paper_table().entry(v).genes for v in (1.0, 3.0)]
    box = rng.uniform(tables.GENE_LOW, tables.GENE_HIGH, size=(n_random, len(tables.GENE_LOW)))
    return np.vstack([paper, box]).astype(np.float32)


@pytest.mark.parametrize("pop, unit", [(12000, 1), (6, 4), (1, 1), (100, 3)])
def test_buckets_halve_down_to_the_smallest_and_fit_the_devices(pop, unit):
    b = population.Compaction().buckets(pop, unit)
    assert b[0] >= pop and b[0] - pop < unit  # the whole population, padded to the devices
    assert all(x % unit == 0 for x in b) and list(b) == sorted(set(b), reverse=True)
    assert all(b[i + 1] >= b[i] / 2 - unit for i in range(len(b) - 1))  # halves, no gaps
    assert b[-1] <= max(unit, np.ceil(pop / 32) + unit)


def scores(r):
    return np.asarray(r.fitness), np.asarray(r.reason)


def assert_same_scores(plain, comp, metric_ulp: int = 0):
    """The compacted walk scores every robot as the whole walk does, bit for bit; the metrics of
    the robots that walked the whole time, too, or within `metric_ulp` units in the last place."""
    (fa, ra), (fb, rb) = scores(plain), scores(comp)
    np.testing.assert_array_equal(fa, fb)
    walked = ra == 0
    assert walked[:2].all()  # the paper gaits walked the whole time, in both
    for leaf_a, leaf_b in zip(jax.tree.leaves(plain.metrics), jax.tree.leaves(comp.metrics)):
        a, b = np.asarray(leaf_a)[walked], np.asarray(leaf_b)[walked]
        if metric_ulp and np.issubdtype(a.dtype, np.floating):
            np.testing.assert_array_max_ulp(a, b, maxulp=metric_ulp)
        else:
            np.testing.assert_array_equal(a, b)
    # a robot dropped for its fall fell at the same instant in both walks
    fell = np.isfinite(np.asarray(comp.metrics.fall_time))
    assert fell.any()
    np.testing.assert_array_equal(np.asarray(plain.metrics.fall_time)[fell],
                                  np.asarray(comp.metrics.fall_time)[fell])
    # one dropped for its lean: in the whole walk it went on to fall (a later reason)
    lean = rb == fitness.REASONS.index("torso_inclination")
    assert (ra[lean] != 0).all() and (fa[lean] == fitness.FLOOR).all()


def test_c_mujoco_compacted_walk_scores_like_the_whole_walk_bit_for_bit():
    g = genes(14)
    ev = population.PopulationEvaluator(rollout.Scenario(duration=4.0), impl="mujoco", threads=2)
    plain = ev.evaluate(g, SPEED)
    comp = ev.evaluate(g, SPEED, compaction=population.Compaction(segment_s=0.5))
    assert ev.simulated_fraction < 0.6  # most of them fell early and were dropped
    assert_same_scores(plain, comp)


def test_a_c_mujoco_divergence_counts_only_for_a_robot_still_standing(monkeypatch):
    """C MuJoCo's instability warning (its only trace of a divergence), here raised for every
    robot from 1.5 s on: the walking gaits diverged, the robots fallen before it only fell, and
    the compacted walk (which no longer steps a fallen robot) scores them all the same."""
    ticks = {"n": 0}

    def warned_from_150(warnings):
        ticks["n"] += 1
        return np.full(np.shape(warnings)[0], ticks["n"] > 150)

    monkeypatch.setattr(rollout, "diverged_in_c", warned_from_150)
    g = genes(6)
    ev = population.PopulationEvaluator(rollout.Scenario(duration=2.0), impl="mujoco", threads=2)
    plain = ev.evaluate(g, SPEED)
    ticks["n"] = 0
    comp = ev.evaluate(g, SPEED, compaction=population.Compaction(segment_s=0.5))
    (fa, ra), (fb, rb) = scores(plain), scores(comp)
    np.testing.assert_array_equal(fa, fb)
    lean = rb == fitness.REASONS.index("torso_inclination")  # dropped for it: it fell later
    np.testing.assert_array_equal(ra[~lean], rb[~lean])
    assert (ra[:2] == fitness.REASONS.index("diverged")).all()  # the walking ones
    early = np.asarray(plain.metrics.fall_time) < 1.5
    assert early.sum() >= 2 and (ra[early] == fitness.REASONS.index("fell")).all()
    assert not np.asarray(plain.metrics.diverged)[early].any()
    assert not np.asarray(comp.metrics.diverged)[2:].any()


def test_mjx_warp_compacted_walk_scores_like_the_whole_walk_bit_for_bit():
    """MJX-Warp on Warp's CPU device: between segments a robot's state travels without the
    contact buffers its world shares with the others, and each bucket supplies its own. The
    compacted walk runs a tick's physics steps in one Warp call (physics_steps.py) and hands
    each segment's carry buffers to the next (donate_carry), the whole walk one call per step
    with the model's fields an FFI buffer each as MJX passes them (pack_model off): the same
    walk either way, however the segments are cut."""
    pytest.importorskip("warp")
    g = genes(6)
    sc = rollout.Scenario(duration=2.0)  # segments of 25, 50, 25, 50, 25, 25 ticks
    plain = population.PopulationEvaluator(sc, impl="warp", fused_steps=False,
                                           pack_model=False).evaluate(g, SPEED)
    ev = population.PopulationEvaluator(sc, impl="warp", fused_steps=True, donate_carry=True)
    assert ev.fused_steps
    # segments of 0.25 s, twice as long (up to 1 s) after one that left the bucket as it was
    ladder = population.Compaction(segment_s=0.25, longest_s=1.0, top=len(g))
    comp = ev.evaluate(g, SPEED, compaction=ladder)
    assert ev.simulated_fraction < 0.8  # the fallen were dropped
    log = [(s["ticks"], s["walking"], s["bucket"]) for s in ev.segments]
    walking = [w for _, w, _ in log]
    assert walking[0] == len(g) and walking[-1] < len(g)
    assert walking == sorted(walking, reverse=True)
    assert all(s["bucket"] >= s["walking"] and s["call_s"] > 0 for s in ev.segments)
    assert sum(t for t, _, _ in log) == sc.n_ticks()
    for (t0, _, b0), (t1, _, b1) in zip(log, log[1:-1]):  # the last one: what is left
        assert t1 == (min(2 * t0, 100) if b1 == b0 else 25)
    assert max(t for t, _, _ in log) > 25  # it grew
    # one walk program a bucket, whatever the segments' lengths
    assert sum(k[0] == "segment" for k in ev._cache) == len({b for _, _, b in log})
    # the scores bit for bit; a metric may round 1 ulp apart (XLA's CPU backend at -O0, as the
    # suite compiles: conftest.py; at its default level, and on a GPU, bit for bit too)
    assert_same_scores(plain, comp, metric_ulp=1)
    # fewer robots on the same ladder (GA runs that stopped; the last robot falls before the
    # bucket first shrinks, so the buckets are the same): the same programs, the same scores
    fewer = ev.evaluate(g[:-1], SPEED, compaction=ladder)
    assert ev.compile_s == 0 and [s["bucket"] for s in ev.segments] == [b for _, _, b in log]
    np.testing.assert_array_equal(np.asarray(fewer.fitness), np.asarray(comp.fitness)[:-1])


def test_the_feedback_search_compacted_scores_like_the_whole_walk_bit_for_bit():
    """`--evolve feedback`'s walks (gain sets x world cases, every controller on) dropped at
    segment boundaries when decided: the same robust score, reasons and metrics as walked whole.
    Gain sets: the neutral ones, the entry's, and two that throw the robot (k1 at either end of
    its box), so that walks stop at different boundaries."""
    import jax.numpy as jnp

    from mjx_cpg import campaign, evolution, feedback, ga, objectives

    s = {**evolution.DEFAULTS, "evolve": "feedback", "population": 4, "duration": 2.0,
         "speed": [5.0], "worlds": ["flat", "slope:-6", "push:40,0.1,90,0.6"]}
    obj = campaign.objective_of(s)
    cfg = campaign.ga_config(s, obj)
    ask, tell = objectives.steps(obj, cfg)
    state = obj.first(ga.init(jax.random.key(3), cfg), 5.0)
    wild = [feedback.genes_from_gains(feedback.gains(k1=k1, k2=k2))
            for k1, k2 in ((-1.5, -0.1), (1.5, 0.1))]
    state = dataclasses.replace(state, population=state.population.at[2:].set(jnp.stack(wild)))
    ev = population.PopulationEvaluator(obj.scenario(), impl="mujoco", threads=2)
    genes_, inds = ask(jax.random.key(4), state, obj.template(ev, state, 5.0))
    walks = {}
    for name, comp in (("whole", None), ("compacted", obj.compaction(0.5))):
        m, overflow = ev.walk(inds, comp)
        scored = tell(state, genes_, m, overflow, jnp.float32(5.0))[1]
        walks[name] = (scored, ev.simulated_fraction)
    (whole, f_whole), (comp, f_comp) = walks["whole"], walks["compacted"]
    assert f_whole == 1.0 and f_comp < 1.0  # some walks stopped at a boundary, others crossed it
    np.testing.assert_array_equal(np.asarray(whole.fitness), np.asarray(comp.fitness))
    np.testing.assert_array_equal(np.asarray(whole.reason), np.asarray(comp.reason))
    fell = np.isfinite(np.asarray(comp.metrics.fall_time))
    assert fell.any() and not fell.all()
    np.testing.assert_array_equal(np.asarray(whole.metrics.fall_time)[fell],
                                  np.asarray(comp.metrics.fall_time)[fell])
    stood = ~fell & (np.asarray(comp.reason) == 0)
    for a, b in zip(jax.tree.leaves(whole.metrics), jax.tree.leaves(comp.metrics)):
        np.testing.assert_array_equal(np.asarray(a)[stood], np.asarray(b)[stood])
