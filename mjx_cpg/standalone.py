"""The gait controller in numpy alone (no jax, no mujoco): for another simulator or a robot.

    from mjx_cpg.standalone import Controller, load_entry
    c = Controller(**load_entry("table.json", 5.0))      # or Controller(genes, xi, k_f)
    for tick in range(3000):                             # 10 ms each
        angles = c.step()                                # {joint name: rad}, then the CPG steps

Each `step` does what the package's jax controller does in one control tick (controller.tick):
an optional phase reset (the CPG set to a phase of its limit cycle, section II.E), the joint
targets of eq. (3) and Table V from the CPG's current outputs, blended in from the stand pose
over the first `ramp_s`, then one RK4 step of eqs. (1)-(2) with the neurons' inputs f. Feedback
enters as the quantities the paper's controllers modulate: `f` (stepping, II.C.2), `bias1`
(posture, II.C.1), `xi` (stride, II.C.3), `k5` (turning, II.D) and `reset_phase_deg`.

The closed loop, from a robot's raw readings, is `ClosedLoop`: the five controllers of
mjx_cpg/feedback.py, in numpy, with a table entry's gains:

    from mjx_cpg.standalone import ClosedLoop, load_entry
    c = ClosedLoop(**load_entry("table.json", 5.0, gains=True))
    for tick in range(3000):
        angles = c.step(fsr, accel, gyro, corners)   # 8 FSR forces (N), m/s^2, rad/s, and the
                                                     # 8 sole corners in the torso frame (m)

`fsr` in the order L FrontLeft, FrontRight, RearLeft, RearRight, then R; accelerometer and gyro
in the torso frame (x forward, y left, z up); `corners` the FSR positions from the robot's
forward kinematics (only the stride controller reads them).

The paper's constants (Tables II, III, V) live here, and the jax modules (cpg.py, gait.py) take
them from here, so both controllers read one copy. Tested against the jax controller tick by
tick over 30 s (tests/test_standalone.py).
"""

from __future__ import annotations

import functools
import json

import numpy as np

# Table II, row i column j = w_ij, the weight from neuron i onto neuron j (docs/design.md).
WEIGHTS = np.array(
    [[0.0, 0.0, 2.0, 0.5],
     [0.5, 0.0, 0.0, 2.0],
     [2.0, 0.5, 0.0, 0.0],
     [0.0, 2.0, 0.5, 0.0]]
)
# Table III.
TAU_O = 0.2800
TAU_PRIME_O = 0.4977
BETA = 2.5000
U_E = 0.4111
# Period at K_f = 1 (solve_ivp, rtol 1e-10); the period at any K_f is PERIOD_KF1 * K_f.
PERIOD_KF1 = 1.60658
# (u1..u4, v1..v4) at the peak of y1 on the limit cycle (the same for every K_f).
LIMIT_CYCLE_START = np.array(
    [0.18930896, 0.01215549, -0.09228842, 0.08779128,
     0.08627343, 0.02740897, 0.06083217, 0.11491414]
)
CYCLE_SAMPLES = 720  # states tabulated over one period (0.5 degree apart)

