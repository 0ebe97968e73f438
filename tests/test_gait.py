"""Eq. (3), Table V and HipYawPitch = k5 (y1 - y3), against values computed by hand."""

import jax
import numpy as np
import pytest

from mjx_cpg import gait

PARAMS = gait.GaitParams(a=0.2, b=0.5, c=0.25, d=1.0, e=2.0, f=1.5, bias1=-1.0, bias2=1.5,
                         bias3=-0.6, bias4=1.4, xi=2.0, k_f=0.8, k5=0.1)
# y1 - y3 = 0.2, y2 - y4 = 0.25; every y non-zero and the sums (0.4, 0.65) unlike the
# differences, so that a sign error or a swapped index in any term changes some joint
Y = np.array([0.3, 0.45, 0.1, 0.2])

# By hand: e.g. RHipPitch = bias1 + a (-xi (y1-y3) + (y2-y4)) = -1 + 0.2 (-0.4 + 0.25) = -1.03.
EXPECTED = {
    "RHipPitch": -1.03, "LHipPitch": -0.97,
    "LKneePitch": 1.625, "RKneePitch": 1.375,
    "RAnklePitch": -0.4375, "LAnklePitch": -0.7625,
    "RHipRoll": 0.25, "LHipRoll": 0.25,
    "LAnkleRoll": -0.5, "RAnkleRoll": -0.5,
    "RShoulderPitch": 1.7, "LShoulderPitch": 1.1,
    "HipYawPitch": 0.02,
    # Table V
    "HeadPitch": 0.0, "HeadYaw": 0.0, "RShoulderRoll": -0.23, "RElbowYaw": 1.61,
    "RElbowRoll": 0.5, "LShoulderRoll": 0.23, "LElbowYaw": -1.61, "LElbowRoll": -0.5,
}


def test_every_joint_matches_hand_computed_value():
    got = dict(zip(gait.JOINTS, np.asarray(gait.targets(PARAMS, Y))))
    assert set(got) == set(EXPECTED)
    for name, value in EXPECTED.items():
        assert got[name] == pytest.approx(value, abs=1e-6), name


def test_zero_k5_keeps_hip_yaw_pitch_at_table_v_zero():
    p = gait.GaitParams.from_genes(PARAMS.genes(), xi=2.0, k_f=0.8)
    got = dict(zip(gait.JOINTS, np.asarray(gait.targets(p, Y))))
    assert got["HipYawPitch"] == 0.0


def test_genes_round_trip_and_vmap():
    genes = np.random.default_rng(0).uniform(size=(5, 10))
    p = gait.GaitParams.from_genes(genes, xi=np.full(5, 1.5), k_f=np.full(5, 0.7),
                                   k5=np.zeros(5))
    np.testing.assert_allclose(p.genes(), genes, rtol=1e-6)
    out = jax.vmap(gait.targets)(p, np.tile(Y, (5, 1)))
    assert out.shape == (5, len(gait.JOINTS))
    one = gait.targets(jax.tree.map(lambda x: x[2], p), Y)
    np.testing.assert_allclose(out[2], one, rtol=1e-6)
