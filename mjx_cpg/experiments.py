"""`python -m mjx_cpg.experiments NAME`: the paper's experiments as figures, one command each.

Each experiment writes PNGs and the numbers behind them (CSV or JSON) into
runs/experiments/<name>-<id>/ (or --out); `--list` lists them. Sweeps are one batched walk
(MJX-Warp on an NVIDIA GPU, C MuJoCo on every CPU core elsewhere); `--quick` shortens the walks
for a CPU:
* cpg (Fig. 2): the four CPG outputs over time.
* workspace (Fig. 3): the workspace crossed with feedback and in open loop: torso path over the
  terrain, pitch, a strip of snapshots.
* xi-sweep (Fig. 4): straight-line velocity against xi, 0 to 2.5 in 26 steps, falls marked.
* kf-sweep (Fig. 6): velocity against K_f from 0.5 to 1.2 (the paper's gaits use 0.60-1.00).
* footsteps (Fig. 5): xi changed online from 0.676 to 2.176 halfway through one walk; the
  footprints of the left (blue) and right (red) soles from above, to scale.
* turning (Fig. 7): turning in place (xi = 0) counterclockwise, k5 = 0.5: the torso path and
  footprints from above and the heading over time; the turning rate against k5, both signs.
* push (Figs. 8-11): the paper's head push without, with in open loop and with phase resetting:
  the accelerometer at 500 Hz (2 ms physics steps), the CPG outputs, snapshot strips.
* table-vii (Tables IV and VII): the gaits of a table (an evolve run's table.json) beside the
  paper's, each walked, with its measured speed and fitness.
"""

from __future__ import annotations

import argparse
import csv
import datetime
import json
import pathlib
import secrets
import sys
import time

import numpy as np

from mjx_cpg import cli, markdown, tables

EXPERIMENTS: dict = {}


def experiment(name: str, what: str):
    def register(fn):
        EXPERIMENTS[name] = (fn, what)
        return fn
    return register


class Context:
    """What an experiment is run on: a table gait, a backend, an output folder, a size."""

    def __init__(self, table: str, speed: float, out: pathlib.Path, quick: bool, impl: str):
        self.table, self.speed, self.out, self.quick, self.impl = table, speed, out, quick, impl
        self.entry = tables.load_table(table).entry(speed)

    def say(self, text: str) -> None:
        print(f"  {text}", file=sys.stderr, flush=True)

    def write_json(self, name: str, obj) -> None:
        (self.out / name).write_text(json.dumps(obj, indent=1) + "\n")

    def write_csv(self, name: str, header: str, columns) -> None:
        np.savetxt(self.out / name, np.column_stack(columns), delimiter=",", header=header,
                   comments="", fmt="%.6g")


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def sweep(ctx: Context, xi=None, k_f=None, k5=None, duration: float = 30.0):
    """One batched walk of the entry's gait with xi, K_f or k5 per robot (arrays; the others the
    entry's): metrics.derived of every walk, as numpy."""
    import jax

    from mjx_cpg import api, controller, feedback, metrics, rollout

    n = len(next(a for a in (xi, k_f, k5) if a is not None))
    e = ctx.entry
    genes = np.tile(np.asarray(e.genes, np.float32), (n, 1))
    inds = controller.Individual.build(
        genes, e.xi if xi is None else np.asarray(xi, np.float32),
        e.K_f if k_f is None else np.asarray(k_f, np.float32),
        0.0 if k5 is None else np.asarray(k5, np.float32))
    sw = feedback.Switches(turn=k5 is not None)
    sc = rollout.Scenario(duration=duration, feedback=sw)
    ev = api.evaluator(sc, ctx.impl)  # one per scenario: the xi and K_f sweeps share it
    return jax.tree.map(np.asarray, metrics.derived(ev.evaluate(inds, e.speed_cm_s).metrics,
                                                    duration))


@experiment("cpg", "Fig. 2: the four CPG outputs over time")
def cpg_outputs(ctx: Context) -> dict:
    from mjx_cpg import cpg, plots

    ys = np.asarray(cpg.simulate(ctx.entry.K_f, 10.0, 0.005))
    t = np.arange(len(ys)) * 0.005
    ctx.write_csv("cpg.csv", "t,y1,y2,y3,y4", [t, ys])
    plots.plot_cpg(t, ys, ctx.entry.K_f, ctx.out / "cpg.png")
    return {"K_f": ctx.entry.K_f, "period_s": cpg.PERIOD_KF1 * ctx.entry.K_f,
            "peak": float(ys.max())}