GENES = ("a", "b", "c", "d", "e", "f", "bias1", "bias2", "bias3", "bias4")
# The NAO's joints driven by the gait (its actuator names; NAOqi calls the shared hip motor
# LHipYawPitch, see NAOQI_NAMES).
JOINTS = (
    "HeadYaw", "HeadPitch",
    "LShoulderPitch", "LShoulderRoll", "LElbowYaw", "LElbowRoll",
    "RShoulderPitch", "RShoulderRoll", "RElbowYaw", "RElbowRoll",
    "HipYawPitch",
    "LHipRoll", "LHipPitch", "LKneePitch", "LAnklePitch", "LAnkleRoll",
    "RHipRoll", "RHipPitch", "RKneePitch", "RAnklePitch", "RAnkleRoll",
)
NAOQI_NAMES = tuple("LHipYawPitch" if j == "HipYawPitch" else j for j in JOINTS)
# Table V: joints held at constant angles (rad). HipYawPitch is k5 (y1 - y3), 0 for straight walks.
CONSTANT_JOINTS = {
    "HeadPitch": 0.0, "HeadYaw": 0.0,
    "RShoulderRoll": -0.23, "RElbowYaw": 1.61, "RElbowRoll": 0.5,
    "LShoulderRoll": 0.23, "LElbowYaw": -1.61, "LElbowRoll": -0.5,
}
# The `stand` keyframe's joint targets (models/nao.xml), where every walk starts; the gait blends
# in from it (tests/test_standalone.py checks it against the model).
STAND_POSE = {
    "HeadYaw": 0.0, "HeadPitch": 0.0,
    "LShoulderPitch": 1.36787, "LShoulderRoll": 0.23, "LElbowYaw": -1.61, "LElbowRoll": -0.5,
    "RShoulderPitch": 1.36787, "RShoulderRoll": -0.23, "RElbowYaw": 1.61, "RElbowRoll": 0.5,
    "HipYawPitch": 0.0,
    "LHipRoll": 0.0, "LHipPitch": -1.02878, "LKneePitch": 1.47344, "LAnklePitch": -0.62478,
    "LAnkleRoll": 0.0,
    "RHipRoll": 0.0, "RHipPitch": -1.02878, "RKneePitch": 1.47344, "RAnklePitch": -0.62478,
    "RAnkleRoll": 0.0,
}


# The feedback controllers' constants (feedback.py takes them from here; its docstring explains
# them).
CONTROLLERS = ("posture", "stepping", "stride", "turn", "reset")
PUSH_DIRECTIONS = ("front", "left", "back", "right")
ATTITUDE_TAU_S = 1.0
ATTITUDE_START_TAU_S = 0.03
ATTITUDE_SETTLE_S = 0.2
PUSH_TEMPLATE_BINS = 32
PUSH_TEMPLATE_RATE = 0.2
RESET_ARMED_AFTER_S = 4.0
BIAS1_RANGE = (-1.7, 0.5)
POSTURE_TAU_S = 1.0  # the default of the gains' posture_tau_s
GAIN_FIELDS = ("k1", "k2", "theta_ref", "k3", "k4", "kappa_cm", "reset_delay_s",
               "reset_threshold", "reset_cooldown_s", "reset_phase_deg",
               "posture_tau_s", "posture_warmup_s", "posture_hold_s",
               "posture_hold_threshold")  # feedback.Gains's
# Gains a block written before them takes the defaults of: the posture loop's 1 s average from
# the start, no posture hold (its threshold then unused).
OPTIONAL_GAINS = {"posture_tau_s": POSTURE_TAU_S, "posture_warmup_s": 0.0,
                  "posture_hold_s": 0.0, "posture_hold_threshold": 4.0}
GRAVITY = 9.81
SUPPORT_FORCE_N = 1.0  # an FSR corner carrying more is in the support polygon (stability.py)
NO_SUPPORT_MARGIN_M = -0.05  # the margin with no corner loaded


def gains_problem(g: dict) -> str | None:
    """What is wrong with a full set of gains (GAIN_FIELDS) that a controller cannot run with,
    or None: posture_tau_s <= 0 divides by zero in the lean's average, a hold shorter than 0 s
    means nothing."""
    if g["posture_tau_s"] <= 0:
        return f"posture_tau_s must be above 0 s, got {g['posture_tau_s']:g}"
    if g["posture_warmup_s"] < 0:
        return f"posture_warmup_s must be 0 s or more, got {g['posture_warmup_s']:g}"
    if g["posture_hold_s"] < 0:
        return f"posture_hold_s must be 0 s or more, got {g['posture_hold_s']:g}"
    return None


def derivative(x: np.ndarray, k_f: float, f) -> np.ndarray:
    """Eqs. (1)-(2) for the state x = (u1..u4, v1..v4); f: the neurons' inputs (4,)."""
    u, v = x[:4], x[4:]
    y = np.maximum(u, 0.0)
    du = (-u - WEIGHTS.T @ y - BETA * v + U_E + f) / (TAU_O * k_f)
    dv = (-v + y) / (TAU_PRIME_O * k_f)
    return np.concatenate([du, dv])


