"""``apprentice bench`` (suites on Ray, their reports) and ``apprentice tune`` (Ray Tune).

``bench SUITE`` runs a suite's cells into a results store, ``bench report DIR`` writes its
report, ``bench list`` names the suites; ``tune ALGO ENV`` searches a learner's settings.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer

from apprentice.cli.common import console, err_console
from apprentice.errors import UserError


class _SuiteGroup(typer.core.TyperGroup):
    """``bench SUITE ...`` is ``bench run SUITE ...``: a word that is no subcommand is a suite."""

    def parse_args(self, ctx: Any, args: list[str]) -> list[str]:
        if args and args[0] not in self.commands and not args[0].startswith("-"):
            args = ["run", *args]
        return list(super().parse_args(ctx, args))


app = typer.Typer(
    cls=_SuiteGroup,
    no_args_is_help=True,
    help="Benchmark suites: every cell of a suite (task x learner x demonstrations x seed) as "
    "a Ray task, on this machine or a cluster (--address), into a results store a rerun "
    "continues; then a report with rliable's interval estimates. `apprentice bench list` "
    "names the suites that ship (the README's tables).",
)


def _seeds(text: str | None) -> list[int] | None:
    if text is None:
        return None
    try:
        seeds = [int(s) for s in text.replace(" ", "").split(",") if s]
    except ValueError:
        raise UserError(f"--seeds {text!r}: write whole numbers, e.g. --seeds 0,1,2") from None
    if not seeds or len(set(seeds)) != len(seeds):
        raise UserError(f"--seeds {text!r}: give distinct seeds, e.g. --seeds 0,1,2")
    return seeds


def _peers(items: list[str] | None) -> dict[str, str]:
    out = {}
    for item in items or []:
        lib, sep, python = item.partition("=")
        if not sep or not lib or not python:
            raise UserError(
                f"--peer {item!r}: write LIB=PYTHON, e.g. --peer imitation=venv/bin/python"
            )
        if not Path(python).is_file():
            raise UserError(f"--peer {item!r}: {python} is not a file")
        out[lib] = python
    return out


def _only(items: list[str] | None) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for item in items or []:
        axis, sep, values = item.partition("=")
        wanted = [v for v in values.replace(" ", "").split(",") if v]
        if not sep or not axis or not wanted:
            raise UserError(
                f"--only {item!r}: write AXIS=VALUE[,VALUE...], e.g. --only learner=gail,airl"
            )
        out.setdefault(axis, []).extend(wanted)
    return out


@app.command("run")
def run(
    suite: Annotated[str, typer.Argument(help="A suite that ships (bench list) or a .toml file.")],
    out: Annotated[
        Path | None,
        typer.Option(
            help="Run folder: records.jsonl, report.md, report.html (default bench/SUITE)."
        ),
    ] = None,
    seeds: Annotated[
        str | None, typer.Option(help="Seeds in place of the suite's, e.g. 0,1,2,3,4,5,6,7,8,9.")
    ] = None,
    quick: Annotated[bool, typer.Option("--quick", help="The suite's small grid.")] = False,
    only: Annotated[
        list[str] | None,
        typer.Option(
            help="AXIS=V1,V2: only these values of one of the grid's axes (again for another "
            "axis), e.g. --only task=apprentice/ContinuingHopper-v5 --only learner=gail,airl."
        ),
    ] = None,
    address: Annotated[
        str | None,
        typer.Option(
            help="A running Ray cluster (HOST:PORT); default: a local Ray on this machine."
        ),
    ] = None,
    workers: Annotated[
        int | None, typer.Option(help="Cells at once on the local Ray (default: the cores).")
    ] = None,
    peer: Annotated[
        list[str] | None,
        typer.Option(help="LIB=PYTHON: run the suite's cells of a peer library in that Python."),
    ] = None,
    report: Annotated[
        bool, typer.Option(help="Write report.md and report.html at the end.")
    ] = True,
) -> None:
    """Run every cell of SUITE not yet in --out: rerunning continues a stopped run."""
    from apprentice.bench import load_suite, run_suite
    from apprentice.bench.store import Store

    loaded = load_suite(suite)  # every check before anything is started or written
    chosen_seeds = _seeds(seeds)
    chosen = _only(only)
    peers = _peers(peer)
    if workers is not None and (workers < 1 or address):
        raise UserError("--workers is the local Ray's cells at once, at least 1, without --address")
    cells = loaded.cells(quick=quick, seeds=chosen_seeds, peers=list(peers), only=chosen)
    skipped_peers = sorted({p.lib for p in loaded.peers} - set(peers))
    if skipped_peers:
        err_console.print(
            f"note: the cells of {', '.join(skipped_peers)} are left out (give --peer "
            f"{skipped_peers[0]}=PYTHON to run them)",
            highlight=False,
        )
    folder = out or Path("bench") / loaded.name
    outcome = run_suite(
        loaded,
        cells,
        Store(folder),
        address=address,
        workers=workers,
        peers=peers,
        echo=lambda line: console.print(line, highlight=False, markup=False),
    )
    console.print(
        f"{loaded.name}: {outcome.ran} cells ran ({outcome.failed} failed), {outcome.skipped} "
        f"already in {folder}, {outcome.wall_s:.1f} s",
        highlight=False,
    )
    if report:
        from apprentice.bench.report import write_report

        md, page = write_report(folder)
        console.print(f"report: {md} and {page}", highlight=False)
    if outcome.failed:
        raise typer.Exit(1)


@app.command("report")
def report_cmd(
    folder: Annotated[Path, typer.Argument(help="The --out of an apprentice bench run.")],
) -> None:
    """Write report.md and a self-contained report.html from a run folder's records."""
    from apprentice.bench.report import write_report

    md, page = write_report(folder)
    console.print(f"report: {md} and {page}", highlight=False)


