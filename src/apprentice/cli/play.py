"""``apprentice play``: a person plays an environment at the keyboard, every episode recorded."""

from __future__ import annotations

from typing import Annotated, Any

import typer

from apprentice.cli.common import EnvOptions, console, env_kwargs


def play(
    env: Annotated[str, typer.Argument(help="Environment id, e.g. apprentice/PursuitEvasion-v0.")],
    record: Annotated[
        str | None,
        typer.Option(help="Dataset to append each finished episode to (continued if it exists)."),
    ] = None,
    episodes: Annotated[
        int | None, typer.Option(min=1, help="Stop after this many episodes (default: until Esc).")
    ] = None,
    seed: Annotated[int | None, typer.Option(help="Seed of the first episode.")] = None,
    env_set: EnvOptions = None,
) -> None:
    """Play ENV at the keyboard (arrow keys); every finished episode is saved as it ends.

    Esc, q, closing the window or Ctrl-C stops; only the episode in progress is lost. In the
    pursuit game `--env-set team=computer` seats you on Team Computer (against the evader, or
    `--env-set human=POLICY`), and a team of two is played by two people on one keyboard
    (arrows and w/a/d/s); every player's action is recorded, so the games teach both teams.
    """
    from apprentice.experts.play import KEYMAPS
    from apprentice.experts.play import play as play_env

    keymap = KEYMAPS.get(env)
    if keymap is not None:
        console.print(f"{env}: {keymap.help}; Esc or q stops")

    def ended(index: int, trajectory: Any) -> None:
        info = trajectory.infos[-1] if trajectory.infos else {}
        won = info.get("won")
        outcome = "ended" if won is None else ("won" if won else "lost")
        where = f", saved to {record}" if record is not None else ""
        console.print(
            f"episode {index + 1}: {outcome}, return {float(trajectory.rewards.sum()):.2f}, "
            f"{len(trajectory)} steps{where}"
        )

    done = play_env(
        env,
        record=record,
        episodes=episodes,
        seed=seed,
        on_episode=ended,
        env_kwargs=env_kwargs(env_set),
    )
    if record is not None:
        console.print(f"{len(done)} episodes recorded this session into {record}")
