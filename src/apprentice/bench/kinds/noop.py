"""The ``noop`` kind: a cell that sleeps, keeps a core busy, or fails: the executor's own cost.

A cell leaves its score in its output (``score.json``) and reads those of the cells it runs
after (``[after]``) into ``inputs``: what the tests of dependent cells check.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from apprentice.bench.suite import CellKind, register_kind
from apprentice.errors import UserError

if TYPE_CHECKING:
    from apprentice.bench.suite import Cell, Suite


def _check_noop(suite: Suite, where: str) -> None:
    for learner, given in suite.settings.items():
        for key in ("sleep", "spin"):
            value = given.get(key, 0.0)
            if not isinstance(value, int | float) or value < 0:
                raise UserError(f"{where}: [settings.{learner}] {key} must be seconds >= 0")


def _run_noop(suite: Suite, cell: Cell, shared: Any) -> dict[str, Any]:
    time.sleep(float(cell.settings.get("sleep", 0.0)))
    end = time.process_time() + float(cell.settings.get("spin", 0.0))
    while time.process_time() < end:  # a core kept busy, as a real cell keeps it
        pass
    if cell.settings.get("fail"):
        raise RuntimeError("this cell fails on purpose (its suite sets fail = true)")
    digest = hashlib.sha1(cell.key.encode()).digest()
    score = digest[0] / 255.0
    if cell.output is not None:
        (Path(cell.output) / "score.json").write_text(json.dumps({"score": score}))
    inputs = [json.loads((Path(f) / "score.json").read_text())["score"] for f in cell.inputs]
    out = {"score": score, "pid": os.getpid(), "python": sys.version.split()[0]}
    return {**out, "inputs": inputs} if cell.after else out


register_kind(
    CellKind(
        name="noop",
        summary="a cell that only sleeps (or fails): the executor's own cost, and its tests",
        axes={"task": str, "learner": str, "seed": int, "demos": int},
        required=("seed",),
        settings={
            "sleep": "seconds to sleep",
            "spin": "CPU seconds to keep a core busy",
            "fail": "raise an error instead of a score",
        },
        references={},
        metric="score",
        check=_check_noop,
        run=_run_noop,
        after="its inputs are their scores",
    )
)
