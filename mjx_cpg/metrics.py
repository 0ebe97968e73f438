"""Running per-robot walk metrics: O(1) state in the scan carry, never a trajectory.

`init(obs)` at the start, `update(m, obs, t)` once per control tick, `summary(m, duration)` at the
end. Pure jax, written for one robot (vmap outside); the C MuJoCo backend feeds it the same
observations, so both backends measure walks identically.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from mjx_cpg.robot import Observation

# A fall: the torso origin below this height (m; it stands at 0.278 m in the stand pose) or the
# torso's z axis tilted more than FALL_TILT_DEG from vertical.
FALL_HEIGHT_M = 0.18
FALL_TILT_DEG = 50.0


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Metrics:
    start_pos: jax.Array  # (3,) torso position at t = 0
    last_pos: jax.Array  # (3,) torso position at the last update
    min_height: jax.Array  # lowest torso height (m)
    max_tilt: jax.Array  # largest torso inclination from vertical (rad)
    fall_time: jax.Array  # first time a fall was seen (s), +inf if none
    diverged: jax.Array  # any non-finite state seen


def torso_tilt(obs: Observation) -> jax.Array:
    """Angle between the torso's z axis and the world vertical (rad)."""
    return jnp.arccos(jnp.clip(obs.torso_mat[2, 2], -1.0, 1.0))


def init(obs: Observation) -> Metrics:
    z = obs.torso_pos[2]
    return Metrics(start_pos=obs.torso_pos, last_pos=obs.torso_pos, min_height=z,
                   max_tilt=torso_tilt(obs), fall_time=jnp.asarray(jnp.inf, z.dtype),
                   diverged=jnp.asarray(False))


def update(m: Metrics, obs: Observation, t) -> Metrics:
    finite = jnp.all(jnp.isfinite(obs.torso_pos)) & jnp.all(jnp.isfinite(obs.torso_mat))
    tilt = torso_tilt(obs)
    z = obs.torso_pos[2]
    fell_now = (z < FALL_HEIGHT_M) | (tilt > jnp.deg2rad(FALL_TILT_DEG)) | ~finite
    fall_time = jnp.where(jnp.isinf(m.fall_time) & fell_now, jnp.asarray(t, z.dtype), m.fall_time)
    return Metrics(
        start_pos=m.start_pos,
        last_pos=jnp.where(finite, obs.torso_pos, m.last_pos),
        min_height=jnp.where(finite, jnp.minimum(m.min_height, z), m.min_height),
        max_tilt=jnp.where(finite, jnp.maximum(m.max_tilt, tilt), m.max_tilt),
        fall_time=fall_time,
        diverged=m.diverged | ~finite,
    )


def summary(m: Metrics, duration: float) -> dict:
    """Plain-Python numbers for printing and JSON (one robot)."""
    dx, dy = (m.last_pos - m.start_pos)[:2].tolist()
    fall_time = float(m.fall_time)
    return {
        "velocity_cm_s": 100.0 * dx / duration,
        "distance_m": dx,
        "lateral_deviation_m": abs(dy),
        "fell": bool(fall_time != float("inf")),
        "fall_time_s": None if fall_time == float("inf") else fall_time,
        "min_torso_height_m": float(m.min_height),
        "max_torso_inclination_deg": float(jnp.rad2deg(m.max_tilt)),
        "diverged": bool(m.diverged),
    }
