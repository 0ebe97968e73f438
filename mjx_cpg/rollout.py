"""Walks: sensors -> controller -> pushes -> physics -> metrics, per 10 ms control tick.

`tick` is that control tick, written once in jax for one robot, and both backends loop over it
(the world's gravity, `world.gravity`, is each robot's own: its slope):
* `rollout_mjx`: a `lax.scan` over ticks with MJX physics substeps, for one robot (vmap it over a
  population outside); running metrics in the carry, a record only when asked. It is
  `mjx_start` -> `mjx_advance` (any run of ticks, from any tick) -> `mjx_finish`, the pieces
  population.py's segmented walk (survivor compaction) calls one segment at a time.
* `walk_mujoco`: C MuJoCo (`mujoco.batch`, every core) steps any number of robots, the same tick
  jitted and vmapped over them once per tick, only the undecided ones with compaction. One robot
  is a batch of one (`rollout_mujoco`).

Start: the `stand` keyframe; the CPG at its fixed limit-cycle state; the gait blends in from the
stand pose over `Scenario.ramp_s`. FIRST_READING: in both engines the sensor reading at t = 0
is the one computed at the stand pose under the model's (flat) gravity; a slope's gravity acts
from the first physics step on. (Computing that reading again under each robot's gravity costs
MJX a second forward pass in its compiled walk: 60 % more compile time, measured.)
"""

from __future__ import annotations

import dataclasses
import functools
import os
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjx_cpg import controller, feedback, metrics, physics_steps, world
from mjx_cpg.robot import (OBSERVED_FIELDS, RobotIndex, Sensors, import_mjx, observe,
                           observe_data, stand_data)


@dataclasses.dataclass(frozen=True)
class Scenario:
    """What is simulated (static: changing it recompiles)."""

    duration: float = 30.0  # s
    control_dt: float = 0.01  # s; NAO's 10 ms servo cycle; the CPG's RK4 step
    ramp_s: float = 1.0  # s of blend from the stand pose into the gait
    feedback: feedback.Switches = feedback.Switches()  # the controllers that run (all off: open loop)
    terrain: str = "flat"  # world.TERRAINS; slopes are per robot (Individual.ground)
    vary_body: bool = False  # each robot's sole friction and body masses (Individual) act

    def n_ticks(self) -> int:
        return int(round(self.duration / self.control_dt))

    def n_substeps(self, m: mujoco.MjModel) -> int:
        n = self.control_dt / m.opt.timestep
        if abs(n - round(n)) > 1e-9 or round(n) < 1:
            raise ValueError(f"control_dt {self.control_dt} is not a multiple of the physics "
                             f"timestep {m.opt.timestep}")
        return int(round(n))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Record:
    """Per-tick record of a walk (only when asked for): state after the tick and its signals."""

    qpos: jax.Array  # (n, nq)
    trace: controller.Trace  # leaves (n, ...)
    push_force: jax.Array  # (n, 3) force on the head over the tick, N (world frame)
    substep_accel: jax.Array | None = None  # (n, n_substeps, 3) accelerometer at every
    #       physics step: [k, j] at time k * control_dt + j * timestep (walk_mujoco)
    sensors: Sensors | None = None  # leaves (n, ...): the reading each tick's controller got
    #       (walk_mujoco): what a robot's own controller would read, to replay it elsewhere


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class State:
    """One robot's walk state besides the physics: controller, pushes, running metrics."""

    controller: controller.State
    pushes: world.PushState
    metrics: metrics.Metrics


