"""The benchmark scripts' own logic: records, kernel names, the C MuJoCo physics-only bound
walking the same robots as the tick-by-tick C MuJoCo walk, and the compaction check."""

import pathlib
import sys

import jax
import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "benchmarks"))

import generations  # noqa: E402
import records  # noqa: E402
import throughput  # noqa: E402
import warp_ffi_handler  # noqa: E402
import warp_kernels  # noqa: E402


def test_record_names_device_date_commit_and_command(tmp_path, monkeypatch):
    monkeypatch.setattr(sys, "argv", ["/x/benchmarks/throughput.py", "--duration", "5"])
    monkeypatch.setenv("MJX_CPG_COMMIT", "abc123")
    rec = records.record("NVIDIA H100 80GB HBM3", rows=[1])
    assert rec["command"] == "python benchmarks/throughput.py --duration 5"
    assert rec["commit"] == "abc123" and rec["rows"] == [1]
    name = records.stem("throughput", rec)
    assert name.startswith("throughput-NVIDIA_H100_80GB_HBM3-2")
    assert " " not in name and ":" not in name
    diag = pathlib.Path(records.__file__).parent / "diag" / "tick_kernels.py"
    monkeypatch.setattr(sys, "argv", [str(diag), "--fused"])
    assert records.record("cpu")["command"] == "python benchmarks/diag/tick_kernels.py --fused"
    path = records.write(tmp_path / "out", name, rec)
    assert path.read_text().startswith('{\n  "device": "NVIDIA H100 80GB HBM3"')
    assert "environment" not in rec or "XLA_FLAGS" in rec["environment"]
    monkeypatch.setenv("XLA_FLAGS", "--xla_gpu_enable_command_buffer=")  # changes the program
    assert records.record("x")["environment"] == {"XLA_FLAGS": "--xla_gpu_enable_command_buffer="}


@pytest.mark.parametrize("raw, name", [
    ("_cfrc_backward_a1b2c3d4_cuda_kernel_forward", "_cfrc_backward"),
    ("_linesearch_iterative_kernel__locals__kernel", "_linesearch_iterative_kernel"),
    ("_sensor_touch", "_sensor_touch"),
    ("forward kernel _update_gradient_cholesky", "_update_gradient_cholesky"),  # CUDA timing
])
def test_kernel_names_lose_hashes_and_suffixes(raw, name):
    assert warp_kernels.kernel_name(raw) == name


def test_c_physics_bound_walks_the_robots_of_the_c_walk():
    """Precomputed open-loop controls through mujoco.rollout must move the paper gait (robot 0)
    as the tick-by-tick walk does."""
    bound = throughput.c_physics_row(pop=2, duration=0.5, threads=1, repeats=1)
    walk = throughput.run_row("mujoco", 2, 0.5, threads=1, repeats=1)
    assert bound["backend"] == "mujoco-c-physics" and bound["robot_seconds_per_second"] > 0
    np.testing.assert_allclose(bound["paper_gait_velocity_cm_s"], walk["paper_gait_velocity_cm_s"],
                               atol=0.05)


def test_results_written_after_each_row_keep_the_rows(tmp_path):
    """A run killed after its first row still leaves that row in the JSON and the table."""
    row = throughput.run_row("mujoco", 2, 0.2, threads=1, repeats=1)
    assert row["warp_mempool_peak_bytes"] is None and row["peak_memory_bytes"] > 0
    rec = {"device": "cpu", "date": "d", "commit": "c", "command": "x", "rows": [row]}
    throughput.write_results(tmp_path, "t", rec)
    assert (tmp_path / "t.json").read_text().count('"backend": "mujoco-c"') == 1
    table = (tmp_path / "t.md").read_text().splitlines()
    assert table[-1].startswith("| mujoco-c | none | default |  | 2 | 0.2 |") and len(table) == 7
    assert (tmp_path / "t.png").read_bytes()[:4] == b"\x89PNG"


