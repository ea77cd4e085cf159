"""``apprentice quickstart``: the whole flow on CartPole-v1, one row per policy."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from apprentice import registry
from apprentice.cli.common import JsonOut, Quiet, Seed, check_json, console, write_json
from apprentice.errors import UserError


def quickstart(
    out: Annotated[
        Path, typer.Option(help="Folder for the outputs (replaced on each run).")
    ] = Path("quickstart-out"),
    seed: Seed = 0,
    json_out: JsonOut = None,
    quiet: Quiet = False,
) -> None:
    """Run the whole flow on CartPole-v1 and print a table, one row per policy."""
    check_json(json_out)
    if out.exists() and not out.is_dir():
        raise UserError(f"{out}: is a file; give --out a folder")
    from apprentice.eval.report import table
    from apprentice.runs import QuickstartConfig, run_quickstart  # imports torch: only here

    config = QuickstartConfig(out=out, seed=seed)
    console.print(
        f"[bold]apprentice quickstart[/bold]: {config.n_demos} demonstrations of {config.expert} "
        f"on {config.env_id}"
        + (
            f" (trained for {config.expert_steps} steps)"
            if config.expert in registry.names("learner")
            else ""
        )
        + f", each policy evaluated over {config.eval_episodes} episodes"
    )
    summary = run_quickstart(config, progress=not quiet)
    demos = summary["demos"]
    console.print(
        f"demonstrations: {demos['episodes']} episodes, {demos['steps']} steps, mean return "
        f"{demos['mean_return']:.1f}, saved to {demos['path']} ({demos['collect_s']:.2f} s)"
    )
    console.print(
        table(summary["rows"], title=f"quickstart on {config.env_id} (expert: {config.expert})")
    )
    console.print(
        f"results: {out / 'results.json'}   TensorBoard: tensorboard --logdir {out / 'runs'}"
    )
    write_json(summary, json_out)
