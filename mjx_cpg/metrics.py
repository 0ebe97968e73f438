"""Running per-robot walk metrics: O(1) state in the scan carry, never a trajectory.

`init(obs)` at the start, `update(m, obs, t, dt)` once per control tick, `summary(m, duration)`
at the end. Pure jax, written for one robot (vmap outside); the C MuJoCo backend feeds it the same
observations, so both backends measure walks identically.

Definitions (the paper leaves them open; fitness.py explains how they are scored):
* forward distance / velocity: torso displacement along the world x axis (the robot starts facing
  +x) over the evaluation period; straight-line distance: |displacement| in the floor plane;
  lateral deviation: |y| displacement, the distance from the straight path at the end.
* ZMP and stability margins: stability.py, from the eight corner forces (the FSRs) at the
  corners' true positions in the floor plane.
* distance along the path (turning walks): the length of the torso's floor path smoothed by a
  PATH_TAU_S moving average, which removes the sideways sway of each step.
* heading: the yaw of the torso's x axis, unwrapped tick by tick (heading_change_deg > 0:
  counterclockwise); path radius, reported when the heading turned by more than
  MIN_TURN_DEG_FOR_RADIUS: up to ARC_LIMIT_DEG of turn the radius of the arc through the start
  and the end with that turn (chord c = 2 R sin(theta / 2)); past it, where a chord says nothing,
  the circle fitted to the torso's floor path by least squares (Kasa's algebraic fit, from
  running sums), which on less than a turn is poorly conditioned (0.5 m for a 1 m walk that
  drifted 20 degrees).
* lean: the torso's pitch against gravity (forward positive, as feedback.py's theta_hat), its
  mean over the ticks from LEAN_FROM_S on while the robot stands: a gait's own lean, the
  posture loop's reference (measured on an open-loop walk on flat ground).
* torso inclination: the angle of the torso's z axis from vertical. `max_tilt` is its largest
  instantaneous value; `max_posture_tilt` is the largest value of its exponential moving average
  (time constant POSTURE_TAU_S), the sustained lean that the paper's 16-degree restriction is about.
  The restriction reads it against gravity, as the robot's IMU does; `max_ground_posture_tilt`
  is the same moving average of the angle to the ground's normal under the torso (on flat
  ground the two agree; on a ramp or a slope they differ by its angle), reported beside it.
* swing foot: a foot carrying under SUPPORT_FORCE_N in all. A swing sample is good when the sole
  (its centre) is at least SWING_CLEARANCE_M above the floor and the sole is within
  SWING_PARALLEL_DEG of level (the paper: "parallel to the floor and with the sole's height
  higher than 1 cm").
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from mjx_cpg import stability, world
from mjx_cpg.robot import Observation

# A fall: the torso origin below this height above the ground under it (m, along gravity; it
# stands at 0.278 m in the stand pose) or the torso's z axis tilted more than FALL_TILT_DEG from
# the vertical.
FALL_HEIGHT_M = 0.18
FALL_TILT_DEG = 50.0
ZMP_MARGIN_THRESHOLD_M = 0.01
SWING_CLEARANCE_M = 0.01
SWING_PARALLEL_DEG = 10.0
POSTURE_TAU_S = 0.5
MIN_TURN_DEG_FOR_RADIUS = 10.0
ARC_LIMIT_DEG = 300.0  # path radius: from the chord up to this turn, from Kasa's fit past it
LEAN_FROM_S = 2.0  # the mean lean counts from here: the gait's 1 s ramp and a second to settle
PATH_TAU_S = 1.0  # smoothing of the path whose length is measured: removes the sideways sway


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Metrics:
    start_pos: jax.Array  # (3,) torso position at t = 0
    last_pos: jax.Array  # (3,) torso position at the last update
    min_height: jax.Array  # lowest torso height (m)
    max_tilt: jax.Array  # largest instantaneous torso inclination (rad)
    posture_tilt: jax.Array  # moving average of the inclination (rad)
    max_posture_tilt: jax.Array  # its largest value (rad)
    ground_posture_tilt: jax.Array  # moving average of the inclination to the ground's normal (rad)
    max_ground_posture_tilt: jax.Array  # its largest value (rad)
    fall_time: jax.Array  # first time a fall was seen (s), +inf if none
    diverged: jax.Array  # a non-finite state seen before any fall (a fall fixes the score)
    n: jax.Array  # samples seen
    n_margin_ok: jax.Array  # samples with a stability margin above ZMP_MARGIN_THRESHOLD_M
    sum_margin: jax.Array  # sum of stability margins (m)
    min_margin: jax.Array  # smallest stability margin (m)
    sum_sagittal_margin: jax.Array  # sum of sagittal margins (m)
    n_swing: jax.Array  # foot-samples in swing
    n_swing_good: jax.Array  # of which clear of the floor and parallel to it
    yaw: jax.Array  # torso heading at the last sample (rad)
    heading_change: jax.Array  # unwrapped heading change since the start (rad)
    path_sums: jax.Array  # (9,) sums of x, y, xx, yy, xy, xxx, yyy, xyy, xxy of the floor path
    #                       relative to the start, for the circle fit
    max_x: jax.Array  # farthest world x of the torso while standing (m; the workspace's
    #   finish is a world x)
    smooth_xy: jax.Array  # (2,) the torso's floor position, moving average over PATH_TAU_S
    path_length: jax.Array  # length of that smoothed path (m): the distance along the path
    push_onset: jax.Array  # (K,) each push's onset (s), +inf if it never came
    push_impulse: jax.Array  # (K,) N s each push applied
    sum_lean: jax.Array  # sum of the torso pitch (rad) over the samples the mean lean counts
    n_lean: jax.Array  # those samples


def torso_tilt(obs: Observation, gv: world.GroundView) -> jax.Array:
    """Angle between the torso's z axis and the vertical, against gravity (rad)."""
    return jnp.arccos(jnp.clip(obs.truth.torso_mat[:, 2] @ gv.up, -1.0, 1.0))


