"""The pursuit game as a Gymnasium env and as a natively batched Gymnasium vector env.

Both play one team (``config.team``, Team Human by default) against a fixed opponent: the
scripted strategy the config names, or any ``opponent`` function of observations (a trained
policy's ``act``, say), so either team can be the learner. The team's reward is the sum of its
players' rewards. ``info`` always holds ``winner`` (0 game on, 1 Team Human won, 2 Team Computer
won) and ``won`` (the agent's team won), so successful games can be picked out of a dataset.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from apprentice.envs.pursuit import render
from apprentice.envs.pursuit.game import (
    COMPUTERS_WIN,
    HUMANS_WIN,
    PursuitConfig,
    PursuitGame,
    StepResult,
    observation_bounds,
)
from apprentice.envs.pursuit.strategies import Strategy, strategy
from apprentice.errors import UserError


def make_config(config: PursuitConfig | None, overrides: dict[str, Any]) -> PursuitConfig:
    """``config`` (the defaults when None) with keyword ``overrides`` of its fields."""
    base = config if config is not None else PursuitConfig()
    return base.replace(**overrides) if overrides else base


class _Team:
    """One team's side of the game: spaces, decoding its actions, its opponent, its reward."""

    def __init__(self, config: PursuitConfig, opponent: Strategy | None) -> None:
        self.config = config
        self.human = config.team == "human"
        self.size = config.n_humans if self.human else config.n_computers
        other, name = ("computer", config.computer) if self.human else ("human", config.human)
        self.opponent = opponent if opponent is not None else strategy(other, name, config)
        low, high = observation_bounds(config)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self.action_space: spaces.Space[Any] = (
            spaces.Discrete(4**self.size)
            if config.joint_action
            else spaces.MultiDiscrete([4] * self.size)
        )

    def actions(self, action: np.ndarray, n: int) -> np.ndarray:
        """A batch of the agent's actions as ``(n, team_size)`` per-player actions."""
        a = np.asarray(action, dtype=np.int64)
        if self.config.joint_action:
            a = a.reshape(n)
            if a.min() < 0 or a.max() >= 4**self.size:
                raise UserError(f"pursuit: joint actions are 0..{4**self.size - 1}, got {a}")
            return np.asarray((a[:, None] // 4 ** np.arange(self.size)) % 4)
        a = a.reshape(n, self.size)
        if a.min() < 0 or a.max() > 3:
            raise UserError(f"pursuit: each player's action is 0-3, got {a}")
        return a

    def play(self, game: PursuitGame, action: np.ndarray) -> StepResult:
        mine = self.actions(action, game.n)
        theirs = np.asarray(self.opponent(game.observe()), dtype=np.int64)
        return game.step(mine, theirs) if self.human else game.step(theirs, mine)

    def reward(self, result: StepResult) -> np.ndarray:
        return np.asarray((result.human_rewards if self.human else result.computer_rewards).sum(1))

    def won(self, winner: np.ndarray) -> np.ndarray:
        return winner == (HUMANS_WIN if self.human else COMPUTERS_WIN)  # type: ignore[no-any-return]


class PursuitEvasionEnv(gym.Env[np.ndarray, np.ndarray]):
    """``apprentice/PursuitEvasion-v0``: the pursuit-game thesis's collaborative-competitive game, one team.

    Args:
        config: the rules (:class:`PursuitConfig`; the seed's experiment by default).
        render_mode: ``"rgb_array"`` or ``"human"`` (a pygame window).
        opponent: the other team's policy, observations -> its actions; the strategy the config
            names when None.
        **overrides: fields of ``config`` to replace, e.g. ``width=12, computer="collaborative"``.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 4}  # noqa: RUF012

    def __init__(
        self,
        config: PursuitConfig | None = None,
        render_mode: str | None = None,
        opponent: Strategy | None = None,
        **overrides: Any,
    ) -> None:
        self.config = make_config(config, overrides)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise UserError(f"render_mode {render_mode!r} is not one of human, rgb_array")
        self.render_mode = render_mode
        self.team = _Team(self.config, opponent)
        self.observation_space = self.team.observation_space
        self.action_space = self.team.action_space
        self.game = PursuitGame(self.config, 1)
        self.scores = np.zeros(self.config.n_players)
        self.message = ""
        self._window: Any = None
        self._clock: Any = None

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start a new game (random starts drawn from ``self.np_random``)."""
        super().reset(seed=seed)
        self.game.reset(np.array([0]), [self.np_random])
        self.scores[:] = 0.0
        self.message = ""
        if self.render_mode == "human":
            self.render()
        return self.game.observe()[0], {"winner": 0, "won": False}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One step of both teams; the reward is the agent's team's."""
        if self.game.winner[0] != 0:
            raise UserError("pursuit: the game is over; call reset() before step()")
        result = self.team.play(self.game, np.asarray(action)[None])
        self.scores += np.concatenate([result.human_rewards[0], result.computer_rewards[0]])
        winner = int(self.game.winner[0])
        if winner:
            self.message = "Team Human wins" if winner == HUMANS_WIN else "Team Computer wins"
        if self.render_mode == "human":
            self.render()
        info = {"winner": winner, "won": bool(self.team.won(self.game.winner)[0])}
        return (
            self.game.observe()[0],
            float(self.team.reward(result)[0]),
            bool(result.terminated[0]),
            bool(result.truncated[0]),
            info,
        )

    def render(self) -> np.ndarray | None:
        """An ``rgb_array`` frame, or an update of the pygame window."""
        if self.render_mode is None:
            gym.logger.warn("pursuit: render() without a render_mode; pass render_mode=...")
            return None
        if self.render_mode == "rgb_array":
            return render.to_array(render.draw(self.game, 0, self.scores, self.message))
        pygame = render._pygame()
        if self._window is None:
            pygame.display.init()
            pygame.display.set_caption("apprentice: pursuit game")
            self._window = pygame.display.set_mode(render.frame_size(self.game))
            self._clock = pygame.time.Clock()
        render.draw(self.game, 0, self.scores, self.message, self._window)
        pygame.event.pump()
        pygame.display.flip()
        self._clock.tick(self.metadata["render_fps"])
        return None

    def close(self) -> None:
        """Close the pygame window, if one is open."""
        if self._window is not None:
            render._pygame().display.quit()
            self._window = None


class PursuitVectorEnv(VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """``num_envs`` pursuit games stepped at once in NumPy (``gymnasium.make_vec`` gives it).

    Game ``i`` plays exactly as a :class:`PursuitEvasionEnv` reset with seed ``seed + i`` (or
    ``seed[i]``), given a deterministic opponent. Autoreset mode ``NEXT_STEP``, Gymnasium's
    default: the step after a game ends resets it and returns its first observation, reward 0.
    """

    metadata = {  # noqa: RUF012
        "autoreset_mode": AutoresetMode.NEXT_STEP,
        "render_modes": ["rgb_array"],
    }

    def __init__(
        self,
        num_envs: int = 1,
        config: PursuitConfig | None = None,
        render_mode: str | None = None,
        opponent: Strategy | None = None,
        **overrides: Any,
    ) -> None:
        if num_envs < 1:
            raise UserError(f"num_envs must be at least 1, got {num_envs}")
        self.config = make_config(config, overrides)
        self.render_mode = render_mode
        self.num_envs = num_envs
        self.team = _Team(self.config, opponent)
        self.single_observation_space = self.team.observation_space
        self.single_action_space = self.team.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.game = PursuitGame(self.config, num_envs)
        self.scores = np.zeros((num_envs, self.config.n_players))
        self._rngs = [seeding.np_random()[0] for _ in range(num_envs)]
        self._ended = np.zeros(num_envs, dtype=bool)
        self._all = np.arange(num_envs)

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start every game; ``seed`` an int (game ``i`` gets ``seed + i``) or one per game."""
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise UserError(f"reset: {len(seeds)} seeds for {self.num_envs} games")
        self._rngs = [seeding.np_random(s)[0] for s in seeds]
        self.game.reset(self._all, self._rngs)
        self.scores[:] = 0.0
        self._ended[:] = False
        return self.game.observe(), self._info()

    def _info(self) -> dict[str, Any]:
        everyone = np.ones(self.num_envs, dtype=bool)
        return {
            "winner": self.game.winner.copy(),
            "_winner": everyone,
            "won": self.team.won(self.game.winner),
            "_won": everyone,
        }

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every game; games that ended on the previous step start afresh instead."""
        restart = np.flatnonzero(self._ended)
        result = self.team.play(self.game, actions)
        rewards = self.team.reward(result)
        terminated, truncated = result.terminated.copy(), result.truncated.copy()
        self.scores += np.concatenate([result.human_rewards, result.computer_rewards], axis=1)
        if len(restart):
            self.game.reset(restart, [self._rngs[i] for i in restart])
            rewards[restart] = 0.0
            terminated[restart] = False
            truncated[restart] = False
            self.scores[restart] = 0.0
        self._ended = terminated | truncated
        return self.game.observe(), rewards, terminated, truncated, self._info()

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One ``rgb_array`` frame per game."""
        if self.render_mode != "rgb_array":
            return None
        return tuple(
            render.to_array(render.draw(self.game, g, self.scores[g])) for g in range(self.num_envs)
        )
