"""The physics steps of one control tick (rollout.mjx_advance).

MJX-JAX steps them one `mjx.step` at a time. On MJX-Warp every `mjx.step` is one call from XLA
into Warp, and a call costs a fixed time whatever the batch: Warp's FFI handler is Python that
reads each of the step's ~500 buffer addresses before it replays the step's CUDA graph, and MJX
then rebuilds the rotation matrices in JAX. `fused=True` runs all n steps of a tick in ONE Warp
call, one CUDA graph holding n `mujoco_warp.step`s: the same kernels on the same buffers in the
same order, so the same numbers, with one call's fixed cost per tick instead of n.

MJX's Warp bindings offer no n-step call, so `_warp_step` builds one from MJX's own
`step` binding: the same FFI shim and the same buffer lists, with the shim's `mujoco_warp.step`
run n times. It depends on how mujoco-mjx 4.1.0 writes that binding (a module-level
`_step_shim`, wrapped by `ffi.format_args_for_warp`, called from `_step_jax_impl`);
`fused_supported()` says whether the installed MJX still does.

The same binding takes the model's single-valued static fields as arguments (`hoisted_fields`).
MJX keeps many model fields as numpy arrays, constants of the compiled walk; XLA builds each
single-valued one again before every Warp call inside the tick's loop. Made once before the
loop (behind an optimization barrier, so that XLA cannot fold them back into constants) and
passed in, they cost nothing per call; the binding reads them through `_ModelView`.
"""

from __future__ import annotations

import dataclasses
import functools
import types

import jax
import jax.numpy as jnp
import numpy as np

from mjx_cpg.robot import import_mjx


def _warp_forward():
    from mujoco.mjx.warp import forward  # noqa: PLC0415 (needs warp-lang)
    return forward


def fused_supported() -> bool:
    """Whether the installed MJX-Warp binding has the shape `_warp_step` rebuilds."""
    try:
        fw = _warp_forward()
    except ImportError:
        return False
    return (callable(getattr(fw, "_step_jax_impl", None))
            and callable(getattr(getattr(fw, "_step_shim", None), "__wrapped__", None)))


def _clone(fn, name: str, **globals_):
    """fn with some of its module globals replaced (same code, signature and annotations)."""
    g = types.FunctionType(fn.__code__, {**fn.__globals__, **globals_}, name, fn.__defaults__,
                           fn.__closure__)
    g.__annotations__ = dict(fn.__annotations__)
    g.__kwdefaults__ = fn.__kwdefaults__
    g.__module__ = fn.__module__
    g.__qualname__ = name
    return g


class _RepeatedStep:
    """Stands in for the mujoco_warp module inside the cloned shim: `step` runs n times."""

    def __init__(self, mjwarp, n: int):
        self._mjwarp, self._n = mjwarp, n

    def __getattr__(self, name):
        return getattr(self._mjwarp, name)

    def step(self, m, d):
        for _ in range(self._n):
            self._mjwarp.step(m, d)


class _ModelView:
    """An MJX model whose fields named in `fields` ("name" or "_impl.name") read from it."""

    def __init__(self, m, fields: dict, prefix: str = ""):
        self.__dict__["_view"] = (m, fields, prefix)

    def __getattr__(self, name):
        m, fields, prefix = self.__dict__["_view"]
        if prefix + name in fields:
            return fields[prefix + name]
        if name == "_impl" and not prefix:
            return _ModelView(m._impl, fields, "_impl.")
        return getattr(m, name)


def hoisted_fields(mx) -> dict:
    """The static numpy fields of an MJX-Warp model that hold one value throughout (of mx and
    mx._impl), as arrays behind an optimization barrier: call it before the tick's loop and
    pass the result to every mjx_steps of the loop. {} for MJX-JAX, or where the installed
    MJX's binding is not the one `_warp_step` rebuilds (its own step then runs)."""
    if not (is_warp(mx) and fused_supported()):
        return {}
    fields = {}
    for prefix, obj in (("", mx), ("_impl.", mx._impl)):
        for f in dataclasses.fields(obj):
            v = getattr(obj, f.name)
            if isinstance(v, np.ndarray) and v.size > 1 and (v == v.flat[0]).all():
                fields[prefix + f.name] = jnp.asarray(v)
    return jax.lax.optimization_barrier(fields)


@functools.cache
def _warp_step(n: int):
    """step(m, d, fields) for MJX-Warp (vmappable like mjx.step) that advances n physics steps
    in one Warp FFI call, reading the model's `fields` (hoisted_fields) from the argument."""
    fw = _warp_forward()
    from mujoco.mjx.warp import ffi  # noqa: PLC0415
    shim = ffi.format_args_for_warp(_clone(fw._step_shim.__wrapped__, f"_step{n}_shim",
                                           mjwarp=_RepeatedStep(fw.mjwarp, n)))
    impl = _clone(fw._step_jax_impl, f"_step{n}_jax_impl", _step_shim=shim)

    @jax.custom_batching.custom_vmap
    @ffi.marshal_jax_warp_callable
    def step(m, d, fields):
        return impl(_ModelView(m, fields), d)

    @step.def_vmap
    @ffi.marshal_custom_vmap
    def step_vmap(unused_axis_size, is_batched, m, d, fields):
        return step(m, d, fields), is_batched[1]

    return step


def is_warp(mx) -> bool:
    """Whether mx is an MJX model of the Warp implementation."""
    return getattr(mx, "impl", None) == import_mjx().Impl.WARP


def mjx_steps(mx, d, n: int, fused: bool = False, fields: dict | None = None):
    """d after n physics steps of model mx (one robot; vmap it). MJX-Warp only: `fused`, the n
    steps in one Warp call; `fields` (hoisted_fields, made before the loop), the model's
    single-valued static fields passed in rather than built before each call. The same result
    either way (tests/test_physics_steps.py)."""
    if is_warp(mx) and (fields or (fused and n > 1)):
        from mujoco.mjx._src import support  # noqa: PLC0415
        fields = fields or {}
        if fused:
            return support.sync_warp_xmat(_warp_step(n)(mx, d, fields))
        step = _warp_step(1)
        return jax.lax.fori_loop(0, n, lambda _, d: support.sync_warp_xmat(step(mx, d, fields)),
                                 d)
    mjx = import_mjx()
    return jax.lax.fori_loop(0, n, lambda _, d: mjx.step(mx, d), d)


def warp_callables() -> dict:
    """The Warp FFI callables MJX has registered so far, keyed by the Python function each
    wraps (MJX's private registry: the one place this module reads it; {} without Warp)."""
    try:
        from mujoco.mjx.warp import ffi  # noqa: PLC0415
    except ImportError:
        return {}
    registry = getattr(ffi, "_JAX_CALLABLE_VARIADIC_TUPLE_REGISTRY", {})
    return {key[0]: c for key, c in list(registry.items())}


def warp_graph_counts() -> list[int]:
    """CUDA graphs Warp's FFI holds for each of MJX's Warp calls (none off the GPU). Warp keys a
    captured graph on every buffer address of a call, so a call whose buffers moved captures
    (and instantiates) a new one: a total that grows segment after segment says so. A call keeps
    at most its `graph_cache_max` (32) graphs and drops the oldest: a count at that cap can
    hide captures."""
    return [len(getattr(c, "captures", ())) for c in warp_callables().values()]


def warp_graph_count() -> int:
    """All the graphs of warp_graph_counts()."""
    return sum(warp_graph_counts())
