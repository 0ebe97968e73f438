"""Running per-robot walk metrics: O(1) state in the scan carry, never a trajectory.

`init(obs)` at the start, `update(m, obs, t, dt)` once per control tick, `summary(m, duration)`
at the end. Pure jax, written for one robot (vmap outside); the C MuJoCo backend feeds it the same
observations, so both backends measure walks identically.

Definitions (the paper leaves them open; fitness.py explains how they are scored):
* forward distance / velocity: torso displacement along the world x axis (the robot starts facing
  +x) over the evaluation period; straight-line distance: |displacement| in the floor plane;
  lateral deviation: |y| displacement, the distance from the straight path at the end.
* ZMP: on flat ground the zero-moment point is the centre of pressure, computed from the eight
  corner normal forces (the FSRs) at the corners' positions. The support polygon is the convex hull
  of the corners carrying more than SUPPORT_FORCE_N; the stability margin is the signed distance
  from the ZMP to the polygon's nearest edge (positive inside), computed exactly by testing every
  pair of corners for being a hull edge. With fewer than three loaded corners there is no polygon
  and the margin is NO_SUPPORT_MARGIN_M. The sagittal margin (for the stride controller) is the
  distance from the ZMP to the nearer of the polygon's front and back extremes along x.
* torso inclination: the angle of the torso's z axis from vertical. `max_tilt` is its largest
  instantaneous value; `max_posture_tilt` is the largest value of its exponential moving average
  (time constant POSTURE_TAU_S), the sustained lean that the paper's 16-degree restriction is about.
* swing foot: a foot carrying under SUPPORT_FORCE_N in all. A swing sample is good when the sole
  (its centre) is at least SWING_CLEARANCE_M above the floor and the sole is within
  SWING_PARALLEL_DEG of level (the paper: "parallel to the floor and with the sole's height
  higher than 1 cm").
"""

from __future__ import annotations

import dataclasses
import itertools

import jax
import jax.numpy as jnp
import numpy as np

from mjx_cpg.robot import Observation

# A fall: the torso origin below this height (m; it stands at 0.278 m in the stand pose) or the
# torso's z axis tilted more than FALL_TILT_DEG from vertical.
FALL_HEIGHT_M = 0.18
FALL_TILT_DEG = 50.0
SUPPORT_FORCE_N = 1.0
NO_SUPPORT_MARGIN_M = -0.05
ZMP_MARGIN_THRESHOLD_M = 0.01
SWING_CLEARANCE_M = 0.01
SWING_PARALLEL_DEG = 10.0
POSTURE_TAU_S = 0.5

_PAIRS = np.array([(i, j) for i, j in itertools.permutations(range(8), 2)])  # directed edges


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Metrics:
    start_pos: jax.Array  # (3,) torso position at t = 0
    last_pos: jax.Array  # (3,) torso position at the last update
    min_height: jax.Array  # lowest torso height (m)
    max_tilt: jax.Array  # largest instantaneous torso inclination (rad)
    posture_tilt: jax.Array  # moving average of the inclination (rad)
    max_posture_tilt: jax.Array  # its largest value (rad)
    fall_time: jax.Array  # first time a fall was seen (s), +inf if none
    diverged: jax.Array  # any non-finite state seen
    n: jax.Array  # samples seen
    n_margin_ok: jax.Array  # samples with a stability margin above ZMP_MARGIN_THRESHOLD_M
    sum_margin: jax.Array  # sum of stability margins (m)
    min_margin: jax.Array  # smallest stability margin (m)
    sum_sagittal_margin: jax.Array  # sum of sagittal margins (m)
    n_swing: jax.Array  # foot-samples in swing
    n_swing_good: jax.Array  # of which clear of the floor and parallel to it


def torso_tilt(obs: Observation) -> jax.Array:
    """Angle between the torso's z axis and the world vertical (rad)."""
    return jnp.arccos(jnp.clip(obs.torso_mat[2, 2], -1.0, 1.0))


def zmp(obs: Observation) -> jax.Array:
    """Centre of pressure of the foot forces in the floor plane (2,), the ZMP on flat ground."""
    f = jnp.maximum(obs.fsr, 0.0)
    return (f @ obs.corners[:, :2]) / jnp.maximum(f.sum(), 1e-9)


def support_margin(points: jax.Array, active: jax.Array, c: jax.Array) -> jax.Array:
    """Signed distance (m) from c (2,) to the convex hull of the active points (8, 2)."""
    i, j = _PAIRS[:, 0], _PAIRS[:, 1]
    e = points[j] - points[i]  # (56, 2)
    rel = points[None, :, :] - points[i][:, None, :]  # (56, 8, 2)
    cross = e[:, None, 0] * rel[..., 1] - e[:, None, 1] * rel[..., 0]
    # i -> j is a counter-clockwise hull edge when no active point lies to its right
    edge = jnp.all(jnp.where(active[None, :], cross >= -1e-9, True), 1) & active[i] & active[j]
    length = jnp.maximum(jnp.linalg.norm(e, axis=1), 1e-9)
    dist = (e[:, 0] * (c[1] - points[i, 1]) - e[:, 1] * (c[0] - points[i, 0])) / length
    margin = jnp.min(jnp.where(edge, dist, jnp.inf))
    return jnp.where(active.sum() >= 3, margin, NO_SUPPORT_MARGIN_M)


def sagittal_margin(points: jax.Array, active: jax.Array, c: jax.Array) -> jax.Array:
    """Distance (m) from c to the nearer of the support's front and back extremes along x."""
    x = points[:, 0]
    front = jnp.max(jnp.where(active, x, -jnp.inf))
    back = jnp.min(jnp.where(active, x, jnp.inf))
    return jnp.where(active.sum() >= 3, jnp.minimum(front - c[0], c[0] - back), NO_SUPPORT_MARGIN_M)


