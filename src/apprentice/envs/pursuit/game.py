"""The rules of the pursuit game, for many games at once in NumPy.

:class:`PursuitConfig` holds every rule's constants; :class:`PursuitGame` holds the state of
``n`` games as arrays and steps them all with one call. The Gymnasium, vector and PettingZoo
envs of :mod:`apprentice.envs.pursuit` are thin views of it, so they all play one game.

Coordinates: cells ``(x, y)`` with ``0 <= x < width``, ``0 <= y < height``, ``y`` growing
downwards (south). Orientations ``0 E, 1 S, 2 W, 3 N`` (the pursuit-game thesis's §3.2); actions
``0 stay, 1 turn left, 2 turn right, 3 move forward``. Players ``0 .. n_humans - 1`` are Team
Human, the rest Team Computer.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from apprentice.errors import UserError

ORIENTATIONS = ("east", "south", "west", "north")
ACTIONS = ("stay", "left", "right", "forward")
STAY, LEFT, RIGHT, FORWARD = range(4)
DIRS = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]], dtype=np.int64)
"""Unit step of each orientation (``y`` grows southwards)."""
ACTIVE, CAPTURED, HOME = 0, 1, 2
"""A player's status: in play, captured (out, drawn yellow), or a human at its goal (out, safe)."""
ONGOING, HUMANS_WIN, COMPUTERS_WIN = 0, 1, 2
"""``winner`` of a game."""
DRAW = 256
"""Candidate starts a game draws from its generator at a time."""


def _per_player(value: Any, n: int, name: str, pair: bool = False) -> tuple[Any, ...]:
    """``value`` for each of ``n`` players: one value for all, or a sequence of ``n``."""
    out: tuple[Any, ...]
    if pair:
        if isinstance(value, int):
            return ((value, value),) * n
        items = list(value)
        if len(items) == 2 and all(isinstance(v, int) for v in items):
            return (tuple(items),) * n
        out = tuple(tuple(int(x) for x in v) for v in items)
    else:
        out = (int(value),) * n if isinstance(value, int) else tuple(int(v) for v in value)
    if len(out) != n:
        raise UserError(
            f"PursuitConfig.{name}: {len(out)} values for {n} players; give one value for "
            f"all or one per player"
        )
    return out


