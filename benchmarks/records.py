"""The JSON record every benchmark script writes under benchmarks/results/: device, date, git
commit and the command that produced it, then the script's own fields."""

from __future__ import annotations

import datetime
import json
import math
import os
import pathlib
import sys

from mjx_cpg import population
from mjx_cpg.provenance import commit, versions


def record(device: str, **fields) -> dict:
    """A record of this run: device, UTC date, commit, command (with XLA_FLAGS where set: they
    change the program), library versions, then `fields`."""
    env = {k: os.environ[k] for k in ("XLA_FLAGS",) if os.environ.get(k)}
    return {"device": device,
            "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "commit": commit(),
            "command": " ".join(["python", _script(), *sys.argv[1:]]),
            "versions": versions(),
            **({"environment": env} if env else {}),
            **fields}


def _script() -> str:
    """The running script's path from the project root (benchmarks/..., benchmarks/diag/...)."""
    path, root = pathlib.Path(sys.argv[0]).resolve(), pathlib.Path(__file__).resolve().parents[1]
    return str(path.relative_to(root)) if path.is_relative_to(root) else f"benchmarks/{path.name}"


def stem(prefix: str, rec: dict) -> str:
    """'<prefix>-<device>-<date, to the second>', a file name without spaces or colons."""
    return f"{prefix}-{rec['device'].replace(' ', '_')}-{rec['date'][:19].replace(':', '')}"


OUT_HELP = "folder for the JSON record (default benchmarks/results/)"


def out_folder(path) -> pathlib.Path:
    """--out checked before a long run: a folder that exists or can be made and is writable (a
    one-line error otherwise, through cli.run)."""
    from mjx_cpg import cli

    path = pathlib.Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise cli.UserError(f"--out {path}: {e.strerror}") from None
    cli.writable_file(path / ".write-check")
    return path


def positive(p, **values) -> None:
    """p.error (usage, one error line, exit 2) unless every named value is a positive number."""
    for name, v in values.items():
        if not (v is not None and math.isfinite(v) and v > 0):
            p.error(f"--{name.replace('_', '-')} must be positive, got {v}")


def write(out: pathlib.Path, name: str, rec: dict) -> pathlib.Path:
    """Write `rec` as out/<name>.json."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}.json"
    path.write_text(json.dumps(rec, indent=2) + "\n")
    return path


def evaluator_variant(text: str) -> dict:
    """How MJX-Warp runs the step, as PopulationEvaluator keywords: 'default' -> {}; items
    joined by "+": fused / unfused (fused_steps), unroll=N, donate (donate_carry), packed /
    unpacked (pack_model), MJX-Warp options (parse_warp_opt), e.g.
    'fused+unroll=4+deterministic=ALL'."""
    kw, opt = {}, []
    for item in filter(None, text.split("+")):
        if item in ("fused", "unfused"):
            kw["fused_steps"] = item == "fused"
        elif item == "donate":
            kw["donate_carry"] = True
        elif item in ("packed", "unpacked"):
            kw["pack_model"] = item == "packed"
        elif item.startswith("unroll="):
            n = item.partition("=")[2]
            if not n.isdigit() or int(n) < 1:
                raise ValueError(f"unroll must be a whole number of ticks >= 1, not {n!r}")
            kw["unroll"] = int(n)
        elif "=" in item:
            opt.append(item)
        elif item != "default":
            raise ValueError(f"{item!r} is not a variant item (default, fused, unfused, donate, "
                             "packed, unpacked, unroll=N) nor an MJX-Warp option KEY=VALUE")
    if opt:
        kw["warp_opt"] = population.parse_warp_opt(",".join(opt))
    return kw