def rk4_step(x: np.ndarray, dt: float, k_f: float, f=0.0) -> np.ndarray:
    """One classical Runge-Kutta step of length dt (s)."""
    f = np.broadcast_to(np.asarray(f, np.float64), (4,))
    k1 = derivative(x, k_f, f)
    k2 = derivative(x + dt / 2 * k1, k_f, f)
    k3 = derivative(x + dt / 2 * k2, k_f, f)
    k4 = derivative(x + dt * k3, k_f, f)
    return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


@functools.cache
def cycle_table() -> np.ndarray:
    """(CYCLE_SAMPLES + 1, 8) states over one period at K_f = 1 from LIMIT_CYCLE_START, RK4
    with 8 substeps per sample; the last row closes the cycle (= the first)."""
    h = PERIOD_KF1 / CYCLE_SAMPLES / 8
    x, rows = LIMIT_CYCLE_START.astype(np.float64), []
    for k in range(CYCLE_SAMPLES * 8):
        if k % 8 == 0:
            rows.append(x)
        x = rk4_step(x, h, 1.0)
    rows.append(LIMIT_CYCLE_START)
    return np.array(rows)


def state_at_phase(phase_deg: float) -> np.ndarray:
    """The limit-cycle state at a phase (degrees after the peak of y1), any K_f."""
    table = cycle_table()
    x = (float(phase_deg) % 360.0) / 360.0 * CYCLE_SAMPLES
    i = min(int(np.floor(x)), CYCLE_SAMPLES - 1)
    w = x - i
    return (1 - w) * table[i] + w * table[i + 1]


def joint_targets(genes: dict, xi: float, k5: float, y: np.ndarray) -> dict:
    """Eq. (3) and Table V: {joint: angle (rad)} from the CPG outputs y (4,)."""
    a, b, c, d, e, f = (genes[k] for k in "abcdef")
    b1, b2, b3, b4 = (genes[f"bias{k}"] for k in range(1, 5))
    s13, s24 = y[0] - y[2], y[1] - y[3]
    return {
        "RHipPitch": b1 + a * (-xi * s13 + s24), "LHipPitch": b1 + a * (xi * s13 - s24),
        "LKneePitch": b2 + b * s24, "RKneePitch": b2 - b * s24,
        "RAnklePitch": b3 + c * (xi * s13 + s24), "LAnklePitch": b3 + c * (-xi * s13 - s24),
        "RHipRoll": d * s24, "LHipRoll": d * s24,
        "LAnkleRoll": -e * s24, "RAnkleRoll": -e * s24,
        "RShoulderPitch": b4 + f * s13, "LShoulderPitch": b4 - f * s13,
        "HipYawPitch": k5 * s13,
        **CONSTANT_JOINTS,
    }


