import atexit
import os
import shutil
import tempfile

import mjx_cpg  # noqa: F401  (chooses the headless OpenGL backend before any test imports mujoco)

# One jax compilation cache for the whole run: the xdist workers and the subprocesses the tests
# start inherit this environment (the controller process sets it before it starts them), so a
# walk program compiled once (about 30 s for MJX-JAX on a CPU) is read back by every later test
# that builds the same one. A fresh folder each run, removed at its end.
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    os.environ["JAX_COMPILATION_CACHE_DIR"] = tempfile.mkdtemp(prefix="mjx-cpg-jax-cache-")
    atexit.register(shutil.rmtree, os.environ["JAX_COMPILATION_CACHE_DIR"], ignore_errors=True)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "1")
