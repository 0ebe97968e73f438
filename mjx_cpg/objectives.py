"""What a GA run of `evolve` searches, and how one generation is walked and scored.

* `Gait` (`--evolve gait`, the paper's): the ten genes a..bias4 in Table VI's box, K_f and xi
  from Table IV, one walk per individual on the run's world, scored by the paper's fitness.
* `Feedback` (`--evolve feedback`): the feedback gains (feedback.GAIN_GENES and their box) for a
  table's fixed gait, each individual walked in every case of a scenario set in one batched call
  (P x S robots, scenarios.py) and scored by `fitness.robust_score`: the paper's fitness averaged
  over the cases (each with its restrictions) plus the fraction of time spent standing. The first
  population holds the entry's current gains (its `feedback` block, else the hand-set defaults)
  as individual 0 and gains that leave the gait alone (feedback.NEUTRAL_GAINS) as individual 1,
  so the elite keeps the better of them unless something better still is found.

* `ClosedLoop` (`--evolve closed-loop`): the ten gait genes and the feedback gains
  (feedback.CLOSED_LOOP_GAIN_GENES) in one genome, K_f and xi from Table IV, each genome walked
  with every controller of `--feedback` in every case of a world set (default
  scenarios.CLOSED_LOOP_ITEMS) and scored by `fitness.closed_loop_score`: eq. (3) with both
  restrictions on flat ground, survival and progress elsewhere. The posture loop's reference
  theta_ref is not searched: before each generation's walk every genome's gait walks
  CALIBRATION_S open loop on flat ground and its mean lean becomes its theta_ref (the gait's
  own lean: feedback.py). The first population holds a table's gait (`--table`, default the
  paper's) with its gains, with neutral gains and with posture and phase resetting centred on
  it, as individuals 0, 1 and 2.

`steps(objective, cfg)` gives a generation's two jitted halves, ask and score -> tell; the walk
between them is PopulationEvaluator.walk, with survivor compaction (`Gait.compaction`).
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from mjx_cpg import (controller, feedback, fitness, ga, gait, metrics, population, rollout,
                     scenarios, tables, world)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Scores:
    """One generation's scores, per individual (leading axis P)."""

    fitness: jax.Array
    terms: dict  # term name -> (P,)
    reason: jax.Array  # (P, S) fitness.REASONS code of every walk (S = 1 for a gait)
    metrics: metrics.Metrics  # of every walk, leading axes (P, S)
    overflow: jax.Array  # (P * S,) an MJX-Warp buffer overflowed in that walk


class Gait:
    name = "gait"
    best_possible = 3.0  # eq. (3)
    gene_names = gait.GENES

    def __init__(self, settings: dict, terrain: str, slope: float):
        self.s, self.terrain, self.slope = settings, terrain, slope
        self.cases = 1

    def box(self):
        return tables.GENE_LOW, tables.GENE_HIGH

    def scenario(self) -> rollout.Scenario:
        return rollout.Scenario(duration=self.s["duration"], terrain=self.terrain)

    def kf_xi(self, speed: float) -> tuple[float, float]:
        return tables.kf_xi_for_speed(speed, bool(self.s["extrapolate"]))

    def template(self, ev, state: ga.GAState, speed: float) -> controller.Individual:
        k_f, xi = self.kf_xi(speed)
        return ev.individuals(state.population, speed, xi, k_f, slope_deg=self.slope)

    def first(self, state: ga.GAState, speed: float) -> ga.GAState:
        return state

    def individuals(self, template: controller.Individual, genes) -> controller.Individual:
        return template.with_genes(genes)

    def compaction(self, segment_s: float):
        """Survivor compaction for this objective's walks: any decided walk stops (a sustained
        lean too, since the paper's fitness floors it)."""
        return population.Compaction(segment_s=segment_s, lean=self.name == "gait")

    def score(self, m: metrics.Metrics, speed, duration: float, overflow) -> Scores:
        f, code, terms = fitness.score(m, speed, duration)
        return Scores(fitness=f, terms=terms, reason=code[:, None],
                      metrics=jax.tree.map(lambda a: a[:, None], m), overflow=overflow)


