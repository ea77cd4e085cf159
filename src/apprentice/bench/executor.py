"""Running a suite's cells as Ray tasks, on this machine or on a cluster, into a results store.

Without an address, a local Ray is started on this machine's cores (one worker per core unless
``workers`` says otherwise) and stopped at the end; with one, the cells run on that cluster.
Each cell is one Ray task of ``kind.cpus`` CPUs (learners that train faster on several torch
threads, SAC, TD3 and CrossQ, take the cell's share of the cores: :func:`cell_threads`, named
in its record); the cells of a task wait for that task's ``prepare`` (its expert,
demonstrations and references), which runs once and is kept in the run folder. The driver writes each cell's record as it ends (workers on other
machines need no shared disk). A cell that raises, or whose worker or node dies, is retried
``suite.retries`` times by Ray, then recorded as failed; the suite goes on.

A cell that runs after others (a suite's ``[after]``) is submitted once they have ended: the
files each left (its ``output``, sent back to the driver and kept in the run folder) are handed
to it, so it may run on another machine. Its dependencies run first even where the run was not
asked for them (``--only``); a finished one is not run again, unless its output is missing.
When a dependency fails, its dependents are recorded as failed, naming it, without running.
"""

from __future__ import annotations

import contextlib
import os
import platform
import socket
import sys
import tempfile
import time
import traceback
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from apprentice.bench import kinds
from apprentice.bench.store import Store, read_files, write_files
from apprentice.bench.suite import Cell, Suite
from apprentice.errors import UserError
from apprentice.progress import is_quiet

LOOPBACK = "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"
"""Ray's setting that keeps a one-machine Ray on 127.0.0.1 (read when ray is first imported):
Ray otherwise binds its ports on the machine's network address, for nodes that never come."""
_ENV = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "APPRENTICE_QUIET": "1"}
"""What every worker runs with: one thread per cell outside training, no progress bars."""
THREADS = "APPRENTICE_THREADS"
"""The cap on a learner's torch threads (:func:`apprentice.rl.learner.auto_threads`): what
:func:`cell_threads` gives each cell; a record names it (``threads``)."""


@dataclass(frozen=True)
class Outcome:
    """What a call of :func:`run_suite` did."""

    cells: int
    """Cells in the suite (as asked: --quick, --seeds)."""
    skipped: int
    """Cells already finished in the folder."""
    ran: int
    failed: int
    wall_s: float


def versions() -> dict[str, str]:
    """The versions a record carries."""
    from importlib import metadata

    try:
        ours = metadata.version("apprentice")
    except metadata.PackageNotFoundError:  # pragma: no cover - run from a bare source tree
        ours = "unknown"
    out = {"apprentice": ours, "python": platform.python_version()}
    for name in ("torch", "gymnasium", "numpy", "ray"):
        module = sys.modules.get(name)
        if module is not None:
            out[name] = str(getattr(module, "__version__", ""))
    return out


def _host() -> str:
    return f"{socket.gethostname()} ({platform.machine()})"


def _prepare_task(suite: Suite, cell: Cell, cached: Mapping[str, Any] | None) -> dict[str, Any]:
    """A group's shared values, on a worker."""
    _one_thread()
    kind = kinds.get(suite.kind)
    assert kind.prepare is not None
    return kind.prepare(suite, cell, cached)


def _cell_task(
    suite: Suite, cell: Cell, shared: Any, inputs: Sequence[Mapping[str, bytes]] = ()
) -> dict[str, Any]:
    """One cell, on a worker: its result, wall time, host, versions and output files.

    ``inputs`` are the outputs of the cells it runs after, written to folders here.
    """
    import ray

    _one_thread()
    with tempfile.TemporaryDirectory(prefix="apprentice-bench-cell-") as tmp:
        folders = []
        for i, files in enumerate(inputs):
            write_files(Path(tmp) / f"input-{i}", files)
            folders.append(str(Path(tmp) / f"input-{i}"))
        (Path(tmp) / "output").mkdir()
        cell = replace(cell, inputs=tuple(folders), output=str(Path(tmp) / "output"))
        start = time.perf_counter()
        result = kinds.get(suite.kind).run(suite, cell, shared)
        wall = time.perf_counter() - start
        output = read_files(Path(tmp) / "output")
    return {
        "result": result,
        "wall_s": wall,
        "host": _host(),
        "node": ray.get_runtime_context().get_node_id(),
        "versions": versions(),
        "threads": int(os.environ.get(THREADS, "1")),
        "output": output,
    }


