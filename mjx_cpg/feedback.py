"""The paper's feedback controllers (section II.C-E), reading only a NAO's own sensors.

Switches (which controllers run) are static, part of the scenario; gains are traced, one set per
robot, so a batch can sweep them. The controller state (the attitude estimate, the walk's
acceleration template, a pending phase reset) travels in the rollout's scan carry.

Conventions: torso frame x forward, y left, z up. Pitch is positive for a forward lean (a
rotation about +y), roll positive for a lean to the right (about +x). On this NAO a larger
HipPitch angle turns the torso backwards against the legs, so the posture loop rights a forward
lean with negative k1, k2 (the paper's formula, its signs left to the robot's conventions).

Attitude estimate (theta_hat, roll_hat): a complementary filter. The gyro's Euler-angle rates are
integrated each tick and blended with the accelerometer's tilt (the direction of the measured
specific force) with time constant ATTITUDE_TAU_S: the gyro carries the fast motion, the
accelerometer removes drift; walking accelerations (about 1 m/s^2) average out over the second.
For the first ATTITUDE_SETTLE_S the time constant is ATTITUDE_START_TAU_S, then it grows with
time to ATTITUDE_TAU_S: the accelerometer of a standing robot is its tilt, so a robot set down
on a slope knows it within 0.2 s, not a few seconds, and the filter slows as the gait ramps in.

Centred on the gait (docs/design.md, "Closed loop"): on flat ground without disturbance every
controller leaves the open-loop walk as it is.
* Posture: theta_ref is the gait's own lean (a table entry's gains carry the one measured from
  its open-loop walk on flat ground, `metrics` "mean_lean"); the proportional term regulates
  the lean averaged over the gains' posture_tau_s (default POSTURE_TAU_S, 1 s; a closed-loop
  search may search it per speed), not the lean of each instant, so the loop corrects a
  lean that lasts (a slope, a push) and leaves the gait's own sway in a stride alone (on the
  raw lean, k1 = -1 made an evolved 5 cm/s gait fall on flat ground); the reference blends
  from the stand pose's lean (the t = 0 reading, on flat ground: rollout.FIRST_READING) into
  theta_ref over the gait's ramp, as the joints do, and the correction acts from the first tick
  on the stand pose's hip pitch too, so a robot standing on a slope leans into it before it
  walks. The average starts at that reading too, so on a slope a full-length average holds
  the loop near the flat-ground lean while the robot tips: with posture_warmup_s > 0 the
  averaging time grows from ATTITUDE_START_TAU_S to posture_tau_s over that time.
* Push detection: the levelled horizontal acceleration is compared with what the gait did at the
  same CPG phase, a template over PUSH_TEMPLATE_BINS phase bins learnt online (least squares,
  rate PUSH_TEMPLATE_RATE a tick), so the walk's own rhythm, a slope or a ramp read near zero
  and a push stands out. The template stops learning from a detection until the cooldown ends.

Beyond the paper, the posture hold (off unless a gains block sets posture_hold_s > 0): for
posture_hold_s after the detector's signal passes posture_hold_threshold (its own threshold, the
reset's unchanged), the posture loop leaves bias1 at the gait's, and the template does not
learn. A ramp and a push both lean the robot; only the push is a jolt, and correcting the lean a
push leaves cost the 7 cm/s gait more pushes than it saved (docs/design.md, "Closed loop"). It
needs the detector, so it acts only with the reset controller on.
"""

from __future__ import annotations

import dataclasses
import json
import math
import pathlib

import jax
import jax.numpy as jnp

from mjx_cpg import cpg, stability, standalone
from mjx_cpg.robot import Sensors
from mjx_cpg.world import world_name