class Controller:
    """One robot's CPG gait, tick by tick (module docstring). `genes`: a dict of GENES or a
    sequence in that order; xi, k_f: Table IV's (or a table entry's); dt: the control tick (s)."""

    def __init__(self, genes, xi: float, k_f: float, k5: float = 0.0, dt: float = 0.01,
                 ramp_s: float = 1.0, stand: dict | None = None):
        self.genes = (dict(genes) if isinstance(genes, dict)
                      else dict(zip(GENES, map(float, genes))))
        missing = [g for g in GENES if g not in self.genes]
        if missing:
            raise ValueError(f"genes missing: {', '.join(missing)}")
        if not (k_f > 0 and dt > 0 and ramp_s > 0):
            raise ValueError("k_f, dt and ramp_s must be positive")
        self.xi, self.k_f, self.k5, self.dt, self.ramp_s = xi, k_f, k5, dt, ramp_s
        self.stand = dict(STAND_POSE if stand is None else stand)
        self.x = LIMIT_CYCLE_START.astype(np.float64)
        self.tick = 0

    @property
    def y(self) -> np.ndarray:
        """The CPG's outputs now (4,)."""
        return np.maximum(self.x[:4], 0.0)

    @property
    def phase_deg(self) -> float:
        """The CPG's phase read off its state (cpg.phase_deg)."""
        return float(phase_deg(self.x))

    def step(self, f=0.0, bias1: float | None = None, xi: float | None = None,
             k5: float | None = None, reset_phase_deg: float | None = None) -> dict:
        """This tick's joint targets {joint: rad}; then the CPG advances by dt with inputs f. A
        modulated bias1 moves the stand pose's hip pitch alike (controller.tick)."""
        if reset_phase_deg is not None:
            self.x = state_at_phase(reset_phase_deg)
        genes = self.genes if bias1 is None else {**self.genes, "bias1": bias1}
        target = joint_targets(genes, self.xi if xi is None else xi,
                               self.k5 if k5 is None else k5, self.y)
        ramp = min(max(self.tick * self.dt / self.ramp_s, 0.0), 1.0)
        hip = 0.0 if bias1 is None else bias1 - self.genes["bias1"]
        stand = {j: v + (hip if j in ("LHipPitch", "RHipPitch") else 0.0)
                 for j, v in self.stand.items()}
        out = {j: stand[j] + ramp * (target[j] - stand[j]) for j in JOINTS}
        self.x = rk4_step(self.x, self.dt, self.k_f, f)
        self.tick += 1
        return out

    def trajectory(self, seconds: float) -> np.ndarray:
        """Open-loop targets (n, len(JOINTS)), one row per tick over `seconds`."""
        n = int(round(seconds / self.dt))
        return np.array([[row[j] for j in JOINTS] for row in (self.step() for _ in range(n))])


# The feedback's geometry, written once for numpy and jax alike (`xp`: the array module; the jax
# modules pass jax.numpy, as gait.py does for eq. (3)).

def phase_deg(u, xp=np):
    """The phase (degrees after the peak of y1, as state_at_phase's) of a CPG state with
    membrane potentials u (first four entries used): the angle of (u1 - u3, u2 - u4) from the
    limit cycle's start. It turns once a cycle, monotonically on the limit cycle, and still once
    a cycle off it (feedback inputs, a reset): what the push detector's template needs."""
    angle = lambda v: xp.degrees(xp.arctan2(v[1] - v[3], v[0] - v[2]))  # noqa: E731
    return xp.mod(angle(u) - angle(LIMIT_CYCLE_START), 360.0)


def tilt_from_accel(accel, xp=np):
    """(pitch, roll) of the specific force's direction (3,), the attitude of a robot at rest."""
    return (xp.arctan2(-accel[0], xp.sqrt(accel[1] ** 2 + accel[2] ** 2)),
            xp.arctan2(accel[1], accel[2]))


def posture_average_s(tau_s, warmup_s, t, xp=np):
    """The time the posture loop averages the lean over at time t: tau_s (the gains'
    posture_tau_s), or with a warm-up (posture_warmup_s > 0) tau_s * t / warmup_s, at least
    ATTITUDE_START_TAU_S, until it reaches tau_s (feedback's module docstring)."""
    warm = xp.clip(tau_s * t / xp.maximum(warmup_s, 1e-9), ATTITUDE_START_TAU_S, tau_s)
    return xp.where(warmup_s > 0, warm, tau_s)


def levelled(points, pitch, roll, xp=np):
    """Body-frame points (n, 3) turned by the estimated roll and pitch into a frame whose z is
    vertical and whose x is the robot's heading: R_y(pitch) R_x(roll) p, written out term by
    term (a matrix product may round differently with the batch size)."""
    cp, sp, cr, sr = xp.cos(pitch), xp.sin(pitch), xp.cos(roll), xp.sin(roll)
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    return xp.stack([cp * x + sp * sr * y + sp * cr * z, cr * y - sr * z,
                     -sp * x + cp * sr * y + cp * cr * z], -1)


def sagittal_margin_m(points: np.ndarray, fsr: np.ndarray) -> float:
    """mu_X (m): the ZMP's distance to the nearer of the loaded corners' front and back
    extremes in x (stability.sagittal_margin), points (8, 2)."""
    f = np.maximum(fsr, 0.0)
    active = fsr > SUPPORT_FORCE_N
    if not active.any():
        return NO_SUPPORT_MARGIN_M
    c = (f @ points) / max(f.sum(), 1e-9)
    x = points[active, 0]
    return float(min(x.max() - c[0], c[0] - x.min()))


