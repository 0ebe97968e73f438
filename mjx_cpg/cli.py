"""Shared command-line plumbing: user errors become one line on stderr and exit status 2."""

from __future__ import annotations

import sys
from collections.abc import Callable


class UserError(ValueError):
    """Bad input or an impossible request; its message is shown to the user as is."""


def run(main: Callable[[list[str] | None], int], argv: list[str] | None = None) -> int:
    """Call main(argv); a UserError (a TableError too) is reported in one line, exit status 2."""
    try:
        return main(argv)
    except UserError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


def attach_negative_values(argv: list[str] | None, options: tuple[str, ...]) -> list[str]:
    """argv with `--opt -5,...` written `--opt=-5,...` for each of `options`: argparse takes a
    value that starts with '-' and is no plain number for another option ("expected one
    argument"), so that the option's own check can name what is wrong with the value."""
    import re

    argv = list(sys.argv[1:] if argv is None else argv)
    out = []
    for tok in argv:
        if out and out[-1] in options and re.match(r"-[\d.]", tok):
            out[-1] = f"{out[-1]}={tok}"
        else:
            out.append(tok)
    return out


BACKENDS = ("auto", "warp", "jax", "mujoco")


def add_table_speed(p) -> None:
    """The positional TABLE and the required --speed of the commands that take one table gait."""
    p.add_argument("table", help="parameter table: a .json/.csv file, a run folder's "
                                 "table.json (or median-run-table.json, best-table.json), "
                                 "'paper', 'fitted', 'protocol' (the paper's protocol run "
                                 "on a GPU) or 'closed-loop' (gaits with their feedback gains)")
    p.add_argument("--speed", type=float, required=True, help="the table entry (cm/s)")


def add_backend(p, default: str = "auto", what: str = "physics") -> None:
    """--backend of the commands that walk batches (population.resolve_backend reads it)."""
    p.add_argument("--backend", choices=BACKENDS, default=default,
                   help=f"{what}: 'auto' MJX-Warp on an NVIDIA GPU, else C MuJoCo on every CPU "
                        f"core; 'warp', 'jax' (MJX) or 'mujoco' (C) (default {default})")


MAX_SECONDS = 3600.0  # the longest walk or trajectory a command takes: an hour
PLOT_SUFFIXES = (".png", ".pdf", ".svg")  # what the plots' matplotlib savefig writes


def writable_file(path, suffixes: tuple[str, ...] = ()) -> None:
    """Refuse early (before a long run) an output path that cannot be written: a suffix other
    than `suffixes` (when given), a missing or read-only folder, a read-only file, or a name no
    file can be made under (tried: a file made for the test is removed again)."""
    import os
    import pathlib

    p = pathlib.Path(path)
    if suffixes and p.suffix.lower() not in suffixes:
        raise UserError(f"cannot write {path}: give a name ending in {' or '.join(suffixes)}")
    parent = p.resolve().parent
    if not parent.is_dir():
        raise UserError(f"cannot write {path}: folder {parent} does not exist")
    if p.is_dir():
        raise UserError(f"cannot write {path}: it is a folder")
    if not os.access(parent, os.W_OK):
        raise UserError(f"cannot write {path}: folder {parent} is not writable")
    if p.exists() or p.is_symlink():
        if p.exists() and not os.access(p, os.W_OK):
            raise UserError(f"cannot write {path}: the file is not writable")
        return
    try:
        os.close(os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL))
    except OSError as e:
        raise UserError(f"cannot write {path}: {e.strerror}") from None
    os.unlink(p)


def seconds(name: str, value: float) -> float:
    """A duration option checked: positive and at most MAX_SECONDS (NaN fails both)."""
    if not (0 < value <= MAX_SECONDS):
        raise UserError(f"{name} must be positive and at most {MAX_SECONDS:g} s, got {value:g}")
    return value


def write_atomic(path, text: str) -> None:
    """Write a text file at once (a temporary file, then a rename): never half a file."""
    import os
    import pathlib

    path = pathlib.Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    except OSError as e:
        tmp.unlink(missing_ok=True)
        raise UserError(f"cannot write {path}: {e.strerror}") from None


def new_folder(path):
    """Create an output folder (and its parents); refuse one that exists and is not empty, so
    that nothing is overwritten."""
    import pathlib

    path = pathlib.Path(path)
    if path.exists() and (not path.is_dir() or any(path.iterdir())):
        raise UserError(f"--out {path} exists and is not empty")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UserError(f"cannot create {path}: {e.strerror}") from None
    return path
