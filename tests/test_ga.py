"""GA operators keep the Table VI box, elitism keeps the best, selection prefers the fit, the stop
rule, and the GA climbs a known fitness landscape."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_cpg import fitness, ga, tables

CFG = ga.GAConfig(population=64, generations=8)
ask = jax.jit(ga.ask, static_argnames="cfg")  # as evolve runs it; eager vmap is slow


def test_init_fills_the_table_vi_box():
    s = ga.init(jax.random.key(0), CFG)
    pop = np.asarray(s.population)
    assert pop.shape == (64, 10)
    assert (pop >= tables.GENE_LOW - 1e-6).all() and (pop <= tables.GENE_HIGH + 1e-6).all()
    # uniform over the box: every gene uses most of its range
    spread = (pop.max(0) - pop.min(0)) / (tables.GENE_HIGH - tables.GENE_LOW)
    assert spread.min() > 0.8
    assert int(s.generation) == 0 and np.isneginf(float(s.best_fitness))


def test_first_ask_returns_the_initial_population():
    s = ga.init(jax.random.key(0), CFG)
    np.testing.assert_array_equal(ask(jax.random.key(1), s, CFG), s.population)


def test_a_jitted_ask_and_tell_compile_once_over_generations():
    """init's state has tell's leaf types (a weakly typed float in it recompiled both in
    generation 2: seconds on a GPU): over three generations each is traced once. (Traces are
    counted, not the dispatch cache's entries, which can also split on how arrays are placed.)"""
    s = ga.init(jax.random.key(0), CFG)
    nxt = ga.tell(s, s.population, jnp.zeros(64, jnp.float32), CFG)
    assert [jax.typeof(a) for a in jax.tree.leaves(s)] == \
        [jax.typeof(a) for a in jax.tree.leaves(nxt)]
    traces = {"ask": 0, "tell": 0}

    def counted(name, fn):
        def traced(*args, **kw):
            traces[name] += 1
            return fn(*args, **kw)
        return jax.jit(traced, static_argnames="cfg")

    a, t = counted("ask", ga.ask), counted("tell", ga.tell)
    for g in range(3):
        s = t(s, a(jax.random.key(g), s, cfg=CFG), jnp.arange(64.0, dtype=jnp.float32), cfg=CFG)
    assert traces == {"ask": 1, "tell": 1}


def told(fit, key=0):
    s = ga.init(jax.random.key(key), CFG)
    return ga.tell(s, s.population, jnp.asarray(fit, jnp.float32), CFG)


def test_children_stay_in_the_box_even_with_wild_mutation():
    cfg = dataclasses.replace(CFG, mutation_prob=1.0, mutation_sigma=5.0)
    s = told(np.arange(64.0))
    nxt = np.asarray(ask(jax.random.key(3), s, cfg))
    assert (nxt >= tables.GENE_LOW - 1e-6).all() and (nxt <= tables.GENE_HIGH + 1e-6).all()
    assert (nxt == tables.GENE_LOW).any() and (nxt == tables.GENE_HIGH).any()  # clipped, not wrapped


def test_elite_is_copied_unchanged_and_first():
    fit = np.random.default_rng(0).normal(size=64)
    s = told(fit)
    nxt = np.asarray(ask(jax.random.key(5), s, CFG))
    order = np.argsort(-fit)
    n = CFG.n_elite()
    assert n == 1  # 1% of 64, at least one
    np.testing.assert_array_equal(nxt[:n], np.asarray(s.population)[order[:n]])
    cfg4 = dataclasses.replace(CFG, elite=4)
    nxt4 = np.asarray(ask(jax.random.key(5), s, cfg4))
    np.testing.assert_array_equal(nxt4[:4], np.asarray(s.population)[order[:4]])


def test_tell_tracks_the_best_and_never_loses_it():
    s = told(np.where(np.arange(64) == 10, 2.5, 0.0))
    assert float(s.best_fitness) == pytest.approx(2.5)
    np.testing.assert_array_equal(s.best_genes, s.population[10])
    worse = ga.tell(s, s.population, jnp.zeros(64), CFG)  # a later, worse generation
    assert float(worse.best_fitness) == pytest.approx(2.5)
    np.testing.assert_array_equal(worse.best_genes, s.population[10])
    assert int(worse.generation) == 2
    np.testing.assert_allclose(np.asarray(worse.history)[:2], [2.5, 2.5])


def test_the_elite_walked_again_keeps_the_mean_of_its_walks():
    """A carried elite row's fitness is the mean of every walk it had (evaluations counts them);
    children start at one walk; a walk equal to the last leaves the fitness bit for bit."""
    cfg = dataclasses.replace(CFG, elite=4)
    fit0 = np.arange(64.0) / 64
    s = ga.tell(ga.init(jax.random.key(0), cfg), ga.init(jax.random.key(0), cfg).population,
                jnp.asarray(fit0, jnp.float32), cfg)
    top = np.argsort(-fit0)[:4]
    genes = ask(jax.random.key(1), s, cfg)
    fit1 = np.full(64, -1.0)
    fit1[:4] = fit0[top] - 0.2  # the elite walks worse this time
    s1 = ga.tell(s, genes, jnp.asarray(fit1, jnp.float32), cfg)
    np.testing.assert_allclose(np.asarray(s1.fitness)[:4], fit0[top] - 0.1, rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(s1.evaluations), [2] * 4 + [1] * 60)
    np.testing.assert_array_equal(s1.best_genes, genes[0])  # still the best, at its mean
    assert float(s1.best_fitness) == pytest.approx(fit0[top[0]] - 0.1)
    genes2 = ask(jax.random.key(2), s1, cfg)
    np.testing.assert_array_equal(genes2[:4], genes[:4])
    s2 = ga.tell(s1, genes2, jnp.asarray(np.r_[fit0[top] - 0.4, np.full(60, -1.0)],
                                         jnp.float32), cfg)
    np.testing.assert_allclose(np.asarray(s2.fitness)[:4], fit0[top] - 0.2, rtol=1e-6)
    assert np.asarray(s2.evaluations)[:4].tolist() == [3] * 4
    same = ga.tell(s1, genes2, jnp.asarray(np.r_[np.asarray(s1.fitness)[:4], np.full(60, -1.0)],
                                           jnp.float32), cfg)  # a deterministic walk
    np.testing.assert_array_equal(np.asarray(same.fitness)[:4], np.asarray(s1.fitness)[:4])
    assert float(same.best_fitness) == float(s1.best_fitness)


def test_a_noisy_search_picks_its_best_among_the_walked_again():
    """With `noisy`, a child's one lucky walk does not make it the best: the best is the
    re-walked elite row of highest mean, and the best fitness may fall as the lucky first
    draw is walked again. Without it, the child's walk counts as it is."""
    fit0 = np.zeros(64)
    fit0[10], fit0[20] = 2.5, 2.0  # row 10: a lucky first draw
    for noisy, best_row, best_fit in ((True, 1, 2.1), (False, 5, 3.0)):
        cfg = dataclasses.replace(CFG, elite=2, noisy=noisy)
        s0 = ga.init(jax.random.key(0), cfg)
        s = ga.tell(s0, s0.population, jnp.asarray(fit0, jnp.float32), cfg)
        assert float(s.best_fitness) == 2.5  # generation 0: nothing walked twice yet
        genes = ask(jax.random.key(1), s, cfg)
        np.testing.assert_array_equal(genes[:2], np.asarray(s0.population)[[10, 20]])
        fit1 = np.zeros(64)
        fit1[0], fit1[1], fit1[5] = 1.5, 2.2, 3.0  # 10 walks 1.5 (mean 2.0), 20 2.2 (2.1)
        s1 = ga.tell(s, genes, jnp.asarray(fit1, jnp.float32), cfg)
        np.testing.assert_array_equal(s1.best_genes, genes[best_row])
        assert float(s1.best_fitness) == pytest.approx(best_fit)


def test_tell_treats_nan_as_worst():
    fit = np.zeros(64)
    fit[3] = np.nan
    s = told(fit)
    assert np.isfinite(float(s.best_fitness))
    assert np.isneginf(np.asarray(s.fitness)[3])


def test_tournament_prefers_the_fitter():
    fit = jnp.arange(100.0)
    keys = jax.random.split(jax.random.key(0), 2000)
    won = np.asarray(jax.vmap(lambda k: ga.tournament(k, fit, 3))(keys))
    # the winner of 3 uniform draws has mean rank 3/4 of the population
    assert won.mean() == pytest.approx(0.75 * 99, abs=3)


def test_sbx_children_centre_on_the_parents():
    a, b = jnp.full(10, 0.2), jnp.full(10, 0.6)
    keys = jax.random.split(jax.random.key(1), 4000)
    kids = np.asarray(jax.vmap(lambda k: ga.sbx(k, a, b, 15.0))(keys))
    assert kids.mean() == pytest.approx(0.4, abs=0.01)  # symmetric about the parents' mean
    near = (np.abs(kids - 0.2) < 0.05) | (np.abs(kids - 0.6) < 0.05)
    assert near.mean() > 0.7  # eta 15: children lie close to one parent


def history_state(values):
    s = ga.init(jax.random.key(0), CFG)
    for v in values:
        s = ga.tell(s, s.population, jnp.full(64, v, jnp.float32), CFG)
    return s


def test_stop_rule():
    assert ga.should_stop(history_state([1.0, 1.5]), CFG)[0] is False
    assert ga.should_stop(history_state([1.0, 1.5, 1.5004, 1.5008]), CFG)[0] is True
    assert ga.should_stop(history_state([1.0, 1.5, 1.502, 1.504]), CFG)[0] is False
    # nobody accepted yet: the floor never counts as convergence
    assert ga.should_stop(history_state([fitness.FLOOR] * 4), CFG)[0] is False
    stop, why = ga.should_stop(history_state(np.linspace(0, 2, 8)), CFG)
    assert stop and "limit" in why


def test_ga_climbs_a_known_landscape():
    """Maximise -|u - target|^2 in the unit box: the best must close most of the gap."""
    target = jnp.linspace(0.1, 0.9, 10)
    cfg = dataclasses.replace(CFG, population=128, generations=15)
    f = lambda g: -jnp.sum((ga.to_unit(g) - target) ** 2, axis=1)  # noqa: E731

    @jax.jit
    def generation(key, s):
        genes = ask(key, s, cfg)
        return ga.tell(s, genes, f(genes), cfg)

    s = ga.init(jax.random.key(0), cfg)
    walked = []  # each generation's own best (not the running best_fitness)
    for g in range(15):
        s = generation(jax.random.fold_in(jax.random.key(1), g), s)
        walked.append(float(s.fitness.max()))
    first = float(f(ga.init(jax.random.key(0), cfg).population).max())
    assert walked[-1] > 0.1 * first  # gap shrunk tenfold
    assert (np.diff(walked) >= 0).all()  # elitism: the elite is asked again, never lost
