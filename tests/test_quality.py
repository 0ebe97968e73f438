"""Quality guard: the best individuals of a small population re-walked at half the physics step."""

import numpy as np

from mjx_cpg import quality, tables


def test_best_individuals_keep_their_ranking_at_a_finer_step():
    rng = np.random.default_rng(0)
    base = np.asarray(tables.paper_table().entry(3.0).genes)
    genes = base + rng.normal(size=(12, 10)) * 0.01 * (tables.GENE_HIGH - tables.GENE_LOW)
    genes = np.clip(genes, tables.GENE_LOW, tables.GENE_HIGH)
    genes[0] = base
    r = quality.finer_step_check(genes, 3.0, 4.0, impl="mujoco", top=6, tolerance=0.05)
    assert r["substeps"] == (2, 4) and r["fine_timestep_s"] == r["timestep_s"] / 2
    assert len(r["individuals"]) == 6
    assert r["reason_fine"] == ["ok"] * 6  # still accepted at the finer step
    change = np.abs(r["relative_change"])
    assert change.max() > 0  # the finer step really ran
    # Measured on this case (2026-12-13): every change within 2.0 %; 5 % leaves room for
    # another CPU's rounding (a 30 s walk's fitness moves by 2-4 % between steps: see NOTES).
    assert change.max() < 0.05 and r["ranking_swaps"] == [] and r["passed"]
