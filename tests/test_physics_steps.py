"""A control tick's physics steps in one MJX-Warp call, and the model's single-valued static
fields passed in rather than built before each call (physics_steps.py), are the same steps: on
Warp's CPU device, bit for bit against one `mjx.step` call per step."""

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

    fields = physics_steps.hoisted_fields(ev._mx)
    assert len(fields) > 10  # MJX keeps many single-valued model fields as numpy arrays

    def walk(fused, hoisted):
        def tick(d):
            f = physics_steps.hoisted_fields(ev._mx) if hoisted else None
            return jax.vmap(lambda d: physics_steps.mjx_steps(ev._mx, d, 3, fused, f))(d)
        tick, d = jax.jit(tick), ds
        for _ in range(8):
            d = tick(d)
        return d

    one = walk(False, False)  # one mjx.step call per step
    assert float(jnp.abs(one.qpos - ds.qpos).max()) > 1e-4  # the robots moved
    for fused, hoisted in ((True, False), (False, True), (True, True)):
        other = walk(fused, hoisted)
        np.testing.assert_array_equal(np.asarray(other.time), np.asarray(one.time))
        for name in ("qpos", "qvel", "sensordata", "xmat", "geom_xmat"):
            np.testing.assert_array_equal(np.asarray(getattr(other, name)),
                                          np.asarray(getattr(one, name)),
                                          err_msg=f"{name}, fused {fused}, hoisted {hoisted}")
        np.testing.assert_array_equal(np.asarray(other._impl.overflow),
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
