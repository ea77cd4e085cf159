"""Scripted players of the pursuit game: Team Computer's strategies and a human-team evader.

Every strategy is a batched function of observations (the state is fully visible, the pursuit-game thesis
§3.1), so any of them, or any trained policy's ``act``, can play either side of the env.
They plan with exact shortest paths: for each kind of player (speed, window) and each target
cell, a table of the fewest actions from every pose ``(x, y, orientation)`` to a pose that
has the target in its capture window (``capture``) or stands on it (``reach``), filled by
dynamic programming over the ``w * h * 4`` poses and cached.

- :func:`chase` (the pursuit-game thesis's computer team): each computer player takes the shortest path to
  capture its nearest human player (l1 distance, ties to the lower index).
- :func:`collaborative` (its Figure 3.1): per targeted human, the computer player nearest it is
  the bait and heads for the cell just beyond the front of the human's window; the others close
  in by the shortest path that never enters a cell the human could cover next step. Any player
  that can capture in one action does.
- :func:`evader` (a scripted human): scores each action by the captures the computers could
  make next step, then by the captures it could make, then by the shortest path to its goal.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache

import numpy as np

from apprentice.envs.pursuit.game import (
    ACTIVE,
    FORWARD,
    LEFT,
    RIGHT,
    STAY,
    PursuitConfig,
    advance,
    decode,
    in_window,
    l1,
)
from apprentice.errors import UserError

Strategy = Callable[[np.ndarray], np.ndarray]
"""Observations ``(n, obs_dim)`` -> one team's actions ``(n, team_size)``."""

_UNREACHABLE = 10**6