def stability(obs: Observation) -> tuple[jax.Array, jax.Array]:
    """(stability margin, sagittal margin) of one observation, m."""
    active = obs.fsr > SUPPORT_FORCE_N
    c = zmp(obs)
    pts = obs.corners[:, :2]
    return support_margin(pts, active, c), sagittal_margin(pts, active, c)


def swing_samples(obs: Observation) -> tuple[jax.Array, jax.Array]:
    """(feet in swing, of which clear and parallel), each 0..2."""
    load = obs.fsr.reshape(2, 4).sum(1)
    swing = load < SUPPORT_FORCE_N
    level = obs.sole_mat[:, 2, 2] >= jnp.cos(jnp.deg2rad(SWING_PARALLEL_DEG))
    good = swing & (obs.sole_pos[:, 2] >= SWING_CLEARANCE_M) & level
    return swing.sum(), good.sum()


def init(obs: Observation) -> Metrics:
    z = obs.torso_pos[2]
    zero = jnp.zeros((), z.dtype)
    count = jnp.zeros((), jnp.int32)
    tilt = torso_tilt(obs)
    return Metrics(start_pos=obs.torso_pos, last_pos=obs.torso_pos, min_height=z, max_tilt=tilt,
                   posture_tilt=tilt, max_posture_tilt=tilt,
                   fall_time=jnp.asarray(jnp.inf, z.dtype), diverged=jnp.asarray(False),
                   n=count, n_margin_ok=count, sum_margin=zero,
                   min_margin=jnp.asarray(jnp.inf, z.dtype), sum_sagittal_margin=zero,
                   n_swing=count, n_swing_good=count)


def update(m: Metrics, obs: Observation, t, dt: float) -> Metrics:
    finite = (jnp.all(jnp.isfinite(obs.torso_pos)) & jnp.all(jnp.isfinite(obs.torso_mat))
              & jnp.all(jnp.isfinite(obs.fsr)) & jnp.all(jnp.isfinite(obs.corners)))
    tilt = torso_tilt(obs)
    z = obs.torso_pos[2]
    fell_now = (z < FALL_HEIGHT_M) | (tilt > jnp.deg2rad(FALL_TILT_DEG)) | ~finite
    margin, sagittal = stability(obs)
    n_swing, n_good = swing_samples(obs)
    posture = m.posture_tilt + (dt / POSTURE_TAU_S) * (tilt - m.posture_tilt)

    def keep(new, old):  # a non-finite sample leaves every running value as it was
        return jnp.where(finite, new, old)

    return Metrics(
        start_pos=m.start_pos,
        last_pos=keep(obs.torso_pos, m.last_pos),
        min_height=keep(jnp.minimum(m.min_height, z), m.min_height),
        max_tilt=keep(jnp.maximum(m.max_tilt, tilt), m.max_tilt),
        posture_tilt=keep(posture, m.posture_tilt),
        max_posture_tilt=keep(jnp.maximum(m.max_posture_tilt, posture), m.max_posture_tilt),
        fall_time=jnp.where(jnp.isinf(m.fall_time) & fell_now, jnp.asarray(t, z.dtype),
                            m.fall_time),
        diverged=m.diverged | ~finite,
        n=m.n + 1,
        n_margin_ok=m.n_margin_ok + (finite & (margin > ZMP_MARGIN_THRESHOLD_M)),
        sum_margin=keep(m.sum_margin + margin, m.sum_margin),
        min_margin=keep(jnp.minimum(m.min_margin, margin), m.min_margin),
        sum_sagittal_margin=keep(m.sum_sagittal_margin + sagittal, m.sum_sagittal_margin),
        n_swing=m.n_swing + jnp.where(finite, n_swing, 0),
        n_swing_good=m.n_swing_good + jnp.where(finite, n_good, 0),
    )


def derived(m: Metrics, duration: float) -> dict[str, jax.Array]:
    """The quantities fitness and reports use, as arrays (batched Metrics give batched values)."""
    disp = m.last_pos - m.start_pos
    n = jnp.maximum(m.n, 1)
    return {
        "velocity_cm_s": 100.0 * disp[..., 0] / duration,
        "distance_m": disp[..., 0],
        "straight_distance_m": jnp.linalg.norm(disp[..., :2], axis=-1),
        "lateral_deviation_m": jnp.abs(disp[..., 1]),
        "fell": jnp.isfinite(m.fall_time),
        "fall_time_s": m.fall_time,
        "min_torso_height_m": m.min_height,
        "max_torso_inclination_deg": jnp.rad2deg(m.max_tilt),
        "max_posture_inclination_deg": jnp.rad2deg(m.max_posture_tilt),
        "zmp_margin_ok_fraction": m.n_margin_ok / n,
        "mean_zmp_margin_m": m.sum_margin / n,
        "min_zmp_margin_m": m.min_margin,
        "mean_sagittal_margin_m": m.sum_sagittal_margin / n,
        "swing_fraction": m.n_swing / (2 * n),
        "swing_good_fraction": m.n_swing_good / jnp.maximum(m.n_swing, 1),
        "diverged": m.diverged,
    }


def summary(m: Metrics, duration: float) -> dict:
    """Plain-Python numbers for printing and JSON (one robot)."""
    out = {}
    for k, v in derived(m, duration).items():
        v = np.asarray(v)
        out[k] = bool(v) if v.dtype == bool else float(v)
    out["fall_time_s"] = out["fall_time_s"] if out["fell"] else None
    return out
