"""Scenario sets: the worlds a gait (or a set of feedback gains) is judged on, walked as one batch.

A set is a tuple of `Case`s. `ScenarioSet.individuals` turns P parameter sets into P x S robots
(individual-major: robot i * S + s walks case s of individual i), each with the case's ground,
pushes and body, so one batched rollout walks every individual in every world. One model serves
every case: on a set with the workspace the model has it, and the other cases bury it under the
floor (`world.Ground.terrain_on`); on a set with perturbed bodies each robot's sole friction and
masses act (`rollout.Scenario.vary_body`).

Items (the command line's `--worlds`; `parse`):
    flat                    the flat floor
    slope:DEG               a uniform slope (+ = ascent)
    workspace               the paper's workspace (Fig. 3)
    push:F,D,AZ,WHEN        a head push on flat ground (world.parse_push; `push:paper`)
    body:N[:SEED]           N bodies perturbed at random on flat ground: every link's mass and
                            inertia by a factor in 1 +/- MASS_SPREAD, the sole friction in
                            FRICTION_RANGE (drawn from a fixed seed, BODY_SEED unless given)
    slope:DEG+push:...      a push on a slope (a ground item and a push item joined by '+')
    search                  the gains search's default set (SEARCH_ITEMS)
    closed-loop             the closed-loop search's default set (CLOSED_LOOP_ITEMS)
    held-out                cases the closed-loop search never walks (HELD_OUT_ITEMS)
    held-out:SEED           a fresh draw of them: their pushes and bodies from SEED
                            (held_out_items)
    quick                   a CPU-sized set (QUICK_ITEMS)

The closed-loop search walks slopes of 4, 8 and 12 degrees, pushes at the paper's event and at
two other phases from the four sector centres, and bodies of BODY_SEED; the held-out set has the
slopes between them, pushes at random onsets and azimuths between the sectors, bodies of
another seed, and slopes with a push (`robustness` reports both sets apart).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from mjx_cpg import controller, world

MASS_SPREAD = 0.10
FRICTION_RANGE = (0.6, 1.2)
BODY_SEED = 20261216
PUSH_TIME_S = 10.0  # pushes at fixed times come after the gait has settled, like the paper's


def _phase_pushes(quarters=(1, 2, 3)) -> tuple[str, ...]:
    """Pushes from each azimuth at instants `quarters` of a 5 cm/s gait period after 10 s (the
    event itself is the fourth phase; the gait's phase at a fixed time differs by gait and
    feedback: together they cover the cycle)."""
    from mjx_cpg.standalone import PERIOD_KF1
    from mjx_cpg.tables import kf_xi_for_speed

    quarter = PERIOD_KF1 * kf_xi_for_speed(5.0)[0] / 4
    return tuple(f"push:25,0.1,{az},{PUSH_TIME_S + k * quarter:.3f}"
                 for az in (0, 90, 180, 270) for k in quarters)


SEARCH_ITEMS = ("flat", *(f"slope:{d}" for d in (-15, -10, -5, 5, 10, 15)), "workspace",
                *(f"push:{f},0.1,{az},support" for f in (20, 35) for az in (0, 90, 180, 270)),
                *_phase_pushes(), "body:6")
CLOSED_LOOP_ITEMS = ("flat", *(f"slope:{d}" for d in (-12, -8, -4, 4, 8, 12)), "workspace",
                     *(f"push:{f},0.1,{az},support" for f in (25, 35) for az in (0, 90, 180, 270)),
                     *_phase_pushes((1, 3)), "body:4")
HELD_OUT_SEED = 20261222


def held_out_items(seed: int = HELD_OUT_SEED) -> tuple[str, ...]:
    """Cases the closed-loop search never walks, drawn from `seed` (HELD_OUT_SEED: the set
    `held-out`; another seed: a fresh draw of the same kinds): every integer slope within +/-15
    degrees but the searched ones; 25 N pushes at random onsets 8..20 s and azimuths at least 15
    degrees from a sector centre; 0.1 s pushes of 15-30 N at the paper's event from between the
    sectors; six bodies of another seed than the search's; slopes of 3, 6 and 9 degrees with the
    paper's push from the side. Only the pushes and the bodies change with the seed."""
    if seed == BODY_SEED:
        raise ValueError(f"held-out seed {seed} is the searched bodies' seed: pick another")
    rng = np.random.default_rng(seed)
    searched = {0, 4, 8, 12, -4, -8, -12}
    slopes = [f"slope:{d}" for d in range(-15, 16) if d not in searched]
    az = lambda: (90 * rng.integers(4) + rng.uniform(15, 75)) % 360  # noqa: E731
    onset = [f"push:25,0.1,{az():.1f},{rng.uniform(8, 20):.2f}" for _ in range(12)]
    forces = [f"push:{rng.uniform(15, 30):.1f},0.1,{az():.1f},support" for _ in range(6)]
    combined = [f"slope:{d}+push:25,0.1,{a},support" for d in (-9, -6, -3, 3, 6, 9)
                for a in ((90,) if d > 0 else (270,))]
    bodies_seed = BODY_SEED + 1 if seed == HELD_OUT_SEED else seed
    return (*slopes, *onset, *forces, f"body:6:{bodies_seed}", *combined)


