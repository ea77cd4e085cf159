"""A person playing at the keyboard, each finished episode saved as it ends.

``apprentice play ENV --record DATASET`` opens the env's pygame window and maps arrow keys to
actions (:data:`KEYMAPS`). Turn-based games (the pursuit game) wait for a key each step;
real-time ones (the sensor car, CartPole) step at the env's frame rate with the keys held down.

Recording never loses a finished episode: when an episode ends, the whole dataset is written to
a temporary folder beside the target and swapped into place (:func:`~apprentice.data.save_dataset`),
so at every moment the target is a complete, readable dataset. A crash, a kill or Ctrl-C loses
at most the episode in progress. Recording into an existing dataset continues it (its env and
spaces must match). Every step's ``info`` is kept, so an env's outcome (the pursuit game's
``won``) is stored per episode and successful games can be picked out:
``dataset.filter(lambda t: t.infos[-1]["won"])``.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import gymnasium as gym
import numpy as np

from apprentice.data import Dataset, Trajectory, load_dataset, save_dataset
from apprentice.data.dataset import save_target
from apprentice.errors import UserError


@dataclass(frozen=True)
class KeyMap:
    """How keys become actions in one env.

    ``keys`` maps pygame key names (``"up"``, ``"left"``, ...) to actions; ``idle`` is the
    action of a real-time env when no mapped key is held (None: the env is turn-based and waits
    for a key).
    """

    keys: dict[str, Any]
    idle: Any = None
    help: str = ""
    players: tuple[dict[str, int], ...] = ()
    """Turn-based team games (the pursuit game): one key set per player of the team played, so
    two people share one keyboard; a step is played once every player has chosen."""


KEYMAPS: dict[str, KeyMap] = {
    "apprentice/PursuitEvasion-v0": KeyMap(
        {"up": [3], "left": [1], "right": [2], "down": [0]},
        help="up: forward, left/right: turn 90 degrees, down: stay (a second player of the team: "
        "w/a/d/s, a third: i/j/l/k); --env-set team=computer seats you on Team Computer",
        players=(
            {"up": 3, "left": 1, "right": 2, "down": 0},
            {"w": 3, "a": 1, "d": 2, "s": 0},
            {"i": 3, "j": 1, "l": 2, "k": 0},
            {"t": 3, "f": 1, "h": 2, "g": 0},
        ),
    ),
    "apprentice/SensorCar-v0": KeyMap(
        {"left": 1, "right": 2}, idle=0, help="left/right: turn (the car always moves forward)"
    ),
    "CartPole-v1": KeyMap({"left": 0, "right": 1}, idle=None, help="left/right: push the cart"),
    "MountainCar-v0": KeyMap(
        {"left": 0, "right": 2}, idle=1, help="left/right: accelerate; no key: coast"
    ),
    "Acrobot-v1": KeyMap({"left": 0, "right": 2}, idle=1, help="left/right: torque"),
}


class ActionSource(Protocol):
    """Where a player's actions come from: the keyboard, or a script in tests."""

    def __call__(self, env: gym.Env[Any, Any], obs: Any) -> Any | None:
        """The next action, or None to stop playing."""
        ...


class Keyboard:
    """Actions from the arrow keys of the env's pygame window (see :data:`KEYMAPS`)."""

    def __init__(self, keymap: KeyMap) -> None:
        import pygame

        self.pygame = pygame
        self.keymap = keymap
        self.codes = {pygame.key.key_code(name): action for name, action in keymap.keys.items()}
        self.player_codes = [
            {pygame.key.key_code(name): action for name, action in keys.items()}
            for keys in keymap.players
        ]

    def _team(self, size: int) -> list[int] | None:
        """One key per player of a team of ``size`` (any order; a player's last key counts)."""
        pygame = self.pygame
        if size > len(self.player_codes):
            raise UserError(
                f"apprentice play: keys for {len(self.player_codes)} players, not {size}"
            )
        chosen: dict[int, int] = {}
        while len(chosen) < size:
            event = pygame.event.wait()
            if event.type == pygame.QUIT or (
                event.type == pygame.KEYDOWN and event.key in (pygame.K_ESCAPE, pygame.K_q)
            ):
                return None
            if event.type == pygame.KEYDOWN:
                for p in range(size):
                    if event.key in self.player_codes[p]:
                        chosen[p] = self.player_codes[p][event.key]
        return [chosen[p] for p in range(size)]

    def __call__(self, env: gym.Env[Any, Any], obs: Any) -> Any | None:
        """Wait for a mapped key (turn-based), or read the keys held now (real-time)."""
        pygame = self.pygame
        nvec = getattr(getattr(env, "action_space", None), "nvec", None)
        if self.player_codes and nvec is not None and len(nvec) > 1:
            return self._team(len(nvec))
        while True:
            events = [pygame.event.wait()] if self.keymap.idle is None else pygame.event.get()
            for event in events:
                if event.type == pygame.QUIT or (
                    event.type == pygame.KEYDOWN and event.key in (pygame.K_ESCAPE, pygame.K_q)
                ):
                    return None
                turn_based = self.keymap.idle is None
                if turn_based and event.type == pygame.KEYDOWN and event.key in self.codes:
                    return self.codes[event.key]
            if self.keymap.idle is not None:
                held = pygame.key.get_pressed()
                for code, action in self.codes.items():
                    if held[code]:
                        return action
                return self.keymap.idle


