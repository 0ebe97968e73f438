"""The physics steps of one control tick (rollout.mjx_advance).

MJX-JAX steps them one `mjx.step` at a time. On MJX-Warp every `mjx.step` is one call from XLA
into Warp, and a call costs a fixed time whatever the batch: Warp's FFI handler is Python that
reads each of the step's ~650 buffer addresses before it replays the step's CUDA graph, and MJX
then rebuilds the rotation matrices in JAX. `fused=True` runs all n steps of a tick in ONE Warp
call, one CUDA graph holding n `mujoco_warp.step`s: the same kernels on the same buffers in the
same order, so the same numbers, with one call's fixed cost per tick instead of n. Since Warp's
step reads no rotation matrix, this binding rebuilds them once a tick, fused steps or not.

MJX's Warp bindings offer no n-step call, so `_warp_step` builds one from MJX's own
`step` binding: the same FFI shim and the same buffer lists, with the shim's `mujoco_warp.step`
run n times. It depends on how mujoco-mjx (4.1.0, 4.2.0) writes that binding (a module-level
`_step_shim`, wrapped by `ffi.format_args_for_warp`, called from `_step_jax_impl`);
`fused_supported()` says whether the installed MJX still does.

The same binding can take the model's fields from one byte buffer (`packed_model`), made once
before the tick's loop, instead of each field from an FFI buffer of its own: of the ~650
buffer addresses Warp's handler reads on every call, ~450 are the model's. It also spares XLA
building MJX's single-valued static numpy fields again before every call inside the loop.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import types

import jax
import jax.numpy as jnp
import numpy as np

from mjx_cpg.robot import import_mjx


def _warp_forward():
    from mujoco.mjx.warp import forward  # noqa: PLC0415 (needs warp-lang)
    return forward


def fused_supported() -> bool:
    """Whether the installed MJX-Warp binding has the shape `_warp_step` rebuilds (and Warp the
    helpers its packed model uses)."""
    try:
        fw = _warp_forward()
        from warp._src.jax.ffi import collapse_batch_dims  # noqa: F401, PLC0415
        from warp._src.types import type_scalar_type  # noqa: F401, PLC0415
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


# Byte alignment of each field in a PackedModel: more than any Warp dtype needs, like cudaMalloc.
PACK_ALIGN = 256


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class PackedModel:
    """The model's fields of MJX-Warp's step call as one byte buffer, made before the tick's
    loop (packed_model). `layout`: (shim parameter name, byte offset, byte size) of each."""

    data: jax.Array  # uint8[bytes]
    layout: tuple = dataclasses.field(metadata=dict(static=True))


def _model_field(m, name: str):
    """The model field a parameter of MJX's step shim is named after ("opt__x" for m.opt.x;
    MJX's `_impl` fields unprefixed), or None."""
    if name.startswith("opt__"):
        objs, key = (m.opt, m.opt._impl), name[5:]
    else:
        objs, key = (m, m._impl), name
    for o in objs:
        if key in _field_names(type(o)):
            return getattr(o, key)
    return None


@functools.cache
def _field_names(cls) -> frozenset:
    return frozenset(f.name for f in dataclasses.fields(cls))


def _is_array(v) -> bool:
    return isinstance(v, (np.ndarray, jax.Array))


def _nbytes(v) -> int:
    """Bytes of v as XLA holds it (numpy arrays enter a program in their canonical jax dtype)."""
    return int(np.size(v)) * jax.dtypes.canonicalize_dtype(v.dtype).itemsize


def _bytes(v) -> jax.Array:
    v = jnp.asarray(v)
    v = v.astype(jnp.uint8) if v.dtype == jnp.bool_ else v  # XLA's PRED is one byte, 0 or 1
    return jax.lax.bitcast_convert_type(v, jnp.uint8).reshape(-1)


@functools.cache
def _shim_params() -> tuple:
    """The parameters of MJX-Warp's step shim, in order."""
    return tuple(inspect.signature(_warp_forward()._step_shim).parameters.values())


