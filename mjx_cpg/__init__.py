"""mjx_cpg: CPG walking gaits for a simulated NAO, evolved with batched MuJoCo-MJX rollouts."""

import os

# Offscreen rendering (videos) needs an OpenGL backend chosen before mujoco is imported;
# EGL works headless on GPUs and, through Mesa, on plain CPUs.
os.environ.setdefault("MUJOCO_GL", "egl")