def with_dependencies(cells: Sequence[Cell]) -> list[Cell]:
    """``cells`` and every cell they run after, each once, each after its dependencies."""
    out: dict[str, Cell] = {}

    def add(cell: Cell) -> None:
        for dep in cell.after:
            add(dep)
        out.setdefault(cell.key, cell)

    for cell in cells:
        add(cell)
    return list(out.values())


def _todo(cells: Sequence[Cell], store: Store) -> list[Cell]:
    """The cells to run: those not finished, and the finished ones whose output lacks.

    A finished cell runs again when a cell to run reads its output and the folder has none
    (``cells`` are in dependency order).
    """
    done = store.finished()
    keys = {c.key for c in cells if c.key not in done}
    for cell in reversed(cells):  # a dependent before its dependencies
        if cell.key in keys:
            keys.update(d.key for d in cell.after if not store.has_output(d.key))
    return [c for c in cells if c.key in keys]


def _one_thread() -> None:
    """One torch thread outside training; a learner takes up to :data:`THREADS` as it trains.

    Workers also run with OMP_NUM_THREADS=1, read at import.
    """
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


def _error_text(exc: BaseException) -> str:
    """The last line of a cell's error: what went wrong, not Ray's wrapping."""
    cause = getattr(exc, "cause", None)
    if isinstance(cause, BaseException):
        exc = cause
    text = "".join(traceback.format_exception_only(type(exc), exc)).strip()
    return text.splitlines()[-1][:500] if text else type(exc).__name__


def run_suite(
    suite: Suite,
    cells: Sequence[Cell],
    store: Store,
    *,
    address: str | None = None,
    workers: int | None = None,
    peers: Mapping[str, str] | None = None,
    progress: bool = True,
    echo: Any = None,
) -> Outcome:
    """Run every cell of ``cells`` not yet finished in ``store`` (see the module docstring).

    ``peers`` maps a peer library to its Python; ``echo(line)`` is called with one line per
    finished cell when no progress bar is shown (a log, a pipe).
    """
    start = time.perf_counter()
    kind = kinds.get(suite.kind)
    cells = with_dependencies(cells)
    with store.writing():
        store.save_suite(suite.to_dict())
        todo = _todo(cells, store)
        if not todo:
            return Outcome(len(cells), len(cells), 0, 0, time.perf_counter() - start)
        if not address:  # a local Ray listens on the loopback address only
            os.environ.setdefault(LOOPBACK, "0")
        try:
            import ray
        except ImportError:
            raise UserError(
                "apprentice bench runs cells on Ray: pip install 'apprentice[ray]'"
            ) from None
        env = {**_ENV, THREADS: str(cell_threads(address, workers))}
        for lib, python in (peers or {}).items():
            env[kinds.PEER_PYTHON.format(lib=lib.upper().replace("-", "_"))] = python
        os.environ.update({k: v for k, v in env.items() if k.startswith("APPRENTICE_PEER")})
        start_ray(ray, address, workers, env)
        try:
            failed = _drive(ray, suite, kind, todo, store, progress=progress, echo=echo)
        finally:
            ray.shutdown()
    return Outcome(
        len(cells), len(cells) - len(todo), len(todo), failed, time.perf_counter() - start
    )