@experiment("xi-sweep", "Fig. 4: straight-line velocity against xi (26 values, one batch)")
def xi_sweep(ctx: Context) -> dict:
    return _speed_curve(ctx, "xi", np.linspace(0.0, 2.5, 26), "xi (stride length)",
                        ctx.entry.xi)


@experiment("kf-sweep", "Fig. 6: velocity against K_f, 0.5 to 1.2 (15 values, one batch)")
def kf_sweep(ctx: Context) -> dict:
    return _speed_curve(ctx, "kf", np.linspace(0.5, 1.2, 15), "K_f (frequency gain)",
                        ctx.entry.K_f)


def _speed_curve(ctx, name, x, label, own) -> dict:
    """Velocity against one gait input (`name`: xi or kf) swept over x in one batched walk."""
    duration = 10.0 if ctx.quick else 30.0
    ctx.say(f"{len(x)} walks of {duration:g} s, one batch ({ctx.impl})")
    q = sweep(ctx, duration=duration, **{"xi" if name == "xi" else "k_f": x})
    v, fell = q["velocity_cm_s"], q["fell"] | q["diverged"]
    ctx.write_csv(f"{name}-sweep.csv", f"{name},velocity_cm_s,fell",
                  [x, v, fell.astype(float)])
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 3.8))
    ax.plot(x[~fell], v[~fell], "o-", ms=4, label="walked")
    ax.plot(x[fell], v[fell], "rx", ms=8, label="fell")
    ax.axvline(own, color="k", lw=0.6, ls=":", label=f"the entry's {own:.3g}")
    ax.set(xlabel=label, ylabel="velocity (cm/s)",
           title=f"{ctx.table} {ctx.speed:g} cm/s gait, {duration:g} s walks ({ctx.impl})")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(ctx.out / f"{name}-sweep.png", dpi=100)
    plt.close(fig)
    return {name: x.tolist(), "velocity_cm_s": v.round(4).tolist(), "fell": fell.tolist(),
            "duration_s": duration}


SWING_CLEARANCE_M = 0.01  # a step: the sole rose this high off the floor while unloaded ...
TOUCHDOWN_N = 10.0  # ... and came down to carry this much again


def footprints(m, qpos: np.ndarray, fsr: np.ndarray, idx) -> list[tuple[str, float, float,
                                                                         float, float]]:
    """(side, t, x, y, yaw) of each step: a sole that swung (unloaded, lifted by
    SWING_CLEARANCE_M) and comes down to carry TOUCHDOWN_N leaves a footprint where its sole
    site is then. A scuff (a touch without a lift) is not a step."""
    import mujoco

    from mjx_cpg import stability

    d = mujoco.MjData(m)
    out, swung = [], [False, False]
    for k in range(len(qpos)):
        d.qpos[:] = qpos[k]
        mujoco.mj_kinematics(m, d)
        loads = stability.foot_loads(fsr[k])
        for side in (0, 1):
            site, load = idx.sole_sites[side], float(loads[side])
            if load < stability.SUPPORT_FORCE_N and d.site_xpos[site, 2] > SWING_CLEARANCE_M:
                swung[side] = True
            elif swung[side] and load > TOUCHDOWN_N:
                x, y = d.site_xpos[site, :2]
                mat = d.site_xmat[site].reshape(3, 3)
                out.append(("LR"[side], k * 0.01, float(x), float(y),
                            float(np.arctan2(mat[1, 0], mat[0, 0]))))
                swung[side] = False
    return out


def draw_feet(ax, prints, idx) -> None:
    """Sole outlines (the contact corners' hull) at each footprint: left blue, right red."""
    from matplotlib.patches import Polygon

    for side, _, x, y, yaw in prints:
        corners = np.asarray(idx.corner_xy[:4] if side == "L" else idx.corner_xy[4:])
        order = [0, 1, 3, 2]  # FL, FR, RR, RL around the sole
        c, s = np.cos(yaw), np.sin(yaw)
        pts = corners[order] @ np.array([[c, s], [-s, c]]) + [x, y]
        ax.add_patch(Polygon(pts, closed=True, fill=False, lw=1,
                             color="tab:blue" if side == "L" else "tab:red"))


