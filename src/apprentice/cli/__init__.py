"""The ``apprentice`` command: one verb per step of the flow, each a thin call into the library.

One module per verb group: :mod:`~apprentice.cli.quickstart`, :mod:`~apprentice.cli.expert`,
:mod:`~apprentice.cli.play`, :mod:`~apprentice.cli.demos`, :mod:`~apprentice.cli.train`,
:mod:`~apprentice.cli.eval`; what they share is :mod:`~apprentice.cli.common`. Each parses its
options, calls one function of the library and prints. ``expert`` and ``train`` are built from the
algorithm registry when first used, and the run layer (with torch) is imported only by the verbs
that run something, so ``apprentice --help`` and ``apprentice demos check`` start quickly.
"""

from __future__ import annotations

import os
import sys
import warnings
from typing import Annotated, Any

import typer

from apprentice import __version__
from apprentice.cli import bench, demos
from apprentice.cli.common import console, err_console, lazy_group
from apprentice.cli.eval import evaluate
from apprentice.cli.play import play
from apprentice.cli.quickstart import quickstart
from apprentice.errors import Note, UserError

try:  # typer >= 0.22 carries its own copy of click
    from typer._click import exceptions as click_exceptions
except ImportError:  # pragma: no cover - older typer uses click itself
    from click import exceptions as click_exceptions  # type: ignore[no-redef]

FLOW = ("quickstart", "expert", "play", "demos", "train", "eval", "bench", "tune")
"""Verbs in the order of the flow (expert -> demonstrations -> learner -> evaluation)."""


class _FlowGroup(typer.core.TyperGroup):
    """Lists verbs in the order of the flow rather than alphabetically."""

    def list_commands(self, ctx: Any) -> list[str]:
        names = super().list_commands(ctx)
        return sorted(names, key=lambda n: (FLOW.index(n) if n in FLOW else len(FLOW), n))


app = typer.Typer(
    name="apprentice",
    cls=_FlowGroup,
    help="Learn policies, and the rewards behind them, from demonstrations.\n\n"
    "The flow: train or script an expert (expert train), record demonstrations from it "
    "(demos collect, or play at the keyboard), check and inspect them (demos check, demos info), "
    "learn from them (train ALGO), and evaluate policies (eval). Benchmark suites run on Ray "
    "(bench SUITE), and so does a hyperparameter search (tune ALGO ENV). "
    "`apprentice quickstart` runs it all on CartPole-v1.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)
app.command("quickstart")(quickstart)
app.command("play")(play)
app.command("eval")(evaluate)
app.add_typer(demos.app, name="demos")
app.add_typer(bench.app, name="bench")
app.command("tune")(bench.tune)
app.add_typer(
    typer.Typer(),
    name="expert",
    cls=lazy_group("apprentice.cli.expert"),
    help="Experts: train an RL expert on a task's reward into a run folder; list its settings.",
)
app.add_typer(
    typer.Typer(),
    name="train",
    cls=lazy_group("apprentice.cli.train"),
    help="Learn a policy from demonstrations (imitation), or the reward behind them (inverse "
    "RL). `apprentice train config ALGO` lists an algorithm's settings.",
)


def _version(value: bool) -> None:
    if value:
        console.print(f"apprentice {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool, typer.Option("--version", callback=_version, is_eager=True, help="Print the version.")
    ] = False,
) -> None:
    pass


_EXITS = tuple(e for e in (getattr(click_exceptions, "Exit", None), typer.Exit) if e is not None)


def _fail(message: str) -> None:
    err_console.print(
        f"apprentice: error: {message}", highlight=False, markup=False, soft_wrap=True
    )
    sys.exit(2)


def _show_note(message: Warning | str, category: type[Warning], *args: Any, **kwargs: Any) -> None:
    """Notes (:class:`~apprentice.errors.Note`) as one line on stderr; other warnings as usual."""
    if issubclass(category, Note):
        err_console.print(f"note: {message}", highlight=False, markup=False, soft_wrap=True)
    else:
        _default_show(message, category, *args, **kwargs)


_default_show = warnings.showwarning


def main(argv: list[str] | None = None) -> None:
    """Entry point of the ``apprentice`` console script."""
    # One torch thread unless the user says otherwise: the networks here are small, one thread
    # runs them fastest, and two threads per process slow to a crawl when another process keeps
    # a core busy (60x on the quickstart's evaluations, measured on this project's 2-core
    # machine). Learners with a ``threads`` field still set their own count.
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    command = typer.main.get_command(app)
    with warnings.catch_warnings():
        warnings.simplefilter("always", Note)
        warnings.showwarning = _show_note
        try:
            code = command.main(args=argv, prog_name="apprentice", standalone_mode=False)
        except _EXITS as exc:
            sys.exit(exc.exit_code)
        except click_exceptions.UsageError as exc:
            if type(exc).__name__ == "NoArgsIsHelpError" and exc.ctx is not None:
                text = exc.ctx.get_help()  # typer's rich help prints itself and returns ""
                if text:
                    console.print(text)
                sys.exit(0)
            ctx = exc.ctx
            where = ctx.command_path if ctx is not None else "apprentice"
            _fail(f"{exc.format_message()} (see `{where} --help`)")
        except (typer.Abort, KeyboardInterrupt):
            err_console.print("aborted")
            sys.exit(130)
        except UserError as exc:
            _fail(str(exc))
        except OSError as exc:  # a path the user gave: missing folder, a file where a folder goes
            where = f"{exc.filename}: " if exc.filename else ""
            _fail(f"{where}{exc.strerror or exc}; check the path")
    sys.exit(code if isinstance(code, int) else 0)
