"""Run logging: TensorBoard event files for training and evaluation runs."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType
from typing import Any


class RunLog:
    """Scalars and text written as TensorBoard events under ``log_dir``.

    ``RunLog(None)`` logs nothing, so callers need no ``if`` around each call.
    View with ``tensorboard --logdir DIR``.
    """

    def __init__(self, log_dir: str | os.PathLike[str] | None) -> None:
        self.log_dir = None if log_dir is None else Path(log_dir)
        self._writer: Any = None
        if self.log_dir is not None:
            from torch.utils.tensorboard import SummaryWriter

            self.log_dir.mkdir(parents=True, exist_ok=True)
            self._writer = SummaryWriter(log_dir=str(self.log_dir))

    def scalar(self, tag: str, value: float, step: int) -> None:
        """Log one scalar at ``step``."""
        if self._writer is not None:
            self._writer.add_scalar(tag, float(value), global_step=step)

    def scalars(self, values: Mapping[str, float], step: int, *, prefix: str = "") -> None:
        """Log several scalars at ``step``, each under ``prefix + name``."""
        for name, value in values.items():
            self.scalar(prefix + name, value, step)

    def text(self, tag: str, text: str, step: int = 0) -> None:
        """Log a piece of text (a config, a note)."""
        if self._writer is not None:
            self._writer.add_text(tag, text, global_step=step)

    def close(self) -> None:
        """Flush and close the event file."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def __enter__(self) -> RunLog:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