HELD_OUT_ITEMS = held_out_items()
QUICK_ITEMS = ("flat", "slope:10", "slope:-10", "workspace", "push:paper", "body:1")
SETS = {"search": SEARCH_ITEMS, "closed-loop": CLOSED_LOOP_ITEMS, "held-out": HELD_OUT_ITEMS,
        "quick": QUICK_ITEMS}


@dataclasses.dataclass(frozen=True)
class Case:
    """One world: its ground, pushes (K = 1) and body."""

    name: str
    group: str  # flat, slope, workspace, push, body, slope+push
    ground: world.Ground
    push: world.Push
    mass_scale: np.ndarray | None = None  # (nbody,) per body; None: the model's masses


@dataclasses.dataclass(frozen=True)
class ScenarioSet:
    cases: tuple[Case, ...]

    def __len__(self) -> int:
        return len(self.cases)

    @property
    def terrain(self) -> str:
        """The model's terrain: the workspace if any case walks on it."""
        return "workspace" if any(c.group == "workspace" for c in self.cases) else "flat"

    @property
    def vary_body(self) -> bool:
        return any(c.mass_scale is not None for c in self.cases)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.cases)

    def stacked(self, nbody: int):
        """(Ground, Push, mass_scale) with a leading case axis (S, ...)."""
        stack = lambda *a: jnp.stack([jnp.asarray(x, jnp.float32) for x in a])  # noqa: E731
        ground = jax.tree.map(stack, *(c.ground for c in self.cases))
        push = jax.tree.map(stack, *(c.push for c in self.cases))
        mass = np.stack([np.ones(nbody) if c.mass_scale is None else c.mass_scale
                         for c in self.cases]).astype(np.float32)
        return ground, push, jnp.asarray(mass)

    def individuals(self, genes, xi, k_f, nbody: int, k5=0.0, gains=None):
        """P x S robots (individual-major) for genes (P, 10) or (10,) and gains (batch (P,) or
        one set): every parameter set in every case."""
        genes = jnp.atleast_2d(jnp.asarray(genes, jnp.float32))
        p, s = genes.shape[0], len(self)
        ground, push, mass = self.stacked(nbody)
        tile = lambda a: jnp.tile(a, (p,) + (1,) * (a.ndim - 1))  # noqa: E731
        rep = lambda a: jnp.repeat(a, s, axis=0)  # noqa: E731
        if gains is not None and jnp.ndim(gains.k1) == 1:
            gains = jax.tree.map(rep, gains)
        return controller.Individual.build(
            rep(genes), xi, k_f, k5, gains=gains, push=jax.tree.map(tile, push),
            ground=jax.tree.map(tile, ground), mass_scale=tile(mass))