def torso_ground_tilt(obs: Observation, gv: world.GroundView) -> jax.Array:
    """Angle between the torso's z axis and the ground's normal under the torso (rad)."""
    return jnp.arccos(jnp.clip(obs.truth.torso_mat[:, 2] @ gv.torso_normal, -1.0, 1.0))


def torso_pitch(obs: Observation, gv: world.GroundView) -> jax.Array:
    """The torso's pitch against gravity, forward positive (rad): the tilt an accelerometer at
    rest would read (feedback.tilt_from_accel)."""
    up = obs.truth.torso_mat.T @ gv.up  # the vertical in the torso's frame
    return jnp.arctan2(-up[0], jnp.sqrt(up[1] ** 2 + up[2] ** 2))


def heading(obs: Observation) -> jax.Array:
    """Yaw of the torso's x axis in the floor plane (rad)."""
    r = obs.truth.torso_mat
    return jnp.arctan2(r[1, 0], r[0, 0])


def stability_margins(obs: Observation) -> tuple[jax.Array, jax.Array]:
    """(stability margin, sagittal margin), m: the FSR forces at the corners' true positions."""
    return stability.margins(obs.truth.corners[:, :2], obs.sensors.fsr)


def _path_terms(xy: jax.Array) -> jax.Array:
    x, y = xy[0], xy[1]
    return jnp.stack([x, y, x * x, y * y, x * y, x ** 3, y ** 3, x * y * y, x * x * y])


def swing_samples(obs: Observation, gv: world.GroundView) -> tuple[jax.Array, jax.Array]:
    """(feet in swing, of which clear of the ground under them and parallel to it), each 0..2."""
    load = jnp.stack(stability.foot_loads(obs.sensors.fsr))
    swing = load < stability.SUPPORT_FORCE_N
    level = gv.sole_level_cos >= jnp.cos(jnp.deg2rad(SWING_PARALLEL_DEG))
    good = swing & (gv.sole_height >= SWING_CLEARANCE_M) & level
    return swing.sum(), good.sum()


