"""`python -m mjx_cpg.robustness TABLE --speed V`: how much the feedback buys, measured.

Compares, for one table gait, the open loop, the hand-set gains (feedback.DEFAULT_GAINS, every
controller on, theta_ref the gait's measured lean), the searched gains (the entry's `feedback`
block, or `--gains FILE`) and, without `--gains`, the gains the entry has for the workspace
(`feedback_worlds`), each on every case:
* slopes: survival for the walk's duration (30 s) on every slope from -20 to +20 degrees in
  1-degree steps;
* pushes: survival against a 0.1 s half-sine head push at the paper's event (left single
  support after 10 s) for four azimuths, forces from 0 in 5 N steps, walked to 30 s;
* the workspace (Fig. 3): crossed within 60 s (`--workspace-duration`), or where it fell;
* `--sets`: the closed-loop search's world set (scenarios.CLOSED_LOOP_ITEMS) and the cases it
  never walks (scenarios.HELD_OUT_ITEMS), the share of each survived, reported apart: a
  robustness that holds only where the search looked is overfitting. `--held-out-seed` draws
  the held-out pushes and bodies afresh (scenarios.held_out_items), for cases no choice made
  while looking at the default draw has seen.
Slopes, pushes and sets of one controller are one batched call (scenarios.py), the workspace
another.
Writes robustness.json (every walk), robustness.png and robustness.md into the output folder.
`--quick` (a CPU in a few minutes): 5-degree and 15 N steps.
"""

from __future__ import annotations

import argparse
import datetime
import json
import pathlib
import secrets
import sys
import time

import numpy as np

from mjx_cpg import cli, feedback, scenarios, tables, world
from mjx_cpg import markdown as md  # this module has its own markdown()

AZIMUTHS = {"front": 0, "left": 90, "back": 180, "right": 270}
SETS = {"both": ("closed-loop", "held-out"), "search": ("closed-loop",), "held-out": ("held-out",),
        "none": ()}  # --sets: scenarios.SETS names walked
PUSH_S = 0.1
WORKSPACE_S = 60.0


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m mjx_cpg.robustness",
        description="Survival on slopes, against head pushes and on the paper's workspace, for "
                    "the open loop, the hand-set feedback gains and the searched ones.")
    cli.add_table_speed(p)
    p.add_argument("--gains", metavar="FILE",
                   help="searched gains (JSON, schema mjx_cpg.gains/1); default: the entry's "
                        "feedback block and its workspace gains, where it has them (none: open "
                        "loop and hand-set only)")
    p.add_argument("--duration", type=float, default=30.0,
                   help="seconds of each slope and push walk (default 30)")
    p.add_argument("--workspace-duration", type=float, default=WORKSPACE_S,
                   help=f"seconds of the workspace walk (default {WORKSPACE_S:g}: the 5 cm/s "
                        "gait crosses it in about 45)")
    p.add_argument("--max-force", type=float, default=100.0,
                   help="largest push peak force, N (default 100; 1 N = 0.064 N s)")
    cli.add_backend(p)
    p.add_argument("--out", metavar="DIR",
                   help="output folder (default runs/robustness-<date>-<id>; refused if it "
                        "exists and is not empty)")
    p.add_argument("--quick", action="store_true",
                   help="CPU-sized: slopes in 5-degree steps, pushes in 15 N steps")
    p.add_argument("--sets", choices=tuple(SETS), default="both",
                   help="world sets walked beside the sweeps: the closed-loop search's "
                        f"({len(scenarios.parse(['closed-loop'], 1))} cases) and the held-out "
                        f"ones ({len(scenarios.parse(['held-out'], 1))} cases, never searched): "
                        "'both' (default), 'search', 'held-out' or 'none'")
    p.add_argument("--held-out-seed", type=int, default=scenarios.HELD_OUT_SEED, metavar="SEED",
                   help="draw the held-out set's pushes and bodies from SEED (default "
                        f"{scenarios.HELD_OUT_SEED}, the set `held-out`); its slopes and slopes "
                        "with a push stay the same")
    return p


def controllers(entry, gains_file: str | None) -> dict:
    """name -> (Switches, Gains): open loop, hand-set, searched if there are such gains (--gains
    or the entry's block) and, without --gains, the entry's workspace gains if it has some."""
    from mjx_cpg import objectives

    on = feedback.Switches.parse("all")
    lean = objectives.measured_lean(tuple(entry.genes), entry.xi, entry.K_f)
    out = {"open loop": (feedback.Switches(), feedback.gains()),
           "hand-set": (on, feedback.gains(theta_ref=lean))}
    try:
        if gains_file:
            out["searched"] = (on, feedback.load_gains(gains_file))
        else:
            g, source = feedback.entry_gains_and_source(entry)
            if source == "feedback":
                out["searched"] = (on, g)
            g, source = feedback.entry_gains_and_source(entry, "workspace")
            if source.startswith("feedback_worlds."):
                out["workspace gains"] = (on, g)
    except ValueError as e:
        raise cli.UserError(f"--gains: {e}" if gains_file else str(e)) from None
    return out


