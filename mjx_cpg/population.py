"""A whole GA population (or several) walked in batched MJX rollouts and scored.

`PopulationEvaluator(scenario).walk(individuals, compaction)` walks every individual of a
`controller.Individual` pytree (leading population axis: genes, xi, K_f, k5, feedback gains,
push, ground) with the one-robot walk of rollout.py (`mjx_advance`) under `jax.vmap`, keeping
running metrics only; `evaluate` also scores them (fitness.py). Without compaction the whole
walk is one jitted call; with it (`Compaction`, docs/design.md) the walk runs in segments, and
after each the robots whose score is decided leave and the rest are gathered into a smaller
bucket. On NVIDIA GPUs the physics is MJX's Warp
implementation (`impl="warp"`), elsewhere MJX's JAX implementation (`"jax"`); the rollout code is
the same. `impl="mujoco"` walks the same population in C MuJoCo on every CPU core
(`rollout.walk_mujoco`, the same control tick): the CPU baseline.

Chunks: a population can be split into equal chunks walked one after another inside the same
jitted call (`lax.map` over chunks of a vmapped rollout); the last chunk is padded by repeating an
individual and the padding is dropped, so results do not depend on the chunk size (up to float
rounding). By default the whole population is one chunk (MJX-JAX on the CPU: CPU_CHUNK robots, see
there); if the device runs out of memory the chunk is halved and the call repeated.

Devices: with several devices (GPUs of a host, or of several hosts under jax.distributed), the
population axis is split over a 1-D mesh ("pop") with `shard_map`: each device walks its share,
chunk by chunk; the metrics come back whole, so GA selection and crossover see the whole
population. Padding fills every device's chunks, so results do not depend on the device count.
Compaction needs one process (its host reads every robot's decision).

Warp buffers are sized from the model so they cannot overflow: `naconmax` = (contact pairs) x
(robots per chunk), since each sole-sphere/floor pair yields at most one contact; `njmax` = the
largest number of constraint rows one world can have (`max_constraint_rows`). Any overflow bit
Warp still reports marks the individual (`overflow`) and `walk` refuses the result.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import time
import warnings

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from mjx_cpg import cli, controller, fitness, metrics, multihost, physics_steps, robot, rollout
from mjx_cpg.tables import kf_xi_for_speed


class BufferOverflow(RuntimeError):
    """An MJX-Warp physics buffer overflowed: the walks differ from the true ones."""


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class PopulationResult:
    """Per individual (leading axis = population)."""

    fitness: jax.Array
    reason: jax.Array  # index into fitness.REASONS
    terms: dict  # fitness term name -> value
    metrics: metrics.Metrics
    overflow: jax.Array


IMPLS = ("warp", "jax", "mujoco")


# MJX-JAX on the CPU walks at most this many robots at once. XLA's CPU runtime (jaxlib 0.10.2)
# never finishes one vmapped walk of 56 or more robots here (2 cores; 48 finish): every thread
# waits in block_until_ready, with or without --xla_cpu_multi_thread_eigen=false. Chunks of 32
# walk as many robot-seconds per second as one batch of 48.
CPU_CHUNK = 32

# MuJoCo-Warp tiled-kernel block sizes changed from its defaults for this robot (27 dofs): the
# Newton step's dense Cholesky in 32 threads instead of 64 ran a walking tick 1.026x faster on an
# H200 (benchmarks/NOTES.md, entry 11); every other size tried was slower or no faster.
WARP_BLOCK_DIM = {"update_gradient_cholesky": 32}

# A control tick's physics steps in one MJX-Warp call (physics_steps.py), by default.
FUSED_STEPS = False


def _tuned_warp_model(mx, block_dim: dict, warp_opt: dict):
    """An MJX-Warp model with `block_dim` (BlockDim field -> threads) and `warp_opt` (fields of
    MJX-Warp's own options, e.g. graph_mode, deterministic) applied and the printf for hitting
    the solver's iteration limits off (5 iterations are by design)."""
    o, impl = mx.opt, mx._impl
    quiet = int(o._impl.warn_overflow) & ~rollout.WARP_ITERATION_BITS
    unknown = sorted(set(block_dim) - {f.name for f in dataclasses.fields(impl.block_dim)})
    unknown += _unknown_warp_options(warp_opt)
    if unknown:
        raise ValueError(f"MuJoCo-Warp has no block size or option {', '.join(unknown)}")
    return mx.replace(opt=o.replace(_impl=o._impl.replace(**{"warn_overflow": quiet,
                                                             **warp_opt})),
                      _impl=impl.replace(block_dim=dataclasses.replace(impl.block_dim,
                                                                       **block_dim)))


def _unknown_warp_options(keys) -> list[str]:
    """The names among `keys` that are no field of MJX-Warp's own options."""
    from mujoco.mjx.warp.types import OptionWarp
    return sorted(set(keys) - {f.name for f in dataclasses.fields(OptionWarp)})


def parse_warp_opt(text: str) -> dict:
    """'graph_mode=WARP_STAGED,deterministic=ALL' -> MJX-Warp option fields (graph_mode: a
    warp.JaxCallableGraphMode name; deterministic: a mujoco_warp DeterminismType name or
    number); '' -> {}."""
    out = {}
    for item in filter(None, (t.strip() for t in text.split(","))):
        key, sep, val = item.partition("=")
        if not sep:
            raise ValueError(f"{item!r} is not KEY=VALUE")
        if key in ("graph_mode", "deterministic"):
            if key == "graph_mode":
                from warp import JaxCallableGraphMode as names
            else:
                from mujoco.mjx.third_party.mujoco_warp import DeterminismType as names
            if val.isdigit() and key == "deterministic":
                out[key] = int(val)
            elif val.upper() in names.__members__:
                out[key] = names[val.upper()] if key == "graph_mode" else int(names[val.upper()])
            else:
                raise ValueError(f"{key} must be one of {', '.join(names.__members__)}, "
                                 f"not {val!r}")
        else:
            out[key] = int(val)
    unknown = _unknown_warp_options(out)
    if unknown:
        raise ValueError(f"MuJoCo-Warp has no option {', '.join(unknown)}")
    return out


def default_impl() -> str:
    """'warp' on an NVIDIA GPU with warp-lang installed, else 'jax'."""
    if jax.default_backend() != "gpu":
        return "jax"
    try:
        import warp  # noqa: F401
    except ImportError:
        return "jax"
    return "warp"


def resolve_backend(name: str) -> str:
    """The physics a command's --backend (cli.BACKENDS) names, here: 'auto' is MJX-Warp on an
    NVIDIA GPU, else C MuJoCo; 'warp' where there is no GPU is refused in one line."""
    if name == "auto":
        impl = default_impl()
        return impl if impl == "warp" else "mujoco"
    if name == "warp" and default_impl() != "warp":
        raise cli.UserError("--backend warp needs an NVIDIA GPU with jax[cuda] and warp-lang "
                            "(pip install -e '.[cuda]')")
    return name


def device_name() -> str:
    """jax's default device, as its kind (e.g. 'NVIDIA H100 80GB HBM3', 'cpu')."""
    d = jax.devices()[0]
    return getattr(d, "device_kind", d.platform)


def walk_device(impl: str) -> str:
    """The device an `impl` walk runs on: C MuJoCo on the CPU whatever jax's default device."""
    return "cpu" if impl == "mujoco" else device_name()


def pair_contacts(m: mujoco.MjModel, k: int) -> int:
    """The most contacts pair k can make at once: a sphere one; against a plane a capsule two
    and a box four; otherwise (box on box, the body on the workspace) eight."""
    g = mujoco.mjtGeom
    a, b = int(m.geom_type[m.pair_geom1[k]]), int(m.geom_type[m.pair_geom2[k]])
    if g.mjGEOM_SPHERE in (a, b):
        return 1
    if g.mjGEOM_PLANE in (a, b):
        other = b if a == g.mjGEOM_PLANE else a
        return {g.mjGEOM_CAPSULE: 2, g.mjGEOM_BOX: 4}.get(other, 8)
    return 8


def max_contacts(m: mujoco.MjModel) -> int:
    """Upper bound on contacts per world (the pairs are the model's only contacts)."""
    return sum(pair_contacts(m, k) for k in range(m.npair))


def max_constraint_rows(m: mujoco.MjModel) -> int:
    """Upper bound on constraint rows per world: contacts, equalities, joint limits, friction."""
    rows = 0
    for k in range(m.npair):
        condim = int(m.pair_dim[k])
        per = condim if m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC else max(1, 2 * (condim - 1))
        rows += per * pair_contacts(m, k)
    eq_rows = {mujoco.mjtEq.mjEQ_JOINT: 1, mujoco.mjtEq.mjEQ_CONNECT: 3, mujoco.mjtEq.mjEQ_WELD: 6}
    rows += sum(eq_rows[mujoco.mjtEq(t)] for t in m.eq_type)
    rows += int(m.jnt_limited.sum())
    rows += int((m.dof_frictionloss > 0).sum())
    return rows


class PopulationEvaluator:
    """Compiles and runs the batched evaluation of populations on one scene.

    block_dim: MuJoCo-Warp tiled-kernel block sizes for impl 'warp' (default WARP_BLOCK_DIM;
    {} keeps MuJoCo-Warp's own); warp_opt: MJX-Warp options (parse_warp_opt); fused_steps: a
    tick's physics steps in one Warp call (physics_steps.py; default FUSED_STEPS). Other
    implementations ignore them. unroll: ticks per iteration of an MJX walk's scan loop;
    donate_carry: a compacted MJX walk's segments hand their carry's buffers to the next
    segment (jit donation) instead of allocating new ones, the same walk; pack_model: on
    MJX-Warp, the model's fields in one buffer made once before the tick's loop rather than
    an FFI buffer each in every Warp call (physics_steps.packed_model), the same walk.
    """

    def __init__(self, scenario: rollout.Scenario = rollout.Scenario(), impl: str | None = None,
                 chunk: int | None = None, scene: str = "scene.xml", threads: int | None = None,
                 timestep: float | None = None, devices=None, lean: bool = True,
                 block_dim: dict | None = None, fused_steps: bool | None = None,
                 warp_opt: dict | None = None, unroll: int = 1, donate_carry: bool = False,
                 pack_model: bool = True):
        self.scenario = scenario
        self.impl = impl or default_impl()
        if self.impl not in IMPLS:
            raise ValueError(f"unknown physics implementation {self.impl!r} (use one of {IMPLS})")
        # MJX: the population is split over `devices` (default: every device jax sees, on every
        # host), each walking its share in chunks; GA code sees the whole population.
        self.devices = list(devices or jax.devices()) if self.impl != "mujoco" else []
        if chunk is None and self.impl == "jax" and self.devices[0].platform == "cpu":
            chunk = CPU_CHUNK
        self.chunk = chunk
        self.threads = threads or os.cpu_count() or 1
        # lean: the model leaves out what the walk never reads (robot.load_model(lean=True)),
        # keeping the IMU when an enabled controller reads it; the walks are the same (False:
        # the full model, the A/B baseline of profile_generation.py).
        self.model = robot.load_model(scene, lean=lean, imu=scenario.feedback.needs_imu,
                                      terrain=scenario.terrain)
        if timestep is not None:  # e.g. a finer step for the quality guard (quality.py)
            self.model.opt.timestep = timestep
        self.idx = robot.RobotIndex.resolve(self.model)
        self.n_substeps = scenario.n_substeps(self.model)
        self.fused_steps = (FUSED_STEPS if fused_steps is None else fused_steps) and \
            self.impl == "warp" and physics_steps.fused_supported()
        self.unroll, self.donate_carry, self.pack_model = unroll, donate_carry, pack_model
        self.njmax = max_constraint_rows(self.model)
        self.compile_s = 0.0  # seconds the last walk spent compiling (0 when cached)
        # robot-ticks the last walk simulated / robots x ticks (on MJX the padding of a bucket
        # counts: it is simulated too)
        self.simulated_fraction = 1.0
        self.segments = []  # the last compacted MJX walk's segments: ticks, robots, seconds
        self.chunk_used = None
        self._in_flight = None  # the chunk of the compiled call running (walk's OOM retry)
        self._cache = {}  # (kind, chunk, key, shapes) -> compiled call, initial data bound
        self._fitted = {}  # robots walked -> the chunk that last fitted in device memory
        self.n_devices = max(1, len(self.devices))
        self.mesh = Mesh(np.array(self.devices), ("pop",)) if self.n_devices > 1 else None
        self._replicated = self.mesh and NamedSharding(self.mesh, PartitionSpec())
        self._split = self.mesh and NamedSharding(self.mesh, PartitionSpec("pop"))
        # model and initial data start on this process's own device (mjx's default is the first
        # device of all hosts); with a mesh they are then replicated over it
        self._local = ([d for d in self.devices if d.process_index == jax.process_index()]
                       or jax.local_devices())[0]
        if self.impl != "mujoco":
            self._mjx = robot.import_mjx()
            self._mx = self._mjx.put_model(self.model, impl=self.impl, device=self._local)
            if self.impl == "warp":
                self._mx = _tuned_warp_model(self._mx, WARP_BLOCK_DIM if block_dim is None
                                             else block_dim, warp_opt or {})

    def initial_data(self, chunk: int):
        """One robot's mjx.Data at the stand pose (Warp: buffers for `chunk` worlds)."""
        d = robot.stand_data(self.model, self.idx)
        if self.impl == "warp":
            return self._mjx.put_data(self.model, d, impl="warp", device=self._local,
                                      naconmax=max(1, max_contacts(self.model)) * chunk,
                                      njmax=self.njmax)
        return self._mjx.put_data(self.model, d, impl="jax", device=self._local)

    # -- walks ------------------------------------------------------------------------------

    def walk(self, inds: controller.Individual, compaction: "Compaction | None" = None):
        """Walk a batch of robots (leading axis of `inds`). Returns (Metrics, overflow), per
        robot, as host arrays. With `compaction`, robots whose score is decided stop being
        walked at the next segment boundary (Compaction). If the device runs out of memory the
        chunk is halved and the walk repeated: the failed chunk's compiled calls are dropped
        (kept, they can hold memory the half-size chunk needs), and the chunk that fitted is
        kept for the next walk of as many robots. A walk in which an MJX-Warp buffer
        overflowed is refused (BufferOverflow). `compile_s` is the time this walk spent
        compiling (0 when every program was cached)."""
        pop = _population(inds)
        self.compile_s, self.simulated_fraction, self._in_flight = 0.0, 1.0, None
        self.segments = []
        if compaction is not None and jax.process_count() > 1:
            raise ValueError("survivor compaction needs a single process")
        if self.impl == "mujoco":
            stats = {}
            acc, _ = rollout.walk_mujoco(self.model, self.idx, inds, self.scenario, self.threads,
                                         decided=compaction and compaction.decided,
                                         segment_ticks=compaction and compaction.ticks(
                                             self.scenario), stats=stats)
            self.simulated_fraction = stats["simulated_fraction"]
            return jax.tree.map(np.asarray, acc), np.zeros(pop, bool)
        chunk = self._fitted.get(pop)
        while True:
            try:
                if compaction is None:
                    acc, overflow = self._walk_whole(inds, chunk)
                else:
                    acc, overflow = self._walk_compacted(inds, compaction, chunk)
                break
            except jax.errors.JaxRuntimeError as e:
                used = self._in_flight  # the chunk of the call that failed
                if "RESOURCE_EXHAUSTED" not in str(e) or used in (None, 1):
                    raise
                self._cache = {k: v for k, v in self._cache.items() if k[1] != used}
                chunk = -(-used // 2)
        self._fitted[pop] = self.chunk_used
        if overflow.any():
            raise BufferOverflow(f"{int(overflow.sum())} of {pop} walks overflowed an MJX-Warp "
                                 f"buffer (njmax {self.njmax}, naconmax "
                                 f"{self.model.npair * self.chunk_used})")
        return acc, overflow

    def _chunking(self, rows: int, cap: int | None) -> tuple[int, int]:
        """(chunk, padded rows) for walking `rows` robots: every device's share padded to whole
        chunks of at most `cap` (and --chunk) robots."""
        share = -(-rows // self.n_devices)
        chunk = min(self.chunk or share, share, cap or share)
        return chunk, -(-share // chunk) * chunk * self.n_devices

    def _walk_whole(self, inds, cap):
        """Every robot for the whole duration in one jitted call."""
        pop = _population(inds)
        chunk, rows = self._chunking(pop, cap)
        self.chunk_used = self._in_flight = chunk
        inds = self._on_mesh(_pad(inds, rows))
        fn = self._compiled(("whole", chunk, rows), lambda i, d0, mx: self._advance(
            i, None, d0, mx, 0, chunk, self.scenario.n_ticks()), (inds,), chunk)
        acc, overflow = fn(inds)
        return jax.tree.map(lambda a: np.asarray(a)[:pop], (acc, overflow))

    def _walk_compacted(self, inds, compaction: "Compaction", cap):
        """Survivor compaction: the walk in segments; after each, the robots not yet decided
        are gathered into the smallest bucket that holds them (Compaction.buckets) and walk on;
        a decided robot keeps the metrics it had at that boundary."""
        pop, n_ticks = _population(inds), self.scenario.n_ticks()
        seg = compaction.ticks(self.scenario)
        buckets = compaction.buckets(max(pop, compaction.top or 0), self.n_devices)
        out_m, out_ovf, walked = None, np.zeros(pop, bool), 0
        rows = np.arange(pop)  # population index of each row of the walking batch
        alive = rows  # rows (of the walking batch) that walk on
        self.chunk_used = None
        # padded to the ladder's top (whole shares): each device starts its own share, and a
        # walk of fewer robots (GA runs that stopped) reuses the programs of the largest
        # (padding is never selected); on a mesh split over it, as every gather leaves them
        inds = _pad(inds, buckets[0])
        if self.mesh is not None:
            inds = jax.device_put(inds, self._split)
        start = self._compiled(("start",), self._start, (inds,), 1)
        carry, k0, n, size_was = start(inds), 0, seg, None
        while k0 < n_ticks and len(alive):
            t_top, compiled_s = time.perf_counter(), self.compile_s
            size = next(b for b in reversed(buckets) if b >= len(alive))
            n = compaction.next_ticks(n, size == size_was, self.scenario)
            n, size_was = min(n, n_ticks - k0), size
            last = k0 + n == n_ticks
            chunk, padded = self._chunking(size, cap)
            self.chunk_used = max(self.chunk_used or 0, chunk)
            sel = np.concatenate([alive, np.repeat(alive[-1:], padded - len(alive))])
            self._in_flight = chunk
            # a gather program per pair of buckets, then one walk program per bucket whatever
            # the segment's length (unless unrolled: a scan's length is static)
            args = (inds, carry, self._on_mesh(jnp.asarray(sel, jnp.int32)))
            inds, carry = self._compiled(("gather", chunk, padded), _gather, args, chunk,
                                         model=False, rows=_population(inds))(*args)
            args = self._on_mesh((inds, carry, jnp.asarray(k0, jnp.int32),
                                  jnp.asarray(n, jnp.int32), jnp.asarray(last)))
            static = n if self.unroll > 1 else None
            fn = self._compiled(("segment", chunk, padded, static, compaction.decided),
                                functools.partial(self._segment, chunk=chunk, ticks=static,
                                                  decided=compaction.decided), args, chunk,
                                rows=padded)
            t0 = time.perf_counter()
            carry, m, ovf, dec = fn(*args)
            rows = rows[sel]
            real = np.arange(padded) < len(alive)
            done = real & (np.asarray(dec) | last)
            t1 = time.perf_counter()
            m = jax.tree.map(np.asarray, m)
            if out_m is None:
                out_m = jax.tree.map(lambda a: np.zeros((pop,) + a.shape[1:], a.dtype), m)
            for o, a in zip(jax.tree.leaves(out_m), jax.tree.leaves(m)):
                o[rows[done]] = a[done]
            out_ovf[rows[done]] = np.asarray(ovf)[done]
            # call_s: from the call to its decisions on the host (the walk); host_s: the rest of
            # the segment (gathering its arguments, reading the metrics back), compiling left out
            self.segments.append({
                "k0": k0, "ticks": n, "walking": len(alive), "bucket": padded,
                "call_s": t1 - t0, "host_s": time.perf_counter() - t_top - (t1 - t0)
                - (self.compile_s - compiled_s),
                "warp_graphs": physics_steps.warp_graph_count()})
            alive = np.flatnonzero(real & ~done)
            k0 += n
            walked += padded * n
        self.simulated_fraction = walked / (pop * n_ticks)
        return out_m, out_ovf

    def _start(self, inds, d0, mx):
        """Jittable: every robot's Carry at t = 0 (without its world's shared fields), each
        device starting its own share (`mx`, bound to every compiled call, is not needed)."""
        def local(inds, d0):
            return jax.vmap(lambda i: _strip(rollout.mjx_start(d0, self.idx, i, self.scenario),
                                             self.impl))(inds)

        return self._each_device(local, split=1, whole=1)(inds, d0)

    def _segment(self, inds, carry, k0, n, last, d0, mx, *, chunk, ticks, decided):
        """Jittable: walk (inds, carry) n ticks from tick k0 (`ticks`, static, where it is not
        None). Returns (carry, Metrics, overflow, decided); the Metrics are the finished ones
        (the walk's last sample) where `last`, else the running ones."""
        fin, run, overflow, carry = self._advance(inds, carry, d0, mx, k0, chunk,
                                                  n if ticks is None else ticks)
        m = jax.tree.map(lambda f, r: jnp.where(last, f, r), fin, run)
        return carry, m, overflow, jax.vmap(decided)(m)

    def _advance(self, inds, carry, d0, mx, k0, chunk: int, n):
        """Robots walked n ticks (static, or traced from a carry) from k0, each device walking
        its share in chunks of `chunk` (`lax.map`). From the start (carry None): (finished
        Metrics, overflow); from a carry: (finished Metrics, running Metrics, overflow, carry)."""
        static = isinstance(n, int)

        def local(inds, carry, d0, k0, n_traced, mx):  # the model an argument: see _each_device
            def one(ind, c):
                c = (rollout.mjx_start(d0, self.idx, ind, self.scenario) if carry is None
                     else _restore(c, d0, self.impl))
                c, _ = rollout.mjx_advance(mx, self.idx, ind, c, k0,
                                           n if static else n_traced, self.scenario,
                                           self.n_substeps, fused_steps=self.fused_steps,
                                           unroll=self.unroll, pack_model=self.pack_model)
                fin = rollout.mjx_finish(self.idx, ind, c, self.scenario)
                if carry is None:
                    return fin, c.overflow
                return fin, c.walk.metrics, c.overflow, _strip(c, self.impl)

            return in_chunks(jax.vmap(one), _population(inds) // chunk, chunk)(inds, carry)

        return self._each_device(local, split=2, whole=4)(
            inds, carry, d0, jnp.asarray(k0, jnp.int32), jnp.asarray(0 if static else n), mx)

    def _each_device(self, local, split: int, whole: int):
        """`local` run by each device on its share of the first `split` arguments (and on the
        next `whole` as they are), its outputs split the same way; `local` itself without a
        mesh."""
        if self.mesh is None:
            return local
        pop, n = PartitionSpec("pop"), self.n_devices

        def run(*args):
            # Zero-sized leaves (the MJX model has some) are made inside instead of passed in:
            # jaxlib 0.11.2's Shardy crashes compiling a shard_map that reads a zero-sized
            # input or closes over a zero-sized array, so `local` closes over none.
            split_leaves, split_tree = jax.tree.flatten(args[:split])
            whole_leaves, whole_tree = jax.tree.flatten(args[split:])
            leaves = split_leaves + whole_leaves
            sharded = [True] * len(split_leaves) + [False] * len(whole_leaves)
            kept = [i for i, a in enumerate(leaves) if jnp.size(a) > 0]
            empty = {i: ((jnp.shape(a)[0] // n,) + jnp.shape(a)[1:] if sharded[i] else
                         jnp.shape(a), jnp.result_type(a))
                     for i, a in enumerate(leaves) if jnp.size(a) == 0}

            def each(*kept_leaves):
                full = dict(zip(kept, kept_leaves))
                full.update({i: jnp.zeros(*e) for i, e in empty.items()})
                full = [full[i] for i in range(len(leaves))]
                return local(*jax.tree.unflatten(split_tree, full[:len(split_leaves)]),
                             *jax.tree.unflatten(whole_tree, full[len(split_leaves):]))

            in_specs = tuple(pop if sharded[i] else PartitionSpec() for i in kept)
            return jax.shard_map(each, mesh=self.mesh, check_vma=False, in_specs=in_specs,
                                 out_specs=pop)(*(leaves[i] for i in kept))
        return run

    def _on_mesh(self, tree):
        """With several devices: every leaf not yet spread over them, replicated (the mesh's
        outputs stay as they are)."""
        if self.mesh is None:
            return tree
        n = self.n_devices
        return jax.tree.map(lambda a: a if isinstance(a, jax.Array) and len(a.devices()) == n
                            else multihost.replicate(a, self._replicated), tree)

    def _compiled(self, key, fn, args, chunk: int, model: bool = True, rows: int | None = None):
        """fn(*args, d0, mx) jitted, compiled ahead of time once per key, argument shapes (and,
        on a mesh, shardings), with this chunk's initial data and the MJX model bound as
        arguments (fn(*args) where not `model`: on a mesh its outputs split over the robots);
        `compile_s` adds the compile time. (A model closed over would be constants, which XLA
        sinks into the walk's loop and materializes again every tick.) `rows`: the arguments'
        leading axis, where it and the key fix every argument's shape and sharding (a
        segment's carry): the lookup then reads no argument (flattening a carry costs
        milliseconds)."""
        shapes = None
        if rows is None:
            shapes = self._shapes(args)
            full = (key[0], chunk, key, jax.tree.structure(shapes), tuple(jax.tree.leaves(shapes)))
        else:
            full = (key[0], chunk, key, rows)
        if full in self._cache:
            return self._cache[full]
        if shapes is None:
            shapes = self._shapes(args)
        if not model:
            kw = {"out_shardings": self._split} if self.mesh is not None else {}
            t0 = time.perf_counter()
            self._cache[full] = jax.jit(fn, **kw).lower(*shapes).compile()
            self.compile_s += time.perf_counter() - t0
        else:
            d0, mx = self._initial(chunk), self._on_mesh(self._mx)
            call = lambda *a: fn(*a[:-2], d0=a[-2], mx=a[-1])  # noqa: E731
            kw = {}
            if self.mesh is not None:  # small outputs replicated: every host reads them
                kw = {"out_shardings": self._replicated} if key[0] == "whole" else {}
            if key[0] == "segment" and self.donate_carry:
                kw["donate_argnums"] = (1,)
            t0 = time.perf_counter()
            with warnings.catch_warnings():  # a carry of another bucket's size: not reusable
                warnings.filterwarnings("ignore", "Some donated buffers were not usable")
                compiled = jax.jit(call, **kw).lower(*shapes, d0, mx).compile()
            self.compile_s += time.perf_counter() - t0
            self._cache[full] = functools.partial(lambda c, d, m, *a: c(*a, d, m), compiled,
                                                  d0, mx)
        return self._cache[full]

    def _shapes(self, args):
        """The arguments' shapes and types (and, on a mesh, shardings), to compile for."""
        return jax.tree.map(lambda a: jax.ShapeDtypeStruct(
            jnp.shape(a), jnp.result_type(a),
            sharding=a.sharding if self.mesh is not None else None), args)

    def _initial(self, chunk: int):
        return self._on_mesh(self.initial_data(chunk))

    def evaluate(self, population, speed_cm_s, xi=None, k_f=None, extrapolate: bool = False,
                 compaction: "Compaction | None" = None) -> PopulationResult:
        """Walk and score a population: a batched `controller.Individual`, or genes (P, 10)
        with K_f and xi (default: Table IV for the speed) and every other input at its default;
        `speed_cm_s` a number or one per individual."""
        inds = (population if isinstance(population, controller.Individual)
                else self.individuals(population, speed_cm_s, xi, k_f, extrapolate))
        acc, overflow = self.walk(inds, compaction)
        fit, reason, terms = fitness.score(acc, jnp.asarray(speed_cm_s, jnp.float32),
                                           self.scenario.duration)
        return PopulationResult(fitness=fit, reason=reason, terms=terms, metrics=acc,
                                overflow=overflow)

    @staticmethod
    def individuals(genes, speed_cm_s: float, xi=None, k_f=None, extrapolate: bool = False,
                    **inputs) -> controller.Individual:
        """Individuals for genes (P, 10); K_f and xi default to Table IV for the speed; `inputs`
        (k5, gains, push) go to `controller.Individual.build`."""
        if xi is None or k_f is None:
            kf_t, xi_t = kf_xi_for_speed(speed_cm_s, extrapolate)
            xi = xi_t if xi is None else xi
            k_f = kf_t if k_f is None else k_f
        return controller.Individual.build(genes, xi, k_f, **inputs)


def in_chunks(batch, n_chunks: int, chunk: int):
    """`batch` (vmapped over robots) applied to n_chunks chunks of `chunk` robots one after the
    other (`lax.map`), the outputs merged back. Sizes are explicit: some MJX leaves have a
    zero-sized axis, where a reshape to -1 is undefined."""
    if n_chunks == 1:
        return batch

    def run(*args):
        split = lambda a: a.reshape((n_chunks, chunk) + a.shape[1:])  # noqa: E731
        out = jax.lax.map(lambda x: batch(*x), jax.tree.map(split, args))
        return jax.tree.map(lambda a: a.reshape((n_chunks * chunk,) + a.shape[2:]), out)
    return run


def _population(inds) -> int:
    return jax.tree.leaves(inds)[0].shape[0]


def _gather(inds, carry, sel):
    """Rows `sel` of (inds, carry): the robots that walk the next segment."""
    return jax.tree.map(lambda a: a[sel], (inds, carry))


def _pad(tree, rows: int):
    """Pad the leading axis to `rows` by repeating the last row (dropped after the walk)."""
    return jax.tree.map(lambda a: jnp.concatenate(
        [a, jnp.repeat(a[-1:], rows - a.shape[0], axis=0)]) if rows > a.shape[0] else a, tree)


@dataclasses.dataclass(frozen=True)
class Compaction:
    """Survivor compaction (docs/design.md): walk in segments of `segment_s`; after each, the
    robots whose score is decided (fitness.decided; a sustained lean decides with `lean`, the
    paper's fitness, not for the survival term of the gains search) stop, and the others are
    gathered into the smallest bucket that holds them. Buckets are `top` (default: the robots
    walked) halved again and again down to `smallest` of it, so that walks compile a few
    programs, cached; walks of fewer robots than `top` use the same ladder."""

    segment_s: float = 1.0
    lean: bool = True
    smallest: float = 1 / 32
    top: int | None = None  # the ladder's largest bucket (default: the walk's robots)
    # MJX: a segment after which the robots still fill the same bucket is followed by one twice
    # as long, up to this (a boundary costs a call and a read-back; late in a walk few fall)
    longest_s: float = 8.0

    def ticks(self, scenario: rollout.Scenario) -> int:
        return max(1, int(round(self.segment_s / scenario.control_dt)))

    def next_ticks(self, ticks: int, same_bucket: bool, scenario: rollout.Scenario) -> int:
        """The next segment's ticks after one of `ticks`: twice as many (at most longest_s)
        where the bucket stays the same, else segment_s's."""
        if not same_bucket:
            return self.ticks(scenario)
        return max(self.ticks(scenario),
                   min(2 * ticks, int(round(self.longest_s / scenario.control_dt))))

    def decided(self, m: metrics.Metrics):
        return fitness.decided(m, self.lean)

    def buckets(self, pop: int, unit: int = 1) -> tuple[int, ...]:
        """Bucket sizes, largest (the population) first, each a multiple of `unit` (devices)."""
        sizes, b = [], pop
        while True:
            size = -(-b // unit) * unit
            if not sizes or size < sizes[-1]:
                sizes.append(size)
            if b <= max(1.0, pop * self.smallest):
                return tuple(sizes)
            b = -(-b // 2)


_SHARED_CACHE: list = []


def _shared_fields(impl: str) -> tuple[str, ...]:
    """MJX-Warp Data fields shared by every world of a call (the contact buffers and counts,
    sized by naconmax for all worlds): rebuilt at every step, they are no part of a robot's
    state, so a compacted walk takes them from its bucket's initial data."""
    if impl != "warp":
        return ()
    if not _SHARED_CACHE:
        from mujoco.mjx.warp import types as warp_types

        batched = warp_types._BATCH_DIM["Data"]  # the table MJX's own vmap rule reads
        _SHARED_CACHE.extend(k for k, v in batched.items() if v is False)
    return tuple(_SHARED_CACHE)


def _strip(c: rollout.Carry, impl: str) -> rollout.Carry:
    """A robot's Carry without the fields its world shares with others (None)."""
    shared = _shared_fields(impl)
    if not shared:
        return c
    impl_d = c.data._impl
    fields = {k: None for k in shared if hasattr(impl_d, k)}
    return dataclasses.replace(c, data=c.data.replace(_impl=impl_d.replace(**fields)))


def _restore(c: rollout.Carry, d0, impl: str) -> rollout.Carry:
    """A stripped Carry given its shared fields back, from initial data d0."""
    shared = _shared_fields(impl)
    if not shared:
        return c
    impl_d = c.data._impl
    fields = {k: getattr(d0._impl, k) for k in shared if hasattr(impl_d, k)}
    return dataclasses.replace(c, data=c.data.replace(_impl=impl_d.replace(**fields)))
