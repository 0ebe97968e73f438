"""A generation spread over several devices, and over several processes (jax.distributed), gives
the result of one device. CPU devices stand in for GPUs (--xla_force_host_platform_device_count);
each case runs in fresh processes, since the device count is fixed when jax starts."""

import json
import os
import pathlib
import shutil
import socket
import subprocess
import sys
import textwrap

import numpy as np
import pytest

GENERATION = textwrap.dedent("""
    import dataclasses, json, sys
    import jax, numpy as np
    import mjx_cpg
    from mjx_cpg import campaign, evolution, ga, objectives, population, rollout, tables

    # programs compiled here are kept on disk (sys.argv[1]) for the reference run below, whose
    # one-device walk is this one-device walk's program
    jax.config.update("jax_compilation_cache_dir", sys.argv[1])

    # 6 robots on 4 devices: per-device shares 2, 2, 2 and 0 (padded). Paper gaits first so that
    # the fitness (and so selection) is not all floor. One device walks the generation whole;
    # four devices walk it in segments with survivor compaction's ladder, gathering the
    # walking robots onto the mesh at each boundary (its buckets are whole shares: 8, so the
    # three random gaits that fall within 1 s stay in it): the same generation, and the same
    # genes asked after it (selection has run). Compaction that drops robots is
    # test_compaction.py's (MJX-Warp: the same segment walk with another physics call).
    settings = {**evolution.DEFAULTS, "population": 6, "duration": 2.0, "speed": [3.0]}
    obj = campaign.objective_of(settings)
    cfg = campaign.ga_config(settings, obj)
    ask, tell = objectives.steps(obj, cfg)
    state = ga.init(jax.random.key(1), cfg)
    paper = np.array([tables.paper_table().entry(v).genes for v in (1.0, 3.0, 5.0)], np.float32)
    state = dataclasses.replace(state, population=state.population.at[:3].set(paper))
    out = {}
    for key, n, compaction in (("1", 1, None), ("4", 4, obj.compaction(1.0))):
        ev = population.PopulationEvaluator(rollout.Scenario(duration=2.0), impl="jax",
                                            devices=jax.devices()[:n])
        genes, inds = ask(jax.random.key(10), state, ev.individuals(state.population, 3.0))
        m, overflow = ev.walk(inds, compaction)
        s, r = tell(state, genes, m, overflow, jax.numpy.float32(3.0))
        asked, _ = ask(jax.random.key(11), s, ev.individuals(s.population, 3.0))
        out[key] = {"fitness": np.asarray(r.fitness).tolist(),
                  "reason": np.asarray(r.reason).tolist(),
                  "fall_time": np.asarray(m.fall_time).tolist(),
                  "walked": np.asarray(genes).tolist(), "asked": np.asarray(asked).tolist(),
                  "simulated": ev.simulated_fraction,
                  "mesh": 1 if ev.mesh is None else ev.mesh.size, "chunk": ev.chunk_used,
                  "segments": len(ev.segments)}
    # the two-process test's reference: an evolve run on one of the four devices, whole walks
    # (a distributed run walks every robot the whole time)
    mjx_cpg.run_evolution([3.0], population=6, generations=2, duration=2.0, backend="jax",
                          seed=5, video_seconds=0, out=sys.argv[2], devices=1, segment=0,
                          quiet=True)
    print(json.dumps(out))
""")


def cpu_env(devices: int) -> dict:
    """`devices` CPU devices, XLA's backend optimisation off as in the whole suite (conftest.py:
    these walks are compile-bound)."""
    return {**os.environ, "JAX_PLATFORMS": "cpu",
            "XLA_FLAGS": f"--xla_force_host_platform_device_count={devices} "
                         "--xla_backend_optimization_level=0"}


@pytest.fixture(scope="module")
def generation(tmp_path_factory):
    """One process of four CPU devices: GENERATION's walks (their results) and the reference
    run folder it wrote."""
    tmp = tmp_path_factory.mktemp("generation")
    done = subprocess.run([sys.executable, "-c", GENERATION, str(tmp / "cache"), str(tmp / "run")],
                          env=cpu_env(4), capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1]), tmp / "run"


