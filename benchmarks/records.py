"""The JSON record every benchmark script writes under benchmarks/results/: device, date, git
commit and the command that produced it, then the script's own fields."""

from __future__ import annotations

import datetime
import json
import pathlib
import sys

from mjx_cpg.provenance import commit, versions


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