def test_table_shows_the_chunk_a_memory_split_left():
    """An MJX row walked in chunks (the device ran out of memory) says so in its table line."""
    row = {"backend": "mjx-warp", "devices": 1, "population": 96000, "duration_s": 5.0,
           "seconds_per_generation": 20.0, "robot_seconds_per_second": 24000.0,
           "steps_per_second": 4.8e6, "peak_memory_bytes": None, "compile_s": 3.0,
           "threads": None, "chunk": 48000, "paper_gait_velocity_cm_s": 3.5}
    head, _, line = throughput.markdown([row]).splitlines()
    cells = dict(zip(head.split("|"), line.split("|")))
    assert cells[" chunk "].strip() == "48000" and cells[" population "].strip() == "96000"


def test_variant_specs_parse_and_bad_ones_are_named():
    fields = {"update_gradient_cholesky", "linesearch_iterative"}
    assert warp_kernels.parse_variant("update_gradient_cholesky=32,no_camlight,integrator=0",
                                      fields) == {"update_gradient_cholesky": 32,
                                                  "no_camlight": True, "integrator": 0}
    for bad, says in (("nope=3", "unknown key 'nope'"), ("iterations=0", "positive"),
                      ("linesearch_iterative=x", "positive"), ("integrator=9", "mjtIntegrator"),
                      ("", "empty")):
        with pytest.raises(ValueError, match=says):
            warp_kernels.parse_variant(bad, fields)


def test_compaction_check_compares_each_robot_with_itself():
    """C MuJoCo walks bit for bit whatever the order and compaction: every difference is zero,
    which it is only if the reordered walk's results are put back in the robots' order."""
    from mjx_cpg import population, rollout

    ev = population.PopulationEvaluator(rollout.Scenario(duration=2.0), impl="mujoco", threads=2)
    out = generations.check(ev, 8, population.Compaction(segment_s=0.5))
    for case in ("compacted", "reordered"):
        d = out[case]
        assert d["floor_agrees"] == 1.0 and d["fell_both"] >= 4
        assert d["max_abs_fall_time_diff_s"] == 0.0 and d["fall_time_equal_fraction"] == 1.0
    assert out["reordered"]["reason_agrees"] == 1.0
    assert out["simulated_fraction"] < 1.0  # the fallen were dropped
    # robots compared with other robots differ: the statistics can see it
    walk = ev.evaluate(generations.first_generation(8, 1), generations.SPEED)
    shifted = jax.tree.map(lambda x: np.roll(np.asarray(x), 1, axis=0), walk)
    assert generations.differences(walk, shifted)["max_abs_fall_time_diff_s"] > 0.0


def test_a_fused_tick_calls_warp_with_the_buffers_of_one_step():
    """physics_steps' fused call is MJX's step binding with more steps inside: the same FFI
    buffers, so the handler's per-call lookup (warp_ffi_handler.py) is paid once a tick."""
    pytest.importorskip("warp")
    calls = warp_ffi_handler.step_callables()
    one, fused = calls["_step_shim"], calls["_step2_shim"]
    assert (fused.num_inputs, fused.num_outputs) == (one.num_inputs, one.num_outputs)
    assert fused.array_input_indices == one.array_input_indices
    assert len(one.array_input_indices) > 500  # the handler reads hundreds of addresses a call
    seconds = warp_ffi_handler.handler_lookup_seconds(one, calls=3, rounds=2)
    assert len(seconds) == 2 and min(seconds) > 0


def test_evaluator_variant_items_and_a_bad_unroll():
    assert records.evaluator_variant("default") == {}
    assert records.evaluator_variant("fused+donate+unroll=4") == {
        "fused_steps": True, "donate_carry": True, "unroll": 4}
    assert records.evaluator_variant("unfused+unpacked") == {
        "fused_steps": False, "pack_model": False}
    for bad in ("unroll=x", "unroll=0"):
        with pytest.raises(ValueError, match="unroll must be a whole number"):
            records.evaluator_variant(bad)
    with pytest.raises(ValueError, match="'pakced' is not a variant item"):
        records.evaluator_variant("fused+pakced")
