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
import dataclasses
import json
import sys
import time

import numpy as np

from mjx_cpg import cli, feedback, fitness, world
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
                        "right foot highest, after 10 s); half-sine, or add ',rectangular'. "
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
                        "the modulated xi and bias1, push signal, push detected, reset")
    p.add_argument("--video", metavar="PATH.mp4", help="render the walk offscreen into this .mp4")
    p.add_argument("--strip", metavar="PATH.png",
                   help="six snapshots of the walk, evenly spaced from start to end, as one PNG")
    p.add_argument("--plot", metavar="PATH",
                   help="plot the torso path and distance, and the controller's signals (.png, "
                        ".pdf or .svg)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of text")
    return p


TRACE_COLUMNS = ("t", "y1", "y2", "y3", "y4", "theta_hat", "F_L", "F_R", "mu_X_cm", "accel_x",
                 "accel_y", "accel_z", "xi", "bias1", "push_signal", "push_detected", "reset")


def trace_table(trace, dt: float) -> np.ndarray:
    """The Record's controller trace as rows of TRACE_COLUMNS."""
    n = len(trace.xi)
    return np.column_stack([
        np.arange(n) * dt, trace.y, trace.theta_hat, trace.f_left, trace.f_right, trace.mu_x_cm,
        trace.accel, trace.xi, trace.bias1, trace.push_signal, trace.detected, trace.reset,
    ]).astype(float)


@dataclasses.dataclass(frozen=True)
class Request:
    """One walk as the command line asks for it."""

    table: str
    speed: float
    duration: float = 30.0
    backend: str = "mujoco"
    switches: feedback.Switches = feedback.Switches()
    gains: feedback.Gains | None = None  # None: the entry's gains for the world
    k5: float = 0.0
    xi: float | None = None
    k_f: float | None = None
    world: str = "flat"
    pushes: tuple[str, ...] = ()

    @property
    def terrain(self) -> str:
        return world.parse_world(self.world)[0]

    @property
    def slope_deg(self) -> float:
        return world.parse_world(self.world)[1]


def resolve(args) -> Request:
    """Check the command line before any simulation; every refusal is a one-line UserError."""
    from mjx_cpg import controller, robot

    cli.seconds("--duration", args.duration)
    if not np.isfinite(args.speed):
        raise cli.UserError("--speed must be a number")
    try:  # fail on a bad table before any simulation
        feedback.check_entry_gains(load_table(args.table).entry(args.speed))
    except ValueError as e:
        raise cli.UserError(str(e)) from None
    try:
        switches = feedback.Switches.parse(args.feedback)
    except ValueError as e:
        raise cli.UserError(f"--feedback: {e}") from None
    gains = None
    if args.gains:
        try:
            gains = feedback.load_gains(args.gains)
        except ValueError as e:
            raise cli.UserError(f"--gains: {e}") from None
    k5 = 0.0
    if args.turn is not None:
        idx = robot.RobotIndex.resolve(robot.load_model())
        limit = controller.max_turn_k5(idx)
        if not (np.isfinite(args.turn) and abs(args.turn) <= limit):
            raise cli.UserError(f"--turn {args.turn:g} would drive HipYawPitch past its range "
                                f"{idx.hip_yaw_pitch_range[0]:.3f}..{idx.hip_yaw_pitch_range[1]:.3f}"
                                f" rad (|K5| <= {limit:.3f})")
        k5 = args.turn
        switches = dataclasses.replace(switches, turn=True)
    for name, v in (("--xi", args.xi), ("--kf", args.kf)):
        if v is not None and not np.isfinite(v):
            raise cli.UserError(f"{name} must be a number")
    if args.xi is not None and args.xi < 0:
        raise cli.UserError(f"--xi must be 0 or more, got {args.xi:g}")
    if args.kf is not None and not (args.kf > 0):
        raise cli.UserError(f"--kf must be positive, got {args.kf:g}")
    try:
        world.parse_world(args.world)
        for text in args.push:
            world.parse_push(text)
    except ValueError as e:
        raise cli.UserError(str(e)) from None
    for path, suffixes in ((args.video, (".mp4",)), (args.plot, cli.PLOT_SUFFIXES),
                           (args.trace, ()), (args.strip, (".png",))):
        if path:
            cli.writable_file(path, suffixes)
    if args.radius is not None:  # last: it may walk the curve first
        from mjx_cpg import turning

        if args.turn is not None or args.xi is not None or args.kf is not None:
            raise cli.UserError("--radius picks K5 from the curve measured with the entry's xi "
                                "and K_f: drop --turn, --xi and --kf")
        entry = load_table(args.table).entry(args.speed)
        try:
            k5 = turning.k5_for_radius(turning.entry_curve(entry), args.radius)
        except ValueError as e:
            raise cli.UserError(f"--radius: {e}") from None
        switches = dataclasses.replace(switches, turn=True)
    return Request(args.table, args.speed, args.duration, args.backend, switches, gains, k5,
                   args.xi, args.kf, args.world, tuple(args.push))


