"""The C MuJoCo check of a shipped table, shared by the tests of the built-in tables."""

import jax
import jax.numpy as jnp
import numpy as np

from mjx_cpg import api, controller, feedback, fitness, metrics, rollout, tables

DURATION = 30.0


def c_mujoco_checks(t: tables.ParamTable, closed_loop: bool = False) -> list[dict]:
    """Every entry of `t` walked together on flat ground for 30 s in C MuJoCo through the
    package's evaluator (with `closed_loop`, every controller with the entry's own gains): per
    entry, the check evolve records (`evolution.walks` reads it)."""
    arr = lambda f: np.asarray([f(e) for e in t.entries], np.float32)  # noqa: E731
    gains = (jax.tree.map(lambda *a: jnp.stack(a), *[feedback.entry_gains(e) for e in t.entries])
             if closed_loop else None)
    inds = controller.Individual.build(arr(lambda e: e.genes), arr(lambda e: e.xi),
                                       arr(lambda e: e.K_f), gains=gains)
    sc = rollout.Scenario(duration=DURATION, feedback=feedback.Switches.parse(
        "all" if closed_loop else "none"))
    r = api.evaluator(sc, "mujoco").evaluate(inds, arr(lambda e: e.speed_cm_s))
    velocity = np.asarray(metrics.derived(r.metrics, DURATION)["velocity_cm_s"])
    return [{"check_reason_c_mujoco": fitness.REASONS[int(r.reason[k])],
             "check_fitness_c_mujoco": float(r.fitness[k]),
             "check_velocity_cm_s_c_mujoco": float(velocity[k])} for k in range(len(t.entries))]
