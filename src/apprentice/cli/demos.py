"""``apprentice demos``: record, check, inspect, filter, import and export demonstrations."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from apprentice.cli.common import (
    DatasetArg,
    DatasetOut,
    EnvId,
    EnvOptions,
    JsonOut,
    Quiet,
    Seed,
    check_json,
    console,
    env_kwargs,
    err_console,
    write_json,
)
from apprentice.data import check_dataset, export_npz, load_dataset
from apprentice.data.curate import describe_dataset, import_file, keep_successful
from apprentice.errors import UserError
from apprentice.eval.report import table

app = typer.Typer(
    help="Demonstration datasets: record, check, inspect, filter, import, export.",
    no_args_is_help=True,
)
Overwrite = Annotated[bool, typer.Option(help="Replace a dataset already at --out.")]


@app.command("collect")
def collect(
    env: EnvId,
    expert: Annotated[str, typer.Option(help="Policy or run folder, `random` or `scripted:NAME`.")],
    out: DatasetOut,
    episodes: Annotated[int, typer.Option(min=1, help="Number of episodes to record.")] = 10,
    n_envs: Annotated[
        int, typer.Option("--envs", min=1, help="Environment copies stepped together.")
    ] = 8,
    seed: Seed = 0,
    deterministic: Annotated[
        bool, typer.Option(help="Expert takes its most likely action.")
    ] = False,
    infos: Annotated[bool, typer.Option(help="Keep every step's info dict.")] = False,
    features: Annotated[
        str | None,
        typer.Option(
            help="Record these features of each state reached in the infos, for feature-maxent: "
            "driving (highway-env's) or package.module:function; implies --infos."
        ),
    ] = None,
    env_set: EnvOptions = None,
    overwrite: Overwrite = False,
    description: Annotated[
        str | None, typer.Option(help="Free text stored in the metadata.")
    ] = None,
    author: Annotated[str | None, typer.Option(help="Who made the dataset.")] = None,
    json_out: JsonOut = None,
    quiet: Quiet = False,
) -> None:
    """Record an expert's episodes as a demonstration dataset (Minari format)."""
    check_json(json_out)
    from apprentice.runs.demos import Recording, record  # imports torch: only here

    recording = Recording(
        env=env,
        expert=expert,
        episodes=episodes,
        n_envs=n_envs,
        seed=seed,
        deterministic=deterministic,
        infos=infos,
        features=features,
        env_kwargs=env_kwargs(env_set),
        description=description,
        author=author,
    )
    dataset, path = record(recording, out, overwrite=overwrite, progress=not quiet)
    stats = dataset.return_stats() or {}
    console.print(
        f"saved {len(dataset)} episodes ({dataset.n_steps} steps, mean return "
        f"{stats.get('mean', float('nan')):.2f}) to {path}"
    )
    write_json(
        {"path": str(path), "episodes": len(dataset), "steps": dataset.n_steps, "returns": stats},
        json_out,
    )


@app.command("check")
def check(
    dataset: DatasetArg,
    report: Annotated[
        bool,
        typer.Option(
            help="Also look at quality: outlier episodes (length, return, mean action), "
            "near-constant or saturated actions, duplicate episodes, and how much of the "
            "observation space the episodes cover against a random policy's play."
        ),
    ] = False,
    plot: Annotated[
        Path | None,
        typer.Option(help="With --report: draw episode lengths, returns and coverage to this PNG."),
    ] = None,
    coverage: Annotated[
        bool, typer.Option(help="With --report: measure coverage (plays a random policy).")
    ] = True,
    json_out: JsonOut = None,
) -> None:
    """Report every problem in a dataset (exit 2 if there is any); --report adds its quality."""
    check_json(json_out)
    if plot is not None and not report:
        raise UserError("--plot draws the --report; give --report too")
    if plot is not None and plot.suffix.lower() != ".png":
        raise UserError(f"--plot {plot}: give a .png file")
    problems = check_dataset(dataset)
    if problems:
        write_json([vars(p) for p in problems], json_out)
        for problem in problems:
            err_console.print(
                f"{dataset}: {problem}", highlight=False, markup=False, soft_wrap=True
            )
        err_console.print(f"{dataset}: {len(problems)} problem(s)")
        raise typer.Exit(2)
    if not report:
        write_json([], json_out)
        console.print(f"{dataset}: ok")
        return
    from apprentice.data.diagnose import diagnose
    from apprentice.data.diagnose import plot as draw

    data = load_dataset(dataset)
    found = diagnose(data, coverage=coverage)
    write_json({"problems": [], **found.to_dict()}, json_out)
    if found.clean:
        console.print(
            f"{dataset}: ok; {len(data)} episodes with no outliers, constant or saturated "
            f"actions, or duplicates; {found.coverage_note}",
            highlight=False,
        )
    else:
        for finding in found.findings:
            console.print(f"{dataset}: {finding}", highlight=False, markup=False, soft_wrap=True)
        console.print(f"{dataset}: {found.coverage_note}", highlight=False, markup=False)
        console.print(f"{dataset}: {len(found.findings)} finding(s) to look at")
    if plot is not None:
        console.print(f"plot: {draw(found, plot, f'dataset {dataset}')}")


@app.command("info")
def info(dataset: DatasetArg, json_out: JsonOut = None) -> None:
    """Print a summary table of a dataset."""
    check_json(json_out)
    rows = describe_dataset(dataset)
    console.print(
        table([{"key": k, "value": v} for k, v in rows.items()], title=f"dataset {dataset}")
    )
    write_json(rows, json_out)


@app.command("import")
def import_(
    file: Annotated[
        Path, typer.Argument(help="An ExpertDataset .npz (obs, actions, rewards, ...).")
    ],
    env: Annotated[str, typer.Option(help="Environment id giving the spaces, e.g. CartPole-v1.")],
    out: DatasetOut,
    expert: Annotated[str | None, typer.Option(help="Who demonstrated (free text).")] = None,
    overwrite: Overwrite = False,
) -> None:
    """Import a stable-baselines ExpertDataset .npz as a Minari dataset."""
    dataset, path = import_file(file, env, out, expert=expert, overwrite=overwrite)
    console.print(f"imported {len(dataset)} episodes ({dataset.n_steps} steps) to {path}")


@app.command("export")
def export(
    dataset: DatasetArg,
    out: Annotated[Path, typer.Option(help="The .npz file to write.")],
    overwrite: Annotated[bool, typer.Option(help="Replace a file already at --out.")] = False,
) -> None:
    """Export a dataset in stable-baselines' ExpertDataset .npz layout."""
    console.print(f"wrote {export_npz(load_dataset(dataset), out, overwrite=overwrite)}")


@app.command("filter")
def filter_(
    dataset: DatasetArg,
    out: DatasetOut,
    won: Annotated[
        bool, typer.Option(help="Keep episodes whose last step's info says won (games).")
    ] = False,
    min_return: Annotated[
        float | None, typer.Option(help="Keep episodes whose return is at least this.")
    ] = None,
    overwrite: Overwrite = False,
) -> None:
    """Keep the successful episodes of a dataset (won games, or a minimum return)."""
    data, kept, path = keep_successful(
        dataset, out, won=won, min_return=min_return, overwrite=overwrite
    )
    console.print(f"kept {len(kept)} of {len(data)} episodes ({kept.n_steps} steps) in {path}")