def test_one_device_whole_and_four_devices_in_segments_give_the_same_generation(generation):
    """Sharding changes no result, nor does walking in compaction's segments on a mesh, beyond
    the rounding of another batch composition (float32 sums vectorised over 6 and 2 robots)."""
    out = generation[0]
    one, four = out["1"], out["4"]
    assert (one["mesh"], four["mesh"]) == (1, 4)
    assert four["chunk"] == 2  # each device walked its own share
    assert one["segments"] == 0 and four["segments"] > 1  # whole, and in segments
    assert one["simulated"] == four["simulated"] == 1.0  # nobody dropped
    assert one["reason"] == four["reason"]
    assert max(one["fitness"]) > -2.0  # some accepted walks: selection had something to do
    np.testing.assert_allclose(four["fitness"], one["fitness"], atol=1e-4)
    np.testing.assert_allclose(four["asked"], one["asked"], atol=1e-6)
    assert np.abs(np.subtract(one["asked"], one["walked"])).max() > 1e-3  # a new generation
    fell = np.isfinite(four["fall_time"])
    assert fell.sum() == 3  # and fell at the same tick
    np.testing.assert_allclose(np.asarray(one["fall_time"])[fell],
                               np.asarray(four["fall_time"])[fell], atol=0.011)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


def evolve_distributed(tmp_path, extra: list[str], tag: str) -> list[pathlib.Path]:
    """Two processes of two CPU devices each, each in its own working folder; the run folder
    path is relative, so whatever process 1 wrote would land in its own folder."""
    port = free_port()
    cwds, procs = [], []
    for i in (0, 1):
        cwd = tmp_path / f"{tag}-process{i}"
        cwd.mkdir()
        if i == 0 and "--resume" in extra:
            shutil.copytree(tmp_path / "killed", cwd / "run")
        cwds.append(cwd)
        procs.append(subprocess.Popen(
            [sys.executable, "-m", "mjx_cpg.evolve", *extra, "--coordinator",
             f"localhost:{port}", "--num-processes", "2", "--process-id", str(i)],
            cwd=cwd, env=cpu_env(2), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
    for p in procs:
        out, err = p.communicate(timeout=600)
        assert p.returncode == 0, err[-3000:]
    return cwds


def genes_of(folder) -> dict:
    e = json.loads((folder / "table.json").read_text())["speeds"][0]
    return {k: e[k] for k in ("a", "b", "c", "d", "e", "f", "bias1", "bias2", "bias3", "bias4",
                              "best_fitness")}


def test_two_processes_give_the_table_of_one_device_and_only_process_0_writes(generation,
                                                                              tmp_path):
    # the reference: an evolve run in one process on one of its four devices (the fixture's)
    single = generation[1]
    assert json.loads((single / "config.json").read_text())["devices"] == 1
    reference = genes_of(single)
    log_ref = [json.loads(x) for x in (single / "log.jsonl").read_text().splitlines()]
    assert len(log_ref) == 2 and log_ref[1]["compile_s"] == 0  # MJX: one compiled generation
    assert all(np.isfinite(r["best"]) for r in log_ref)

    # The run killed after its first generation (its second checkpoint, log line and results
    # gone), resumed by two processes of two devices each: process 0 reads the checkpoint and
    # hands it over, the generation is walked across both processes' devices, and only
    # process 0 writes. (A fresh two-process run was dropped for the suite's time: the resumed
    # one walks its second generation the same way.)
    killed = tmp_path / "killed"
    shutil.copytree(single, killed)
    for name in ("runs.jsonl", "table.json", "table.csv"):
        (killed / name).unlink()
    shutil.rmtree(killed / "checkpoints" / "v3_r0" / "2")
    log = (killed / "log.jsonl").read_text().splitlines()
    (killed / "log.jsonl").write_text(log[0] + "\n")
    p0, p1 = evolve_distributed(tmp_path, ["--resume", "run", "--quiet"], "resumed")
    assert genes_of(p0 / "run") == pytest.approx(reference, abs=1e-5)
    resumed = [json.loads(x) for x in (p0 / "run" / "log.jsonl").read_text().splitlines()]
    assert len(resumed) == 2
    for mine, ref in zip(resumed, log_ref):  # every line; the second walked by two processes
        for k in ("generation", "reasons"):
            assert mine[k] == ref[k], k
        for k in ("best", "mean", "median", "best_so_far"):
            assert mine[k] == pytest.approx(ref[k], abs=1e-4), k
        assert mine["genes_of_best"] == pytest.approx(ref["genes_of_best"], abs=1e-5)
    assert not (p1 / "run").exists()


def test_distributed_refuses_c_mujoco_before_creating_anything(tmp_path):
    done = subprocess.run(
        [sys.executable, "-m", "mjx_cpg.evolve", "--speed", "3", "--backend", "mujoco",
         "--out", "run", "--coordinator", f"localhost:{free_port()}", "--num-processes", "1",
         "--process-id", "0"], cwd=tmp_path, env=cpu_env(1), capture_output=True, text=True,
        timeout=300)
    assert done.returncode == 2
    assert done.stderr.strip().splitlines()[-1].startswith("error: --distributed spreads MJX")
    assert not (tmp_path / "run").exists()
