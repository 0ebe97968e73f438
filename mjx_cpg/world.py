"""Worlds: the ground a walk is on and the pushes it meets, as data the rollout takes.

Terrain (static, part of the scenario; `parse_world` reads the command-line form):
* `flat`, and `slope:DEG`: a uniform slope of DEG degrees up (+) or down (-) in the walking
  direction (+x). It is simulated by rotating gravity about the y axis (`gravity`), so a batch can
  give every robot its own angle (`Ground.slope_deg`, traced); the simulation frame is then the
  slope's: x runs along the slope, z is normal to it. The same walk on a tilted plane in C
  MuJoCo (`tilted_scene`) is the same physics (tests/test_world.py).
* `workspace`: the paper's (Fig. 3), built into the flat scene (`robot.load_model`) from
  WORKSPACE: a flat start, a 10-degree ascent, a flat top, a 10-degree descent and a flat end.
  The robot starts on the first flat at x = 0; `surface_height(x)` is the ground under x.

Heights "above the ground" are measured along gravity: z / cos(slope) on a slope, z - h(x) on
the workspace; inclinations are measured against gravity (`up`).

Pushes: forces at the head's centre of mass (MuJoCo `xfrc_applied` on the Head body), in the
floor plane, pointing at `azimuth_deg` (0 = the torso's current heading, 90 = its left), for
`duration_s` from their onset, with a half-sine profile (peak `force_n`, impulse 2/pi force x
duration) or a rectangular one. The onset is `start_s`, or with `at_support` the paper's event:
the first tick after `start_s` in left single support with the right sole at its highest (from
the true foot heights and the FSRs: the experimenter's view, never the controller's), or, where
that event has not come within `support_wait_s` (a gait whose swing foot never peaks in left
single support), the tick at that deadline: no gait dodges its push. The force
is held over each 10 ms tick at its value at the tick's midpoint; the impulse reported is the
one applied (sum of force x tick). A robot carries K pushes (arrays of shape (K,)).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from mjx_cpg import stability
from mjx_cpg.robot import Truth
from mjx_cpg.terrain import WORKSPACE, Workspace  # noqa: F401  (below robot.py, which builds it)

GRAVITY = 9.81
TERRAINS = ("flat", "workspace")
MAX_SLOPE_DEG = 30.0
PROFILES = ("half-sine", "rectangular")


# ---------------------------------------------------------------------------------------------
# Ground


SOLE_FRICTION = 1.0  # the scene's sole-floor sliding friction (models/scene.xml)
BURIED_M = 1.0  # a terrain switched off (Ground.terrain_on 0) touches a sole sunk this deep


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Ground:
    """One robot's ground (each field traced, so a batch varies it per robot)."""

    slope_deg: jax.Array  # uniform slope along +x (flat terrain only), degrees; + = ascent
    friction: jax.Array  # sole-ground sliding friction; acts in a Scenario with vary_body
    terrain_on: jax.Array  # 1: the scenario's terrain (the workspace) is there; 0: flat floor


def ground(slope_deg=0.0, friction=SOLE_FRICTION, terrain_on=1.0) -> Ground:
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return Ground(slope_deg=f(slope_deg), friction=f(friction), terrain_on=f(terrain_on))


def up(g: Ground, xp=jnp) -> jax.Array:
    """The direction opposite to gravity in the simulation frame (..., 3); xp=np computes it in
    float64 for C MuJoCo (on flat ground then exactly the model's (0, 0, -9.81))."""
    a = xp.deg2rad(xp.asarray(g.slope_deg, xp.float64 if xp is np else None))
    return xp.stack([xp.sin(a), xp.zeros_like(a), xp.cos(a)], -1)


def gravity(g: Ground, xp=jnp) -> jax.Array:
    """Gravity (..., 3) in the slope's frame: a robot on a slope rising along +x feels gravity
    pointing down the slope (-x) as well as into it."""
    return -GRAVITY * up(g, xp)