# The constants, one copy shared with the numpy closed loop (standalone.ClosedLoop):
# CONTROLLERS; the complementary filter's ATTITUDE_TAU_S, and ATTITUDE_START_TAU_S until
# ATTITUDE_SETTLE_S (module docstring); the push detector's PUSH_TEMPLATE_BINS phase bins (11.25
# degrees each) learnt at PUSH_TEMPLATE_RATE a tick, no detection before RESET_ARMED_AFTER_S (the
# gait ramps in over 1 s and the template learns over two cycles or more), the sectors
# PUSH_DIRECTIONS of the estimated azimuth; BIAS1_RANGE, Table VI's, inside which the posture
# loop keeps bias1, and POSTURE_TAU_S, the default of the gains' posture_tau_s: the average of
# the lean the posture loop's proportional term regulates (module docstring).
from mjx_cpg.standalone import (ATTITUDE_SETTLE_S, ATTITUDE_START_TAU_S, ATTITUDE_TAU_S,
                                BIAS1_RANGE, CONTROLLERS, GRAVITY, OPTIONAL_GAINS, POSTURE_TAU_S,
                                PUSH_DIRECTIONS, PUSH_TEMPLATE_BINS, PUSH_TEMPLATE_RATE,
                                RESET_ARMED_AFTER_S)

GAINS_SCHEMA = "mjx_cpg.gains/1"


@dataclasses.dataclass(frozen=True)
class Switches:
    """Which controllers run (static: a change recompiles). All off: the open-loop walk."""

    posture: bool = False
    stepping: bool = False
    stride: bool = False
    turn: bool = False
    reset: bool = False

    @classmethod
    def parse(cls, text: str) -> "Switches":
        """'all', 'none' or comma-separated names from CONTROLLERS."""
        text = text.strip().lower()
        if text == "all":
            return cls(**{n: True for n in CONTROLLERS})
        if text in ("none", ""):
            return cls()
        names = [n.strip() for n in text.split(",") if n.strip()]
        unknown = [n for n in names if n not in CONTROLLERS]
        if unknown:
            raise ValueError(f"unknown controller {', '.join(unknown)} (use all, none or a list "
                             f"from {', '.join(CONTROLLERS)})")
        return cls(**{n: True for n in names})

    def names(self) -> tuple[str, ...]:
        return tuple(n for n in CONTROLLERS if getattr(self, n))

    @property
    def needs_imu(self) -> bool:
        return self.posture or self.reset


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Gains:
    """Feedback gains and settings, one set per robot (defaults: see DEFAULT_GAINS)."""

    k1: jax.Array  # posture, proportional: rad of bias1 per rad of pitch error
    k2: jax.Array  # posture, derivative: rad of bias1 per rad/s
    theta_ref: jax.Array  # posture: reference trunk pitch, rad (0 = upright): the gait's lean
    k3: jax.Array  # stepping: neuron input per N of load difference
    k4: jax.Array  # stride: xi per cm of sagittal margin
    kappa_cm: jax.Array  # stride: margin below which the stride shrinks (paper: 3 cm)
    reset_delay_s: jax.Array  # phase resetting: detection -> reset (paper: 40 ms)
    reset_threshold: jax.Array  # m/s^2 of horizontal acceleration off the gait's at that phase
    reset_cooldown_s: jax.Array  # no new detection for this long after one
    reset_phase_deg: jax.Array  # (4,) target phase for a push from the front, left, back, right
    posture_tau_s: jax.Array  # posture: s the lean is averaged over before k1 acts on it
    posture_warmup_s: jax.Array  # posture: s over which the averaging time grows to
    #                              posture_tau_s from the start (0: posture_tau_s from t = 0)
    posture_hold_s: jax.Array  # posture hold: s bias1 stays the gait's after a jolt (0: never)
    posture_hold_threshold: jax.Array  # posture hold: m/s^2 off the template that is a jolt