def tick(ind: controller.Individual, st: State, obs, k, idx: RobotIndex, scenario: Scenario):
    """One control tick of one robot: the metrics see the observation, the controller its
    sensors, the pushes the true pose. Returns (State, controls, head force (3,), Trace)."""
    t, dt = k * scenario.control_dt, scenario.control_dt
    # named scopes label the compiled kernels by part (benchmarks/diag/tick_kernels.py)
    with jax.named_scope("metrics"):
        acc = metrics.update(st.metrics, obs, world.view(scenario.terrain, ind.ground, obs.truth),
                             st.pushes, t, dt)
    with jax.named_scope("controller"):
        cs, ctrl, trace = controller.tick(ind, st.controller, obs.sensors, t, idx,
                                          scenario.feedback, dt, scenario.ramp_s)
    with jax.named_scope("pushes"):
        ps, force = world.push_step(ind.push, st.pushes, obs.truth, obs.sensors.fsr, t, dt,
                                    world.support_wait_s(ind.gait.k_f))
    return State(controller=cs, pushes=ps, metrics=acc), ctrl, force, trace


def start(ind: controller.Individual, obs, scenario: Scenario) -> State:
    """The walk's State at t = 0."""
    ps = world.push_init(ind.push, obs.truth)
    gv = world.view(scenario.terrain, ind.ground, obs.truth)
    return State(controller=controller.init(ind, obs.sensors), pushes=ps,
                 metrics=metrics.init(obs, gv, ps))


def finish(ind: controller.Individual, st: State, obs, scenario: Scenario) -> metrics.Metrics:
    """The metrics' last sample, at the end of the walk."""
    n = scenario.n_ticks()
    gv = world.view(scenario.terrain, ind.ground, obs.truth)
    return metrics.update(st.metrics, obs, gv, st.pushes, n * scenario.control_dt,
                          scenario.control_dt)


def open_loop_controls(ind: controller.Individual, idx: RobotIndex, scenario: Scenario):
    """Every tick's controls (n_ticks, nu) of an open-loop walk (feedback off), computed before
    it: they do not depend on the physics, so any sensor reading gives them."""
    if scenario.feedback.names():
        raise ValueError("open-loop controls need every feedback controller off")
    nu = len(idx.joint_of_actuator)
    blind = Sensors(fsr=jnp.zeros(8), accel=None, gyro=None, encoders=jnp.zeros(nu),
                    corners_body=jnp.zeros((8, 3)))

    def step(cs, k):
        cs, ctrl, _ = controller.tick(ind, cs, blind, k * scenario.control_dt, idx,
                                      scenario.feedback, scenario.control_dt, scenario.ramp_s)
        return cs, ctrl

    return jax.lax.scan(step, controller.init(ind, blind), jnp.arange(scenario.n_ticks()))[1]


OWN_FIELDS = ("pair_margin", "pair_friction", "body_mass", "body_inertia")  # besides gravity
PER_ROBOT_FIELDS = ("opt.gravity",) + OWN_FIELDS  # what robot_fields may set


def robot_fields(ind: controller.Individual, model, idx: RobotIndex, scenario: Scenario,
                 xp=jnp) -> dict:
    """The model fields a robot (or a batch, leading axes of `ind`) has of its own, name ->
    value, from those of `model` (an MjModel or an mjx.Model): gravity (its slope) always; on a
    terrain with geoms, their contact pairs' margin (-world.BURIED_M where `terrain_on` is 0:
    no contact unless a sole sinks a metre into them, so the robot walks the floor); with
    `vary_body`, the sole friction (both sliding directions of every pair) and each body's mass
    and inertia scaled alike. Both engines apply these and only these, so their walks agree;
    constants MuJoCo derives from masses (mj_setConst) keep the model's values."""
    g, base = ind.ground, {k: getattr(model, k) for k in OWN_FIELDS}
    out = {"opt.gravity": world.gravity(g, xp)}
    if idx.terrain_pairs:
        off = np.zeros(base["pair_margin"].shape)
        off[list(idx.terrain_pairs)] = world.BURIED_M
        off_now = (1.0 - xp.asarray(g.terrain_on))[..., None]
        out["pair_margin"] = base["pair_margin"] - off_now * off
    if scenario.vary_body:
        pf, scale = base["pair_friction"], xp.asarray(ind.mass_scale)
        mu = xp.asarray(g.friction)[..., None, None] * xp.ones(pf.shape[:1] + (2,))
        rest = xp.broadcast_to(pf[:, 2:], mu.shape[:-1] + pf[:, 2:].shape[-1:])
        out["pair_friction"] = xp.concatenate([mu, rest], -1)
        out["body_mass"] = base["body_mass"] * scale
        out["body_inertia"] = base["body_inertia"] * scale[..., None]
    return out