@lru_cache(maxsize=64)
def _tables(
    width: int, height: int, speed: int, depth: int, across: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(next_pose, capture, reach)`` tables and the pose grid for one kind of player.

    ``next_pose[p, a]``; ``capture[T, p]`` and ``reach[T, p]``: fewest actions from pose ``p``
    to a pose whose window holds cell ``T`` / that stands on ``T``. Pose ``p = 4 cell + theta``,
    cell ``= y * width + x``.
    """
    cells = width * height
    p = np.arange(cells * 4)
    cell, theta = p // 4, p % 4
    pos = np.stack([cell % width, cell // width], -1)
    size = np.array([width, height])
    nxt = np.empty((cells * 4, 4), dtype=np.int64)
    for a in range(4):
        npos, nth = advance(pos, theta, np.full_like(theta, a), np.array(speed), size)
        nxt[:, a] = 4 * (npos[:, 1] * width + npos[:, 0]) + nth
    targets = np.stack([np.arange(cells) % width, np.arange(cells) // width], -1)
    window = np.array([depth, across])
    sees = in_window(pos[None], theta[None], window, targets[:, None])  # (T, P)
    stands = cell[None] == np.arange(cells)[:, None]

    def fill(goal: np.ndarray) -> np.ndarray:
        dist = np.where(goal, 0, _UNREACHABLE)
        while True:
            new = np.minimum(dist, 1 + dist[:, nxt].min(-1))
            if np.array_equal(new, dist):
                return dist
            dist = new

    return nxt, fill(sees), fill(stands), pos


class _Planner:
    """The tables of every player of a config, and pose/cell indexing."""

    def __init__(self, config: PursuitConfig) -> None:
        self.config = config
        windows, speeds = config.windows, config.speeds
        self.tables = [
            _tables(
                config.width, config.height, int(speeds[i]), int(windows[i, 0]), int(windows[i, 1])
            )
            for i in range(config.n_players)
        ]

    def cell(self, pos: np.ndarray) -> np.ndarray:
        return np.asarray(pos[..., 1] * self.config.width + pos[..., 0])

    def pose(self, pos: np.ndarray, theta: np.ndarray) -> np.ndarray:
        return np.asarray(4 * self.cell(pos) + theta)

    def options(self, i: int, pose: np.ndarray) -> np.ndarray:
        """Pose after each action of player ``i``: ``(..., 4)``."""
        return np.asarray(self.tables[i][0][pose])

    def capture(self, i: int, target_cell: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """Actions player ``i`` needs from ``poses`` to hold ``target_cell`` in its window."""
        return np.asarray(self.tables[i][1][target_cell[..., None], poses])

    def reach(self, i: int, target_cell: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """Actions player ``i`` needs from ``poses`` to stand on ``target_cell``."""
        return np.asarray(self.tables[i][2][target_cell[..., None], poses])

    def pos_of(self, i: int, poses: np.ndarray) -> np.ndarray:
        return np.asarray(self.tables[i][3][poses])


def _nearest_human(state: dict[str, np.ndarray], j: int, nh: int) -> tuple[np.ndarray, np.ndarray]:
    """Index of computer ``j``'s nearest active human, and whether any human is active."""
    d = l1(state["pos"][:, j, None], state["pos"][:, :nh]).astype(np.float64)
    d = np.where(state["status"][:, :nh] == ACTIVE, d, np.inf)
    return np.asarray(d.argmin(1)), np.asarray(np.isfinite(d).any(1))


def _threat(
    plan: _Planner, state: dict[str, np.ndarray], players: range, cells: np.ndarray
) -> np.ndarray:
    """How many (player, action) pairs of ``players`` could capture on each of ``cells``.

    ``cells (n, k, 2)`` -> ``(n, k)``: the pairs whose pose after the action holds the cell.
    """
    count = np.zeros(cells.shape[:2], dtype=np.int64)
    window = plan.config.windows
    for i in players:
        poses = plan.options(i, plan.pose(state["pos"][:, i], state["theta"][:, i]))  # (n, 4)
        pos, theta = plan.pos_of(i, poses), poses % 4
        sees = in_window(pos[:, None], theta[:, None], window[i], cells[:, :, None])  # (n, k, 4)
        active = state["status"][:, i] == ACTIVE
        count += sees.sum(-1) * active[:, None]
    return count


def chase(config: PursuitConfig) -> Strategy:
    """The pursuit-game thesis's Team Computer: each player takes the shortest path to its nearest human."""
    plan, nh = _Planner(config), config.n_humans

    def act(obs: np.ndarray) -> np.ndarray:
        state = decode(obs, config)
        out = np.full((len(state["pos"]), config.n_computers), STAY, dtype=np.int64)
        for k in range(config.n_computers):
            j = nh + k
            target, any_active = _nearest_human(state, j, nh)
            rows = np.arange(len(target))
            cell = plan.cell(state["pos"][rows, target])
            options = plan.options(j, plan.pose(state["pos"][:, j], state["theta"][:, j]))
            best = plan.capture(j, cell, options).argmin(-1)
            out[:, k] = np.where(any_active, best, STAY)
        return out

    return act


def collaborative(config: PursuitConfig) -> Strategy:
    """Bait and hunters (the pursuit-game thesis's Figure 3.1); see the module docs."""
    plan, nh = _Planner(config), config.n_humans
    windows = config.windows

    def act(obs: np.ndarray) -> np.ndarray:
        state = decode(obs, config)
        n = len(state["pos"])
        rows = np.arange(n)
        out = np.full((n, config.n_computers), STAY, dtype=np.int64)
        targets = []
        for k in range(config.n_computers):
            targets.append(_nearest_human(state, nh + k, nh))
        dists = np.stack(
            [
                np.where(
                    state["status"][:, nh + k] == ACTIVE,
                    l1(state["pos"][:, nh + k], state["pos"][rows, targets[k][0]]),
                    10**6,
                )
                for k in range(config.n_computers)
            ],
            1,
        )
        for k in range(config.n_computers):
            j = nh + k
            target, any_active = targets[k]
            human_pos, human_theta = state["pos"][rows, target], state["theta"][rows, target]
            options = plan.options(j, plan.pose(state["pos"][:, j], state["theta"][:, j]))
            capture = plan.capture(j, plan.cell(human_pos), options)  # (n, 4)
            option_cells = plan.pos_of(j, options)  # (n, 4, 2)
            danger = _threat(plan, state, range(nh), option_cells) > 0
            same_target = np.stack([targets[m][0] == target for m in range(config.n_computers)], 1)
            closer = np.where(same_target, dists, 10**6)
            is_bait = closer.argmin(1) == k
            ahead = np.array([[1, 0], [0, 1], [-1, 0], [0, -1]])[human_theta]
            depth = windows[target, 0]
            lure = np.clip(
                human_pos + ahead * depth[:, None], 0, [config.width - 1, config.height - 1]
            )
            goal = np.where(is_bait[:, None], plan.reach(j, plan.cell(lure), options), capture)
            cost = np.where(danger, _UNREACHABLE + goal, goal)
            best = np.where((capture == 0).any(1), (capture > 0).argmin(1), cost.argmin(1))
            out[:, k] = np.where(any_active, best, STAY)
        return out

    return act


_PREFERENCE = np.array([FORWARD, LEFT, RIGHT, STAY])
"""The evader's order among equally good actions."""


def evader(config: PursuitConfig) -> Strategy:
    """A scripted Team Human: goal-bound, steering clear of the cells computers can cover."""
    plan, nh = _Planner(config), config.n_humans
    computers = range(nh, config.n_players)

    def act(obs: np.ndarray) -> np.ndarray:
        state = decode(obs, config)
        n = len(state["pos"])
        out = np.full((n, nh), STAY, dtype=np.int64)
        for i in range(nh):
            options = plan.options(i, plan.pose(state["pos"][:, i], state["theta"][:, i]))
            options = options[:, _PREFERENCE]
            cells = plan.pos_of(i, options)  # (n, 4, 2)
            threat = _threat(plan, state, computers, cells)
            to_goal = plan.reach(i, plan.cell(state["goals"][:, i]), options)
            theta = options % 4
            attack = np.zeros((n, 4), dtype=np.int64)
            for j in computers:
                alive = state["status"][:, j] == ACTIVE
                sees = in_window(cells, theta, config.windows[i], state["pos"][:, None, j])
                attack += sees & alive[:, None]
            score = -10 * threat + 2 * attack - to_goal
            out[:, i] = _PREFERENCE[score.argmax(1)]
        return out

    return act


COMPUTER_STRATEGIES: dict[str, Callable[[PursuitConfig], Strategy]] = {
    "chase": chase,
    "collaborative": collaborative,
}
HUMAN_STRATEGIES: dict[str, Callable[[PursuitConfig], Strategy]] = {"evader": evader}


def strategy(team: str, name: str, config: PursuitConfig) -> Strategy:
    """The named scripted strategy for ``team`` (``human`` or ``computer``)."""
    known = COMPUTER_STRATEGIES if team == "computer" else HUMAN_STRATEGIES
    if name not in known:
        raise UserError(
            f"PursuitConfig.{team}: {name!r} is not a {team}-team strategy; known: "
            f"{', '.join(sorted(known))}"
        )
    return known[name](config)


__all__ = [
    "COMPUTER_STRATEGIES",
    "HUMAN_STRATEGIES",
    "Strategy",
    "chase",
    "collaborative",
    "evader",
    "strategy",
]
