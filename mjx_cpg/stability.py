"""Centre of pressure (the ZMP on flat ground), support polygon and stability margins.

Pure geometry on the eight sole-corner forces (the FSRs) and the corners' positions in some
floor-plane frame (2-D points): the metrics use the true world frame, the stride controller the
robot's own levelled body frame (feedback.py), so both read the same definitions.

* ZMP: the force-weighted mean of the loaded corners.
* Support polygon: the convex hull of the corners carrying more than SUPPORT_FORCE_N. The
  stability margin is the signed distance from the ZMP to the hull's nearest edge (positive
  inside), computed exactly by testing every pair of corners for being a hull edge; with fewer
  than three loaded corners there is no polygon and the margin is NO_SUPPORT_MARGIN_M.
* Sagittal margin (mu_X of the paper's stride controller, II.C.3): the distance from the ZMP to
  the nearer of the loaded corners' front and back extremes along x. It needs one loaded corner
  (two corners at the same x, a foot rocking on its toes, give 0).
"""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np

from mjx_cpg.standalone import NO_SUPPORT_MARGIN_M, SUPPORT_FORCE_N  # noqa: F401 (one copy)


_PAIRS = np.array([(i, j) for i, j in itertools.permutations(range(8), 2)])  # directed edges


def foot_loads(fsr: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(F_L, F_R): the sums of each foot's four FSRs (left first), N."""
    return fsr[:4].sum(), fsr[4:].sum()


def zmp(points: jax.Array, forces: jax.Array) -> jax.Array:
    """Centre of pressure (2,) of corner forces (8,) at corner points (8, 2)."""
    f = jnp.maximum(forces, 0.0)
    return (f @ points) / jnp.maximum(f.sum(), 1e-9)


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
    """Distance (m) from c to the nearer of the active points' front and back extremes in x."""
    x = points[:, 0]
    front = jnp.max(jnp.where(active, x, -jnp.inf))
    back = jnp.min(jnp.where(active, x, jnp.inf))
    return jnp.where(active.any(), jnp.minimum(front - c[0], c[0] - back), NO_SUPPORT_MARGIN_M)


def margins(points: jax.Array, forces: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(stability margin, sagittal margin), m, of corner forces (8,) at points (8, 2)."""
    active = forces > SUPPORT_FORCE_N
    c = zmp(points, forces)
    return support_margin(points, active, c), sagittal_margin(points, active, c)
