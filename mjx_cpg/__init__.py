"""mjx_cpg: CPG walking gaits for a simulated NAO, evolved with batched MuJoCo-MJX rollouts."""

import ctypes.util
import os

# Offscreen rendering (videos) needs an OpenGL backend chosen before mujoco is imported. EGL
# works headless on GPUs and, through Mesa, on plain CPUs; pick it only where libEGL exists
# (mujoco fails to import with MUJOCO_GL=egl and no libEGL).
if "MUJOCO_GL" not in os.environ and ctypes.util.find_library("EGL"):
    os.environ["MUJOCO_GL"] = "egl"