@functools.cache
def _shim_index() -> dict:
    return {p.name: i for i, p in enumerate(_shim_params())}


def packed_model(mx, per_robot: tuple[str, ...] = ()) -> PackedModel | None:
    """The array fields of MJX-Warp model mx that its step call takes, in one byte buffer behind
    an optimization barrier (so that XLA neither folds it into constants nor builds it again in
    the loop): call it before the tick's loop and pass it to every mjx_steps of the loop. Leave
    out `per_robot` fields ("opt.gravity", ...): a field that differs between robots would make
    the whole buffer per robot. None for MJX-JAX, or where the installed MJX's binding is not
    the one `_warp_step` rebuilds (its own step then runs)."""
    if not (is_warp(mx) and fused_supported()):
        return None
    skip = {n.replace(".", "__") for n in per_robot}
    chunks, layout, off = [], [], 0
    for p in _shim_params():
        v = None if p.name in skip else _model_field(mx, p.name)
        if not (_is_array(v) and _view_fits(v, p.annotation)):
            continue
        nbytes = _nbytes(v)
        pad = -nbytes % PACK_ALIGN
        chunks += [_bytes(v), jnp.zeros(pad, jnp.uint8)]
        layout.append((p.name, off, nbytes))
        off += nbytes + pad
    return PackedModel(jax.lax.optimization_barrier(jnp.concatenate(chunks)), tuple(layout))


def _ffi_view_type(annotation):
    """The Warp array type Warp's FFI gives a parameter (MJX passes uint64 arrays as vec2ui)."""
    import warp as wp  # noqa: PLC0415
    if annotation.dtype == wp.uint64:
        return wp.array(dtype=wp.vec2ui, ndim=annotation.ndim)
    return annotation


def _inner_shape(t) -> tuple:
    """The shape of one element of Warp array type t (vec3: (3,); a scalar: ())."""
    return tuple(getattr(t.dtype, "_shape_", ()))


def _view_fits(v, annotation) -> bool:
    """Whether field v can be viewed as the Warp array a shim parameter is annotated with: an
    array annotation whose scalar type is v's dtype as XLA holds it, v having its inner dims."""
    import warp as wp  # noqa: PLC0415
    from warp._src.types import type_scalar_type  # noqa: PLC0415
    if not (hasattr(annotation, "dtype") and hasattr(annotation, "ndim")):
        return False
    t = _ffi_view_type(annotation)
    inner = _inner_shape(t)
    return (np.dtype(wp.dtype_to_numpy(type_scalar_type(t.dtype)))
            == jax.dtypes.canonicalize_dtype(v.dtype)
            and np.ndim(v) >= len(inner) and tuple(np.shape(v)[np.ndim(v) - len(inner):]) == inner)


@functools.cache
def _packed_shim(shim, views: tuple):
    """shim with the parameters of `views` ((index, byte offset, warp shape), ...) read from one
    byte buffer, its first parameter, instead of each from its own FFI buffer."""
    import warp as wp  # noqa: PLC0415
    params = _shim_params()
    at = {i: (off, _ffi_view_type(params[i].annotation).dtype, shape) for i, off, shape in views}

    def packed_shim(model_bytes, *rest):
        rest, args = iter(rest), []
        for i in range(len(params)):
            if i in at:
                off, dtype, shape = at[i]
                args.append(wp.array(ptr=model_bytes.ptr + off, dtype=dtype, shape=shape,
                                     device=model_bytes.device))
            else:
                args.append(next(rest))
        return shim(*args)

    first = inspect.Parameter("model_bytes", inspect.Parameter.POSITIONAL_OR_KEYWORD,
                              annotation=wp.array(dtype=wp.uint8))
    packed_shim.__signature__ = inspect.Signature(
        [first] + [p for i, p in enumerate(params) if i not in at])
    packed_shim.__name__ = packed_shim.__qualname__ = f"{shim.__name__}_packed"
    return packed_shim