# Hand-set on the paper's 5 cm/s gait, C MuJoCo, 20 s on flat ground, one controller at a time
# (docs/design.md, "Closed loop"; k1 and k2 with the loop before it was centred on the gait,
# theta_ref 0 on the raw lean: k1 -0.4 lowered the largest sustained lean from 11.4 degrees to
# the stand pose's 10.3, +0.2 raised it to 14.2, the sign check); k3 5e-4 cuts the lateral
# drift from 0.14 to 0.01 m; the stride loop with kappa 3 cm leaves the flat walk as it is. The
# detection threshold sits between the phase-locked signal of walking (with the posture loop: at
# most 2.1 m/s^2 on flat ground, 1.7 on a -5 degree slope, 4.3 on the workspace) and the paper's
# push from any azimuth within 50 ms of its onset (6.6 to 7.5); the target phases are the
# choice of the sweep in docs/data/phase-sweep-paper-v5/ (`python -m mjx_cpg.phase_sweep`).
# theta_ref 0 is upright: a table entry's gains carry its gait's own lean.
DEFAULT_GAINS = {
    "k1": -0.4, "k2": -0.02, "theta_ref": 0.0, "k3": 0.0005, "k4": 0.5, "kappa_cm": 3.0,
    "reset_delay_s": 0.04, "reset_threshold": 5.0, "reset_cooldown_s": 3.0,
    "reset_phase_deg": (15.0, 180.0, 315.0, 180.0), **OPTIONAL_GAINS,
}
FIELDS = tuple(f.name for f in dataclasses.fields(Gains))


def gains(**overrides) -> Gains:
    """Gains from DEFAULT_GAINS with any field overridden (float32 arrays)."""
    unknown = sorted(set(overrides) - set(FIELDS))
    if unknown:
        raise ValueError(f"unknown gain {', '.join(unknown)}")
    values = {**DEFAULT_GAINS, **overrides}
    return Gains(**{k: jnp.asarray(values[k], jnp.float32) for k in FIELDS})


def gains_to_json(g: Gains) -> dict:
    out = {"schema": GAINS_SCHEMA}
    for k in FIELDS:
        v = jnp.asarray(getattr(g, k))
        out[k] = [float(x) for x in v] if v.ndim else float(v)
    return out


def gains_from_json(doc, where: str = "gains") -> Gains:
    """Gains from a JSON object: every field required but OPTIONAL_GAINS (a block written before
    it existed takes its default), numbers only (ValueError otherwise)."""
    if not isinstance(doc, dict):
        raise ValueError(f"{where}: expected a JSON object of gains")
    if "schema" in doc and doc["schema"] != GAINS_SCHEMA:
        raise ValueError(f'{where}: schema {doc["schema"]!r} is not "{GAINS_SCHEMA}"')
    doc = {**OPTIONAL_GAINS, **doc}
    missing = [k for k in FIELDS if k not in doc]
    if missing:
        raise ValueError(f"{where}: missing field(s) {', '.join(missing)}")
    values = {}
    for k in FIELDS:
        v = doc[k]
        n = len(PUSH_DIRECTIONS) if k == "reset_phase_deg" else None
        items = v if n else [v]
        if (n and (not isinstance(v, list) or len(v) != n)) or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                for x in items):
            want = f"a list of {n} numbers" if n else "a number"
            raise ValueError(f"{where}: field {k} must be {want}, got {v!r}")
        values[k] = tuple(float(x) for x in v) if n else float(v)
    problem = standalone.gains_problem(values)
    if problem:
        raise ValueError(f"{where}: field {problem}")
    return gains(**values)


HAND_SET = "hand-set"  # load_gains' name for DEFAULT_GAINS


def load_gains(path) -> Gains:
    """Gains from a JSON file, or the hand-set DEFAULT_GAINS for the name 'hand-set'."""
    if str(path) == HAND_SET:
        return gains()
    p = pathlib.Path(path)
    try:
        doc = json.loads(p.read_text())
    except FileNotFoundError:
        raise ValueError(f"no such gains file: {path}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path}: not valid JSON ({e})") from None
    return gains_from_json(doc, str(path))