def evaluate(req: Request):
    """Walk as asked. Returns (results dict, the walk's Record, the C model)."""
    import functools

    import jax

    from mjx_cpg import controller, metrics, robot, rollout

    entry = load_table(req.table).entry(req.speed)
    try:
        gains, source = ((req.gains, "--gains") if req.gains is not None
                         else feedback.entry_gains_and_source(entry, req.world))
    except ValueError as e:
        raise cli.UserError(str(e)) from None
    xi = entry.xi if req.xi is None else req.xi
    k_f = entry.K_f if req.k_f is None else req.k_f
    push = (world.pushes(*map(world.parse_push, req.pushes)) if req.pushes else None)
    ind = controller.Individual.build(entry.genes, xi, k_f, req.k5, gains=gains, push=push,
                                      slope_deg=req.slope_deg)
    m = robot.load_model(terrain=req.terrain)
    idx = robot.RobotIndex.resolve(m)
    scenario = rollout.Scenario(duration=req.duration, feedback=req.switches, terrain=req.terrain)
    t0 = time.perf_counter()
    if req.backend == "mujoco":
        acc, rec = rollout.rollout_mujoco(m, idx, ind, scenario, record=True)
    else:
        mjx = robot.import_mjx()

        walk = jax.jit(functools.partial(rollout.rollout_mjx, idx=idx, scenario=scenario,
                                         n_substeps=scenario.n_substeps(m), record=True))
        acc, _, rec = walk(mjx.put_model(m), rollout.mjx_initial_data(m, idx), ind=ind)
        acc, rec = jax.device_get(jax.block_until_ready((acc, rec)))
    wall = time.perf_counter() - t0
    result = {"table": req.table, "speed_cm_s_requested": req.speed, "K_f": k_f, "xi": xi,
              "k5": req.k5, "duration_s": req.duration, "backend": req.backend,
              "feedback": list(req.switches.names()),
              "gains": feedback.gains_to_json(gains),
              "gains_source": source,
              "resets": int(np.asarray(rec.trace.reset).sum()),
              "world": req.world,
              "pushes": [{"spec": text,
                          "time_s": float(t) if np.isfinite(t) else None,
                          "impulse_Ns": float(j)}
                         for text, t, j in zip(req.pushes, np.asarray(acc.push_onset),
                                               np.asarray(acc.push_impulse))],
              **metrics.summary(acc, req.duration), **score_summary(acc, req.speed, req.duration),
              "wall_s": wall}
    if req.terrain == "workspace":
        result["workspace_crossed"] = world.WORKSPACE.crossed(result["farthest_x_m"])
    return result, rec, m


def score_summary(acc, speed: float, duration: float) -> dict:
    """The walk's fitness (eq. (3)), why it was rejected if it was, and its four terms."""
    fit, code, terms = fitness.score(acc, speed, duration)
    return {"fitness": float(fit), "fitness_reason": fitness.REASONS[int(code)],
            "fitness_terms": {k: float(v) for k, v in terms.items()}}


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
        f"the fitness rejects over {fitness.MAX_INCLINATION_DEG:g})",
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
    req = resolve(args)
    result, rec, m = evaluate(req)
    dt = 0.01
    if args.trace:
        np.savetxt(args.trace, trace_table(rec.trace, dt), delimiter=",",
                   header=",".join(TRACE_COLUMNS), comments="", fmt="%.6g")
        result["trace"] = args.trace
    if args.plot:
        from mjx_cpg.plots import plot_walk

        t = np.arange(1, len(rec.qpos) + 1) * dt
        plot_walk(t, np.asarray(rec.qpos)[:, :2], args.speed, args.plot,
                  trace=trace_table(rec.trace, dt), columns=TRACE_COLUMNS)
        result["plot"] = args.plot
    if args.video:
        from mjx_cpg.video import write_video

        result["video_frames"] = write_video(m, np.asarray(rec.qpos), dt, args.video,
                                             push_force=np.asarray(rec.push_force),
                                             slope_deg=req.slope_deg, head_body=m.body("Head").id)
        result["video"] = args.video
    if args.strip:
        from mjx_cpg.video import write_strip

        qpos = np.asarray(rec.qpos)
        write_strip(m, qpos, dt, np.round(np.linspace(0, len(qpos) * dt, 6), 1), args.strip,
                    push_force=np.asarray(rec.push_force), slope_deg=req.slope_deg,
                    head_body=m.body("Head").id)
        result["strip"] = args.strip
    print(json.dumps(result) if args.json else report(result))
    return 0


if __name__ == "__main__":
    sys.exit(cli.run(main))
