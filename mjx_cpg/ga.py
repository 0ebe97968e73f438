"""The genetic algorithm: real-coded, stateless, in JAX (docs/design.md; the paper's ref. [20] is not
described, so the operators are the standard ones).

    state = init(key, config)                     # random population in the config's box
    genes = ask(key_g, state, config)             # generation 0: that population; later:
                                                  #   elite + tournament -> SBX -> mutation -> clip
    state = tell(state, genes, fitness, config)   # fitness is MAXIMISED
    stop  = should_stop(state, config)            # the paper's stop rule

The box is the config's (`low`, `high`): by default Table VI's ten gait genes; the feedback-gains
search (objectives.py) gives its own. Genes live in the unit box inside the operators (each range
mapped to [0, 1]) so that one crossover and mutation setting fits genes whose ranges differ
30-fold (bias4 spans 0.08 rad, d and e 1.2). The elite (the `elite` best individuals) is carried
unchanged and walked again; its fitness is the mean of every walk it has had, so under a noisy
objective (a search whose push onsets are drawn anew each generation) neither selection nor the
best genome rests on one lucky draw, and under a deterministic one the mean is the walk's own
fitness and the best never decreases. With `noisy`, the best genome is chosen among those walked
more than once (the elite) once there are any. Every child is made by `child`, written for one
individual and vmapped.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from mjx_cpg.fitness import FLOOR
from mjx_cpg.tables import GENE_HIGH, GENE_LOW



@dataclasses.dataclass(frozen=True)
class GAConfig:
    """Static GA settings (hashable: part of the compiled generation)."""

    population: int = 12000
    generations: int = 8  # the paper's limit
    elite: int = 0  # individuals copied unchanged; 0 = 1% of the population (at least 1)
    tournament: int = 3  # individuals per tournament
    crossover_prob: float = 0.9
    sbx_eta: float = 15.0  # simulated-binary crossover spread (larger = children nearer parents)
    mutation_prob: float = 0.1  # per gene (one gene of ten on average)
    mutation_sigma: float = 0.1  # of the gene's range in the box
    patience: int = 3  # stop rule: this many generations ...
    tolerance: float = 0.001  # ... whose best fitness varies by less than this
    noisy: bool = False  # fitness is a random draw: the best is picked among the re-walked elite
    low: tuple[float, ...] = tuple(map(float, GENE_LOW))  # the box searched (default: Table VI)
    high: tuple[float, ...] = tuple(map(float, GENE_HIGH))

    def __post_init__(self):
        if len(self.low) != len(self.high) or not all(a < b for a, b in zip(self.low, self.high)):
            raise ValueError("GAConfig: low and high must be as long and low < high everywhere")

    def n_elite(self) -> int:
        n = self.elite or max(1, round(0.01 * self.population))
        return min(n, self.population - 1)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class GAState:
    population: jax.Array  # (P, G) genes of the last evaluated generation (initial before)
    fitness: jax.Array  # (P,) their fitness (the elite's: mean over its walks); -inf before
    evaluations: jax.Array  # (P,) int32 walks each fitness is the mean of
    best_genes: jax.Array  # (G,) best individual seen
    best_fitness: jax.Array  # () its fitness (mean over its walks)
    generation: jax.Array  # () int32: generations told so far
    history: jax.Array  # (generations,) best_fitness after each generation; NaN after


def _box(cfg: GAConfig):
    return np.asarray(cfg.low, np.float32), np.asarray(cfg.high, np.float32)


def to_unit(genes, cfg: GAConfig = GAConfig()):
    low, high = _box(cfg)
    return (genes - low) / (high - low)


def from_unit(u, cfg: GAConfig = GAConfig()):
    low, high = _box(cfg)
    return low + jnp.clip(u, 0.0, 1.0) * (high - low)


def init(key: jax.Array, cfg: GAConfig) -> GAState:
    """A population drawn uniformly from the config's box. Every leaf has the type `tell`
    returns (no weakly typed float): a jitted ask or tell compiles once, not again in generation
    2."""
    pop = from_unit(jax.random.uniform(key, (cfg.population, len(cfg.low))), cfg)
    f32 = jnp.float32
    return GAState(population=pop, fitness=jnp.full(cfg.population, -jnp.inf, f32),
                   evaluations=jnp.zeros(cfg.population, jnp.int32), best_genes=pop[0],
                   best_fitness=jnp.asarray(-jnp.inf, f32),
                   generation=jnp.asarray(0, jnp.int32),
                   history=jnp.full(cfg.generations, jnp.nan, f32))


def tournament(key, fitness, size: int):
    """Index of the fittest of `size` individuals drawn uniformly (with replacement)."""
    idx = jax.random.randint(key, (size,), 0, fitness.shape[0])
    return idx[jnp.argmax(fitness[idx])]


def sbx(key, u1, u2, eta: float):
    """Simulated-binary crossover (Deb & Agrawal 1995) of two unit-box parents, one child: per
    gene, one of the two SBX children at random; spread factor beta from the polynomial law."""
    k1, k2 = jax.random.split(key)
    r = jax.random.uniform(k1, u1.shape)
    beta = jnp.where(r <= 0.5, (2 * r) ** (1 / (eta + 1)), (0.5 / (1 - r)) ** (1 / (eta + 1)))
    sign = jnp.where(jax.random.bernoulli(k2, 0.5, u1.shape), 1.0, -1.0)
    return 0.5 * ((u1 + u2) + sign * beta * (u1 - u2))


def mutate(key, u, prob: float, sigma: float):
    """Gaussian mutation of each gene with probability `prob`, std `sigma` (unit box)."""
    k1, k2 = jax.random.split(key)
    hit = jax.random.bernoulli(k1, prob, u.shape)
    return u + jnp.where(hit, sigma * jax.random.normal(k2, u.shape), 0.0)


def child(key, unit_pop, fitness, cfg: GAConfig):
    """One child: two tournament winners, SBX with probability crossover_prob, mutation, clip."""
    k_a, k_b, k_x, k_c, k_m = jax.random.split(key, 5)
    a = unit_pop[tournament(k_a, fitness, cfg.tournament)]
    b = unit_pop[tournament(k_b, fitness, cfg.tournament)]
    crossed = jnp.where(jax.random.uniform(k_c) < cfg.crossover_prob, sbx(k_x, a, b, cfg.sbx_eta), a)
    return jnp.clip(mutate(k_m, crossed, cfg.mutation_prob, cfg.mutation_sigma), 0.0, 1.0)


def elite_rows(state: GAState, cfg: GAConfig) -> jax.Array:
    """Rows of the last evaluated generation that `ask` carries into the next, fittest first."""
    return jnp.argsort(-state.fitness, stable=True)[:cfg.n_elite()]


def ask(key: jax.Array, state: GAState, cfg: GAConfig) -> jax.Array:
    """Genes to evaluate next: the initial population at generation 0; then the elite followed by
    children of the last evaluated generation."""
    elite = state.population[elite_rows(state, cfg)]
    keys = jax.random.split(key, cfg.population - cfg.n_elite())
    unit = to_unit(state.population, cfg)
    children = jax.vmap(child, in_axes=(0, None, None, None))(keys, unit, state.fitness, cfg)
    nxt = jnp.concatenate([elite, from_unit(children, cfg)])
    return jnp.where(state.generation == 0, state.population, nxt)


def tell(state: GAState, genes: jax.Array, fitness: jax.Array, cfg: GAConfig) -> GAState:
    """Record an evaluated generation (fitness maximised; non-finite counts as -inf). Rows that
    are `ask`'s elite, unchanged, keep the mean of all their walks; the best genome is the one
    of highest mean, the last best kept unless one beats its fitness now (its mean updated when
    it walked again)."""
    fitness = jnp.where(jnp.isfinite(fitness), fitness, -jnp.inf)
    n = cfg.n_elite()
    prev = elite_rows(state, cfg)
    carried = (state.generation > 0) & jnp.all(genes[:n] == state.population[prev], axis=1)
    runs = jnp.where(carried, state.evaluations[prev] + 1, 1)
    old, new = state.fitness[prev], fitness[:n]
    mean = jnp.where(jnp.isfinite(old) & jnp.isfinite(new), old + (new - old) / runs, -jnp.inf)
    fitness = fitness.at[:n].set(jnp.where(carried, mean, new))
    evaluations = jnp.ones_like(state.evaluations).at[:n].set(runs)
    again = carried & jnp.all(genes[:n] == state.best_genes, axis=1)  # the best walked again
    best_now = jnp.where(again.any(), fitness[jnp.argmax(again)], state.best_fitness)
    pick = fitness
    if cfg.noisy:  # among the re-walked, once there are any
        twice = evaluations > 1
        pick = jnp.where(twice | ~twice.any(), fitness, -jnp.inf)
    i = jnp.argmax(pick)
    better = pick[i] > best_now
    best_fitness = jnp.where(better, pick[i], best_now)
    best_genes = jnp.where(better, genes[i], state.best_genes)
    g = state.generation
    history = state.history.at[jnp.minimum(g, cfg.generations - 1)].set(best_fitness)
    return GAState(population=genes, fitness=fitness, evaluations=evaluations,
                   best_genes=best_genes, best_fitness=best_fitness, generation=g + 1,
                   history=history)


def should_stop(state: GAState, cfg: GAConfig) -> tuple[bool, str]:
    """(stop?, why): the generation limit, or `patience` generations whose best fitness varies by
    under `tolerance` (the paper's rule). Generations in which no individual was accepted (best
    at the fitness floor) have no best to converge, so they never satisfy the second rule."""
    g = int(state.generation)
    if g >= cfg.generations:
        return True, f"generation limit ({cfg.generations})"
    if g >= cfg.patience:
        window = np.asarray(state.history)[g - cfg.patience:g]
        if (window > FLOOR).all() and np.ptp(window) < cfg.tolerance:
            return True, (f"best fitness varied by under {cfg.tolerance:g} over "
                          f"{cfg.patience} generations")
    return False, ""
