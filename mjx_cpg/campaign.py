"""The GA runs of an evolve run folder (every --speed x --repeats), walked together.

Each round, the live GA runs ask for their next populations, which are walked in one batched
call (up to `batch_robots` robots a call, so that memory stays bounded), with survivor
compaction; each run then scores and tells its own part. The live runs are a rolling window:
the first runs (in --speed, then repeat order) that have not finished, as many as one call
walks; a run that stops leaves it and the next run starts in its place. So every call walks a
full batch until the last runs, runs finish one after another rather than all at the end, and
a killed campaign has only the window's checkpoints to carry to its resume. A run keeps its
own GA state, key, stop rule, checkpoints and log lines. A run's walks do not depend on which
runs it is walked with (up to the float rounding that batch composition causes: XLA may
vectorise a batch of one size otherwise than another), and a resumed campaign walks the
batches it would have (C MuJoCo: bit for bit), so it ends with the tables of an uninterrupted
one (TABLES): `table` (the paper's medians), `median-run-table` (the passing run nearest them)
and `best-table` (each speed's best run).
"""

from __future__ import annotations

import dataclasses
import datetime
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjx_cpg import fitness, ga, multihost, objectives, tables, world
from mjx_cpg.runfolder import Checkpoints, RunFolder


@dataclasses.dataclass(frozen=True)
class Summary:
    """How a run folder's table summarises each speed's runs: `how` (table_entry's), the
    prefix of its gaits' videos (`<video>walk_v<speed>.mp4`) and what it holds, in words."""

    how: str
    video: str
    holds: str


# the run folder's tables, by file stem, the one evolve reports first first: the passing run
# nearest the passing runs' median (a gait a run walked: a component-wise median of different
# gaits need not walk), the median itself (the paper's Table VII), the best run
TABLES = {
    "median-run-table": Summary("median-run", "", "each speed's passing run nearest the median "
                                "of the passing runs: a gait a run walked"),
    "table": Summary("median", "median-", "the paper's Table VII: the medians"),
    "best-table": Summary("best", "best-", "each speed's best run"),
}


def world_of(s: dict) -> tuple[str, float]:
    """(terrain, slope in degrees) of a run's settings (runs from before --world: flat)."""
    return world.parse_world(s.get("world", "flat"))


def objective_of(s: dict) -> objectives.Gait:
    """What the run's GA searches (objectives.py)."""
    from mjx_cpg import robot

    return objectives.make(s, *world_of(s), robot.load_model().nbody)


def ga_config(s: dict, obj) -> ga.GAConfig:
    low, high = obj.box()
    return ga.GAConfig(population=s["population"], generations=s["generations"],
                       patience=s["patience"], elite=s.get("elite", 0),
                       noisy=bool(s.get("onset_jitter")),
                       low=tuple(map(float, low)), high=tuple(map(float, high)))


@dataclasses.dataclass
class GARun:
    """One GA run of a campaign: (speed, repeat), its key, state and the robots it walks."""

    speed: float
    repeat: int
    key: jax.Array
    state: ga.GAState
    template: object  # controller.Individual of every walk; the GA replaces genes or gains
    checkpoints: Checkpoints