# MuJoCo Warp's per-world overflow bits that mean a buffer was too small (results then differ
# silently): NEFC, NJMAX_NNZ, BROADPHASE, NARROWPHASE, CCD, HFIELD, CONTACT_MATCH, NVMAX,
# EPA_HORIZON, TACTILE. Not ITERATIONS / LS_ITERATIONS: hitting the iteration limit is by design.
WARP_BUFFER_OVERFLOW_BITS = 0x1FF | 0x800
WARP_ITERATION_BITS = 0x600  # ITERATIONS | LS_ITERATIONS


def buffer_overflow(d) -> jax.Array:
    """True where an MJX-Warp buffer overflowed in the last step; always False for MJX-JAX."""
    impl = getattr(d, "_impl", None)
    flags = getattr(impl, "overflow", None)
    if flags is None:
        return jnp.asarray(False)
    return jnp.any((flags & WARP_BUFFER_OVERFLOW_BITS) != 0)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Carry:
    """The MJX scan's carry: physics, the walk's State, overflow flag."""

    data: Any
    walk: State
    overflow: jax.Array


def mjx_model(mx, idx: RobotIndex, ind: controller.Individual, scenario: Scenario):
    """The mjx.Model one robot walks: `mx` with its own fields (robot_fields: its gravity, ...)."""
    own = robot_fields(ind, mx, idx, scenario)
    gravity = own.pop("opt.gravity").astype(mx.opt.gravity.dtype)
    return mx.replace(opt=mx.opt.replace(gravity=gravity),
                      **{k: v.astype(getattr(mx, k).dtype) for k, v in own.items()})


def mjx_start(d0, idx: RobotIndex, ind: controller.Individual, scenario: Scenario) -> Carry:
    """One robot's Carry at t = 0 from mjx.Data d0 (FIRST_READING)."""
    return Carry(d0, start(ind, observe_data(idx, d0), scenario), jnp.asarray(False))


def mjx_advance(mx, idx: RobotIndex, ind: controller.Individual, c: Carry, k0, n,
                scenario: Scenario, n_substeps: int, record: bool = False,
                fused_steps: bool = False, unroll: int = 1, pack_model: bool = True):
    """Walk one robot ticks k0 .. k0 + n - 1 from Carry c (k0 may be traced; so may n, without
    a record: one program then walks any number of ticks). Returns (Carry, Record or None): a
    walk cut into pieces is the same walk. `fused_steps`:
    on MJX-Warp, a tick's physics steps in one Warp call (physics_steps.py), the same walk;
    `unroll`: ticks per iteration of the scan's loop, the same computation (XLA may fuse and
    round it differently); `pack_model`: on MJX-Warp, the model's fields in one buffer made
    once before the loop (physics_steps.packed_model), the same walk."""
    head = idx.head_body
    mx = mjx_model(mx, idx, ind, scenario)
    packed = physics_steps.packed_model(mx, PER_ROBOT_FIELDS) if pack_model else None

    def body(c: Carry, k):
        with jax.named_scope("observation"):
            obs = observe_data(idx, c.data)
        st, ctrl, force, trace = tick(ind, c.walk, obs, k, idx, scenario)
        with jax.named_scope("physics"):
            xfrc = c.data.xfrc_applied.at[head, :3].set(force.astype(c.data.xfrc_applied.dtype))
            d = physics_steps.mjx_steps(mx, c.data.replace(ctrl=ctrl, xfrc_applied=xfrc),
                                        n_substeps, fused_steps, packed)
        # Warp's overflow bits are only ever set (until a reset): one look per tick sees them all
        overflow = c.overflow | buffer_overflow(d)
        out = Record(qpos=d.qpos, trace=trace, push_force=force) if record else None
        return Carry(data=d, walk=st, overflow=overflow), out

    if isinstance(n, int):
        return jax.lax.scan(body, c, k0 + jnp.arange(n), unroll=unroll)
    if record or unroll != 1:
        raise ValueError("a walk of a traced number of ticks has no record and no unroll")
    return jax.lax.fori_loop(0, n, lambda i, c: body(c, k0 + i)[0], c), None


