"""A run's folder (``--out``): checked before anything in it changes, then written atomically.

Every run writes the same layout (each entry only where the run has it)::

    out/args.json    the command's arguments, so that --resume needs only --out
    out/policy/      the trained policy (load_policy; ``--expert out`` of any verb)
    out/reward/      the learned reward (load_reward; ``expert train --reward out/reward``)
    out/checkpoint/  expert training: the learner, for --resume (load_learner)
    out/rounds/      DAgger and SMILe: every round's labeled data and policy, for --resume
    out/runs/        TensorBoard events
    out/reward.png   grid worlds: true and learned reward, value map with the policy's arrows
    out/curve.png    IRL: a figure per iteration (EVD, margin, fitness, feature gap)
    out/train.json   the run's result (:class:`~apprentice.runs.result.RunResult`), written last

Files are replaced whole (a reader sees the old one or the new, never half), and a folder holding
anything else is never cleared: it was not written by apprentice.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path
from typing import Any

from apprentice._fs import write_atomic
from apprentice.errors import DataError, UserError

ENTRIES = frozenset(
    {
        "args.json",
        "train.json",
        "policy",
        "reward",
        "checkpoint",
        "rounds",
        "runs",
        "reward.png",
        "curve.png",
        "teams.json",
        "matrix.png",
        "matrix.md",
    }
)
"""What a run writes into its folder."""
RESUMABLE = ("checkpoint", "rounds")
"""Entries an interrupted run leaves to continue from."""


class RunFolder:
    """The folder ``path`` of a run; nothing is written until :meth:`start`."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    @property
    def entries(self) -> set[str]:
        """Names of what the folder holds (empty when it does not exist)."""
        return {p.name for p in self.path.iterdir()} if self.path.is_dir() else set()

    def _check_not_a_file(self) -> None:
        if self.path.exists() and not self.path.is_dir():
            raise UserError(f"{self.path}: is a file; give --out a folder")

    def check_new(self, *, overwrite: bool) -> None:
        """A new run may start here: the folder is empty, or ``overwrite`` and apprentice's."""
        self._check_not_a_file()
        entries = self.entries
        if entries and not overwrite:
            hint = any(name in entries for name in RESUMABLE)
            raise UserError(
                f"{self.path}: already exists; choose another --out, pass --overwrite"
                + (", or --resume to continue the run saved there" if hint else "")
            )
        if entries - ENTRIES:
            raise UserError(f"{self.path}: exists and was not written by apprentice; not replaced")

    def check_resumable(self, needed: str) -> None:
        """An interrupted run is here to continue from ``needed`` (an entry), and not finished."""
        self._check_not_a_file()
        if not (self.path / needed).exists():
            raise UserError(f"{self.path}: no interrupted run to resume (no {needed} there)")
        if (self.path / "train.json").is_file() and not self.stopped_early():
            raise UserError(
                f"{self.path}: the run there is finished, nothing to resume; pass --overwrite to "
                "train it again"
            )

    def stopped_early(self) -> bool:
        """Whether the finished run here was stopped by ``--time`` or ``--target`` (resumable)."""
        try:
            done = json.loads((self.path / "train.json").read_text())
        except (OSError, json.JSONDecodeError, UnicodeDecodeError):
            return False
        figures = done.get("figures") if isinstance(done, dict) else None
        return isinstance(figures, dict) and figures.get("stopped") in ("time", "target")

    def saved_args(self) -> dict[str, Any] | None:
        """The arguments the run was started with (``args.json``), None if it has none."""
        file = self.path / "args.json"
        if not file.is_file():
            return None
        try:
            saved: dict[str, Any] = json.loads(file.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise DataError(
                f"{file}: unreadable ({exc}); start a new run with --overwrite"
            ) from exc
        return saved

    def start(self, args: dict[str, Any], *, resume: bool) -> None:
        """Begin the run: a new one clears the folder first (never a mix of two runs)."""
        if not resume:
            for path in (self.path / name for name in self.entries):
                if path.is_dir():
                    shutil.rmtree(path)
                else:
                    path.unlink()
        self.path.mkdir(parents=True, exist_ok=True)
        self.write_json("args.json", args)

    def log_dir(self, name: str) -> Path:
        """A new TensorBoard folder for this attempt of the run, under ``runs/``."""
        return self.path / "runs" / time.strftime(f"{name}-%Y%m%d-%H%M%S")

    def write_json(self, name: str, data: Any) -> Path:
        """Write ``data`` as ``name`` in the folder, atomically."""
        path = self.path / name
        write_atomic(path, json.dumps(data, indent=2, default=str) + "\n")
        return path
