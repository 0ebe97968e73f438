"""How well each NAO position servo follows a 1 Hz, 0.2 rad sine (the criterion for kp/kv).

The torso is fixed in the air (free joint removed), every joint holds the `stand` posture, and one
joint at a time is driven with stand + 0.2 sin(2 pi t). After 2 s of settling, the response over
the next 3 s is fitted with a sine at 1 Hz: we report the amplitude ratio and the phase lag.
Prints a markdown table; `--json` prints the rows as JSON (a test uses them).
"""

from __future__ import annotations

import argparse
import json
import pathlib

import mujoco
import numpy as np

HERE = pathlib.Path(__file__).resolve().parent


def fixed_base_model() -> mujoco.MjModel:
    spec = mujoco.MjSpec.from_file(str(HERE / "nao.xml"))
    spec.delete(spec.joint("root"))
    spec.delete(spec.key("stand"))
    return spec.compile()


def track(joint: str, amplitude: float = 0.2, freq: float = 1.0) -> dict:
    stand = mujoco.MjModel.from_xml_path(str(HERE / "nao.xml")).key("stand")
    m = fixed_base_model()
    d = mujoco.MjData(m)
    d.qpos[:] = stand.qpos[7:]
    ctrl0 = stand.ctrl.copy()
    act = next(i for i in range(m.nu) if m.joint(m.actuator_trnid[i, 0]).name == joint
               or (joint == "RHipYawPitch" and m.actuator(i).name == "HipYawPitch"))
    qadr = m.joint(joint).qposadr[0]
    ts, qs = [], []
    while d.time < 5.0:
        d.ctrl[:] = ctrl0
        d.ctrl[act] = ctrl0[act] + amplitude * np.sin(2 * np.pi * freq * d.time)
        mujoco.mj_step(m, d)
        if d.time >= 2.0:
            ts.append(d.time)
            qs.append(d.qpos[qadr] - ctrl0[act])
    t, q = np.asarray(ts), np.asarray(qs)
    basis = np.stack([np.sin(2 * np.pi * freq * t), np.cos(2 * np.pi * freq * t), np.ones_like(t)], 1)
    (s, c, _), *_ = np.linalg.lstsq(basis, q, rcond=None)
    return {"joint": joint, "amplitude_ratio": float(np.hypot(s, c) / amplitude),
            "lag_deg": float(np.degrees(-np.arctan2(c, s)))}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--json", action="store_true", help="print JSON rows instead of a table")
    args = p.parse_args()
    m = fixed_base_model()
    rows = [track(m.joint(j).name) for j in range(m.njnt)]
    if args.json:
        print(json.dumps(rows))
        return
    print("| joint | amplitude ratio | lag (deg) |\n|---|---|---|")
    for r in rows:
        print(f"| {r['joint']} | {r['amplitude_ratio']:.3f} | {r['lag_deg']:.1f} |")


if __name__ == "__main__":
    main()