def init(obs: Observation, gv: world.GroundView, pushes: world.PushState) -> Metrics:
    pos = obs.truth.torso_pos
    z = gv.torso_height
    zero = jnp.zeros((), z.dtype)
    count = jnp.zeros((), jnp.int32)
    tilt, ground_tilt = torso_tilt(obs, gv), torso_ground_tilt(obs, gv)
    return Metrics(start_pos=pos, last_pos=pos, min_height=z, max_tilt=tilt,
                   posture_tilt=tilt, max_posture_tilt=tilt, ground_posture_tilt=ground_tilt,
                   max_ground_posture_tilt=ground_tilt,
                   fall_time=jnp.asarray(jnp.inf, z.dtype), diverged=jnp.asarray(False),
                   n=count, n_margin_ok=count, sum_margin=zero,
                   min_margin=jnp.asarray(jnp.inf, z.dtype), sum_sagittal_margin=zero,
                   n_swing=count, n_swing_good=count, yaw=heading(obs), heading_change=zero,
                   path_sums=jnp.zeros(9, z.dtype), max_x=pos[0], smooth_xy=pos[:2],
                   path_length=zero, push_onset=pushes.onset,
                   push_impulse=pushes.impulse, sum_lean=zero, n_lean=count)


def update(m: Metrics, obs: Observation, gv: world.GroundView, pushes: world.PushState, t,
           dt: float) -> Metrics:
    tr = obs.truth
    finite = (jnp.all(jnp.isfinite(tr.torso_pos)) & jnp.all(jnp.isfinite(tr.torso_mat))
              & jnp.all(jnp.isfinite(obs.sensors.fsr)) & jnp.all(jnp.isfinite(tr.corners)))
    tilt = torso_tilt(obs, gv)
    z = gv.torso_height
    fell_now = (z < FALL_HEIGHT_M) | (tilt > jnp.deg2rad(FALL_TILT_DEG)) | ~finite
    margin, sagittal = stability_margins(obs)
    yaw = heading(obs)
    turn = jnp.mod(yaw - m.yaw + jnp.pi, 2 * jnp.pi) - jnp.pi
    smooth = m.smooth_xy + (dt / PATH_TAU_S) * (tr.torso_pos[:2] - m.smooth_xy)
    n_swing, n_good = swing_samples(obs, gv)
    posture = m.posture_tilt + (dt / POSTURE_TAU_S) * (tilt - m.posture_tilt)
    ground = m.ground_posture_tilt + (dt / POSTURE_TAU_S) * (torso_ground_tilt(obs, gv)
                                                             - m.ground_posture_tilt)
    leaning = finite & (t >= LEAN_FROM_S - 1e-6) & jnp.isinf(m.fall_time) & ~fell_now

    def keep(new, old):  # a non-finite sample leaves every running value as it was
        return jnp.where(finite, new, old)

    return Metrics(
        start_pos=m.start_pos,
        last_pos=keep(tr.torso_pos, m.last_pos),
        min_height=keep(jnp.minimum(m.min_height, z), m.min_height),
        max_tilt=keep(jnp.maximum(m.max_tilt, tilt), m.max_tilt),
        posture_tilt=keep(posture, m.posture_tilt),
        max_posture_tilt=keep(jnp.maximum(m.max_posture_tilt, posture), m.max_posture_tilt),
        ground_posture_tilt=keep(ground, m.ground_posture_tilt),
        max_ground_posture_tilt=keep(jnp.maximum(m.max_ground_posture_tilt, ground),
                                     m.max_ground_posture_tilt),
        fall_time=jnp.where(jnp.isinf(m.fall_time) & fell_now, jnp.asarray(t, z.dtype),
                            m.fall_time),
        diverged=m.diverged | (~finite & jnp.isinf(m.fall_time)),
        n=m.n + 1,
        n_margin_ok=m.n_margin_ok + (finite & (margin > ZMP_MARGIN_THRESHOLD_M)),
        sum_margin=keep(m.sum_margin + margin, m.sum_margin),
        min_margin=keep(jnp.minimum(m.min_margin, margin), m.min_margin),
        sum_sagittal_margin=keep(m.sum_sagittal_margin + sagittal, m.sum_sagittal_margin),
        n_swing=m.n_swing + jnp.where(finite, n_swing, 0),
        n_swing_good=m.n_swing_good + jnp.where(finite, n_good, 0),
        yaw=keep(yaw, m.yaw),
        heading_change=keep(m.heading_change + turn, m.heading_change),
        path_sums=keep(m.path_sums + _path_terms(tr.torso_pos[:2] - m.start_pos[:2]),
                       m.path_sums),
        max_x=jnp.where(finite & ~fell_now & jnp.isinf(m.fall_time),
                        jnp.maximum(m.max_x, tr.torso_pos[0]), m.max_x),
        smooth_xy=keep(smooth, m.smooth_xy),
        path_length=keep(m.path_length + jnp.linalg.norm(smooth - m.smooth_xy), m.path_length),
        push_onset=pushes.onset,
        push_impulse=pushes.impulse,
        sum_lean=jnp.where(leaning, m.sum_lean + torso_pitch(obs, gv), m.sum_lean),
        n_lean=m.n_lean + leaning,
    )


