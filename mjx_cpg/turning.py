"""`python -m mjx_cpg.turning TABLE --speed V`: measure and plot a gait's k5-curvature curve
(curvature.py), written to turning.json and turning.png."""

from __future__ import annotations

import argparse
import datetime
import json
import sys

import numpy as np

from mjx_cpg import cli, tables
from mjx_cpg.curvature import measure


def plot(curve: dict, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(9, 3.6))
    k5, kappa, fell = (np.asarray(curve[k]) for k in ("k5", "curvature_per_m", "fell"))
    ax[0].plot(k5, kappa, "o-", ms=4)
    ax[0].plot(k5[fell], kappa[fell], "rx", ms=8, label="fell")
    ax[0].axhline(0, color="k", lw=0.5)
    ax[0].set(xlabel="k5", ylabel="path curvature (1/m, + = counterclockwise)",
              title=f"{curve['speed_cm_s']:g} cm/s gait, {curve['duration_s']:g} s walks")
    if fell.any():
        ax[0].legend()
    ax[1].plot(k5, curve["heading_change_deg"], "o-", ms=4, color="C1")
    ax[1].set(xlabel="k5", ylabel="heading change (deg)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    from mjx_cpg import population

    p = argparse.ArgumentParser(prog="python -m mjx_cpg.turning", description=__doc__.split(
        "\n\n")[0].split(": ", 1)[1])
    cli.add_table_speed(p)
    cli.add_backend(p, default="mujoco")
    p.add_argument("--out", metavar="DIR", help="output folder (default runs/turning-<date>)")
    args = p.parse_args(argv)
    entry = tables.load_table(args.table).entry(args.speed)
    impl = population.resolve_backend(args.backend)
    out = cli.new_folder(args.out or f"runs/turning-{datetime.datetime.now():%Y%m%d-%H%M%S}")
    curve = measure(entry, impl)
    curve.update(table=args.table, date=datetime.date.today().isoformat(),
                 command=" ".join(["python -m mjx_cpg.turning",
                                   *(sys.argv[1:] if argv is None else argv)]))
    (out / "turning.json").write_text(json.dumps(curve, indent=1) + "\n")
    plot(curve, out / "turning.png")
    for k, h, r, f in zip(curve["k5"], curve["heading_change_deg"], curve["radius_m"],
                          curve["fell"]):
        radius = "no turn" if r is None else f"{r:+7.2f} m"
        print(f"k5 {k:+6.2f}: heading {h:+8.1f} deg, radius {radius}{'  fell' if f else ''}")
    print(f"written: {out}/turning.json, turning.png")
    return 0


if __name__ == "__main__":
    sys.exit(cli.run(main))
