"""The 4-neuron Matsuoka CPG of the paper: eq. (1)-(2), Table II weights, Table III constants.

    tau  du_i/dt = -u_i - sum_j w_ji y_j - beta v_i + u_e + f_i          (1)
    tau' dv_i/dt = -v_i + y_i,           y_i = max(0, u_i)                (2)
    tau = tau_o K_f,  tau' = tau'_o K_f

Table II is read so that w_ij is the weight from neuron i onto neuron j (docs/design.md: the
literal reading turns the network the other way and the paper's gaits walk backwards); it then
cycles y1 -> y2 -> y3 -> y4, each 90 degrees behind the one before, with a period of
1.6066 K_f seconds.

Integration: classical fourth-order Runge-Kutta with a fixed step (the control tick, 10 ms by
default, i.e. tau/28 at the fastest K_f in Table IV). The kink of max(0, u) costs RK4 its order at
the switching instants only; against a tolerance-1e-10 `solve_ivp` solution the period and phase
error at dt = 10 ms is under 0.1 % (tests/test_cpg.py).

Because K_f scales both time constants, it only rescales time: the limit cycle is the same set
of states for every K_f, so one fixed initial state on it (`LIMIT_CYCLE_START`, the instant where
y1 peaks) starts every individual at the same phase.

Phase: the fraction of a period since the peak of y1, in degrees (0..360; y2 peaks near 90, y3
near 180, y4 near 270). `state_at_phase` gives the state on the limit cycle at a phase, from one
period tabulated once (`CYCLE_SAMPLES` states, interpolated): the phase-resetting controller
(section II.E) sets the CPG to it.

`python -m mjx_cpg.cpg --kf 0.741 --seconds 10 --csv cpg.csv --plot cpg.png` writes the outputs
(CSV header `t,y1,y2,y3,y4`) and a plot like the paper's Fig. 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import sys

import jax
import jax.numpy as jnp
import numpy as np

from mjx_cpg import cli, standalone

# The paper's constants (Tables II, III) and the limit cycle's start, in numpy: one copy for this
# module and the numpy controller (standalone.py).
from mjx_cpg.standalone import (BETA, CYCLE_SAMPLES, LIMIT_CYCLE_START, PERIOD_KF1,  # noqa: F401
                                TAU_O, TAU_PRIME_O, U_E, WEIGHTS, cycle_table)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class CPGState:
    """Membrane potentials u and fatigue (adaptation) states v of the four neurons."""

    u: jax.Array
    v: jax.Array

    @property
    def y(self) -> jax.Array:
        return jnp.maximum(self.u, 0.0)


def initial_state() -> CPGState:
    """The fixed start on the limit cycle shared by every individual."""
    return CPGState(u=jnp.asarray(LIMIT_CYCLE_START[:4]), v=jnp.asarray(LIMIT_CYCLE_START[4:]))


def state_at_phase(phase_deg) -> CPGState:
    """The limit-cycle state at a phase (degrees after the peak of y1), for any K_f (K_f only
    rescales time, so the cycle's states are the same)."""
    table = jnp.asarray(cycle_table(), jnp.result_type(float))
    x = jnp.mod(jnp.asarray(phase_deg, table.dtype), 360.0) / 360.0 * CYCLE_SAMPLES
    i = jnp.clip(jnp.floor(x).astype(jnp.int32), 0, CYCLE_SAMPLES - 1)
    w = x - i
    s = (1 - w) * table[i] + w * table[i + 1]
    return CPGState(u=s[:4], v=s[4:])


def phase_deg(state: CPGState) -> jax.Array:
    """The CPG's phase read off its state (standalone.phase_deg: the angle of (u1 - u3,
    u2 - u4) from the limit cycle's start)."""
    return standalone.phase_deg(state.u, jnp)


def derivative(state: CPGState, k_f, f) -> CPGState:
    """Right-hand side of eq. (1)-(2); f is the feedback input (4,) (zero in open loop)."""
    y = state.y
    inhibition = jnp.asarray(WEIGHTS, y.dtype).T @ y  # neuron j gets sum_i w_ij y_i
    du = (-state.u - inhibition - BETA * state.v + U_E + f) / (TAU_O * k_f)
    dv = (-state.v + y) / (TAU_PRIME_O * k_f)
    return CPGState(u=du, v=dv)


def step(state: CPGState, dt, k_f, f=0.0) -> CPGState:
    """One RK4 step of length dt (s)."""
    f = jnp.broadcast_to(jnp.asarray(f, state.u.dtype), state.u.shape)

    def add(s, ds, h):
        return jax.tree.map(lambda a, b: a + h * b, s, ds)

    k1 = derivative(state, k_f, f)
    k2 = derivative(add(state, k1, dt / 2), k_f, f)
    k3 = derivative(add(state, k2, dt / 2), k_f, f)
    k4 = derivative(add(state, k3, dt), k_f, f)
    return jax.tree.map(lambda s, a, b, c, d: s + dt / 6 * (a + 2 * b + 2 * c + d),
                        state, k1, k2, k3, k4)


def simulate(k_f, seconds: float, dt: float = 0.005, state: CPGState | None = None) -> jax.Array:
    """Open-loop outputs y (n, 4) at t = 0, dt, ..., from `state` (default: the fixed start)."""
    n = int(round(seconds / dt)) + 1
    state = initial_state() if state is None else state

    def body(s, _):
        return step(s, dt, k_f), s.y

    _, ys = jax.lax.scan(body, state, None, length=n)
    return ys


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m mjx_cpg.cpg",
        description="Integrate the open-loop 4-neuron Matsuoka CPG and write its outputs.")
    p.add_argument("--kf", type=float, default=1.0,
                   help="frequency gain K_f (tau = tau_o K_f; period = 1.6066 K_f s). Default 1.0")
    p.add_argument("--seconds", type=float, default=10.0,
                   help="simulated time in s (default 10; at most 3600)")
    p.add_argument("--dt", type=float, default=0.005,
                   help="RK4 step and CSV sample interval in s (default 0.005: 200 rows per s)")
    p.add_argument("--csv", type=pathlib.Path, help="write t,y1,y2,y3,y4 to this CSV file")
    p.add_argument("--plot", type=pathlib.Path,
                   help="write a plot like the paper's Fig. 2 (.png, .pdf or .svg)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if not (args.kf > 0):
        raise cli.UserError("--kf must be positive")
    cli.seconds("--seconds", args.seconds)
    if not (0 < args.dt <= 0.01):
        raise cli.UserError("--dt must be in (0, 0.01] s (at least 100 rows per second)")
    if args.csv:
        cli.writable_file(args.csv)
    if args.plot:
        cli.writable_file(args.plot, cli.PLOT_SUFFIXES)
    ys = np.asarray(simulate(args.kf, args.seconds, args.dt))
    t = np.arange(len(ys)) * args.dt
    print(f"K_f = {args.kf}: period {PERIOD_KF1 * args.kf:.4f} s, peak output {ys.max():.4f}, "
          f"{len(ys)} samples")
    if args.csv:
        np.savetxt(args.csv, np.column_stack([t, ys]), delimiter=",", header="t,y1,y2,y3,y4",
                   comments="", fmt="%.6f")
        print(f"wrote {args.csv}")
    if args.plot:
        from mjx_cpg.plots import plot_cpg

        plot_cpg(t, ys, args.kf, args.plot)
        print(f"wrote {args.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(cli.run(main))
