"""Batched population evaluation: a walk independent of its batch neighbours, divergence isolated, chunks, C MuJoCo batch."""

import subprocess
import sys
import types

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjx_cpg import fitness, population, robot, rollout, tables

SCENARIO = rollout.Scenario(duration=4.0)
SPEED = 1.0


@pytest.fixture(scope="module")
def genes():
    """Paper 1 and 3 cm/s gaits, then six random points of the Table VI box."""
    rng = np.random.default_rng(7)
    paper = [tables.paper_table().entry(v).genes for v in (1.0, 3.0)]
    box = rng.uniform(tables.GENE_LOW, tables.GENE_HIGH, size=(6, len(tables.GENE_LOW)))
    return np.vstack([paper, box]).astype(np.float32)


@pytest.fixture(scope="module")
def evaluator():
    return population.PopulationEvaluator(SCENARIO, impl="jax")


@pytest.fixture(scope="module")
def batch(evaluator, genes):
    return evaluator.evaluate(genes, SPEED)


def test_a_robots_walk_does_not_depend_on_its_batch_neighbours(evaluator, genes, batch):
    """The population reversed (another slot, other neighbours, the same compiled program):
    every robot scores as it did."""
    assert (np.asarray(batch.reason[:2]) == 0).all()  # the paper gaits walk
    flipped = evaluator.evaluate(genes[::-1], SPEED)
    back = jax.tree.map(lambda a: np.asarray(a)[::-1], (flipped.reason, flipped.fitness,
                                                        flipped.metrics.last_pos, flipped.terms))
    reason, fit, last_pos, terms = back
    np.testing.assert_array_equal(reason, np.asarray(batch.reason))
    np.testing.assert_allclose(fit, batch.fitness, atol=1e-4)
    # float32 sums may vectorise differently per slot; contacts amplify the last-bit
    # differences to a fraction of a millimetre over 4 s (another individual: centimetres)
    np.testing.assert_allclose(last_pos, batch.metrics.last_pos, atol=1e-3)
    ok = np.asarray(batch.reason) == 0  # a fall (floored) is chaotic: its terms are not scored
    for name in fitness.TERMS:
        np.testing.assert_allclose(terms[name][ok], np.asarray(batch.terms[name])[ok], atol=1e-4)
    assert np.ptp(np.asarray(batch.metrics.last_pos)[:, 0]) > 1e-2  # and the walks do differ


def test_a_compiled_walk_reads_the_model_it_is_given(evaluator, genes, batch):
    """The MJX model is an argument of the compiled walk, not constants inside it (XLA would
    build a closed-over model's single-valued arrays again every tick: docs/design.md)."""
    (compiled, d0, mx), = [c.args for k, c in evaluator._cache.items()
                           if k[0] == "whole" and k[1] == len(genes)]
    inds = evaluator.individuals(genes, SPEED)
    same, _ = compiled(inds, d0, mx)
    np.testing.assert_array_equal(same.last_pos, batch.metrics.last_pos)
    damped, _ = compiled(inds, d0, mx.replace(dof_damping=mx.dof_damping + 5.0))
    moved = np.linalg.norm(np.asarray(damped.last_pos) - np.asarray(same.last_pos), axis=-1)
    assert (moved[:2] > 1e-3).all()  # the paper gaits walk another way with damped joints


def test_diverging_individual_is_floored_and_isolated(evaluator, genes, batch):
    k_f = np.full(len(genes), tables.kf_xi_for_speed(SPEED)[0], np.float32)
    k_f[1] = 1e-4  # tau 1e4 times too short: the CPG's RK4 step explodes to NaN
    r = evaluator.evaluate(genes, SPEED, k_f=k_f)
    assert fitness.REASONS[int(r.reason[1])] == "diverged"
    assert float(r.fitness[1]) == fitness.FLOOR
    assert all(np.isfinite(np.asarray(v)).all() for v in r.terms.values())
    others = np.arange(len(genes)) != 1
    np.testing.assert_array_equal(np.asarray(r.fitness)[others], np.asarray(batch.fitness)[others])
    np.testing.assert_array_equal(np.asarray(r.reason)[others], np.asarray(batch.reason)[others])


def test_paper_gait_beats_random_points_of_the_box(batch):
    f = np.asarray(batch.fitness)
    assert fitness.REASONS[int(batch.reason[0])] == "ok"
    assert f[0] > 1.5
    assert f[0] > f[2:].max()


def test_c_mujoco_batch_agrees_with_mjx_on_the_paper_gaits(genes, batch):
    ev = population.PopulationEvaluator(SCENARIO, impl="mujoco", threads=2)
    r = ev.evaluate(genes[:2], SPEED)
    for i in (0, 1):
        assert int(r.reason[i]) == int(batch.reason[i])
        np.testing.assert_allclose(r.metrics.last_pos[i, :2], batch.metrics.last_pos[i, :2],
                                   atol=2e-3)
    np.testing.assert_allclose(r.fitness[0], batch.fitness[0], atol=0.02)


def test_lean_model_gives_exactly_the_walks_of_the_full_model_in_c_mujoco(genes):
    """Default evaluation: the lean model (no IMU, cameras, lights). The same robots with the full
    model walk bit-identically (MJX takes the same model: its JAX twin of this check, 40 s of
    compilation, was dropped for the suite's time)."""
    short = rollout.Scenario(duration=1.0)
    lean, full = (population.PopulationEvaluator(short, impl="mujoco", threads=2, lean=s)
                  .evaluate(genes[:3], SPEED) for s in (True, False))
    np.testing.assert_array_equal(np.asarray(lean.metrics.last_pos), np.asarray(full.metrics.last_pos))
    for name in fitness.TERMS:
        np.testing.assert_array_equal(np.asarray(lean.terms[name]), np.asarray(full.terms[name]))