class Campaign:
    """Runs every (speed, repeat) of a run folder's settings, resumably."""

    def __init__(self, folder: RunFolder, config: dict, quiet: bool = False,
                 devices: int | None = None):
        self.folder, self.config, self.s = folder, config, config["settings"]
        self.impl = config["backend"]
        self.obj = objective_of(self.s)
        self.cfg = ga_config(self.s, self.obj)
        self.ev = _evaluator(self.obj.scenario(), self.impl, self.s["chunk"], devices)
        # a closed-loop search measures each genome's lean first (objectives.ClosedLoop)
        self.calibrator = (_evaluator(objectives.calibration_scenario(), self.impl,
                                      self.s["chunk"], devices)
                           if hasattr(self.obj, "calibration") else None)
        self.ask, self.tell = objectives.steps(self.obj, self.cfg)
        self.quiet = quiet
        self.root = jax.random.key(self.s["seed"])
        self.robots = self.cfg.population * self.obj.cases  # walked per run and generation
        # compaction needs one process (its host reads every robot's decision); one bucket
        # ladder, from the largest walk, for every walk: no new programs as runs stop
        self.compaction = None
        if self.s["segment"] > 0 and jax.process_count() == 1:
            largest = min(self.runs_per_walk(), len(self.tasks())) * self.robots
            self.compaction = dataclasses.replace(self.obj.compaction(self.s["segment"]),
                                                  top=largest)

    def tasks(self):
        return [(v, r) for v in self.s["speed"] for r in range(self.s["repeats"])]

    def run(self) -> dict[str, tables.ParamTable]:
        """Every GA run to its end; the TABLES, by name."""
        done = {(d["speed_cm_s"], d["repeat"]): d
                for d in multihost.share(lambda: self.folder.read_lines("runs.jsonl"))}
        pending = [t for t in self.tasks() if t not in done]
        # the window a killed campaign had, and any run an older folder left a checkpoint of
        kept = set(pending[:self.runs_per_walk()]) | {tuple(t) for t in multihost.share(
            lambda: [t for t in pending if self.folder.checkpoints(*t).is_dir()])}
        live = [self.start(*t) for t in pending if t in kept]
        pending = [t for t in pending if t not in kept]
        self._trim(done, live)
        gens = self.cfg.generations
        with _progress(len(self.tasks()) * gens, self.quiet) as bar:
            bar.update(sum(d["generations"] for d in done.values())
                       + sum(int(run.state.generation) for run in live))
            rounds = []
            while True:
                stopped = [r for r in live if ga.should_stop(r.state, self.cfg)[0]]
                for run in stopped:
                    done[(run.speed, run.repeat)] = self.finish(run, bar)
                live = [r for r in live if r not in stopped]
                if stopped:
                    self.plot()
                    for name, table in self.tables(done).items():
                        write_table(self.folder, table, name)
                while pending and len(live) < self.runs_per_walk():
                    live.append(self.start(*pending.pop(0)))
                if not live:
                    break
                t0 = time.perf_counter()
                self.generation(live[:self.runs_per_walk()], bar)
                rounds.append(time.perf_counter() - t0)
                left = (sum(gens - int(r.state.generation) for r in live)
                        + gens * len(pending))  # run-generations, if no run stops early
                eta = -(-left // self.runs_per_walk()) * float(np.median(rounds))
                bar.set_description(f"{len(live) + len(pending)} GA runs, ETA ~{_hms(eta)}")
        return self.tables(done)

    def start(self, speed: float, repeat: int) -> GARun:
        """A GA run, from its last checkpoint if it has one."""
        key = jax.random.fold_in(jax.random.fold_in(self.root, round(speed * 1000)), repeat)
        ckpt = Checkpoints(self.folder.checkpoints(speed, repeat))
        state = self.obj.first(ga.init(jax.random.fold_in(key, 0), self.cfg), speed)
        state = ckpt.latest(state) or state
        return GARun(speed, repeat, key, state, self.obj.template(self.ev, state, speed), ckpt)

    def runs_per_walk(self) -> int:
        """GA runs walked in one call: at most `batch_robots` robots, at least one run."""
        return max(1, self.s["batch_robots"] // self.robots)

    def generation(self, group: list[GARun], bar) -> None:
        """One generation of every run of `group`: each asks, all walk in one call, each
        tells, logs and saves its checkpoint."""
        t0 = time.perf_counter()
        asked = [self.ask(jax.random.fold_in(r.key, int(r.state.generation) + 1), r.state,
                          r.template) for r in group]
        leans, compile_s = [None] * len(group), 0.0
        if self.calibrator is not None:
            asked, leans = self.calibrate(group, asked)
            compile_s = self.calibrator.compile_s
        onsets = [self.walked_onsets(inds) for _, inds in asked]
        inds = jax.tree.map(lambda *a: jnp.concatenate(a), *[a[1] for a in asked])
        acc, overflow = self.ev.walk(inds, self.compaction)
        walk = {"seconds": None, "compile_s": compile_s + self.ev.compile_s,
                "runs_together": len(group), "simulated_fraction": self.ev.simulated_fraction}
        told = []
        for i, (run, (genes, _)) in enumerate(zip(group, asked)):
            part = slice(i * self.robots, (i + 1) * self.robots)
            run.state, scores = self.tell(run.state, genes, jax.tree.map(lambda a: a[part], acc),
                                          overflow[part], jnp.asarray(run.speed, jnp.float32))
            told.append(scores)
        jax.block_until_ready([r.state for r in group])
        walk["seconds"] = time.perf_counter() - t0
        for run, scores, lean, onset in zip(group, told, leans, onsets):
            record = self.log_record(run, scores, walk, lean, onset)
            self.folder.append_line("log.jsonl", record)
            run.checkpoints.save(run.state)
            bar.set_postfix_str(f"best {record['best_so_far']:.3f} ({run.speed:g} cm/s), "
                                f"{walk['seconds']:.1f} s/generation of {len(group)} run(s)",
                                refresh=False)
            bar.update(1)

    def calibrate(self, group: list[GARun], asked: list) -> tuple[list, list]:
        """Each genome's gait walked open loop on flat ground, all runs of the group in one
        call; its lean becomes its robots' posture reference. Returns (asked, leans (P,) per
        run)."""
        cal = [self.obj.calibration(r.template, genes) for r, (genes, _) in zip(group, asked)]
        acc, _ = self.calibrator.walk(jax.tree.map(lambda *a: jnp.concatenate(a), *cal))
        lean = np.asarray(objectives.gait_lean(acc))
        p = self.cfg.population
        leans = [lean[i * p:(i + 1) * p] for i in range(len(group))]
        return [(genes, self.obj.with_reference(inds, x)) for (genes, inds), x
                in zip(asked, leans)], leans

    def finish(self, run: GARun, bar) -> dict:
        """The runs.jsonl line of a run that stopped."""
        stop = ga.should_stop(run.state, self.cfg)[1]
        bar.update(self.cfg.generations - int(run.state.generation))  # stopped early
        best = np.asarray(run.state.best_genes)
        out = {"speed_cm_s": run.speed, "repeat": run.repeat,
               "generations": int(run.state.generation), "stop": stop,
               "best_fitness": float(run.state.best_fitness),
               "passed": bool(float(run.state.best_fitness) >= self.s["threshold"]),
               "best_genes": dict(zip(self.obj.gene_names, map(float, best)))}
        self.folder.append_line("runs.jsonl", out)
        return out

    def walked_onsets(self, inds) -> dict | None:
        """Under --onset-jitter, the onset each timed push of the set was walked at this
        generation (one for the whole population: its first genome's), by case name."""
        if not self.s["onset_jitter"]:
            return None
        start = np.asarray(inds.push.start_s)[:self.obj.cases, 0]
        return {c.name: float(t) for c, t in zip(self.obj.set.cases, start)
                if bool(world.timed(jax.tree.map(np.asarray, c.push))[0])}

    def log_record(self, run: GARun, scores, walk: dict, lean=None, onsets=None) -> dict:
        from mjx_cpg import metrics

        f = np.asarray(scores.fitness)
        i = int(np.argmax(f))
        reasons = np.bincount(np.asarray(scores.reason).ravel(), minlength=len(fitness.REASONS))
        if self.obj.cases == 1:
            best_metrics = metrics.summary(jax.tree.map(lambda a: a[i, 0], scores.metrics),
                                           self.s["duration"])
        else:
            best_metrics = objectives.best_walks(scores, i, self.s["duration"],
                                                 self.obj.set.names)
        walked = walk["seconds"] - walk["compile_s"]
        state = run.state
        return {
            "speed_cm_s": run.speed, "repeat": run.repeat, "generation": int(state.generation),
            "best": float(f[i]), "mean": float(f.mean()), "median": float(np.median(f)),
            "best_so_far": float(state.best_fitness),
            "terms_of_best": {k: float(v[i]) for k, v in scores.terms.items()},
            "metrics_of_best": best_metrics,
            "genes_of_best": dict(zip(self.obj.gene_names,
                                      map(float, np.asarray(state.population)[i]))),
            "reasons": {name: int(n) for name, n in zip(fitness.REASONS, reasons)},
            **({} if lean is None else {"theta_ref_of_best": float(lean[i])}),
            **({} if onsets is None else {"push_onsets_s": onsets}),
            **walk,
            "robot_seconds_per_second": (walk["runs_together"] * self.robots
                                         * self.s["duration"] / walked),
            "time": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        }

    def _trim(self, done: dict, live: list[GARun]) -> None:
        """On resume, the line files as the checkpoints left them: runs.jsonl without a line
        cut short by a kill, log.jsonl without generations after a live run's checkpoint (a
        kill between its log line and its save)."""
        if not self.folder.writer or not (self.folder.path / "log.jsonl").exists():
            return  # a new run folder
        self.folder.rewrite_lines("runs.jsonl", list(done.values()))
        at = {(r.speed, r.repeat): int(r.state.generation) for r in live}
        keep = [x for x in self.folder.read_lines("log.jsonl")
                if x["generation"] <= at.get((x["speed_cm_s"], x["repeat"]), x["generation"])]
        self.folder.rewrite_lines("log.jsonl", keep)

    # -- outputs ----------------------------------------------------------------------------

    def tables(self, done: dict) -> dict[str, tables.ParamTable]:
        return {name: self.table(done, summary) for name, summary in TABLES.items()}

    def table(self, done: dict, summary: Summary) -> tables.ParamTable:
        """The evolved entries, summarised as `summary` says; a feedback search: the whole
        input table, the searched entries given their gains."""
        entries = ({e.speed_cm_s: e for e in self.obj.table.entries}
                   if self.obj.name == "feedback" else {})
        for v in self.s["speed"]:
            runs = [done[(v, r)] for r in range(self.s["repeats"]) if (v, r) in done]
            if len(runs) < self.s["repeats"]:
                continue
            entries[v] = table_entry(v, runs, self.s, self.obj, summary.how)
        return tables.ParamTable(tuple(sorted(entries.values(), key=lambda e: e.speed_cm_s)),
                                 source=f"mjx_cpg.evolve {self.folder.path} ({summary.holds})")

    def plot(self) -> None:
        if not self.folder.writer:
            return
        from mjx_cpg import plots

        plots.plot_fitness(self.folder.read_lines("log.jsonl"), self.s["threshold"],
                           self.folder.path / "fitness.png", self.obj.best_possible)


def table_entry(speed: float, runs: list[dict], s: dict, obj, how: str = "median",
                nearest: int = 0) -> tables.TableEntry:
    """A speed's runs summarised `how`: 'median', the median parameters of the runs that passed
    the threshold (the paper's Table VII); 'median-run', the parameters of the passing run
    nearest that median (each gene in units of its search range; `nearest` = k: the k-th next
    instead); 'best', the run with the highest best fitness, which the others fall back to
    where at most one run passed (`passed`: whether any did). Gait runs give the genes;
    feedback runs the table's entry with those gains as its `feedback` block, in place of any
    gains the entry had for single worlds (`feedback_worlds`)."""
    passed = [r for r in runs if r["passed"]]
    top = max(runs, key=lambda r: r["best_fitness"])
    genes_of = lambda rs: np.array([[r["best_genes"][g] for g in obj.gene_names]  # noqa: E731
                                    for r in rs])
    if how == "best" or len(passed) <= 1:  # a single passing run is the best
        genes, gait_is = genes_of([top])[0], f"the best run's (repeat {top['repeat']})"
    else:
        x = genes_of(passed)
        genes, gait_is = np.median(x, axis=0), f"the median of {len(passed)} passing runs'"
        if how == "median-run":
            low, high = map(np.asarray, obj.box())
            near = int(np.argsort((((x - genes) / (high - low)) ** 2).sum(axis=1),
                                  kind="stable")[nearest])
            genes = x[near]
            gait_is = (f"the passing run nearest the median of {len(passed)} (repeat "
                       f"{passed[near]['repeat']})")
    extra = {"passed": bool(passed), "runs": len(runs), "runs_passed": len(passed),
             "gait": gait_is,
             "best_fitness": max(r["best_fitness"] for r in runs),
             "median_fitness_of_passed": (float(np.median([r["best_fitness"] for r in passed]))
                                          if passed else None)}
    k_f, xi = tables.kf_xi_for_speed(speed, bool(s["extrapolate"]))
    if obj.name == "closed-loop":
        gait_genes = tuple(map(float, genes[:len(tables.GENES)]))
        lean = objectives.measured_lean(gait_genes, xi, k_f)
        search = {"worlds": list(s["worlds"]), "cases": obj.cases,
                  "controllers": list(obj.switches.names()), "seeded_from": s["table"]}
        return tables.TableEntry(speed, k_f, xi, gait_genes, {
            **extra, "feedback": obj.gains_json(genes, lean), "closed_loop_search": search})
    if obj.name == "feedback":
        e = obj.table.entry(speed)
        search = {"worlds": list(s["worlds"]), "cases": obj.cases, "controllers":
                  list(obj.switches.names()), **extra}
        kept = {k: v for k, v in e.extra.items() if k != "feedback_worlds"}
        return dataclasses.replace(e, extra={**kept, "feedback": obj.gains_json(genes),
                                             "feedback_search": search})
    return tables.TableEntry(speed, k_f, xi, tuple(map(float, genes)), extra)


def write_table(folder: RunFolder, table: tables.ParamTable, name: str) -> None:
    """`name`.json and `name`.csv (a TABLES name), each replaced at once."""
    folder.write_json(f"{name}.json", tables.to_json(table))
    folder.write_file(f"{name}.csv", lambda path: tables.write_csv(table, path))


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


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


class _progress:
    """tqdm bar over generations of all runs (upper bound: early stops jump ahead), or nothing."""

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
