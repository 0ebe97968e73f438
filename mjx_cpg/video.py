"""Offscreen video of a recorded walk (C MuJoCo renderer, any backend's qpos record).

A walk on a slope (simulated with rotated gravity) is shown on the tilted floor it stands for
(world.tilted_scene); a push is drawn as a red arrow into the head while it lasts, its length
1 cm per newton.
"""

from __future__ import annotations

import mujoco
import numpy as np

ARROW_M_PER_N = 0.01


def frames(m: mujoco.MjModel, qpos: np.ndarray, ks, size: tuple[int, int] = (480, 640),
           push_force: np.ndarray | None = None, slope_deg: float = 0.0,
           head_body: int | None = None):
    """Rendered images (height, width, 3) of the qpos record at indices `ks`, from the tracking
    camera; push_force: (n, 3) head force per record (simulation frame), drawn as an arrow."""
    from mjx_cpg import world

    rot = np.eye(3)
    if slope_deg:
        m = world.tilted_scene(slope_deg)
        qpos = world.to_tilted(qpos, slope_deg)
        a = np.radians(slope_deg)
        rot = np.array([[np.cos(a), 0, -np.sin(a)], [0, 1, 0], [np.sin(a), 0, np.cos(a)]])
    d = mujoco.MjData(m)
    height, width = size
    try:
        renderer = mujoco.Renderer(m, height, width)
    except Exception as e:  # no OpenGL: say how to get one instead of a backtrace
        from mjx_cpg.cli import UserError

        raise UserError(f"cannot render ({e}); set MUJOCO_GL=egl (or osmesa) before "
                        "mujoco is imported") from None
    try:
        for k in ks:
            d.qpos[:] = qpos[k]
            mujoco.mj_forward(m, d)
            renderer.update_scene(d, camera="track")
            if push_force is not None and head_body is not None:
                force = rot @ push_force[k]
                if np.linalg.norm(force) > 1e-6:
                    _arrow(renderer.scene, d.xipos[head_body], force)
            yield renderer.render()
    finally:
        renderer.close()


def write_video(m: mujoco.MjModel, qpos: np.ndarray, dt: float, path, fps: int = 25,
                size: tuple[int, int] = (480, 640), **kw) -> int:
    """Render qpos frames (one per `dt` seconds) at `fps` into an mp4; returns frames written.
    `kw`: push_force, slope_deg, head_body (`frames`)."""
    import warnings

    import imageio.v2 as imageio

    # imageio-ffmpeg forks ffmpeg; the child only runs ffmpeg, so JAX's fork warning is moot.
    warnings.filterwarnings("ignore", message="os.fork", category=RuntimeWarning)
    every = max(1, int(round(1.0 / (fps * dt))))
    n = 0
    images = frames(m, qpos, range(0, len(qpos), every), size, **kw)
    first = next(images, None)  # a missing OpenGL is refused before any file is made
    if first is None:
        return 0
    with imageio.get_writer(path, fps=fps, codec="libx264", quality=7, macro_block_size=8) as w:
        for image in (first, *images):
            w.append_data(image)
            n += 1
    return n


def write_strip(m: mujoco.MjModel, qpos: np.ndarray, dt: float, times, path,
                size: tuple[int, int] = (300, 240), **kw) -> None:
    """A strip of snapshots at `times` (s), each labelled with its time, as one PNG."""
    ks = [min(len(qpos) - 1, int(round(t / dt))) for t in times]
    images = list(frames(m, qpos, ks, size, **kw))
    strip = np.concatenate([np.pad(im, ((0, 0), (0, 4), (0, 0)), constant_values=255)
                            for im in images], axis=1)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    h, w = strip.shape[:2]
    fig = plt.figure(figsize=(w / 100, h / 100 + 0.3), dpi=100)
    ax = fig.add_axes([0, 0, 1, h / (h + 30)])
    ax.imshow(strip)
    ax.axis("off")
    for i, t in enumerate(times):
        fig.text((i + 0.5) / len(times), 1 - 0.15 * 30 / (h + 30), f"t = {t:g} s",
                 ha="center", va="top", fontsize=9)
    fig.savefig(path, dpi=100)
    plt.close(fig)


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