class Feedback(Gait):
    name = "feedback"
    best_possible = 4.0  # fitness.robust_score
    gene_names = feedback.GAIN_GENE_NAMES

    def __init__(self, settings: dict, nbody: int):
        super().__init__(settings, "flat", 0.0)
        self.table = tables.load_table(settings["table"])
        self.switches = feedback.Switches.parse(settings["feedback"])
        self.set = scenarios.parse(settings["worlds"], nbody)
        self.nbody, self.cases = nbody, len(self.set)

    def box(self):
        _, low, high = zip(*feedback.GAIN_GENES)
        return low, high

    def scenario(self) -> rollout.Scenario:
        return rollout.Scenario(duration=self.s["duration"], feedback=self.switches,
                                terrain=self.set.terrain, vary_body=self.set.vary_body)

    def template(self, ev, state: ga.GAState, speed: float) -> controller.Individual:
        e = self.table.entry(speed)
        pop = state.population.shape[0]
        g = feedback.gains_from_genes(state.population)
        genes = jnp.broadcast_to(jnp.asarray(e.genes, jnp.float32), (pop, len(e.genes)))
        return self.set.individuals(genes, e.xi, e.K_f, self.nbody, gains=g)

    def first(self, state: ga.GAState, speed: float) -> ga.GAState:
        """Individuals 0 and 1 of the first population: the entry's current gains, and gains
        that leave the gait alone."""
        if int(state.generation):
            return state
        start = jnp.stack([
            feedback.genes_from_gains(feedback.entry_gains(self.table.entry(speed))),
            feedback.genes_from_gains(feedback.gains(**feedback.NEUTRAL_GAINS))])
        n = min(2, state.population.shape[0])
        return dataclasses.replace(state, population=state.population.at[:n].set(start[:n]))

    def jittered(self, template: controller.Individual, key) -> controller.Individual:
        """The template with every timed push's onset (not a push at the paper's event) moved
        by one draw per case, uniform within +/- onset_jitter s and the same for every genome:
        each generation walks the set's pushes at other gait phases, common to the population,
        so that selection compares genomes on the same worlds."""
        j, p = float(self.s["onset_jitter"]), template.push
        shift = jax.random.uniform(key, (self.cases,), minval=-j, maxval=j)
        per_robot = jnp.tile(shift, p.start_s.shape[0] // self.cases)[:, None]
        start = jnp.where(world.timed(p), jnp.maximum(p.start_s + per_robot, 0.0), p.start_s)
        return dataclasses.replace(template, push=dataclasses.replace(p, start_s=start))

    def individuals(self, template: controller.Individual, genes) -> controller.Individual:
        g = feedback.gains_from_genes(genes)
        return template.with_gains(jax.tree.map(lambda a: jnp.repeat(a, self.cases, 0), g))

    def score(self, m: metrics.Metrics, speed, duration: float, overflow) -> Scores:
        f, terms, _, code = fitness.robust_score(m, speed, duration, self.cases)
        per = jax.tree.map(lambda a: a.reshape((-1, self.cases) + a.shape[1:]), m)
        return Scores(fitness=f, terms=terms, reason=code, metrics=per, overflow=overflow)

    def gains_json(self, genes) -> dict:
        """The table's `feedback` block: the gains of `genes`, neutral for the controllers the
        search left off (so that any switches replay what it found)."""
        g = feedback.gains_from_genes(jnp.asarray(genes, jnp.float32))
        return feedback.gains_to_json(feedback.neutral_where_off(g, self.switches))


CALIBRATION_S = 8.0  # an open-loop flat walk whose lean from metrics.LEAN_FROM_S on is the
#                      gait's own: three whole periods or more at every Table IV speed


def calibration_scenario() -> rollout.Scenario:
    return rollout.Scenario(duration=CALIBRATION_S)


def gait_lean(m: metrics.Metrics) -> jax.Array:
    """The posture reference of the gaits of calibration walks' Metrics: their mean lean."""
    return metrics.derived(m, CALIBRATION_S)["mean_lean_rad"]


@functools.lru_cache(maxsize=256)
def measured_lean(genes: tuple[float, ...], xi: float, k_f: float) -> float:
    """A gait's own lean (rad), measured as the search measures it, in C MuJoCo (a search on
    MJX measured it there, within float rounding of the engines): what a table entry's
    theta_ref holds."""
    from mjx_cpg import robot

    m = robot.load_model(lean=True)
    acc, _ = rollout.rollout_mujoco(m, robot.RobotIndex.resolve(m), controller.Individual.build(
        genes, xi, k_f), calibration_scenario())
    return float(gait_lean(acc))


# Gains a closed-loop search takes as genes only when its setting says so (else the defaults:
# a 1 s average from the start, no hold); a run folder records each, so older runs resume as
# they were.
OPTIONAL_GAIN_GENES = {"search_posture_tau": (feedback.POSTURE_TAU_GENE,),
                       "search_posture_warmup": (feedback.POSTURE_WARMUP_GENE,),
                       "search_posture_hold": feedback.POSTURE_HOLD_GENES}


class ClosedLoop(Feedback):
    name = "closed-loop"
    best_possible = 5.0  # fitness.closed_loop_score
    gain_genes = feedback.CLOSED_LOOP_GAIN_GENES
    gain_names = tuple(name for name, _, _ in gain_genes)
    gene_names = gait.GENES + gain_names

    def __init__(self, settings: dict, nbody: int):
        super().__init__(settings, nbody)
        for flag, genes in OPTIONAL_GAIN_GENES.items():
            if settings.get(flag):
                self.gain_genes = self.gain_genes + genes
        self.gain_names = tuple(name for name, _, _ in self.gain_genes)
        self.gene_names = gait.GENES + self.gain_names
        flat = [i for i, c in enumerate(self.set.cases) if c.group == "flat"]
        if not flat or len(self.set) < 2:
            raise ValueError("a closed-loop world set needs the flat world and at least one "
                             "other")
        self.flat = flat[0]

    def box(self):
        _, low, high = zip(*self.gain_genes)
        return (*map(float, tables.GENE_LOW), *low), (*map(float, tables.GENE_HIGH), *high)

    def gains(self, genes) -> feedback.Gains:
        return feedback.gains_from_genes(genes[..., len(gait.GENES):], self.gain_names)

    def template(self, ev, state: ga.GAState, speed: float) -> controller.Individual:
        k_f, xi = self.kf_xi(speed)
        genes = state.population
        return self.set.individuals(genes[:, :len(gait.GENES)], xi, k_f, self.nbody,
                                    gains=self.gains(genes))

    def first(self, state: ga.GAState, speed: float) -> ga.GAState:
        """Individuals 0, 1 and 2 of the first population: the table's gait for the speed with
        its gains, with gains that leave the gait alone, and with posture and phase resetting
        centred on it (feedback.CENTRED_SEED_GAINS)."""
        if int(state.generation):
            return state
        e = self.table.entry(speed)
        gait_genes = jnp.asarray(e.genes, jnp.float32)
        seeds = (feedback.entry_gains(e), feedback.gains(**feedback.NEUTRAL_GAINS),
                 feedback.gains(**feedback.CENTRED_SEED_GAINS))
        start = jnp.stack([jnp.concatenate([gait_genes, feedback.genes_from_gains(
            g, self.gain_genes)]) for g in seeds])
        low, high = map(jnp.asarray, self.box())
        n = min(len(seeds), state.population.shape[0])
        return dataclasses.replace(state, population=state.population.at[:n].set(
            jnp.clip(start[:n], low, high)))

    def individuals(self, template: controller.Individual, genes) -> controller.Individual:
        rep = lambda a: jnp.repeat(a, self.cases, 0)  # noqa: E731
        walked = template.with_genes(rep(genes[:, :len(gait.GENES)]))
        return walked.with_gains(jax.tree.map(rep, self.gains(genes)))

    def calibration(self, template: controller.Individual, genes) -> controller.Individual:
        """The open-loop flat walks (one a genome) whose leans are the genomes' theta_ref."""
        one = jax.tree.map(lambda a: a[::self.cases], template)
        return controller.Individual.build(genes[:, :len(gait.GENES)], one.gait.xi,
                                           one.gait.k_f)

    def with_reference(self, inds: controller.Individual, lean) -> controller.Individual:
        """`inds` (P x S robots) with each genome's posture reference: its gait's lean (P,)."""
        ref = jnp.repeat(jnp.asarray(lean, jnp.float32), self.cases, 0)
        return inds.with_gains(dataclasses.replace(inds.gains, theta_ref=ref))

    def score(self, m: metrics.Metrics, speed, duration: float, overflow) -> Scores:
        f, terms, code = fitness.closed_loop_score(m, speed, duration, self.cases, self.flat)
        per = jax.tree.map(lambda a: a.reshape((-1, self.cases) + a.shape[1:]), m)
        return Scores(fitness=f, terms=terms, reason=code, metrics=per, overflow=overflow)

    def gains_json(self, genes, lean: float) -> dict:
        """The table entry's `feedback` block: the genome's gains, theta_ref its gait's lean."""
        g = self.gains(jnp.asarray(genes, jnp.float32))
        g = dataclasses.replace(feedback.neutral_where_off(g, self.switches),
                                theta_ref=jnp.asarray(lean, jnp.float32))
        return feedback.gains_to_json(g)


def make(settings: dict, terrain: str, slope: float, nbody: int) -> Gait:
    kind = settings.get("evolve", "gait")
    if kind == "feedback":
        return Feedback(settings, nbody)
    if kind == "closed-loop":
        return ClosedLoop(settings, nbody)
    return Gait(settings, terrain, slope)


_STEPS: dict = {}


def steps(obj: Gait, cfg: ga.GAConfig):
    """(ask, tell), jitted, of one objective kind, scenario count and GA setting (cached):
    ask(rng, state, template) -> (genes, individuals to walk); tell(state, genes, metrics,
    overflow, speed) -> (state, Scores). A generation is ask -> PopulationEvaluator.walk ->
    tell, on every backend; several GA runs walk their individuals in one call between."""
    jitter = float(obj.s.get("onset_jitter", 0.0))
    key = (obj.name, obj.cases, getattr(obj, "flat", None), obj.s["duration"], jitter, cfg)
    #                                                           (all the steps read of obj)
    if key not in _STEPS:
        def ask(rng, state, template):
            genes = ga.ask(rng, state, cfg)
            if jitter:  # its own stream: the GA's draws are those of a run without it
                template = obj.jittered(template, jax.random.fold_in(rng, 1))
            return genes, obj.individuals(template, genes)

        def tell(state, genes, m, overflow, speed):
            scores = obj.score(m, speed, obj.s["duration"], overflow)
            return ga.tell(state, genes, scores.fitness, cfg), scores

        _STEPS[key] = (jax.jit(ask), jax.jit(tell))
    return _STEPS[key]


def best_walks(scores: Scores, i: int, duration: float, names) -> dict:
    """Per-case summary of individual i's walks (name -> metrics.summary subset)."""
    out = {}
    for s, name in enumerate(names):
        q = metrics.summary(jax.tree.map(lambda a: a[i, s], scores.metrics), duration)
        out[name] = {"fell": q["fell"], "fall_time_s": q["fall_time_s"],
                     "velocity_cm_s": q["velocity_cm_s"],
                     "reason": fitness.REASONS[int(np.asarray(scores.reason)[i, s])]}
    return out
