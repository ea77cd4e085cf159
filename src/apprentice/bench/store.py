"""The results store of a suite run: one JSON line per finished cell, nothing ever lost.

A run folder (``--out``) holds:

- ``records.jsonl``: one line per cell as it ends, ``status`` ``ok`` (with its ``result``) or
  ``failed`` (with its ``error``), the cell's grid point, settings, seed, wall time, host and
  the versions that ran it. Each line is written with one ``write`` and flushed to disk before
  the next cell's, so a killed run leaves at most a torn last line, which the next run cuts
  off (and runs that cell again);
- ``suite.json``: the suite the records belong to, so ``apprentice bench report DIR`` needs no
  file;
- ``shared/``: what the cells of a task share (the expert's policy files, the random and
  expert returns), so a rerun trains no expert twice;
- ``cells/KEY/``: a running cell's checkpoints (cells whose learner saves them: the
  off-policy imitation learners), removed when its record is written; a cell stopped with the
  run (a session's end, a killed machine) continues from them when the suite runs again;
- ``outputs/KEY/``: what a finished cell left for the cells that run after it (a suite's
  ``[after]``: a policy folder), so a rerun's dependents read it without running it again;
- ``.lock``: held while a run writes, so two runs never write one folder.

A rerun skips every cell whose latest record is ``ok``; failed cells run again.
"""

from __future__ import annotations

import base64
import fcntl
import json
import os
import shutil
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from apprentice._fs import read_json, write_atomic
from apprentice.errors import DataError, UserError

RECORDS = "records.jsonl"


