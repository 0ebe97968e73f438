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

GENES = ("a", "b", "c", "d", "e", "f", "bias1", "bias2", "bias3", "bias4")

JOINTS = (
    "HeadYaw", "HeadPitch",
    "LShoulderPitch", "LShoulderRoll", "LElbowYaw", "LElbowRoll",
    "RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll",
    "HipYawPitch",
    "LHipRoll", "LHipPitch", "LKneePitch", "LAnklePitch", "LAnkleRoll",
    "RHipRoll", "RHipPitch", "RKneePitch", "RAnklePitch", "RAnkleRoll",
)

# Table V: joints held at constant angles (rad). HipYawPitch is k5 (y1 - y3), 0 for straight walks.
CONSTANT_JOINTS = {
    "HeadPitch": 0.0, "HeadYaw": 0.0,
    "RShoulderRoll": -0.23, "RElbowYaw": 1.61, "RElbowRoll": 0.5,
    "LShoulderRoll": 0.23, "LElbowYaw": -1.61, "LElbowRoll": -0.5,
}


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
    """Joint-angle targets (21,) in JOINTS order from CPG outputs y (4,), eq. (3)."""
    y1, y2, y3, y4 = y[0], y[1], y[2], y[3]
    s13 = y1 - y3  # sagittal swing signal
    s24 = y2 - y4  # lateral/knee signal
    xi = p.xi
    angle = {
        "RHipPitch": p.bias1 + p.a * (-xi * s13 + s24),
        "LHipPitch": p.bias1 + p.a * (xi * s13 - s24),
        "LKneePitch": p.bias2 + p.b * s24,
        "RKneePitch": p.bias2 - p.b * s24,
        "RAnklePitch": p.bias3 + p.c * (xi * s13 + s24),
        "LAnklePitch": p.bias3 + p.c * (-xi * s13 - s24),
        "RHipRoll": p.d * s24,
        "LHipRoll": p.d * s24,
        "LAnkleRoll": -p.e * s24,
        "RAnkleRoll": -p.e * s24,
        "RShoulderPitch": p.bias4 + p.f * s13,
        "LShoulderPitch": p.bias4 - p.f * s13,
        "HipYawPitch": p.k5 * s13,
        **CONSTANT_JOINTS,
    }
    dtype = jnp.result_type(y)
    return jnp.stack([jnp.asarray(angle[name], dtype) for name in JOINTS])