def _world_blocks(entry) -> dict:
    """An entry's `feedback_worlds` (gains found for one world, as the paper found its workspace
    gains) keyed by world_name; ValueError if it is not an object of world -> gains block."""
    blocks = entry.extra.get("feedback_worlds", {})
    where = f"table entry {entry.speed_cm_s:g} cm/s feedback_worlds"
    if not isinstance(blocks, dict) or not all(isinstance(b, dict) for b in blocks.values()):
        raise ValueError(f"{where}: expected an object of world name -> gains block")
    try:
        return {world_name(k): b for k, b in blocks.items()}
    except ValueError as e:
        raise ValueError(f"{where}: {e}") from None


def entry_gains_and_source(entry, world: str = "flat") -> tuple[Gains, str]:
    """A parameter table entry's gains for a world and where they come from:
    'feedback_worlds.<world>' (its gains for that world), else 'feedback' (its block, the
    searched gains), else 'hand-set' (the built-in defaults). ValueError for a malformed block."""
    name = world_name(world)
    blocks = _world_blocks(entry)
    if name in blocks:
        source, block = f"feedback_worlds.{name}", blocks[name]
    elif "feedback" in entry.extra:
        source, block = "feedback", entry.extra["feedback"]
    else:
        return gains(), HAND_SET
    return gains_from_json(block, f"table entry {entry.speed_cm_s:g} cm/s {source}"), source


def entry_gains(entry, world: str = "flat") -> Gains:
    """A parameter table entry's gains for a world (entry_gains_and_source says which)."""
    return entry_gains_and_source(entry, world)[0]


def check_entry_gains(entry) -> None:
    """Every gains block of a table entry is whole (ValueError, one line, if not)."""
    for name in ("flat", *_world_blocks(entry)):
        entry_gains(entry, name)


# The genes of the feedback-gains search (`evolve --evolve feedback`) and the box each is searched
# in; reset_cooldown_s keeps its default. The box holds the hand-set gains and the signs that
# right the robot (k1, k2 <= 0, see the module docstring), with room of a few times their size,
# and at its edges each controller switched off in effect (NEUTRAL_GAINS).
GAIN_GENES = (
    ("k1", -1.2, 0.0), ("k2", -0.1, 0.0), ("theta_ref", -0.15, 0.15), ("k3", 0.0, 0.002),
    ("k4", 0.0, 1.5), ("kappa_cm", -1.0, 5.0), ("reset_delay_s", 0.0, 0.1),
    ("reset_threshold", 3.0, 30.0),
    *((f"reset_phase_{d}", 0.0, 360.0) for d in PUSH_DIRECTIONS),
)
GAIN_GENE_NAMES = tuple(name for name, _, _ in GAIN_GENES)
# The gains of the closed-loop search (`evolve --evolve closed-loop`, gait and gains in one
# genome): theta_ref is not searched but measured, the gait's own lean (module docstring); k2
# may take either sign (the derivative acts through the hip servos' lag); the detection
# threshold's box spans the phase-locked signal's range (walking 2-4 m/s^2, the paper's push 5-8
# within 50 ms, docs/design.md) up to the neutral 30 (no push detected).
CLOSED_LOOP_GAIN_GENES = (
    ("k1", -1.5, 0.0), ("k2", -0.1, 0.05), ("k3", 0.0, 0.002), ("k4", 0.0, 1.5),
    ("kappa_cm", -1.0, 5.0), ("reset_delay_s", 0.0, 0.1), ("reset_threshold", 3.0, 30.0),
    *((f"reset_phase_{d}", 0.0, 360.0) for d in PUSH_DIRECTIONS),
)
# The posture loop's averaging time as one more gene of a closed-loop search (`evolve
# --search-posture-tau`): 0.5 s is about a stride at 5 cm/s (shorter, the loop follows the
# gait's own sway), 5 s lets most of a push's lean pass (benchmarks/diag/posture_tau_probe.py).
POSTURE_TAU_GENE = ("posture_tau_s", 0.5, 5.0)
# The posture hold as two more genes (`evolve --search-posture-hold`): up to 3 s (two strides at
# 1 cm/s), the threshold from the walk's own signal (2-4 m/s^2) to above the paper's push (5-8).
POSTURE_HOLD_GENES = (("posture_hold_s", 0.0, 3.0), ("posture_hold_threshold", 3.0, 12.0))
# The posture average's warm-up as a gene (`evolve --search-posture-warmup`): up to 1 s (with
# the 1 s average, 1.25 s and longer made the 7 cm/s entry follow its own sway and lose slopes).
POSTURE_WARMUP_GENE = ("posture_warmup_s", 0.0, 1.0)
# Gains that leave the gait alone: no posture or stepping input, the stride loop only below a
# negative margin (never while a foot carries the ZMP), no push detected short of 30 m/s^2.
NEUTRAL_GAINS = {"k1": 0.0, "k2": 0.0, "k3": 0.0, "kappa_cm": -1.0, "reset_threshold": 30.0}
# A closed-loop search's third seed: posture and phase resetting centred on the gait, the rest
# neutral (objectives.ClosedLoop.first).
CENTRED_SEED_GAINS = {**NEUTRAL_GAINS, "k1": -0.8, "k2": 0.0, "reset_threshold": 5.0}
NEUTRAL_BY_CONTROLLER = {"posture": ("k1", "k2"), "stepping": ("k3",), "stride": ("kappa_cm",),
                         "turn": (), "reset": ("reset_threshold",)}


