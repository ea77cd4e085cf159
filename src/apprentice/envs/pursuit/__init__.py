"""The two-team pursuit game of the pursuit-game thesis: ``apprentice/PursuitEvasion-v0``.

Team Human (players with goals) against Team Computer (faster players with smaller capture
windows) on a grid; rules in :class:`PursuitConfig` and :meth:`PursuitGame.step`. Views:

- :class:`PursuitEvasionEnv`: a Gymnasium env for one team against a fixed opponent;
- :class:`PursuitVectorEnv`: many games stepped at once in NumPy, what
  ``gymnasium.make_vec("apprentice/PursuitEvasion-v0", num_envs=n)`` gives;
- :func:`parallel_env`: a PettingZoo ``ParallelEnv`` with every player an agent, or one team's
  players against the other team played inside (needs ``pettingzoo``, extra ``multiagent``).

Either team can be played by a scripted strategy, a saved policy or a mixture of them
(:mod:`~apprentice.envs.pursuit.players`); :func:`best_response` solves Team Human's exact best
response to a fixed computer team (:mod:`~apprentice.envs.pursuit.exact`).
"""

from __future__ import annotations

from typing import Any

from apprentice.envs.pursuit.envs import PursuitEvasionEnv, PursuitVectorEnv, game_config
from apprentice.envs.pursuit.exact import BestResponse, best_response
from apprentice.envs.pursuit.game import (
    ACTIONS,
    ORIENTATIONS,
    PursuitConfig,
    PursuitGame,
    observation_names,
)
from apprentice.envs.pursuit.players import Player, ego_observations, team_player
from apprentice.envs.pursuit.strategies import (
    COMPUTER_STRATEGIES,
    HUMAN_STRATEGIES,
    chase,
    collaborative,
    evader,
)


def parallel_env(config: PursuitConfig | None = None, **kwargs: Any) -> Any:
    """The PettingZoo ``ParallelEnv`` of the game (``PursuitParallelEnv``)."""
    from apprentice.envs.pursuit.parallel import PursuitParallelEnv

    return PursuitParallelEnv(config, **kwargs)


__all__ = [
    "ACTIONS",
    "COMPUTER_STRATEGIES",
    "HUMAN_STRATEGIES",
    "ORIENTATIONS",
    "BestResponse",
    "Player",
    "PursuitConfig",
    "PursuitEvasionEnv",
    "PursuitGame",
    "PursuitVectorEnv",
    "best_response",
    "chase",
    "collaborative",
    "ego_observations",
    "evader",
    "game_config",
    "observation_names",
    "parallel_env",
    "team_player",
]
