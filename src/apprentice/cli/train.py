"""``apprentice train ALGO``: learn a policy, or the reward behind it, from demonstrations.

One command per imitation and reward-learning algorithm of the registry, built when the group is
first used (:func:`build`); each has the options its algorithm takes (``--steps`` only where an
RL learner is in the loop, ``--resume`` only where rounds are saved, ``--preset`` only where
presets exist), and ``train config ALGO`` lists its settings.
"""

import inspect
from pathlib import Path
from typing import Annotated, Any

import typer

from apprentice import registry
from apprentice.cli.common import (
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
    print_fields,
    write_json,
)
from apprentice.config import describe_fields
from apprentice.registry import KINDS, Algorithm, Kind
from apprentice.runs.imitation import EVAL_EPISODES, ImitationArgs, train_imitation

KINDS_TRAINED: tuple[Kind, ...] = ("imitation", "reward")


def _option(
    name: str, annotation: Any, default: Any = inspect.Parameter.empty
) -> inspect.Parameter:
    return inspect.Parameter(
        name, inspect.Parameter.KEYWORD_ONLY, default=default, annotation=annotation
    )


def _parameters(algorithm: Algorithm) -> list[inspect.Parameter]:
    """The command line of ``algorithm``: the shared options, and those it takes."""
    params = [
        inspect.Parameter(
            "env",
            inspect.Parameter.POSITIONAL_OR_KEYWORD,
            default=None,
            annotation=Annotated[
                str | None, typer.Argument(help="Gymnasium environment id, e.g. CartPole-v1.")
            ],
        ),
        _option(
            "out",
            Annotated[Path, typer.Option(help="Run folder: policy/, runs/, train.json, ...")],
        ),
        _option(
            "expert",
            Annotated[
                str | None,
                typer.Option(
                    help=(
                        "Policy or run folder, scripted:NAME or human: labels the states the "
                        "learner visits (default: the dataset's expert) and sets the normalized "
                        "score."
                    )
                    if algorithm.needs_expert
                    else "Policy or run folder or scripted:NAME that sets the normalized score "
                    + (
                        "(default: the dataset's expert, when it is one here)."
                        if algorithm.takes_demos
                        else "(default: none, and no normalized score)."
                    )
                ),
            ],
            None,
        ),
        _option(
            "demos",
            Annotated[
                str | None,
                # hidden where the algorithm takes none: given anyway, the run refuses it with why
                typer.Option(
                    help="Dataset folder or Minari id of the demonstrations.",
                    hidden=not algorithm.takes_demos,
                ),
            ],
            None,
        ),
        _option("set_", Overrides, None),
        _option("env_set", EnvOptions, None),
        _option("seed", RunSeed, None),
        _option("overwrite", Overwrite, False),
        _option(
            "eval_episodes",
            Annotated[
                int | None,
                typer.Option(
                    min=1,
                    help=f"Episodes of the final evaluation \\[default: {EVAL_EPISODES}"
                    + ("; on --resume, the run's]." if algorithm.resumable else "]."),
                ),
            ],
            None,
        ),
        _option("json_out", JsonOut, None),
        _option("quiet", Quiet, False),
    ]
    if algorithm.presets:
        names = ", ".join(algorithm.presets)
        help_ = f"Settings made for a task, applied before --set: {names}."
        params.append(_option("preset", Annotated[str | None, typer.Option(help=help_)], None))
    if algorithm.resumable:
        help_ = "Continue the interrupted run in --out after its last finished round."
        params.append(_option("resume", Annotated[bool, typer.Option(help=help_)], False))
    if algorithm.learner_steps is not None:
        default = (
            "the task's preset budget for its learner"
            if callable(algorithm.learner_steps)
            else algorithm.learner_steps
        )
        help_ = (
            f"Env steps of the RL learner in the loop \\[default: {default}]; "
            "set it with --set learner.FIELD=V."
        )
        params.append(
            _option("steps", Annotated[int | None, typer.Option(min=1, help=help_)], None)
        )
        params.append(_option("time_limit", TimeLimit, None))
        params.append(_option("target", Target, None))
        params.append(_option("eval_every", EvalEvery, 10_000))
    return params


def _command(algorithm: Algorithm) -> Any:
    def command(**options: Any) -> None:
        check_json(options["json_out"])
        limits = budget(
            options.get("time_limit"), options.get("target"), options.get("eval_every", 10_000)
        )
        args = ImitationArgs(
            algo=algorithm.name,
            env=options["env"],
            demos=options.get("demos"),
            expert=options["expert"],
            overrides=tuple(options["set_"] or ()),
            preset=options.get("preset"),
            seed=options["seed"],
            eval_episodes=options["eval_episodes"],
            steps=options.get("steps"),
            env_kwargs=env_kwargs(options["env_set"]),
        )
        result = train_imitation(
            args,
            options["out"],
            resume=options.get("resume", False),
            overwrite=options["overwrite"],
            progress=not options["quiet"],
            budget=limits,
        )
        console.print(result.summary())
        write_json(result.to_dict(), options["json_out"])

    command.__doc__ = algorithm.summary
    command.__signature__ = inspect.Signature(_parameters(algorithm))  # type: ignore[attr-defined]
    return command


def build() -> typer.Typer:
    """The ``train`` verbs: one per registered imitation and reward-learning algorithm."""
    app = typer.Typer(no_args_is_help=True)
    for algorithm in registry.algorithms(*KINDS_TRAINED):
        panel = KINDS[algorithm.kind].split(":")[0].split(" (")[0]
        app.command(algorithm.name, rich_help_panel=panel)(_command(algorithm))
    from apprentice.cli.teams import teams

    app.command("teams", rich_help_panel="Two teams (the pursuit game)")(teams)
    names = ", ".join(registry.names(*KINDS_TRAINED))

    @app.command("config")
    def config(algo: Annotated[str, typer.Argument(help=f"An algorithm: {names}.")]) -> None:
        """List an algorithm's config fields with their defaults (set them with --set)."""
        print_fields(f"{algo} config", describe_fields(registry.get(algo, *KINDS_TRAINED).config))

    return app
