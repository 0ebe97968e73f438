"""`python -m mjx_cpg.evaluate TABLE --speed V`: walk one robot with a table's gait and measure it.

From the `stand` keyframe, on `--world` (flat, a slope, the paper's workspace), with any
`--push`es on the head; open loop unless `--feedback` switches on the paper's controllers.
Prints measured velocity, distance, lateral deviation, heading change and path, lowest torso
height, whether and when it fell, and the largest torso inclination; `--json` prints one JSON
object instead. `--trace` writes the controller's signals tick by tick, `--plot` draws them,
`--video` renders the walk offscreen (mp4).
"""

from __future__ import annotations

import argparse
import json
import sys

from mjx_cpg import cli, feedback, fitness, world
from mjx_cpg.api import BACKENDS


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m mjx_cpg.evaluate",
        description="Walk one simulated NAO with the gait a parameter table gives for a speed, "
                    "and report what it did.")
    p.add_argument("table", metavar="TABLE",
                   help="parameter table: a .json or .csv file (docs/guide.md, Parameter "
                        "tables), or a built-in one: 'paper' (the paper's Tables IV and VII), "
                        "'fitted', 'protocol' or 'closed-loop'")
    p.add_argument("--speed", type=float, required=True,
                   help="walking speed in cm/s; the table must have an entry for it (a "
                        "speed fit, such as 'fitted', takes any speed in its range)")
    p.add_argument("--duration", type=float, default=30.0,
                   help="simulated seconds (default 30, the paper's evaluation period; at "
                        "most 3600)")
    p.add_argument("--backend", choices=BACKENDS, default="mujoco",
                   help="physics: 'mujoco' (C MuJoCo on the CPU, default) or 'mjx' (MuJoCo-MJX, "
                        "JAX implementation, on jax's default device)")
    p.add_argument("--world", default="flat", metavar="WORLD",
                   help="flat (default), slope:DEG (a uniform slope, + = ascent, within +/-30 "
                        "degrees) or workspace (the paper's Fig. 3: flat, 10-degree ascent, flat "
                        "top, descent, flat; give --duration 60 to cross it)")
    p.add_argument("--push", action="append", default=[], metavar="F,D,AZ,WHEN",
                   help="a force on the head: peak FORCE_N (>= 0), DURATION_S, AZIMUTH_DEG "
                        "(the direction it points in the floor plane: 0 = the robot's forward, "
                        "90 = its left, -90 = its right), WHEN "
                        "(seconds, or 'support': the paper's event, left single support with the "
                        "right foot highest, after 10 s, or 1.3 CPG periods later if it has not "
                        "come); half-sine, or add ',rectangular'. "
                        "'paper': the paper's experiment (25 N, 0.1 s, to the left, at the event). "
                        "Repeatable")
    p.add_argument("--feedback", default="none", metavar="LIST",
                   help="feedback controllers to run: 'all', 'none' (default: the open loop) or "
                        "a comma-separated list of " + ", ".join(feedback.CONTROLLERS))
    p.add_argument("--gains", metavar="FILE",
                   help="feedback gains (JSON, schema mjx_cpg.gains/1, every field given), or "
                        "'hand-set' for the built-in defaults; default: the table entry's "
                        "gains for --world if it has some (the paper table's 5 cm/s gait has "
                        "hand-found ones for the workspace), else its 'feedback' block (that "
                        "gait's searched gains), else the built-in defaults")
    p.add_argument("--turn", type=float, metavar="K5",
                   help="omnidirectional controller: HipYawPitch = K5 (y1 - y3); positive turns "
                        "counterclockwise (switches on 'turn')")
    p.add_argument("--radius", type=float, metavar="R",
                   help="walk a circle of radius R m (+ = counterclockwise): picks K5 from the "
                        "gait's measured k5-curvature curve (python -m mjx_cpg.turning; the "
                        "paper table's 5 cm/s gait ships one, others are measured first, about "
                        "20 s). The curve is measured with 'turn' alone: other --feedback "
                        "controllers change the radius")
    p.add_argument("--xi", type=float, help="stride length xi instead of the table entry's "
                                            "(0 with --turn: turn in place)")
    p.add_argument("--kf", type=float, metavar="K", help="frequency gain K_f instead of the "
                                                          "table entry's")
    p.add_argument("--trace", metavar="FILE.csv",
                   help="write per tick: t, y1..y4, theta_hat, F_L, F_R, mu_X, accelerometer x/y/z, "
                        "the modulated xi and bias1, push signal, push detected, reset, "
                        "posture held (the posture hold: bias1 left at the gait's)")
    p.add_argument("--video", metavar="PATH.mp4", help="render the walk offscreen into this .mp4")
    p.add_argument("--strip", metavar="PATH.png",
                   help="six snapshots of the walk, evenly spaced from start to end, as one PNG")
    p.add_argument("--plot", metavar="PATH",
                   help="plot the torso path and distance, and the controller's signals (.png, "
                        ".pdf or .svg)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    return p


def walk(args):
    """The walk the command line asks for (api.walk), its output paths checked first."""
    from mjx_cpg import api

    for path, suffixes in ((args.video, (".mp4",)), (args.plot, cli.PLOT_SUFFIXES),
                           (args.trace, ()), (args.strip, (".png",))):
        if path:
            cli.writable_file(path, suffixes)
    return api.walk(args.table, args.speed, world=args.world, pushes=args.push,
                    feedback=args.feedback, gains=args.gains, turn=args.turn,
                    radius=args.radius, xi=args.xi, k_f=args.kf, duration=args.duration,
                    backend=args.backend)


def gains_label(source: str) -> str:
    """The report's words for `gains_source`."""
    if source.startswith("feedback_worlds."):
        return f"the table entry's for the {source.split('.', 1)[1]}"
    return {"feedback": "the table entry's feedback block", "hand-set": "hand-set",
            "--gains": "given by --gains"}[source]


def report(r: dict) -> str:
    fell = f"yes, at {r['fall_time_s']:.2f} s" if r["fell"] else "no"
    return "\n".join([
        f"{r['table']} table, {r['speed_cm_s_requested']:g} cm/s (K_f {r['K_f']:.4f}, "
        f"xi {r['xi']:.4f}), {r['duration_s']:g} s, world {r['world']}, backend {r['backend']}",
        f"  feedback            {', '.join(r['feedback']) or 'none (open loop)'}"
        + (f", k5 {r['k5']:g}" if r["k5"] else "")
        + (f"; gains {gains_label(r['gains_source'])}" if r["feedback"] else ""),
        f"  velocity            {r['velocity_cm_s']:8.3f} cm/s",
        f"  distance            {r['distance_m']:8.3f} m",
        f"  lateral deviation   {r['lateral_deviation_m']:8.3f} m",
        f"  heading change      {r['heading_change_deg']:8.2f} deg (counterclockwise +)"
        + (f", path radius {r['path_radius_m']:.3f} m" if r["path_radius_m"] else ""),
        f"  path length         {r['path_length_m']:8.3f} m (sway smoothed out)",
        f"  lowest torso height {r['min_torso_height_m']:8.3f} m",
        f"  max inclination     {r['max_torso_inclination_deg']:8.2f} deg",
        f"  max sustained lean  {r['max_posture_inclination_deg']:8.2f} deg  (moving average; "
        f"the fitness rejects over {fitness.MAX_INCLINATION_DEG:g}), "
        f"{r['max_posture_inclination_to_ground_deg']:.2f} to the ground's normal",
        f"  fell                {fell}",
        f"  fitness (eq. 3)     {r['fitness']:8.3f}  ("
        + ("accepted" if r["fitness_reason"] == "ok" else f"rejected: {r['fitness_reason']}")
        + "; 3 at best)",
        *[f"  push {p['spec']:14} at {p['time_s']:.2f} s, {p['impulse_Ns']:.3f} N s"
          if p["time_s"] is not None else f"  push {p['spec']:14} never came"
          for p in r["pushes"]],
        *([f"  workspace crossed   {'yes' if r['workspace_crossed'] else 'no'} (farthest x "
           f"{r['farthest_x_m']:.2f} m of {world.WORKSPACE.finish_x:.2f})"]
          if "workspace_crossed" in r else []),
        *([f"  phase resets        {r['resets']:8d}"] if "reset" in r["feedback"] else []),
        *(["  DIVERGED: the simulation produced non-finite states"] if r["diverged"] else []),
        f"  ({r['wall_s']:.1f} s wall clock)",
    ])


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(cli.attach_negative_values(argv, ("--push",)))
    w = walk(args)
    result = dict(w.result)  # the outputs' paths are added below
    if args.trace:
        w.save_trace(args.trace)
        result["trace"] = args.trace
    if args.plot:
        w.plot(args.plot)
        result["plot"] = args.plot
    if args.video:
        result["video_frames"] = w.save_video(args.video)
        result["video"] = args.video
    if args.strip:
        w.save_strip(args.strip)
        result["strip"] = args.strip
    print(json.dumps(result) if args.json else report(result))
    return 0


if __name__ == "__main__":
    sys.exit(cli.run(main))
