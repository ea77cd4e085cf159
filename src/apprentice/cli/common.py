"""What every verb of the CLI shares: the consoles, the options, JSON output, lazy groups.

Conventions every verb follows: ``--seed N``; ``--out PATH`` for what a verb writes; ``--demos
DATASET`` for what it reads; an expert is a policy or run folder, ``random`` or
``scripted:NAME``; ``--json PATH`` writes the printed figures as JSON; ``--quiet`` hides progress
bars. A user mistake prints one line and exits 2.
"""

from __future__ import annotations

import importlib
import json
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.table import Table

from apprentice._fs import write_atomic
from apprentice.errors import UserError

console = Console(soft_wrap=True, highlight=False)
err_console = Console(stderr=True, soft_wrap=True, highlight=False)

Seed = Annotated[int, typer.Option(help="Seed of everything random.")]
RunSeed = Annotated[int | None, typer.Option(help="Seed of everything random \\[default: 0].")]
JsonOut = Annotated[
    Path | None, typer.Option("--json", help="Also write the printed figures as JSON here.")
]
Quiet = Annotated[bool, typer.Option("--quiet", "-q", help="No progress bars.")]
Overwrite = Annotated[bool, typer.Option(help="Replace a run already in --out.")]
Overrides = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        help="Override a config field, FIELD=VALUE (repeatable; a nested one as bc.FIELD); "
        "`apprentice expert config ALGO` and `apprentice train config ALGO` list them.",
    ),
]
EnvOptions = Annotated[
    list[str] | None,
    typer.Option(
        "--env-set",
        help="Keyword argument of the environment, KEY=VALUE (repeatable; VALUE read as JSON, "
        "else text), e.g. tracks=eval for lane following's held-out tracks.",
    ),
]
TimeLimit = Annotated[
    str | None,
    typer.Option(
        "--time",
        help="Stop training at this wall time (90s, 30m, 1.5h, 1h30m): the policy is saved "
        "and evaluated as at the end of a run, and train.json says why it stopped.",
    ),
]
Target = Annotated[
    float | None,
    typer.Option(
        help="Stop training once the mean return of a periodic evaluation (most likely actions, "
        "10 episodes, every --eval-every steps) reaches this, e.g. rl-zoo's score.",
    ),
]
EvalEvery = Annotated[
    int, typer.Option(min=1, help="Env steps between the evaluations of --target.")
]
EnvId = Annotated[str, typer.Argument(help="Gymnasium environment id, e.g. CartPole-v1.")]
DatasetArg = Annotated[str, typer.Argument(help="Dataset folder or Minari id.")]
DatasetOut = Annotated[str, typer.Option(help="Dataset folder, or a Minari id `name-v0`.")]


def env_kwargs(items: Sequence[str] | None) -> dict[str, Any]:
    """``--env-set KEY=VALUE`` items as keyword arguments (VALUE as JSON where it parses)."""
    out: dict[str, Any] = {}
    for item in items or ():
        key, sep, value = item.partition("=")
        if not sep or not key.strip().isidentifier():
            raise UserError(f"--env-set {item!r}: give KEY=VALUE, e.g. tracks=eval")
        try:
            out[key.strip()] = json.loads(value)
        except json.JSONDecodeError:
            out[key.strip()] = value
    return out


def check_json(path: Path | None) -> None:
    """Fail before any work when ``--json`` cannot be written."""
    if path is not None and path.is_dir():
        raise UserError(f"{path}: is a folder; give --json a file path such as {path / 'out.json'}")


def write_json(data: Any, path: Path | None) -> None:
    """Write ``data`` to ``--json`` (when given), atomically, and say so on stderr."""
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, json.dumps(data, indent=2, default=str) + "\n")
        err_console.print(f"wrote {path}")


def print_fields(title: str, rows: list[tuple[str, str, str]]) -> None:
    """A config's fields as a table: name, default, meaning."""
    table = Table(title=title)
    for column in ("field", "default", "meaning"):
        table.add_column(column)
    for name, default, doc in rows:
        table.add_row(name, default, doc)
    console.print(table)


def lazy_group(module: str) -> type[typer.core.TyperGroup]:
    """A click group whose commands come from ``module``'s ``build()``, called on first use.

    ``apprentice --help`` and the verbs of other groups then never import what this group's
    commands need (torch and every algorithm for ``train``), and a group built from the
    algorithm registry lists what is registered when it runs.
    """

    class LazyGroup(typer.core.TyperGroup):
        def _load(self) -> None:
            if not self.commands:
                app: typer.Typer = importlib.import_module(module).build()
                self.commands.update(typer.main.get_group(app).commands)

        def list_commands(self, ctx: Any) -> list[str]:
            self._load()
            return super().list_commands(ctx)

        def get_command(self, ctx: Any, cmd_name: str) -> Any:
            self._load()
            return super().get_command(ctx, cmd_name)

    return LazyGroup


def budget(time_limit: str | None, target: float | None, eval_every: int) -> Any:
    """The :class:`~apprentice.runs.budget.Budget` of ``--time``, ``--target``, ``--eval-every``."""
    from apprentice.runs.budget import Budget, parse_duration

    seconds = None if time_limit is None else parse_duration(time_limit)
    return Budget(time_s=seconds, target=target, eval_every=eval_every)