def bodies(n: int, nbody: int, seed: int = BODY_SEED) -> list[tuple[np.ndarray, float]]:
    """n perturbed bodies: (mass factor per body (nbody,), sole friction), from a fixed seed."""
    rng = np.random.default_rng(seed)
    return [(rng.uniform(1 - MASS_SPREAD, 1 + MASS_SPREAD, nbody), rng.uniform(*FRICTION_RANGE))
            for _ in range(n)]


def _body_item(raw: str) -> tuple[int, int]:
    """(N, seed) of 'body:N' or 'body:N:SEED'."""
    fields = raw.strip().split(":")[1:]
    try:
        n = int(fields[0])
        seed = int(fields[1]) if len(fields) == 2 else BODY_SEED
    except (ValueError, IndexError):
        n = 0
    if n < 1 or len(fields) > 2:
        raise ValueError(f"world {raw!r}: body:N[:SEED] needs whole numbers, N >= 1")
    return n, seed


def _held_out_seed(raw: str) -> int:
    """SEED of 'held-out:SEED'."""
    try:
        return int(raw.strip().split(":", 1)[1])
    except ValueError:
        raise ValueError(f"world {raw!r}: held-out:SEED needs a whole number") from None


def _combined(raw: str, nbody: int) -> Case:
    """'slope:DEG+push:...': the push on that ground."""
    parts = raw.split("+")
    if len(parts) != 2:
        raise ValueError(f"world {raw!r}: join one ground item and one push item with '+'")
    ground, push = (parse([p], nbody).cases[0] for p in parts)
    if ground.group not in ("flat", "slope") or push.group != "push":
        raise ValueError(f"world {raw!r}: a combined world is a slope (or flat) '+' a push")
    return Case(f"{ground.name} + {push.name}", "slope+push", ground.ground, push.push)


def parse(items, nbody: int) -> ScenarioSet:
    """A ScenarioSet from command-line items (module docstring); ValueError on a bad item or an
    empty set."""
    cases: list[Case] = []
    no_push = world.push()
    for raw in items:
        item = raw.strip().lower()
        if item in SETS:
            cases += parse(SETS[item], nbody).cases
        elif item.startswith("held-out:"):
            cases += parse(held_out_items(_held_out_seed(raw)), nbody).cases
        elif "+" in item:
            cases.append(_combined(raw, nbody))
        elif item in ("flat", "workspace") or item.startswith("slope:"):
            terrain, slope = world.parse_world(item)
            group = "slope" if slope else terrain
            name = f"slope {slope:+g} deg" if slope else terrain
            cases.append(Case(name, group, world.ground(slope, terrain_on=float(
                terrain == "workspace")), no_push))
        elif item.startswith("push:"):
            text = raw.strip()[len("push:"):]
            p = world.parse_push(text)
            cases.append(Case(f"push {text}", "push", world.ground(terrain_on=0.0), p))
        elif item.startswith("body:"):
            n, seed = _body_item(raw)
            for k, (mass, mu) in enumerate(bodies(n, nbody, seed)):
                tag = "" if seed == BODY_SEED else f" seed {seed}"
                cases.append(Case(f"body {k + 1}{tag} (friction {mu:.2f})", "body",
                                  world.ground(friction=mu, terrain_on=0.0), no_push, mass))
        else:
            raise ValueError(f"unknown world {raw!r} (use flat, slope:DEG, workspace, "
                             f"push:F,D,AZ,WHEN, body:N[:SEED], slope:DEG+push:..., "
                             f"held-out:SEED or {', '.join(SETS)})")
    if not cases:
        raise ValueError("the scenario set is empty: give at least one world")
    return ScenarioSet(tuple(cases))
