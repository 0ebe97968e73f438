"""How much of the gait cycle a table gait survives a push at: the paper's 25 N, 0.1 s head push
from each of AZIMUTHS at ONSETS instants spread over 2 s after 10 s (more than a CPG period at
every speed), walked in C MuJoCo to 16 s, open loop and with every controller on (the entry's
own gains); with --ablate, also with each controller off in turn (the rest on). A count over
many onsets reads less on the last digits of the gains than the held-out set's 12 random
pushes (benchmarks/diag/gain_jitter.py). Prints survived / walked per azimuth and in all;
--json writes every walk. `cases` gives the sweep to other probes.

    python benchmarks/diag/onset_sweep.py TABLE SPEED [--onsets 16] [--ablate] [--json FILE]
"""

import argparse
import json

import numpy as np

import mjx_cpg
from mjx_cpg.feedback import CONTROLLERS

AZIMUTHS = (0, 45, 90, 135, 180, 225, 270, 315)
WALK_S = 16.0  # each walk's length: 4 s after the last onset


def cases(n_onsets: int = 16) -> tuple[list[str], np.ndarray]:
    """(the sweep's walks as scenario items, azimuth-major; the onsets, s)."""
    onsets = 10.0 + 2.0 * np.arange(n_onsets) / n_onsets
    return [f"push:25,0.1,{az},{t:.3f}" for az in AZIMUTHS for t in onsets], onsets


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("table")
    p.add_argument("speed", type=float)
    p.add_argument("--onsets", type=int, default=16, help="instants in 10..12 s (16)")
    p.add_argument("--ablate", action="store_true",
                   help="also walk with each controller off in turn, the rest on")
    p.add_argument("--json", help="write every walk here")
    args = p.parse_args()
    walks, onsets = cases(args.onsets)
    out = {"table": args.table, "speed_cm_s": args.speed, "azimuths_deg": AZIMUTHS,
           "onsets_s": onsets.round(3).tolist(), "controllers": {}}
    settings = [("open loop", "none"), ("closed loop", "all")]
    if args.ablate:
        settings += [(f"without {c}", ",".join(n for n in CONTROLLERS if n != c))
                     for c in CONTROLLERS]
    for name, fb in settings:
        r = mjx_cpg.walk_many(args.table, args.speed, walks, feedback=fb, backend="mujoco",
                              duration=WALK_S)
        stood = ~np.asarray(r["fell"]).reshape(len(AZIMUTHS), args.onsets)
        out["controllers"][name] = {"stood": stood.tolist(), "fall_time_s": r["fall_time_s"]}
        print(f"{args.table} {args.speed:g} cm/s {name}: {stood.sum()} of {stood.size}; by "
              "azimuth " + " ".join(f"{az}:{n}" for az, n in zip(AZIMUTHS, stood.sum(1))),
              flush=True)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)


if __name__ == "__main__":
    main()