def walk_open_loop(ctx: Context, seconds: float, xi_at=None, k5: float = 0.0):
    """One open-loop walk in C MuJoCo driven by the numpy controller (standalone.py), with xi
    changed online by `xi_at(t)`: (qpos per tick, FSRs per tick, model, index)."""
    import mujoco

    from mjx_cpg import robot, standalone

    m = robot.load_model()
    idx = robot.RobotIndex.resolve(m)
    d = robot.stand_data(m, idx)
    e = ctx.entry
    c = standalone.Controller(e.genes, e.xi, e.K_f, k5=k5)
    act = [standalone.JOINTS[j] for j in idx.joint_of_actuator]
    n_sub = int(round(0.01 / m.opt.timestep))
    qpos, fsr = [], []
    for k in range(int(round(seconds / 0.01))):
        target = c.step(xi=None if xi_at is None else xi_at(k * 0.01))
        d.ctrl[:] = [target[j] for j in act]
        mujoco.mj_step(m, d, nstep=n_sub)
        qpos.append(d.qpos.copy())
        fsr.append(d.sensordata[list(idx.fsr_adr)].copy())
    return np.array(qpos), np.array(fsr), m, idx


@experiment("footsteps", "Fig. 5: xi changed online from 0.676 to 2.176; footprints to scale")
def footsteps(ctx: Context) -> dict:
    seconds = 12.0 if ctx.quick else 30.0
    lo, hi = 0.676, 2.176
    switch = seconds / 2
    ctx.say(f"one {seconds:g} s walk, xi {lo} until {switch:g} s, then {hi} (C MuJoCo)")
    qpos, fsr, m, idx = walk_open_loop(ctx, seconds, lambda t: lo if t < switch else hi)
    prints = footprints(m, qpos, fsr, idx)
    ctx.write_csv("footsteps.csv", "side_left,t,x,y,yaw",
                  [[p[0] == "L" for p in prints], *zip(*[p[1:] for p in prints])])
    plt = _plt()
    fig, ax = plt.subplots(figsize=(10, 3.2))
    draw_feet(ax, prints, idx)
    ax.plot(qpos[:, 0], qpos[:, 1], color="0.6", lw=0.8, label="torso")
    first_hi = next((p for p in prints if p[1] >= switch), None)
    if first_hi:
        ax.axvline(first_hi[2], color="k", ls=":", lw=0.8)
        ax.text(first_hi[2], 1.0, f" xi -> {hi}", fontsize=8, va="bottom",
                transform=ax.get_xaxis_transform())
    ax.set(xlabel="x (m)", ylabel="y (m)", aspect="equal",
           title=f"footprints: left blue, right red; xi {lo} then {hi} after {switch:g} s")
    ax.autoscale_view()
    fig.tight_layout()
    fig.savefig(ctx.out / "footsteps.png", dpi=110)
    plt.close(fig)
    before = [p for p in prints if p[1] < switch]
    after = [p for p in prints if p[1] >= switch + 2.0]

    def step_length(ps):  # mean forward advance from one footprint to the next
        x = [p[2] for p in ps]
        return float(np.mean(np.diff(x))) if len(x) > 2 else None

    return {"footprints": len(prints), "sides": "".join(p[0] for p in prints),
            "step_length_m_before": step_length(before), "step_length_m_after": step_length(after)}


