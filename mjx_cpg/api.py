"""The Python API: what the commands do, as calls (`import mjx_cpg`).

* `load_table(name_or_path)`: a parameter table (`paper`, `fitted`, `protocol`, `closed-loop`
  or a file).
* `walk(table, speed, world=..., pushes=..., feedback=..., ...) -> Walk`: one recorded walk,
  measured (metrics, the eq. (3) fitness with its reason and terms), with methods that write its
  trace, plot, video and snapshot strip. `python -m mjx_cpg.evaluate` is this call.
* `walk_many(table, speed, cases, ...)`: one gait in many worlds (scenarios.py items) in one
  batched call; what `robustness` walks.
* `run_evolution(speeds, ...) -> Evolution`: a GA run folder to its tables (`python -m
  mjx_cpg.evolve`; the name `evolve` is the command's module).

Errors in what is asked are `cli.UserError`s (a ValueError) with a one-line message.
"""

from __future__ import annotations

import dataclasses
import functools
import time
from collections.abc import Sequence

import numpy as np

from mjx_cpg import cli, feedback as fb, fitness, metrics, world as worlds
from mjx_cpg.tables import ParamTable, TableEntry, kf_xi_for_speed, load_table

__all__ = ["load_table", "walk", "Walk", "walk_many", "run_evolution", "Evolution",
           "TRACE_COLUMNS"]

TRACE_COLUMNS = ("t", "y1", "y2", "y3", "y4", "theta_hat", "F_L", "F_R", "mu_X_cm", "accel_x",
                 "accel_y", "accel_z", "xi", "bias1", "push_signal", "push_detected", "reset",
                 "posture_held")
CONTROL_DT = 0.01  # s: one controller tick (rollout.Scenario.control_dt)


def entry_of(table, speed: float | None) -> tuple[TableEntry, str]:
    """(entry, the table's label) of what `walk` is given: a table name or file, a ParamTable,
    a TableEntry, or 10 genes (a..f, bias1..bias4) with K_f and xi from Table IV."""
    if isinstance(table, TableEntry):
        return table, "entry"
    if isinstance(table, (str, ParamTable)):
        if speed is None:
            raise cli.UserError("give the speed (cm/s) of the table entry to walk")
        if not np.isfinite(speed):
            raise cli.UserError("the speed must be a number")
        t = load_table(table) if isinstance(table, str) else table
        return t.entry(speed), table if isinstance(table, str) else (t.source or "table")
    genes = tuple(map(float, table))
    if len(genes) != 10 or speed is None:
        raise cli.UserError("give a table, a table entry, or 10 genes and a speed")
    k_f, xi = kf_xi_for_speed(speed)
    return TableEntry(float(speed), k_f, xi, genes), "genes"


def gains_of(gains, entry: TableEntry, world: str) -> tuple[fb.Gains, str]:
    """(Gains, where they came from): given Gains, a gains JSON dict, a file or 'hand-set';
    None: the entry's for this world (feedback.entry_gains_and_source)."""
    try:
        if gains is None:
            return fb.entry_gains_and_source(entry, world)
        if isinstance(gains, fb.Gains):
            return gains, "--gains"
        if isinstance(gains, dict):
            return fb.gains_from_json(gains), "--gains"
        return fb.load_gains(gains), "--gains"
    except ValueError as e:
        raise cli.UserError(f"gains: {e}") from None


def switches_of(feedback) -> fb.Switches:
    if isinstance(feedback, fb.Switches):
        return feedback
    try:
        return fb.Switches.parse(feedback)
    except ValueError as e:
        raise cli.UserError(f"feedback: {e}") from None


def _k5(entry: TableEntry, turn, radius, xi, k_f) -> float:
    """The omnidirectional controller's K5: `turn` itself (checked against HipYawPitch's
    range) or the one the gait's measured curve gives for a circle of `radius` m."""
    from mjx_cpg import controller, curvature, robot

    if radius is not None and (turn is not None or xi is not None or k_f is not None):
        raise cli.UserError("radius picks K5 from the curve measured with the entry's xi and "
                            "K_f: drop turn, xi and k_f (--turn, --xi, --kf)")
    if turn is not None:
        idx = robot.RobotIndex.resolve(robot.load_model())
        limit = controller.max_turn_k5(idx)
        if not (np.isfinite(turn) and abs(turn) <= limit):
            lo, hi = idx.hip_yaw_pitch_range
            raise cli.UserError(f"turn {turn:g} would drive HipYawPitch past its range "
                                f"{lo:.3f}..{hi:.3f} rad (|K5| <= {limit:.3f})")
        return float(turn)
    if radius is not None:
        try:
            return curvature.k5_for_radius(curvature.entry_curve(entry), radius)
        except ValueError as e:
            raise cli.UserError(f"radius: {e}") from None
    return 0.0


