"""Who plays a team of the pursuit game: a scripted strategy, a saved policy, or a mixture of them.

A team's player is named in :class:`~apprentice.envs.pursuit.PursuitConfig` (``computer=`` or
``human=``, so ``--env-set computer=PATH`` on the command line): a scripted strategy's name
(``chase``), the folder of any saved policy (RL, BC, GAIL, ...), or a list of those, a
fictitious-play mixture that draws one member per game. :func:`team_player` turns the name into
a :class:`Player`, which every view of the game (single, vector and PettingZoo envs) steps the
same way, batched over games.

A saved policy plays a team in one of two shapes, told apart by its spaces:

- **joint**: the game's observation -> the whole team's action (``MultiDiscrete([4] * k)``, or
  one ``Discrete(4**k)``), what the single-team env trains;
- **shared**: each player's own view (:func:`ego_observations`: the observation with that player
  put first among its team, plus a one-hot of its place in the team) -> its ``Discrete(4)``
  action, one network for every player (parameter sharing, as MAPPO/IPPO), what
  ``decentralised=True`` trains.

A saved policy plays its most likely actions (``greedy_opponent=True``, the default), or samples
them with one uniform draw per game and step from that game's own generator, so game ``i`` of a
vector env plays exactly as a lone env with the same seed.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from gymnasium import spaces

from apprentice.envs.pursuit.game import PursuitConfig, observation_bounds
from apprentice.envs.pursuit.strategies import COMPUTER_STRATEGIES, HUMAN_STRATEGIES, Strategy
from apprentice.errors import UserError

if TYPE_CHECKING:
    from apprentice.nn.policy import Policy


def team_size(config: PursuitConfig, team: str) -> int:
    """Players of ``team`` (``human`` or ``computer``)."""
    return config.n_humans if team == "human" else config.n_computers


@lru_cache(maxsize=32)
def _ego_index(config: PursuitConfig, team: str) -> np.ndarray:
    """``(k, obs_dim)`` indices: row ``i`` reorders an observation as seen by player ``i`` of ``team``.

    Player ``i`` is moved first among its team (its teammates keep their order after it), and
    every block of the observation (poses, goals, distances) follows that order.
    """
    nh, nc = config.n_humans, config.n_computers
    big_n, k = config.n_players, team_size(config, team)
    rows = []
    for i in range(k):
        order = [i] + [j for j in range(k) if j != i]
        humans = order if team == "human" else list(range(nh))
        computers = order if team == "computer" else list(range(nc))
        players = humans + [nh + c for c in computers]
        index = [4 * p + f for p in players for f in range(4)]
        base = 4 * big_n
        index += [base + 3 * h + f for h in humans for f in range(3)]
        base += 3 * nh
        index += [base + h for h in humans]
        base += nh
        index += [base + h * nc + c for h in humans for c in computers]
        rows.append(index)
    return np.array(rows, dtype=np.int64)


def ego_observations(obs: np.ndarray, config: PursuitConfig, team: str) -> np.ndarray:
    """Each player's own view: ``(n, obs_dim)`` -> ``(n, k, obs_dim + k)``.

    Player ``i`` of ``team`` sees the observation reordered with itself first among its team,
    followed by a one-hot of ``i`` (players of a team may differ in speed and window).
    """
    obs = np.asarray(obs, dtype=np.float32)
    k = team_size(config, team)
    views = obs[:, _ego_index(config, team)]  # (n, k, obs_dim)
    ids = np.broadcast_to(np.eye(k, dtype=np.float32), (len(obs), k, k))
    return np.concatenate([views, ids], -1)


def ego_space(config: PursuitConfig, team: str) -> spaces.Box:
    """The observation space of one player's own view (see :func:`ego_observations`)."""
    low, high = observation_bounds(config)
    k = team_size(config, team)
    return spaces.Box(
        np.concatenate([low, np.zeros(k, np.float32)]),
        np.concatenate([high, np.ones(k, np.float32)]),
        dtype=np.float32,
    )


def joint_index(actions: np.ndarray) -> np.ndarray:
    """Per-player actions ``(n, k)`` -> the joint action ``sum_p a_p 4**p``."""
    a = np.asarray(actions, dtype=np.int64)
    return np.asarray((a * 4 ** np.arange(a.shape[1])).sum(1))