@experiment("turning", "Fig. 7: turning in place counterclockwise; turning rate against k5")
def turning_in_place(ctx: Context) -> dict:
    seconds = 10.0 if ctx.quick else 30.0
    k5 = np.array([-1.0, -0.75, -0.5, -0.25, -0.1, 0.0, 0.1, 0.25, 0.5, 0.75, 1.0])
    ctx.say(f"{len(k5)} walks in place of {seconds:g} s, one batch ({ctx.impl})")
    q = sweep(ctx, xi=np.zeros(len(k5)), k5=k5, duration=seconds)
    rate = q["heading_change_deg"] / seconds
    fell = q["fell"] | q["diverged"]
    ctx.write_csv("turning-rate.csv", "k5,deg_per_s,fell", [k5, rate, fell.astype(float)])
    ctx.say(f"one recorded walk in place, k5 0.5, {seconds:g} s (C MuJoCo)")
    qpos, fsr, m, idx = walk_open_loop(ctx, seconds, xi_at=lambda t: 0.0, k5=0.5)
    prints = footprints(m, qpos, fsr, idx)
    yaw = np.unwrap([np.arctan2(2 * (q_[3] * q_[6] + q_[4] * q_[5]),
                                1 - 2 * (q_[5] ** 2 + q_[6] ** 2)) for q_ in qpos])
    t = np.arange(len(qpos)) * 0.01
    ctx.write_csv("turning-walk.csv", "t,x,y,heading_deg", [t, qpos[:, 0], qpos[:, 1],
                                                            np.rad2deg(yaw - yaw[0])])
    plt = _plt()
    fig, ax = plt.subplots(1, 3, figsize=(13, 4))
    draw_feet(ax[0], prints, idx)
    ax[0].plot(qpos[:, 0], qpos[:, 1], color="0.4", lw=0.8)
    ax[0].set(xlabel="x (m)", ylabel="y (m)", aspect="equal",
              title="in place, k5 0.5: torso path, footprints")
    ax[0].autoscale_view()
    ax[1].plot(t, np.rad2deg(yaw - yaw[0]))
    ax[1].set(xlabel="t (s)", ylabel="heading (deg)", title="heading")
    ax[2].plot(k5[~fell], rate[~fell], "o-", ms=4)
    ax[2].plot(k5[fell], rate[fell], "rx", ms=8, label="fell")
    ax[2].set(xlabel="k5", ylabel="turning rate (deg/s)", title="turning rate in place")
    for a in ax[1:]:
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(ctx.out / "turning.png", dpi=100)
    plt.close(fig)
    return {"k5": k5.tolist(), "turning_rate_deg_s": rate.round(3).tolist(),
            "fell": fell.tolist(), "heading_after_walk_deg": float(np.rad2deg(yaw[-1] - yaw[0])),
            "footprints": len(prints), "sides": "".join(p[0] for p in prints)}


def _walk(ctx: Context, duration: float, world_name: str, gains=None):
    """One recorded walk of the entry in C MuJoCo (api.walk) with every controller and these
    gains, or in open loop (gains None): (result, Record, model)."""
    from mjx_cpg import api

    w = api.walk(ctx.table, ctx.speed, world=world_name, duration=duration, gains=gains,
                 feedback="none" if gains is None else "all")
    return w.result, w.record, w.model


def _slug(label: str) -> str:
    """A walk's label as a file name part: 'feedback, searched gains' -> feedback-searched-gains."""
    return "-".join(label.replace(",", " ").split())


def _pitch_deg(qpos: np.ndarray) -> np.ndarray:
    """The torso's pitch (rotation about y, + = leaning forward) from its free-joint quaternion."""
    w, x, y, z = qpos[:, 3:7].T
    return np.degrees(np.arcsin(np.clip(2 * (w * y - z * x), -1, 1)))