def cell_threads(address: str | None, workers: int | None) -> int:
    """Torch threads a cell's learner may take: its share of the cores, one on a cluster.

    On a Ray of our own, ``--workers 1`` gives a cell every core, at most ``APPRENTICE_THREADS``
    where the driver runs with it set (two suites run at once on one machine must share it: each
    cell taking every core, two SAC cells on two cores ran more than 2.5x slower than on one each); on
    a cluster a cell has its one CPU.
    """
    from apprentice.rl.learner import thread_cap  # torch, for a run that starts cells only

    if address:
        return 1
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    share = max(1, (cores or 1) // max(1, workers or cores or 1))
    return min(share, thread_cap() or share)


def start_ray(ray: Any, address: str | None, workers: int | None, env: Mapping[str, str]) -> None:
    """Connect to the cluster at ``address``, or start a Ray of our own on ``workers`` CPUs.

    Its workers run with ``env``: on a cluster through a runtime env; on a Ray of our own by
    inheritance, set while Ray starts its raylet (a second faster, measured: a runtime env made
    each start about 1 s slower here).
    """
    init: dict[str, Any] = {"include_dashboard": False, "logging_level": "ERROR"}
    init["log_to_driver"] = False
    if address:
        ray.init(address=address, runtime_env={"env_vars": dict(env)}, **init)
        return
    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:  # a new Ray of our own, never one a `ray start` left running
        ray.init(address="local", num_cpus=workers or os.cpu_count() or 1, **init)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _drive(
    ray: Any,
    suite: Suite,
    kind: kinds.CellKind,
    todo: Sequence[Cell],
    store: Store,
    *,
    progress: bool,
    echo: Any,
) -> int:
    """Submit the groups' preparations and the cells; record each as it ends.

    A cell that runs after others is submitted once they have ended well.
    """
    options = {"max_retries": suite.retries, "retry_exceptions": True}
    prepare = ray.remote(_prepare_task).options(num_cpus=1, **options)
    cell_task = ray.remote(_cell_task).options(num_cpus=kind.cpus, **options)
    shared_refs: dict[str, Any] = {}
    preparing: dict[Any, str] = {}
    pending: dict[Any, Cell] = {}
    needed = {d.key for c in todo for d in c.after}
    """Cells whose output a cell of this run reads."""
    running = {c.key for c in todo}
    """Cells of this run not yet ended."""
    blocked = [c for c in todo if not _ready(c, running)]

    def submit(cell: Cell) -> None:
        group = kind.group(cell)
        if group is not None and kind.prepare is not None and group not in shared_refs:
            ref = prepare.remote(suite, cell, store.shared(group))
            shared_refs[group] = ref
            preparing[ref] = group
        shared = None if group is None else shared_refs.get(group)
        working = replace(cell, folder=str(store.cell_folder(cell.key)))
        inputs = [store.output(d.key) for d in cell.after]
        pending[cell_task.remote(suite, working, shared, inputs)] = cell

    for cell in todo:
        if cell not in blocked:
            submit(cell)
    failed = 0
    bar = _Bar(len(todo), progress and not is_quiet(), suite.name)

    def finish(record: dict[str, Any]) -> None:
        store.append(record)
        bar.advance()
        if echo is not None and not bar.shown:
            echo(_line(record, kind.metric, bar.done, len(todo)))

    with bar:
        while pending:
            waiting = list(preparing) + list(pending)
            ready, _ = ray.wait(waiting, num_returns=1, timeout=1.0)
            total_cpus = max(1.0, float(ray.cluster_resources().get("CPU", 1.0)))
            free = float(ray.available_resources().get("CPU", total_cpus))
            bar.status(running=round((total_cpus - free) / kind.cpus), failed=failed)
            for ref in ready:
                if ref in preparing:
                    group = preparing.pop(ref)
                    with contextlib.suppress(Exception):  # its cells record the error
                        store.save_shared(group, ray.get(ref), kinds.SAVED)
                    continue
                cell = pending.pop(ref)
                running.discard(cell.key)
                record = _record(suite, cell)
                try:
                    got = ray.get(ref)
                except Exception as exc:
                    record.update(status="failed", error=_error_text(exc))
                    failed += 1
                else:
                    output = got.pop("output", {})
                    if output or cell.key in needed:
                        store.save_output(cell.key, output)
                    record.update(status="ok", **got)
                finish(record)
                store.drop_cell_folder(cell.key)
                if record["status"] != "ok":
                    failed += _fail_dependents(suite, cell, record, blocked, running, finish)
                for later in [c for c in blocked if _ready(c, running)]:
                    blocked.remove(later)
                    submit(later)
                bar.status(running=round((total_cpus - free) / kind.cpus), failed=failed)
    return failed


def _ready(cell: Cell, running: set[str]) -> bool:
    """Whether every cell ``cell`` runs after has ended well in this run or an earlier one."""
    return not any(d.key in running for d in cell.after)


def _fail_dependents(
    suite: Suite,
    cell: Cell,
    record: Mapping[str, Any],
    blocked: list[Cell],
    running: set[str],
    finish: Any,
) -> int:
    """Record every cell that runs after the failed ``cell`` (through others too) as failed."""
    count = 0
    for later in [c for c in blocked if any(d.key == cell.key for d in c.after)]:
        if later not in blocked:  # recorded already, through another failed dependency
            continue
        blocked.remove(later)
        running.discard(later.key)
        failed = _record(suite, later)
        failed.update(
            status="failed",
            error=f"not run: the cell it runs after, {cell.label}, failed: {record['error']}",
        )
        finish(failed)
        count += 1 + _fail_dependents(suite, later, failed, blocked, running, finish)
    return count


def _record(suite: Suite, cell: Cell) -> dict[str, Any]:
    out = {
        "key": cell.key,
        "suite": suite.name,
        "kind": suite.kind,
        "cell": dict(cell.params),
        "settings": dict(cell.settings),
        "seed": cell.params.get("seed"),
        "finished": datetime.now(UTC).isoformat(timespec="seconds"),
    }
    if cell.after:
        out["after"] = [d.key for d in cell.after]
    return out


def _line(record: Mapping[str, Any], metric: str, done: int, total: int) -> str:
    cell = Cell(record["suite"], record["kind"], record["cell"], record["settings"])
    if record["status"] == "ok":
        value = record["result"].get(metric)
        shown = f"{metric} {value:.3f}" if isinstance(value, int | float) else "done"
        return f"[{done}/{total}] {cell.label}: {shown} ({record['wall_s']:.1f} s)"
    return f"[{done}/{total}] {cell.label}: failed: {record['error']}"


class _Bar:
    """The progress bar over cells: done, running, failed, time left."""

    def __init__(self, total: int, enabled: bool, name: str) -> None:
        from rich.console import Console

        self.total, self.done = total, 0
        console = Console(stderr=True)
        self.shown = enabled and console.is_terminal
        self._bar: Any = None
        if self.shown:
            from rich.progress import (
                BarColumn,
                MofNCompleteColumn,
                Progress,
                TextColumn,
                TimeElapsedColumn,
                TimeRemainingColumn,
            )

            self._bar = Progress(
                TextColumn(f"{name} cells"),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("{task.fields[status]}"),
                TimeElapsedColumn(),
                TextColumn("left"),
                TimeRemainingColumn(),
                console=console,
                transient=False,
            )
            self._task = self._bar.add_task("cells", total=total, status="")

    def __enter__(self) -> _Bar:
        if self._bar is not None:
            self._bar.__enter__()
        return self

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.__exit__(None, None, None)

    def advance(self) -> None:
        self.done += 1
        if self._bar is not None:
            self._bar.advance(self._task)

    def status(self, *, running: int, failed: int) -> None:
        if self._bar is not None:
            text = f"running {running}, failed {failed}"
            self._bar.update(self._task, status=text)
