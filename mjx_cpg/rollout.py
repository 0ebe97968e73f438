"""One robot's walk: CPG -> joint targets -> physics -> sensors -> metrics, per control tick.

The controller (`control`) and the metrics are the same jax code for both backends:
* `rollout_mjx`: a `lax.scan` over control ticks with MJX physics substeps, written for one robot
  (vmap it over a population outside); running sums only, plus an optional qpos record.
* `rollout_mujoco`: the same ticks stepped by C MuJoCo from Python (one jitted controller call
  per tick), the CPU reference and the oracle for MJX.

Start: the `stand` keyframe; the CPG at its fixed limit-cycle state. Over the first `ramp_s`
seconds the targets blend linearly from the stand pose to the gait (biases and amplitudes), so no
individual jumps from the standing pose.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from mjx_cpg import cpg, gait, metrics
from mjx_cpg.robot import (RobotIndex, import_mjx, observe, observe_mjx, observe_mujoco,
                           stand_data)


@dataclasses.dataclass(frozen=True)
class Scenario:
    """What is simulated (static: changing it recompiles)."""

    duration: float = 30.0  # s
    control_dt: float = 0.01  # s; NAO's 10 ms servo cycle; the CPG's RK4 step
    ramp_s: float = 1.0  # s of blend from the stand pose into the gait

    def n_ticks(self) -> int:
        return int(round(self.duration / self.control_dt))

    def n_substeps(self, m: mujoco.MjModel) -> int:
        n = self.control_dt / m.opt.timestep
        if abs(n - round(n)) > 1e-9 or round(n) < 1:
            raise ValueError(f"control_dt {self.control_dt} is not a multiple of the physics "
                             f"timestep {m.opt.timestep}")
        return int(round(n))


def control(params: gait.GaitParams, state: cpg.CPGState, t, stand_ctrl, idx: RobotIndex,
            scenario: Scenario):
    """One control tick: targets from the current CPG output, then advance the CPG by one tick."""
    ramp = jnp.clip(t / scenario.ramp_s, 0.0, 1.0)
    tgt = idx.ctrl_from_targets(gait.targets(params, state.y))
    ctrl = stand_ctrl + ramp * (tgt - stand_ctrl)
    return cpg.step(state, scenario.control_dt, params.k_f), ctrl


def open_loop_controls(params: gait.GaitParams, stand_ctrl, idx: RobotIndex,
                       scenario: Scenario) -> jax.Array:
    """Every tick's controls (n_ticks, nu) of an open-loop walk, computed before it: the CPG
    reads no sensor, so the controls do not depend on the physics."""
    def tick(s, k):
        return control(params, s, k * scenario.control_dt, stand_ctrl, idx, scenario)
    return jax.lax.scan(tick, cpg.initial_state(), jnp.arange(scenario.n_ticks()))[1]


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


def rollout_mjx(mx, d0, idx: RobotIndex, params: gait.GaitParams, scenario: Scenario,
                n_substeps: int, record: bool = False, precompute_controls: bool = False):
    """Walk one robot from mjx.Data d0.

    precompute_controls: compute the whole walk's controls first (`open_loop_controls`), so the
    physics loop's body holds no CPG; the same walk, for timing the controller's share.
    Returns (Metrics, overflow, qpos per tick or None); `overflow` is True if any physics
    buffer overflowed (MJX-Warp), in which case the walk must not be trusted.
    """
    mjx = import_mjx()

    stand_ctrl = d0.ctrl
    n = scenario.n_ticks()
    ctrls = open_loop_controls(params, stand_ctrl, idx, scenario) if precompute_controls else None

    def substep(_, carry):
        d, overflow = carry
        d = mjx.step(mx, d)
        return d, overflow | buffer_overflow(d)

    def tick(carry, x):
        (d, s, acc, overflow), (k, ctrl) = carry, x
        t = k * scenario.control_dt
        acc = metrics.update(acc, observe_mjx(idx, d), t, scenario.control_dt)
        if ctrl is None:
            s, ctrl = control(params, s, t, stand_ctrl, idx, scenario)
        d, overflow = jax.lax.fori_loop(0, n_substeps, substep, (d.replace(ctrl=ctrl), overflow))
        return (d, s, acc, overflow), (d.qpos if record else None)

    s0 = None if precompute_controls else cpg.initial_state()  # no CPG in the loop when precomputed
    carry0 = (d0, s0, metrics.init(observe_mjx(idx, d0)), jnp.asarray(False))
    (d, _, acc, overflow), qpos = jax.lax.scan(tick, carry0, (jnp.arange(n), ctrls))
    acc = metrics.update(acc, observe_mjx(idx, d), n * scenario.control_dt, scenario.control_dt)
    return acc, overflow, qpos


def tick(params, s, acc, k, obs_arrays, stand_ctrl, idx: RobotIndex, scenario: Scenario):
    """Metrics update and control for one tick of a C MuJoCo walk (arrays of MjData)."""
    t = k * scenario.control_dt
    acc = metrics.update(acc, observe(idx, *obs_arrays), t, scenario.control_dt)
    s, ctrl = control(params, s, t, stand_ctrl, idx, scenario)
    return s, acc, ctrl


_tick_jit = jax.jit(tick, static_argnames=("idx", "scenario"))


def diverged_in_c(warnings) -> np.ndarray:
    """C MuJoCo resets a simulation whose accelerations blow up (mjWARN_BADQACC) instead of
    returning NaN; its warning counter is the only trace, so it counts as divergence."""
    return np.asarray(warnings)[..., mujoco.mjtWarning.mjWARN_BADQACC, 1] > 0


def rollout_mujoco(m: mujoco.MjModel, idx: RobotIndex, params: gait.GaitParams,
                   scenario: Scenario, record: bool = False):
    """Walk one robot in C MuJoCo. Returns (Metrics, qpos per tick (n, nq) or None)."""
    d = stand_data(m, idx)
    n_sub = scenario.n_substeps(m)
    stand_ctrl = jnp.asarray(d.ctrl, jnp.float32)
    arrays = lambda: (d.xpos, d.xmat, d.site_xpos, d.site_xmat, d.sensordata)  # noqa: E731
    s, acc = cpg.initial_state(), metrics.init(observe_mujoco(idx, d))
    n = scenario.n_ticks()
    qpos = np.empty((n, m.nq)) if record else None
    for k in range(n):
        s, acc, ctrl = _tick_jit(params, s, acc, k, arrays(), stand_ctrl, idx, scenario)
        d.ctrl[:] = np.asarray(ctrl)
        mujoco.mj_step(m, d, nstep=n_sub)
        if record:
            qpos[k] = d.qpos
    acc = metrics.update(acc, observe_mujoco(idx, d), n * scenario.control_dt, scenario.control_dt)
    warn = np.array([[w.lastinfo, w.number] for w in d.warning])
    return dataclasses.replace(acc, diverged=acc.diverged | diverged_in_c(warn)), qpos


def mjx_initial_data(m: mujoco.MjModel, idx: RobotIndex):
    """mjx.Data at the stand keyframe (forward-computed)."""
    mjx = import_mjx()

    return mjx.put_data(m, stand_data(m, idx))