@experiment("workspace", "Fig. 3: the workspace crossed with feedback; snapshots, path, pitch")
def workspace(ctx: Context) -> dict:
    """The workspace (flat, a 10-degree ascent, a top, a descent) walked for 60 s (18 s with
    --quick) with every feedback controller and the entry's gains for the workspace (and its
    gains for every other world too, where the workspace has its own), and in open loop: the
    torso path over the terrain's profile, pitch over time, a strip of snapshots of the first."""
    from mjx_cpg import feedback, video, world

    duration = 18.0 if ctx.quick else 60.0
    gains, source = feedback.entry_gains_and_source(ctx.entry, "workspace")
    runs = [("feedback", gains, source)]
    if source.startswith("feedback_worlds."):  # and the gains it has for every other world
        other, other_source = feedback.entry_gains_and_source(ctx.entry)
        runs = [("feedback, workspace gains", gains, source),
                ("feedback, " + ("searched" if other_source == "feedback" else other_source)
                 + " gains", other, other_source)]
    walks = {}
    for label, gains, source in runs + [("open loop", None, None)]:
        ctx.say(f"{label}: {duration:g} s on the workspace (C MuJoCo)")
        result, rec, m = _walk(ctx, duration, "workspace", gains)
        walks[label] = (dict(result, gains_source=source), np.asarray(rec.qpos), m)
    dt = 0.01
    finish = world.WORKSPACE.finish_x
    plt = _plt()
    fig, (ax, bx) = plt.subplots(2, 1, figsize=(8, 6))
    xs = np.linspace(-0.2, finish + 0.3, 300)
    ax.fill_between(xs, np.asarray(world.surface_height("workspace", xs)), -0.05,
                    color="0.85", label="terrain")
    summary = {}
    for label, (result, qpos, _) in walks.items():
        t = np.arange(1, len(qpos) + 1) * dt
        fell = result.get("fall_time_s")
        up = t < (fell if fell is not None else np.inf)
        crossed = world.WORKSPACE.crossed(result["farthest_x_m"])
        beyond = t[up][qpos[up, 0] >= finish]  # the recorded path, for the time it took
        outcome = (f"{label}: " + ("crossed" if crossed else "did not cross")
                   + (f", fell at {fell:.1f} s" if fell is not None else ""))
        ax.plot(qpos[up, 0], qpos[up, 2], lw=1, label=f"torso, {outcome}")
        bx.plot(t[up], _pitch_deg(qpos)[up], lw=0.8, label=outcome)
        summary[label] = {"crossed": crossed, "fell_s": fell,
                          "gains_source": result["gains_source"],
                          "max_sustained_lean_deg": (None if fell is not None else round(
                              result["max_posture_inclination_deg"], 2)),
                          "max_sustained_lean_to_ground_deg": (
                              None if fell is not None
                              else round(result["max_posture_inclination_to_ground_deg"], 2)),
                          "farthest_x_m": round(float(result["farthest_x_m"]), 3),
                          "time_to_cross_s": (round(float(beyond[0]), 2)
                                              if crossed and len(beyond) else None)}
        ctx.write_csv(f"path-{_slug(label)}.csv", "t,x,y,z,pitch_deg",
                      [t, qpos[:, 0], qpos[:, 1], qpos[:, 2], _pitch_deg(qpos)])
    ax.axvline(finish, color="k", ls=":", lw=0.7, label="finish")
    ax.set(xlabel="x (m)", ylabel="height (m)", title=f"{ctx.table} {ctx.speed:g} cm/s gait "
           "on the workspace (C MuJoCo)")
    ax.legend(fontsize=8)
    bx.set(xlabel="time (s)", ylabel="torso pitch (deg, + forward)")
    bx.legend(fontsize=8)
    bx.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(ctx.out / "workspace.png", dpi=100)
    plt.close(fig)
    result, qpos, m = walks[runs[0][0]]
    fell = result.get("fall_time_s") or duration
    times = np.round(np.linspace(0, min(fell, duration), 6), 1)
    video.write_strip(m, qpos, dt, times, ctx.out / "workspace-snapshots.png")
    return {"duration_s": duration, "finish_x_m": finish, "walks": summary,
            "snapshot_times_s": times.tolist()}


PUSH_TIMESTEP_S = 0.002  # physics step of the push walks: accelerometer samples at 500 Hz


def _push_walks(ctx: Context, duration: float, switches, gains, forces):
    """Walks of the entry in C MuJoCo at a 2 ms physics step, one per head-push force (the
    paper's push otherwise), recorded with the accelerometer at every physics step."""
    import jax

    from mjx_cpg import controller, robot, rollout, world

    m = robot.load_model(imu=True)
    m.opt.timestep = PUSH_TIMESTEP_S
    idx = robot.RobotIndex.resolve(m)
    e = ctx.entry
    one_each = world.pushes(*[world.push(**{**world.PAPER_PUSH, "force_n": f}) for f in forces])
    push = jax.tree.map(lambda a: a[:, None], one_each)  # (robots, K = 1)
    inds = controller.Individual.build(np.tile(np.asarray(e.genes, np.float32), (len(forces), 1)),
                                       e.xi, e.K_f, gains=gains, push=push)
    sc = rollout.Scenario(duration=duration, feedback=switches)
    acc, rec = rollout.walk_mujoco(m, idx, inds, sc, record=True, substep_accel=True)
    return acc, rec, m