@dataclasses.dataclass(frozen=True)
class Walk:
    """One walk: `result` holds what it did (JSON-able: metrics.summary's numbers, the eq. (3)
    fitness, its reason and terms, the gains, pushes and resets); `record` its tick-by-tick
    rollout.Record; `model` the C MuJoCo model it walked (for rendering)."""

    result: dict
    record: object
    model: object
    slope_deg: float = 0.0

    @property
    def fitness(self) -> float:
        return self.result["fitness"]

    @property
    def fell(self) -> bool:
        return self.result["fell"]

    @property
    def velocity_cm_s(self) -> float:
        return self.result["velocity_cm_s"]

    def trace(self) -> np.ndarray:
        """The controller's signals per tick, as rows of TRACE_COLUMNS."""
        tr = self.record.trace
        return np.column_stack([
            np.arange(len(tr.xi)) * CONTROL_DT, tr.y, tr.theta_hat, tr.f_left, tr.f_right,
            tr.mu_x_cm, tr.accel, tr.xi, tr.bias1, tr.push_signal, tr.detected, tr.reset,
            tr.posture_held,
        ]).astype(float)

    def save_trace(self, path) -> None:
        np.savetxt(path, self.trace(), delimiter=",", header=",".join(TRACE_COLUMNS),
                   comments="", fmt="%.6g")

    def plot(self, path) -> None:
        """The torso path and distance, and the controller's signals (.png, .pdf or .svg)."""
        from mjx_cpg.plots import plot_walk

        qpos = np.asarray(self.record.qpos)
        t = np.arange(1, len(qpos) + 1) * CONTROL_DT
        plot_walk(t, qpos[:, :2], self.result["speed_cm_s_requested"], path,
                  trace=self.trace(), columns=TRACE_COLUMNS)

    def _render(self):
        return dict(push_force=np.asarray(self.record.push_force), slope_deg=self.slope_deg,
                    head_body=self.model.body("Head").id)

    def save_video(self, path) -> int:
        """Render the walk offscreen into an .mp4; returns the number of frames."""
        from mjx_cpg.video import write_video

        return write_video(self.model, np.asarray(self.record.qpos), CONTROL_DT, path,
                           **self._render())

    def save_strip(self, path, snapshots: int = 6) -> None:
        """Snapshots evenly spaced from start to end, side by side in one PNG."""
        from mjx_cpg.video import write_strip

        qpos = np.asarray(self.record.qpos)
        times = np.round(np.linspace(0, len(qpos) * CONTROL_DT, snapshots), 1)
        write_strip(self.model, qpos, CONTROL_DT, times, path, **self._render())


def score_summary(acc, speed: float, duration: float) -> dict:
    """The walk's fitness (eq. (3)), why it was rejected if it was, and its four terms."""
    fit, code, terms = fitness.score(acc, speed, duration)
    return {"fitness": float(fit), "fitness_reason": fitness.REASONS[int(code)],
            "fitness_terms": {k: float(v) for k, v in terms.items()}}


BACKENDS = ("mujoco", "mjx")  # walk's physics: C MuJoCo on the CPU, or MJX on jax's device