def path_radius(m: Metrics) -> jax.Array:
    """Radius (m) of the circle walked (module docstring: the arc through the chord, or Kasa's
    fit past ARC_LIMIT_DEG of turn); inf when the heading turned by MIN_TURN_DEG_FOR_RADIUS or
    less (a straight walk has no radius)."""
    sx, sy, sxx, syy, sxy, sxxx, syyy, sxyy, sxxy = jnp.moveaxis(m.path_sums, -1, 0)
    n = jnp.maximum(m.n, 1).astype(sx.dtype)
    a = jnp.stack([jnp.stack([sxx, sxy, sx], -1), jnp.stack([sxy, syy, sy], -1),
                   jnp.stack([sx, sy, n], -1)], -2)
    rhs = -jnp.stack([sxxx + sxyy, sxxy + syyy, sxx + syy], -1)
    d, e, f = jnp.moveaxis(jnp.linalg.solve(a, rhs[..., None])[..., 0], -1, 0)
    kasa = jnp.sqrt(jnp.maximum(d * d / 4 + e * e / 4 - f, 0.0))
    theta = jnp.abs(m.heading_change)
    chord = jnp.linalg.norm((m.last_pos - m.start_pos)[..., :2], axis=-1)
    arc = chord / jnp.maximum(2 * jnp.sin(theta / 2), 1e-9)
    r = jnp.where(theta <= jnp.deg2rad(ARC_LIMIT_DEG), arc, kasa)
    turned = theta > jnp.deg2rad(MIN_TURN_DEG_FOR_RADIUS)
    return jnp.where(turned & jnp.isfinite(r), r, jnp.inf)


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
        "max_posture_inclination_to_ground_deg": jnp.rad2deg(m.max_ground_posture_tilt),
        "zmp_margin_ok_fraction": m.n_margin_ok / n,
        "mean_zmp_margin_m": m.sum_margin / n,
        "min_zmp_margin_m": m.min_margin,
        "mean_sagittal_margin_m": m.sum_sagittal_margin / n,
        "swing_fraction": m.n_swing / (2 * n),
        "swing_good_fraction": m.n_swing_good / jnp.maximum(m.n_swing, 1),
        "diverged": m.diverged,
        "heading_change_deg": jnp.rad2deg(m.heading_change),
        "path_radius_m": path_radius(m),
        "farthest_x_m": m.max_x,
        "path_length_m": m.path_length,
        "mean_lean_rad": m.sum_lean / jnp.maximum(m.n_lean, 1),
    }


def summary(m: Metrics, duration: float) -> dict:
    """Plain-Python numbers for printing and JSON (one robot)."""
    out = {}
    for k, v in derived(m, duration).items():
        v = np.asarray(v)
        out[k] = bool(v) if v.dtype == bool else float(v)
    out["fall_time_s"] = out["fall_time_s"] if out["fell"] else None
    out["path_radius_m"] = out["path_radius_m"] if np.isfinite(out["path_radius_m"]) else None
    return out
