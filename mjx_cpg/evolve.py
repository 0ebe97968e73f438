"""`python -m mjx_cpg.evolve --speed 7`: evolve the gait for a walking speed (the paper, sec. II).

For each requested speed: K_f and xi from Table IV; `--repeats` independent GA runs, each of at
most `--generations` generations of `--population` robots walked for `--duration` s, until the
paper's stop rule. Each round, the populations of the live runs (a rolling window of as many
runs as `--batch-robots` holds, in speed and repeat order) are walked in one batched rollout
(campaign.py), and robots whose score is decided stop being simulated (survivor compaction,
`--segment`). `--paper` is the paper's whole protocol. Then
the runs whose best fitness passes `--threshold` give the table entry as the median of their
parameters (the paper's Table VII procedure); median-run-table holds the passing run nearest
that median (a median of different gaits need not walk: it is reported first) and best-table
each speed's best run. If no run passes, the best run's parameters are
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
the three tables as .json and .csv (whenever a GA run finishes), fitness.png, and
walk_v<speed>.mp4 (median-walk_, best-walk_v<speed>.mp4) of each table's gait when offscreen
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
import sys

from mjx_cpg import cli, evolution, multihost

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
    p.add_argument("--evolve", choices=("gait", *evolution.SEARCHES),
                   help="what the GA searches: 'gait' (default: the ten gait genes, the paper's "
                        "optimisation), 'feedback' (the feedback gains of a table's gait for "
                        "--speed, each scored over the scenario set --worlds) or 'closed-loop' "
                        "(gait genes and feedback gains in one genome, each genome walked with "
                        "its feedback in every world of --worlds)")
    p.add_argument("--closed-loop", action="store_true", default=None,
                   help="the same as --evolve closed-loop")
    p.add_argument("--population", type=int,
                   help=f"individuals per generation (default 12000 gaits, "
                        f"{evolution.FEEDBACK_POPULATION} gain sets with --evolve feedback, "
                        f"{evolution.CLOSED_LOOP_POPULATION} genomes with --evolve closed-loop; "
                        ">= 4)")
    p.add_argument("--generations", type=int,
                   help="generation limit per GA run (default 8, the paper's)")
    p.add_argument("--elite", type=int,
                   help="genomes carried unchanged into the next generation and walked again, "
                        "ranked by the mean of their walks (default 0: 1 %% of the population, "
                        "at least one); a noisy search (--onset-jitter) picks its best among them")
    p.add_argument("--patience", type=int,
                   help="stop a GA run after this many generations whose best fitness varies "
                        "by under 0.001 (default 3, the paper's rule)")
    p.add_argument("--duration", type=float,
                   help="simulated seconds per evaluation (default 30, the paper's)")
    p.add_argument("--repeats", type=int,
                   help="independent GA runs per speed (default 1; the paper runs 50); as "
                        "many runs as --batch-robots holds are walked together, the next "
                        "starting as one finishes")
    p.add_argument("--paper", action="store_true",
                   help="the paper's whole protocol: speeds 1 3 5 7 9, 50 GA runs each, 12,000 "
                        "robots x 30 s, at most 8 generations, threshold 2.4, the median table "
                        "(Table VII); it refuses --speed, --repeats, --population, --duration, "
                        "--generations, --threshold and --evolve")
    p.add_argument("--threshold", type=float,
                   help="best fitness a run must reach to count for the table (default 2.4, of a "
                        "best possible 3.0; with --evolve feedback of 4.0; with --evolve "
                        f"closed-loop {evolution.CLOSED_LOOP_THRESHOLD:g} of 5.0: eq. (3) on flat "
                        "ground plus survival and progress elsewhere)")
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
                        "of 12,000); the runs of --speed and --repeats beyond it wait, each "
                        "starting when a walked run finishes (a rolling window)")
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
    f.add_argument("--onset-jitter", type=float, metavar="S",
                   help="each generation, move every timed push of --worlds (not one at the "
                        "paper's event) by a draw uniform within +/- S seconds, one per world "
                        "and the same for the whole population, so that the search walks its "
                        "pushes at other gait phases from generation to generation (default 0: "
                        "the worlds as given)")
    f.add_argument("--search-posture-tau", action="store_true", default=None,
                   help="--evolve closed-loop: search the posture loop's averaging time too "
                        "(posture_tau_s, 0.5-5 s, one more gene; without it the gains' 1 s)")
    f.add_argument("--search-posture-warmup", action="store_true", default=None,
                   help="--evolve closed-loop: search the posture average's warm-up too "
                        "(posture_warmup_s, 0-1 s: the averaging time grows to posture_tau_s "
                        "over it from the start; one more gene; without it none)")
    f.add_argument("--search-posture-hold", action="store_true", default=None,
                   help="--evolve closed-loop: search the posture hold too, beyond the paper "
                        "(posture_hold_s 0-3 s, posture_hold_threshold 3-12 m/s^2: for that "
                        "long after a jolt the posture loop leaves the gait's bias1; two more "
                        "genes; without them no hold)")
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
        "run folder (give every process the same arguments, see docs/guide.md)")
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


def given_settings(args) -> dict:
    """The settings the command line gives (RUN_OPTIONS names), its flags' combinations checked;
    evolution.settings adds the defaults and checks the values."""
    given = {k: getattr(args, k) for k in evolution.RUN_OPTIONS if getattr(args, k) is not None}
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
        given.update(evolution.PAPER)
    if not given.get("speed"):
        raise cli.UserError("give --speed V (cm/s), --paper, or --resume RUN_DIR")
    return given


def main(argv: list[str] | None = None) -> int:
    from mjx_cpg import api

    args = parser().parse_args(argv)
    distributed = args.distributed or args.coordinator is not None
    if distributed:  # before anything touches a jax device
        multihost.initialize(args.coordinator, args.num_processes, args.process_id)
    given = given_settings(args)
    command = " ".join(["python -m mjx_cpg.evolve", *(sys.argv[1:] if argv is None else argv)])
    run = (api.run_evolution(resume=args.resume, quiet=args.quiet, devices=args.devices,
                             distributed=distributed) if args.resume else
           api.run_evolution(given.pop("speed"), out=args.out, quiet=args.quiet,
                             devices=args.devices, command=command, distributed=distributed,
                             **given))
    if run.summary:
        print(run.summary)
    return 0


if __name__ == "__main__":
    sys.exit(cli.run(main))