@experiment("push", "Figs. 8-11: a head push, open loop and with phase resetting")
def push(ctx: Context) -> dict:
    """The paper's push (25 N for 0.1 s from the left, at its gait event after 10 s): the
    accelerometer at 500 Hz without a push, with it in open loop and with phase resetting (the
    gains of a closed-loop table's entry, else the hand-set ones; Fig. 8); the CPG outputs
    without and with the reset (Fig. 9); snapshot strips of both (Figs. 10 and 11); detection
    and reset instants marked."""
    import jax

    from mjx_cpg import feedback, metrics, video, world

    duration = 14.0 if ctx.quick else 20.0  # the snapshots reach 2.5 s past the push (~10.6 s)
    force = 25.0
    ctx.say(f"open loop, without and with the push: {duration:g} s, 2 ms steps (C MuJoCo)")
    acc_o, rec_o, m = _push_walks(ctx, duration, feedback.Switches(), None, (0.0, force))
    ctx.say("phase resetting, with the push")
    closed = "closed_loop_search" in ctx.entry.extra  # gains searched with the gait
    gains = feedback.entry_gains(ctx.entry) if closed else feedback.load_gains(feedback.HAND_SET)
    acc_r, rec_r, _ = _push_walks(ctx, duration, feedback.Switches(reset=True), gains, (force,))
    onset = float(np.asarray(acc_o.push_onset)[1, 0])
    dt = 0.01
    walks = {"no push": (acc_o, rec_o, 0), "push, open loop": (acc_o, rec_o, 1),
             "push, phase resetting": (acc_r, rec_r, 0)}
    lo, hi = onset - 1.0, min(duration, onset + 3.0)
    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True)
    summary, around = {}, {}
    for label, (acc, rec, i) in walks.items():
        a = np.asarray(rec.substep_accel)[i].reshape(-1, 3)
        t = np.arange(len(a)) * PUSH_TIMESTEP_S
        w = (t >= lo) & (t <= hi)
        around[label] = (t[w], a[w])
        for k, ax in enumerate(axes):
            ax.plot(t[w], a[w, k], lw=0.7, label=label)
        q = metrics.summary(jax.tree.map(lambda x: np.asarray(x)[i], acc), duration)
        tr = rec.trace
        det = np.flatnonzero(np.asarray(tr.detected)[i]) * dt
        rst = np.flatnonzero(np.asarray(tr.reset)[i]) * dt
        summary[label] = {"fell": q["fell"], "fall_time_s": q["fall_time_s"],
                          "detected_s": det.round(3).tolist(), "reset_s": rst.round(3).tolist()}
        if label == "push, phase resetting":
            for ax in axes:
                for x in det:
                    ax.axvline(x, color="C2", ls="--", lw=0.8)
                for x in rst:
                    ax.axvline(x, color="C3", ls="-.", lw=0.8)
    upright = np.concatenate([a[t < summary[label]["fall_time_s"]] if summary[label]["fell"]
                              else a for label, (t, a) in around.items()])
    for k, ax in enumerate(axes):
        ax.axvspan(onset, onset + world.PAPER_PUSH["duration_s"], color="0.85")
        ax.set_ylabel(f"accel {'xyz'[k]} (m/s^2)")
        lo_k, hi_k = upright[:, k].min(), upright[:, k].max()
        pad = 0.15 * (hi_k - lo_k)
        ax.set_ylim(lo_k - pad, hi_k + pad)  # the scale of the upright walks
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("time (s); grey: the push, dashed: detection, dash-dot: reset; the "
                        "fallen robot's impacts run off the scale")
    axes[0].set_title(f"{ctx.table} {ctx.speed:g} cm/s gait, {force:g} N head push from the "
                      "left, accelerometer at 500 Hz (C MuJoCo)")
    fig.tight_layout()
    fig.savefig(ctx.out / "push-accelerometer.png", dpi=100)
    plt.close(fig)
    t0, a0 = around["no push"]
    ctx.write_csv("push-accelerometer.csv", "t,ax_none,ay_none,az_none,ax_open,ay_open,az_open,"
                  "ax_reset,ay_reset,az_reset", [t0, a0, around["push, open loop"][1],
                                                 around["push, phase resetting"][1]])
    fig, axes = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    for ax, (label, (acc, rec, i)) in zip(axes, list(walks.items())[1:]):
        y = np.asarray(rec.trace.y)[i]
        t = np.arange(1, len(y) + 1) * dt
        w = (t >= lo) & (t <= hi)
        ax.plot(t[w], y[w], lw=0.9)
        ax.axvspan(onset, onset + world.PAPER_PUSH["duration_s"], color="0.85")
        for x in summary[label]["reset_s"]:
            ax.axvline(x, color="C3", ls="-.", lw=0.8)
        ax.set(ylabel="CPG outputs", title=label)
        ax.legend(["y1", "y2", "y3", "y4"], fontsize=7, ncol=4, loc="upper right")
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(ctx.out / "push-cpg.png", dpi=100)
    plt.close(fig)
    times = np.round(onset + np.array([-0.5, 0.05, 0.5, 1.0, 1.5, 2.5]), 2)  # 0.05: its peak
    for label, name in (("push, open loop", "push-open-loop-snapshots.png"),
                        ("push, phase resetting", "push-reset-snapshots.png")):
        acc, rec, i = walks[label]
        video.write_strip(m, np.asarray(rec.qpos)[i], dt, times, ctx.out / name,
                          push_force=np.asarray(rec.push_force)[i], head_body=m.body("Head").id)
    return {"duration_s": duration, "force_n": force, "push_onset_s": round(onset, 3),
            "timestep_s": PUSH_TIMESTEP_S, "accelerometer_hz": 1 / PUSH_TIMESTEP_S,
            "walks": summary, "snapshot_times_s": times.tolist()}


