"""Per-robot model fields on MJX-Warp against MJX-JAX and C MuJoCo (diagnostic).

1. Four walks of the paper's 5 cm/s gait for a few seconds, vary_body on: nominal; sole friction
   0.88; link masses perturbed (scenarios.bodies); both. Prints how far each got per engine.
2. The workspace switched on / off per robot (its pairs' margin): the robot set down on the
   workspace's top (x = 0.8 m), 100 physics steps: where the torso ends up."""
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjx_cpg import controller, population, robot, rollout, scenarios, tables, world

seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 4.0
impls = sys.argv[2].split(",") if len(sys.argv) > 2 else ["warp", "jax", "mujoco"]
e = tables.paper_table().entry(5.0)
nbody = robot.load_model().nbody
mass = jnp.asarray(scenarios.bodies(1, nbody)[0][0], jnp.float32)
ones = jnp.ones(nbody)
P = 4
inds = controller.Individual.build(
    np.tile(np.asarray(e.genes, np.float32), (P, 1)), e.xi, e.K_f,
    ground=world.Ground(slope_deg=jnp.zeros(P), friction=jnp.asarray([1.0, 0.88, 1.0, 0.88]),
                        terrain_on=jnp.ones(P)),
    mass_scale=jnp.stack([ones, ones, mass, mass]))
sc = rollout.Scenario(duration=seconds, vary_body=True)
for impl in impls:
    ev = population.PopulationEvaluator(sc, impl=impl)
    t = time.perf_counter()
    r = ev.evaluate(inds, 5.0)
    print(f"{impl:7s} {time.perf_counter() - t:5.1f} s  max_x (nominal, friction, mass, both):",
          np.asarray(r.metrics.max_x).round(5).tolist(), flush=True)

for impl in [i for i in impls if i != "mujoco"]:
    ev = population.PopulationEvaluator(rollout.Scenario(duration=0.1, terrain="workspace"),
                                        impl=impl)
    mx, idx, mjx = ev._mx, ev.idx, ev._mjx
    d0 = ev.initial_data(2)
    d0 = d0.replace(qpos=d0.qpos.at[0].set(0.8).at[2].add(world.WORKSPACE.rise))
    two = controller.Individual.build(
        np.tile(np.asarray(e.genes, np.float32), (2, 1)), e.xi, e.K_f,
        ground=world.Ground(slope_deg=jnp.zeros(2), friction=jnp.ones(2),
                            terrain_on=jnp.asarray([1.0, 0.0])))
    def drop(ind):
        own = rollout.robot_fields(ind, mx, idx, ev.scenario)
        g = own.pop("opt.gravity")
        mm = mx.replace(opt=mx.opt.replace(gravity=g), **own)
        d = jax.lax.fori_loop(0, 100, lambda _, d: mjx.step(mm, d), d0)
        return d.qpos[2]

    z = jax.block_until_ready(jax.jit(jax.vmap(drop))(two))
    print(impl, "torso z after 0.5 s on the workspace top, terrain on / off:",
          np.asarray(z).round(4).tolist(), flush=True)