class _PackingFFI:
    """Stands in for MJX's ffi module inside the cloned `_step_jax_impl`: the step call takes
    the fields of `packed` from its one buffer. A field is taken from there only where the
    call's argument is that very field of model m, of the packed byte size (`packed` must be
    packed_model(m)'s); MJX reshapes a few before the call (geom_dataid), and those keep
    their own buffers."""

    def __init__(self, ffi, m, packed: PackedModel | None):
        self._ffi, self._m, self._packed = ffi, m, packed

    def __getattr__(self, name):
        return getattr(self._ffi, name)

    def jax_callable_variadic_tuple(self, shim, **kw):
        make = self._ffi.jax_callable_variadic_tuple
        if self._packed is None:
            return make(shim, **kw)
        from warp._src.jax.ffi import collapse_batch_dims  # noqa: PLC0415

        def call(*args):
            params, views = _shim_params(), []
            for (name, off, nbytes) in self._packed.layout:
                i = _shim_index()[name]
                a, t = args[i], _ffi_view_type(params[i].annotation)
                if a is not _model_field(self._m, name) or _nbytes(a) != nbytes:
                    continue
                inner = len(_inner_shape(t))
                views.append((i, off, tuple(collapse_batch_dims(a.shape[:a.ndim - inner],
                                                                t.ndim))))
            taken = {v[0] for v in views}
            rest = [a for i, a in enumerate(args) if i not in taken]
            return make(_packed_shim(shim, tuple(views)), **kw)(self._packed.data, *rest)

        return call


@functools.cache
def _warp_step(n: int):
    """step(m, d, packed) for MJX-Warp (vmappable like mjx.step) that advances n physics steps
    in one Warp FFI call, taking the model's fields from `packed` (packed_model, or None)."""
    fw = _warp_forward()
    from mujoco.mjx.warp import ffi  # noqa: PLC0415
    shim = ffi.format_args_for_warp(_clone(fw._step_shim.__wrapped__, f"_step{n}_shim",
                                           mjwarp=_RepeatedStep(fw.mjwarp, n)))

    @jax.custom_batching.custom_vmap
    @ffi.marshal_jax_warp_callable
    def step(m, d, packed):
        impl = _clone(fw._step_jax_impl, f"_step{n}_jax_impl", _step_shim=shim,
                      ffi=_PackingFFI(ffi, m, packed))
        return impl(m, d)

    @step.def_vmap
    @ffi.marshal_custom_vmap
    def step_vmap(unused_axis_size, is_batched, m, d, packed):
        if any(jax.tree.leaves(is_batched[2])):
            raise ValueError("the packed model differs between robots: leave the fields a robot "
                             "has of its own out of packed_model (per_robot)")
        return step(m, d, packed), is_batched[1]

    return step


def is_warp(mx) -> bool:
    """Whether mx is an MJX model of the Warp implementation."""
    return getattr(mx, "impl", None) == import_mjx().Impl.WARP


def mjx_steps(mx, d, n: int, fused: bool = False, packed: PackedModel | None = None):
    """d after n physics steps of model mx (one robot; vmap it). MJX-Warp only: `fused`, the n
    steps in one Warp call; `packed` (packed_model(mx), made before the loop), the model's
    fields taken from its one buffer rather than from an FFI buffer each. The same result
    either way (tests/test_physics_steps.py)."""
    if is_warp(mx) and (packed is not None or (fused and n > 1)):
        from mujoco.mjx._src import support  # noqa: PLC0415
        if fused:
            d = _warp_step(n)(mx, d, packed)
        else:
            step = _warp_step(1)
            d = jax.lax.fori_loop(0, n, lambda _, d: step(mx, d, packed), d)
        # the rotation matrices from the quaternions, once: Warp's step reads none of them
        return support.sync_warp_xmat(d)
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
