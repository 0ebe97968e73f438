"""`python -m mjx_cpg.evolve --speed 7`: evolve the gait for a walking speed (the paper, sec. II).

For each requested speed: K_f and xi from Table IV; `--repeats` independent GA runs, each of at
most `--generations` generations of `--population` robots walked for `--duration` s in one
batched rollout per generation, until the paper's stop rule; the runs whose best fitness passes
`--threshold` give the table entry as the median of their parameters (the paper's Table VII
procedure). If no run passes, the best run's parameters are written with `"passed": false`.
`--evolve feedback` searches a table gait's feedback gains instead, each gain set scored over the
scenario set `--worlds` in the same batched walk (objectives.py); the table written is the input
table with the searched entries' `feedback` blocks.

Everything goes into a run folder, written as it happens so a killed run loses at most the
generation in flight: config.json, log.jsonl (one line per generation), checkpoints/ (orbax, after
every generation), runs.jsonl (one line per finished GA run), table.json and table.csv (after every
speed), fitness.png, and walk_v<speed>.mp4 of each table gait when offscreen rendering works.
`--resume RUN_DIR` continues a killed run from its last checkpoint, with its own settings; the
result is the same as that of an uninterrupted run on the same device.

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
import secrets
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjx_cpg import cli, fitness, ga, multihost, objectives, tables

SCHEMA = "mjx_cpg.run/1"
# Settings a run folder records; --resume takes them from there.
RUN_OPTIONS = ("speed", "population", "generations", "duration", "repeats", "threshold", "seed",
               "backend", "chunk", "extrapolate", "video_seconds", "world", "evolve", "table",
               "worlds", "feedback", "patience")
DEFAULTS = {"population": 12000, "generations": 8, "duration": 30.0, "repeats": 1,
            "threshold": 2.4, "seed": 0, "backend": "auto", "chunk": None, "extrapolate": False,
            "video_seconds": 10.0, "world": "flat", "evolve": "gait", "table": "paper",
            "worlds": ["search"], "feedback": "all", "patience": 3}
FEEDBACK_POPULATION = 360  # gain sets per generation of --evolve feedback: x 34 cases (the
#                            default set) about one gait generation's 12,000 walks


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
    p.add_argument("--evolve", choices=("gait", "feedback"),
                   help="what the GA searches: 'gait' (default: the ten gait genes, the paper's "
                        "optimisation) or 'feedback' (the feedback gains of a table's gait for "
                        "--speed, each scored over the scenario set --worlds)")
    p.add_argument("--population", type=int,
                   help=f"individuals per generation (default 12000 gaits, or "
                        f"{FEEDBACK_POPULATION} gain sets with --evolve feedback; >= 4)")
    p.add_argument("--generations", type=int,
                   help="generation limit per GA run (default 8, the paper's)")
    p.add_argument("--patience", type=int,
                   help="stop a GA run after this many generations whose best fitness varies "
                        "by under 0.001 (default 3, the paper's rule)")
    p.add_argument("--duration", type=float,
                   help="simulated seconds per evaluation (default 30, the paper's)")
    p.add_argument("--repeats", type=int,
                   help="independent GA runs per speed (default 1; the paper runs 50)")
    p.add_argument("--threshold", type=float,
                   help="best fitness a run must reach to count for the table (default 2.4, of a "
                        "best possible 3.0; with --evolve feedback of 4.0)")
    p.add_argument("--seed", type=int, help="random seed; same seed, device and library versions: "
                                            "same table (default 0)")
    p.add_argument("--backend", choices=("auto", "warp", "jax", "mujoco"),
                   help="physics: 'warp' (MJX-Warp, NVIDIA GPUs), 'jax' (MJX-JAX, any jax "
                        "device), 'mujoco' (C MuJoCo on every CPU core); 'auto' (default) picks "
                        "warp on an NVIDIA GPU with warp-lang, else mujoco")
    p.add_argument("--chunk", type=int,
                   help="robots simulated at once by MJX (default: the whole population, 32 "
                        "with --backend jax on the CPU; halved automatically if the GPU runs out "
                        "of memory); results do not depend on it")
    p.add_argument("--world", metavar="WORLD",
                   help="evolve on this world: flat (default), slope:DEG (a uniform slope, + = "
                        "ascent, within +/-30 degrees) or workspace (the paper's Fig. 3)")
    f = p.add_argument_group("--evolve feedback")
    f.add_argument("--table", metavar="TABLE",
                   help="the gaits whose gains are searched: a .json/.csv table, a run folder's "
                        "table.json, or 'paper' (default)")
    f.add_argument("--worlds", nargs="*", metavar="W",
                   help="the scenario set each gain set is scored on, walked in one batched "
                        "call: any of flat, slope:DEG, workspace, push:F,D,AZ,WHEN (a head push; "
                        "push:paper), body:N (N bodies with link masses +/-10 %% and sole "
                        "friction 0.6-1.2), search (default: 34 cases of all of these) or quick "
                        "(6 cases, CPU-sized)")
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
        if given:
            names = ", ".join("--" + k.replace("_", "-") for k in given)
            raise cli.UserError(f"--resume takes its settings from the run folder; drop {names}")
        if args.out:
            raise cli.UserError("--resume continues RUN_DIR itself; drop --out")
        return {}
    if not args.speed:
        raise cli.UserError("give --speed V (cm/s), or --resume RUN_DIR")
    s = {**DEFAULTS, **given}
    unused = [k for k in ("table", "worlds", "feedback") if k in given]
    if s["evolve"] == "gait" and unused:
        names = ", ".join("--" + k for k in unused)
        raise cli.UserError(f"{names}: for --evolve feedback only")
    if s["evolve"] == "feedback":
        if "population" not in given:
            s["population"] = FEEDBACK_POPULATION
        if s["table"] != "paper":  # a resume from another folder finds the same table
            s["table"] = str(pathlib.Path(s["table"]).resolve())
    check_settings(s)
    return s


def check_settings(s: dict) -> None:
    if s["evolve"] == "feedback":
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
    from mjx_cpg import feedback, robot, scenarios

    table = tables.load_table(s["table"])  # TableError: one line
    for v in s["speed"]:
        try:
            feedback.entry_gains(table.entry(v))  # its feedback block, if any, must be whole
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
        scenarios.parse(s["worlds"], robot.load_model().nbody)
    except ValueError as e:
        raise cli.UserError(f"--worlds: {e}") from None
    if s["world"] != "flat":
        raise cli.UserError("--evolve feedback walks the --worlds set; drop --world")


def world_of(s: dict) -> tuple[str, float]:
    """(terrain, slope in degrees) of a run's settings (runs from before --world: flat)."""
    from mjx_cpg import world

    return world.parse_world(s.get("world", "flat"))