def surface_height(terrain: str, x, on=1.0):
    """Height of the ground under x (m): 0 on flat terrain (or with the terrain off, on = 0),
    the workspace's profile else."""
    if terrain == "flat":
        return jnp.zeros_like(jnp.asarray(x, jnp.float32))
    xs, hs = zip(*WORKSPACE.knots)
    return on * jnp.interp(x, jnp.asarray(xs, jnp.float32), jnp.asarray(hs, jnp.float32))


def surface_normal(terrain: str, x, on=1.0) -> jax.Array:
    """Unit normal (3,) of the ground under a scalar x."""
    if terrain == "flat":
        return jnp.asarray([0.0, 0.0, 1.0], jnp.float32)
    (x0, _), (x1, _), (x2, _), (x3, _) = WORKSPACE.knots
    a = math.radians(WORKSPACE.angle_deg)
    s = on * jnp.where((x >= x0) & (x < x1), -math.sin(a), jnp.where((x >= x2) & (x < x3),
                                                                      math.sin(a), 0.0))
    return jnp.stack([s, jnp.zeros_like(s), jnp.sqrt(1.0 - s * s)])


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class GroundView:
    """What the metrics need of the ground around one robot at one instant."""

    up: jax.Array  # (3,)
    torso_height: jax.Array  # torso origin above the ground under it, along gravity (m)
    sole_height: jax.Array  # (2,) left, right sole centres above the ground under them (m)
    sole_level_cos: jax.Array  # (2,) cosine of each sole's angle to the ground under it
    torso_normal: jax.Array  # (3,) the ground's normal under the torso


def view(terrain: str, g: Ground, truth: Truth) -> GroundView:
    """GroundView of a robot: heights along gravity, sole tilt against the local surface."""
    cos_a = jnp.cos(jnp.deg2rad(g.slope_deg))
    torso, soles = truth.torso_pos, truth.sole_pos

    def height(p):
        return (p[..., 2] - surface_height(terrain, p[..., 0], g.terrain_on)) / cos_a

    normals = jnp.stack([surface_normal(terrain, soles[i, 0], g.terrain_on) for i in range(2)])
    level = jnp.einsum("fi,fi->f", truth.sole_mat[:, :, 2], normals)
    return GroundView(up=up(g), torso_height=height(torso), sole_height=height(soles),
                      sole_level_cos=level,
                      torso_normal=surface_normal(terrain, torso[0], g.terrain_on))


def parse_world(text: str) -> tuple[str, float]:
    """'flat', 'slope:DEG' or 'workspace' -> (terrain, slope in degrees); ValueError otherwise."""
    t = text.strip().lower()
    if t in TERRAINS:
        return t, 0.0
    if t.startswith("slope:"):
        try:
            deg = float(t.split(":", 1)[1])
        except ValueError:
            raise ValueError(f"world {text!r}: slope:DEG needs a number of degrees") from None
        if not (math.isfinite(deg) and abs(deg) <= MAX_SLOPE_DEG):
            raise ValueError(f"world {text!r}: slopes are limited to +/-{MAX_SLOPE_DEG:g} degrees")
        return "flat", deg
    raise ValueError(f"unknown world {text!r} (use flat, slope:DEG or workspace)")


def world_name(text: str) -> str:
    """A world's one spelling: 'flat', 'workspace' or 'slope:DEG' (DEG as %g; 'slope:0' is
    flat); ValueError as parse_world."""
    terrain, deg = parse_world(text)
    return f"slope:{deg:g}" if deg else terrain


def tilted_scene(slope_deg: float):
    """C MuJoCo model of the flat scene with its floor tilted by slope_deg about y (ascent along
    +x, gravity straight down): the geometric slope, against which the rotated-gravity slope is
    checked, and what a video of a slope walk shows."""
    import mujoco

    from mjx_cpg.robot import add_body_contacts, models_dir

    spec = mujoco.MjSpec.from_file(str(models_dir() / "scene.xml"))
    floor = next(gm for gm in spec.worldbody.geoms if gm.name == "floor")
    a = math.radians(slope_deg)
    floor.quat = [math.cos(-a / 2), 0.0, math.sin(-a / 2), 0.0]
    add_body_contacts(spec)  # as the recorded walks' model (robot.load_model) has them
    return spec.compile()


