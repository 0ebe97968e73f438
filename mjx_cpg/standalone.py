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
(posture, II.C.1), `xi` (stride, II.C.3), `k5` (turning, II.D) and `reset_phase_deg`; whoever
runs the controller computes them from its own sensors (mjx_cpg/feedback.py shows how).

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

    def step(self, f=0.0, bias1: float | None = None, xi: float | None = None,
             k5: float | None = None, reset_phase_deg: float | None = None) -> dict:
        """This tick's joint targets {joint: rad}; then the CPG advances by dt with inputs f."""
        if reset_phase_deg is not None:
            self.x = state_at_phase(reset_phase_deg)
        genes = self.genes if bias1 is None else {**self.genes, "bias1": bias1}
        target = joint_targets(genes, self.xi if xi is None else xi,
                               self.k5 if k5 is None else k5, self.y)
        ramp = min(max(self.tick * self.dt / self.ramp_s, 0.0), 1.0)
        out = {j: self.stand[j] + ramp * (target[j] - self.stand[j]) for j in JOINTS}
        self.x = rk4_step(self.x, self.dt, self.k_f, f)
        self.tick += 1
        return out

    def trajectory(self, seconds: float) -> np.ndarray:
        """Open-loop targets (n, len(JOINTS)), one row per tick over `seconds`."""
        n = int(round(seconds / self.dt))
        return np.array([[row[j] for j in JOINTS] for row in (self.step() for _ in range(n))])


def load_entry(path: str, speed_cm_s: float) -> dict:
    """Controller arguments (genes, xi, k_f) of one speed of an mjx_cpg table JSON
    (schema mjx_cpg.table/1), read without the package's other modules."""
    doc = json.loads(open(path).read())
    for e in doc["speeds"]:
        if abs(float(e["speed_cm_s"]) - speed_cm_s) < 1e-6:
            return {"genes": {g: float(e[g]) for g in GENES}, "xi": float(e["xi"]),
                    "k_f": float(e["K_f"])}
    raise ValueError(f"{path} has no entry for {speed_cm_s:g} cm/s")