class ClosedLoop:
    """The paper's five feedback controllers around a `Controller`, numpy only: what
    feedback.update does each tick, from the raw readings (module docstring). `gains`: a dict of
    feedback.FIELDS (a table entry's `feedback` block); `controllers`: those that run."""

    def __init__(self, genes, xi: float, k_f: float, gains: dict, k5: float = 0.0,
                 controllers=CONTROLLERS, dt: float = 0.01, ramp_s: float = 1.0,
                 stand: dict | None = None):
        unknown = sorted(set(controllers) - set(CONTROLLERS))
        if unknown:
            raise ValueError(f"unknown controller {', '.join(unknown)}")
        self.cpg = Controller(genes, xi, k_f, k5, dt, ramp_s, stand)
        gains = {**OPTIONAL_GAINS, **gains}
        missing = [k for k in GAIN_FIELDS if k not in gains]
        if missing:
            raise ValueError(f"gains missing: {', '.join(missing)}")
        self.g = {k: (np.asarray(gains[k], float) if k == "reset_phase_deg" else float(gains[k]))
                  for k in GAIN_FIELDS}
        problem = gains_problem(self.g)
        if problem:
            raise ValueError(f"gains: {problem}")
        self.on = set(controllers)
        self.pitch = self.roll = self.stand_pitch = self.slow_pitch = None
        self.template = np.zeros((PUSH_TEMPLATE_BINS, 2))
        self.reset_at, self.reset_target = np.inf, 0.0
        self.quiet_until, self.learn_from, self.resets = RESET_ARMED_AFTER_S, 0.0, 0
        self.hold_until = 0.0
        self.last = {}  # this tick's signals: theta_hat, bias1, xi, f, push_signal, ...

    def _attitude(self, accel, gyro, t) -> float:
        """The complementary filter (feedback.estimate_attitude); returns the gyro's pitch rate."""
        dt = self.cpg.dt
        wx, wy, wz = gyro
        sr, cr = np.sin(self.roll), np.cos(self.roll)
        roll_rate = wx + (wy * sr + wz * cr) * np.tan(self.pitch)
        pitch_rate = wy * cr - wz * sr
        pitch_a, roll_a = tilt_from_accel(accel)
        w = dt / (min(max(t - ATTITUDE_SETTLE_S, ATTITUDE_START_TAU_S), ATTITUDE_TAU_S) + dt)
        self.pitch = (1 - w) * (self.pitch + dt * pitch_rate) + w * pitch_a
        self.roll = (1 - w) * (self.roll + dt * roll_rate) + w * roll_a
        return pitch_rate

    def _template(self, phase: float):
        x = phase % 360.0 / 360.0 * PUSH_TEMPLATE_BINS
        i = int(np.floor(x)) % PUSH_TEMPLATE_BINS
        w = x - np.floor(x)
        bins, wts = (i, (i + 1) % PUSH_TEMPLATE_BINS), (1.0 - w, w)
        return bins, wts, wts[0] * self.template[bins[0]] + wts[1] * self.template[bins[1]]

    def step(self, fsr, accel, gyro, corners=None) -> dict:
        """This tick's joint targets {joint: rad} from one reading; the CPG then advances."""
        g, c, dt = self.g, self.cpg, self.cpg.dt
        fsr, accel, gyro = (np.asarray(a, float) for a in (fsr, accel, gyro))
        t = c.tick * dt
        if self.pitch is None:  # the first reading: the stand pose on flat ground
            self.pitch, self.roll = map(float, tilt_from_accel(accel))
            self.stand_pitch = self.slow_pitch = self.pitch
        pitch_rate = self._attitude(accel, gyro, t)
        tau = float(posture_average_s(g["posture_tau_s"], g["posture_warmup_s"], t))
        self.slow_pitch += dt / (tau + dt) * (self.pitch - self.slow_pitch)
        ramp, ramp_rate = min(max(t / c.ramp_s, 0.0), 1.0), (1.0 / c.ramp_s if t < c.ramp_s
                                                              else 0.0)
        bias1_0 = c.genes["bias1"]
        out = {"theta_hat": self.pitch}
        bias1 = xi = None
        held = t < self.hold_until
        out["posture_held"] = held and "posture" in self.on
        if "posture" in self.on and held:
            bias1 = float(bias1_0)
        elif "posture" in self.on:
            ref = self.stand_pitch + ramp * (g["theta_ref"] - self.stand_pitch)
            rate = ramp_rate * (g["theta_ref"] - self.stand_pitch) - pitch_rate
            bias1 = float(np.clip(bias1_0 + g["k1"] * (ref - self.slow_pitch) + g["k2"] * rate,
                                  *BIAS1_RANGE))
        f_left, f_right = fsr[:4].sum(), fsr[4:].sum()
        if "stride" in self.on:
            pts = levelled(np.asarray(corners, float), self.pitch, self.roll)[:, :2]
            mu = 100.0 * sagittal_margin_m(pts, fsr)
            xi = (float(np.clip(g["k4"] * mu, 0.0, c.xi)) if mu <= g["kappa_cm"] else c.xi)
        f1 = g["k3"] * (f_right - f_left) if "stepping" in self.on else 0.0
        reset = None
        if "reset" in self.on:
            pending = self.reset_at  # a detection waits for no reset (feedback.detect_push)
            if t >= pending - 1e-6:
                reset, self.reset_at = self.reset_target, np.inf
                self.resets += 1
            lin = levelled(accel[None], self.pitch, self.roll)[0] - [0.0, 0.0, GRAVITY]
            bins, wts, expect = self._template(c.phase_deg)
            dev = lin[:2] - expect
            rise = float(np.hypot(*dev))
            detected = bool(rise > g["reset_threshold"] and t >= self.quiet_until
                            and np.isinf(pending))
            jolt = bool(g["posture_hold_s"] > 0 and rise > g["posture_hold_threshold"]
                        and t >= RESET_ARMED_AFTER_S and not held)
            if jolt:
                self.hold_until = t + g["posture_hold_s"]
            if not (detected or held or jolt) and t >= self.learn_from:
                for b, w in zip(bins, wts):
                    self.template[b] += PUSH_TEMPLATE_RATE * w * dev
            if detected:
                sector = int(np.round(np.degrees(np.arctan2(dev[1], dev[0])) / 90.0)) % 4
                self.reset_at = t + g["reset_delay_s"]
                self.reset_target = float(g["reset_phase_deg"][sector])
                self.quiet_until = self.learn_from = t + g["reset_cooldown_s"]
            out.update(push_signal=rise, detected=detected)
        k5 = None if "turn" in self.on else 0.0
        out.update(bias1=bias1_0 if bias1 is None else bias1, xi=c.xi if xi is None else xi,
                   f=f1, reset=reset is not None)
        self.last = out
        return c.step(f=[f1, f1, -f1, -f1], bias1=bias1, xi=xi, k5=k5, reset_phase_deg=reset)


def load_entry(path: str, speed_cm_s: float, gains: bool = False) -> dict:
    """Controller arguments (genes, xi, k_f) of one speed of an mjx_cpg table JSON
    (schema mjx_cpg.table/1), read without the package's other modules; with `gains`, also the
    entry's feedback gains (`gains`, for ClosedLoop; ValueError if it has none)."""
    doc = json.loads(open(path).read())
    for e in doc["speeds"]:
        if abs(float(e["speed_cm_s"]) - speed_cm_s) < 1e-6:
            out = {"genes": {g: float(e[g]) for g in GENES}, "xi": float(e["xi"]),
                   "k_f": float(e["K_f"])}
            if gains:
                if "feedback" not in e:
                    raise ValueError(f"{path}: the {speed_cm_s:g} cm/s entry has no feedback "
                                     "gains")
                out["gains"] = e["feedback"]
            return out
    raise ValueError(f"{path} has no entry for {speed_cm_s:g} cm/s")