def walk(table="paper", speed: float | None = None, *, world: str = "flat",
         pushes: Sequence[str] = (), feedback="none", gains=None, turn: float | None = None,
         radius: float | None = None, xi: float | None = None, k_f: float | None = None,
         duration: float = 30.0, backend: str = "mujoco") -> Walk:
    """Walk one robot from the `stand` keyframe with a table's gait, and measure it.

    table: a table name or file, a ParamTable or TableEntry, or 10 genes (K_f and xi from
    Table IV for `speed`). world: 'flat', 'slope:DEG' or 'workspace'. pushes: the CLI's push
    specs ('F,D,AZ,WHEN' or 'paper'). feedback: 'all', 'none' or a list of
    feedback.CONTROLLERS (or a Switches). gains: None (the entry's for the world), Gains, a
    gains JSON dict, a file or 'hand-set'. turn: K5 of the omnidirectional controller, or
    radius: the circle (m, + = counterclockwise) the gait's k5 curve maps to a K5. xi, k_f:
    instead of the entry's. backend: 'mujoco' (C) or 'mjx'.
    """
    import jax

    from mjx_cpg import controller, robot, rollout

    cli.seconds("duration", duration)
    if backend not in BACKENDS:
        raise cli.UserError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    entry, label = entry_of(table, speed)
    try:
        fb.check_entry_gains(entry)
    except ValueError as e:
        raise cli.UserError(str(e)) from None
    switches = switches_of(feedback)
    for name, v in (("xi", xi), ("k_f", k_f)):
        if v is not None and not np.isfinite(v):
            raise cli.UserError(f"{name} must be a number")
    if xi is not None and xi < 0:
        raise cli.UserError(f"xi must be 0 or more, got {xi:g}")
    if k_f is not None and not k_f > 0:
        raise cli.UserError(f"k_f must be positive, got {k_f:g}")
    pushes = tuple(pushes)
    try:
        terrain, slope = worlds.parse_world(world)
        parsed = [worlds.parse_push(text) for text in pushes]
    except ValueError as e:
        raise cli.UserError(str(e)) from None
    k5 = _k5(entry, turn, radius, xi, k_f)
    if turn is not None or radius is not None:
        switches = dataclasses.replace(switches, turn=True)
    g, source = gains_of(gains, entry, world)
    xi = entry.xi if xi is None else xi
    k_f = entry.K_f if k_f is None else k_f
    push = worlds.pushes(*parsed) if parsed else None
    ind = controller.Individual.build(entry.genes, xi, k_f, k5, gains=g, push=push,
                                      slope_deg=slope)
    m = robot.load_model(terrain=terrain)
    idx = robot.RobotIndex.resolve(m)
    scenario = rollout.Scenario(duration=duration, feedback=switches, terrain=terrain)
    t0 = time.perf_counter()
    if backend == "mujoco":
        acc, rec = rollout.rollout_mujoco(m, idx, ind, scenario, record=True)
    else:
        mjx = robot.import_mjx()
        run = jax.jit(functools.partial(rollout.rollout_mjx, idx=idx, scenario=scenario,
                                        n_substeps=scenario.n_substeps(m), record=True))
        acc, _, rec = run(mjx.put_model(m), rollout.mjx_initial_data(m, idx), ind=ind)
        acc, rec = jax.device_get(jax.block_until_ready((acc, rec)))
    wall = time.perf_counter() - t0
    result = {"table": label, "speed_cm_s_requested": entry.speed_cm_s, "K_f": k_f, "xi": xi,
              "k5": k5, "duration_s": duration, "backend": backend,
              "feedback": list(switches.names()), "gains": fb.gains_to_json(g),
              "gains_source": source, "resets": int(np.asarray(rec.trace.reset).sum()),
              "world": world,
              "pushes": [{"spec": text, "time_s": float(t) if np.isfinite(t) else None,
                          "impulse_Ns": float(j)}
                         for text, t, j in zip(pushes, np.asarray(acc.push_onset),
                                               np.asarray(acc.push_impulse))],
              **metrics.summary(acc, duration), **score_summary(acc, entry.speed_cm_s, duration),
              "wall_s": wall}
    if terrain == "workspace":
        result["workspace_crossed"] = worlds.WORKSPACE.crossed(result["farthest_x_m"])
    return Walk(result, rec, m, slope)


@functools.lru_cache(maxsize=16)
def evaluator(scenario, impl: str):
    """One batched evaluator per (scenario, backend), reused by every walk_many that asks for
    it (its compiled programs with it)."""
    from mjx_cpg import population

    return population.PopulationEvaluator(scenario, impl=impl)


def walk_many(table, speed: float | None, cases: Sequence[str], *, feedback="none", gains=None,
              duration: float = 30.0, backend: str = "auto") -> dict:
    """Walk one gait in every case of `cases` (scenarios.parse items: 'flat', 'slope:DEG',
    'workspace', 'push:...', 'body:N', a set's name such as 'held-out', ...) in one batched
    call. Returns per case, in order: case, fell, fall_time_s, velocity_cm_s, impulse_Ns, and
    farthest_x_m (the workspace's progress). gains: as for `walk` (None: the entry's for
    flat ground); backend: 'auto', 'warp', 'jax' or 'mujoco' (cli.BACKENDS)."""
    from mjx_cpg import population, robot, rollout, scenarios

    cli.seconds("duration", duration)
    entry, _ = entry_of(table, speed)
    switches = switches_of(feedback)
    g, _ = gains_of(gains, entry, "flat")
    impl = population.resolve_backend(backend)
    nbody = robot.load_model().nbody
    try:
        set_ = scenarios.parse(list(cases), nbody)
    except ValueError as e:
        raise cli.UserError(f"cases: {e}") from None
    sc = rollout.Scenario(duration=duration, feedback=switches, terrain=set_.terrain,
                          vary_body=set_.vary_body)
    inds = set_.individuals(entry.genes, entry.xi, entry.K_f, nbody, gains=g)
    acc = evaluator(sc, impl).evaluate(inds, entry.speed_cm_s).metrics
    q = metrics.derived(acc, duration)
    fell = np.asarray(q["fell"]) | np.asarray(q["diverged"])
    return {"case": list(set_.names), "fell": fell.tolist(),
            "fall_time_s": [float(t) if np.isfinite(t) else None
                            for t in np.asarray(acc.fall_time)],
            "velocity_cm_s": np.asarray(q["velocity_cm_s"]).round(4).tolist(),
            "impulse_Ns": np.asarray(acc.push_impulse)[:, 0].round(5).tolist(),
            "farthest_x_m": np.asarray(q["farthest_x_m"]).round(4).tolist()}


