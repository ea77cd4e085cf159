"""The pursuit game as a Gymnasium env and as a natively batched Gymnasium vector env.

Both play one team (``config.team``, Team Human by default) against a fixed opponent: the
scripted strategy or saved policy the config names (:mod:`apprentice.envs.pursuit.players`), or
any ``opponent`` given in Python, so either team can be the learner. The team's reward is the
sum of its players' rewards. ``info`` always holds ``winner`` (0 game on, 1 Team Human won, 2
Team Computer won), ``won`` (the agent's team won), so successful games can be picked out of a
dataset, and after a step ``actions`` and ``rewards``: every player's action and reward in it
(humans first), so a recorded game holds both teams' demonstrations
(:func:`~apprentice.envs.pursuit.players.team_demos`).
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
    ONGOING,
    PursuitConfig,
    PursuitGame,
    StepResult,
    observation_bounds,
)
from apprentice.envs.pursuit.players import ego_observations, ego_space, split_joint, team_player
from apprentice.errors import UserError


def make_config(config: PursuitConfig | None, overrides: dict[str, Any]) -> PursuitConfig:
    """``config`` (the defaults when None) with keyword ``overrides`` of its fields."""
    base = config if config is not None else PursuitConfig()
    return base.replace(**overrides) if overrides else base


def game_config(env: Any) -> PursuitConfig | None:
    """The rules of the pursuit game ``env`` plays, None when it is not a pursuit game.

    ``env`` is a :class:`PursuitEvasionEnv` or :class:`PursuitVectorEnv`, wrapped or not, or a
    :class:`~gymnasium.vector.SyncVectorEnv` of the former (an async vector env's copies live in
    other processes, so it gives None).
    """
    base = getattr(env, "unwrapped", env)
    copies = getattr(base, "envs", None)
    if isinstance(copies, list | tuple) and copies:
        base = getattr(copies[0], "unwrapped", copies[0])
    config = getattr(base, "config", None)
    return config if isinstance(config, PursuitConfig) else None


class _Team:
    """One team's side of the game: spaces, decoding its actions, its opponent, its reward."""

    def __init__(self, config: PursuitConfig, opponent: Any) -> None:
        self.config = config
        self.human = config.team == "human"
        self.size = config.n_humans if self.human else config.n_computers
        self.name = config.team
        self.shared = config.decentralised
        self.n_sub: int | None = None
        """Sub-envs shown when decentralised (None: every player of every game)."""
        self.opponent = team_player(config, "computer" if self.human else "human", opponent)
        low, high = observation_bounds(config)
        self.observation_space: spaces.Box = (
            ego_space(config, self.name) if self.shared else spaces.Box(low, high, dtype=np.float32)
        )
        if self.shared:
            if config.joint_action:
                raise UserError(
                    "PursuitConfig: decentralised=True gives each player its own Discrete(4) "
                    "action; it cannot be combined with joint_action=True"
                )
            self.action_space: spaces.Space[Any] = spaces.Discrete(4)
        elif config.joint_action:
            self.action_space = spaces.Discrete(4**self.size)
        else:
            self.action_space = spaces.MultiDiscrete([4] * self.size)

    def actions(self, action: np.ndarray, n: int) -> np.ndarray:
        """A batch of the agent's actions as ``(n, team_size)`` per-player actions."""
        a = np.asarray(action, dtype=np.int64)
        if self.shared and a.size < n * self.size:  # the last game's unseen players stay
            a = np.concatenate([a.reshape(-1), np.zeros(n * self.size - a.size, dtype=np.int64)])
        if self.config.joint_action:
            a = a.reshape(n)
            if a.min() < 0 or a.max() >= 4**self.size:
                raise UserError(f"pursuit: joint actions are 0..{4**self.size - 1}, got {a}")
            return split_joint(a, self.size)
        a = a.reshape(n, self.size)
        if a.min() < 0 or a.max() > 3:
            raise UserError(f"pursuit: each player's action is 0-3, got {a}")
        return a

    def observe(self, game: PursuitGame) -> np.ndarray:
        """The agent's observations: the state per game, or (decentralised) each player's view."""
        obs = game.observe()
        if not self.shared:
            return obs
        views = ego_observations(obs, self.config, self.name).reshape(game.n * self.size, -1)
        return views[: self.n_sub] if self.n_sub is not None else views

    def start(self, games: np.ndarray, rngs: list[np.random.Generator]) -> None:
        """Games ``games`` were just reset: the opponent may draw what it plays in them."""
        if self.opponent.draws_at_start:
            self.opponent.start(np.asarray(games), np.array([rng.random() for rng in rngs]))

    def play(
        self, game: PursuitGame, action: np.ndarray, rngs: list[np.random.Generator]
    ) -> tuple[StepResult, np.ndarray]:
        """Step every game with the agent's ``action``; also returns all players' actions."""
        mine = self.actions(action, game.n)
        u = None
        if self.opponent.stochastic:  # one draw per game in play, from the game's generator
            live = game.winner == ONGOING
            u = np.array([rng.random() if on else 0.5 for rng, on in zip(rngs, live, strict=True)])
        theirs = np.asarray(self.opponent.act(game.observe(), u), dtype=np.int64)
        human, computer = (mine, theirs) if self.human else (theirs, mine)
        return game.step(human, computer), np.concatenate([human, computer], axis=1)

    def reward(self, result: StepResult) -> np.ndarray:
        return np.asarray((result.human_rewards if self.human else result.computer_rewards).sum(1))

    def won(self, winner: np.ndarray) -> np.ndarray:
        return winner == (HUMANS_WIN if self.human else COMPUTERS_WIN)  # type: ignore[no-any-return]