def sweep_items(quick: bool, max_force: float):
    step_deg, step_n = (5, 15.0) if quick else (1, 5.0)
    slopes = list(range(-20, 21, step_deg))
    forces = [float(f) for f in np.arange(0.0, max_force + 1e-9, step_n)]
    items = [f"slope:{s}" for s in slopes]
    items += [f"push:{f:g},{PUSH_S},{az},support" for az in AZIMUTHS.values() for f in forces]
    return slopes, forces, items


def set_items(names, held_out_seed: int = scenarios.HELD_OUT_SEED
              ) -> dict[str, tuple[str, ...]]:
    """scenarios.SETS name -> its items, for the sets walked (the held-out set drawn from
    held_out_seed)."""
    return {name: scenarios.held_out_items(held_out_seed) if name == "held-out"
            else scenarios.SETS[name] for name in names}


def survived_share(walks: dict, start: int, cases: scenarios.ScenarioSet) -> dict:
    """Of the walks from row `start` on, one a case of `cases`: how many stood to the end, in
    all and per group."""
    fell = walks["fell"][start:start + len(cases)]
    groups: dict = {}
    for case, f in zip(cases.cases, fell):
        g = groups.setdefault(case.group, [0, 0])
        g[0] += not f
        g[1] += 1
    return {"survived": sum(not f for f in fell), "cases": len(cases),
            "by_group": {k: {"survived": a, "cases": n} for k, (a, n) in groups.items()},
            "fell_in": [c.name for c, f in zip(cases.cases, fell) if f]}


def summarise(walks: dict, slopes, forces, sets: dict | None = None) -> dict:
    """Per controller: the slopes survived, the contiguous range around 0, per azimuth the
    largest push impulse survived below the first fall, and the share of each world set
    survived (`sets`: name -> items, walked after the sweeps)."""
    n_s = len(slopes)
    fell = walks["fell"]
    slope_ok = [not f for f in fell[:n_s]]

    def reach(sign):
        best = 0
        for s, ok in sorted(((s, ok) for s, ok in zip(slopes, slope_ok) if s * sign >= 0),
                            key=lambda t: abs(t[0])):
            if not ok:
                break
            best = s
        return best

    push = {}
    for k, name in enumerate(AZIMUTHS):
        rows = range(n_s + k * len(forces), n_s + (k + 1) * len(forces))
        survived = None
        for i in rows:
            if fell[i]:
                break
            survived = i
        push[name] = {"largest_survived_force_n": forces[survived - rows[0]] if survived
                      is not None else None,
                      "largest_survived_impulse_Ns": (walks["impulse_Ns"][survived]
                                                      if survived is not None else None),
                      "survived": [not fell[i] for i in rows]}
    start, shares = n_s + len(AZIMUTHS) * len(forces), {}
    for name, items in (sets or {}).items():
        cases = scenarios.parse(items, 1)
        shares[name] = survived_share(walks, start, cases)
        start += len(cases)
    return {"slopes_survived_deg": [s for s, ok in zip(slopes, slope_ok) if ok],
            "steepest_ascent_deg": reach(1), "steepest_descent_deg": reach(-1),
            "pushes": push, "sets": shares}


SET_TITLES = {"closed-loop": "the search's worlds", "held-out": "held out (never searched)"}


def set_title(report: dict, name: str) -> str:
    """A set's title in the report, with the held-out draw's seed where it is not the default."""
    seed = report.get("held_out_seed", scenarios.HELD_OUT_SEED)
    return (f"{SET_TITLES[name][:-1]}, seed {seed})" if name == "held-out"
            and seed != scenarios.HELD_OUT_SEED else SET_TITLES[name])


def set_shares(report: dict) -> dict:
    """The first controller's share of each world set walked (name -> survived_share): the
    sets and groups every controller's report holds."""
    return next(iter(report["controllers"].values()))["summary"]["sets"]


