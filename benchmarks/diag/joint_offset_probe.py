"""An oracle reflex against the paper's push from behind: the shipped closed-loop gait walks
the 25 N push from behind at the paper's event (left single support, the right leg swinging)
in C MuJoCo with every controller, and from 50 ms after the push's onset (what detection
takes) for T s, D rad are added to the swing leg's actuator and S rad to the stance leg's
(e.g. RHipPitch and LHipPitch: a step and a hip strategy; RAnklePitch and LAnklePitch: an
ankle strategy). Prints the fall time of each (D, S, T). It patches controller.tick for the
probe (the package has no such controller): a diagnosis, not a feature.

    python benchmarks/diag/joint_offset_probe.py SPEED SWING_ACTUATOR STANCE_ACTUATOR
"""

import argparse
import itertools

import jax.numpy as jnp

import mjx_cpg
from mjx_cpg import controller, robot, rollout

PUSH = "25,0.1,180,support"
OFFSETS_RAD = (-0.4, -0.2, 0.0, 0.2, 0.4)
HOLD_S = (0.2, 0.4)
DETECTION_S = 0.05

p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
p.add_argument("speed", type=float)
p.add_argument("swing", help="actuator of the swinging (right) leg, e.g. RHipPitch")
p.add_argument("stance", help="actuator of the standing (left) leg, e.g. LHipPitch")
args = p.parse_args()
m = robot.load_model()
names = [m.actuator(k).name for k in range(m.nu)]
i_swing, i_stance = names.index(args.swing), names.index(args.stance)
plain_tick = controller.tick
compiled = [getattr(rollout, n) for n in dir(rollout) if hasattr(getattr(rollout, n),
                                                                  "cache_clear")]


def walk() -> dict:
    for f in compiled:  # the batched programs hold the tick they were traced with
        f.cache_clear()
    return mjx_cpg.walk("closed-loop", args.speed, pushes=[PUSH], feedback="all",
                        duration=16.0).result


def outcome(r: dict) -> str:
    return f"fell {r['fall_time_s']:.2f} s" if r["fell"] else "walks on"


own = walk()
onset = own["pushes"][0]["time_s"]
print(f"closed-loop {args.speed:g} cm/s, push {PUSH} at {onset:.3f} s: {outcome(own)}")
for d, s, hold in itertools.product(OFFSETS_RAD, OFFSETS_RAD, HOLD_S):
    if d == 0 and s == 0:
        continue

    def tick(ind, st, sensors, t, idx, sw, dt, ramp_s, d=d, s=s, hold=hold):
        new, ctrl, trace = plain_tick(ind, st, sensors, t, idx, sw, dt, ramp_s)
        on = (t >= onset + DETECTION_S) & (t < onset + DETECTION_S + hold)
        offset = jnp.zeros_like(ctrl).at[i_swing].set(d).at[i_stance].set(s)
        return new, ctrl + jnp.where(on, offset, 0.0), trace

    controller.tick = tick
    try:
        r = walk()
    finally:
        controller.tick = plain_tick
    print(f"  {args.swing} {d:+.1f}, {args.stance} {s:+.1f} rad for {hold} s: {outcome(r)}",
          flush=True)
