"""mjx_cpg: CPG walking gaits for a simulated NAO, evolved with batched MuJoCo-MJX rollouts.

The Python API (api.py), importable from here: `load_table`, `walk` (-> `Walk`), `walk_many`,
`run_evolution` (-> `Evolution`). Each command (`python -m mjx_cpg.evaluate`, `evolve`, ...) is
a thin shell over it. The modules' layers, each importing only from the layers below it
(tests/test_layers.py checks it): the pure bottom (standalone, gait, cpg, stability, terrain,
cli, plots, markdown, provenance); the model and tables (robot, tables); the world, the
controllers and what is measured (world, feedback, controller, metrics, fitness); the batched
physics (physics_steps, rollout, multihost, population, scenarios, video, curvature); the search
(ga, objectives, runfolder, campaign, quality, evolution); the API (api); the commands.
"""

import ctypes.util
import os

# Offscreen rendering (videos) needs an OpenGL backend chosen before mujoco is imported. EGL
# works headless on GPUs and, through Mesa, on plain CPUs; pick it only where libEGL exists
# (mujoco fails to import with MUJOCO_GL=egl and no libEGL).
if "MUJOCO_GL" not in os.environ and ctypes.util.find_library("EGL"):
    os.environ["MUJOCO_GL"] = "egl"

API = ("load_table", "walk", "Walk", "walk_many", "run_evolution", "Evolution")
__all__ = list(API)


def __getattr__(name):  # the API on first use: `import mjx_cpg` alone loads neither jax nor mujoco
    if name in API:
        from mjx_cpg import api

        return getattr(api, name)
    raise AttributeError(f"module 'mjx_cpg' has no attribute {name!r}")
