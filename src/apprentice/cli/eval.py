"""``apprentice eval``: a policy's returns, or its driving or highway metrics."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from apprentice.cli.common import (
    EnvOptions,
    JsonOut,
    Quiet,
    Seed,
    check_json,
    console,
    env_kwargs,
    write_json,
)
from apprentice.eval import registered_metrics

METRICS_HELP = "; ".join(f"{m.name}: {m.summary}" for m in registered_metrics().values())


def evaluate(
    policy: Annotated[
        str,
        typer.Argument(
            help="Policy or run folder, `random`, `scripted:NAME` or `constant:ACTION`."
        ),
    ],
    env: Annotated[str, typer.Argument(help="Gymnasium environment id.")],
    episodes: Annotated[int, typer.Option(min=1, help="Number of evaluation episodes.")] = 100,
    n_envs: Annotated[
        int, typer.Option("--envs", min=1, help="Environment copies stepped together.")
    ] = 8,
    seed: Seed = 0,
    deterministic: Annotated[bool, typer.Option(help="Take the most likely action.")] = False,
    expert: Annotated[
        str | None,
        typer.Option(
            help="Measure a random policy and this expert with the same metric to normalize "
            "its headline figure (the mean return, the distance driven)."
        ),
    ] = None,
    random_return: Annotated[
        float | None,
        typer.Option(help="A random policy's reference (of the metric's headline figure)."),
    ] = None,
    expert_return: Annotated[
        float | None, typer.Option(help="The expert's reference (of the metric's headline figure).")
    ] = None,
    metrics: Annotated[str, typer.Option(help=METRICS_HELP)] = "returns",
    plot: Annotated[
        Path | None, typer.Option(help="--metrics driving: draw the driven paths (PNG) here.")
    ] = None,
    render: Annotated[
        Path | None, typer.Option(help="Also write one episode as an animated GIF here.")
    ] = None,
    env_set: EnvOptions = None,
    json_out: JsonOut = None,
    quiet: Quiet = False,
) -> None:
    """Evaluate a policy: returns, lengths, success rate, expert-normalized score."""
    check_json(json_out)
    from apprentice.eval.report import table
    from apprentice.runs.evaluation import EvalArgs, check, evaluate_policy  # imports torch

    args = EvalArgs(
        policy=policy,
        env=env,
        episodes=episodes,
        n_envs=n_envs,
        seed=seed,
        deterministic=deterministic,
        metrics=metrics,
        expert=expert,
        random_return=random_return,
        expert_return=expert_return,
        env_kwargs=env_kwargs(env_set),
    )
    check(args, plot=plot, render=render)
    report = evaluate_policy(args, plot=plot, render=render, progress=not quiet)
    console.print(table(report.rows, title=report.title))
    for path in report.files:
        console.print(f"wrote {path}")
    write_json(report.data, json_out)
