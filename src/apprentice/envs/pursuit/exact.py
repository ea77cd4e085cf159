"""Team Human's exact best response to a fixed Team Computer, and that team's exploitability.

Against a fixed computer team, one human's game is a finite MDP with a time limit: the state is
every player's pose ``(x, y, orientation)`` and which computers are still in play (a captured
computer stays where it was caught, and a learned computer team sees where), the human's
actions are its four moves, and the computers' joint action is drawn from their policy's
distribution in that state (:meth:`~apprentice.envs.pursuit.players.Player.probs`: one-hot for
a scripted or greedy team, a policy's own probabilities for a sampling one). Backward induction
over the ``max_steps`` steps gives ``V_t(s)``, the highest probability of winning from ``s``
with ``t`` steps left, and with it the best response's win rate from any start: the most any
human policy can win against that computer team, its **exploitability**.

With ``P = width * height * 4`` poses and ``k`` computers there are ``2**k - 1`` blocks of
``P**(1 + k)`` states (one per set of computers still in play) and ``P`` once all are out: the
default game (8x8, 2 computers) has 50.3M. Each step of the induction is, per block, a sum over
the computers' joint actions of the next values gathered along each player's axis
(``np.take`` of whole slices, never one state at a time)::

    Q_t(s, a) = sum_c pi(c | s) U_{t-1}(T_H(h, a), T_1(c_1, a_1), ..., T_k(c_k, a_k))
    V_t(s) = max_a Q_t(s, a)

where ``U`` is the value after everyone moved: 0 if a computer holds the human in its window, 1
if the human stands on its goal, otherwise ``V`` of the block left once the computers the human
holds are out. Only for one human, a fixed goal, and at most :data:`MAX_STATES` states.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from apprentice.envs.pursuit.game import (
    ACTIVE,
    CAPTURED,
    PursuitConfig,
    decode,
    encode,
    in_window,
)
from apprentice.envs.pursuit.players import Player, team_player
from apprentice.envs.pursuit.strategies import _tables
from apprentice.errors import UserError

MAX_STATES = 80_000_000
"""The largest state space :func:`best_response` solves (about 3 GB per copy of the values)."""
CHUNK = 1 << 20
"""States whose observations are built and scored by the computer team at once."""


@dataclass
class BestResponse:
    """The exact best response of Team Human to one computer team (see the module docs)."""

    config: PursuitConfig
    computer: str
    """The computer team's name."""
    values: np.ndarray
    """``V_T`` over every state (``T = max_steps``), then the win and loss slots."""
    history: list[np.ndarray] | None = field(default=None, repr=False)
    """``V_0 .. V_T`` when kept (``keep_values=True``), for :meth:`act`."""
    solver: _Solver | None = field(default=None, repr=False)

    def index(self, obs: np.ndarray) -> np.ndarray:
        """Each observation's state index."""
        assert self.solver is not None
        return self.solver.index(obs)

    def value(self, obs: np.ndarray, steps_left: int | None = None) -> np.ndarray:
        """The best response's win probability from each observed state."""
        values = self.values if steps_left is None else self._history(steps_left)
        return np.asarray(values[self.index(obs)], dtype=np.float64)

    def win_rate(self, obs: np.ndarray) -> float:
        """The best response's expected share of games won from these starts."""
        return float(self.value(obs).mean())

    def act(self, obs: np.ndarray, steps_left: np.ndarray | int) -> np.ndarray:
        """The best response's actions ``(n, 1)``, with ``steps_left`` steps to play (``keep_values``)."""
        assert self.solver is not None
        steps = np.broadcast_to(np.asarray(steps_left), (len(obs),))
        out = np.zeros((len(obs), 1), dtype=np.int64)
        for t in np.unique(steps):
            rows = np.flatnonzero(steps == t)
            q = self.solver.q_at(obs[rows], self._history(int(t) - 1))
            out[rows, 0] = q.argmax(1)
        return out

    def _history(self, t: int) -> np.ndarray:
        if self.history is None:
            raise UserError("BestResponse: solve with keep_values=True to ask about other horizons")
        return self.history[t]


