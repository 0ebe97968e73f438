"""A whole GA population walked in one batched MJX rollout and scored by the paper's fitness.

`PopulationEvaluator(scenario).evaluate(individuals, speed)` runs `rollout.rollout_mjx` (written
for one robot) under `jax.vmap` for every individual at once (a `controller.Individual` pytree
with a leading population axis: genes, xi, K_f, k5, feedback gains, push), keeping running
metrics only, then scores them (fitness.py). On NVIDIA GPUs the physics is MJX's Warp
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
chunk by chunk; the scores come back replicated, so GA selection and crossover see the whole
population. Padding fills every device's chunks, so results do not depend on the device count.

Warp buffers are sized from the model so they cannot overflow: `naconmax` = (contact pairs) x
(robots per chunk), since each sole-sphere/floor pair yields at most one contact; `njmax` = the
largest number of constraint rows one world can have (`max_constraint_rows`). Any overflow bit
Warp still reports marks the individual (`overflow`) and `evaluate` refuses the result.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import time

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from mjx_cpg import controller, fitness, metrics, multihost, robot, rollout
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


def _tuned_warp_model(mx, block_dim: dict):
    """An MJX-Warp model with `block_dim` (BlockDim field -> threads) applied and the printf for
    hitting the solver's iteration limits off (5 iterations are by design)."""
    o, impl = mx.opt, mx._impl
    quiet = int(o._impl.warn_overflow) & ~rollout.WARP_ITERATION_BITS
    unknown = sorted(set(block_dim) - {f.name for f in dataclasses.fields(impl.block_dim)})
    if unknown:
        raise ValueError(f"MuJoCo-Warp has no block size {', '.join(unknown)}")
    return mx.replace(opt=o.replace(_impl=o._impl.replace(warn_overflow=quiet)),
                      _impl=impl.replace(block_dim=dataclasses.replace(impl.block_dim,
                                                                       **block_dim)))


def default_impl() -> str:
    """'warp' on an NVIDIA GPU with warp-lang installed, else 'jax'."""
    if jax.default_backend() != "gpu":
        return "jax"
    try:
        import warp  # noqa: F401
    except ImportError:
        return "jax"
    return "warp"


def device_name() -> str:
    """jax's default device, as its kind (e.g. 'NVIDIA H100 80GB HBM3', 'cpu')."""
    d = jax.devices()[0]
    return getattr(d, "device_kind", d.platform)


def max_constraint_rows(m: mujoco.MjModel) -> int:
    """Upper bound on constraint rows per world: contacts, equalities, joint limits, friction."""
    rows = 0
    for k in range(m.npair):
        condim = int(m.pair_dim[k])
        rows += condim if m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC else max(1, 2 * (condim - 1))
    eq_rows = {mujoco.mjtEq.mjEQ_JOINT: 1, mujoco.mjtEq.mjEQ_CONNECT: 3, mujoco.mjtEq.mjEQ_WELD: 6}
    rows += sum(eq_rows[mujoco.mjtEq(t)] for t in m.eq_type)
    rows += int(m.jnt_limited.sum())
    rows += int((m.dof_frictionloss > 0).sum())
    return rows


