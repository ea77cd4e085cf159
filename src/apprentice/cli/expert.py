"""``apprentice expert``: train an RL expert into a run folder, list a learner's settings.

Built from the algorithm registry when the group is first used (:func:`build`), so that the
learners listed are the ones registered.
"""

from pathlib import Path
from typing import Annotated

import typer

from apprentice import registry
from apprentice.cli.common import (
    EnvId,
    EnvOptions,
    EvalEvery,
    JsonOut,
    Overrides,
    Overwrite,
    Quiet,
    RunSeed,
    Target,
    TimeLimit,
    budget,
    check_json,
    console,
    env_kwargs,
    err_console,
    print_fields,
    write_json,
)
from apprentice.config import describe_fields
from apprentice.runs.expert import ExpertArgs, train_expert


def build() -> typer.Typer:
    """The ``expert`` verbs, with the learners the registry holds."""
    learners = ", ".join(registry.names("learner"))
    app = typer.Typer(no_args_is_help=True)

    @app.command("train")
    def train(
        env: EnvId,
        out: Annotated[
            Path, typer.Option(help="Run folder: policy/, checkpoint/, runs/, train.json.")
        ],
        algo: Annotated[
            str | None,
            typer.Option(
                help=f"The RL learner: {learners} \\[default: the best one with a preset for "
                "ENV (`apprentice expert presets`), else SAC for bounded continuous actions and "
                "PPO for the others]."
            ),
        ] = None,
        steps: Annotated[
            int | None,
            typer.Option(
                min=1,
                help="Environment steps to train for \\[default: the preset's budget; without "
                "one, a multiple of the task's episode length].",
            ),
        ] = None,
        preset: Annotated[
            str,
            typer.Option(
                help="auto: the task's tuned settings where apprentice has them, safe defaults "
                "elsewhere; none: the safe defaults, as for a task with no preset. --set "
                "overrides either."
            ),
        ] = "auto",
        vectorize: Annotated[
            str,
            typer.Option(
                help="auto: step the env copies in worker processes where that measures faster "
                "(simulator-bound tasks on several cores); sync: one process; async: one "
                "process per copy."
            ),
        ] = "auto",
        set_: Overrides = None,
        seed: RunSeed = None,
        resume: Annotated[
            bool, typer.Option(help="Finish the interrupted run whose checkpoint is in --out.")
        ] = False,
        overwrite: Overwrite = False,
        checkpoint_every: Annotated[
            int, typer.Option(min=1, help="Save a resumable checkpoint every this many steps.")
        ] = 50_000,
        eval_episodes: Annotated[
            int, typer.Option(min=1, help="Episodes of the final evaluation.")
        ] = 20,
        reward: Annotated[
            Path | None,
            typer.Option(
                help="A learned reward folder (a gail, airl or IRL run's reward/) to train on "
                "instead of the env's reward; the evaluation still reports the env's return."
            ),
        ] = None,
        env_set: EnvOptions = None,
        init: Annotated[
            Path | None,
            typer.Option(
                help="The checkpoint/ of an earlier run whose learner (weights, optimizer, "
                "observation statistics) trains --steps more here: a warm start, e.g. against a "
                "new opponent (--env-set computer=POLICY)."
            ),
        ] = None,
        time_limit: TimeLimit = None,
        target: Target = None,
        eval_every: EvalEvery = 10_000,
        json_out: JsonOut = None,
        quiet: Quiet = False,
    ) -> None:
        """Train an RL expert on the environment's reward (or a learned one); policy in OUT/policy."""
        check_json(json_out)
        limits = budget(time_limit, target, eval_every)
        args = ExpertArgs(
            env=env,
            algo=algo,
            steps=steps,
            preset=preset,
            vectorize=vectorize,
            seed=seed,
            overrides=tuple(set_ or ()),
            reward=None if reward is None else str(reward),
            checkpoint_every=checkpoint_every,
            eval_episodes=eval_episodes,
            env_kwargs=env_kwargs(env_set),
            init=None if init is None else str(init),
        )
        try:
            result = train_expert(
                args, out, resume=resume, overwrite=overwrite, progress=not quiet, budget=limits
            )
        except KeyboardInterrupt:
            if (out / "checkpoint" / "learner.json").is_file():
                err_console.print(
                    f"interrupted; the run continues from its last checkpoint with "
                    f"`apprentice expert train {env} --out {out} --resume`"
                )
            raise
        console.print(result.summary())
        write_json(result.to_dict(), json_out)

    @app.command("presets")
    def presets() -> None:
        """List the tasks with tuned settings: learner, budget, source, score measured here."""
        from rich.table import Table

        from apprentice.rl.presets import presets_for, tasks

        table = Table(title="expert presets (the first learner of a task is its default)")
        table.add_column("env", no_wrap=True)
        table.add_column("learner", no_wrap=True)
        table.add_column("steps", no_wrap=True, justify="right")
        table.add_column("source", ratio=1)
        table.add_column("reference", justify="right")
        table.add_column("measured here", justify="right")
        for env_id in tasks():
            for p in presets_for(env_id).values():
                measured = p.measured.get("score")
                table.add_row(
                    env_id,
                    p.algo,
                    f"{p.steps:,}",
                    p.source,
                    "-" if p.reference is None else f"{p.reference:g}",
                    "-"
                    if measured is None
                    else f"{measured:g} ({p.measured.get('seeds', 1)} seeds)",
                )
        console.print(table)

    @app.command("config")
    def config(algo: Annotated[str, typer.Argument(help=f"An RL learner: {learners}.")]) -> None:
        """List a learner's config fields with their defaults (set them with --set)."""
        print_fields(f"{algo} config", describe_fields(registry.get(algo, "learner").config))

    return app
