"""`python -m mjx_cpg.phase_sweep`: which CPG phase should a push reset the gait to?

The paper leaves the phase-resetting controller's target phase open (section II.E). This sweep
measures it: the same head push at the paper's event (left single support, right foot at its
highest, the first after `--after` s: world.support_event, from the true foot heights as an
experimenter would find it) for each of four azimuths, against every target phase in `--step`
degrees, plus the open loop, all walked in one batched C MuJoCo call with only the reset
controller on (before the push every walk is the same, so the event comes at the same time).
Per azimuth the choice is the middle of the longest run of target phases that survive
(`--survive` s after the push); where none does, the phase whose fall comes latest.

Writes sweep.json (every walk, the event, the choice) and sweep.png (survival time against
target phase, one line per azimuth) into `--out`.
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys

import jax
import jax.numpy as jnp
import numpy as np

from mjx_cpg import cli, feedback
from mjx_cpg.tables import load_table

AZIMUTHS = (0.0, 90.0, 180.0, 270.0)  # front, left, back, right: feedback.PUSH_DIRECTIONS


def choose(phases: np.ndarray, survived: np.ndarray, fall_after: np.ndarray) -> float:
    """The middle of the longest circular run of surviving phases; else the latest fall."""
    if not survived.any():
        return float(phases[int(np.argmax(fall_after))])
    n, best, best_start = len(phases), 0, 0
    for start in range(n):
        length = 0
        while length < n and survived[(start + length) % n]:
            length += 1
        if length > best:
            best, best_start = length, start
    return float(phases[(best_start + (best - 1) // 2) % n])


def sweep(table: str, speed: float, force: float, duration: float, step: float, after: float,
          survive: float, threads: int | None = None) -> dict:
    from mjx_cpg import controller, robot, rollout, world

    entry = load_table(table).entry(speed)
    m = robot.load_model()
    idx = robot.RobotIndex.resolve(m)
    dt = 0.01
    phases = np.arange(0.0, 360.0, step)
    rows = [(az, ph) for az in AZIMUTHS for ph in [*phases, None]]  # None: open loop
    n = len(rows)
    push = jax.vmap(lambda az: world.push(force, duration, az, after, at_support=True))(
        jnp.asarray([az for az, _ in rows], jnp.float32))
    target = np.array([[0.0 if ph is None else ph] * 4 for _, ph in rows], np.float32)
    threshold = np.array([np.inf if ph is None else float(feedback.DEFAULT_GAINS["reset_threshold"])
                          for _, ph in rows], np.float32)
    gains = feedback.gains(reset_phase_deg=target, reset_threshold=threshold)
    inds = controller.Individual.build(np.tile(np.asarray(entry.genes, np.float32), (n, 1)),
                                       entry.xi, entry.K_f, gains=gains, push=push)
    sc = rollout.Scenario(duration=after + world.support_wait_s(entry.K_f) + survive,
                          feedback=feedback.Switches(reset=True))  # a CPG period, then survive
    acc, recs = rollout.walk_mujoco(m, idx, inds, sc, threads=threads, record=True)
    onsets = np.asarray(acc.push_onset)[:, 0]
    if not np.isfinite(onsets).all() or np.ptp(onsets) > 1e-6:
        raise cli.UserError(f"the gait gave no single push instant after {after:g} s (did it "
                            "fall, or not lift its right foot?)")
    t0 = float(onsets[0])
    fall = np.where(np.asarray(acc.fall_time) > t0 + survive, np.inf, np.asarray(acc.fall_time))
    k0 = int(round(t0 / dt))
    walks = []
    for i, (az, ph) in enumerate(rows):
        det = np.flatnonzero(np.asarray(recs.trace.detected[i]))
        walks.append({"azimuth_deg": az, "target_phase_deg": ph,
                      "survived": bool(np.isinf(fall[i])),
                      "fall_after_push_s": None if np.isinf(fall[i]) else float(fall[i] - t0),
                      "detected_after_push_s": float((det[0] - k0) * dt) if len(det) else None,
                      "resets": int(np.asarray(recs.trace.reset[i]).sum())})
    choice = {}
    for az, name in zip(AZIMUTHS, feedback.PUSH_DIRECTIONS):
        mine = [w for w in walks if w["azimuth_deg"] == az and w["target_phase_deg"] is not None]
        ok = np.array([w["survived"] for w in mine])
        after_s = np.array([survive if w["survived"] else w["fall_after_push_s"] for w in mine])
        choice[name] = choose(phases, ok, after_s)
    impulse = float(np.asarray(acc.push_impulse)[0, 0])
    return {"table": table, "speed_cm_s": speed, "force_n": force, "duration_s": duration,
            "profile": "half-sine", "impulse_Ns": impulse, "event_time_s": t0,
            "survive_s": survive, "step_deg": step, "reset_delay_s":
            float(feedback.DEFAULT_GAINS["reset_delay_s"]), "walks": walks,
            "chosen_phase_deg": choice}


def plot(result: dict, path) -> None:
    from mjx_cpg.plots import plt

    fig, ax = plt.subplots(figsize=(7.5, 4))
    for az, name in zip(AZIMUTHS, feedback.PUSH_DIRECTIONS):
        mine = [w for w in result["walks"] if w["azimuth_deg"] == az]
        closed = [w for w in mine if w["target_phase_deg"] is not None]
        x = [w["target_phase_deg"] for w in closed]
        y = [result["survive_s"] if w["survived"] else w["fall_after_push_s"] for w in closed]
        line, = ax.plot(x, y, "o-", ms=3, label=f"push {name} ({az:g} deg)")
        open_loop = [w for w in mine if w["target_phase_deg"] is None][0]
        ax.axhline(result["survive_s"] if open_loop["survived"] else open_loop["fall_after_push_s"],
                   color=line.get_color(), ls=":", lw=0.8)
        ax.axvline(result["chosen_phase_deg"][name], color=line.get_color(), ls="--", lw=0.8)
    ax.set_xlabel("target phase of the reset (deg after the peak of y1)")
    ax.set_ylabel("time standing after the push (s)")
    ax.set_title(f"{result['table']} {result['speed_cm_s']:g} cm/s, {result['force_n']:g} N "
                 f"half-sine {result['duration_s']:g} s on the head ({result['impulse_Ns']:.2f} N s)"
                 "\ndotted: open loop; dashed: chosen phase", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m mjx_cpg.phase_sweep", description=__doc__.split(
        "\n\n")[0])
    p.add_argument("--table", default="paper", help="parameter table (default: paper)")
    p.add_argument("--speed", type=float, default=5.0, help="gait speed in cm/s (default 5)")
    p.add_argument("--force", type=float, default=25.0,
                   help="peak push force, N (default 25: the open loop falls in every direction)")
    p.add_argument("--push-duration", type=float, default=0.1, help="push length, s (0.1)")
    p.add_argument("--step", type=float, default=15.0, help="target-phase step, deg (15)")
    p.add_argument("--after", type=float, default=10.0,
                   help="the push comes at the first paper event after this time, s (10)")
    p.add_argument("--survive", type=float, default=5.0,
                   help="seconds after the push a walk must stay up (5)")
    p.add_argument("--out", metavar="DIR",
                   help="output folder (default runs/phase-sweep-<date>; refused if it exists "
                        "and is not empty)")
    args = p.parse_args(argv)
    for name in ("force", "push_duration", "step", "after", "survive"):
        v = getattr(args, name)
        if not (np.isfinite(v) and v > 0):
            raise cli.UserError(f"--{name.replace('_', '-')} must be positive, got {v:g}")
    if args.step > 90:
        raise cli.UserError("--step must be at most 90 degrees")
    load_table(args.table).entry(args.speed)  # a bad table or speed: before any output
    out = cli.new_folder(args.out or f"runs/phase-sweep-{datetime.datetime.now():%Y%m%d-%H%M%S}")
    print(f"sweeping {int(np.ceil(360 / args.step))} target phases x 4 azimuths in one batch ...",
          file=sys.stderr)
    result = sweep(args.table, args.speed, args.force, args.push_duration, args.step, args.after,
                   args.survive)
    (out / "sweep.json").write_text(json.dumps(result, indent=1) + "\n")
    plot(result, out / "sweep.png")
    for name, phase in result["chosen_phase_deg"].items():
        mine = [w for w in result["walks"] if w["target_phase_deg"] is not None
                and feedback.PUSH_DIRECTIONS[int(w["azimuth_deg"] // 90)] == name]
        ok = [int(w["target_phase_deg"]) for w in mine if w["survived"]]
        print(f"push {name:5}: chosen phase {phase:5.1f} deg; surviving phases {ok or 'none'}")
    print(f"wrote {out / 'sweep.json'} and {out / 'sweep.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(cli.run(main))