def split_joint(index: np.ndarray, k: int) -> np.ndarray:
    """Joint actions ``(n,)`` -> per-player actions ``(n, k)`` (player ``p``: digit ``p`` base 4)."""
    return np.asarray((np.asarray(index, dtype=np.int64)[:, None] // 4 ** np.arange(k)) % 4)


class Player(ABC):
    """One team's play, batched over games.

    ``act(obs, u)`` gives the team's actions ``(n, k)``; ``u`` holds one uniform draw per game
    (from the game's generator) when :attr:`stochastic`. ``probs(obs)`` gives the joint action
    distribution ``(n, 4**k)`` (joint index :func:`joint_index`), what the exact solver reads.
    ``start(games, u)`` is told when games begin (a mixture picks its member there).
    """

    stochastic = False
    """Whether :meth:`act` reads ``u``."""
    draws_at_start = False
    """Whether :meth:`start` reads ``u``."""

    def __init__(self, config: PursuitConfig, team: str, name: str) -> None:
        self.config = config
        self.team = team
        self.size = team_size(config, team)
        self.name = name

    @abstractmethod
    def act(self, obs: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
        """The team's actions in each game."""

    def probs(self, obs: np.ndarray) -> np.ndarray:
        """Joint action probabilities per game (one-hot for a deterministic player)."""
        n = len(obs)
        out = np.zeros((n, 4**self.size))
        out[np.arange(n), joint_index(self.act(obs, np.full(n, 0.5)))] = 1.0
        return out

    def start(self, games: np.ndarray, u: np.ndarray | None) -> None:  # noqa: B027 - most players keep nothing per game
        """Games ``games`` (indices into the batch) start afresh."""

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Most likely actions (a :data:`Strategy`)."""
        return self.act(obs, np.full(len(obs), 0.5))


class ScriptedPlayer(Player):
    """A scripted strategy (deterministic), or any function of observations."""

    def __init__(self, config: PursuitConfig, team: str, name: str, fn: Strategy) -> None:
        super().__init__(config, team, name)
        self.fn = fn

    def act(self, obs: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
        """The strategy's actions."""
        return np.asarray(self.fn(obs), dtype=np.int64).reshape(len(obs), self.size)


def _dim_probs(policy: Policy, obs: np.ndarray) -> list[np.ndarray] | None:
    """Per-dimension action probabilities of a categorical policy, or None if it has none."""
    import torch

    from apprentice.nn.heads import CategoricalHead

    head = getattr(policy, "head", None)
    if not isinstance(head, CategoricalHead) or not hasattr(policy, "dist_params"):
        return None
    with torch.no_grad():
        params = policy.dist_params(obs).double()
    chunks = torch.split(params, head.nvec, -1)
    return [torch.softmax(c, -1).numpy() for c in chunks]


class PolicyPlayer(Player):
    """A saved policy playing a team, joint or shared (see the module docs)."""

    def __init__(
        self, config: PursuitConfig, team: str, name: str, policy: Policy, *, greedy: bool
    ) -> None:
        super().__init__(config, team, name)
        self.policy = policy
        k = self.size
        obs_dim = int(observation_bounds(config)[0].shape[0])
        got = policy.observation_space.shape
        space = policy.action_space
        joint = spaces.Discrete(4**k)
        if got == (obs_dim,) and (
            space == spaces.MultiDiscrete([4] * k)
            or (isinstance(space, spaces.Discrete) and space.n == 4**k)
        ):
            self.shared = False
        elif got == (obs_dim + k,) and isinstance(space, spaces.Discrete) and space.n == 4:
            self.shared = True
        else:
            raise UserError(
                f"{name}: a policy of {policy.observation_space} -> {space} cannot play Team "
                f"{team.capitalize()} of this game ({k} players): it needs observations of "
                f"{obs_dim} entries and {spaces.MultiDiscrete([4] * k)} or {joint} actions (a "
                f"joint team policy), or {obs_dim + k} entries and Discrete(4) (one player's "
                f"view, decentralised=True); was it trained on another team or game size?"
            )
        self.stochastic = not greedy
        self._probs_known = _dim_probs(policy, np.zeros((1, got[0]), np.float32)) is not None
        if self.stochastic and not self._probs_known:
            raise UserError(
                f"{name}: greedy_opponent=False needs a policy with action probabilities "
                f"(a categorical policy network); this {type(policy).__name__} has none"
            )

    def _inputs(self, obs: np.ndarray) -> np.ndarray:
        if not self.shared:
            return np.asarray(obs, dtype=np.float32)
        views = ego_observations(obs, self.config, self.team)
        return views.reshape(len(obs) * self.size, -1)

    def probs(self, obs: np.ndarray) -> np.ndarray:
        """Joint action probabilities: the product over players of each one's distribution."""
        n, k = len(obs), self.size
        dims = _dim_probs(self.policy, self._inputs(obs)) if self._probs_known else None
        if dims is None:
            return super().probs(obs)
        if self.shared:
            per = dims[0].reshape(n, k, 4)
            dims = [per[:, p] for p in range(k)]
        if len(dims) == 1:  # a joint Discrete(4**k) head
            return dims[0]
        out = np.ones((n, 1))
        for p in range(k):  # joint index: player p is digit p, so the last varies slowest
            out = (dims[p][:, :, None] * out[:, None, :]).reshape(n, -1)
        return out

    def act(self, obs: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
        """Most likely actions, or (when stochastic) one inverse-CDF draw per game from ``u``."""
        n, k = len(obs), self.size
        if self.stochastic:
            assert u is not None
            cdf = self.probs(obs).cumsum(1)
            index = (cdf < (np.asarray(u) * cdf[:, -1])[:, None]).sum(1)
            return split_joint(np.minimum(index, 4**k - 1), k)
        a = np.asarray(self.policy.act(self._inputs(obs), deterministic=True), dtype=np.int64)
        if self.shared or a.ndim == 2:
            return a.reshape(n, k)
        return split_joint(a.reshape(n), k)


class MixturePlayer(Player):
    """A fictitious-play mixture: each game draws one member at its start, uniformly."""

    draws_at_start = True

    def __init__(self, config: PursuitConfig, team: str, name: str, members: list[Player]) -> None:
        super().__init__(config, team, name)
        self.members = members
        self.stochastic = any(m.stochastic for m in members)
        self.pick = np.zeros(0, dtype=np.int64)

    def start(self, games: np.ndarray, u: np.ndarray | None) -> None:
        """Each starting game draws its member."""
        assert u is not None
        games = np.asarray(games, dtype=np.int64)
        if len(games) and games.max() >= len(self.pick):
            self.pick = np.concatenate(
                [self.pick, np.zeros(games.max() + 1 - len(self.pick), dtype=np.int64)]
            )
        self.pick[games] = np.minimum(
            (np.asarray(u) * len(self.members)).astype(np.int64), len(self.members) - 1
        )

    def act(self, obs: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
        """Each game's member acts."""
        n = len(obs)
        out = np.zeros((n, self.size), dtype=np.int64)
        pick = self.pick[:n] if len(self.pick) >= n else np.zeros(n, dtype=np.int64)
        for m, member in enumerate(self.members):
            rows = np.flatnonzero(pick == m)
            if len(rows):
                out[rows] = member.act(obs[rows], None if u is None else np.asarray(u)[rows])
        return out

    def probs(self, obs: np.ndarray) -> np.ndarray:
        """Not defined per state: a mixture is drawn once per game."""
        raise UserError(
            f"{self.name}: a mixture of policies is drawn once per game, so it has no action "
            "probabilities per state; the exact best response is defined against one policy"
        )


def _load(path: Path) -> Policy:
    from apprentice.nn.policy import load_policy

    return load_policy(path)


def team_player(
    config: PursuitConfig, team: str, name: Any = None, *, greedy: bool | None = None
) -> Player:
    """The :class:`Player` ``name`` describes for ``team``; the config's own when None.

    ``name``: a scripted strategy's name, a saved policy folder, a list of those (a mixture),
    a :class:`~apprentice.nn.policy.Policy`, a :class:`Player`, or a function of observations.
    """
    if name is None:
        name = config.computer if team == "computer" else config.human
    greedy = config.greedy_opponent if greedy is None else greedy
    if isinstance(name, Player):
        return name
    known = COMPUTER_STRATEGIES if team == "computer" else HUMAN_STRATEGIES
    if isinstance(name, str) and name in known:
        return ScriptedPlayer(config, team, name, known[name](config))
    if isinstance(name, str | Path):
        path = Path(name).expanduser()
        if not path.is_dir():
            raise UserError(
                f"PursuitConfig.{team}: {str(name)!r} is neither a Team {team.capitalize()} "
                f"strategy ({', '.join(sorted(known))}) nor a saved policy folder"
            )
        return PolicyPlayer(config, team, str(name), _load(path), greedy=greedy)
    if isinstance(name, Sequence):
        items = list(name)
        if not items:
            raise UserError(f"PursuitConfig.{team}: an empty list names no player")
        if len(items) == 1:
            return team_player(config, team, items[0], greedy=greedy)
        members = [team_player(config, team, m, greedy=greedy) for m in items]
        return MixturePlayer(config, team, " + ".join(m.name for m in members), members)
    from apprentice.nn.policy import Policy

    if isinstance(name, Policy):
        return PolicyPlayer(config, team, type(name).__name__, name, greedy=greedy)
    if callable(name):
        return ScriptedPlayer(config, team, getattr(name, "__name__", "function"), name)
    raise UserError(f"PursuitConfig.{team}: cannot play a {type(name).__name__}")


__all__ = [
    "MixturePlayer",
    "Player",
    "PolicyPlayer",
    "ScriptedPlayer",
    "ego_observations",
    "ego_space",
    "joint_index",
    "split_joint",
    "team_player",
    "team_size",
]
