"""A control tick's physics steps in one MJX-Warp call, and the model's fields taken from one
byte buffer made before the loop rather than from an FFI buffer each (physics_steps.py), are the
same steps: on Warp's CPU device, bit for bit against one `mjx.step` call per step."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_cpg import physics_steps, population, rollout

pytest.importorskip("warp")


def _evaluator_and_robots():
    ev = population.PopulationEvaluator(rollout.Scenario(duration=0.1), impl="warp")
    d0 = ev.initial_data(3)
    # three robots pushed apart by different controls, so each world's contacts differ
    return ev, jax.vmap(lambda u: d0.replace(ctrl=d0.ctrl + u))(jnp.array([-0.2, 0.0, 0.3]))


def test_fused_and_packed_steps_equal_one_call_per_step_bit_for_bit():
    ev, ds = _evaluator_and_robots()
    assert physics_steps.fused_supported() and physics_steps.is_warp(ev._mx)

    def walk(fused, packed):
        def tick(d):
            pm = physics_steps.packed_model(ev._mx, rollout.PER_ROBOT_FIELDS) if packed else None
            return jax.vmap(lambda d: physics_steps.mjx_steps(ev._mx, d, 3, fused, pm))(d)
        tick, d = jax.jit(tick), ds
        for _ in range(8):
            d = tick(d)
        return d

    one = walk(False, False)  # one mjx.step call per step
    assert float(jnp.abs(one.qpos - ds.qpos).max()) > 1e-4  # the robots moved
    for fused, packed in ((True, False), (False, True), (True, True)):
        other = walk(fused, packed)
        np.testing.assert_array_equal(np.asarray(other.time), np.asarray(one.time))
        for name in ("qpos", "qvel", "sensordata", "xmat", "geom_xmat"):
            np.testing.assert_array_equal(np.asarray(getattr(other, name)),
                                          np.asarray(getattr(one, name)),
                                          err_msg=f"{name}, fused {fused}, packed {packed}")
        np.testing.assert_array_equal(np.asarray(other._impl.overflow),
                                      np.asarray(one._impl.overflow))
    # the packed calls read far fewer buffer addresses: the model's fields come in one
    arrays = {fn.__name__: len(fc.array_input_indices)
              for fn, fc in physics_steps.warp_callables().items()}
    assert arrays["_step3_shim"] > 500 and arrays["_step3_shim_packed"] < 250, arrays
    assert arrays["_step1_shim_packed"] == arrays["_step3_shim_packed"]


def test_packed_model_leaves_out_per_robot_fields_and_refuses_a_batched_buffer():
    ev, ds = _evaluator_and_robots()
    packed = physics_steps.packed_model(ev._mx, rollout.PER_ROBOT_FIELDS)
    names = {name for name, _, _ in packed.layout}
    assert not names & {"opt__gravity", "body_mass", "pair_friction"}
    assert {"body_pos", "geom_size", "dof_damping"} <= names
    offsets = [off for _, off, _ in packed.layout]
    assert all(off % physics_steps.PACK_ALIGN == 0 for off in offsets)
    assert all(a + n <= b for (_, a, n), b in zip(packed.layout, offsets[1:]))
    assert packed.data.shape[0] >= packed.layout[-1][1] + packed.layout[-1][2]
    # only fields that Warp's annotation of the parameter can view are packed
    import warp as wp
    fits = physics_steps._view_fits
    assert fits(np.zeros((5, 3), np.float32), wp.array(dtype=wp.vec3))
    assert not fits(np.zeros((5, 2), np.float32), wp.array(dtype=wp.vec3))
    assert not fits(np.zeros(5, np.float32), wp.array(dtype=wp.int32))
    assert fits(np.zeros(5, np.float64), wp.array(dtype=wp.float32))  # as XLA holds it
    assert not fits(np.zeros(5, np.int32), int)
    # a buffer made per robot (say, from a per-robot mass) cannot serve a batched call
    batched = jax.tree.map(lambda x: jnp.stack([x] * 3), packed)
    with pytest.raises(ValueError, match="per_robot"):
        jax.vmap(lambda d, pm: physics_steps.mjx_steps(ev._mx, d, 1, False, pm))(ds, batched)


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