def objective_of(s: dict) -> objectives.Gait:
    """What the run's GA searches (objectives.py)."""
    from mjx_cpg import robot

    return objectives.make(s, *world_of(s), robot.load_model().nbody)


def ga_config(s: dict, obj) -> ga.GAConfig:
    low, high = obj.box()
    return ga.GAConfig(population=s["population"], generations=s["generations"],
                       patience=s["patience"], low=tuple(map(float, low)),
                       high=tuple(map(float, high)))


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
# Run folder


class RunFolder:
    """The files of one evolve run; every write is atomic (temporary file, then rename). Only a
    writer (process 0 of a distributed run) writes; the others' writes do nothing."""

    def __init__(self, path: pathlib.Path, writer: bool = True):
        self.path, self.writer = path, writer

    @classmethod
    def create(cls, out: str | None, settings: dict) -> "RunFolder":
        if out is None:
            stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
            speeds = "-".join(f"{v:g}" for v in settings["speed"])
            path = pathlib.Path("runs") / f"{stamp}-v{speeds}-{secrets.token_hex(3)}"
        else:
            path = pathlib.Path(out)
        if path.exists() and (not path.is_dir() or any(path.iterdir())):
            raise cli.UserError(f"--out {path} exists and is not empty (use --resume {path} to "
                                "continue a run, or another folder)")
        try:
            path.mkdir(parents=True, exist_ok=True)
            probe = path / ".write-test"
            probe.write_text("")
            probe.unlink()
        except OSError as e:
            raise cli.UserError(f"cannot write the run folder {path}: {e.strerror}") from None
        return cls(path)

    @classmethod
    def open(cls, path: str) -> "RunFolder":
        p = pathlib.Path(path)
        if not (p / "config.json").is_file():
            raise cli.UserError(f"--resume {path}: not a run folder (no config.json)")
        if not os.access(p, os.W_OK):
            raise cli.UserError(f"--resume {path}: folder is not writable")
        return cls(p)

    def write_file(self, name: str, write) -> None:
        """write(path) fills a temporary file, which then replaces `name` at once."""
        if not self.writer:
            return
        tmp = self.path / f".{name}.tmp"
        write(tmp)
        os.replace(tmp, self.path / name)

    def write_text(self, name: str, text: str) -> None:
        self.write_file(name, lambda path: path.write_text(text))

    def write_json(self, name: str, obj) -> None:
        self.write_text(name, json.dumps(obj, indent=2) + "\n")

    def read_config(self) -> dict:
        try:
            cfg = json.loads((self.path / "config.json").read_text())
            s = cfg["settings"]
            for k in ("world", "evolve", "table", "worlds", "feedback", "patience"):  # older runs
                s.setdefault(k, DEFAULTS[k])
            assert cfg.get("schema") == SCHEMA and all(k in s for k in RUN_OPTIONS)
        except (json.JSONDecodeError, KeyError, AssertionError, TypeError):
            raise cli.UserError(f"--resume {self.path}: config.json is damaged or not an "
                                "mjx_cpg run") from None
        check_settings(s)
        return cfg

    def read_lines(self, name: str) -> list[dict]:
        """JSON lines; a last line cut short by a kill is dropped."""
        path = self.path / name
        if not path.exists():
            return []
        out = []
        for line in path.read_text().splitlines():
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                break
        return out

    def append_line(self, name: str, record: dict) -> None:
        if not self.writer:
            return
        with open(self.path / name, "a") as fh:
            fh.write(json.dumps(record) + "\n")
            fh.flush()
            os.fsync(fh.fileno())

    def rewrite_lines(self, name: str, records: list[dict]) -> None:
        self.write_text(name, "".join(json.dumps(r) + "\n" for r in records))

    def checkpoints(self, speed: float, repeat: int) -> pathlib.Path:
        return (self.path / "checkpoints" / f"v{speed:g}_r{repeat}").absolute()


