"""The JSON record every benchmark script writes under benchmarks/results/: device, date, git
commit and the command that produced it, then the script's own fields."""

from __future__ import annotations

import datetime
import json
import os
import pathlib
import subprocess
import sys


def commit() -> str | None:
    """$MJX_CPG_COMMIT (set it where the tree is a copy without .git), else git's HEAD."""
    return os.environ.get("MJX_CPG_COMMIT") or subprocess.run(
        ["git", "rev-parse", "HEAD"], capture_output=True, text=True,
        cwd=pathlib.Path(__file__).parent).stdout.strip() or None


def versions() -> dict:
    """Versions of the libraries a timing depends on (None: not installed)."""
    from importlib import metadata

    out = {}
    for name in ("jax", "jaxlib", "mujoco", "mujoco-mjx", "warp-lang", "numpy"):
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def record(device: str, **fields) -> dict:
    """A record of this run: device, UTC date, commit, command, library versions, then
    `fields`."""
    return {"device": device,
            "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "commit": commit(),
            "command": " ".join(["python", f"benchmarks/{pathlib.Path(sys.argv[0]).name}",
                                 *sys.argv[1:]]),
            "versions": versions(),
            **fields}


def stem(prefix: str, rec: dict) -> str:
    """'<prefix>-<device>-<date, to the second>', a file name without spaces or colons."""
    return f"{prefix}-{rec['device'].replace(' ', '_')}-{rec['date'][:19].replace(':', '')}"


def write(out: pathlib.Path, name: str, rec: dict) -> pathlib.Path:
    """Write `rec` as out/<name>.json."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}.json"
    path.write_text(json.dumps(rec, indent=2) + "\n")
    return path
