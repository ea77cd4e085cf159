"""Suites as data: a grid of cells declared in a TOML file, checked before anything runs.

A suite file names a cell kind (:mod:`apprentice.bench.kinds`: what one cell runs and what it
measures) and the grid of its cells::

    name = "classic-imitation"
    title = "BC, DAgger, SMILe, GAIL and AIRL on classic control"
    kind = "imitation"

    [grid]                       # every combination is one cell
    task = ["CartPole-v1", "Acrobot-v1", "MountainCar-v0"]
    learner = ["bc", "dagger", "smile", "gail", "airl"]
    demos = [1, 4, 7, 10]
    seed = [0, 1, 2, 3, 4]

    [quick]                      # --quick: these axes replace the grid's
    task = ["CartPole-v1"]

    [settings.gail]              # what every cell of a learner gets (the kind lists the fields)
    steps = 200_000
    tasks = ["CartPole-v1"]      # any kind with a task axis: only these tasks of the grid

    [references]                 # what the kind measures scores against
    expert = "preset"

    [[published]]                # figures quoted beside ours in the report
    task = "CartPole-v1"
    learner = "bc"
    demos = 1
    score = 0.29
    source = "the GAIL paper's Figure 1"

    [[peers]]                    # the library a user would pick instead, run as cells too
    lib = "imitation"
    version = "1.0.1"
    learners = ["bc", "dagger", "gail", "airl"]

A kind whose cells read another cell's output (``teams``: BC on the PPO row's won games) also
takes ``[after]``: a learner's cells run after the cell at their own grid point with the axes
it names changed, and read what that cell left (its policy)::

    [after]
    bc = "ppo"                           # the cell of learner ppo at the same task and seed
    gail = { learner = "ppo", seed = 0 } # every gail cell reads the ppo cell of seed 0
    both = ["ppo", "trpo"]               # several, read in this order

The executor runs a cell's dependencies first (cells the run was not asked for included), keeps
each one's output in the run folder, so a rerun reuses a finished dependency, and records the
dependents of a failed cell as failed, naming it. A dependency outside the grid, or a cycle, is
refused when the file is loaded.

The suites of the README's tables ship in the package (``apprentice bench list``); any other
file is given by its path. :func:`load_suite` refuses an unknown field, axis, task or learner
in one line, so that a typo never costs a night of cells.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from apprentice._fs import read_text
from apprentice.errors import UserError

FIELDS = {
    "name": "the suite's name (records and reports carry it)",
    "title": "one line on what it measures",
    "about": "the protocol, in a paragraph (the report's first section)",
    "kind": "the cell kind: what one cell runs",
    "grid": "the axes of the grid, each a list",
    "quick": "axes that --quick puts in place of the grid's",
    "settings": "per learner (or '*' for all): the kind's settings of its cells, and tasks: "
    "the only tasks of the grid its cells run",
    "references": "what scores are measured against (the kind lists the fields)",
    "published": "figures quoted beside ours: task, learner, demos, score, source",
    "peers": "other libraries run as cells: lib, version, learners, tasks, demos",
    "retries": "how often a failed cell is retried before it is recorded as failed",
    "columns": "figures of a cell's result the report shows beside the score (means over seeds)",
    "ratios": "columns the report also gives as apprentice's mean over each peer's (a column "
    "per peer, e.g. ratios = ['steps_per_second'])",
    "after": "per learner: the cells its cells run after and read the output of (see above)",
}
"""Top-level fields of a suite file and what each holds."""
PUBLISHED_FIELDS = ("task", "learner", "demos", "score", "source")
PEER_FIELDS = ("lib", "version", "learners", "tasks", "demos", "about")
LIB = "apprentice"
"""The ``lib`` of our own cells."""
TASKS = "tasks"
"""A learner's setting in any kind with a ``task`` axis: the only tasks its cells run (a row the
others' tasks cannot or need not have). It picks cells and is not part of their settings."""


