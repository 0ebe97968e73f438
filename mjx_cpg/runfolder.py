"""An evolve run folder: its files, each written atomically, and each GA run's checkpoints.

config.json (settings, backend, device, command, commit, library versions), log.jsonl (one line
per generation of each GA run), runs.jsonl (one line per finished GA run),
checkpoints/v<speed>_r<repeat>/ (orbax, after every generation, the last two kept), table.json
and table.csv, fitness.png, videos.
"""

from __future__ import annotations

import datetime
import dataclasses
import json
import os
import pathlib
import secrets

import jax
import jax.numpy as jnp
import numpy as np

from mjx_cpg import cli, ga, multihost

SCHEMA = "mjx_cpg.run/1"


class RunFolder:
    """The files of one evolve run; every write is atomic (temporary file, then rename). Only a
    writer (process 0 of a distributed run) writes; the others' writes do nothing."""

    def __init__(self, path: pathlib.Path, writer: bool = True):
        self.path, self.writer = path, writer

    @classmethod
    def create(cls, out: str | None, settings: dict) -> "RunFolder":
        if out is None:
            stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
            speeds = "-".join(f"{v:g}" for v in settings["speed"])
            path = pathlib.Path("runs") / f"{stamp}-v{speeds}-{secrets.token_hex(3)}"
        else:
            path = pathlib.Path(out)
        if path.exists() and (not path.is_dir() or any(path.iterdir())):
            raise cli.UserError(f"--out {path} exists and is not empty (use --resume {path} to "
                                "continue a run, or another folder)")
        try:
            path.mkdir(parents=True, exist_ok=True)
            probe = path / ".write-test"
            probe.write_text("")
            probe.unlink()
        except OSError as e:
            raise cli.UserError(f"cannot write the run folder {path}: {e.strerror}") from None
        return cls(path)

    @classmethod
    def open(cls, path: str) -> "RunFolder":
        p = pathlib.Path(path)
        if not (p / "config.json").is_file():
            raise cli.UserError(f"--resume {path}: not a run folder (no config.json)")
        if not os.access(p, os.W_OK):
            raise cli.UserError(f"--resume {path}: folder is not writable")
        return cls(p)

    def write_file(self, name: str, write) -> None:
        """write(path) fills a temporary file, which then replaces `name` at once."""
        if not self.writer:
            return
        tmp = self.path / f".{name}.tmp"
        write(tmp)
        os.replace(tmp, self.path / name)

    def write_text(self, name: str, text: str) -> None:
        self.write_file(name, lambda path: path.write_text(text))

    def write_json(self, name: str, obj) -> None:
        self.write_text(name, json.dumps(obj, indent=2) + "\n")

    def read_config(self, options, defaults: dict) -> dict:
        """config.json, its settings completed with `defaults` for options older runs lack;
        refused (one line) if damaged or not an mjx_cpg run."""
        try:
            cfg = json.loads((self.path / "config.json").read_text())
            s = cfg["settings"]
            for k, v in defaults.items():
                s.setdefault(k, v)
            assert cfg.get("schema") == SCHEMA and all(k in s for k in options)
        except (json.JSONDecodeError, KeyError, AssertionError, TypeError, AttributeError):
            raise cli.UserError(f"--resume {self.path}: config.json is damaged or not an "
                                "mjx_cpg run") from None
        return cfg

    def read_lines(self, name: str) -> list[dict]:
        """JSON lines; a last line cut short by a kill is dropped."""
        path = self.path / name
        if not path.exists():
            return []
        out = []
        for line in path.read_text().splitlines():
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                break
        return out

    def append_line(self, name: str, record: dict) -> None:
        if not self.writer:
            return
        with open(self.path / name, "a") as fh:
            fh.write(json.dumps(record) + "\n")
            fh.flush()
            os.fsync(fh.fileno())

    def rewrite_lines(self, name: str, records: list[dict]) -> None:
        self.write_text(name, "".join(json.dumps(r) + "\n" for r in records))

    def checkpoints(self, speed: float, repeat: int) -> pathlib.Path:
        return (self.path / "checkpoints" / f"v{speed:g}_r{repeat}").absolute()


class Checkpoints:
    """Orbax checkpoints of one GA run's state (as host numpy arrays), one per generation, the
    last two kept. Written and read by process 0 alone; a restored state is handed to all."""

    def __init__(self, path: pathlib.Path):
        import orbax.checkpoint as ocp

        self._ocp = ocp
        self.path = path
        self.manager = None
        if multihost.is_primary():
            solo = {"active_processes": {0}} if jax.process_count() > 1 else {}
            self.manager = ocp.CheckpointManager(path, options=ocp.CheckpointManagerOptions(
                max_to_keep=2, create=True,
                multiprocessing_options=ocp.options.MultiprocessingOptions(**solo)))

    def save(self, state: ga.GAState) -> None:
        if self.manager is None:
            return
        self.manager.save(int(state.generation), force=True,
                          args=self._ocp.args.StandardSave(_as_numpy(state)))
        self.manager.wait_until_finished()

    def latest(self, like: ga.GAState) -> ga.GAState | None:
        found = {}

        def restore():
            step = self.manager.latest_step()
            if step is None:
                return False
            target = _as_numpy(like)
            try:
                try:
                    d = self.manager.restore(step, args=self._ocp.args.StandardRestore(target))
                except Exception:  # a run of before ga.GAState.evaluations: one walk each
                    target.pop("evaluations")
                    d = self.manager.restore(step, args=self._ocp.args.StandardRestore(target))
                    d["evaluations"] = np.ones_like(np.asarray(like.evaluations))
                assert int(d["generation"]) == step
            except Exception as e:  # orbax raises many kinds for truncated or garbled files
                raise cli.UserError(f"--resume: checkpoint {self.path / str(step)} is damaged "
                                    f"({type(e).__name__}); nothing was changed") from None
            found.update(d)
            return True

        if not multihost.share(restore):
            return None
        d = multihost.broadcast(found or _as_numpy(like))
        return ga.GAState(**{k: jnp.asarray(v) for k, v in d.items()})


def _as_numpy(state: ga.GAState) -> dict:
    return {f.name: np.asarray(getattr(state, f.name)) for f in dataclasses.fields(state)}