class PopulationEvaluator:
    """Compiles and runs the batched evaluation of populations on one scene.

    block_dim: MuJoCo-Warp tiled-kernel block sizes for impl 'warp' (default WARP_BLOCK_DIM;
    {} keeps MuJoCo-Warp's own); other implementations ignore it.
    """

    def __init__(self, scenario: rollout.Scenario = rollout.Scenario(), impl: str | None = None,
                 chunk: int | None = None, scene: str = "scene.xml", threads: int | None = None,
                 timestep: float | None = None, devices=None, lean: bool = True,
                 block_dim: dict | None = None):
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
        self.njmax = max_constraint_rows(self.model)
        self.compile_s = 0.0  # seconds the last run spent compiling (0 when cached)
        self.chunk_used = None
        self._cache = {}  # (program, pop, chunk, shapes) -> (compiled, initial data)
        self._fitted = {}  # (program, pop) -> the chunk that last fitted in device memory
        self.n_devices = max(1, len(self.devices))
        self.mesh = Mesh(np.array(self.devices), ("pop",)) if self.n_devices > 1 else None
        self._replicated = self.mesh and NamedSharding(self.mesh, PartitionSpec())
        # model and initial data start on this process's own device (mjx's default is the first
        # device of all hosts); with a mesh they are then replicated over it
        self._local = ([d for d in self.devices if d.process_index == jax.process_index()]
                       or jax.local_devices())[0]
        if self.impl != "mujoco":
            self._mjx = robot.import_mjx()
            self._mx = self._mjx.put_model(self.model, impl=self.impl, device=self._local)
            if self.impl == "warp":
                self._mx = _tuned_warp_model(self._mx, WARP_BLOCK_DIM if block_dim is None
                                             else block_dim)

    def initial_data(self, chunk: int):
        """One robot's mjx.Data at the stand pose (Warp: buffers for `chunk` worlds)."""
        d = robot.stand_data(self.model, self.idx)
        if self.impl == "warp":
            return self._mjx.put_data(self.model, d, impl="warp", device=self._local,
                                      naconmax=max(1, self.model.npair) * chunk, njmax=self.njmax)
        return self._mjx.put_data(self.model, d, impl="jax", device=self._local)

    def walk(self, inds: controller.Individual, speed_cm_s, d0, chunk: int) -> PopulationResult:
        """Pure, jittable: walk and score individuals (leading axis P), each device walking its
        share of the population in chunks of `chunk` robots. The population is padded (by
        repeating its last individual) to fill every device's chunks and the padding dropped, so
        results do not depend on the number of devices or the chunk size."""
        pop = _population(inds)
        per_dev = -(-self._share(pop) // chunk) * chunk
        pad = per_dev * self.n_devices - pop
        if pad:
            inds = jax.tree.map(lambda a: jnp.concatenate([a, jnp.repeat(a[-1:], pad, axis=0)]),
                                inds)
        local = functools.partial(self._walk_local, chunk=chunk)
        if self.mesh is not None:
            local = jax.shard_map(local, mesh=self.mesh, check_vma=False,
                                  in_specs=(PartitionSpec("pop"), PartitionSpec()),
                                  out_specs=PartitionSpec("pop"))
        acc, overflow = local(inds, d0)
        acc, overflow = jax.tree.map(lambda a: a[:pop], (acc, overflow))
        fit, reason, terms = fitness.score(acc, speed_cm_s, self.scenario.duration)
        return PopulationResult(fitness=fit, reason=reason, terms=terms, metrics=acc,
                                overflow=overflow)

    def _share(self, pop: int) -> int:
        """Robots per device (before padding to whole chunks)."""
        return -(-pop // self.n_devices)

    def _walk_local(self, inds: controller.Individual, d0, chunk: int):
        """(Metrics, overflow) of one device's robots, `chunk` at a time (`lax.map`)."""
        def one(ind):
            acc, overflow, _ = rollout.rollout_mjx(self._mx, d0, self.idx, ind, self.scenario,
                                                   self.n_substeps)
            return acc, overflow

        batch = jax.vmap(one)
        n_chunks = _population(inds) // chunk
        if n_chunks == 1:
            return batch(inds)
        split = lambda a: a.reshape((n_chunks, chunk) + a.shape[1:])  # noqa: E731
        out = jax.lax.map(batch, jax.tree.map(split, inds))
        return jax.tree.map(lambda a: a.reshape((-1,) + a.shape[2:]), out)

    def run(self, program, pop: int, *args):
        """Run `program(walk, *args) -> (out, PopulationResult)` as one jitted call, where
        `walk(individuals, speed)` walks and scores `pop` individuals (the batched rollout).

        Compiled ahead of time once per program, argument shapes and chunk (`compile_s` records
        it). If the device runs out of memory the chunk is halved and the call repeated: the
        failed chunk's compiled call and buffers are dropped first (kept, they can hold memory
        the half-size chunk needs), and the chunk that fitted is kept for the next call of the same
        program and population, so a GA pays for the halving once, not every generation. A
        result in which an MJX-Warp buffer overflowed is refused (BufferOverflow).
        """
        share = self._share(pop)
        chunk = min(self.chunk or share, share, self._fitted.get((program, pop), share))
        if self.mesh is not None:  # global (all hosts) replicated inputs
            args = multihost.replicate(args, self._replicated)
        while True:
            fn, d0 = self._compile(program, pop, chunk, args)
            try:
                out, result = jax.block_until_ready(fn(d0, *args))
                break
            except jax.errors.JaxRuntimeError as e:
                if "RESOURCE_EXHAUSTED" not in str(e) or chunk == 1:
                    raise
                del fn, d0
                failed = (program, pop, chunk)
                self._cache = {k: v for k, v in self._cache.items() if k[:3] != failed}
                chunk = -(-chunk // 2)
        self.chunk_used = self._fitted[program, pop] = chunk
        overflow = np.asarray(result.overflow)
        if overflow.any():
            n = int(overflow.sum())
            raise BufferOverflow(f"{n} of {pop} walks overflowed an MJX-Warp buffer "
                                 f"(njmax {self.njmax}, naconmax {self.model.npair * chunk})")
        return out, result

    def _compile(self, program, pop: int, chunk: int, args):
        shapes = jax.tree.map(lambda a: jax.ShapeDtypeStruct(jnp.shape(a), jnp.result_type(a)),
                              args)
        key = (program, pop, chunk, jax.tree.structure(shapes), tuple(jax.tree.leaves(shapes)))
        if key not in self._cache:
            d0 = self.initial_data(chunk)

            def call(d0, *a):
                return program(functools.partial(self.walk, d0=d0, chunk=chunk), *a)

            jit = jax.jit(call)
            if self.mesh is not None:  # replicated in and out: every host logs the same results
                d0 = multihost.replicate(d0, self._replicated)
                jit = jax.jit(call, in_shardings=self._replicated, out_shardings=self._replicated)
            t0 = time.perf_counter()
            fn = jit.lower(d0, *shapes).compile()
            self.compile_s = time.perf_counter() - t0
            self._cache[key] = (fn, d0)
        else:
            self.compile_s = 0.0
        return self._cache[key]

    def evaluate(self, population, speed_cm_s: float, xi=None, k_f=None,
                 extrapolate: bool = False) -> PopulationResult:
        """Walk and score a population: a batched `controller.Individual`, or genes (P, 10)
        with K_f and xi (default: Table IV for the speed) and every other input at its default."""
        inds = (population if isinstance(population, controller.Individual)
                else self.individuals(population, speed_cm_s, xi, k_f, extrapolate))
        speed = jnp.asarray(speed_cm_s, jnp.float32)
        if self.impl == "mujoco":
            acc, _ = rollout.walk_mujoco(self.model, self.idx, inds, self.scenario, self.threads)
            fit, reason, terms = fitness.score(acc, speed, self.scenario.duration)
            return PopulationResult(fitness=fit, reason=reason, terms=terms, metrics=acc,
                                    overflow=jnp.zeros(_population(inds), bool))
        return self.run(_walk_only, _population(inds), inds, speed)[1]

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


def _population(inds) -> int:
    return jax.tree.leaves(inds)[0].shape[0]


def _walk_only(walk, inds, speed):
    return None, walk(inds, speed)
