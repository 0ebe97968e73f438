"""An evolve run as a library: its settings and their checks, the run folder's config, the
GA campaign (campaign.py) and the C MuJoCo check of the tables it makes. `api.evolve` and the
`evolve` command (its options, resume and several hosts) are this module's two callers."""

from __future__ import annotations

import dataclasses
import datetime
import json
import math
import pathlib
import sys

from mjx_cpg import cli, fitness, objectives, provenance, tables
from mjx_cpg.campaign import (TABLES, ga_config, objective_of, table_entry, world_of,
                              write_table)
from mjx_cpg.runfolder import SCHEMA, RunFolder

# Settings a run folder records; --resume takes them from there.
RUN_OPTIONS = ("speed", "population", "generations", "duration", "repeats", "threshold", "seed",
               "backend", "chunk", "extrapolate", "video_seconds", "world", "evolve", "table",
               "worlds", "feedback", "patience", "segment", "batch_robots", "onset_jitter", "elite",
               *objectives.OPTIONAL_GAIN_GENES)
DEFAULTS = {"population": 12000, "generations": 8, "duration": 30.0, "repeats": 1,
            "threshold": 2.4, "seed": 0, "backend": "auto", "chunk": None, "extrapolate": False,
            "video_seconds": 10.0, "world": "flat", "evolve": "gait", "table": "paper",
            "worlds": ["search"], "feedback": "all", "patience": 3, "segment": 1.0,
            "batch_robots": 240_000, "onset_jitter": 0.0, "elite": 0,
            **{flag: False for flag in objectives.OPTIONAL_GAIN_GENES}}