@app.command("list")
def list_cmd() -> None:
    """The suites that ship with apprentice, and the cell kinds a suite file can name."""
    from rich.table import Table

    from apprentice.bench import kinds, shipped

    table = Table(title="suites (apprentice bench NAME)")
    table.add_column("name")
    table.add_column("what it measures")
    for name, title in shipped().items():
        table.add_row(name, title)
    console.print(table)
    table = Table(title="cell kinds (a suite file's kind)")
    table.add_column("kind")
    table.add_column("axes")
    table.add_column("cells")
    for kind in kinds.kinds().values():
        table.add_row(kind.name, ", ".join(kind.axes), kind.summary)
    console.print(table)


def tune(
    algo: Annotated[str, typer.Argument(help="An RL learner (ppo, dqn, sac, ...).")],
    env: Annotated[str, typer.Argument(help="Gymnasium environment id, e.g. CartPole-v1.")],
    samples: Annotated[
        int, typer.Option(help="Settings to try (0: no search, the current settings alone).")
    ] = 16,
    steps: Annotated[
        int | None, typer.Option(help="Env steps per trial at most (default: the preset's budget).")
    ] = None,
    target: Annotated[
        float | None,
        typer.Option(help="The score to reach (default: the preset's reference score)."),
    ] = None,
    every: Annotated[
        int | None,
        typer.Option(help="Env steps between scores (default: a twentieth of the budget)."),
    ] = None,
    eval_episodes: Annotated[int, typer.Option(min=1, help="Episodes of each score.")] = 10,
    headline: Annotated[
        str,
        typer.Option(
            help="The figure of the returns metric scored: return, or success_rate (games won)."
        ),
    ] = "return",
    set_: Annotated[
        list[str] | None,
        typer.Option(
            "--set", help="FIELD=VALUE on top of the task's current settings (repeatable)."
        ),
    ] = None,
    confirm: Annotated[
        int, typer.Option(min=0, help="More seeds the best and the current settings train on.")
    ] = 2,
    out: Annotated[
        Path | None,
        typer.Option(help="Folder for trials.jsonl and preset.toml (default tune/ALGO-ENV)."),
    ] = None,
    address: Annotated[str | None, typer.Option(help="A running Ray cluster (HOST:PORT).")] = None,
    workers: Annotated[int | None, typer.Option(help="Trials at once on the local Ray.")] = None,
    seed: Annotated[int, typer.Option(help="Seed of the search and of every trial.")] = 0,
) -> None:
    """Search ALGO's settings on ENV for the fewest env steps to TARGET; write them as a preset.

    Ray Tune, Optuna's sampler, ASHA early stopping; the preset names the command and the score
    that produced it. With --samples 0, one tuning run of the current settings (and --set),
    scored every --every env steps.
    """
    from apprentice.bench.tune import TuneArgs, run_tune

    result = run_tune(
        TuneArgs(
            algo=algo,
            env=env,
            samples=samples,
            steps=steps,
            target=target,
            every=every,
            eval_episodes=eval_episodes,
            headline=headline,
            sets=tuple(set_ or ()),
            confirm=confirm,
            seed=seed,
            address=address,
            workers=workers,
        ),
        out or Path("tune") / f"{algo}-{env.replace('/', '_')}",
    )
    for line in result.lines():
        console.print(line, highlight=False, markup=False)