@dataclass(frozen=True)
class Peer:
    """Another library run on some of a suite's cells (in its own Python, found by a setting)."""

    lib: str
    version: str = ""
    learners: tuple[str, ...] = ()
    """Our learners whose cells it runs with its own of the same name; ``ours=theirs`` runs
    its ``theirs`` on the cells of our ``ours`` (``maxent=mce``)."""
    tasks: tuple[str, ...] | None = None
    """None: every task of the grid."""
    demos: tuple[int, ...] | None = None
    """None: every number of demonstrations of the grid."""
    about: str = ""

    def theirs(self, learner: Any) -> str | None:
        """The peer's learner for the cells of our ``learner`` (None: it runs none)."""
        for entry in self.learners:
            ours, _, their = entry.partition("=")
            if ours == learner:
                return their or ours
        return None

    def covers(self, params: Mapping[str, Any]) -> bool:
        """Whether this peer runs the cell of ``params``."""
        return (
            self.theirs(params.get("learner")) is not None
            and (self.tasks is None or params.get("task") in self.tasks)
            and (self.demos is None or params.get("demos") in self.demos)
        )


@dataclass(frozen=True)
class Cell:
    """One cell of a suite: a point of its grid, for one library, with its settings."""

    suite: str
    kind: str
    params: Mapping[str, Any]
    """The grid point: ``task``, ``learner``, ``demos``, ``seed``, ... and ``lib``."""
    settings: Mapping[str, Any] = field(default_factory=dict)
    """The kind's settings of this cell (from the suite's ``[settings]``)."""
    folder: str | None = field(default=None, compare=False)
    """Where the cell may keep checkpoints for a rerun to continue from (the run sets it; not
    part of the cell's :attr:`key`)."""
    after: tuple[Cell, ...] = ()
    """The cells this one runs after and reads the output of (the suite's ``[after]``)."""
    inputs: tuple[str, ...] = field(default=(), compare=False)
    """Where, on the worker, the output of each of :attr:`after` lies (the run sets it)."""
    output: str | None = field(default=None, compare=False)
    """A folder, on the worker, for what the cells that run after this one read (the run sets
    it; what the cell leaves there is kept in the run folder)."""

    @property
    def key(self) -> str:
        """What identifies the cell's result: its kind, grid point, settings and dependencies.

        The suite's name is not part of it, so a cell that two suites share is run once in a
        folder that holds both. A dependency's key is part of it: a changed dependency is a new
        cell.
        """
        body: dict[str, Any] = {"kind": self.kind, "params": self.params, "settings": self.settings}
        if self.after:
            body["after"] = [c.key for c in self.after]
        text = json.dumps(body, sort_keys=True)
        return hashlib.sha1(text.encode()).hexdigest()[:16]

    @property
    def label(self) -> str:
        """``CartPole-v1 gail demos=4 seed=0`` (and the library, for a peer's cells)."""
        p = dict(self.params)
        lib = p.pop("lib", LIB)
        parts = [str(p.pop(k)) for k in ("task", "learner") if k in p]
        parts += [f"{k}={v}" for k, v in p.items()]
        return " ".join(parts) + ("" if lib == LIB else f" ({lib})")