def mjx_finish(idx: RobotIndex, ind: controller.Individual, c: Carry,
               scenario: Scenario) -> metrics.Metrics:
    """The metrics of a walk that reached the end of its duration."""
    return finish(ind, c.walk, observe_data(idx, c.data), scenario)


def rollout_mjx(mx, d0, idx: RobotIndex, ind: controller.Individual, scenario: Scenario,
                n_substeps: int, record: bool = False):
    """Walk one robot from mjx.Data d0 under its own gravity (its slope). Returns (Metrics,
    overflow, Record or None); `overflow` is True if any physics buffer overflowed (MJX-Warp):
    the walk must not be trusted. d0's sensors are those of the stand pose under the model's
    gravity (FIRST_READING); from the first physics step on, all are under the robot's own."""
    c, rec = mjx_advance(mx, idx, ind, mjx_start(d0, idx, ind, scenario), 0,
                         scenario.n_ticks(), scenario, n_substeps, record)
    return mjx_finish(idx, ind, c, scenario), c.overflow, rec


def diverged_in_c(warnings) -> np.ndarray:
    """C MuJoCo resets a simulation whose accelerations blow up (mjWARN_BADQACC) instead of
    returning NaN; its warning counter is the only trace, so it counts as divergence."""
    return np.asarray(warnings)[..., mujoco.mjtWarning.mjWARN_BADQACC, 1] > 0


@functools.cache
def _batched(idx: RobotIndex, scenario: Scenario, record: bool):
    """Jitted, vmapped start / tick / finish for the C MuJoCo loop (one compile per setting);
    the tick returns its Trace only for a record (each output costs a transfer every tick)."""
    obs = lambda arrays: observe(idx, *arrays)  # noqa: E731

    def one_tick(ind, st, a, k, stopped):  # a stopped robot's state stays as it was
        o = obs(a)
        new, ctrl, force, trace = tick(ind, st, o, k, idx, scenario)
        st = jax.tree.map(lambda n, o: jnp.where(stopped, o, n), new, st)
        return st, ctrl, force, ((trace, o.sensors) if record else None)

    start_b = jax.jit(jax.vmap(lambda ind, a: start(ind, obs(a), scenario)))
    tick_b = jax.jit(jax.vmap(one_tick, in_axes=(0, 0, 0, None, 0)))
    finish_b = jax.jit(jax.vmap(lambda ind, st, a, stopped: jax.tree.map(
        lambda n, o: jnp.where(stopped, o, n), finish(ind, st, obs(a), scenario), st.metrics)))
    return start_b, tick_b, finish_b


@functools.cache
def _decided_b(decided):
    return jax.jit(jax.vmap(decided))


