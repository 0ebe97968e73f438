"""Figures: the CPG outputs (the paper's Fig. 2), a walk's torso path, fitness over generations,
benchmark throughput against population."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_cpg(t: np.ndarray, ys: np.ndarray, k_f: float, path) -> None:
    """Four stacked panels, one per neuron output, like Fig. 2."""
    fig, axes = plt.subplots(4, 1, sharex=True, figsize=(8, 6))
    for i, ax in enumerate(axes):
        ax.plot(t, ys[:, i], lw=1.2, color=f"C{i}")
        ax.set_ylabel(f"$y_{i + 1}$")
        ax.grid(alpha=0.3)
    axes[0].set_title(f"4-neuron Matsuoka CPG, open loop, $K_f$ = {k_f:g}")
    axes[-1].set_xlabel("t (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_walk(t: np.ndarray, torso_xy: np.ndarray, speed_cm_s: float, path, trace=None,
              columns=()) -> None:
    """Torso path from above and forward distance against the requested speed's line; with a
    controller trace (rows of `columns`), its signals below: pitch estimate, foot loads, sagittal
    margin, accelerometer, modulated xi and bias1, push detections and phase resets."""
    rows = 1 if trace is None else 4
    fig = plt.figure(figsize=(11, 3.6 * rows))
    ax1, ax2 = fig.add_subplot(rows, 2, 1), fig.add_subplot(rows, 2, 2)
    ax1.plot(torso_xy[:, 0], torso_xy[:, 1])
    ax1.set_xlabel("x (m)")
    ax1.set_ylabel("y (m)")
    ax1.set_aspect("equal", adjustable="datalim")
    ax1.set_title("torso path (top view)")
    ax2.plot(t, torso_xy[:, 0] - torso_xy[0, 0], label="measured")
    ax2.plot(t, speed_cm_s / 100 * t, "--", label=f"{speed_cm_s:g} cm/s")
    ax2.set_xlabel("t (s)")
    ax2.set_ylabel("forward distance (m)")
    ax2.legend()
    axes = [ax1, ax2]
    if trace is not None:
        col = {name: trace[:, i] for i, name in enumerate(columns)}
        tt = col["t"]
        panels = [
            ("trunk pitch estimate (deg)", [("theta_hat", np.rad2deg(col["theta_hat"]))]),
            ("foot loads (N)", [("F_L", col["F_L"]), ("F_R", col["F_R"])]),
            ("sagittal ZMP margin mu_X (cm)", [("mu_X", col["mu_X_cm"])]),
            ("accelerometer (m/s^2)", [(f"a_{c}", col[f"accel_{c}"]) for c in "xyz"]),
            ("modulated xi and bias1", [("xi", col["xi"]), ("bias1", col["bias1"])]),
            ("CPG outputs", [(f"y{i}", col[f"y{i}"]) for i in range(1, 5)]),
        ]
        for k, (title, lines) in enumerate(panels):
            ax = fig.add_subplot(rows, 2, 3 + k, sharex=axes[2] if k else None)
            for name, y in lines:
                ax.plot(tt, y, lw=0.8, label=name)
            for name, style in (("push_detected", "r--"), ("reset", "k:")):
                for x in tt[col[name] > 0.5]:
                    ax.axvline(x, color=style[0], ls=style[1:], lw=0.8)
            if "posture_held" in col:  # traces written before the posture hold have none
                ax.fill_between(tt, 0, 1, where=col["posture_held"] > 0.5, color="g", alpha=0.15,
                                lw=0, transform=ax.get_xaxis_transform())
            ax.set_title(title, fontsize=9)
            ax.legend(fontsize=7, loc="upper right")
            axes.append(ax)
        axes[-1].set_xlabel("t (s)  (red dashes: push detected; black dots: phase reset; "
                            "green: posture hold)", fontsize=8)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_fitness(log: list[dict], threshold: float, path, best_possible: float) -> None:
    """Best, median and mean fitness per generation, one panel per speed, one line style per GA
    run (evolve's log.jsonl records), with the acceptance threshold; best_possible: the
    objective's highest score (eq. (3): 3). Under onset jitter (records with push_onsets_s),
    where each generation's best is one draw's, also the best genome's mean over its walks
    (best_so_far: what the table carries)."""
    speeds = sorted({r["speed_cm_s"] for r in log})
    if not speeds:
        return
    fig, axes = plt.subplots(1, len(speeds), figsize=(4.5 * len(speeds), 3.6), squeeze=False,
                             sharey=True)
    for ax, v in zip(axes[0], speeds):
        for rep in sorted({r["repeat"] for r in log if r["speed_cm_s"] == v}):
            rs = sorted((r for r in log if r["speed_cm_s"] == v and r["repeat"] == rep),
                        key=lambda r: r["generation"])
            g = [r["generation"] for r in rs]
            first = rep == 0
            ax.plot(g, [r["best"] for r in rs], "o-", color="C0", label="best" if first else None)
            ax.plot(g, [r["median"] for r in rs], "s--", color="C1", ms=3,
                    label="median" if first else None)
            ax.plot(g, [r["mean"] for r in rs], ":", color="C2", label="mean" if first else None)
            if "push_onsets_s" in rs[0]:
                ax.plot(g, [r["best_so_far"] for r in rs], "-", color="C3", lw=2.5, alpha=0.6,
                        label="best genome, mean of its walks" if first else None)
        ax.axhline(threshold, color="k", lw=0.8, ls="--", label=f"threshold {threshold:g}")
        ax.set_title(f"{v:g} cm/s")
        ax.set_xlabel("generation")
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel(f"fitness (max {best_possible:g})")
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_throughput(rows: list[dict], title: str, path) -> None:
    """Robot-seconds per second against population (log x), one line per backend, device count
    and walk duration (benchmarks/throughput.py rows): where a GPU saturates, its line flattens."""
    fig, ax = plt.subplots(figsize=(7, 4.2))
    key = lambda r: (r["backend"], r.get("devices") or 0, r["duration_s"])  # noqa: E731
    for backend, n, duration in sorted({key(r) for r in rows}):
        rs = sorted((r for r in rows if key(r) == (backend, n, duration)),
                    key=lambda r: r["population"])
        devices = f", {n} device{'s' if n > 1 else ''}" if n else ""
        ax.plot([r["population"] for r in rs], [r["robot_seconds_per_second"] for r in rs],
                "o-", label=f"{backend}{devices}, {duration:g} s walks")
    ax.set_xscale("log")
    ax.set_xlabel("population (robots)")
    ax.set_ylabel("robot-seconds simulated per second")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
