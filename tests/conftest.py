import mjx_cpg  # noqa: F401  (chooses the headless OpenGL backend before any test imports mujoco)