class Checkpoints:
    """Orbax checkpoints of one GA run's state (as host numpy arrays), one per generation, the
    last two kept. Written and read by process 0 alone; a restored state is handed to all."""

    def __init__(self, path: pathlib.Path):
        import orbax.checkpoint as ocp

        self._ocp = ocp
        self.path = path
        self.manager = None
        if multihost.is_primary():
            solo = {"active_processes": {0}} if jax.process_count() > 1 else {}
            self.manager = ocp.CheckpointManager(path, options=ocp.CheckpointManagerOptions(
                max_to_keep=2, create=True,
                multiprocessing_options=ocp.options.MultiprocessingOptions(**solo)))

    def save(self, state: ga.GAState) -> None:
        if self.manager is None:
            return
        self.manager.save(int(state.generation), force=True,
                          args=self._ocp.args.StandardSave(_as_numpy(state)))
        self.manager.wait_until_finished()

    def latest(self, like: ga.GAState) -> ga.GAState | None:
        found = {}

        def restore():
            step = self.manager.latest_step()
            if step is None:
                return False
            try:
                d = self.manager.restore(step,
                                         args=self._ocp.args.StandardRestore(_as_numpy(like)))
                assert int(d["generation"]) == step
            except Exception as e:  # orbax raises many kinds for truncated or garbled files
                raise cli.UserError(f"--resume: checkpoint {self.path / str(step)} is damaged "
                                    f"({type(e).__name__}); nothing was changed") from None
            found.update(d)
            return True

        if not multihost.share(restore):
            return None
        d = multihost.broadcast(found or _as_numpy(like))
        return ga.GAState(**{k: jnp.asarray(v) for k, v in d.items()})


def _as_numpy(state: ga.GAState) -> dict:
    return {f.name: np.asarray(getattr(state, f.name)) for f in dataclasses.fields(state)}


# ---------------------------------------------------------------------------------------------
# One GA run


