"""Disturbances a walk meets: pushes on the head (per robot, traced, so a batch can sweep them).

A push is a force at the head's centre of mass (MuJoCo `xfrc_applied` on the Head body),
horizontal, pointing at `azimuth_deg` in the robot's floor frame (0 = the torso's current heading,
90 = its left), starting at `start_s` for `duration_s`, with a half-sine profile (peak
`force_n`, impulse 2/pi force x duration) or a rectangular one (impulse force x duration). The
force is held over each 10 ms control tick at its value at the tick's midpoint, and the impulse
reported is the one actually applied (sum of force x tick).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from mjx_cpg.robot import Truth

PROFILES = ("half-sine", "rectangular")


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Push:
    force_n: jax.Array  # peak force, N (0: no push)
    duration_s: jax.Array
    azimuth_deg: jax.Array
    start_s: jax.Array
    rectangular: jax.Array  # 1.0: rectangular profile, 0.0: half-sine


def push(force_n=0.0, duration_s=0.1, azimuth_deg=0.0, start_s=0.0, profile="half-sine") -> Push:
    if profile not in PROFILES:
        raise ValueError(f"unknown push profile {profile!r} (use one of {', '.join(PROFILES)})")
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return Push(force_n=f(force_n), duration_s=f(duration_s), azimuth_deg=f(azimuth_deg),
                start_s=f(start_s), rectangular=f(profile == "rectangular"))



def push_magnitude(p: Push, t) -> jax.Array:
    """Force magnitude (N) at time t."""
    s = (t - p.start_s) / jnp.maximum(p.duration_s, 1e-9)
    inside = (s >= 0) & (s < 1)
    shape = jnp.where(p.rectangular > 0.5, 1.0, jnp.sin(jnp.pi * jnp.clip(s, 0.0, 1.0)))
    return jnp.where(inside, p.force_n * shape, 0.0)


def head_force(p: Push, truth: Truth, t, dt: float) -> jax.Array:
    """World-frame force (3,) on the head over the tick [t, t + dt)."""
    heading = jnp.arctan2(truth.torso_mat[1, 0], truth.torso_mat[0, 0])
    a = heading + jnp.deg2rad(p.azimuth_deg)
    mag = push_magnitude(p, t + dt / 2)
    return mag * jnp.stack([jnp.cos(a), jnp.sin(a), jnp.zeros_like(a)])
