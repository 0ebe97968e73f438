"""Gait parameters and the joint mapping of eq. (3), Table V and the omnidirectional controller.

`targets(params, y)` turns the four CPG outputs into the 21 joint-angle targets of the NAO, in the
order of `JOINTS` (the actuator names of models/nao.xml; robot.py maps them onto actuator
indices once). L/R HipYawPitch are one motor, `HipYawPitch`, driven by k5 (y1 - y3) (section
II.D; Table V's 0 when k5 = 0).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

# The genes, joints and Table V, one copy shared with the numpy controller (standalone.py).
from mjx_cpg.standalone import GENES, JOINTS, joint_targets


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class GaitParams:
    """The 10 genes (Table VI), stride length xi and frequency gain K_f (Table IV), turning k5."""

    a: jax.Array
    b: jax.Array
    c: jax.Array
    d: jax.Array
    e: jax.Array
    f: jax.Array
    bias1: jax.Array
    bias2: jax.Array
    bias3: jax.Array
    bias4: jax.Array
    xi: jax.Array
    k_f: jax.Array
    k5: jax.Array = 0.0

    @classmethod
    def from_genes(cls, genes, xi, k_f, k5=0.0) -> "GaitParams":
        """genes: (..., 10) in the order of GENES; xi, k_f, k5 broadcast to its batch shape."""
        genes = jnp.asarray(genes)
        batch = lambda x: jnp.broadcast_to(jnp.asarray(x, genes.dtype), genes.shape[:-1])  # noqa: E731
        return cls(**{g: genes[..., i] for i, g in enumerate(GENES)}, xi=batch(xi), k_f=batch(k_f),
                   k5=batch(k5))

    def genes(self) -> jax.Array:
        return jnp.stack([jnp.asarray(getattr(self, g)) for g in GENES], axis=-1)


def targets(p: GaitParams, y: jax.Array) -> jax.Array:
    """Joint-angle targets (21,) in JOINTS order from CPG outputs y (4,), eq. (3) (written once,
    in standalone.joint_targets, for numpy and jax alike)."""
    genes = {g: getattr(p, g) for g in GENES}
    angle = joint_targets(genes, p.xi, p.k5, y)
    dtype = jnp.result_type(y)
    return jnp.stack([jnp.asarray(angle[name], dtype) for name in JOINTS])