def markdown(report: dict) -> str:
    lines = [f"# Robustness: {report['table']} at {report['speed_cm_s']:g} cm/s",
             "", f"{report['device']}, {report['date']}, backend {report['backend']}; "
             f"walks of {report['duration_s']:g} s, the workspace "
             f"{report['workspace_duration_s']:g} s.", ""]
    rows = []
    for name, r in report["controllers"].items():
        s = r["summary"]
        imp = " / ".join("-" if p["largest_survived_impulse_Ns"] is None
                         else f"{p['largest_survived_impulse_Ns']:.2f}"
                         for p in s["pushes"].values())
        w = r["workspace"]
        ws = "crossed" if w["crossed"] else (f"fell at {w['fall_time_s']:.1f} s, x "
                                             f"{w['farthest_x_m']:.2f} m" if w["fell"]
                                             else f"reached x {w['farthest_x_m']:.2f} m")
        rows.append([name, f"{s['steepest_descent_deg']:+d} .. {s['steepest_ascent_deg']:+d} deg",
                     imp, ws, *(f"{x['survived']} of {x['cases']}" for x in s["sets"].values())])
    sets = list(set_shares(report))
    header = ["controller", "slopes walked for the whole walk (contiguous from 0)",
              "largest survived push impulse at the event, front / left / back / right (N s)",
              "workspace", *(f"{set_title(report, n)}: survived" for n in sets)]
    out = [*lines, md.table(header, rows)]
    for n in sets:
        groups = list(set_shares(report)[n]["by_group"])
        out += ["", f"{set_title(report, n)}, survived by group:", "", md.table(
            ["controller", *groups],
            [[name, *(f"{g['survived']}/{g['cases']}" for g in
                      (r["summary"]["sets"][n]["by_group"][k] for k in groups))]
             for name, r in report["controllers"].items()])]
    return "\n".join(out) + "\n"