@dataclass(frozen=True)
class Suite:
    """A suite file, checked (see the module docstring)."""

    name: str
    title: str
    kind: str
    grid: Mapping[str, tuple[Any, ...]]
    quick: Mapping[str, tuple[Any, ...]] = field(default_factory=dict)
    settings: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    references: Mapping[str, Any] = field(default_factory=dict)
    published: tuple[Mapping[str, Any], ...] = ()
    peers: tuple[Peer, ...] = ()
    about: str = ""
    retries: int = 2
    columns: tuple[str, ...] = ()
    ratios: tuple[str, ...] = ()
    after: Mapping[str, tuple[Mapping[str, Any], ...]] = field(default_factory=dict)
    """learner -> the axes changed to reach each cell its cells run after."""
    source: str = ""
    """Where it was read from."""

    def settings_for(self, learner: str | None) -> dict[str, Any]:
        """The settings of a learner's cells: ``[settings."*"]`` updated by its own table."""
        out = dict(self.settings.get("*", {}))
        if learner is not None:
            out.update(self.settings.get(learner, {}))
        return out

    def cells(
        self,
        *,
        quick: bool = False,
        seeds: Sequence[int] | None = None,
        peers: Sequence[str] = (),
        only: Mapping[str, Sequence[str]] | None = None,
    ) -> list[Cell]:
        """Every cell of the grid, and the cells of the peers named in ``peers``.

        ``quick`` takes the ``--quick`` grid; ``seeds``, when given, replace the grid's;
        ``only`` keeps, of each axis it names, the values it lists (written as text), which
        must be the grid's.
        """
        grid = dict(self.grid)
        if quick:
            grid.update(self.quick)
        if seeds is not None:
            grid["seed"] = tuple(seeds)
        for axis, wanted in (only or {}).items():
            if axis not in grid:
                raise UserError(
                    f"--only {axis}=...: suite {self.name!r} has no axis {axis!r} "
                    f"(its axes: {', '.join(grid)})"
                )
            held = {str(v): v for v in grid[axis]}
            missing = [w for w in wanted if w not in held]
            if missing:
                raise UserError(
                    f"--only {axis}={','.join(wanted)}: {', '.join(missing)} not in the "
                    f"{'quick ' if quick else ''}grid of suite {self.name!r} (its {axis}: "
                    f"{', '.join(held)})"
                )
            grid[axis] = tuple(held[w] for w in dict.fromkeys(wanted))
        axes = list(grid)
        out: list[Cell] = []
        libs = [(LIB, None), *((p.lib, p) for p in self.peers if p.lib in peers)]
        for values in itertools.product(*(grid[a] for a in axes)):
            params = dict(zip(axes, values, strict=True))
            settings = self.settings_for(params.get("learner"))
            tasks = settings.pop(TASKS, None)
            if tasks is not None and params.get("task") not in tasks:
                continue
            for lib, peer in libs:
                point = {**params, "lib": lib}
                if peer is not None:
                    if not peer.covers(params):
                        continue
                    point["learner"] = peer.theirs(params.get("learner"))
                after = self._after(params, ()) if peer is None else ()
                out.append(Cell(self.name, self.kind, point, dict(settings), after=after))
        return out

    def _after(self, params: Mapping[str, Any], chain: tuple[str, ...]) -> tuple[Cell, ...]:
        """The cells the cell at ``params`` runs after, each with its own; a cycle is refused."""
        out = []
        for change in self.after.get(str(params.get("learner")), ()):
            point = {**params, **change}
            label = Cell(self.name, self.kind, point).label
            here = (*chain, Cell(self.name, self.kind, params).label)
            if label in here:
                cycle = " -> ".join((*here[here.index(label) :], label))
                raise UserError(
                    f"{self.source or self.name}: [after] a cycle: {cycle}; a cell cannot run "
                    "after itself"
                )
            deps = self._after(point, here)
            settings = self.settings_for(point.get("learner"))
            settings.pop(TASKS, None)  # as the grid's own cell of that point
            out.append(Cell(self.name, self.kind, {**point, "lib": LIB}, settings, after=deps))
        return tuple(out)

    def to_dict(self) -> dict[str, Any]:
        """The suite as JSON (a run folder keeps it, so ``bench report`` needs no file)."""
        return {
            "name": self.name,
            "title": self.title,
            "about": self.about,
            "kind": self.kind,
            "grid": {k: list(v) for k, v in self.grid.items()},
            "quick": {k: list(v) for k, v in self.quick.items()},
            "settings": {k: dict(v) for k, v in self.settings.items()},
            "references": dict(self.references),
            "published": [dict(p) for p in self.published],
            "peers": [
                {
                    "lib": p.lib,
                    "version": p.version,
                    "learners": list(p.learners),
                    "tasks": None if p.tasks is None else list(p.tasks),
                    "demos": None if p.demos is None else list(p.demos),
                    "about": p.about,
                }
                for p in self.peers
            ],
            "retries": self.retries,
            "columns": list(self.columns),
            **({"ratios": list(self.ratios)} if self.ratios else {}),
            **(
                {"after": {k: [dict(c) for c in v] for k, v in self.after.items()}}
                if self.after
                else {}
            ),
            "source": self.source,
        }