def to_tilted(qpos: np.ndarray, slope_deg: float) -> np.ndarray:
    """qpos of the slope frame (rotated gravity) -> the world frame of `tilted_scene`: the free
    joint's position and orientation turned by the slope about y; joint angles unchanged."""
    import mujoco

    q = np.array(qpos, np.float64, copy=True)
    a = math.radians(slope_deg)
    rot = np.array([[math.cos(a), 0, -math.sin(a)], [0, 1, 0], [math.sin(a), 0, math.cos(a)]])
    qr = np.array([math.cos(-a / 2), 0.0, math.sin(-a / 2), 0.0])
    q[..., :3] = q[..., :3] @ rot.T
    flat = q.reshape(-1, q.shape[-1])
    for row in flat:
        out = np.empty(4)
        mujoco.mju_mulQuat(out, qr, row[3:7])
        row[3:7] = out
    return flat.reshape(q.shape)


# ---------------------------------------------------------------------------------------------
# Pushes


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Push:
    """K pushes of one robot (each field (K,))."""

    force_n: jax.Array  # peak force, N (0: no push)
    duration_s: jax.Array
    azimuth_deg: jax.Array
    start_s: jax.Array  # onset, or the time after which the support event is awaited
    rectangular: jax.Array  # 1.0: rectangular profile, 0.0: half-sine
    at_support: jax.Array  # 1.0: onset at the paper's event after start_s


def push(force_n=0.0, duration_s=0.1, azimuth_deg=0.0, start_s=0.0, profile="half-sine",
         at_support=False) -> Push:
    """One push (K = 1); `pushes` stacks several."""
    if profile not in PROFILES:
        raise ValueError(f"unknown push profile {profile!r} (use one of {', '.join(PROFILES)})")
    f = lambda x: jnp.asarray([x], jnp.float32)  # noqa: E731
    return Push(force_n=f(force_n), duration_s=f(duration_s), azimuth_deg=f(azimuth_deg),
                start_s=f(start_s), rectangular=f(float(profile == "rectangular")),
                at_support=f(float(at_support)))


def pushes(*ps: Push) -> Push:
    """Several pushes of one robot, one after another in the (K,) axis."""
    return jax.tree.map(lambda *a: jnp.concatenate(a), *ps)


PAPER_PUSH = {"force_n": 25.0, "duration_s": 0.1, "azimuth_deg": 90.0, "start_s": 10.0,
              "profile": "half-sine", "at_support": True}


def parse_push(text: str) -> Push:
    """'FORCE_N,DURATION_S,AZIMUTH_DEG,WHEN' (WHEN: seconds, or 'support' for the paper's
    event after 10 s; an optional fifth field 'rectangular') or 'paper'; ValueError otherwise."""
    if text.strip().lower() == "paper":
        return push(**PAPER_PUSH)
    parts = [p.strip() for p in text.split(",")]
    if len(parts) not in (4, 5):
        raise ValueError(f"push {text!r}: expected FORCE_N,DURATION_S,AZIMUTH_DEG,WHEN "
                         "(WHEN: seconds or 'support'), or 'paper'")
    try:
        force, duration, azimuth = (float(p) for p in parts[:3])
        support = parts[3].lower() == "support"
        start = 10.0 if support else float(parts[3])
    except ValueError:
        raise ValueError(f"push {text!r}: FORCE_N, DURATION_S, AZIMUTH_DEG and WHEN must be "
                         "numbers (WHEN may be 'support')") from None
    profile = parts[4].lower() if len(parts) == 5 else "half-sine"
    if not all(math.isfinite(v) for v in (force, duration, azimuth, start)):
        raise ValueError(f"push {text!r}: numbers must be finite")
    if force < 0 or duration <= 0 or start < 0:
        raise ValueError(f"push {text!r}: force must be >= 0 N, duration > 0 s, time >= 0 s")
    return push(force, duration, azimuth, start, profile, support)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class PushState:
    onset: jax.Array  # (K,) onset time, +inf while a support event is awaited
    right_z: jax.Array  # (2,) the right sole's height at the last two ticks (event detection)
    impulse: jax.Array  # (K,) N s applied so far