@experiment("table-vii", "Tables IV and VII: a table's gaits beside the paper's, each walked")
def table_vii(ctx: Context) -> dict:
    """Every gait of --table (an evolve run's table.json) and of the paper's Table VII, walked
    in one batch for 30 s (10 with --quick): measured speed and fitness beside the genes."""
    import jax

    from mjx_cpg import api, controller, fitness, gait, metrics, rollout

    duration = 10.0 if ctx.quick else 30.0
    sets = {"table": tables.load_table(ctx.table).entries, "paper": tables.paper_table().entries}
    entries = [(k, e) for k, es in sets.items() for e in es]
    ctx.say(f"{len(entries)} gaits, {duration:g} s walks, one batch ({ctx.impl})")
    arr = lambda f: np.asarray([f(e) for _, e in entries], np.float32)  # noqa: E731
    inds = controller.Individual.build(arr(lambda e: e.genes), arr(lambda e: e.xi),
                                       arr(lambda e: e.K_f))
    speeds = arr(lambda e: e.speed_cm_s)
    r = api.evaluator(rollout.Scenario(duration=duration), ctx.impl).evaluate(inds, speeds)
    q = jax.tree.map(np.asarray, metrics.derived(r.metrics, duration))
    rows = [{"from": k, "speed_cm_s": e.speed_cm_s, "K_f": e.K_f, "xi": e.xi,
             **dict(zip(gait.GENES, map(float, e.genes))),
             "measured_cm_s": round(float(q["velocity_cm_s"][i]), 3),
             "fell": bool(q["fell"][i]), "fitness": round(float(r.fitness[i]), 3),
             "reason": fitness.REASONS[int(r.reason[i])]} for i, (k, e) in enumerate(entries)]
    cols = ["from", "speed_cm_s", "K_f", "xi", *gait.GENES, "measured_cm_s", "fell", "fitness",
            "reason"]
    with open(ctx.out / "table-vii.csv", "w", newline="") as f:
        w = csv.DictWriter(f, cols)
        w.writeheader()
        w.writerows(rows)
    fmt = lambda x: f"{x:.4f}" if isinstance(x, float) else str(x)  # noqa: E731
    (ctx.out / "table-vii.md").write_text(
        markdown.table(cols, [[fmt(row[c]) for c in cols] for row in rows]) + "\n")
    plt = _plt()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4))
    for k, marker in (("table", "o"), ("paper", "s")):
        sel = [row for row in rows if row["from"] == k]
        v = [row["speed_cm_s"] for row in sel]
        ax.plot(v, [row["measured_cm_s"] for row in sel], marker + "-", label=f"{k}")
        for row in sel:
            if row["fell"]:
                ax.plot(row["speed_cm_s"], row["measured_cm_s"], "rx", ms=10)
        low, high = tables.GENE_LOW, tables.GENE_HIGH
        for row in sel:
            u = (np.asarray([row[g] for g in gait.GENES]) - low) / (high - low)
            bx.plot(range(len(gait.GENES)), u, marker, ls="-" if k == "table" else ":",
                    color=plt.cm.viridis(row["speed_cm_s"] / 10), ms=4, alpha=0.8)
    lim = max(row["speed_cm_s"] for row in rows) + 1
    ax.plot([0, lim], [0, lim], "k:", lw=0.7, label="requested")
    ax.set(xlabel="requested speed (cm/s)", ylabel="measured speed (cm/s)",
           title=f"{duration:g} s walks ({ctx.impl}); x: fell")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    bx.set_xticks(range(len(gait.GENES)), gait.GENES, fontsize=8)
    bx.set(ylabel="gene in Table VI's box (0..1)",
           title="genes: table (solid) and paper (dotted), colour = speed")
    fig.tight_layout()
    fig.savefig(ctx.out / "table-vii.png", dpi=100)
    plt.close(fig)
    return {"rows": rows, "duration_s": duration}


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m mjx_cpg.experiments",
        description="Reproduce one of the paper's experiments as figures and data.",
        epilog="experiments: " + "; ".join(f"{k}: {v[1]}" for k, v in EXPERIMENTS.items()))
    p.add_argument("name", nargs="?", help="the experiment (see --list)")
    p.add_argument("--list", action="store_true", help="list the experiments and exit")
    p.add_argument("--table", default="paper",
                   help="parameter table (.json/.csv, a run folder's table.json, or 'paper', the "
                        "default)")
    p.add_argument("--speed", type=float, default=5.0, help="the table entry (cm/s; default 5)")
    cli.add_backend(p, what="physics for the sweeps")
    p.add_argument("--out", metavar="DIR",
                   help="output folder (default runs/experiments/<name>-<id>; refused if it "
                        "exists and is not empty)")
    p.add_argument("--quick", action="store_true",
                   help="shorter walks, for a 2-core CPU in a few minutes")
    return p