class Store:
    """The records of one run folder (see the module docstring)."""

    def __init__(self, folder: str | Path) -> None:
        self.folder = Path(folder)
        self.path = self.folder / RECORDS

    def records(self) -> list[dict[str, Any]]:
        """Every complete record, in the order written (a torn last line is left out)."""
        if not self.path.is_file():
            return []
        out = []
        lines = self.path.read_bytes().split(b"\n")
        for number, line in enumerate(lines[:-1], 1):  # the part after the last newline is torn
            if not line.strip():
                continue
            try:
                out.append(json.loads(line.decode("utf-8")))
            except (json.JSONDecodeError, UnicodeDecodeError) as exc:
                raise DataError(
                    f"{self.path}:{number}: not a record ({exc}); remove that line to go on"
                ) from exc
        return out

    def latest(self) -> dict[str, dict[str, Any]]:
        """Each cell's latest record, by key."""
        return {r["key"]: r for r in self.records() if "key" in r}

    def finished(self) -> set[str]:
        """Keys of the cells whose latest record is ``ok``."""
        return {k for k, r in self.latest().items() if r.get("status") == "ok"}

    def append(self, record: Mapping[str, Any]) -> None:
        """Add one record: one ``write`` of one line, flushed to disk before returning."""
        line = (json.dumps(record, sort_keys=True, default=_plain) + "\n").encode()
        self.folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o644)
        try:
            _cut_torn_tail(fd)
            os.write(fd, line)
            os.fsync(fd)
        finally:
            os.close(fd)

    # -- what the cells of a group share --------------------------------------------------
    def shared(self, group: str) -> dict[str, Any] | None:
        """What an earlier run saved of a group's ``prepare`` (None if nothing)."""
        path = self._shared_path(group)
        if not path.is_file():
            return None
        data = read_json(path, hint="remove it, and the next run prepares the group again")
        files = {k: base64.b64decode(v) for k, v in data.pop("files", {}).items()}
        return {**data, "files": files}

    def save_shared(self, group: str, shared: Mapping[str, Any], keys: tuple[str, ...]) -> None:
        """Keep ``keys`` of a group's prepared values (files as base64), atomically."""
        kept: dict[str, Any] = {k: shared[k] for k in keys if k in shared}
        if "files" in kept:
            kept["files"] = {k: base64.b64encode(v).decode() for k, v in kept["files"].items()}
        path = self._shared_path(group)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, json.dumps({"group": group, **kept}, sort_keys=True) + "\n")

    def _shared_path(self, group: str) -> Path:
        slug = "".join(c if c.isalnum() or c in "-_." else "_" for c in group)
        return self.folder / "shared" / f"{slug}.json"

    # -- cells' checkpoints -----------------------------------------------------------------
    def cell_folder(self, key: str) -> Path:
        """Where the cell ``key`` keeps checkpoints while it runs (``cells/KEY``; not made)."""
        return self.folder / "cells" / key

    def drop_cell_folder(self, key: str) -> None:
        """Remove a recorded cell's checkpoints: a rerun of the suite skips the cell."""
        shutil.rmtree(self.cell_folder(key), ignore_errors=True)

    # -- what cells leave for the cells that run after them -------------------------------
    def output_folder(self, key: str) -> Path:
        """Where the output of the cell ``key`` is kept (``outputs/KEY``)."""
        return self.folder / "outputs" / key

    def has_output(self, key: str) -> bool:
        """Whether the cell ``key`` left an output (perhaps empty) here."""
        return self.output_folder(key).is_dir()

    def output(self, key: str) -> dict[str, bytes]:
        """The cell's output: its files by path relative to its folder."""
        return read_files(self.output_folder(key))

    def save_output(self, key: str, files: Mapping[str, bytes]) -> None:
        """Keep a cell's output (replacing an older one), whole or not at all."""
        final = self.output_folder(key)
        tmp = final.with_name(f".{key}.partial")
        shutil.rmtree(tmp, ignore_errors=True)
        write_files(tmp, files)
        shutil.rmtree(final, ignore_errors=True)
        tmp.rename(final)

    # -- the suite ------------------------------------------------------------------------
    def suite(self) -> dict[str, Any] | None:
        """The suite the folder's records belong to (None for a new folder)."""
        path = self.folder / "suite.json"
        if not path.is_file():
            return None
        data = read_json(path, hint="give the --out of an apprentice bench run")
        if not isinstance(data, dict):
            raise DataError(f"{path}: not a suite; give the --out of an apprentice bench run")
        return data

    def save_suite(self, suite: Mapping[str, Any]) -> None:
        """Record the suite; a folder holds one suite's records (a changed grid is fine).

        A cell's key holds its grid point, settings and dependencies but not the suite's
        ``[references]`` (the worlds, expert and episodes it is measured against), so records
        measured against other references are refused rather than reused.
        """
        old = self.suite()
        if old is not None and old.get("name") != suite.get("name"):
            raise UserError(
                f"{self.folder} holds the records of suite {old.get('name')!r}, not "
                f"{suite.get('name')!r}; give another --out"
            )
        if old is not None and self.records():
            before = old.get("references", {})
            now = json.loads(json.dumps(suite.get("references", {})))
            changed = sorted(k for k in {*before, *now} if before.get(k) != now.get(k))
            if changed:
                raise UserError(
                    f"{self.folder}: the suite's [references] {changed[0]} changed since its "
                    "records were measured (the records would be reused as if measured "
                    "against it); give another --out"
                )
        self.folder.mkdir(parents=True, exist_ok=True)
        write_atomic(self.folder / "suite.json", json.dumps(suite, indent=1) + "\n")

    @contextmanager
    def writing(self) -> Iterator[None]:
        """Hold the folder's lock: a second run writing the same folder is refused."""
        self.folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.folder / ".lock", os.O_RDWR | os.O_CREAT, 0o644)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise UserError(
                    f"another apprentice bench is writing {self.folder}; wait for it or give "
                    "another --out"
                ) from None
            yield
        finally:
            os.close(fd)


def read_files(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` by its path relative to it (a folder sent to another machine)."""
    return {
        p.relative_to(root).as_posix(): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def write_files(root: Path, files: Mapping[str, bytes]) -> None:
    """Write what :func:`read_files` read into ``root`` (made if missing)."""
    root.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        path = root / name
        if not path.resolve().is_relative_to(root.resolve()):
            raise DataError(f"a cell's output names {name!r}, outside its folder")
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)


def _cut_torn_tail(fd: int) -> None:
    """Cut a last line a killed run left half written (it has no newline)."""
    size = os.lseek(fd, 0, os.SEEK_END)
    if size == 0:
        return
    os.lseek(fd, max(0, size - 1), os.SEEK_SET)
    if os.read(fd, 1) == b"\n":
        return
    chunk, end = 65536, size
    while end > 0:
        start = max(0, end - chunk)
        os.lseek(fd, start, os.SEEK_SET)
        data = os.read(fd, end - start)
        cut = data.rfind(b"\n")
        if cut >= 0:
            os.ftruncate(fd, start + cut + 1)
            return
        end = start
    os.ftruncate(fd, 0)


def _plain(value: Any) -> Any:
    """NumPy scalars and arrays, and tuples, as JSON."""
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON")
