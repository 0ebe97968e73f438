"""`python -m mjx_cpg.evaluate TABLE --speed V`: walk one robot with a table's gait and measure it.

Open loop, flat ground, from the `stand` keyframe. Prints measured velocity, distance, lateral
deviation, lowest torso height, whether and when it fell, and the largest torso inclination;
`--json` prints one JSON object instead. `--video` renders the walk offscreen (mp4).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import jax.numpy as jnp
import numpy as np

from mjx_cpg import cli, fitness
from mjx_cpg.tables import load_table

BACKENDS = ("mujoco", "mjx")


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m mjx_cpg.evaluate",
        description="Walk one simulated NAO with the gait a parameter table gives for a speed, "
                    "and report what it did.")
    p.add_argument("table", metavar="TABLE",
                   help="parameter table: a .json or .csv file (see README), or 'paper' for the "
                        "paper's Tables IV and VII")
    p.add_argument("--speed", type=float, required=True,
                   help="walking speed in cm/s; the table must have an entry for it")
    p.add_argument("--duration", type=float, default=30.0,
                   help="simulated seconds (default 30, the paper's evaluation period)")
    p.add_argument("--backend", choices=BACKENDS, default="mujoco",
                   help="physics: 'mujoco' (C MuJoCo on the CPU, default) or 'mjx' (MuJoCo-MJX, "
                        "JAX implementation, on jax's default device)")
    p.add_argument("--video", metavar="PATH", help="render the walk offscreen into this .mp4")
    p.add_argument("--plot", metavar="PATH", help="plot the torso path and distance (PNG)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    return p


def evaluate(table_name: str, speed: float, duration: float, backend: str, record: bool):
    """Returns (results dict, qpos record or None, the C model)."""
    import functools

    import jax

    from mjx_cpg import gait, metrics, robot, rollout

    entry = load_table(table_name).entry(speed)
    params = gait.GaitParams.from_genes(jnp.asarray(entry.genes, jnp.float32), entry.xi, entry.K_f)
    m = robot.load_model()
    idx = robot.RobotIndex.resolve(m)
    scenario = rollout.Scenario(duration=duration)
    t0 = time.perf_counter()
    if backend == "mujoco":
        acc, qpos = rollout.rollout_mujoco(m, idx, params, scenario, record=record)
    else:
        mjx = robot.import_mjx()

        walk = jax.jit(functools.partial(rollout.rollout_mjx, idx=idx, scenario=scenario,
                                         n_substeps=scenario.n_substeps(m), record=record))
        acc, _, qpos = walk(mjx.put_model(m), rollout.mjx_initial_data(m, idx), params=params)
        acc = jax.block_until_ready(acc)
        qpos = None if qpos is None else np.asarray(qpos)
    wall = time.perf_counter() - t0
    result = {"table": table_name, "speed_cm_s_requested": speed, "K_f": entry.K_f,
              "xi": entry.xi, "duration_s": duration, "backend": backend,
              **metrics.summary(acc, duration), "wall_s": wall}
    return result, qpos, m


def report(r: dict) -> str:
    fell = f"yes, at {r['fall_time_s']:.2f} s" if r["fell"] else "no"
    return "\n".join([
        f"{r['table']} table, {r['speed_cm_s_requested']:g} cm/s (K_f {r['K_f']:.4f}, "
        f"xi {r['xi']:.4f}), {r['duration_s']:g} s on flat ground, backend {r['backend']}",
        f"  velocity            {r['velocity_cm_s']:8.3f} cm/s",
        f"  distance            {r['distance_m']:8.3f} m",
        f"  lateral deviation   {r['lateral_deviation_m']:8.3f} m",
        f"  lowest torso height {r['min_torso_height_m']:8.3f} m",
        f"  max inclination     {r['max_torso_inclination_deg']:8.2f} deg",
        f"  max sustained lean  {r['max_posture_inclination_deg']:8.2f} deg  (moving average; "
        f"the fitness rejects over {fitness.MAX_INCLINATION_DEG:g})",
        f"  fell                {fell}",
        *(["  DIVERGED: the simulation produced non-finite states"] if r["diverged"] else []),
        f"  ({r['wall_s']:.1f} s wall clock)",
    ])


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    if not (args.duration > 0):
        raise cli.UserError(f"--duration must be positive, got {args.duration:g}")
    if not np.isfinite(args.speed):
        raise cli.UserError("--speed must be a number")
    load_table(args.table).entry(args.speed)  # fail on a bad table before any simulation
    for path in (args.video, args.plot):
        if path:
            cli.writable_file(path)
    record = bool(args.video or args.plot)
    result, qpos, m = evaluate(args.table, args.speed, args.duration, args.backend, record)
    if args.plot:
        from mjx_cpg.plots import plot_walk

        t = np.arange(1, len(qpos) + 1) * 0.01
        plot_walk(t, qpos[:, :2], args.speed, args.plot)
        result["plot"] = args.plot
    if args.video:
        from mjx_cpg.video import write_video

        result["video_frames"] = write_video(m, qpos, 0.01, args.video)
        result["video"] = args.video
    print(json.dumps(result) if args.json else report(result))
    return 0


if __name__ == "__main__":
    sys.exit(cli.run(main))