@dataclass(frozen=True)
class CellKind:
    """One kind of cell (see the module docstring)."""

    name: str
    summary: str
    axes: Mapping[str, type]
    """Grid axes and the type of their values."""
    required: tuple[str, ...]
    settings: Mapping[str, str]
    """Fields of ``[settings.LEARNER]`` and what each sets."""
    references: Mapping[str, str]
    """Fields of ``[references]`` and what each sets."""
    metric: str
    """The figure the report aggregates (higher is better)."""
    check: Callable[[Suite, str], None]
    run: Callable[[Suite, Cell, Any], dict[str, Any]]
    group: Callable[[Cell], str | None] = field(default=lambda cell: None)
    """Cells with the same group share one ``prepare`` (None: nothing to share)."""
    prepare: Callable[[Suite, Cell, Mapping[str, Any] | None], dict[str, Any]] | None = None
    """``prepare(suite, first_cell, cached) -> shared``: ``cached`` is what an earlier run
    saved of it (:data:`SAVED` keys), so a rerun does not train the expert again."""
    cpus: float = 1.0
    after: str = ""
    """What a cell does with the output of the cells it runs after (empty: it reads none, and
    a suite of the kind may have no ``[after]``)."""


SAVED = ("files", "random", "expert", "expert_source")
"""Keys of a prepared group the run folder keeps (the expert's files, the references)."""
_KINDS: dict[str, CellKind] = {}


def register_kind(kind: CellKind) -> CellKind:
    """Add (or replace) a cell kind."""
    _KINDS[kind.name] = kind
    return kind


def get(name: str, where: str = "suite") -> CellKind:
    """The kind called ``name``; an error naming the file lists the kinds."""
    if name not in _KINDS:
        raise UserError(f"{where}: unknown kind {name!r}; kinds: {', '.join(sorted(_KINDS))}")
    return _KINDS[name]


def kinds() -> dict[str, CellKind]:
    """Every registered kind by name."""
    return dict(_KINDS)


def shipped() -> dict[str, str]:
    """The suites that ship with apprentice: name -> title."""
    out = {}
    for entry in sorted(resources.files("apprentice.bench").joinpath("suites").iterdir(), key=str):
        if entry.name.endswith(".toml"):
            data = tomllib.loads(entry.read_text())
            out[entry.name.removesuffix(".toml")] = str(data.get("title", ""))
    return out


def load_suite(name: str | Path) -> Suite:
    """The suite called ``name`` (one that ships) or in the file ``name``, checked."""
    path = Path(name)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise UserError(f"{path}: no such suite file")
        where = str(path)
        text = read_text(
            path,
            what="a suite file",
            hint=f"give a suite file (TOML text) or one of {', '.join(shipped())}",
        )
    else:
        entry = resources.files("apprentice.bench").joinpath("suites", f"{name}.toml")
        if not entry.is_file():
            raise UserError(
                f"unknown suite {str(name)!r}: give a .toml file or one of {', '.join(shipped())}"
            )
        where, text = f"{name} (shipped suite)", entry.read_text()
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{where}: not valid TOML ({exc})") from exc
    return suite_from_dict(data, where)