def plot(report: dict, slopes, forces, path) -> None:
    """Time standing against slope; survival against push impulse per azimuth; the workspace;
    and, for each world set walked, the share survived by group."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sets = list(set_shares(report))
    fig = plt.figure(figsize=(13, 9.6 if sets else 6.4))
    grid = fig.add_gridspec(3 if sets else 2, 4)
    ax_slope, ax_ws = fig.add_subplot(grid[0, :3]), fig.add_subplot(grid[0, 3])
    ax_push = [fig.add_subplot(grid[1, j]) for j in range(len(AZIMUTHS))]
    n_s, names = len(slopes), list(report["controllers"])
    for k, (name, r) in enumerate(report["controllers"].items()):
        w = r["walks"]
        up = [report["duration_s"] if x is None else x for x in w["fall_time_s"][:n_s]]
        ax_slope.plot(slopes, up, "o-", ms=3, color=f"C{k}", label=name)
        for j, ax in enumerate(ax_push):
            rows = slice(n_s + j * len(forces), n_s + (j + 1) * len(forces))
            ok = 1.0 - np.asarray(w["fell"][rows], float)
            ax.step(w["impulse_Ns"][rows], ok + 0.03 * k, where="post", color=f"C{k}",
                    label=name)
        ws = r["workspace"]
        ax_ws.bar(k, ws["farthest_x_m"], color=f"C{k}")
        ax_ws.text(k, ws["farthest_x_m"], "crossed" if ws["crossed"] else "fell"
                   if ws["fell"] else "up", ha="center", va="bottom", fontsize=8)
    ax_slope.set(xlabel="slope (deg, + = ascent)", ylabel="time standing (s)",
                 title=f"slopes: {report['duration_s']:g} s walks")
    ax_slope.legend(fontsize=8)
    for ax, (az, deg) in zip(ax_push, AZIMUTHS.items()):
        ax.set(xlabel="push impulse (N s)", yticks=[0, 1], yticklabels=["fell", "up"],
               title=f"push from the {az} ({deg} deg)", ylim=(-0.2, 1.3))
    ax_ws.axhline(world.WORKSPACE.finish_x, color="k", lw=0.8, ls=":")
    ax_ws.set(xticks=range(len(names)), xticklabels=names, ylabel="farthest x (m)",
              title="workspace (dotted: finish)")
    ax_ws.tick_params(axis="x", labelsize=7)
    for j, n in enumerate(sets):
        ax = fig.add_subplot(grid[2, 2 * j:2 * j + 2])
        plot_set(ax, report, n)
    fig.suptitle(f"{report['table']}, {report['speed_cm_s']:g} cm/s, {report['backend']}",
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def plot_set(ax, report: dict, name: str) -> None:
    """Bars: the share of a world set's cases each controller survived, per group and in all,
    each bar labelled survived/cases."""
    rows = {c: r["summary"]["sets"][name] for c, r in report["controllers"].items()}
    groups = [*set_shares(report)[name]["by_group"], "all"]
    width = 0.8 / len(rows)
    for k, (c, share) in enumerate(rows.items()):
        counts = [share["by_group"][g] if g != "all" else share for g in groups]
        x = np.arange(len(groups)) + (k - (len(rows) - 1) / 2) * width
        ax.bar(x, [n["survived"] / n["cases"] for n in counts], width, color=f"C{k}", label=c)
        for at, n in zip(x, counts):
            ax.text(at, n["survived"] / n["cases"], f"{n['survived']}/{n['cases']}",
                    ha="center", va="bottom", fontsize=6)
    ax.set(xticks=range(len(groups)), xticklabels=groups, ylim=(0, 1.3),
           ylabel="share survived", title=set_title(report, name))
    ax.legend(fontsize=7, loc="upper center", ncol=len(rows))


def out_folder(out: str | None) -> pathlib.Path:
    if out is None:
        stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
        out = pathlib.Path("runs") / f"robustness-{stamp}-{secrets.token_hex(3)}"
    return cli.new_folder(out)


def main(argv: list[str] | None = None) -> int:
    from mjx_cpg import api, population

    args = parser().parse_args(argv)
    entry = tables.load_table(args.table).entry(args.speed)
    ctrl = controllers(entry, args.gains)
    least = 10.0 + world.support_wait_s(entry.K_f)  # the latest push, at the event after 10 s
    if not (np.isfinite(args.duration) and args.duration > least):
        raise cli.UserError(f"--duration must leave time after the push at the event after 10 s "
                            f"(more than {least:.2f} s for this gait)")
    if not (np.isfinite(args.workspace_duration) and args.workspace_duration > 0):
        raise cli.UserError("--workspace-duration must be a positive number of seconds")
    if not (np.isfinite(args.max_force) and args.max_force >= 0):
        raise cli.UserError("--max-force must be 0 N or more")
    impl = population.resolve_backend(args.backend)
    slopes, forces, items = sweep_items(args.quick, args.max_force)
    try:
        sets = set_items(SETS[args.sets], args.held_out_seed)
    except ValueError as e:
        raise cli.UserError(f"--held-out-seed: {e}") from None
    for name, set_ in sets.items():  # a push that never came would count as survived
        late = max(world.push_end_s(c.push, entry.K_f) for c in scenarios.parse(set_, 1).cases)
        if late >= args.duration:
            raise cli.UserError(f"--duration {args.duration:g} s ends before the last push of "
                                f"the {name} set ({late:.2f} s); give more or --sets none")
    items = [*items, *(i for set_ in sets.values() for i in set_)]
    path = out_folder(args.out)
    report = {"schema": "mjx_cpg.robustness/1", "table": args.table, "speed_cm_s": args.speed,
              "K_f": entry.K_f, "xi": entry.xi, "backend": impl,
              "device": population.walk_device(impl),
              "date": datetime.date.today().isoformat(), "duration_s": args.duration,
              "workspace_duration_s": args.workspace_duration,
              "slopes_deg": slopes, "push_forces_n": forces, "push_duration_s": PUSH_S,
              "azimuths_deg": AZIMUTHS, "sets": {k: list(v) for k, v in sets.items()},
              "held_out_seed": args.held_out_seed,
              "command": " ".join(
                  ["python -m mjx_cpg.robustness", *(sys.argv[1:] if argv is None else argv)]),
              "controllers": {}}
    for name, (switches, gains) in ctrl.items():
        t0 = time.perf_counter()
        print(f"{name}: {len(items)} slope, push and set walks ...", file=sys.stderr, flush=True)
        walks = api.walk_many(entry, None, items, feedback=switches, gains=gains,
                              duration=args.duration, backend=impl)
        print(f"{name}: the workspace ...", file=sys.stderr, flush=True)
        ws = api.walk_many(entry, None, ["workspace"], feedback=switches, gains=gains,
                           duration=args.workspace_duration, backend=impl)
        crossed = world.WORKSPACE.crossed(ws["farthest_x_m"][0])
        report["controllers"][name] = {
            "switches": list(switches.names()), "gains": feedback.gains_to_json(gains),
            "walks": walks, "summary": summarise(walks, slopes, forces, sets),
            "workspace": {"fell": ws["fell"][0], "fall_time_s": ws["fall_time_s"][0],
                          "farthest_x_m": ws["farthest_x_m"][0], "crossed": bool(crossed)},
            "seconds": time.perf_counter() - t0}
        (path / "robustness.json").write_text(json.dumps(report, indent=1) + "\n")  # as it goes
    plot(report, slopes, forces, path / "robustness.png")
    (path / "robustness.md").write_text(markdown(report))
    print(markdown(report))
    print(f"written: {path}/robustness.json, robustness.png, robustness.md")
    return 0


if __name__ == "__main__":
    sys.exit(cli.run(main))