class Evolution:
    """Runs the GA for every (speed, repeat) of a run folder's settings, resumably."""

    def __init__(self, folder: RunFolder, config: dict, quiet: bool = False,
                 devices: int | None = None):
        self.folder, self.config, self.s = folder, config, config["settings"]
        self.impl = config["backend"]
        self.obj = objective_of(self.s)
        self.cfg = ga_config(self.s, self.obj)
        self.scenario = self.obj.scenario()
        self.ev = _evaluator(self.scenario, self.impl, self.s["chunk"], devices)
        self.quiet = quiet
        self.root = jax.random.key(self.s["seed"])

    def tasks(self):
        return [(v, r) for v in self.s["speed"] for r in range(self.s["repeats"])]

    def run(self) -> tables.ParamTable:
        done = {(d["speed_cm_s"], d["repeat"]): d
                for d in multihost.share(lambda: self.folder.read_lines("runs.jsonl"))}
        total = len(self.tasks()) * self.cfg.generations
        with _progress(total, self.quiet) as bar:
            bar.update(sum(d["generations"] for d in done.values()))
            for v in self.s["speed"]:
                for r in range(self.s["repeats"]):
                    if (v, r) not in done:
                        done[(v, r)] = self.ga_run(v, r, bar)
                        self.folder.append_line("runs.jsonl", done[(v, r)])
                        self.plot()
                write_table(self.folder, self.table(done))
        return self.table(done)

    def ga_run(self, speed: float, repeat: int, bar) -> dict:
        run_key = jax.random.fold_in(jax.random.fold_in(self.root, round(speed * 1000)), repeat)
        ckpt = Checkpoints(self.folder.checkpoints(speed, repeat))
        state = self.obj.first(ga.init(jax.random.fold_in(run_key, 0), self.cfg), speed)
        state = ckpt.latest(state) or state
        self._trim_log(speed, repeat, int(state.generation))
        bar.set_description(f"{speed:g} cm/s, run {repeat + 1}/{self.s['repeats']}")
        template = self.obj.template(self.ev, state, speed)  # the GA changes the genes
        while not (stop := ga.should_stop(state, self.cfg))[0]:
            g = int(state.generation)
            key = jax.random.fold_in(run_key, g + 1)
            t0 = time.perf_counter()
            state, result = self.generation(key, state, speed, template)
            seconds = time.perf_counter() - t0
            record = self.log_record(speed, repeat, state, result, seconds, self.ev.compile_s)
            self.folder.append_line("log.jsonl", record)
            ckpt.save(state)
            bar.set_postfix_str(f"best {record['best_so_far']:.3f}, {seconds:.1f} s/gen",
                                refresh=False)
            bar.update(1)
        bar.update(self.cfg.generations - int(state.generation))  # stopped early
        best = np.asarray(state.best_genes)
        return {"speed_cm_s": speed, "repeat": repeat, "generations": int(state.generation),
                "stop": stop[1], "best_fitness": float(state.best_fitness),
                "passed": bool(float(state.best_fitness) >= self.s["threshold"]),
                "best_genes": dict(zip(self.obj.gene_names, map(float, best)))}

    def generation(self, key, state, speed, template):
        """Ask, walk and score, tell: one jitted call on MJX; on C MuJoCo the walk is outside.
        `template`: the population's robots (every case of every individual), whose genes or
        gains the GA replaces."""
        if self.impl == "mujoco":
            return objectives.generation_c(self.obj, self.ev, self.cfg, key, state, template,
                                           speed)
        return self.ev.run(objectives.program(self.obj, self.cfg),
                           self.cfg.population * self.obj.cases, key, state, template,
                           jnp.asarray(speed, jnp.float32))

    def log_record(self, speed, repeat, state, result, seconds, compile_s) -> dict:
        from mjx_cpg import metrics

        f = np.asarray(result.fitness)
        i = int(np.argmax(f))
        reasons = np.bincount(np.asarray(result.reason).ravel(), minlength=len(fitness.REASONS))
        if self.obj.cases == 1:
            best_metrics = metrics.summary(jax.tree.map(lambda a: a[i, 0], result.metrics),
                                           self.s["duration"])
        else:
            best_metrics = objectives.best_walks(result, i, self.s["duration"],
                                                 self.obj.set.names)
        walked = seconds - compile_s
        return {
            "speed_cm_s": speed, "repeat": repeat, "generation": int(state.generation),
            "best": float(f[i]), "mean": float(f.mean()), "median": float(np.median(f)),
            "best_so_far": float(state.best_fitness),
            "terms_of_best": {k: float(v[i]) for k, v in result.terms.items()},
            "metrics_of_best": best_metrics,
            "genes_of_best": dict(zip(self.obj.gene_names,
                                      map(float, np.asarray(state.population)[i]))),
            "reasons": {name: int(n) for name, n in zip(fitness.REASONS, reasons)},
            "seconds": seconds, "compile_s": compile_s,
            "robot_seconds_per_second": (self.cfg.population * self.obj.cases
                                         * self.s["duration"] / walked),
            "time": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        }

    def _trim_log(self, speed, repeat, generation) -> None:
        """Drop log lines of generations after the checkpoint (a kill between log and save)."""
        if not self.folder.writer:
            return
        lines = self.folder.read_lines("log.jsonl")
        keep = [r for r in lines if not (r["speed_cm_s"] == speed and r["repeat"] == repeat
                                         and r["generation"] > generation)]
        if len(keep) != len(lines) or (self.folder.path / "log.jsonl").exists():
            self.folder.rewrite_lines("log.jsonl", keep)

    # -- outputs ----------------------------------------------------------------------------

    def table(self, done: dict) -> tables.ParamTable:
        """The evolved entries; a feedback search: the whole input table, the searched entries
        given their gains."""
        entries = ({e.speed_cm_s: e for e in self.obj.table.entries}
                   if self.obj.name == "feedback" else {})
        for v in self.s["speed"]:
            runs = [done[(v, r)] for r in range(self.s["repeats"]) if (v, r) in done]
            if len(runs) < self.s["repeats"]:
                continue
            entries[v] = table_entry(v, runs, self.s, self.obj)
        return tables.ParamTable(tuple(entries.values()),
                                 source=f"mjx_cpg.evolve {self.folder.path}")

    def plot(self) -> None:
        if not self.folder.writer:
            return
        from mjx_cpg import plots

        plots.plot_fitness(self.folder.read_lines("log.jsonl"), self.s["threshold"],
                           self.folder.path / "fitness.png")


