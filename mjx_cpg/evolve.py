"""`python -m mjx_cpg.evolve --speed 7`: evolve the gait for a walking speed (the paper, sec. II).

For each requested speed: K_f and xi from Table IV; `--repeats` independent GA runs, each of at
most `--generations` generations of `--population` robots walked for `--duration` s, until the
paper's stop rule. Every generation, the populations of all live runs (every speed and repeat)
are walked in one batched rollout (campaign.py), and robots whose score is decided stop being
simulated (survivor compaction, `--segment`). `--paper` is the paper's whole protocol. Then
the runs whose best fitness passes `--threshold` give the table entry as the median of their
parameters (the paper's Table VII procedure), and best-table holds each speed's best run's
(a median of different gaits need not walk). If no run passes, the best run's parameters are
written with `"passed": false`.
`--evolve feedback` searches a table gait's feedback gains instead, each gain set scored over the
scenario set `--worlds` in the same batched walk (objectives.py); the table written is the input
table with the searched entries' `feedback` blocks. `--evolve closed-loop` (or `--closed-loop`)
evolves gait and gains together, each genome walked with its feedback in every world of
`--worlds` (default the closed-loop set: flat, slopes, the workspace, pushes, bodies): the table
holds each speed's gait with its `feedback` block, one set of gains for every world.

Everything goes into a run folder, written as it happens so a killed run loses at most the
generation in flight (runfolder.py): config.json, log.jsonl (one line per generation of each GA
run), checkpoints/ (orbax, after every generation), runs.jsonl (one line per finished GA run),
table.json, table.csv, best-table.json and best-table.csv (whenever a GA run finishes),
fitness.png, and walk_v<speed>.mp4 (best-walk_v<speed>.mp4) of each table's gait when offscreen
rendering works. `--resume RUN_DIR` continues a killed run from its
last checkpoints, with its own settings; the table is that of an uninterrupted run on the same
device (C MuJoCo: bit for bit; MJX: up to the rounding of another batch composition).

Each generation's batched walk is spread over every GPU jax sees (population.py). With
`--distributed`, one process per host runs under `jax.distributed` and the walk spans the GPUs of
all hosts; every process runs the same GA on replicated state and process 0 alone reads and
writes the run folder (multihost.py).
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import math
import os
import pathlib
import sys

import jax

from mjx_cpg import cli, fitness, multihost, provenance, tables
from mjx_cpg.campaign import Campaign, ga_config, objective_of, world_of, write_table
from mjx_cpg.runfolder import SCHEMA, RunFolder
# Settings a run folder records; --resume takes them from there.
RUN_OPTIONS = ("speed", "population", "generations", "duration", "repeats", "threshold", "seed",
               "backend", "chunk", "extrapolate", "video_seconds", "world", "evolve", "table",
               "worlds", "feedback", "patience", "segment", "batch_robots")
DEFAULTS = {"population": 12000, "generations": 8, "duration": 30.0, "repeats": 1,
            "threshold": 2.4, "seed": 0, "backend": "auto", "chunk": None, "extrapolate": False,
            "video_seconds": 10.0, "world": "flat", "evolve": "gait", "table": "paper",
            "worlds": ["search"], "feedback": "all", "patience": 3, "segment": 1.0,
            "batch_robots": 240_000}
PAPER = {"speed": [1.0, 3.0, 5.0, 7.0, 9.0], "repeats": 50}  # --paper; the rest are DEFAULTS
OLDER_RUNS = {**{k: DEFAULTS[k] for k in ("world", "evolve", "table", "worlds", "feedback",
                                           "patience", "batch_robots")},
              "segment": 0.0}  # what a run folder from before these options walked with
FEEDBACK_POPULATION = 360  # gain sets per generation of --evolve feedback: x 34 cases (the
#                            default set) about one gait generation's 12,000 walks
CLOSED_LOOP_POPULATION = 400  # genomes per generation of --evolve closed-loop: x 28 cases (the
#                               default set) 11,200 walks
CLOSED_LOOP_THRESHOLD = 4.2  # of 5.0: 2.4 on flat ground and 90 % survival and progress elsewhere
SEARCH_DEFAULTS = {  # --evolve kinds that walk a world set with feedback, and their defaults
    "feedback": {"population": FEEDBACK_POPULATION},
    "closed-loop": {"population": CLOSED_LOOP_POPULATION, "worlds": ["closed-loop"],
                    "threshold": CLOSED_LOOP_THRESHOLD}}
SEARCHES = tuple(SEARCH_DEFAULTS)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m mjx_cpg.evolve",
        description="Evolve CPG gait parameters (a..f, bias1..bias4) for one or more walking "
                    "speeds with the paper's genetic algorithm, every generation simulated as one "
                    "batched MuJoCo-MJX rollout. Writes a run folder with the parameter table.",
        epilog="Defaults are the paper's protocol for one GA run (sized for a GPU). A CPU-sized "
               "run, about 2 minutes on 2 cores: --speed 3 --population 256 --duration 15")
    p.add_argument("--speed", type=float, nargs="+", metavar="V",
                   help="walking speed(s) in cm/s, within Table IV's 1..9 (e.g. --speed 1 3 5 7 9 "
                        "for the whole table). Required unless --resume")
    p.add_argument("--evolve", choices=("gait", *SEARCHES),
                   help="what the GA searches: 'gait' (default: the ten gait genes, the paper's "
                        "optimisation), 'feedback' (the feedback gains of a table's gait for "
                        "--speed, each scored over the scenario set --worlds) or 'closed-loop' "
                        "(gait genes and feedback gains in one genome, each genome walked with "
                        "its feedback in every world of --worlds)")
    p.add_argument("--closed-loop", action="store_true", default=None,
                   help="the same as --evolve closed-loop")
    p.add_argument("--population", type=int,
                   help=f"individuals per generation (default 12000 gaits, "
                        f"{FEEDBACK_POPULATION} gain sets with --evolve feedback, "
                        f"{CLOSED_LOOP_POPULATION} genomes with --evolve closed-loop; >= 4)")
    p.add_argument("--generations", type=int,
                   help="generation limit per GA run (default 8, the paper's)")
    p.add_argument("--patience", type=int,
                   help="stop a GA run after this many generations whose best fitness varies "
                        "by under 0.001 (default 3, the paper's rule)")
    p.add_argument("--duration", type=float,
                   help="simulated seconds per evaluation (default 30, the paper's)")
    p.add_argument("--repeats", type=int,
                   help="independent GA runs per speed (default 1; the paper runs 50); the "
                        "populations of all live runs are walked together (--batch-robots)")
    p.add_argument("--paper", action="store_true",
                   help="the paper's whole protocol: speeds 1 3 5 7 9, 50 GA runs each, 12,000 "
                        "robots x 30 s, at most 8 generations, threshold 2.4, the median table "
                        "(Table VII); it refuses --speed, --repeats, --population, --duration, "
                        "--generations, --threshold and --evolve")
    p.add_argument("--threshold", type=float,
                   help="best fitness a run must reach to count for the table (default 2.4, of a "
                        "best possible 3.0; with --evolve feedback of 4.0; with --evolve "
                        f"closed-loop {CLOSED_LOOP_THRESHOLD:g} of 5.0: eq. (3) on flat ground "
                        "plus survival and progress elsewhere)")
    p.add_argument("--seed", type=int, help="random seed; same seed and library versions on a CPU: "
                                            "same table (on a GPU float rounding can differ "
                                            "from run to run) (default 0)")
    p.add_argument("--backend", choices=("auto", "warp", "jax", "mujoco"),
                   help="physics: 'warp' (MJX-Warp, NVIDIA GPUs), 'jax' (MJX-JAX, any jax "
                        "device), 'mujoco' (C MuJoCo on every CPU core); 'auto' (default) picks "
                        "warp on an NVIDIA GPU with warp-lang, else mujoco")
    p.add_argument("--chunk", type=int,
                   help="robots simulated at once by MJX (default: the whole population, 32 "
                        "with --backend jax on the CPU; halved automatically if the GPU runs out "
                        "of memory); results do not depend on it")
    p.add_argument("--segment", type=float, metavar="S",
                   help="survivor compaction: every S simulated seconds (default 1; on MJX "
                        "a segment after which the robots still fill the same batch is followed "
                        "by one twice as long, up to 8 s), robots whose score is already decided "
                        "(fell, diverged, leaned too long) stop being simulated and the rest "
                        "walk on in a smaller batch; 0: walk every robot for the whole "
                        "--duration. Scores do not depend on it beyond "
                        "float rounding (C MuJoCo, and MJX-Warp on the CPU: bit for bit; "
                        "benchmarks/generations.py --check measures it on a GPU)")
    p.add_argument("--batch-robots", type=int, metavar="N",
                   help="at most N robots walked in one batched call (default 240000: 20 GA runs "
                        "of 12,000); the runs of --repeats and --speed beyond it walk in further "
                        "calls of the same generation")
    p.add_argument("--world", metavar="WORLD",
                   help="evolve on this world: flat (default), slope:DEG (a uniform slope, + = "
                        "ascent, within +/-30 degrees) or workspace (the paper's Fig. 3)")
    f = p.add_argument_group("--evolve feedback and --evolve closed-loop")
    f.add_argument("--table", metavar="TABLE",
                   help="the gaits whose gains are searched (closed-loop: whose gait and gains "
                        "seed the first population): a .json/.csv table, a run folder's "
                        "table.json, or 'paper' (default)")
    f.add_argument("--worlds", nargs="*", metavar="W",
                   help="the scenario set each individual is scored on, walked in one batched "
                        "call: any of flat, slope:DEG, workspace, push:F,D,AZ,WHEN (a head push; "
                        "push:paper), body:N (N bodies with link masses +/-10 %% and sole "
                        "friction 0.6-1.2), search (the feedback search's default: 34 cases of "
                        "all of these), closed-loop (the closed-loop search's default: 28 "
                        "cases; it needs flat) or quick (6 cases, CPU-sized)")
    f.add_argument("--feedback", metavar="LIST",
                   help="controllers that run: 'all' (default) or a comma-separated list of "
                        "posture, stepping, stride, turn, reset")
    p.add_argument("--video-seconds", type=float,
                   help="length of the video of each table gait (default 10; 0: no video)")
    p.add_argument("--extrapolate", action="store_true", default=None,
                   help="allow speeds outside 1..9 cm/s by extending Table IV linearly")
    p.add_argument("--out", metavar="DIR",
                   help="run folder to create (refused if it exists and is not empty); default "
                        "runs/<date>-v<speeds>-<id>")
    p.add_argument("--resume", metavar="RUN_DIR",
                   help="continue a killed run from its last completed generation, with the "
                        "settings recorded in RUN_DIR/config.json")
    p.add_argument("--devices", type=int, metavar="N",
                   help="MJX backends: spread each generation over the first N devices (default: "
                        "every device jax sees, on every host); results do not depend on it")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    d = p.add_argument_group(
        "several hosts", "one process per host, each seeing its own GPUs; process 0 writes the "
        "run folder (give every process the same arguments, see README)")
    d.add_argument("--distributed", action="store_true",
                   help="start jax.distributed (implied by --coordinator); under SLURM or Open "
                        "MPI the three options below are found automatically")
    d.add_argument("--coordinator", metavar="HOST:PORT",
                   help="address of process 0 that every process can reach "
                        "(or JAX_COORDINATOR_ADDRESS)")
    d.add_argument("--num-processes", type=int, metavar="N", help="number of processes (hosts)")
    d.add_argument("--process-id", type=int, metavar="I", help="this process, 0..N-1")
    return p


# ---------------------------------------------------------------------------------------------
# Settings


def settings_from_args(args) -> dict:
    given = {k: getattr(args, k) for k in RUN_OPTIONS if getattr(args, k) is not None}
    if args.resume:
        if args.paper:
            given["paper"] = True
        if args.closed_loop:
            given["closed_loop"] = True
        if given:
            names = ", ".join("--" + k.replace("_", "-") for k in given)
            raise cli.UserError(f"--resume takes its settings from the run folder; drop {names}")
        if args.out:
            raise cli.UserError("--resume continues RUN_DIR itself; drop --out")
        return {}
    if args.closed_loop:
        if given.get("evolve", "closed-loop") != "closed-loop":
            raise cli.UserError("--closed-loop is --evolve closed-loop; drop one of them")
        if args.paper:
            raise cli.UserError("--paper is the paper's protocol (the gait); drop --closed-loop")
        given["evolve"] = "closed-loop"
    if args.paper:
        clash = [k for k in ("speed", "repeats", "population", "duration", "generations",
                             "threshold", "evolve") if k in given]
        if clash:
            raise cli.UserError("--paper is the paper's protocol; drop "
                                + ", ".join("--" + k for k in clash))
        given.update(PAPER)
    if not given.get("speed"):
        raise cli.UserError("give --speed V (cm/s), --paper, or --resume RUN_DIR")
    s = {**DEFAULTS, **given}
    unused = [k for k in ("table", "worlds", "feedback") if k in given]
    if s["evolve"] == "gait" and unused:
        names = ", ".join("--" + k for k in unused)
        raise cli.UserError(f"{names}: for --evolve feedback or closed-loop only")
    if s["evolve"] in SEARCHES:
        s.update({k: v for k, v in SEARCH_DEFAULTS[s["evolve"]].items() if k not in given})
        if s["table"] not in tables.NAMES:  # a resume elsewhere finds the same table
            s["table"] = str(pathlib.Path(s["table"]).resolve())
    check_settings(s)
    return s


def check_settings(s: dict) -> None:
    if s["evolve"] in SEARCHES:
        check_feedback_settings(s)
    else:
        for v in s["speed"]:
            tables.kf_xi_for_speed(v, bool(s["extrapolate"]))  # TableError if out of range
    if len(set(s["speed"])) != len(s["speed"]):
        raise cli.UserError("each speed may be given once")
    if s["population"] < 4:
        raise cli.UserError(f"--population must be at least 4 (got {s['population']})")
    if s["generations"] < 1:
        raise cli.UserError(f"--generations must be at least 1 (got {s['generations']})")
    if s["patience"] < 1:
        raise cli.UserError(f"--patience must be at least 1 (got {s['patience']})")
    if s["repeats"] < 1:
        raise cli.UserError(f"--repeats must be at least 1 (got {s['repeats']})")
    if not (math.isfinite(s["duration"]) and s["duration"] > 0):
        raise cli.UserError(f"--duration must be a positive number of seconds (got {s['duration']:g})")
    if not math.isfinite(s["threshold"]):
        raise cli.UserError("--threshold must be a number")
    if not (math.isfinite(s["segment"]) and s["segment"] >= 0):
        raise cli.UserError(f"--segment must be 0 (off) or a positive number of seconds "
                            f"(got {s['segment']:g})")
    if s["batch_robots"] < 1:
        raise cli.UserError(f"--batch-robots must be at least 1 (got {s['batch_robots']})")
    if s["chunk"] is not None and s["chunk"] < 1:
        raise cli.UserError(f"--chunk must be at least 1 (got {s['chunk']})")
    try:
        world_of(s)
    except ValueError as e:
        raise cli.UserError(f"--world: {e}") from None
    if not (math.isfinite(s["video_seconds"]) and s["video_seconds"] >= 0):
        raise cli.UserError("--video-seconds must be 0 or more")
    from mjx_cpg import rollout

    if rollout.Scenario(duration=s["duration"]).n_ticks() < 1:
        raise cli.UserError("--duration is shorter than one 10 ms control tick")


def check_feedback_settings(s: dict) -> None:
    from mjx_cpg import feedback, robot, scenarios, world

    table = tables.load_table(s["table"])  # TableError: one line
    for v in s["speed"]:
        if s["evolve"] == "closed-loop":  # its gaits walk Table IV's K_f and xi
            tables.kf_xi_for_speed(v, bool(s["extrapolate"]))  # TableError if out of range
        try:
            feedback.check_entry_gains(table.entry(v))
        except ValueError as e:
            raise cli.UserError(f"--table: {e}") from None
    try:
        switches = feedback.Switches.parse(s["feedback"])
    except ValueError as e:
        raise cli.UserError(f"--feedback: {e}") from None
    if not set(switches.names()) - {"turn"}:
        raise cli.UserError("--feedback: no controller with gains to search (give posture, "
                            "stepping, stride or reset)")
    try:
        cases = scenarios.parse(s["worlds"], robot.load_model().nbody).cases
    except ValueError as e:
        raise cli.UserError(f"--worlds: {e}") from None
    for v in s["speed"]:
        k_f = (tables.kf_xi_for_speed(v, bool(s["extrapolate"]))[0]
               if s["evolve"] == "closed-loop" else table.entry(v).K_f)  # what is walked
        for case in cases:
            end = world.push_end_s(case.push, k_f)
            if end >= s["duration"]:
                raise cli.UserError(f"--duration {s['duration']:g} s ends before the push of "
                                    f"world '{case.name}' can be over ({end:.2f} s for the "
                                    f"{v:g} cm/s gait)")
    if s["world"] != "flat":
        raise cli.UserError(f"--evolve {s['evolve']} walks the --worlds set; drop --world")
    if s["evolve"] == "closed-loop":
        try:
            objective_of(s)
        except ValueError as e:
            raise cli.UserError(f"--worlds: {e}") from None


def resolve_backend(name: str) -> str:
    from mjx_cpg import population

    if name == "auto":
        impl = population.default_impl()
        return impl if impl == "warp" else "mujoco"
    if name == "warp" and population.default_impl() != "warp":
        raise cli.UserError("--backend warp needs an NVIDIA GPU with jax[cuda] and warp-lang "
                            "(pip install -e '.[cuda]')")
    return name


# ---------------------------------------------------------------------------------------------
# Main


def check_and_render(folder: RunFolder, made: dict[str, tables.ParamTable], s: dict
                     ) -> dict[str, tables.ParamTable]:
    """Walk each evolved entry of each table (campaign.TABLES, by name) once in C MuJoCo for
    the evaluation duration (what `evaluate` measures; a feedback search's entries in closed
    loop with their gains, on flat ground), record the result in the table, and render the
    first `video_seconds` of it (`table`'s walk of a speed in `walk_v<speed>.mp4`,
    `best-table`'s in `best-walk_v<speed>.mp4`). A gait in both tables is walked once."""
    from mjx_cpg import controller, feedback, metrics, robot, rollout, video

    terrain, slope = world_of(s)
    switches = (feedback.Switches.parse(s["feedback"]) if s["evolve"] in SEARCHES
                else feedback.Switches())
    m = robot.load_model(terrain=terrain, imu=switches.needs_imu)
    idx = robot.RobotIndex.resolve(m)
    scenario = rollout.Scenario(duration=s["duration"], terrain=terrain, feedback=switches)
    done = {}  # the checks made, by gait

    def check(e: tables.TableEntry, prefix: str) -> dict:
        key = json.dumps([e.speed_cm_s, e.K_f, e.xi, e.genes, e.extra.get("feedback")],
                         sort_keys=True)
        if key in done:
            return done[key]
        ind = controller.Individual.build(e.genes, e.xi, e.K_f, slope_deg=slope,
                                          gains=feedback.entry_gains(e))
        acc, rec = rollout.rollout_mujoco(m, idx, ind, scenario, record=True)
        fit, code, _ = fitness.score(acc, e.speed_cm_s, s["duration"])
        q = metrics.summary(acc, s["duration"])
        out = done[key] = {"check_fitness_c_mujoco": float(fit),
                           "check_reason_c_mujoco": fitness.REASONS[int(code)],
                           "check_velocity_cm_s_c_mujoco": q["velocity_cm_s"],
                           "check_fell_c_mujoco": q["fell"]}
        if s["video_seconds"] > 0:
            mp4 = f"{prefix}walk_v{e.speed_cm_s:g}.mp4"
            n = int(round(min(s["video_seconds"], s["duration"]) / scenario.control_dt))
            try:
                video.write_video(m, rec.qpos[:n], scenario.control_dt, folder.path / mp4,
                                  slope_deg=slope)
                out["video"] = mp4
            except cli.UserError as err:  # no OpenGL here: the table is what matters
                print(f"note: no video ({err})", file=sys.stderr)
        return out

    return {name: dataclasses.replace(table, entries=tuple(
                dataclasses.replace(e, extra={**e.extra, **check(e, name.removesuffix("table"))})
                if e.speed_cm_s in s["speed"] else e for e in table.entries))
            for name, table in made.items()}


def summary_text(checked: dict[str, tables.ParamTable], folder: RunFolder, s: dict) -> str:
    """The run's result: per speed, the runs and the C MuJoCo check of each table's gait."""
    def check(e):
        x = e.extra
        return (f"{x['check_velocity_cm_s_c_mujoco']:5.2f}, {x['check_fitness_c_mujoco']:6.3f} "
                f"({x['check_reason_c_mujoco']})")

    lines = [f"run folder: {folder.path}",
             "speed (cm/s) | best fitness | passed | runs passed | C MuJoCo check (cm/s, "
             "fitness): table | best-table"]
    median, best = checked["table"], checked["best-table"]
    failing, unpassed = [], False
    for v in (v for v in median.speeds if v in s["speed"]):
        e = median.entry(v)
        x = {**e.extra, **e.extra.get("feedback_search", {})}
        lines.append(f"{v:12g} | {x['best_fitness']:12.3f} | {'yes' if x['passed'] else 'NO':6} "
                     f"| {x['runs_passed']:>4}/{x['runs']:<6} | {check(e):27} | "
                     f"{check(best.entry(v))}")
        unpassed |= not x["passed"]
        if e.extra["check_reason_c_mujoco"] != "ok" and x["runs_passed"] > 1:
            failing.append(f"{v:g}")
    if unpassed:
        lines.append(f"note: no GA run reached the threshold {s['threshold']:g} for the speeds "
                     "marked NO; their entries are the best run's parameters")
    if failing:
        lines.append(f"note: the median gait of {', '.join(failing)} cm/s fails its check (a "
                     "median of different runs' gaits need not walk); best-table's check is "
                     "beside it")
    lines.append(f"tables: {folder.path / 'table.json'} (the paper's Table VII: medians of the "
                 "passing runs) and best-table.json (each speed's best run), with .csv")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from mjx_cpg import population

    args = parser().parse_args(argv)
    distributed = args.distributed or args.coordinator is not None
    if distributed:  # before anything touches a jax device
        multihost.initialize(args.coordinator, args.num_processes, args.process_id)
    settings = settings_from_args(args)
    if args.devices is not None and not 1 <= args.devices <= jax.device_count():
        raise cli.UserError(f"--devices must be within 1..{jax.device_count()} (the devices jax "
                            "sees)")

    def refuse_c_mujoco(backend):
        if distributed and backend == "mujoco":
            raise cli.UserError("--distributed spreads MJX walks over devices, and this run's "
                                "backend is C MuJoCo: use --backend warp or jax")

    def open_folder():
        """(path, config) of the run folder, created or reopened; process 0 only."""
        if args.resume:
            folder = RunFolder.open(args.resume)
            config = folder.read_config(RUN_OPTIONS, OLDER_RUNS)
            check_settings(config["settings"])
            refuse_c_mujoco(config["backend"])
            cases = config.get("cases")
            if cases is not None and cases != list(objective_of(config["settings"]).set.names):
                raise cli.UserError(f"--resume {folder.path}: its scenario set is no longer "
                                    "the one it was started with (config.json 'cases'); "
                                    "nothing was changed")
            if config["backend"] == "warp":
                resolve_backend("warp")  # refuses where there is no GPU to continue on
        else:
            backend = resolve_backend(settings["backend"])
            refuse_c_mujoco(backend)
            folder = RunFolder.create(args.out, settings)
            config = {"schema": SCHEMA, "settings": settings, "backend": backend,
                      "ga": dataclasses.asdict(ga_config(settings, objective_of(settings))),
                      "device": population.walk_device(backend),
                      "devices": 1 if backend == "mujoco" else args.devices or jax.device_count(),
                      "processes": jax.process_count(),
                      "command": " ".join(["python -m mjx_cpg.evolve",
                                           *(sys.argv[1:] if argv is None else argv)]),
                      "created": datetime.datetime.now(datetime.timezone.utc)
                      .isoformat(timespec="seconds"),
                      "commit": provenance.commit(), "versions": provenance.versions()}
            obj = objective_of(settings)
            if obj.name in SEARCHES:  # the cases as walked, checked again on --resume
                config["cases"] = list(obj.set.names)
            folder.write_json("config.json", config)
        return str(folder.path), config

    path, config = multihost.share(open_folder)
    folder = RunFolder(pathlib.Path(path), writer=multihost.is_primary())
    if folder.writer:
        where = (f"C MuJoCo on {os.cpu_count()} CPU threads" if config["backend"] == "mujoco"
                 else f"MJX-{config['backend']} on {args.devices or jax.device_count()} x "
                      f"{population.device_name()}, {jax.process_count()} process(es)")
        print(f"run folder: {folder.path} ({where})", file=sys.stderr)
    made = Campaign(folder, config, quiet=args.quiet or not folder.writer,
                    devices=args.devices).run()
    if not folder.writer:
        return 0
    checked = check_and_render(folder, made, config["settings"])
    for name, table in checked.items():
        write_table(folder, table, name)
    print(summary_text(checked, folder, config["settings"]))
    return 0


if __name__ == "__main__":
    sys.exit(cli.run(main))
