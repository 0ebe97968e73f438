"""Offscreen video of a recorded walk (C MuJoCo renderer, any backend's qpos record).

A walk on a slope (simulated with rotated gravity) is shown on the tilted floor it stands for
(world.tilted_scene); a push is drawn as a red arrow into the head while it lasts, its length
1 cm per newton.
"""

from __future__ import annotations

import mujoco
import numpy as np

ARROW_M_PER_N = 0.01


def write_video(m: mujoco.MjModel, qpos: np.ndarray, dt: float, path, fps: int = 25,
                size: tuple[int, int] = (480, 640), push_force: np.ndarray | None = None,
                slope_deg: float = 0.0, head_body: int | None = None) -> int:
    """Render qpos frames (one per `dt` seconds) at `fps` into an mp4; returns frames written.
    push_force: (n, 3) head force per frame (simulation frame), drawn as an arrow."""
    import warnings

    import imageio.v2 as imageio

    from mjx_cpg import world

    # imageio-ffmpeg forks ffmpeg; the child only runs ffmpeg, so JAX's fork warning is moot.
    warnings.filterwarnings("ignore", message="os.fork", category=RuntimeWarning)

    rot = np.eye(3)
    if slope_deg:
        m = world.tilted_scene(slope_deg)
        qpos = world.to_tilted(qpos, slope_deg)
        a = np.radians(slope_deg)
        rot = np.array([[np.cos(a), 0, -np.sin(a)], [0, 1, 0], [np.sin(a), 0, np.cos(a)]])
    every = max(1, int(round(1.0 / (fps * dt))))
    d = mujoco.MjData(m)
    height, width = size
    try:
        renderer = mujoco.Renderer(m, height, width)
    except Exception as e:  # no OpenGL: say how to get one instead of a backtrace
        from mjx_cpg.cli import UserError

        raise UserError(f"cannot render video ({e}); set MUJOCO_GL=egl (or osmesa) before "
                        "mujoco is imported") from None
    n = 0
    try:
        with imageio.get_writer(path, fps=fps, codec="libx264", quality=7, macro_block_size=8) as w:
            for k in range(0, len(qpos), every):
                d.qpos[:] = qpos[k]
                mujoco.mj_forward(m, d)
                renderer.update_scene(d, camera="track")
                if push_force is not None and head_body is not None:
                    force = rot @ push_force[k]
                    if np.linalg.norm(force) > 1e-6:
                        _arrow(renderer.scene, d.xipos[head_body], force)
                w.append_data(renderer.render())
                n += 1
    finally:
        renderer.close()
    return n


def _arrow(scene: mujoco.MjvScene, tip: np.ndarray, force: np.ndarray) -> None:
    """A red arrow ending at `tip`, along `force`, ARROW_M_PER_N long per newton."""
    if scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3), np.zeros(9),
                        np.array([0.9, 0.1, 0.1, 1.0], np.float32))
    start = tip - ARROW_M_PER_N * force
    mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_ARROW, 0.008, start, tip)
    scene.ngeom += 1