def table_entry(speed: float, runs: list[dict], s: dict, obj) -> tables.TableEntry:
    """Median parameters of the runs that passed the threshold (the paper's Table VII); if none
    did, the best run's parameters, marked as not passed. Gait runs give the genes; feedback
    runs the table's entry with those gains as its `feedback` block."""
    passed = [r for r in runs if r["passed"]]
    chosen = passed or [max(runs, key=lambda r: r["best_fitness"])]
    genes = np.median([[r["best_genes"][g] for g in obj.gene_names] for r in chosen], axis=0)
    extra = {"passed": bool(passed), "runs": len(runs), "runs_passed": len(passed),
             "best_fitness": max(r["best_fitness"] for r in runs),
             "median_fitness_of_passed": (float(np.median([r["best_fitness"] for r in passed]))
                                          if passed else None)}
    if obj.name == "feedback":
        e = obj.table.entry(speed)
        search = {"worlds": list(s["worlds"]), "cases": obj.cases, "controllers":
                  list(obj.switches.names()), **extra}
        return dataclasses.replace(e, extra={**e.extra, "feedback": obj.gains_json(genes),
                                             "feedback_search": search})
    k_f, xi = tables.kf_xi_for_speed(speed, bool(s["extrapolate"]))
    return tables.TableEntry(speed, k_f, xi, tuple(map(float, genes)), extra)


_EVALUATORS: dict = {}


def _evaluator(scenario, impl, chunk, devices=None):
    """One evaluator (and its compiled programs) per setting, reused within a process; MJX on the
    first `devices` devices (default all)."""
    from mjx_cpg import population

    key = (scenario, impl, chunk, devices)
    if key not in _EVALUATORS:
        _EVALUATORS[key] = population.PopulationEvaluator(
            scenario, impl=impl, chunk=chunk, devices=jax.devices()[:devices])
    return _EVALUATORS[key]


class _progress:
    """tqdm bar over generations (upper bound: early stops jump ahead), or nothing."""

    def __init__(self, total, quiet):
        self.total, self.quiet = total, quiet

    def __enter__(self):
        if self.quiet:
            self.bar = _NoBar()
        else:
            from tqdm import tqdm

            self.bar = tqdm(total=self.total, unit="gen", file=sys.stderr, dynamic_ncols=True,
                            bar_format="{desc}{bar:20} {n_fmt}/{total_fmt} generations "
                                       "[{elapsed} elapsed, ETA {remaining}]{postfix}")
        return self.bar

    def __exit__(self, *exc):
        self.bar.close()


class _NoBar:
    def update(self, n=1): ...
    def set_postfix_str(self, s, refresh=True): ...
    def set_description(self, s): ...
    def close(self): ...


# ---------------------------------------------------------------------------------------------
# Main


