"""The NAO model: loading models/, resolving names to indices once, reading its sensors.

`RobotIndex` is built once per model (static, hashable) and carries every index the rollout
needs; `observe` reads one robot's `Observation` from arrays of MjData or mjx.Data alike, so the
C MuJoCo and MJX backends share the controller and metric code exactly.

An observation has two parts that never mix: `Sensors`, what a NAO's firmware gives the
controller (8 FSRs, accelerometer, gyro, joint encoders and the forward kinematics of the
encoders), and `Truth`, the simulator's exact torso and sole poses, for metrics and experiments
only.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import importlib.resources
import io
import pathlib

import jax
import jax.numpy as jnp
import mujoco

from mjx_cpg.gait import JOINTS

FSR_NAMES = ("FrontLeft", "FrontRight", "RearLeft", "RearRight")
IMU_SENSORS = ("accelerometer", "gyro")
TRUTH_SENSORS = ("orientation",)  # the model's exact torso orientation: no controller reads it


def models_dir() -> pathlib.Path:
    """models/ of the source tree, or its copy installed as the package `mjx_cpg.models`."""
    src = pathlib.Path(__file__).resolve().parents[1] / "models"
    if (src / "nao.xml").is_file():
        return src
    return pathlib.Path(str(importlib.resources.files("mjx_cpg.models")))


@functools.cache
def import_mjx():
    """mujoco.mjx, imported without its stdout notes ("Failed to import warp") when warp-lang is
    absent, as on CPU-only machines: they would corrupt --json output."""
    with contextlib.redirect_stdout(io.StringIO()):
        from mujoco import mjx
    return mjx


def load_model(scene: str = "scene.xml", lean: bool = False, imu: bool = False,
               terrain: str = "flat") -> mujoco.MjModel:
    """A scene of models/ (default: flat ground) compiled by C MuJoCo.

    terrain="workspace" adds the paper's workspace (terrain.WORKSPACE) to the flat floor: three
    boxes whose top faces are the ascent, the flat top and the descent, each in contact with the
    eight sole spheres (explicit pairs, as the floor is).

    lean=True: the same physics with less work per step, for batched evaluation. It leaves out
    the orientation sensor (truth, read by no controller), the IMU sensors unless `imu` (the
    accelerometer alone makes every step run an extra pass over the tree, mj_rnePostConstraint;
    the posture and phase-resetting controllers need it), the cameras and lights (placed every
    step) and, where no joint has friction loss, the friction-loss constraint pass. None of these
    feeds back into the dynamics. The full model (lean=False) also pairs the body with the ground
    (`add_body_contacts`), which only a fallen robot touches.
    """
    path = models_dir() / scene
    if not path.is_file():
        raise FileNotFoundError(f"no scene {scene} in {models_dir()}")
    spec = mujoco.MjSpec.from_file(str(path))
    if terrain == "workspace":
        add_workspace(spec)
    elif terrain != "flat":
        raise ValueError(f"unknown terrain {terrain!r}")
    if not lean:
        add_body_contacts(spec)
        return spec.compile()
    dropped = TRUTH_SENSORS + (() if imu else IMU_SENSORS)
    for element in ([s for s in spec.sensors if s.name in dropped]
                    + list(spec.cameras) + list(spec.lights)):
        spec.delete(element)
    m = spec.compile()
    if not (m.dof_frictionloss.any() or m.tendon_frictionloss.any()):
        m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS
    return m


FOOT_BODIES = ("LFoot", "RFoot")  # they touch the ground through their sole spheres alone


def add_body_contacts(spec: mujoco.MjSpec) -> None:
    """Every robot geom outside the feet paired with each ground geom (the floor, the
    workspace's boxes), so that a fallen robot lies on the ground instead of sinking through it
    (only the sole spheres are paired in the scene). Until a fall only the soles reach the
    ground, so a walk is the same with or without these pairs: the batched walks (lean) leave
    them out, the walks that are recorded and rendered have them."""
    sole_pairs = list(spec.pairs)
    grounds = list(dict.fromkeys(p.geomname1 for p in sole_pairs))
    friction, condim = sole_pairs[0].friction, sole_pairs[0].condim
    for body in spec.bodies:
        if body.name in FOOT_BODIES or body.name == "world":
            continue
        for k, g in enumerate(body.geoms):
            if g.contype or g.conaffinity:  # in contact already
                continue
            g.name = g.name or f"{body.name}_geom{k}"
            for ground in grounds:
                spec.add_pair(geomname1=ground, geomname2=g.name, condim=condim,
                              friction=friction)


def add_workspace(spec: mujoco.MjSpec) -> None:
    """The workspace's ramps and top as boxes 5 cm thick under their top faces, paired with the
    sole spheres like the floor (same friction)."""
    import math

    from mjx_cpg.terrain import WORKSPACE

    floor_pairs = [p for p in spec.pairs if p.geomname1 == "floor"]
    thick, half_w = 0.025, WORKSPACE.width / 2
    (x0, h0), (x1, h1), (x2, h2), (x3, h3) = WORKSPACE.knots
    for name, (xa, ha), (xb, hb) in (("ascent", (x0, h0), (x1, h1)), ("top", (x1, h1), (x2, h2)),
                                     ("descent", (x2, h2), (x3, h3))):
        length = math.hypot(xb - xa, hb - ha)
        a = math.atan2(hb - ha, xb - xa)  # the face's rise; the box turns by -a about y
        normal = (-math.sin(a), 0.0, math.cos(a))
        centre = [(xa + xb) / 2 - thick * normal[0], 0.0, (ha + hb) / 2 - thick * normal[2]]
        spec.worldbody.add_geom(
            name=f"workspace_{name}", type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[length / 2, half_w, thick], pos=centre,
            quat=[math.cos(-a / 2), 0.0, math.sin(-a / 2), 0.0], rgba=[0.55, 0.45, 0.35, 1],
            contype=0, conaffinity=0)
        for p in floor_pairs:
            spec.add_pair(geomname1=f"workspace_{name}", geomname2=p.geomname2,
                          condim=p.condim, friction=p.friction)


@dataclasses.dataclass(frozen=True)
class RobotIndex:
    """Indices into MjData arrays, resolved from names once (all static ints)."""

    joint_of_actuator: tuple[int, ...]  # actuator k is driven by gait.JOINTS[joint_of_actuator[k]]
    encoder_adr: tuple[int, ...]  # qpos address of the joint each actuator drives (actuator order)
    torso_body: int
    head_body: int
    sole_sites: tuple[int, int]  # left, right
    fsr_adr: tuple[int, ...]  # sensordata addresses: L FL, FR, RL, RR, then R (8)
    corner_xy: tuple[tuple[float, float], ...]  # contact-corner x, y in each foot's sole frame (8)
    accel_adr: int  # -1 where the model has no such sensor (load_model(lean=True))
    gyro_adr: int
    stand_key: int
    stand_ctrl: tuple[float, ...]  # the stand keyframe's controls (actuator order)
    hip_yaw_pitch_range: tuple[float, float]  # rad, of the joint the HipYawPitch motor drives
    hip_pitch_mask: tuple[float, ...]  # 1.0 at the L/R HipPitch actuators, else 0 (bias1's)
    terrain_pairs: tuple[int, ...]  # contact pairs of the workspace's geoms (none when flat)

    @classmethod
    def resolve(cls, m: mujoco.MjModel) -> "RobotIndex":
        names = [m.actuator(k).name for k in range(m.nu)]
        unknown = sorted(set(names) ^ set(JOINTS))
        if unknown:
            raise ValueError(f"model actuators and gait.JOINTS differ: {unknown}")
        fsr_adr, corner_xy = [], []
        for side in "LR":
            sole = m.site(side + "Sole")
            for f in FSR_NAMES:
                fsr_adr.append(int(m.sensor(f"{side}Fsr{f}").adr[0]))
                corner = m.geom(f"{side}Foot{f}").pos - sole.pos  # same body: ankle-roll frame
                corner_xy.append((float(corner[0]), float(corner[1])))
        return cls(
            joint_of_actuator=tuple(JOINTS.index(n) for n in names),
            encoder_adr=tuple(int(m.jnt_qposadr[m.actuator_trnid[k, 0]]) for k in range(m.nu)),
            torso_body=int(m.body("torso").id),
            head_body=int(m.body("Head").id),
            sole_sites=(int(m.site("LSole").id), int(m.site("RSole").id)),
            fsr_adr=tuple(fsr_adr),
            corner_xy=tuple(corner_xy),
            accel_adr=_sensor_adr(m, "accelerometer"),
            gyro_adr=_sensor_adr(m, "gyro"),
            stand_key=int(m.key("stand").id),
            stand_ctrl=tuple(float(x) for x in m.key("stand").ctrl),
            hip_pitch_mask=tuple(float(n in ("LHipPitch", "RHipPitch")) for n in names),
            hip_yaw_pitch_range=tuple(
                float(x) for x in m.jnt_range[m.actuator_trnid[m.actuator("HipYawPitch").id, 0]]),
            terrain_pairs=tuple(k for k in range(m.npair) if m.geom(
                int(m.pair_geom1[k])).name.startswith("workspace_")),
        )

    @property
    def has_imu(self) -> bool:
        return self.accel_adr >= 0 and self.gyro_adr >= 0

    def ctrl_from_targets(self, targets: jax.Array) -> jax.Array:
        """gait.targets order -> actuator order."""
        return targets[jnp.asarray(self.joint_of_actuator)]


def _sensor_adr(m: mujoco.MjModel, name: str) -> int:
    """sensordata address of a sensor, -1 if the model has none of that name."""
    try:
        return int(m.sensor(name).adr[0])
    except KeyError:
        return -1


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Sensors:
    """What the controller may read of one robot at one instant: a NAO's own sensors."""

    fsr: jax.Array  # (8,) FSR normal forces, N: L FrontLeft, FrontRight, RearLeft, RearRight, then R
    accel: jax.Array | None  # (3,) accelerometer, m/s^2, torso frame; None: no IMU in the model
    gyro: jax.Array | None  # (3,) gyro, rad/s, torso frame; None: no IMU in the model
    encoders: jax.Array  # (nu,) joint angles, rad, actuator order
    corners_body: jax.Array  # (8, 3) sole corners in the torso frame (forward kinematics of the
    #                          encoders: it depends on the joint angles only)


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Truth:
    """The simulator's exact state of one robot (world frame): for metrics, never the controller."""

    torso_pos: jax.Array  # (3,)
    torso_mat: jax.Array  # (3, 3) torso orientation
    sole_pos: jax.Array  # (2, 3) left, right sole centres
    sole_mat: jax.Array  # (2, 3, 3)
    corners: jax.Array  # (8, 3) the sole-corner contact points, in FSR order


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Observation:
    sensors: Sensors
    truth: Truth


def _vec3(sensordata, adr: int):
    return None if adr < 0 else sensordata[adr:adr + 3]


def observe(idx: RobotIndex, xpos, xmat, site_xpos, site_xmat, sensordata, qpos) -> Observation:
    """Observation from the arrays of MjData (numpy) or mjx.Data (jax), unbatched."""
    xpos, xmat, site_xpos, site_xmat, sensordata, qpos = map(
        jnp.asarray, (xpos, xmat, site_xpos, site_xmat, sensordata, qpos))
    soles = jnp.asarray(idx.sole_sites)
    sole_pos, sole_mat = site_xpos[soles], site_xmat[soles].reshape(2, 3, 3)
    local = jnp.asarray(idx.corner_xy, sole_pos.dtype).reshape(2, 4, 2)
    local = jnp.concatenate([local, jnp.zeros_like(local[..., :1])], -1)  # on the sole plane
    corners = (sole_pos[:, None, :] + jnp.einsum("fij,fkj->fki", sole_mat, local)).reshape(8, 3)
    torso_pos, torso_mat = xpos[idx.torso_body], xmat[idx.torso_body].reshape(3, 3)
    sensors = Sensors(
        fsr=sensordata[jnp.asarray(idx.fsr_adr)],
        accel=_vec3(sensordata, idx.accel_adr),
        gyro=_vec3(sensordata, idx.gyro_adr),
        encoders=qpos[jnp.asarray(idx.encoder_adr)],
        corners_body=(corners - torso_pos) @ torso_mat,  # R^T (p - p_torso), row by row
    )
    truth = Truth(torso_pos=torso_pos, torso_mat=torso_mat, sole_pos=sole_pos, sole_mat=sole_mat,
                  corners=corners)
    return Observation(sensors=sensors, truth=truth)


OBSERVED_FIELDS = ("xpos", "xmat", "site_xpos", "site_xmat", "sensordata", "qpos")


def observe_data(idx: RobotIndex, d) -> Observation:
    """Observation of one mjx.Data or MjData."""
    return observe(idx, *(getattr(d, f) for f in OBSERVED_FIELDS))


def stand_data(m: mujoco.MjModel, idx: RobotIndex) -> mujoco.MjData:
    """C MjData at the `stand` keyframe, forward-computed."""
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, idx.stand_key)
    mujoco.mj_forward(m, d)
    return d