def neutral_where_off(g: Gains, sw: Switches) -> Gains:
    """The gains with those of the controllers `sw` leaves off set neutral: what a search with
    `sw` found then replays under any switches."""
    off = {k: NEUTRAL_GAINS[k] for n in CONTROLLERS if not getattr(sw, n)
           for k in NEUTRAL_BY_CONTROLLER[n]}
    return dataclasses.replace(g, **{k: jnp.full_like(getattr(g, k), v) for k, v in off.items()})


def gains_from_genes(genes: jax.Array, names: tuple[str, ...] = GAIN_GENE_NAMES) -> Gains:
    """Gains (batch shape of genes[..., 0]) from genes (..., len(names)), gene i being gain
    names[i] (default: the gains search's, GAIN_GENES); fields not searched at their defaults."""
    col = {name: genes[..., i] for i, name in enumerate(names)}
    phases = jnp.stack([col.pop(f"reset_phase_{d}") for d in PUSH_DIRECTIONS], -1)
    batch = genes.shape[:-1]
    fixed = gains()
    values = {k: col[k] if k in col else jnp.broadcast_to(getattr(fixed, k), batch)
              for k in FIELDS if k != "reset_phase_deg"}
    return Gains(**values, reset_phase_deg=phases)


def genes_from_gains(g: Gains, genes: tuple = GAIN_GENES) -> jax.Array:
    """A search's genes (len(genes),) of one set of gains, clipped into its box (`genes`: (name,
    low, high) of each, default GAIN_GENES)."""
    phase = dict(zip(PUSH_DIRECTIONS, jnp.asarray(g.reset_phase_deg) % 360.0))
    values = [phase[n.removeprefix("reset_phase_")] if n.startswith("reset_phase_")
              else getattr(g, n) for n, _, _ in genes]
    low, high = zip(*((lo, hi) for _, lo, hi in genes))
    return jnp.clip(jnp.stack([jnp.asarray(v, jnp.float32) for v in values]),
                    jnp.asarray(low), jnp.asarray(high))


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class State:
    """The controller's memory between ticks (one robot)."""

    pitch: jax.Array  # theta_hat, rad
    roll: jax.Array  # rad
    stand_pitch: jax.Array  # theta_hat at t = 0: the stand pose's lean on flat ground
    slow_pitch: jax.Array  # theta_hat averaged over posture_tau_s: the lean the posture loop sees
    accel_template: jax.Array  # (PUSH_TEMPLATE_BINS, 2) the gait's horizontal acceleration
    #                            by CPG phase (levelled, m/s^2)
    reset_at: jax.Array  # time a pending reset is due (s), +inf if none
    reset_target: jax.Array  # its target phase (deg)
    quiet_until: jax.Array  # no detection before this time (s)
    hold_until: jax.Array  # the posture hold lasts until this time (s)
    learn_from: jax.Array  # the template learns from this time on (s)
    resets: jax.Array  # resets done (int)