def suite_from_dict(data: Mapping[str, Any], where: str = "suite") -> Suite:
    """A :class:`Suite` from a parsed file (or a run folder's ``suite.json``), checked."""

    def fail(message: str) -> UserError:
        return UserError(f"{where}: {message}")

    unknown = sorted(set(data) - set(FIELDS))
    if unknown:
        raise fail(f"unknown field {unknown[0]!r}; a suite has {', '.join(FIELDS)}")
    for name in ("name", "title", "kind"):
        if not isinstance(data.get(name), str) or not data[name]:
            raise fail(f"{name!r} is required: {FIELDS[name]}")
    kind = get(data["kind"], where)
    grid = _axes(data.get("grid"), "grid", kind, where, required=True)
    quick = _axes(data.get("quick", {}), "quick", kind, where, required=False)
    settings = data.get("settings", {})
    if not isinstance(settings, Mapping) or not all(
        isinstance(v, Mapping) for v in settings.values()
    ):
        raise fail("[settings]: a table per learner, e.g. [settings.gail] steps = 200000")
    known = [*kind.settings, *([TASKS] if "task" in kind.axes else [])]
    tasks = (*grid.get("task", ()), *quick.get("task", ()))
    for learner, values in settings.items():
        bad = sorted(set(values) - set(known))
        if bad:
            raise fail(
                f"[settings.{learner}]: unknown field {bad[0]!r}; {kind.name} cells take "
                f"{', '.join(known) or 'none'}"
            )
        only = values.get(TASKS)
        if only is None:
            continue
        if not isinstance(only, list | tuple) or not only or any(t not in tasks for t in only):
            raise fail(
                f"[settings.{learner}] tasks: a list of the grid's tasks ({', '.join(tasks)}), "
                f"got {only!r}"
            )
    references = data.get("references", {})
    if not isinstance(references, Mapping):
        raise fail("[references] must be a table")
    bad = sorted(set(references) - set(kind.references))
    if bad:
        raise fail(
            f"[references]: unknown field {bad[0]!r}; {kind.name} suites take "
            f"{', '.join(kind.references) or 'none'}"
        )
    published = tuple(_published(p, where) for p in data.get("published", ()))
    peers = tuple(_peer(p, where) for p in data.get("peers", ()))
    retries = data.get("retries", 2)
    if not isinstance(retries, int) or retries < 0:
        raise fail(f"retries must be a whole number >= 0, got {retries!r}")
    columns = data.get("columns", [])
    if not isinstance(columns, list) or not all(isinstance(c, str) for c in columns):
        raise fail("columns is a list of result fields, e.g. columns = ['collision_rate']")
    ratios = data.get("ratios", [])
    if not isinstance(ratios, list) or not all(isinstance(c, str) for c in ratios):
        raise fail("ratios is a list of columns, e.g. ratios = ['steps_per_second']")
    if set(ratios) - set(columns):
        missing = sorted(set(ratios) - set(columns))[0]
        raise fail(f"ratios: {missing!r} is not one of the columns; add it to columns first")
    if ratios and not peers:
        raise fail("ratios compare apprentice with a peer's cells; the suite runs no [[peers]]")
    after = _after_table(data.get("after", {}), kind, grid, quick, where)
    suite = Suite(
        name=data["name"],
        title=data["title"],
        kind=kind.name,
        grid=grid,
        quick=quick,
        settings={k: dict(v) for k, v in settings.items()},
        references=dict(references),
        published=published,
        peers=peers,
        about=str(data.get("about", "")),
        retries=retries,
        columns=tuple(columns),
        ratios=tuple(ratios),
        after=after,
        source=where,
    )
    if after:  # a cycle is found while the cells are listed
        suite.cells()
        suite.cells(quick=True)
    kind.check(suite, where)
    return suite


