import os

# Tests import mujoco before mjx_cpg; pick the headless OpenGL backend before either.
os.environ.setdefault("MUJOCO_GL", "egl")