@dataclasses.dataclass(frozen=True)
class Evolution:
    """An evolve run's result: its folder (config.json, log.jsonl, runs.jsonl, checkpoints, the
    tables as .json and .csv, fitness.png, videos) and its tables, each entry checked in C
    MuJoCo: `median_run_table` (each speed's passing run nearest the median of the passing
    runs: a gait a run walked), `table` (the medians, the paper's Table VII) and `best_table`
    (each speed's best run). None on a process other than 0 of a run over several hosts."""

    folder: object
    median_run_table: ParamTable | None = None
    table: ParamTable | None = None
    best_table: ParamTable | None = None
    summary: str = ""

    def log(self) -> list[dict]:
        """log.jsonl: one line per generation of each GA run."""
        from mjx_cpg.runfolder import RunFolder

        return RunFolder(self.folder, writer=False).read_lines("log.jsonl")


def run_evolution(speeds: Sequence[float] | None = None, *, out=None, resume=None,
                  quiet: bool = False, devices: int | None = None, command: str | None = None,
                  distributed: bool = False, **options) -> Evolution:
    """Evolve gaits (or feedback gains, or both) for `speeds` (cm/s), as `python -m
    mjx_cpg.evolve` does, into the run folder `out` (default runs/<date>-v<speeds>-<id>).

    options: the run's settings by name (evolution.DEFAULTS: population, generations,
    duration, repeats, threshold, seed, backend, evolve = 'gait' | 'feedback' | 'closed-loop',
    worlds, table, feedback, segment, ...). resume=RUN_DIR continues a killed run with its own
    settings instead. devices: MJX backends spread each generation over this many devices
    (default all); distributed: jax.distributed was initialised, one process per host."""
    import os
    import pathlib
    import sys

    import jax

    from mjx_cpg import evolution, multihost, population
    from mjx_cpg.campaign import Campaign
    from mjx_cpg.runfolder import RunFolder

    if resume is not None and (speeds is not None or options or out is not None):
        raise cli.UserError("--resume takes its settings from the run folder")
    unknown = sorted(set(options) - set(evolution.RUN_OPTIONS))
    if unknown:
        raise cli.UserError(f"unknown setting(s) {', '.join(unknown)} (known: "
                            f"{', '.join(evolution.RUN_OPTIONS)})")
    if devices is not None and not 1 <= devices <= jax.device_count():
        raise cli.UserError(f"--devices must be within 1..{jax.device_count()} (the devices jax "
                            "sees)")
    if resume is None and not speeds:
        raise cli.UserError("give the speeds to evolve (cm/s), or resume=RUN_DIR")
    s = None if resume is not None else evolution.settings({**options, "speed": list(speeds)})

    def refuse_c_mujoco(backend):
        if distributed and backend == "mujoco":
            raise cli.UserError("--distributed spreads MJX walks over devices, and this run's "
                                "backend is C MuJoCo: use --backend warp or jax")

    def open_folder():
        """(path, config) of the run folder, created or reopened; process 0 only."""
        if resume is not None:
            folder = RunFolder.open(resume)
            config = evolution.reopened_config(folder)
            refuse_c_mujoco(config["backend"])
        else:
            backend = population.resolve_backend(s["backend"])
            refuse_c_mujoco(backend)
            folder = RunFolder.create(out, s)
            config = evolution.new_config(s, backend, command or f"mjx_cpg.evolve({s['speed']})",
                                          devices or jax.device_count(), jax.process_count())
            folder.write_json("config.json", config)
        return str(folder.path), config

    path, config = multihost.share(open_folder)
    folder = RunFolder(pathlib.Path(path), writer=multihost.is_primary())
    if folder.writer:
        where = (f"C MuJoCo on {os.cpu_count()} CPU threads" if config["backend"] == "mujoco"
                 else f"MJX-{config['backend']} on {devices or jax.device_count()} x "
                      f"{population.device_name()}, {jax.process_count()} process(es)")
        print(f"run folder: {folder.path} ({where})", file=sys.stderr)
    made = Campaign(folder, config, quiet=quiet or not folder.writer, devices=devices).run()
    if not folder.writer:
        return Evolution(folder.path)
    checked = evolution.finish(folder, made, config["settings"])
    return Evolution(folder.path, checked["median-run-table"], checked["table"],
                     checked["best-table"],
                     evolution.summary_text(checked, folder, config["settings"]))
