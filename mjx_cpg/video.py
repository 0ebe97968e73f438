"""Offscreen video of a recorded walk (C MuJoCo renderer, any backend's qpos record)."""

from __future__ import annotations

import mujoco
import numpy as np


def write_video(m: mujoco.MjModel, qpos: np.ndarray, dt: float, path, fps: int = 25,
                size: tuple[int, int] = (480, 640)) -> int:
    """Render qpos frames (one per `dt` seconds) at `fps` into an mp4; returns frames written."""
    import warnings

    import imageio.v2 as imageio

    # imageio-ffmpeg forks ffmpeg; the child only runs ffmpeg, so JAX's fork warning is moot.
    warnings.filterwarnings("ignore", message="os.fork", category=RuntimeWarning)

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
            for q in qpos[::every]:
                d.qpos[:] = q
                mujoco.mj_forward(m, d)
                renderer.update_scene(d, camera="track")
                w.append_data(renderer.render())
                n += 1
    finally:
        renderer.close()
    return n