def check_and_render(folder: RunFolder, table: tables.ParamTable, s: dict) -> tables.ParamTable:
    """Walk each evolved entry once in C MuJoCo for the evaluation duration (what `evaluate`
    measures; a feedback search's entries in closed loop with their gains, on flat ground),
    record the result in the table, and render the first `video_seconds` of it."""
    from mjx_cpg import controller, feedback, metrics, robot, rollout, video

    terrain, slope = world_of(s)
    switches = (feedback.Switches.parse(s["feedback"]) if s["evolve"] == "feedback"
                else feedback.Switches())
    m = robot.load_model(terrain=terrain, imu=switches.needs_imu)
    idx = robot.RobotIndex.resolve(m)
    scenario = rollout.Scenario(duration=s["duration"], terrain=terrain, feedback=switches)
    entries = []
    for e in table.entries:
        if e.speed_cm_s not in s["speed"]:
            entries.append(e)
            continue
        ind = controller.Individual.build(e.genes, e.xi, e.K_f, slope_deg=slope,
                                          gains=feedback.entry_gains(e))
        acc, rec = rollout.rollout_mujoco(m, idx, ind, scenario, record=True)
        qpos = rec.qpos
        fit, code, _ = fitness.score(acc, e.speed_cm_s, s["duration"])
        q = metrics.summary(acc, s["duration"])
        check = {"check_fitness_c_mujoco": float(fit),
                 "check_reason_c_mujoco": fitness.REASONS[int(code)],
                 "check_velocity_cm_s_c_mujoco": q["velocity_cm_s"],
                 "check_fell_c_mujoco": q["fell"]}
        if s["video_seconds"] > 0:
            name = f"walk_v{e.speed_cm_s:g}.mp4"
            n = int(round(min(s["video_seconds"], s["duration"]) / scenario.control_dt))
            try:
                video.write_video(m, qpos[:n], scenario.control_dt, folder.path / name,
                                  slope_deg=slope)
                check["video"] = name
            except cli.UserError as err:  # no OpenGL here: the table is what matters
                print(f"note: no video ({err})", file=sys.stderr)
        entries.append(dataclasses.replace(e, extra={**e.extra, **check}))
    return dataclasses.replace(table, entries=tuple(entries))


def write_table(folder: RunFolder, table: tables.ParamTable) -> None:
    folder.write_json("table.json", tables.to_json(table))
    folder.write_file("table.csv", lambda path: tables.write_csv(table, path))


def summary_text(table: tables.ParamTable, folder: RunFolder, s: dict) -> str:
    threshold = s["threshold"]
    lines = [f"run folder: {folder.path}",
             "speed (cm/s) | best fitness | passed | runs passed | C MuJoCo check: cm/s, fitness"]
    evolved = [e for e in table.entries if e.speed_cm_s in s["speed"]]
    for e in evolved:
        x = {**e.extra, **e.extra.get("feedback_search", {})}
        lines.append(f"{e.speed_cm_s:12g} | {x['best_fitness']:12.3f} | "
                     f"{'yes' if x['passed'] else 'NO':6} | {x['runs_passed']:>4}/{x['runs']:<6} | "
                     f"{x['check_velocity_cm_s_c_mujoco']:.2f}, {x['check_fitness_c_mujoco']:.3f} "
                     f"({x['check_reason_c_mujoco']})")
    if not all({**e.extra, **e.extra.get("feedback_search", {})}["passed"] for e in evolved):
        lines.append(f"note: no GA run reached the threshold {threshold:g} for the speeds marked "
                     "NO; their entries are the best run's parameters")
    lines.append(f"table: {folder.path / 'table.json'} and table.csv")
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
            config = folder.read_config()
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
                      "device": population.device_name(),
                      "devices": args.devices or jax.device_count(),
                      "processes": jax.process_count(),
                      "command": " ".join(["python -m mjx_cpg.evolve",
                                           *(sys.argv[1:] if argv is None else argv)]),
                      "created": datetime.datetime.now(datetime.timezone.utc)
                      .isoformat(timespec="seconds")}
            obj = objective_of(settings)
            if obj.name == "feedback":  # the cases as walked, checked again on --resume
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
    table = Evolution(folder, config, quiet=args.quiet or not folder.writer,
                      devices=args.devices).run()
    if not folder.writer:
        return 0
    table = check_and_render(folder, table, config["settings"])
    write_table(folder, table)
    print(summary_text(table, folder, config["settings"]))
    return 0


if __name__ == "__main__":
    sys.exit(cli.run(main))
