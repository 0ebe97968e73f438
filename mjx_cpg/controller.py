"""The controller of one robot: one tick, the same pure jax function for every backend.

    tick(individual, state, sensors, t) -> (state, joint targets, trace)

per 10 ms control tick: the feedback controllers read the sensors (feedback.py) and modulate the
gait (bias1, xi, the neurons' inputs f, a phase reset); the joint targets come from the current
CPG outputs by eq. (3) (gait.py), blended in from the stand pose over the first `ramp_s`; the
CPG then advances one RK4 step with the feedback inputs. The MJX scan and the C MuJoCo loop
(rollout.py) both call it; it never sees the simulator's true state.

`Individual` is everything one robot's walk varies: gait parameters (genes, xi, K_f, k5),
feedback gains, its ground (slope, friction, terrain), its pushes and its body's masses. It is
built once where a population or a command line is turned into robots, and padded, sharded and
chunked as one pytree (`jax.tree.map`).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from mjx_cpg import cpg, feedback, gait, world
from mjx_cpg.robot import RobotIndex, Sensors


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Individual:
    gait: gait.GaitParams
    gains: feedback.Gains
    ground: world.Ground
    push: world.Push
    mass_scale: jax.Array  # (nbody,) factor on each body's mass and inertia, or (1,) for all;
    #                        acts in a Scenario with vary_body

    @classmethod
    def build(cls, genes, xi, k_f, k5=0.0, gains: feedback.Gains | None = None,
              push: world.Push | None = None, slope_deg=0.0, ground: world.Ground | None = None,
              mass_scale=1.0) -> "Individual":
        """Individuals for genes (..., 10) (float32); xi, K_f, k5, the gains, the pushes
        (fields (K,), or (..., K) per robot), the ground (`ground`, else flat or `slope_deg`) and
        the mass scale broadcast to the batch shape unless given per robot."""
        genes = jnp.asarray(genes, jnp.float32)
        batch = genes.shape[:-1]
        g = gains if gains is not None else feedback.gains()
        p = push if push is not None else world.push()  # no push: 0 N

        def spread(tree, per_robot_ndim):
            return jax.tree.map(lambda a, nd: jnp.broadcast_to(
                jnp.asarray(a, jnp.float32), batch + jnp.shape(a)[jnp.ndim(a) - nd:]),
                tree, per_robot_ndim)

        g_nd = feedback.Gains(**{k: (1 if k == "reset_phase_deg" else 0) for k in feedback.FIELDS})
        p_nd = world.Push(**{f.name: 1 for f in dataclasses.fields(world.Push)})
        return cls(gait=gait.GaitParams.from_genes(genes, xi, k_f, k5), gains=spread(g, g_nd),
                   ground=spread(ground if ground is not None else world.ground(slope_deg),
                                 world.Ground(slope_deg=0, friction=0, terrain_on=0)),
                   mass_scale=spread(jnp.atleast_1d(jnp.asarray(mass_scale, jnp.float32)), 1),
                   push=spread(p, p_nd))

    def with_genes(self, genes) -> "Individual":
        """The same robots with other genes (the GA's new population)."""
        new = gait.GaitParams.from_genes(genes, self.gait.xi, self.gait.k_f, self.gait.k5)
        return dataclasses.replace(self, gait=new)

    def with_gains(self, gains: feedback.Gains) -> "Individual":
        """The same robots with other feedback gains (the gains search's population)."""
        return dataclasses.replace(self, gains=gains)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class State:
    cpg: cpg.CPGState
    feedback: feedback.State


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Trace:
    """One tick's controller signals (the rows of `evaluate --trace`)."""

    y: jax.Array  # (4,) CPG outputs used for this tick's targets
    theta_hat: jax.Array  # estimated trunk pitch, rad
    f_left: jax.Array  # F_L, N
    f_right: jax.Array  # F_R, N
    mu_x_cm: jax.Array  # sagittal ZMP margin from the FSRs, cm
    accel: jax.Array  # (3,) accelerometer, m/s^2 (zeros without an IMU)
    xi: jax.Array  # the modulated stride
    bias1: jax.Array  # the modulated bias1
    push_signal: jax.Array  # horizontal acceleration off the gait's at this phase, m/s^2
    detected: jax.Array  # a push detected at this tick
    reset: jax.Array  # the CPG was reset at this tick
    posture_held: jax.Array  # the posture hold left bias1 at the gait's at this tick


def init(ind: Individual, s: Sensors) -> State:
    return State(cpg=cpg.initial_state(), feedback=feedback.init(s, ind.gains))


def tick(ind: Individual, st: State, s: Sensors, t, idx: RobotIndex, sw: feedback.Switches,
         dt: float, ramp_s: float):
    """One control tick: (new State, controls in actuator order, Trace)."""
    p = ind.gait
    ramp = jnp.clip(t / ramp_s, 0.0, 1.0)
    fb, fx = feedback.update(sw, st.feedback, s, ind.gains, p.bias1, p.xi,
                             cpg.phase_deg(st.cpg), t, ramp, jnp.where(t < ramp_s, 1 / ramp_s, 0.0),
                             dt)
    c = feedback.apply_reset(st.cpg, fx)
    p = dataclasses.replace(p, bias1=fx.bias1, xi=fx.xi, k5=p.k5 if sw.turn else 0.0)
    # the stand pose carries the posture loop's correction of the hip pitch, as bias1 does
    # the gait's (eq. (3)): it acts from the first tick, and the ramp blends like with like
    stand = jnp.asarray(idx.stand_ctrl, jnp.result_type(p.a)) + fx.stand_hip_pitch * jnp.asarray(
        idx.hip_pitch_mask, jnp.result_type(p.a))
    tgt = idx.ctrl_from_targets(gait.targets(p, c.y))
    ctrl = stand + ramp * (tgt - stand)
    accel = s.accel if s.accel is not None else jnp.zeros(3, s.fsr.dtype)
    trace = Trace(y=c.y, theta_hat=fb.pitch, f_left=fx.f_left, f_right=fx.f_right,
                  mu_x_cm=fx.mu_x_cm, accel=accel, xi=fx.xi, bias1=fx.bias1,
                  push_signal=fx.push_signal, detected=fx.detected, reset=fx.reset_now,
                  posture_held=fx.held)
    return State(cpg=cpg.step(c, dt, p.k_f, fx.f), feedback=fb), ctrl, trace


def max_turn_k5(idx: RobotIndex) -> float:
    """The largest |k5| whose HipYawPitch = k5 (y1 - y3) stays inside the joint's range on the
    limit cycle (y1 - y3 swings symmetrically)."""
    y = jnp.maximum(jnp.asarray(cpg.cycle_table()[:, :4]), 0.0)
    swing = float(jnp.abs(y[:, 0] - y[:, 2]).max())
    lo, hi = idx.hip_yaw_pitch_range
    return min(abs(lo), abs(hi)) / swing