@dataclass(frozen=True, kw_only=True)
class PursuitConfig:
    """The game's rules; the defaults are the pursuit-game thesis's experiment (its Chapter 4 table).

    Capture windows are ``(depth, width)`` boxes aligned with the player's orientation: they
    start at the player's own row (its "base") and reach ``depth`` cells ahead of it, centred
    across, ``width`` cells wide (odd). A player facing east at ``(x, y)`` with a 3x3 window
    covers ``x..x+2`` by ``y-1..y+1``; the part outside the grid is simply cut off.
    """

    width: int = 8
    """Grid width ``w``."""
    height: int = 8
    """Grid height ``h``."""
    n_humans: int = 1
    """Players of Team Human, ``n_H``."""
    n_computers: int = 2
    """Players of Team Computer, ``n_C``."""
    human_speeds: int | tuple[int, ...] = 1
    """Cells a human player moves forward, ``v_H`` (one for all, or one per player)."""
    computer_speeds: int | tuple[int, ...] = (3, 5)
    """Cells each computer player moves forward, ``v_C``."""
    human_windows: Any = (5, 5)
    """Capture window ``(depth, width)`` of the human players (one for all, or one per player)."""
    computer_windows: Any = (3, 3)
    """Capture window of the computer players."""
    goals: tuple[tuple[int, int], ...] | None = None
    """Goal cell of each human player; None: the far corner ``(w-1, h-1)`` for all (the seed's
    (8, 8)). Use :attr:`random_goals` for a fresh goal each game."""
    random_goals: bool = False
    """Draw each human's goal at random at every reset (overrides :attr:`goals`)."""
    goal_reward: float = 1.0
    """``R``: paid to a human player reaching its goal."""
    capture_reward: float = 1.0
    """``C``: paid per opponent captured (to humans at their goal, to computers at once) and
    taken from a player when it is captured."""
    distance_cost: float = 0.01
    """``lambda_1``: per step, times the l1 distance of a human player to its goal."""
    step_cost: float = 0.01
    """``lambda_2``: per step, for each human player still playing."""
    max_steps: int = 50
    """Time limit: when it passes, Team Computer wins (the episode is truncated)."""
    starts: tuple[tuple[int, int, int], ...] | None = None
    """Fixed start ``(x, y, orientation)`` of every player (humans first); None: random."""
    computer: str | tuple[str, ...] = "chase"
    """Who plays Team Computer when the agent does not: ``chase`` (the pursuit-game thesis: each
    takes the shortest path to its nearest human), ``collaborative`` (one baits, the others close
    in from outside the human's window, as its Figure 3.1), the folder of a saved policy, or a
    list of those (a fictitious-play mixture: each game draws one member); see
    :mod:`apprentice.envs.pursuit.players`."""
    human: str | tuple[str, ...] = "evader"
    """Who plays Team Human when the agent plays Team Computer: ``evader``, a saved policy's
    folder, or a list of those."""
    team: str = "human"
    """The team the Gymnasium env's agent plays: ``human`` or ``computer``."""
    joint_action: bool = False
    """Give the Gymnasium env one ``Discrete(4**n)`` action (the team's joint action) instead of
    ``MultiDiscrete([4] * n)``, for learners like DQN that need Discrete actions."""
    decentralised: bool = False
    """Each player of the agent's team is an agent of its own, acting on its own view (the
    observation with itself first, plus a one-hot of its place in the team) with ``Discrete(4)``
    actions, one policy shared by all (as MAPPO/IPPO). The vector env's ``num_envs`` sub-envs are
    then ``num_envs / team size`` games, one sub-env per player, each paid the team's reward."""
    greedy_opponent: bool = True
    """A saved policy playing the other team plays its most likely actions; False: it samples them,
    one draw per game and step from that game's generator."""
    _speeds: tuple[int, ...] = field(init=False, repr=False, compare=False)
    _windows: tuple[tuple[int, int], ...] = field(init=False, repr=False, compare=False)
    _goals: tuple[tuple[int, int], ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("width", "height", "n_humans", "n_computers", "max_steps"):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise UserError(f"PursuitConfig.{name} must be a positive integer, got {value!r}")
        for name in ("goal_reward", "capture_reward", "distance_cost", "step_cost"):
            if not getattr(self, name) >= 0:
                raise UserError(f"PursuitConfig.{name} must be >= 0, got {getattr(self, name)}")
        nh, nc = self.n_humans, self.n_computers
        speeds = _per_player(self.human_speeds, nh, "human_speeds") + _per_player(
            self.computer_speeds, nc, "computer_speeds"
        )
        windows = _per_player(self.human_windows, nh, "human_windows", pair=True) + _per_player(
            self.computer_windows, nc, "computer_windows", pair=True
        )
        if any(v < 1 for v in speeds):
            raise UserError(f"PursuitConfig speeds must be >= 1 cell, got {speeds}")
        for depth, width in windows:
            if depth < 1 or width < 1 or width % 2 == 0:
                raise UserError(
                    f"PursuitConfig windows: ({depth}, {width}) is not (depth >= 1, odd width); "
                    "a window is centred across its player, so its width must be odd"
                )
        goals = self.goals if self.goals is not None else ((self.width - 1, self.height - 1),) * nh
        goals = tuple(tuple(int(c) for c in g) for g in goals)  # type: ignore[misc]
        if len(goals) != nh or any(len(g) != 2 for g in goals):
            raise UserError(f"PursuitConfig.goals: need one (x, y) per human player, got {goals}")
        for g in goals:
            if not (0 <= g[0] < self.width and 0 <= g[1] < self.height):
                raise UserError(
                    f"PursuitConfig.goals: {g} is outside the {self.width}x{self.height} grid"
                )
        if self.starts is not None:
            starts = tuple(tuple(int(c) for c in s) for s in self.starts)
            if len(starts) != nh + nc or any(len(s) != 3 for s in starts):
                raise UserError(
                    f"PursuitConfig.starts: need one (x, y, orientation) per player "
                    f"({nh + nc}), got {self.starts}"
                )
            for s in starts:
                if not (0 <= s[0] < self.width and 0 <= s[1] < self.height and 0 <= s[2] < 4):
                    raise UserError(
                        f"PursuitConfig.starts: {s} is off the grid or not an orientation 0-3"
                    )
            if len({s[:2] for s in starts}) < len(starts):
                raise UserError("PursuitConfig.starts: two players start on the same cell")
            if any(s[:2] in goals for s in starts) and not self.random_goals:
                raise UserError("PursuitConfig.starts: a player starts on a goal")
        if nh + nc + (0 if self.random_goals else len(set(goals))) > self.width * self.height:
            raise UserError("PursuitConfig: more players and goals than cells")
        for name in ("human_speeds", "computer_speeds", "human_windows", "computer_windows"):
            value = getattr(self, name)  # tuples, so that a config is hashable (JSON gives lists)
            if isinstance(value, list):
                object.__setattr__(
                    self, name, tuple(tuple(v) if isinstance(v, list) else v for v in value)
                )
        for name in ("goals", "starts"):
            value = getattr(self, name)
            if isinstance(value, list | tuple):
                object.__setattr__(
                    self, name, tuple(tuple(v) if isinstance(v, list | tuple) else v for v in value)
                )
        for name in ("computer", "human"):
            value = getattr(self, name)
            if isinstance(value, list | tuple):
                object.__setattr__(self, name, tuple(str(v) for v in value))
            elif not isinstance(value, str):
                object.__setattr__(self, name, str(value))
        if self.team not in ("human", "computer"):
            raise UserError(f"PursuitConfig.team: {self.team!r} is not 'human' or 'computer'")
        object.__setattr__(self, "_speeds", speeds)
        object.__setattr__(self, "_windows", windows)
        object.__setattr__(self, "_goals", goals)

    @property
    def n_players(self) -> int:
        """``n_H + n_C``."""
        return self.n_humans + self.n_computers

    @property
    def speeds(self) -> np.ndarray:
        """Speed of each player, humans first: shape ``(n_players,)``."""
        return np.array(self._speeds, dtype=np.int64)

    @property
    def windows(self) -> np.ndarray:
        """``(depth, width)`` of each player's capture window: shape ``(n_players, 2)``."""
        return np.array(self._windows, dtype=np.int64)

    @property
    def goal_cells(self) -> np.ndarray:
        """The fixed goal of each human: shape ``(n_humans, 2)``."""
        return np.array(self._goals, dtype=np.int64)

    def replace(self, **changes: Any) -> PursuitConfig:
        """A copy with ``changes``, checked again."""
        names = {f.name for f in dataclasses.fields(self) if f.init}
        unknown = set(changes) - names
        if unknown:
            raise UserError(
                f"PursuitConfig has no field {', '.join(sorted(unknown))}; fields: {', '.join(sorted(names))}"
            )
        return dataclasses.replace(self, **changes)


def turn(theta: np.ndarray, action: np.ndarray) -> np.ndarray:
    """Orientation after ``action``: left is ``theta - 1``, right ``theta + 1`` (mod 4)."""
    return np.where(
        action == LEFT, (theta + 3) % 4, np.where(action == RIGHT, (theta + 1) % 4, theta)
    )


def advance(
    pos: np.ndarray, theta: np.ndarray, action: np.ndarray, speed: np.ndarray, size: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Pose after ``action`` (broadcasting): turn, or move ``speed`` cells ahead, clamped."""
    new_theta = turn(theta, action)
    step = np.where(action == FORWARD, speed, 0)[..., None] * DIRS[theta]
    return np.clip(pos + step, 0, size - 1), new_theta


def in_window(
    pos: np.ndarray, theta: np.ndarray, window: np.ndarray, target: np.ndarray
) -> np.ndarray:
    """Whether ``target`` cells lie in the capture windows of players at ``pos`` facing ``theta``.

    ``window[..., 0]`` is the depth, ``window[..., 1]`` the (odd) width; all broadcast.
    """
    d = target - pos
    ahead = DIRS[theta]
    forward = (d * ahead).sum(-1)
    across = d[..., 0] * ahead[..., 1] - d[..., 1] * ahead[..., 0]
    inside = (forward >= 0) & (forward < window[..., 0]) & (np.abs(across) <= window[..., 1] // 2)
    return np.asarray(inside)


def l1(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Manhattan distance over the last axis."""
    return np.asarray(np.abs(a - b).sum(-1))


@dataclass
class StepResult:
    """What one :meth:`PursuitGame.step` did, per game."""

    human_rewards: np.ndarray
    """``R_i(s')`` of each human player: shape ``(n, n_humans)``."""
    computer_rewards: np.ndarray
    """Each computer player's reward: ``+C`` per human it captured, ``-C`` if captured."""
    captured: np.ndarray
    """Players captured by this step: ``(n, n_players)`` bool."""
    terminated: np.ndarray
    """Game over by the rules (a team won before the time limit): ``(n,)``."""
    truncated: np.ndarray
    """The time limit passed (Team Computer wins): ``(n,)``."""


class PursuitGame:
    """``n`` games of :class:`PursuitConfig` as arrays, stepped together.

    Attributes (``N = n_players``): ``pos (n, N, 2)``, ``theta (n, N)``, ``status (n, N)``
    (:data:`ACTIVE`, :data:`CAPTURED`, :data:`HOME`), ``kills (n, n_humans)`` (computers each
    human has captured), ``goals (n, n_humans, 2)``, ``t (n,)`` steps played, ``winner (n,)``.
    Each game draws its random starts from its own generator, so game ``i`` of a batch plays
    exactly as a lone game with the same generator.
    """

    def __init__(self, config: PursuitConfig, n: int) -> None:
        self.config = config
        self.n = n
        big_n = config.n_players
        self.size = np.array([config.width, config.height], dtype=np.int64)
        self.speed = config.speeds
        self.window = config.windows
        self.pos = np.zeros((n, big_n, 2), dtype=np.int64)
        self.theta = np.zeros((n, big_n), dtype=np.int64)
        self.status = np.zeros((n, big_n), dtype=np.int64)
        self.kills = np.zeros((n, config.n_humans), dtype=np.int64)
        self.goals = np.repeat(config.goal_cells[None], n, axis=0)
        self.t = np.zeros(n, dtype=np.int64)
        self.winner = np.zeros(n, dtype=np.int64)
        self._obs: np.ndarray | None = None
        # _sees[player, theta, dx + w - 1, dy + h - 1]: the offset (dx, dy) lies in the window
        self._off = np.array([config.width - 1, config.height - 1])
        offsets = np.stack(
            np.meshgrid(
                np.arange(-self._off[0], self._off[0] + 1),
                np.arange(-self._off[1], self._off[1] + 1),
                indexing="ij",
            ),
            -1,
        )
        self._sees = in_window(
            np.zeros(2, dtype=np.int64),
            np.arange(4)[None, :, None, None],
            self.window[:, None, None, None],
            offsets[None, None],
        )
        self._human_idx = np.arange(config.n_humans)[None, :, None]
        self._computer_idx = np.arange(config.n_humans, big_n)[None, None, :]
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._cursor = np.zeros(n, dtype=np.int64)
        self._count = np.zeros(n, dtype=np.int64)
        self._starts = np.zeros((n, DRAW, big_n, 3), dtype=np.int64)
        self._goal_draws = np.zeros((n, DRAW, config.n_humans, 2), dtype=np.int64)

    # ---------------------------------------------------------------- starts
    def reset(self, games: np.ndarray, rngs: list[np.random.Generator]) -> None:
        """Start games ``games`` (indices) afresh, game ``games[k]`` drawing from ``rngs[k]``.

        Random starts put every player on its own cell, off every goal, outside every opponent's
        capture window, facing a random way (the original code let players spawn on each other
        or on the goal). They are drawn by rejection from a stream of candidates that each game
        draws from its generator :data:`DRAW` at a time, so a batch of games resets in a few
        array operations and game ``i`` of a batch starts exactly as a lone game with the same
        generator.
        """
        cfg = self.config
        games = np.asarray(games, dtype=np.int64)
        self._obs = None
        self.t[games] = 0
        self.winner[games] = ONGOING
        self.status[games] = ACTIVE
        self.kills[games] = 0
        if cfg.starts is not None and not cfg.random_goals:
            starts = np.array(cfg.starts, dtype=np.int64)
            self.pos[games] = starts[:, :2]
            self.theta[games] = starts[:, 2]
            return
        for g, rng in zip(games.tolist(), rngs, strict=True):
            if self._rngs[g] is not rng:
                self._rngs[g] = rng
                self._refill(g)
        for g in games[self._cursor[games] >= self._count[games]].tolist():
            self._refill(g)
        k = self._cursor[games]
        self.pos[games] = self._starts[games, k, :, :2]
        self.theta[games] = self._starts[games, k, :, 2]
        if cfg.random_goals:
            self.goals[games] = self._goal_draws[games, k]
        self._cursor[games] += 1

    def _refill(self, g: int) -> None:
        """Draw :data:`DRAW` candidate starts for game ``g`` and keep the valid ones."""
        cfg = self.config
        rng = self._rngs[g]
        assert rng is not None
        cells = cfg.width * cfg.height
        for _ in range(100):
            if cfg.starts is not None:
                starts = np.broadcast_to(
                    np.array(cfg.starts, dtype=np.int64), (DRAW, cfg.n_players, 3)
                )
                pos, theta = starts[..., :2], starts[..., 2]
            else:
                idx = rng.integers(0, cells, size=(DRAW, cfg.n_players))
                theta = rng.integers(0, 4, size=(DRAW, cfg.n_players))
                pos = np.stack([idx % cfg.width, idx // cfg.width], -1)
            if cfg.random_goals:
                goal = rng.integers(0, cells, size=(DRAW, cfg.n_humans))
                goals = np.stack([goal % cfg.width, goal // cfg.width], -1)
            else:
                goals = np.broadcast_to(self.goals[g], (DRAW, cfg.n_humans, 2))
            ok = self._valid(pos, theta, goals)
            n = int(ok.sum())
            if n:
                self._starts[g, :n] = np.concatenate([pos[ok], theta[ok][..., None]], -1)
                self._goal_draws[g, :n] = goals[ok]
                self._count[g], self._cursor[g] = n, 0
                return
        raise UserError(
            "PursuitConfig: no valid start found (players on their own cells, off the goals, "
            "outside opponents' windows); use a larger grid, fewer players or other starts"
        )

    def _valid(self, pos: np.ndarray, theta: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """Which candidate starts ``(m, N, 2)``, ``(m, N)``, goals ``(m, n_H, 2)`` are allowed."""
        cfg = self.config
        big_n = cfg.n_players
        idx = pos[..., 0] + cfg.width * pos[..., 1]
        goal_idx = goals[..., 0] + cfg.width * goals[..., 1]
        ok = np.ones(len(pos), dtype=bool)
        for i in range(big_n):
            ok &= ~(idx[:, i : i + 1] == idx[:, i + 1 :]).any(1)
            ok &= ~(idx[:, i : i + 1] == goal_idx).any(1)
        h_sees, c_sees = self._sightings(pos, theta)
        return np.asarray(ok & ~(h_sees | c_sees).any((1, 2)))

    def _sightings(self, pos: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Who holds whom in its window, as two ``(m, n_H, n_C)`` arrays.

        ``[k, i, j]``: human ``i`` holds computer ``j``, and computer ``j`` holds human ``i``
        (one lookup in the table ``_sees`` each).
        """
        nh = self.config.n_humans
        d = pos[:, None, nh:] - pos[:, :nh, None]  # (m, human, computer, 2): human -> computer
        dx, dy = d[..., 0] + self._off[0], d[..., 1] + self._off[1]
        human_sees = self._sees[self._human_idx, theta[:, :nh, None], dx, dy]
        computer_sees = self._sees[
            self._computer_idx, theta[:, None, nh:], 2 * self._off[0] - dx, 2 * self._off[1] - dy
        ]
        return human_sees, computer_sees

    # ---------------------------------------------------------------- step
    def step(self, human_actions: np.ndarray, computer_actions: np.ndarray) -> StepResult:
        """Play one step of every game (games already over are left alone: reset them first).

        Order within a step (rules the seed leaves open, decided here):

        1. Every player still in play acts at once; captured players and humans at their goal
           stay put. Moves are clamped at the border; passing over a cell does nothing, only
           where a player ends up counts.
        2. Captures are judged on the new poses, all at once: an opponent inside an active
           player's window is captured. Two players in each other's windows capture each other.
           A computer captured by two humans at once counts for both.
        3. A human on its goal that was not captured in this step is home: it is paid
           ``R + L C`` (``L`` = computers it has captured) and leaves play, safe.
        4. Rewards: ``-C`` to a player captured now; otherwise, a human still in play pays
           ``lambda_1 * l1(position, goal) + lambda_2``. A computer gets ``+C`` per human it
           captured now. Players out of play get 0.
        5. Team Human wins once each human is home or captured and at least one is home; Team
           Computer wins once all humans are captured (both ``terminated``), or when
           ``max_steps`` steps have passed (``truncated``).
        """
        cfg = self.config
        nh = cfg.n_humans
        actions = np.concatenate(
            [
                np.asarray(human_actions, dtype=np.int64),
                np.asarray(computer_actions, dtype=np.int64),
            ],
            axis=1,
        )
        if actions.shape != self.theta.shape or actions.min() < 0 or actions.max() > 3:
            raise UserError(
                f"pursuit step: need actions 0-3 of shape {(self.n, nh)} and "
                f"{(self.n, cfg.n_computers)}, got {np.shape(human_actions)} and "
                f"{np.shape(computer_actions)}"
            )
        self._obs = None
        active = self.status == ACTIVE
        actions = np.where(active, actions, STAY)
        self.pos, self.theta = advance(self.pos, self.theta, actions, self.speed, self.size)
        h, c = slice(0, nh), slice(nh, None)
        pos, theta = self.pos, self.theta
        # (n, human, computer): human sees computer; (n, computer, human): computer sees human
        h_sees, c_sees = self._sightings(pos, theta)  # both (n, human, computer)
        pair = active[:, h, None] & active[:, None, c]
        h_sees &= pair
        c_sees &= pair
        human_caught = c_sees.any(2)
        computer_caught = h_sees.any(1)
        self.kills += h_sees.sum(2)
        at_goal = (pos[:, h] == self.goals).all(-1)
        home_now = active[:, h] & ~human_caught & at_goal
        captured = np.concatenate([human_caught, computer_caught], axis=1)
        self.status = np.where(captured, CAPTURED, self.status)
        self.status[:, h] = np.where(home_now, HOME, self.status[:, h])
        playing = active[:, h] & ~human_caught & ~home_now
        human_rewards = np.where(
            home_now,
            cfg.goal_reward + cfg.capture_reward * self.kills,
            np.where(
                human_caught,
                -cfg.capture_reward,
                np.where(
                    playing,
                    -cfg.distance_cost * l1(pos[:, h], self.goals) - cfg.step_cost,
                    0.0,
                ),
            ),
        )
        computer_rewards = cfg.capture_reward * (c_sees.sum(1) - computer_caught)
        self.t += 1
        humans = self.status[:, h]
        over = (humans != ACTIVE).all(1)
        humans_win = over & (humans == HOME).any(1)
        terminated = over
        truncated = ~over & (self.t >= cfg.max_steps)
        self.winner = np.where(
            humans_win, HUMANS_WIN, np.where(terminated | truncated, COMPUTERS_WIN, ONGOING)
        )
        return StepResult(
            human_rewards=human_rewards.astype(np.float64),
            computer_rewards=computer_rewards.astype(np.float64),
            captured=captured,
            terminated=terminated,
            truncated=truncated,
        )

    # ---------------------------------------------------------------- observation
    def observe(self) -> np.ndarray:
        """The effective state of the pursuit-game thesis's §3.2 with the l1 distances of its footnote 3.

        Per game, float32, in this order (see :func:`observation_names`): each player's
        ``x, y, orientation, captured``; each human's ``goal x, goal y, home``; each human's
        distance to its goal; each (human, computer) distance. The ``captured``/``home`` flags
        are not in the seed's state; without them a captured player is indistinguishable from
        an active one, and the state would not be Markov.
        """
        if self._obs is not None:
            return self._obs
        self._obs = encode(self.config, self.pos, self.theta, self.status, self.goals)
        self._obs.flags.writeable = False
        return self._obs


def encode(
    config: PursuitConfig,
    pos: np.ndarray,
    theta: np.ndarray,
    status: np.ndarray,
    goals: np.ndarray,
) -> np.ndarray:
    """The observations of states given as arrays (see :meth:`PursuitGame.observe`)."""
    n, nh = len(pos), config.n_humans
    h, c = slice(0, nh), slice(nh, None)
    per_player = np.concatenate(
        [pos, theta[..., None], (status == CAPTURED)[..., None]], axis=-1
    ).reshape(n, -1)
    per_human = np.concatenate([goals, (status[:, h] == HOME)[..., None]], axis=-1).reshape(n, -1)
    to_goal = l1(pos[:, h], goals)
    to_computers = l1(pos[:, h, None], pos[:, None, c]).reshape(n, -1)
    return np.concatenate([per_player, per_human, to_goal, to_computers], axis=1).astype(np.float32)


def observation_names(config: PursuitConfig) -> list[str]:
    """The name of each entry of the observation vector."""
    nh = config.n_humans
    players = [f"h{i}" for i in range(nh)] + [f"c{j}" for j in range(config.n_computers)]
    names = [f"{p}_{k}" for p in players for k in ("x", "y", "orientation", "captured")]
    names += [f"h{i}_{k}" for i in range(nh) for k in ("goal_x", "goal_y", "home")]
    names += [f"h{i}_to_goal" for i in range(nh)]
    names += [f"h{i}_to_c{j}" for i in range(nh) for j in range(config.n_computers)]
    return names


def observation_bounds(config: PursuitConfig) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bound of each observation entry."""
    w, h = config.width - 1, config.height - 1
    high = [w, h, 3, 1] * config.n_players + [w, h, 1] * config.n_humans
    high += [w + h] * (config.n_humans * (1 + config.n_computers))
    high_arr = np.array(high, dtype=np.float32)
    return np.zeros_like(high_arr), high_arr


def decode(obs: np.ndarray, config: PursuitConfig) -> dict[str, np.ndarray]:
    """The state in a batch of observations: ``pos, theta, status, goals`` as in the game."""
    obs = np.asarray(obs)
    n, big_n, nh = obs.shape[0], config.n_players, config.n_humans
    per_player = obs[:, : 4 * big_n].reshape(n, big_n, 4).astype(np.int64)
    per_human = obs[:, 4 * big_n : 4 * big_n + 3 * nh].reshape(n, nh, 3).astype(np.int64)
    status = np.where(per_player[..., 3] == 1, CAPTURED, ACTIVE)
    status[:, :nh] = np.where(per_human[..., 2] == 1, HOME, status[:, :nh])
    return {
        "pos": per_player[..., :2],
        "theta": per_player[..., 2],
        "status": status,
        "goals": per_human[..., :2],
    }