def test_contact_and_constraint_bounds_cover_the_robot_standing_and_lying():
    lean = robot.load_model(lean=True)
    # 8 sole/floor pairs x 4 pyramidal rows, 1 HipYawPitch equality, 22 limited hinges
    assert population.max_contacts(lean) == 8
    assert population.max_constraint_rows(lean) == 8 * 4 + 1 + 22
    m = robot.load_model()  # the body's pairs too: boxes and capsules make several contacts
    idx = robot.RobotIndex.resolve(m)
    bound, most = population.max_constraint_rows(m), population.max_contacts(m)
    assert most > m.npair
    d = robot.stand_data(m, idx)
    mujoco.mj_forward(m, d)
    assert 0 < d.nefc <= bound
    d.qpos[2], d.qpos[3:7] = 0.03, [np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0]  # face down
    mujoco.mj_forward(m, d)
    assert 8 < d.ncon <= most and d.nefc <= bound


def test_only_buffer_overflow_bits_flag_a_walk():
    def data(bits):
        return types.SimpleNamespace(_impl=types.SimpleNamespace(overflow=jnp.asarray(bits)))

    assert bool(rollout.buffer_overflow(data(1 << 0)))  # NEFC: njmax too small
    assert bool(rollout.buffer_overflow(data(1 << 3)))  # NARROWPHASE: naconmax too small
    assert not bool(rollout.buffer_overflow(data(rollout.WARP_ITERATION_BITS)))
    assert not bool(rollout.buffer_overflow(types.SimpleNamespace()))  # MJX-JAX data


def test_unknown_impl_is_refused():
    with pytest.raises(ValueError, match="unknown physics implementation"):
        population.PopulationEvaluator(SCENARIO, impl="cuda")


def test_out_of_memory_halves_the_chunk_once_and_frees_the_failed_one(evaluator, genes, batch):
    """A chunk above 2 robots 'runs out of memory': the walk settles on 2, drops the failed
    chunks' compiled calls, and the next walk of as many robots starts at 2. (The compiled
    walk is a stand-in returning the batch's metrics: the chunking logic is what is tested.)"""
    tried = []

    def compiled(key, fn, args, chunk):
        tried.append(chunk)

        def walk(inds):
            if chunk > 2:
                raise jax.errors.JaxRuntimeError("RESOURCE_EXHAUSTED: Out of memory allocating")
            return batch.metrics, jnp.zeros(len(genes), bool)

        evaluator._cache[(key[0], chunk, key)] = walk
        return walk

    saved = dict(evaluator._cache)
    evaluator._compiled = compiled
    try:
        inds = evaluator.individuals(genes, SPEED)
        m, _ = evaluator.walk(inds)
        assert tried == [8, 4, 2] and evaluator.chunk_used == 2
        assert np.array_equal(np.asarray(m.fall_time), np.asarray(batch.metrics.fall_time))
        assert {k[1] for k in evaluator._cache if k[0] == "whole"} & {8, 4} == set()
        evaluator.walk(inds)
        assert tried == [8, 4, 2, 2]
    finally:
        del evaluator._compiled
        evaluator._cache = saved
        evaluator._fitted.clear()


def test_mjx_jax_on_the_cpu_walks_a_large_population_in_chunks():
    """XLA's CPU runtime hangs on one vmapped walk of 56+ robots (population.CPU_CHUNK): the
    default chunking must finish it. Run apart, so that a hang fails here instead of stalling.
    60 robots, six different gaits ten times over, are two chunks of 32 (the last padded): each
    gait scores alike wherever it stands in the population, in either chunk."""
    code = ("import numpy as np; from mjx_cpg import population, rollout, tables;"
            "ev = population.PopulationEvaluator(rollout.Scenario(duration=0.25), impl='jax');"
            "six = [tables.paper_table().entry(v).genes for v in (1.0, 3.0, 5.0, 7.0, 9.0)];"
            "six.append(np.asarray(six[0]) * 1.05);"
            "g = np.tile(np.asarray(six, np.float32), (10, 1));"
            "r = ev.evaluate(g, 3.0); x = np.asarray(r.metrics.last_pos).reshape(10, 6, 3);"
            "print(ev.chunk_used, np.asarray(r.fitness).shape, float(np.abs(x - x[0]).max()),"
            " float(np.abs(x[0, 1:] - x[0, :1]).max()))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=400)
    assert out.returncode == 0, out.stderr[-2000:]
    chunk, shape, spread, between = out.stdout.split()
    assert (int(chunk), shape) == (population.CPU_CHUNK, "(60,)")
    assert float(spread) < 1e-5  # the same gait, another slot or chunk: the same walk
    assert float(between) > 1e-4  # and the gaits do differ


def test_chunks_are_walked_one_after_the_other_and_merged_in_order():
    """population.in_chunks: the vmapped function over 3 chunks of 2 equals it over all 6, also
    for an output with a zero-sized axis (MJX data has such leaves; a reshape to -1 failed)."""
    def one(x, y):
        return x * 2 + y, jnp.zeros((0, 3)), {"sum": x + y}

    x, y = jnp.arange(6.0), jnp.arange(6.0) * 10
    whole = jax.vmap(one)(x, y)
    chunked = population.in_chunks(jax.vmap(one), 3, 2)(x, y)
    assert jax.tree.map(jnp.shape, chunked) == jax.tree.map(jnp.shape, whole)
    assert all(bool((a == b).all()) for a, b in zip(jax.tree.leaves(chunked),
                                                    jax.tree.leaves(whole)))