def walk_mujoco(m: mujoco.MjModel, idx: RobotIndex, inds: controller.Individual,
                scenario: Scenario, threads: int | None = None, record: bool = False,
                decided=None, segment_ticks: int | None = None, stats: dict | None = None,
                substep_accel: bool = False):
    """Walk a batch of robots (leading axis of `inds`) in C MuJoCo on `threads` cores.
    Returns (Metrics, Record or None), batched; the controller and metrics run on the CPU.
    With `decided` (Metrics -> bool per robot, jittable), every `segment_ticks` ticks the robots
    it marks stop: the batch steps only the others (bit-identical to stepping all of them), and
    a stopped robot keeps the metrics it had then. `stats`, if given, receives the fraction of
    robot-ticks stepped ("simulated_fraction"). `substep_accel` (with `record`, a model with
    an IMU) also records the accelerometer after every physics step, not only every tick."""
    from mujoco import batch

    pop = jax.tree.leaves(inds)[0].shape[0]
    n, n_sub = scenario.n_ticks(), scenario.n_substeps(m)
    b = batch.Batch(m, nsim=pop, nthread=threads or os.cpu_count() or 1)
    fields = [b.bind(f) for f in OBSERVED_FIELDS]
    ctrl, xfrc = b.bind("ctrl"), b.bind("xfrc_applied")
    b.reset(keyframe=idx.stand_key)  # and mj_forward: sensors and poses at t = 0
    own = robot_fields(jax.tree.map(np.asarray, inds), m, idx, scenario, xp=np)
    for name, value in own.items():  # after the reset: FIRST_READING
        field = b.expand(name)
        field[:] = np.broadcast_to(value, field.shape)
    recs = []
    with jax.default_device(jax.devices("cpu")[0]):
        start_b, tick_b, finish_b = _batched(idx, scenario, record)
        arrays = lambda: [np.asarray(f) for f in fields]  # noqa: E731
        st = start_b(inds, arrays())
        stopped, ids, stepped = np.zeros(pop, bool), None, 0  # ids None: all
        diverged = np.zeros(pop, bool)  # C MuJoCo's warning while the robot still stood
        for k in range(n):
            if decided is not None and k and k % segment_ticks == 0:
                stopped |= np.asarray(_decided_b(decided)(st.metrics)) | diverged
                ids = np.flatnonzero(~stopped)
                if not len(ids):
                    break
            st, c, force, trace = tick_b(inds, st, arrays(), k, stopped)
            ctrl[:] = np.asarray(c)
            xfrc[:, idx.head_body, :3] = np.asarray(force)
            sub = []
            if substep_accel:  # one physics step at a time: the same steps; the sensors after
                # step j describe the state before it, at tick time + j physics steps
                sensordata = fields[OBSERVED_FIELDS.index("sensordata")]
                for _ in range(n_sub):
                    b.step(ids, nstep=1)
                    sub.append(np.array(sensordata[:, idx.accel_adr:idx.accel_adr + 3]))
            else:
                b.step(ids, nstep=n_sub)
            stepped += pop if ids is None else len(ids)
            warned = diverged_in_c(b.warning) & ~stopped & ~diverged
            if warned.any():  # as Metrics.diverged: only a robot not fallen before this tick
                diverged |= warned & np.isinf(np.asarray(st.metrics.fall_time))
            if record:
                recs.append((np.array(fields[OBSERVED_FIELDS.index("qpos")]),
                             *jax.device_get(trace), np.asarray(force), np.stack(sub, 1)
                             if sub else None))
        if stats is not None:
            stats["simulated_fraction"] = stepped / (pop * n)
        acc = finish_b(inds, st, arrays(), stopped)
    acc = dataclasses.replace(acc, diverged=acc.diverged | diverged)
    rec = None
    if record:
        qpos, traces, sensors, force, sub = zip(*recs)
        stack = lambda *a: np.stack(a, 1)  # noqa: E731
        rec = Record(qpos=np.stack(qpos, 1), trace=jax.tree.map(stack, *traces),
                     push_force=np.stack(force, 1),
                     substep_accel=np.stack(sub, 1) if substep_accel else None,
                     sensors=jax.tree.map(stack, *sensors))
    return acc, rec


def rollout_mujoco(m: mujoco.MjModel, idx: RobotIndex, ind: controller.Individual,
                   scenario: Scenario, record: bool = False):
    """Walk one robot in C MuJoCo: `walk_mujoco` on a batch of one. Returns (Metrics, Record or
    None), unbatched."""
    one = jax.tree.map(lambda a: jnp.asarray(a)[None], ind)
    acc, rec = walk_mujoco(m, idx, one, scenario, threads=1, record=record)
    return jax.tree.map(lambda a: a[0], (acc, rec))


def mjx_initial_data(m: mujoco.MjModel, idx: RobotIndex):
    """mjx.Data at the stand keyframe (forward-computed)."""
    mjx = import_mjx()

    return mjx.put_data(m, stand_data(m, idx))