def push_init(p: Push, truth: Truth) -> PushState:
    z = truth.sole_pos[1, 2]
    return PushState(onset=jnp.where(p.at_support > 0.5, jnp.inf, p.start_s),
                     right_z=jnp.stack([z, z]), impulse=jnp.zeros_like(p.force_n))


def support_wait_s(k_f):
    """The longest wait for the support event after its start time: one CPG period (the event
    comes once a gait cycle), with a 30 % margin; the push comes at this deadline if the event
    has not. A float for a float K_f, an array for an array."""
    from mjx_cpg.standalone import PERIOD_KF1

    return 1.3 * PERIOD_KF1 * k_f


def timed(p: Push):
    """Which pushes come at their start time (not at the paper's event): those a search's onset
    jitter moves (bool, the fields' shape; numpy or jax as the fields are)."""
    return (p.at_support < 0.5) & (p.force_n > 0)


def push_end_s(p: Push, k_f, jitter_s: float = 0.0) -> float:
    """The latest time a robot's pushes can be over (0 without a push): the onset (moved up to
    jitter_s later if `timed`: a search's onset jitter), or the support event's latest
    (support_wait_s after its start time), plus the push's length."""
    p = jax.tree.map(np.asarray, p)
    start = p.start_s + p.at_support * support_wait_s(k_f) + timed(p) * jitter_s
    end = np.where(p.force_n > 0, start + p.duration_s, 0.0)
    return float(end.max(initial=0.0))


def support_event(st: PushState, truth: Truth, fsr: jax.Array) -> jax.Array:
    """The paper's push instant: left single support, the right sole at a local maximum of its
    height (it rose into the last tick and does not rise now)."""
    left, right = stability.foot_loads(fsr)
    single = (left > stability.SUPPORT_FORCE_N) & (right < stability.SUPPORT_FORCE_N)
    z_prev2, z_prev = st.right_z[0], st.right_z[1]
    return single & (z_prev > z_prev2) & (truth.sole_pos[1, 2] <= z_prev)


def push_magnitude(p: Push, onset, t) -> jax.Array:
    """Force magnitudes (K,) at time t."""
    s = (t - onset) / jnp.maximum(p.duration_s, 1e-9)
    inside = (s >= 0) & (s < 1)
    shape = jnp.where(p.rectangular > 0.5, 1.0, jnp.sin(jnp.pi * jnp.clip(s, 0.0, 1.0)))
    return jnp.where(inside, p.force_n * shape, 0.0)


def push_step(p: Push, st: PushState, truth: Truth, fsr: jax.Array, t, dt: float, wait_s):
    """The pushes over the tick [t, t + dt): (new PushState, world-frame head force (3,)).
    wait_s: support_wait_s of the robot's gait (the awaited event's deadline after start_s)."""
    event = support_event(st, truth, fsr) | (t >= p.start_s + wait_s - 1e-6)
    onset = jnp.where(jnp.isinf(st.onset) & (t >= p.start_s) & event, t, st.onset)
    mag = push_magnitude(p, onset, t + dt / 2)  # (K,)
    heading = jnp.arctan2(truth.torso_mat[1, 0], truth.torso_mat[0, 0])
    a = heading + jnp.deg2rad(p.azimuth_deg)
    force = jnp.stack([mag * jnp.cos(a), mag * jnp.sin(a), jnp.zeros_like(a)], -1).sum(0)
    new = PushState(onset=onset, right_z=jnp.stack([st.right_z[1], truth.sole_pos[1, 2]]),
                    impulse=st.impulse + mag * dt)
    return new, force