class Recorder:
    """Appends finished episodes to a dataset on disk, one atomic rewrite per episode.

    Args:
        target: dataset folder or Minari id; an existing dataset there is continued.
        env: the env being played (its id and spaces are checked against an existing dataset).
        env_id: the env's id.
    """

    def __init__(self, target: str | os.PathLike[str], env: gym.Env[Any, Any], env_id: str):
        self.target = target
        self.env_id = env_id
        folder, _ = save_target(target)
        self.folder: Path = folder
        self.trajectories: list[Trajectory] = []
        self.meta: dict[str, Any] = {
            "env": env,
            "env_id": env_id,
            "expert": "human",
            "algorithm": "apprentice play (keyboard)",
        }
        if folder.exists():
            old = load_dataset(folder)
            meta = old.metadata
            if meta.env_id not in (None, env_id) or (
                meta.observation_space != env.observation_space
                or meta.action_space != env.action_space
            ):
                raise UserError(
                    f"{folder}: a dataset of {meta.env_id} ({meta.observation_space} -> "
                    f"{meta.action_space}), not of {env_id}; record into another folder"
                )
            self.trajectories = list(old.trajectories)
        self.existing = len(self.trajectories)

    def add(self, trajectory: Trajectory) -> Path:
        """Save ``trajectory`` after the ones before it; returns the dataset's folder."""
        self.trajectories.append(trajectory)
        dataset = Dataset.from_trajectories(self.trajectories, **self.meta)
        return save_dataset(dataset, self.target, overwrite=True)


def play(
    env_id: str,
    *,
    record: str | os.PathLike[str] | None = None,
    episodes: int | None = None,
    seed: int | None = None,
    source: ActionSource | None = None,
    render: bool = True,
    on_episode: Callable[[int, Trajectory], None] | None = None,
    env_kwargs: dict[str, Any] | None = None,
) -> list[Trajectory]:
    """Let a person (or ``source``) play ``env_id``; record finished episodes to ``record``.

    Args:
        env_id: a registered env; keyboard play needs an entry in :data:`KEYMAPS`.
        record: dataset to append every finished episode to (None: nothing saved).
        episodes: stop after this many episodes (None: until the player quits).
        seed: seeds the first reset (later episodes continue the env's generator).
        source: where actions come from; the keyboard when None.
        render: open the env's window (``render_mode="human"``).
        on_episode: called with (index, trajectory) after each finished episode is saved.
        env_kwargs: keyword arguments for ``gymnasium.make``.

    Returns:
        The finished episodes of this session.
    """
    from apprentice.envs import make

    if source is None and env_id not in KEYMAPS:
        raise UserError(
            f"apprentice play: no keys are defined for {env_id}; playable: "
            f"{', '.join(sorted(KEYMAPS))}"
        )
    env = make(env_id, render_mode="human" if render else None, **(env_kwargs or {}))
    recorder = Recorder(record, env, env_id) if record is not None else None
    if source is None:
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        source = Keyboard(KEYMAPS[env_id])
    done: list[Trajectory] = []
    try:
        obs, info = env.reset(seed=seed)
        for trajectory in _episodes(env, obs, info, source):
            if recorder is not None:
                recorder.add(trajectory)
            done.append(trajectory)
            if on_episode is not None:
                on_episode(len(done) - 1, trajectory)
            if episodes is not None and len(done) >= episodes:
                break
    except KeyboardInterrupt:
        pass
    finally:
        env.close()
    return done


def _episodes(
    env: gym.Env[Any, Any], obs: Any, info: dict[str, Any], source: ActionSource
) -> Iterator[Trajectory]:
    """Play episodes until ``source`` says stop; yield each one as it finishes."""
    while True:
        observations, actions, rewards, infos = [obs], [], [], []
        while True:
            action = source(env, obs)
            if action is None:
                return
            obs, reward, terminated, truncated, info = env.step(action)
            observations.append(obs)
            actions.append(np.asarray(action, dtype=env.action_space.dtype))
            rewards.append(float(reward))
            infos.append(dict(info))
            if terminated or truncated:
                break
        yield Trajectory(
            obs=np.stack(observations),
            actions=np.stack(actions),
            rewards=np.asarray(rewards),
            terminated=bool(terminated),
            truncated=bool(truncated),
            infos=tuple(infos),
        )
        obs, info = env.reset()
