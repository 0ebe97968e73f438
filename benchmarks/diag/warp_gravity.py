"""Which MJX-Warp call fails: per-world gravity, forward in the vmap, or both (diagnostic)."""
import traceback
import jax, jax.numpy as jnp, numpy as np
from mjx_cpg import population, rollout, robot, world, controller, tables
ev = population.PopulationEvaluator(rollout.Scenario(duration=0.2), impl="warp")
mjx, mx, idx = ev._mjx, ev._mx, ev.idx
N = 64
d0 = ev.initial_data(N)
G = jax.vmap(lambda a: world.gravity(world.ground(a)))(jnp.linspace(-10, 10, N))

def steps(m, d):
    return jax.lax.fori_loop(0, 10, lambda _, d: mjx.step(m, d), d).qpos[2]

variants = {
    "plain": lambda g: steps(mx, d0),
    "gravity": lambda g: steps(mx.replace(opt=mx.opt.replace(gravity=g)), d0),
    "forward": lambda g: steps(mx, mjx.forward(mx, d0)),
    "gravity+forward": lambda g: (lambda m: steps(m, mjx.forward(m, d0)))(
        mx.replace(opt=mx.opt.replace(gravity=g))),
}
for name, fn in variants.items():
    try:
        z = np.asarray(jax.block_until_ready(jax.jit(jax.vmap(fn))(G)))
        print(name, "ok", z[:3], z[-3:])
    except Exception as e:
        print(name, "FAILED", type(e).__name__, str(e)[:300])
e = tables.paper_table().entry(5.0)
inds = controller.Individual.build(np.tile(np.asarray(e.genes, np.float32), (N, 1)), e.xi, e.K_f,
                                   slope_deg=np.linspace(-10, 10, N).astype(np.float32))
try:
    r = ev.evaluate(inds, 5.0)
    print("evaluator ok", np.asarray(r.metrics.last_pos[:3, 0]))
except Exception as ex:
    print("evaluator FAILED", str(ex)[:300])
