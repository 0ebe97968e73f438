"""The k5-curvature curve and `evaluate --radius`."""

import jax
import numpy as np
import pytest

from mjx_cpg import cli, controller, curvature, evaluate, feedback, metrics, robot, rollout, tables

E5 = tables.paper_table().entry(5.0)
CURVE = E5.extra["turning"]


def test_the_shipped_curve_rises_with_k5_and_inverts_both_ways():
    kappa, k5 = curvature.usable(CURVE)
    assert np.all(np.diff(kappa) > 0) and k5[0] < 0 < k5[-1]
    assert 0.1 < curvature.k5_for_radius(CURVE, 0.45) < 0.2
    assert -0.2 < curvature.k5_for_radius(CURVE, -0.45) < -0.1
    # the gait drifts counterclockwise on its own: a wide circle either way needs k5 < 0 nearby
    assert curvature.k5_for_radius(CURVE, 100.0) < 0
    with pytest.raises(ValueError, match="tighter than this gait turns"):
        curvature.k5_for_radius(CURVE, 0.05)


def test_walks_at_the_chosen_k5_turn_the_asked_way_at_about_the_asked_radius():
    """C MuJoCo, 30 s, the omnidirectional controller alone: +0.45 m turns counterclockwise,
    -0.45 m clockwise, each on a circle within 20 % of 0.45 m."""
    k5 = np.asarray([curvature.k5_for_radius(CURVE, r) for r in (0.45, -0.45)], np.float32)
    m = robot.load_model()
    idx = robot.RobotIndex.resolve(m)
    inds = controller.Individual.build(np.tile(np.asarray(E5.genes, np.float32), (2, 1)),
                                       E5.xi, E5.K_f, k5)
    sc = rollout.Scenario(duration=30.0, feedback=feedback.Switches(turn=True))
    acc, _ = rollout.walk_mujoco(m, idx, inds, sc, threads=2)
    q = jax.tree.map(np.asarray, metrics.derived(acc, 30.0))
    assert q["heading_change_deg"][0] > 90 and q["heading_change_deg"][1] < -90
    np.testing.assert_allclose(q["path_radius_m"], 0.45, rtol=0.2)
    assert not q["fell"].any()


@pytest.mark.parametrize("args, message", [
    (["--radius", "0.02"], "tighter than this gait turns"),
    (["--radius", "0.5", "--turn", "0.1"], "drop turn, xi and k_f"),
    (["--radius", "0"], "non-zero number of metres"),
])
def test_evaluate_radius_bad_input_is_one_line_and_exit_2(args, message, capsys):
    assert cli.run(evaluate.main, ["paper", "--speed", "5", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
