"""Where a result came from: the project's git commit and the versions of the libraries it ran
with, recorded in every evolve run folder and benchmark record ("same seed, same table" holds
only for the same commit, device and versions, and on a GPU not even then: MJX-Warp's float
atomics)."""

from __future__ import annotations

import os
import pathlib
import subprocess

LIBRARIES = ("jax", "jaxlib", "mujoco", "mujoco-mjx", "warp-lang", "numpy")


def commit() -> str | None:
    """$MJX_CPG_COMMIT (set it where the tree is a copy without .git), else git's HEAD of the
    checkout this package is imported from (None outside one)."""
    if os.environ.get("MJX_CPG_COMMIT"):
        return os.environ["MJX_CPG_COMMIT"]
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                             cwd=pathlib.Path(__file__).parent, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout.strip() or None


def versions() -> dict:
    """Versions of the libraries a result depends on (None: not installed)."""
    from importlib import metadata

    out = {}
    for name in LIBRARIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out
