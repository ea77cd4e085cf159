"""``apprentice train teams``: both teams of the pursuit game learn, in turn."""

from pathlib import Path
from typing import Annotated

import typer

from apprentice.cli.common import (
    EnvOptions,
    JsonOut,
    Overwrite,
    Quiet,
    check_json,
    console,
    env_kwargs,
    write_json,
)
from apprentice.runs.teams import TeamsArgs

_D = TeamsArgs()


def teams(
    out: Annotated[
        Path, typer.Option(help="Run folder: rounds/, teams.json, matrix.md, matrix.png.")
    ],
    rounds: Annotated[
        int, typer.Option(min=1, help="Rounds, alternating between the teams.")
    ] = _D.rounds,
    steps: Annotated[int, typer.Option(min=1, help="Game steps of training per round.")] = _D.steps,
    first: Annotated[
        str, typer.Option(help="The team trained in round 1: human or computer.")
    ] = _D.first,
    opponent: Annotated[
        str,
        typer.Option(
            help="latest: train against the other team's latest policy; mixture: against all of "
            "its policies so far, one drawn per game (fictitious play)."
        ),
    ] = _D.opponent,
    human_learner: Annotated[
        str,
        typer.Option(
            help="Team Human's learner: an RL learner (ppo, trpo, a2c, ...) or an imitation "
            "learner (gail, bc, ...) with --human-demos."
        ),
    ] = _D.human_learner,
    computer_learner: Annotated[
        str, typer.Option(help="Team Computer's learner.")
    ] = _D.computer_learner,
    human_demos: Annotated[
        str | None,
        typer.Option(help="Recorded games teaching Team Human (either team's recordings)."),
    ] = None,
    computer_demos: Annotated[
        str | None, typer.Option(help="Recorded games teaching Team Computer.")
    ] = None,
    human_start: Annotated[
        str,
        typer.Option(help="Team Human's player before it trains: a strategy or a policy folder."),
    ] = _D.human_start,
    computer_start: Annotated[
        str,
        typer.Option(
            help="Team Computer's player before it trains (chase, collaborative, a folder)."
        ),
    ] = _D.computer_start,
    human_players: Annotated[
        str,
        typer.Option(
            help="joint: one policy moves the team; shared: each player acts on its own view "
            "with one shared-parameter policy (as MAPPO/IPPO)."
        ),
    ] = _D.human_players,
    computer_players: Annotated[
        str, typer.Option(help="joint or shared, for Team Computer.")
    ] = _D.computer_players,
    human_set: Annotated[
        list[str] | None,
        typer.Option(help="FIELD=VALUE setting of Team Human's learner (repeatable)."),
    ] = None,
    computer_set: Annotated[
        list[str] | None, typer.Option(help="FIELD=VALUE setting of Team Computer's learner.")
    ] = None,
    env_set: EnvOptions = None,
    seed: Annotated[int, typer.Option(help="Round r trains with seed SEED + r.")] = _D.seed,
    eval_games: Annotated[
        int, typer.Option(min=1, help="New games per pair of policies in the win-rate matrix.")
    ] = _D.eval_games,
    exact: Annotated[
        bool,
        typer.Option(
            help="Also solve each computer policy's exact best response (its exploitability; "
            "one human with a fixed goal, up to the default game's size, refused otherwise; "
            "about 2 minutes each there)."
        ),
    ] = False,
    warm_start: Annotated[
        bool,
        typer.Option(
            help="A team's RL learner carries on from its previous round; --no-warm-start "
            "trains every round from scratch."
        ),
    ] = True,
    resume: Annotated[
        bool,
        typer.Option(
            help="Continue the run in --out after its last finished round (more --rounds add rounds)."
        ),
    ] = False,
    overwrite: Overwrite = False,
    json_out: JsonOut = None,
    quiet: Quiet = False,
) -> None:
    """The pursuit game's iterative framework: train each team in turn against the other's policy.

    Every round's policy is saved in OUT/rounds/ and plays new games against every policy of
    the other team so far: the win-rate matrix in OUT/matrix.md and OUT/matrix.png.
    """
    from apprentice.runs.teams import summary, train_teams

    check_json(json_out)
    args = TeamsArgs(
        rounds=rounds,
        first=first,
        steps=steps,
        human_learner=human_learner,
        computer_learner=computer_learner,
        human_demos=human_demos,
        computer_demos=computer_demos,
        human_start=human_start,
        computer_start=computer_start,
        opponent=opponent,
        human_players=human_players,
        computer_players=computer_players,
        human_set=tuple(human_set or ()),
        computer_set=tuple(computer_set or ()),
        env_kwargs=env_kwargs(env_set),
        seed=seed,
        eval_games=eval_games,
        exact=exact,
        warm_start=warm_start,
    )
    data = train_teams(args, out, resume=resume, overwrite=overwrite, progress=not quiet)
    console.print(summary(data))
    console.print((out / "matrix.md").read_text())
    console.print(f"win-rate matrix: {out / 'matrix.md'}, {out / 'matrix.png'}")
    write_json(data, json_out)
