"""A control tick's physics steps in one MJX-Warp call (physics_steps.py) are the same steps:
on Warp's CPU device, bit for bit against one `mjx.step` call per step."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_cpg import physics_steps, population, rollout

pytest.importorskip("warp")


def test_fused_steps_equal_one_call_per_step_bit_for_bit():
    ev = population.PopulationEvaluator(rollout.Scenario(duration=0.1), impl="warp")
    assert physics_steps.fused_supported() and physics_steps.is_warp(ev._mx)
    d0 = ev.initial_data(3)
    # three robots pushed apart by different controls, so each world's contacts differ
    ds = jax.vmap(lambda u: d0.replace(ctrl=d0.ctrl + u))(jnp.array([-0.2, 0.0, 0.3]))

    def walk(fused):
        tick = jax.jit(jax.vmap(lambda d: physics_steps.mjx_steps(ev._mx, d, 3, fused)))
        d = ds
        for _ in range(8):
            d = tick(d)
        return d

    one, fused = walk(False), walk(True)
    assert float(jnp.abs(one.qpos - ds.qpos).max()) > 1e-4  # the robots moved
    np.testing.assert_array_equal(np.asarray(fused.time), np.asarray(one.time))
    for name in ("qpos", "qvel", "sensordata", "xmat", "geom_xmat"):
        np.testing.assert_array_equal(np.asarray(getattr(fused, name)),
                                      np.asarray(getattr(one, name)), err_msg=name)
    np.testing.assert_array_equal(np.asarray(fused._impl.overflow),
                                  np.asarray(one._impl.overflow))


def test_warp_options_reach_the_model_and_unknown_ones_are_refused():
    import warp
    opt = population.parse_warp_opt("graph_mode=warp_staged, deterministic=ALL")
    assert opt == {"graph_mode": warp.JaxCallableGraphMode.WARP_STAGED, "deterministic": 7}
    ev = population.PopulationEvaluator(rollout.Scenario(duration=0.1), impl="warp",
                                        warp_opt={"deterministic": 1})
    assert int(ev._mx.opt._impl.deterministic) == 1
    with pytest.raises(ValueError, match="no block size or option"):
        population.PopulationEvaluator(rollout.Scenario(duration=0.1), impl="warp",
                                       warp_opt={"no_such_option": 1})
    with pytest.raises(ValueError, match="KEY=VALUE"):
        population.parse_warp_opt("deterministic")


def test_warp_graph_count_sums_every_callable_of_mjx(monkeypatch):
    """The count reads MJX's registry of Warp callables, each with its cache of captured graphs
    (none off the GPU): a callable registered after another adds its own."""
    from types import SimpleNamespace

    from mujoco.mjx.warp import ffi
    registry = {("step",): SimpleNamespace(captures={1: "g", 2: "g"}),
                ("step2",): SimpleNamespace(captures={3: "g"})}
    monkeypatch.setattr(ffi, "_JAX_CALLABLE_VARIADIC_TUPLE_REGISTRY", registry)
    assert physics_steps.warp_graph_count() == 3
    registry[("forward",)] = SimpleNamespace(captures={4: "g", 5: "g"})
    assert physics_steps.warp_graph_count() == 5
    assert sorted(physics_steps.warp_graph_counts()) == [1, 2, 2]