PAPER = {"speed": [1.0, 3.0, 5.0, 7.0, 9.0], "repeats": 50}  # --paper; the rest are DEFAULTS
OLDER_RUNS = {**{k: DEFAULTS[k] for k in ("world", "evolve", "table", "worlds", "feedback",
                                           "patience", "batch_robots", "onset_jitter",
                                           "elite", *objectives.OPTIONAL_GAIN_GENES)},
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


def settings(given: dict) -> dict:
    """A run's settings: `given` (RUN_OPTIONS names) over DEFAULTS and the search kind's
    SEARCH_DEFAULTS, checked (cli.UserError / TableError: one line)."""
    s = {**DEFAULTS, **given}
    unused = [k for k in ("table", "worlds", "feedback", "onset_jitter") if k in given]
    if s["evolve"] == "gait" and unused:
        names = ", ".join("--" + k.replace("_", "-") for k in unused)
        raise cli.UserError(f"{names}: for --evolve feedback or closed-loop only")
    if s["evolve"] not in ("gait", *SEARCHES):
        raise cli.UserError(f"evolve must be one of gait, {', '.join(SEARCHES)}")
    for flag in objectives.OPTIONAL_GAIN_GENES:
        if s[flag] and s["evolve"] != "closed-loop":
            raise cli.UserError(f"--{flag.replace('_', '-')}: for --evolve closed-loop only")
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
    if not 0 <= s["elite"] < s["population"]:
        raise cli.UserError(f"--elite must be 0 (1 % of the population) or more, and fewer than "
                            f"the population (got {s['elite']})")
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
    if not (math.isfinite(s["onset_jitter"]) and s["onset_jitter"] >= 0):
        raise cli.UserError(f"--onset-jitter must be 0 s or more, got {s['onset_jitter']:g}")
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
            end = world.push_end_s(case.push, k_f, s["onset_jitter"])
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


def new_config(s: dict, backend: str, command: str, devices: int, processes: int = 1) -> dict:
    """config.json of a new run folder: settings, backend, GA, device and provenance."""
    from mjx_cpg import population

    obj = objective_of(s)
    config = {"schema": SCHEMA, "settings": s, "backend": backend,
              "ga": dataclasses.asdict(ga_config(s, obj)),
              "device": population.walk_device(backend),
              "devices": 1 if backend == "mujoco" else devices, "processes": processes,
              "command": command,
              "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
              "commit": provenance.commit(), "versions": provenance.versions()}
    if obj.name in SEARCHES:  # the cases as walked, checked again on --resume
        config["cases"] = list(obj.set.names)
    return config


def reopened_config(folder: RunFolder) -> dict:
    """config.json of a run folder to resume, checked: its settings, its scenario set unchanged,
    and a GPU to go on with where it was walked with MJX-Warp."""
    from mjx_cpg import population

    config = folder.read_config(RUN_OPTIONS, OLDER_RUNS)
    check_settings(config["settings"])
    cases = config.get("cases")
    if cases is not None and cases != list(objective_of(config["settings"]).set.names):
        raise cli.UserError(f"--resume {folder.path}: its scenario set is no longer the one it "
                            "was started with (config.json 'cases'); nothing was changed")
    if config["backend"] == "warp":
        population.resolve_backend("warp")  # refuses where there is no GPU to continue on
    return config


def check_and_render(folder: RunFolder, made: dict[str, tables.ParamTable], s: dict
                     ) -> dict[str, tables.ParamTable]:
    """Walk each evolved entry of each table (campaign.TABLES, by name) once in C MuJoCo for
    the evaluation duration (what `evaluate` measures; a feedback search's entries in closed
    loop with their gains, on flat ground), record the result in the table, and render the
    first `video_seconds` of it (campaign.Summary.video: the median run's walk of a speed in
    `walk_v<speed>.mp4`, the median's in `median-walk_v<speed>.mp4`, ...; another table's, a
    caller's, in `<name>-walk_v<speed>.mp4`). A gait in several tables is walked and rendered
    once. Where the
    median run's gait does not walk in C MuJoCo (a run's MJX fitness need not carry over), the
    next passing runs nearest the median are walked, up to MEDIAN_RUN_TRIES, and the first that
    walks takes its place (`walking_median_run`)."""
    from mjx_cpg import controller, feedback, metrics, robot, rollout, video

    terrain, slope = world_of(s)
    switches = (feedback.Switches.parse(s["feedback"]) if s["evolve"] in SEARCHES
                else feedback.Switches())
    m = robot.load_model(terrain=terrain, imu=switches.needs_imu)
    idx = robot.RobotIndex.resolve(m)
    scenario = rollout.Scenario(duration=s["duration"], terrain=terrain, feedback=switches)
    done = {}  # the checks made, by gait: (result, the walk's qpos)

    def check(e: tables.TableEntry, prefix: str | None) -> dict:
        """The check of `e`, its video rendered under `prefix` (None: none) unless it has one."""
        key = json.dumps([e.speed_cm_s, e.K_f, e.xi, e.genes, e.extra.get("feedback")],
                         sort_keys=True)
        if key not in done:
            ind = controller.Individual.build(e.genes, e.xi, e.K_f, slope_deg=slope,
                                              gains=feedback.entry_gains(e))
            acc, rec = rollout.rollout_mujoco(m, idx, ind, scenario, record=True)
            fit, code, _ = fitness.score(acc, e.speed_cm_s, s["duration"])
            q = metrics.summary(acc, s["duration"])
            done[key] = ({"check_fitness_c_mujoco": float(fit),
                          "check_reason_c_mujoco": fitness.REASONS[int(code)],
                          "check_velocity_cm_s_c_mujoco": q["velocity_cm_s"],
                          "check_fell_c_mujoco": q["fell"]}, rec.qpos)
        out, qpos = done[key]
        if s["video_seconds"] > 0 and prefix is not None and "video" not in out:
            mp4 = f"{prefix}walk_v{e.speed_cm_s:g}.mp4"
            n = int(round(min(s["video_seconds"], s["duration"]) / scenario.control_dt))
            try:
                video.write_video(m, qpos[:n], scenario.control_dt, folder.path / mp4,
                                  slope_deg=slope)
                out["video"] = mp4
            except cli.UserError as err:  # no OpenGL here: the table is what matters
                print(f"note: no video ({err})", file=sys.stderr)
        return out

    made = dict(made)
    if "median-run-table" in made:
        made["median-run-table"] = walking_median_run(folder, made["median-run-table"], s,
                                                      lambda e: check(e, None))
    prefix = {name: TABLES[name].video if name in TABLES else f"{name}-" for name in made}
    return {name: dataclasses.replace(table, entries=tuple(
                dataclasses.replace(e, extra={**e.extra, **check(e, prefix[name])})
                if e.speed_cm_s in s["speed"] else e for e in table.entries))
            for name, table in made.items()}


MEDIAN_RUN_TRIES = 10  # passing runs walked in C MuJoCo, nearest the median first


def walks(check: dict, speed: float) -> bool:
    """A C MuJoCo check the paper would accept: eq. (3) at least 2.4 with both restrictions
    met, the speed within 10 % of the asked."""
    return (check["check_reason_c_mujoco"] == "ok"
            and check["check_fitness_c_mujoco"] >= DEFAULTS["threshold"]
            and abs(check["check_velocity_cm_s_c_mujoco"] - speed) <= 0.1 * speed)


def walking_median_run(folder: RunFolder, table: tables.ParamTable, s: dict, check
                       ) -> tables.ParamTable:
    """The median-run table with each entry whose gait fails `check` (`walks`) replaced by the
    next passing run nearest the median that walks, if one of MEDIAN_RUN_TRIES does."""
    runs = folder.read_lines("runs.jsonl")
    obj = objective_of(s)
    entries = []
    for e in table.entries:
        mine = [r for r in runs if r["speed_cm_s"] == e.speed_cm_s]
        n = sum(r["passed"] for r in mine)
        if e.speed_cm_s in s["speed"] and n > 1 and not walks(check(e), e.speed_cm_s):
            for k in range(1, min(n, MEDIAN_RUN_TRIES)):
                other = table_entry(e.speed_cm_s, mine, s, obj, "median-run", nearest=k)
                if walks(check(other), e.speed_cm_s):
                    e = dataclasses.replace(other, extra={
                        **other.extra, "gait": other.extra["gait"] + f", the {k} nearer "
                        "failing their C MuJoCo check"})
                    break
        entries.append(e)
    return dataclasses.replace(table, entries=tuple(entries))


def summary_text(checked: dict[str, tables.ParamTable], folder: RunFolder, s: dict) -> str:
    """The run's result: per speed, the runs and the C MuJoCo check of each table's gait
    (campaign.TABLES, in its order)."""
    def check(e):
        x = e.extra
        return (f"{x['check_velocity_cm_s_c_mujoco']:5.2f}, {x['check_fitness_c_mujoco']:6.3f} "
                f"({x['check_reason_c_mujoco']})")

    names = [n for n in TABLES if n in checked]
    lines = [f"run folder: {folder.path}",
             "speed (cm/s) | best fitness | passed | runs passed | C MuJoCo check (cm/s, "
             f"fitness): {' | '.join(names)}"]
    median = checked["table"]
    failing, unpassed = [], False
    for v in (v for v in median.speeds if v in s["speed"]):
        e = median.entry(v)
        x = {**e.extra, **e.extra.get("feedback_search", {})}
        lines.append(f"{v:12g} | {x['best_fitness']:12.3f} | {'yes' if x['passed'] else 'NO':6} "
                     f"| {x['runs_passed']:>4}/{x['runs']:<6} | "
                     + " | ".join(f"{check(checked[n].entry(v)):27}" for n in names).rstrip())
        unpassed |= not x["passed"]
        if e.extra["check_reason_c_mujoco"] != "ok" and x["runs_passed"] > 1:
            failing.append(f"{v:g}")
    if unpassed:
        lines.append(f"note: no GA run reached the threshold {s['threshold']:g} for the speeds "
                     "marked NO; their entries are the best run's parameters")
    if failing:
        lines.append(f"note: the median gait of {', '.join(failing)} cm/s fails its check (a "
                     "median of different runs' gaits need not walk)")
    lines.append(f"tables in {folder.path}, with .csv: "
                 + ", ".join(f"{n}.json ({TABLES[n].holds})" for n in names))
    return "\n".join(lines)


def finish(folder: RunFolder, made: dict[str, tables.ParamTable], s: dict
           ) -> dict[str, tables.ParamTable]:
    """The campaign's tables checked in C MuJoCo (check_and_render), written to the folder."""
    checked = check_and_render(folder, made, s)
    for name, table in checked.items():
        write_table(folder, table, name)
    return checked