def tilt_from_accel(accel: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(pitch, roll) of the specific force's direction, the attitude of a robot at rest."""
    return standalone.tilt_from_accel(accel, jnp)


def init(s: Sensors, g: Gains) -> State:
    dtype = s.fsr.dtype
    if s.accel is None:
        pitch = roll = jnp.zeros((), dtype)
    else:
        pitch, roll = tilt_from_accel(s.accel)
    inf, zero = jnp.asarray(jnp.inf, dtype), jnp.zeros((), dtype)
    return State(pitch=pitch, roll=roll, stand_pitch=pitch, slow_pitch=pitch,
                 accel_template=jnp.zeros((PUSH_TEMPLATE_BINS, 2), dtype), reset_at=inf,
                 reset_target=zero, quiet_until=jnp.asarray(RESET_ARMED_AFTER_S, dtype),
                 hold_until=zero, learn_from=zero, resets=jnp.zeros((), jnp.int32))


def estimate_attitude(st: State, s: Sensors, t, dt: float
                      ) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Complementary filter: gyro Euler rates integrated, pulled towards the accelerometer tilt
    (faster while the robot stands: module docstring). Returns (pitch, roll, the gyro's pitch
    rate)."""
    wx, wy, wz = s.gyro[0], s.gyro[1], s.gyro[2]
    sr, cr = jnp.sin(st.roll), jnp.cos(st.roll)
    roll_rate = wx + (wy * sr + wz * cr) * jnp.tan(st.pitch)
    pitch_rate = wy * cr - wz * sr
    pitch_a, roll_a = tilt_from_accel(s.accel)
    w = dt / (jnp.clip(t - ATTITUDE_SETTLE_S, ATTITUDE_START_TAU_S, ATTITUDE_TAU_S) + dt)
    pitch = (1 - w) * (st.pitch + dt * pitch_rate) + w * pitch_a
    roll = (1 - w) * (st.roll + dt * roll_rate) + w * roll_a
    return pitch, roll, pitch_rate


def posture_reference(st: State, g: Gains, ramp, ramp_rate):
    """The posture loop's reference theta and its rate at a point `ramp` (0..1) of the gait's
    ramp, which moves at `ramp_rate` (1/s): the stand pose's lean blended into the gait's
    (theta_ref), as the joints blend (module docstring)."""
    return st.stand_pitch + ramp * (g.theta_ref - st.stand_pitch), ramp_rate * (
        g.theta_ref - st.stand_pitch)


def posture_average_s(g: Gains, t):
    """The time the posture loop averages the lean over at time t (standalone.posture_average_s:
    posture_tau_s, or growing to it over posture_warmup_s)."""
    return standalone.posture_average_s(g.posture_tau_s, g.posture_warmup_s, t, jnp)


def posture_bias1(bias1_0, g: Gains, error, error_rate):
    """II.C.1: bias1 = bias1_0 + k1 (theta - theta_hat) + k2 d(theta - theta_hat)/dt, in
    Table VI's range."""
    return jnp.clip(bias1_0 + g.k1 * error + g.k2 * error_rate, *BIAS1_RANGE)


def stepping_input(g: Gains, f_left, f_right) -> jax.Array:
    """II.C.2: f1 = f2 = k3 (-F_L + F_R), f3 = f4 = -f1: the neurons' inputs f_i of eq. (1)."""
    f1 = g.k3 * (f_right - f_left)
    return jnp.stack([f1, f1, -f1, -f1])


def levelled(points_body: jax.Array, pitch, roll) -> jax.Array:
    """Body-frame points (n, 3) in the levelled heading frame (standalone.levelled)."""
    return standalone.levelled(points_body, pitch, roll, jnp)


def sagittal_margin_cm(s: Sensors, pitch, roll) -> jax.Array:
    """mu_X: the sagittal ZMP margin from the FSRs at the encoders' corner positions, cm."""
    pts = levelled(s.corners_body, pitch, roll)[:, :2]
    return 100.0 * stability.margins(pts, s.fsr)[1]


def stride_xi(xi_0, g: Gains, mu_x_cm):
    """II.C.3: xi = k4 mu_X when mu_X <= kappa, else xi_0; never negative nor above xi_0 (the
    controller shortens the stride, it does not reverse or lengthen it)."""
    return jnp.where(mu_x_cm <= g.kappa_cm, jnp.clip(g.k4 * mu_x_cm, 0.0, xi_0), xi_0)


def push_direction(deviation: jax.Array) -> tuple[jax.Array, jax.Array]:
    """(azimuth deg in the torso's floor plane, sector index into PUSH_DIRECTIONS) of a
    horizontal acceleration deviation (2,): 0 = forward, 90 = left."""
    az = jnp.rad2deg(jnp.arctan2(deviation[1], deviation[0]))
    sector = jnp.mod(jnp.round(az / 90.0), 4).astype(jnp.int32)
    return az, sector


def linear_acceleration(accel: jax.Array, pitch, roll) -> jax.Array:
    """The IMU's acceleration (3,) in the levelled heading frame: the specific force turned by the
    estimated attitude, gravity removed. Without levelling, a torso that tilts by a degree reads
    0.17 m/s^2 of gravity as sideways acceleration, in the direction opposite to the lean."""
    return levelled(accel[None], pitch, roll)[0] - jnp.asarray([0.0, 0.0, GRAVITY], accel.dtype)


def template_weights(phase_deg) -> tuple[jax.Array, jax.Array]:
    """(bin indices (2,), weights (2,)): linear interpolation between the two template bins
    around a CPG phase (bin k sits at k * 360 / PUSH_TEMPLATE_BINS degrees)."""
    x = jnp.mod(phase_deg, 360.0) / 360.0 * PUSH_TEMPLATE_BINS
    i = jnp.floor(x).astype(jnp.int32) % PUSH_TEMPLATE_BINS
    w = x - jnp.floor(x)
    return jnp.stack([i, (i + 1) % PUSH_TEMPLATE_BINS]), jnp.stack([1 - w, w])


def template_at(template: jax.Array, phase_deg) -> jax.Array:
    """The template's horizontal acceleration (2,) at a phase (elementwise, not a dot: a batch
    of any size rounds it alike)."""
    bins, w = template_weights(phase_deg)
    return w[0] * template[bins[0]] + w[1] * template[bins[1]]


def learn_template(template: jax.Array, phase_deg, horizontal: jax.Array) -> jax.Array:
    """One least-mean-squares step of the template towards this tick's horizontal acceleration
    (2,) at this phase."""
    bins, w = template_weights(phase_deg)
    error = horizontal - template_at(template, phase_deg)
    return template.at[bins].add(PUSH_TEMPLATE_RATE * w[:, None] * error[None, :])


def detect_push(st: State, lin_acc: jax.Array, phase_deg, g: Gains, t):
    """II.E: a push is a horizontal acceleration off the gait's own at this CPG phase (the
    template) by more than reset_threshold. Returns (detected, rise (m/s^2), deviation (2,))."""
    dev = lin_acc[:2] - template_at(st.accel_template, phase_deg)
    rise = jnp.sqrt(dev[0] ** 2 + dev[1] ** 2)
    armed = (t >= st.quiet_until) & jnp.isinf(st.reset_at)
    return (rise > g.reset_threshold) & armed, rise, dev


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Effect:
    """What the controllers do to the gait at one tick (and the signals behind it, for traces)."""

    bias1: jax.Array
    stand_hip_pitch: jax.Array  # the posture correction of the stand pose's hip pitch, rad
    xi: jax.Array
    f: jax.Array  # (4,) neuron inputs
    reset_to: jax.Array | None  # CPG phase to jump to now (deg), or None when no reset is built
    reset_now: jax.Array  # bool
    detected: jax.Array  # bool: a push was detected at this tick
    held: jax.Array  # bool: the posture hold leaves bias1 at the gait's at this tick
    push_signal: jax.Array  # the horizontal acceleration off the gait's at this phase, m/s^2
    mu_x_cm: jax.Array
    f_left: jax.Array
    f_right: jax.Array


def update(sw: Switches, st: State, s: Sensors, g: Gains, bias1_0, xi_0, phase_deg, t,
           ramp, ramp_rate, dt: float):
    """One tick of every enabled controller at CPG phase `phase_deg` and point `ramp` (0..1,
    moving at `ramp_rate` 1/s) of the gait's ramp: (new State, Effect). Disabled controllers
    leave bias1, xi and f as the open loop has them and cost nothing. The posture loop's
    derivative is the reference's rate less the gyro's pitch rate (differencing the estimate
    would kick while the filter settles on a slope)."""
    f_left, f_right = stability.foot_loads(s.fsr)
    zero = jnp.zeros((), s.fsr.dtype)
    pitch, roll, pitch_rate = (estimate_attitude(st, s, t, dt) if s.accel is not None
                               else (st.pitch, st.roll, zero))
    ref, ref_rate = posture_reference(st, g, ramp, ramp_rate)
    slow = st.slow_pitch + dt / (posture_average_s(g, t) + dt) * (pitch - st.slow_pitch)
    error, rate = ref - slow, ref_rate - pitch_rate
    held = t < st.hold_until
    bias1 = (jnp.where(held, bias1_0, posture_bias1(bias1_0, g, error, rate)) if sw.posture
             else bias1_0)
    mu_x = sagittal_margin_cm(s, pitch, roll)
    xi = stride_xi(xi_0, g, mu_x) if sw.stride else xi_0
    f = stepping_input(g, f_left, f_right) if sw.stepping else jnp.zeros(4, s.fsr.dtype)
    new = dataclasses.replace(st, pitch=pitch, roll=roll, slow_pitch=slow)
    detected = reset_now = jnp.asarray(False)
    reset_to, signal = None, zero
    if sw.reset:
        reset_now = t >= st.reset_at - 1e-6  # due at this tick (within float rounding)
        reset_to = st.reset_target
        lin = linear_acceleration(s.accel, pitch, roll)
        detected, signal, dev = detect_push(st, lin, phase_deg, g, t)
        _, sector = push_direction(dev)
        jolt = ((g.posture_hold_s > 0) & (signal > g.posture_hold_threshold)
                & (t >= RESET_ARMED_AFTER_S) & ~held)
        learning = ~detected & ~held & ~jolt & (t >= st.learn_from)
        new = dataclasses.replace(
            new, hold_until=jnp.where(jolt, t + g.posture_hold_s, st.hold_until),
            accel_template=jnp.where(learning, learn_template(st.accel_template, phase_deg,
                                                              lin[:2]), st.accel_template),
            learn_from=jnp.where(detected, t + g.reset_cooldown_s, st.learn_from),
            reset_at=jnp.where(detected, t + g.reset_delay_s,
                               jnp.where(reset_now, jnp.inf, st.reset_at)),
            reset_target=jnp.where(detected, g.reset_phase_deg[sector], st.reset_target),
            quiet_until=jnp.where(detected, t + g.reset_cooldown_s, st.quiet_until),
            resets=st.resets + reset_now.astype(jnp.int32))
    return new, Effect(bias1=bias1, stand_hip_pitch=bias1 - bias1_0, xi=xi, f=f,
                       reset_to=reset_to, reset_now=reset_now, detected=detected,
                       held=held & sw.posture,
                       push_signal=signal, mu_x_cm=mu_x, f_left=f_left, f_right=f_right)


def apply_reset(state: cpg.CPGState, effect: Effect) -> cpg.CPGState:
    """The CPG state after a due phase reset (II.E): the limit-cycle state at the target phase."""
    if effect.reset_to is None:
        return state
    target = cpg.state_at_phase(effect.reset_to)
    return jax.tree.map(lambda a, b: jnp.where(effect.reset_now, b.astype(a.dtype), a),
                        state, target)
