"""Progress bars for long work, built on rich; silenced with ``APPRENTICE_QUIET=1`` or ``quiet()``."""

from __future__ import annotations

import os
from types import TracebackType

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.progress import Progress as _RichProgress

_QUIET = False


def set_quiet(value: bool = True) -> None:
    """Silence (or restore) every progress bar of this process."""
    global _QUIET
    _QUIET = value


def is_quiet() -> bool:
    """Whether progress bars are silenced, by :func:`set_quiet` or ``APPRENTICE_QUIET=1``."""
    return _QUIET or os.environ.get("APPRENTICE_QUIET", "") not in ("", "0")


class Progress:
    """A single progress bar, written to stderr: ``with Progress(total=n) as bar: bar.advance()``.

    Shown only when stderr is a terminal, so logs and pipes get no bar residue.
    """

    def __init__(
        self, total: float, description: str, *, unit: str = "", disable: bool = False
    ) -> None:
        self._disabled = disable or is_quiet()
        self._total = total
        self._description = description
        self._unit = unit
        self._bar: _RichProgress | None = None
        self._task = TaskID(0)

    def __enter__(self) -> Progress:
        console = Console(stderr=True)
        if not self._disabled and console.is_terminal:  # bars are for people at a terminal
            self._bar = _RichProgress(
                TextColumn("[progress.description]{task.description}"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn(self._unit),
                TimeElapsedColumn(),
                TimeRemainingColumn(),
                console=console,
                transient=True,
            )
            self._bar.__enter__()
            self._task = self._bar.add_task(self._description, total=self._total)
        return self

    def advance(self, amount: float = 1) -> None:
        """Move the bar forward by ``amount``."""
        if self._bar is not None:
            self._bar.advance(self._task, amount)

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if self._bar is not None:
            self._bar.__exit__(exc_type, exc, tb)