class PursuitEvasionEnv(gym.Env[np.ndarray, np.ndarray]):
    """``apprentice/PursuitEvasion-v0``: the pursuit-game thesis's collaborative-competitive game, one team.

    Args:
        config: the rules (:class:`PursuitConfig`; the seed's experiment by default).
        render_mode: ``"rgb_array"`` or ``"human"`` (a pygame window).
        opponent: the other team's player: a policy, a function of observations, a scripted
            strategy's name or a saved policy folder; the config's ``computer``/``human`` when None.
        **overrides: fields of ``config`` to replace, e.g. ``width=12, computer="collaborative"``.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 4}  # noqa: RUF012

    def __init__(
        self,
        config: PursuitConfig | None = None,
        render_mode: str | None = None,
        opponent: Any = None,
        **overrides: Any,
    ) -> None:
        self.config = make_config(config, overrides)
        team_size = self.config.n_humans if self.config.team == "human" else self.config.n_computers
        if self.config.decentralised and team_size > 1:
            raise UserError(
                "PursuitConfig.decentralised: one Gymnasium env is one agent, and this team has "
                f"{team_size} players; use gymnasium.make_vec (one sub-env per player) or "
                "apprentice.envs.pursuit.parallel_env"
            )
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
        self.team.start(np.array([0]), [self.np_random])
        self.scores[:] = 0.0
        self.message = ""
        if self.render_mode == "human":
            self.render()
        return self.team.observe(self.game)[0], {"winner": 0, "won": False}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One step of both teams; the reward is the agent's team's."""
        if self.game.winner[0] != 0:
            raise UserError("pursuit: the game is over; call reset() before step()")
        result, played = self.team.play(self.game, np.asarray(action)[None], [self.np_random])
        self.scores += np.concatenate([result.human_rewards[0], result.computer_rewards[0]])
        winner = int(self.game.winner[0])
        if winner:
            self.message = "Team Human wins" if winner == HUMANS_WIN else "Team Computer wins"
        if self.render_mode == "human":
            self.render()
        info = {
            "winner": winner,
            "won": bool(self.team.won(self.game.winner)[0]),
            "actions": played[0],
            "rewards": np.concatenate([result.human_rewards[0], result.computer_rewards[0]]),
        }
        return (
            self.team.observe(self.game)[0],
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
        pygame = render.pygame_module()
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
            render.pygame_module().display.quit()
            self._window = None


class PursuitVectorEnv(VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """``num_envs`` pursuit games stepped at once in NumPy (``gymnasium.make_vec`` gives it).

    Game ``i`` plays exactly as a :class:`PursuitEvasionEnv` reset with seed ``seed + i`` (or
    ``seed[i]``), the opponent included (a sampling opponent draws from each game's own
    generator). Autoreset mode ``NEXT_STEP``, Gymnasium's default: the step after a game ends
    resets it and returns its first observation, reward 0. With ``decentralised=True`` each
    game is ``k`` consecutive sub-envs, one per player of the team (when ``num_envs`` is not a
    multiple of ``k``, the last game's remaining players stay put); seeds then go per game
    (``seed + i`` for game ``i``).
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
        opponent: Any = None,
        **overrides: Any,
    ) -> None:
        if num_envs < 1:
            raise UserError(f"num_envs must be at least 1, got {num_envs}")
        self.config = make_config(config, overrides)
        self.render_mode = render_mode
        self.num_envs = num_envs
        self.team = _Team(self.config, opponent)
        self.per_game = self.team.size if self.team.shared else 1
        """Sub-envs per game: the team's players when decentralised, else 1."""
        self.n_games = -(-num_envs // self.per_game)
        self.team.n_sub = num_envs if self.team.shared else None
        if num_envs % self.per_game and num_envs > self.per_game:  # not a one-env probe
            gym.logger.warn(
                f"decentralised: num_envs {num_envs} is not a multiple of the team's "
                f"{self.per_game} players, so the last game's other players stay put; give a "
                "multiple to train"
            )
        self.single_observation_space = self.team.observation_space
        self.single_action_space = self.team.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.game = PursuitGame(self.config, self.n_games)
        self.scores = np.zeros((self.n_games, self.config.n_players))
        self._rngs = [seeding.np_random()[0] for _ in range(self.n_games)]
        self._ended = np.zeros(self.n_games, dtype=bool)
        self._all = np.arange(self.n_games)
        self._played = np.zeros((self.n_games, self.config.n_players), dtype=np.int64)
        self._paid = np.zeros((self.n_games, self.config.n_players))

    def reset(
        self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start every game; ``seed`` an int (game ``i`` gets ``seed + i``) or one per game."""
        n = self.n_games
        if seed is None:
            seeds: list[int | None] = [None] * n
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) == self.num_envs and self.per_game > 1:
                seeds = seeds[:: self.per_game]
            if len(seeds) != n:
                raise UserError(f"reset: {len(seeds)} seeds for {n} games")
        self._rngs = [seeding.np_random(s)[0] for s in seeds]
        self.game.reset(self._all, self._rngs)
        self.team.start(self._all, self._rngs)
        self.scores[:] = 0.0
        self._ended[:] = False
        self._played[:] = 0
        self._paid[:] = 0.0
        return self.team.observe(self.game), self._info()

    def _per_env(self, x: np.ndarray) -> np.ndarray:
        if self.per_game == 1:
            return x
        return np.repeat(x, self.per_game, axis=0)[: self.num_envs]

    def _info(self) -> dict[str, Any]:
        everyone = np.ones(self.num_envs, dtype=bool)
        return {
            "winner": self._per_env(self.game.winner.copy()),
            "_winner": everyone,
            "won": self._per_env(self.team.won(self.game.winner)),
            "_won": everyone,
            "actions": self._per_env(self._played.copy()),
            "_actions": everyone,
            "rewards": self._per_env(self._paid.copy()),
            "_rewards": everyone,
        }

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every game; games that ended on the previous step start afresh instead."""
        restart = np.flatnonzero(self._ended)
        result, self._played = self.team.play(self.game, actions, self._rngs)
        rewards = self.team.reward(result)
        terminated, truncated = result.terminated.copy(), result.truncated.copy()
        self._paid = np.concatenate([result.human_rewards, result.computer_rewards], axis=1)
        self.scores += self._paid
        if len(restart):
            rngs = [self._rngs[i] for i in restart]
            self.game.reset(restart, rngs)
            self.team.start(restart, rngs)
            rewards[restart] = 0.0
            terminated[restart] = False
            truncated[restart] = False
            self.scores[restart] = 0.0
            self._played[restart] = 0
            self._paid[restart] = 0.0
        self._ended = terminated | truncated
        return (
            self.team.observe(self.game),
            self._per_env(rewards),
            self._per_env(terminated),
            self._per_env(truncated),
            self._info(),
        )

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One ``rgb_array`` frame per game."""
        if self.render_mode != "rgb_array":
            return None
        return tuple(
            render.to_array(render.draw(self.game, g, self.scores[g])) for g in range(self.n_games)
        )


EVAL_SEED = 1_000_000
"""Game ``i`` of an evaluation is reset with seed ``EVAL_SEED + i`` (the Table 4.1 benchmark's)."""


def play_games(
    config: PursuitConfig,
    human: Any,
    computer: Any,
    games: int = 1000,
    seed: int = EVAL_SEED,
) -> np.ndarray:
    """Whether Team Human won each of ``games`` new games, game ``i`` reset with ``seed + i``.

    ``human`` and ``computer`` name players as :func:`team_player` does; saved policies play
    their most likely actions (the computer team samples if ``config.greedy_opponent`` is False).
    """
    cfg = config.replace(team="human", decentralised=False, joint_action=False)
    env = PursuitVectorEnv(games, cfg, opponent=team_player(cfg, "computer", computer))
    humans = team_player(cfg, "human", human, greedy=True)
    obs, _ = env.reset(seed=seed)
    won = np.full(games, -1)
    for _ in range(cfg.max_steps):
        obs, _, term, trunc, info = env.step(humans.act(obs, np.full(games, 0.5)))
        new = (term | trunc) & (won < 0)
        won[new] = info["won"][new]
        if (won >= 0).all():
            break
    return won.astype(bool)
