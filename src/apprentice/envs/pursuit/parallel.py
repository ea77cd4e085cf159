"""The pursuit game with both teams as agents: a PettingZoo ``ParallelEnv``.

Agents ``human_0 .. human_{n_H-1}`` and ``computer_0 .. computer_{n_C-1}``, each with
``Discrete(4)`` actions and the full state as its observation (everything is visible to everyone,
the pursuit-game thesis's §3.1). Rewards are each player's own (see :meth:`PursuitGame.step`). A player leaves
``agents`` after the step in which it is captured or reaches its goal (``terminated``); when a
team wins, every remaining player is terminated; when time runs out, truncated.

``agents="human"`` (or ``"computer"``) makes only that team's players agents; the other team is
played inside the env by the config's ``computer`` (or ``human``) player, a scripted strategy or
a saved policy (:mod:`apprentice.envs.pursuit.players`), drawing from the env's generator as the
Gymnasium envs do, so a seed gives the same game in all three views. ``infos[agent]["actions"]``
holds every player's action of the step, humans first.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.utils import seeding
from pettingzoo import ParallelEnv

from apprentice.envs.pursuit import render
from apprentice.envs.pursuit.envs import make_config
from apprentice.envs.pursuit.game import (
    ACTIVE,
    PursuitConfig,
    PursuitGame,
    observation_bounds,
)
from apprentice.envs.pursuit.players import Player, team_player
from apprentice.errors import UserError


class PursuitParallelEnv(ParallelEnv[str, np.ndarray, int]):  # type: ignore[misc]
    """Both teams of the pursuit game as PettingZoo agents (see the module docs)."""

    metadata = {  # noqa: RUF012
        "name": "pursuit_evasion_v0",
        "render_modes": ["rgb_array"],
        "is_parallelizable": True,
    }

    def __init__(
        self,
        config: PursuitConfig | None = None,
        render_mode: str | None = None,
        agents: str = "all",
        opponent: Any = None,
        **overrides: Any,
    ) -> None:
        self.config = make_config(config, overrides)
        self.render_mode = render_mode
        if agents not in ("all", "human", "computer"):
            raise UserError(f"parallel_env: agents={agents!r} is not 'all', 'human' or 'computer'")
        nh, nc = self.config.n_humans, self.config.n_computers
        self.opponent: Player | None = None
        if agents != "all":
            other = "computer" if agents == "human" else "human"
            self.opponent = team_player(self.config, other, opponent)
        self.possible_agents = (
            [f"human_{i}" for i in range(nh)] if agents in ("all", "human") else []
        ) + ([f"computer_{j}" for j in range(nc)] if agents in ("all", "computer") else [])
        self.team = agents
        self._all_players = [f"human_{i}" for i in range(nh)] + [f"computer_{j}" for j in range(nc)]
        self.agents: list[str] = []
        low, high = observation_bounds(self.config)
        self._obs_space = spaces.Box(low, high, dtype=np.float32)
        self._act_space = spaces.Discrete(4)
        self.game = PursuitGame(self.config, 1)
        self.scores = np.zeros(self.config.n_players)
        self._rng = seeding.np_random()[0]

    def observation_space(self, agent: str) -> spaces.Space[Any]:
        """The full state vector, for every agent."""
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Space[Any]:
        """Stay, turn left, turn right, move forward."""
        return self._act_space

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start a new game."""
        if seed is not None or not self.agents:
            self._rng = seeding.np_random(seed)[0] if seed is not None else self._rng
        self.game.reset(np.array([0]), [self._rng])
        if self.opponent is not None and self.opponent.draws_at_start:
            self.opponent.start(np.array([0]), np.array([self._rng.random()]))
        self.agents = list(self.possible_agents)
        self.scores[:] = 0.0
        obs = self.game.observe()[0]
        return {a: obs for a in self.agents}, {a: {"winner": 0} for a in self.agents}

    def step(
        self, actions: dict[str, int]
    ) -> tuple[
        dict[str, np.ndarray],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """One simultaneous step of every agent still in play."""
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise UserError(f"pursuit: no action for {', '.join(missing)}")
        every = np.array(
            [int(actions.get(a, 0)) if a in self.agents else 0 for a in self._all_players]
        )
        nh = self.config.n_humans
        if self.opponent is not None:
            u = np.array([self._rng.random()]) if self.opponent.stochastic else None
            theirs = np.asarray(self.opponent.act(self.game.observe(), u), dtype=np.int64)[0]
            if self.team == "human":
                every[nh:] = theirs
            else:
                every[:nh] = theirs
        result = self.game.step(every[None, :nh], every[None, nh:])
        rewards = np.concatenate([result.human_rewards[0], result.computer_rewards[0]])
        self.scores += rewards
        over = bool(result.terminated[0]) or bool(result.truncated[0])
        obs = self.game.observe()[0]
        winner = int(self.game.winner[0])
        index = {a: i for i, a in enumerate(self._all_players)}
        out_of_play = {a: self.game.status[0, index[a]] != ACTIVE for a in self.agents}
        terms = {a: bool(out_of_play[a] or result.terminated[0]) for a in self.agents}
        truncs = {a: bool(result.truncated[0]) and not terms[a] for a in self.agents}
        step_out = (
            {a: obs for a in self.agents},
            {a: float(rewards[index[a]]) for a in self.agents},
            terms,
            truncs,
            {a: {"winner": winner, "actions": every.copy()} for a in self.agents},
        )
        self.agents = [] if over else [a for a in self.agents if not terms[a]]
        return step_out

    def render(self) -> np.ndarray | None:
        """An ``rgb_array`` frame."""
        if self.render_mode != "rgb_array":
            return None
        return render.to_array(render.draw(self.game, 0, self.scores))

    def close(self) -> None:
        """Nothing to release."""