class _Solver:
    """State layout, transitions and the computer team's probabilities for one game."""

    def __init__(self, config: PursuitConfig, player: Player) -> None:
        self.config = config
        self.player = player
        w, h = config.width, config.height
        self.k = k = config.n_computers
        self.P = P = w * h * 4
        speeds, windows = config.speeds, config.windows
        tables = [_tables(w, h, int(speeds[i]), *map(int, windows[i])) for i in range(1 + k)]
        self.next = [t[0] for t in tables]  # (P, 4) pose after each action
        self.pose_pos = tables[0][3]  # (P, 2)
        self.shape = (P,) * (1 + k)
        self.block = P ** (1 + k)
        self.masks = list(range(1, 2**k))
        self.offset = {m: i * self.block for i, m in enumerate(self.masks)}
        self.empty = len(self.masks) * self.block
        self.win = self.empty + P
        self.lose = self.win + 1
        self.size = self.lose + 1
        goal = config.goal_cells[0]
        self.goal_cell = int(goal[1] * w + goal[0])
        cells = np.stack([np.arange(w * h) % w, np.arange(w * h) // w], -1)
        poses = np.arange(P)
        # sees[i][pose, cell]: player i at pose holds cell in its capture window
        self.sees = [
            in_window(self.pose_pos[:, None], poses[:, None] % 4, windows[i], cells[None])
            for i in range(1 + k)
        ]

    # ------------------------------------------------------------ layout
    def grid(self, axis: int) -> np.ndarray:
        """Pose along ``axis`` of a block, shaped to broadcast."""
        shape = [1] * (1 + self.k)
        shape[axis] = self.P
        return np.arange(self.P).reshape(shape)

    def index(self, obs: np.ndarray) -> np.ndarray:
        """State index of observations of games in play."""
        cfg = self.config
        state = decode(np.asarray(obs), cfg)
        pose = (state["pos"][..., 1] * cfg.width + state["pos"][..., 0]) * 4 + state["theta"]
        if (state["status"][:, 0] != ACTIVE).any():
            raise UserError("BestResponse: a state whose human is out of play has no value")
        alive = state["status"][:, 1:] == ACTIVE
        mask = (alive * (1 << np.arange(self.k))).sum(1)
        flat = np.zeros(len(pose), dtype=np.int64)
        for axis in range(1 + self.k):
            flat = flat * self.P + pose[:, axis]
        offsets = np.array([self.offset.get(int(m), 0) for m in range(2**self.k)])
        return np.asarray(np.where(mask == 0, self.empty + pose[:, 0], offsets[mask] + flat))

    def after(self, mask: int) -> np.ndarray:
        """Index of the state (or win/loss slot) once every player moved, for block ``mask``."""
        k = self.k
        human = self.grid(0)
        cell = human // 4
        caught = np.zeros((1,) * (1 + k), dtype=bool)
        left = np.full((1,) * (1 + k), mask, dtype=np.int64)
        for j in range(k):
            if mask >> j & 1:
                comp = self.grid(1 + j)
                caught = caught | self.sees[1 + j][comp, cell]
                held = self.sees[0][human, comp // 4]
                left = left & ~(held.astype(np.int64) << j)
        flat = np.arange(self.block, dtype=np.int64).reshape(self.shape)
        offsets = np.array([self.offset.get(m, 0) for m in range(2**k)], dtype=np.int64)
        target = np.where(left == 0, self.empty + human, offsets[left] + flat)
        target = np.where(cell == self.goal_cell, self.win, target)
        return np.where(caught, self.lose, target).astype(np.int32)

    def observations(self, mask: int, humans: slice) -> np.ndarray:
        """Observations of the states of block ``mask`` whose human pose is in ``humans``."""
        cfg, k, P = self.config, self.k, self.P
        hp = np.arange(P)[humans]
        poses = np.stack(
            [g.ravel() for g in np.meshgrid(hp, *([np.arange(P)] * k), indexing="ij")], -1
        )
        n = len(poses)
        pos = self.pose_pos[poses]
        theta = poses % 4
        status = np.full((n, 1 + k), ACTIVE, dtype=np.int64)
        for j in range(k):
            if not mask >> j & 1:
                status[:, 1 + j] = CAPTURED
        goals = np.broadcast_to(cfg.goal_cells[None], (n, 1, 2))
        return encode(cfg, pos, theta, status, goals)

    def probs(self, mask: int) -> np.ndarray:
        """``(4**m, *shape)``: the joint action distribution of the ``m`` computers in play."""
        k = self.k
        alive = [j for j in range(k) if mask >> j & 1]
        out = np.empty((4 ** len(alive), self.block), dtype=np.float32)
        for rows, obs in self.chunks(mask):
            out[:, rows] = self.marginal(self.player.probs(obs), alive).T
        return out.reshape(-1, *self.shape)

    def chunks(self, mask: int) -> Iterator[tuple[slice, np.ndarray]]:
        """Block ``mask``'s states in chunks: (their rows in the block, their observations)."""
        P, per_human = self.P, self.P**self.k
        step = max(1, CHUNK // per_human)
        for h0 in range(0, P, step):
            rows = slice(h0 * per_human, min(P, h0 + step) * per_human)
            yield rows, self.observations(mask, slice(h0, h0 + step))

    def moves(self, mask: int, after: np.ndarray) -> np.ndarray:
        """For a deterministic team: ``(4, block)`` next-state index per human action."""
        k, P = self.k, self.P
        out = np.empty((4, self.block), dtype=np.int32)
        flat_after = after.reshape(-1)
        for rows, obs in self.chunks(mask):
            acts = np.asarray(self.player.act(obs, np.full(len(obs), 0.5)), dtype=np.int64)
            state = np.arange(rows.start, rows.stop, dtype=np.int64)
            poses = [(state // P ** (k - axis)) % P for axis in range(1 + k)]
            comps = 0
            for j in range(k):
                cj = poses[1 + j]
                if mask >> j & 1:
                    cj = self.next[1 + j][cj, acts[:, j]]
                comps = comps * P + cj
            for a in range(4):
                nh = self.next[0][poses[0], a].astype(np.int64)
                out[a, rows] = flat_after[nh * P**k + comps]
        return out

    def marginal(self, joint: np.ndarray, alive: list[int]) -> np.ndarray:
        """Joint probabilities ``(n, 4**k)`` -> those of the players in ``alive`` (digit ``i``: ``alive[i]``)."""
        k = self.k
        t = np.asarray(joint).reshape(len(joint), *([4] * k))  # axis 1 + q is player k - 1 - q
        dead = tuple(1 + (k - 1 - j) for j in range(k) if j not in alive)
        if dead:
            t = t.sum(dead)
        return t.reshape(len(joint), -1)

    # ------------------------------------------------------------ induction
    def backup(
        self, mask: int, values: np.ndarray, after: np.ndarray, probs: np.ndarray
    ) -> np.ndarray:
        """``V_t`` of block ``mask`` from ``V_{t-1}`` (the module docs' sum, by slices)."""
        import torch

        k = self.k
        alive = [j for j in range(k) if mask >> j & 1]
        u = values[after]
        moves = [(a, self.next[0][:, a]) for a in range(4)]

        # the first player's four actions in two threads (NumPy's take and torch release the GIL)
        first = alive[-1]
        parts = [np.zeros((4, *self.shape), dtype=np.float32) for _ in range(2)]

        def half(which: int) -> None:
            local = torch.from_numpy(parts[which])
            i = alive.index(first)
            for aj in (0, 1) if which == 0 else (2, 3):
                x = np.take(u, self.next[1 + first][:, aj], axis=1 + first)
                run(x, alive[:-1], aj * 4**i, local)

        def run(x: np.ndarray, rest: list[int], combo: int, acc: torch.Tensor) -> None:
            if not rest:
                p = torch.from_numpy(probs[combo])
                for a, move in moves:
                    xa = x if a == 0 else np.take(x, move, axis=0)
                    acc[a].addcmul_(p, torch.from_numpy(xa))
                return
            j, others = rest[-1], rest[:-1]
            i = alive.index(j)
            for aj in range(4):
                run(np.take(x, self.next[1 + j][:, aj], axis=1 + j), others, combo + aj * 4**i, acc)

        with ThreadPoolExecutor(2) as pool:
            list(pool.map(half, (0, 1)))
        parts[0] += parts[1]
        return np.asarray(parts[0].max(0).ravel())

    def solve(self, keep: bool, progress: bool) -> tuple[np.ndarray, list[np.ndarray] | None]:
        import torch

        from apprentice.progress import Progress

        cfg = self.config
        afters = {m: self.after(m) for m in self.masks}
        if self.player.stochastic:
            probs = {m: self.probs(m) for m in self.masks}
        else:  # one next state per human action: a gather each
            moves = {m: torch.from_numpy(self.moves(m, afters[m])) for m in self.masks}
        nxt = self.next[0]
        after_empty = np.where(nxt // 4 == self.goal_cell, self.win, self.empty + nxt)  # (P, 4)
        values = np.zeros(self.size, dtype=np.float32)
        values[self.win] = 1.0
        history = [values.copy()] if keep else None
        with Progress(
            cfg.max_steps, "exact best response", unit="steps", disable=not progress
        ) as bar:
            for _ in range(cfg.max_steps):
                new = values.copy()
                for m in self.masks:
                    rows = slice(self.offset[m], self.offset[m] + self.block)
                    if self.player.stochastic:
                        new[rows] = self.backup(m, values, afters[m], probs[m])
                    else:
                        v = torch.from_numpy(values)
                        new[rows] = (
                            torch.index_select(v, 0, moves[m].view(-1)).view(4, -1).amax(0).numpy()
                        )
                new[self.empty : self.win] = values[after_empty].max(1)
                values = new
                if history is not None:
                    history.append(values.copy())
                bar.advance()
        self.afters = afters
        return values, history

    def q_at(self, obs: np.ndarray, values: np.ndarray) -> np.ndarray:
        """``Q(s, a)`` of observed states against ``values`` one step on (a check of the slices)."""
        cfg, k, P = self.config, self.k, self.P
        state = decode(np.asarray(obs), cfg)
        pose = (state["pos"][..., 1] * cfg.width + state["pos"][..., 0]) * 4 + state["theta"]
        masks = ((state["status"][:, 1:] == ACTIVE) * (1 << np.arange(k))).sum(1)
        joint = self.player.probs(np.asarray(obs))
        q = np.zeros((len(obs), 4))
        for mask in np.unique(masks).tolist():
            rows = np.flatnonzero(masks == mask)
            alive = [j for j in range(k) if mask >> j & 1]
            p = self.marginal(joint[rows], alive)
            for combo, acts in enumerate(itertools.product(range(4), repeat=len(alive))):
                digits = acts[::-1]  # product varies the last fastest; digit i is alive[i]
                comps = 0
                for j in range(k):
                    cj = pose[rows, 1 + j]
                    if j in alive:
                        cj = self.next[1 + j][cj, digits[alive.index(j)]]
                    comps = comps * P + cj
                for a in range(4):
                    nh = self.next[0][pose[rows, 0], a].astype(np.int64)
                    if mask == 0:
                        target = np.where(nh // 4 == self.goal_cell, self.win, self.empty + nh)
                    else:
                        target = self.afters[mask].reshape(-1)[nh * P**k + comps]
                    q[rows, a] += p[:, combo] * values[target]
        return q


def n_states(config: PursuitConfig) -> int:
    """States of one human's game against the computer team (see the module docs)."""
    poses = config.width * config.height * 4
    return int((2**config.n_computers - 1) * poses ** (1 + config.n_computers) + poses)


def unsolvable(config: PursuitConfig) -> str | None:
    """Why :func:`best_response` cannot solve ``config`` exactly; None when it can.

    It solves one human with a fixed goal against any computer team, up to :data:`MAX_STATES`
    states (:func:`n_states`: the default 8x8 game with 2 computers has 50.3M).
    """
    if config.n_humans != 1 or config.random_goals:
        return (
            "the exact solver handles one human with a fixed goal, and this game has "
            f"{config.n_humans} humans{' and random goals' if config.random_goals else ''}"
        )
    states = n_states(config)
    if states > MAX_STATES:
        return (
            f"this game has {states:,} states, more than the {MAX_STATES:,} solved exactly "
            "(the default 8x8 game with 2 computers has 50.3M)"
        )
    return None


def best_response(
    config: PursuitConfig | None = None,
    computer: object = None,
    *,
    keep_values: bool = False,
    progress: bool = False,
) -> BestResponse:
    """Solve Team Human's best response to ``computer`` exactly (see the module docs).

    Args:
        config: the game (the default game when None); one human, a fixed goal.
        computer: the computer team: a scripted strategy's name, a saved policy folder, a
            :class:`~apprentice.nn.policy.Policy` or a :class:`Player`; the config's own when
            None. It plays as in the env: greedily unless ``config.greedy_opponent`` is False.
        keep_values: keep ``V_t`` for every ``t`` (for :meth:`BestResponse.act`; ``max_steps``
            times the memory).
        progress: show a progress bar over the steps.
    """
    cfg = config if config is not None else PursuitConfig()
    reason = unsolvable(cfg)
    if reason is not None:
        raise UserError(
            f"best_response: {reason}; give it such a game (n_humans=1, fixed goals, a grid "
            "and computer team no larger than the default), or estimate by training a human "
            "team against it"
        )
    player = team_player(cfg, "computer", computer)
    if player.draws_at_start:
        player.probs(np.zeros((0, 1)))  # a mixture explains why it has no value per state
    solver = _Solver(cfg, player)
    values, history = solver.solve(keep_values, progress)
    return BestResponse(cfg, player.name, values, history, solver)


__all__ = ["MAX_STATES", "BestResponse", "best_response", "n_states", "unsolvable"]