def _after_table(
    table: Any,
    kind: CellKind,
    grid: Mapping[str, tuple[Any, ...]],
    quick: Mapping[str, tuple[Any, ...]],
    where: str,
) -> dict[str, tuple[dict[str, Any], ...]]:
    """``[after]`` checked: learners of the grid, each naming cells of the grid."""
    if not table:
        return {}
    if not kind.after:
        raise UserError(f"{where}: [after]: {kind.name} cells read no other cell's output")
    if not isinstance(table, Mapping):
        raise UserError(f"{where}: [after] must be a table, e.g. [after] bc = 'ppo'")
    values = {a: set(grid.get(a, ())) | set(quick.get(a, ())) for a in (*grid, *quick)}
    out: dict[str, tuple[dict[str, Any], ...]] = {}
    for learner, given in table.items():
        if learner not in values.get("learner", ()):
            raise UserError(f"{where}: [after] {learner!r} is not a learner of the grid")
        entries = given if isinstance(given, list) else [given]
        changes = []
        for entry in entries:
            change = {"learner": entry} if isinstance(entry, str) else entry
            if not isinstance(change, Mapping) or not change:
                raise UserError(
                    f"{where}: [after] {learner}: give a learner or a table of axes, e.g. "
                    "{ learner = 'ppo', seed = 0 }"
                )
            for axis, value in change.items():
                if not _is_axis_value(value) or value not in values.get(axis, ()):
                    raise UserError(
                        f"{where}: [after] {learner}: {axis} = {value!r} is no cell of the grid "
                        f"(its {axis}: {', '.join(map(str, sorted(values.get(axis, ()), key=str))) or 'none'})"
                    )
            changes.append(dict(change))
        out[learner] = tuple(changes)
    return out


def _is_axis_value(value: Any) -> bool:
    """Whether ``value`` can be a grid's axis value (a list or a table cannot: unhashable)."""
    return isinstance(value, str | int | float | bool)


def _axes(
    table: Any, section: str, kind: Any, where: str, *, required: bool
) -> dict[str, tuple[Any, ...]]:
    if not isinstance(table, Mapping) or (required and not table):
        raise UserError(f"{where}: [{section}] must be a table of axes, e.g. seed = [0, 1, 2]")
    out: dict[str, tuple[Any, ...]] = {}
    for axis, values in table.items():
        if axis not in kind.axes:
            raise UserError(
                f"{where}: [{section}] unknown axis {axis!r}; {kind.name} cells have "
                f"{', '.join(kind.axes)}"
            )
        if not isinstance(values, list) or not values:
            raise UserError(f"{where}: [{section}] {axis} must be a non-empty list")
        want = kind.axes[axis]
        for v in values:
            if not isinstance(v, want) or isinstance(v, bool):
                raise UserError(f"{where}: [{section}] {axis}: {v!r} is not a {want.__name__}")
        if len(set(values)) != len(values):
            raise UserError(f"{where}: [{section}] {axis} lists a value twice")
        out[axis] = tuple(values)
    if required:
        missing = [a for a in kind.required if a not in out]
        if missing:
            raise UserError(f"{where}: [grid] needs the axis {missing[0]!r}")
    return out


def _published(entry: Any, where: str) -> dict[str, Any]:
    if not isinstance(entry, Mapping):
        raise UserError(f"{where}: [[published]] entries are tables")
    bad = sorted(set(entry) - set(PUBLISHED_FIELDS))
    if bad:
        raise UserError(
            f"{where}: [[published]] unknown field {bad[0]!r}; fields: {', '.join(PUBLISHED_FIELDS)}"
        )
    if not isinstance(entry.get("score"), int | float) or not entry.get("source"):
        raise UserError(f"{where}: [[published]] needs a score and its source")
    return dict(entry)


def _peer(entry: Any, where: str) -> Peer:
    if not isinstance(entry, Mapping) or not isinstance(entry.get("lib"), str):
        raise UserError(f"{where}: [[peers]] entries are tables with a lib")
    bad = sorted(set(entry) - set(PEER_FIELDS))
    if bad:
        raise UserError(
            f"{where}: [[peers]] unknown field {bad[0]!r}; fields: {', '.join(PEER_FIELDS)}"
        )
    if entry["lib"] == LIB:
        raise UserError(f"{where}: [[peers]] lib {LIB!r} is ours; name another library")
    tasks, demos = entry.get("tasks"), entry.get("demos")
    return Peer(
        lib=entry["lib"],
        version=str(entry.get("version", "")),
        learners=tuple(entry.get("learners", ())),
        tasks=None if tasks is None else tuple(tasks),
        demos=None if demos is None else tuple(demos),
        about=str(entry.get("about", "")),
    )