def main(argv: list[str] | None = None) -> int:
    from mjx_cpg import population

    args = parser().parse_args(argv)
    if args.list or not args.name:
        for k, (_, what) in EXPERIMENTS.items():
            print(f"{k:10s} {what}")
        if args.list:
            return 0
        raise cli.UserError("name an experiment (the list above)")
    if args.name not in EXPERIMENTS:
        raise cli.UserError(f"unknown experiment {args.name!r} (one of: "
                            f"{', '.join(EXPERIMENTS)})")
    tables.load_table(args.table).entry(args.speed)
    impl = population.resolve_backend(args.backend)
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    out = cli.new_folder(args.out or f"runs/experiments/{args.name}-{stamp}-"
                                     f"{secrets.token_hex(2)}")
    fn, what = EXPERIMENTS[args.name]
    print(f"{args.name}: {what}", file=sys.stderr, flush=True)
    ctx = Context(args.table, args.speed, out, args.quick, impl)
    t0 = time.perf_counter()
    result = fn(ctx)
    result.update(experiment=args.name, table=args.table, speed_cm_s=args.speed, backend=impl,
                  quick=args.quick, seconds=round(time.perf_counter() - t0, 1),
                  date=datetime.date.today().isoformat(),
                  command=" ".join(["python -m mjx_cpg.experiments",
                                    *(sys.argv[1:] if argv is None else argv)]))
    ctx.write_json("result.json", result)
    print(f"written: {out} ({', '.join(sorted(p.name for p in out.iterdir()))})")
    return 0


if __name__ == "__main__":
    sys.exit(cli.run(main))
