"""Grid worlds with known dynamics: ``apprentice/GridWorld-v0`` and ``apprentice/ObjectWorld-v0``.

Both expose the tabular interface planners and IRL work on exactly, :class:`TabularMDP`
(``env.unwrapped.mdp``): the transition tensor ``P[s, a, s']``, a feature matrix ``phi[s]``, the
start distribution and the discount, plus the true state reward ``R[s]`` the env pays.

Cells are numbered row by row, ``s = row * size + col``, row 0 at the top. Actions:

======  =========  ==============================
action  name       move
======  =========  ==============================
0       ``up``     row - 1
1       ``down``   row + 1
2       ``left``   col - 1
3       ``right``  col + 1
4       ``stay``   none (only with ``actions=5``)
======  =========  ==============================

A move off the grid leaves the agent where it is. With probability ``slip`` the chosen action
is replaced by one drawn uniformly from all actions (the intended one included), so
``P[s, a] = (1 - slip) * move(s, a) + slip * mean_b move(s, b)``.

The reward of a step is the reward of the state it starts in, ``r_t = R(s_t)``, so an episode's
discounted return is ``sum_t gamma^t R(s_t)`` over ``t = 0 .. horizon - 1``: the value
``V(s_0)`` of Abbeel & Ng and of the planners in :mod:`apprentice.rl.planning`. Episodes never
terminate; they are truncated after ``horizon`` steps.

The object world is Levine, Popović & Koltun's (2011): objects with an outer and an inner
colour on random cells; the reward is +1 within ``near[0]`` of an object of outer colour 0 *and*
within ``near[1]`` of one of outer colour 1, -1 within ``near[0]`` of colour 0 only, 0
elsewhere. Its features are distances to the nearest object of each outer and inner colour,
continuous or as binary "within d" indicators; the reward is not linear in either, which is
what deep MaxEnt IRL (Wulfmeier et al. 2015) is shown on.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from apprentice.errors import UserError

ACTIONS = ("up", "down", "left", "right", "stay")
"""Action names by index (``stay`` only in worlds with 5 actions)."""

_MOVES = np.array([(-1, 0), (1, 0), (0, -1), (0, 1), (0, 0)])


@dataclass(frozen=True)
class TabularMDP:
    """A finite MDP with state features: what exact planning and tabular IRL read."""

    transitions: np.ndarray
    """``P[s, a, s']``, shape (n_states, n_actions, n_states); each ``P[s, a]`` sums to 1."""
    features: np.ndarray
    """``phi[s]``, shape (n_states, n_features)."""
    start: np.ndarray
    """Start distribution, shape (n_states,), sums to 1."""
    discount: float
    """Discount ``gamma`` in [0, 1)."""
    reward: np.ndarray | None = None
    """The true state reward ``R[s]``, shape (n_states,), when known."""
    grid_shape: tuple[int, int] | None = None
    """(rows, cols) when states are the cells of a grid numbered row by row (for plots)."""
    feature_names: tuple[str, ...] = field(default=())
    """One name per feature column (may be empty)."""

    def __post_init__(self) -> None:
        P = np.asarray(self.transitions, dtype=np.float64)
        if P.ndim != 3 or P.shape[0] != P.shape[2]:
            raise UserError(f"transitions must have shape (S, A, S), got {P.shape}")
        n = P.shape[0]
        if (P < -1e-12).any() or not np.allclose(P.sum(-1), 1.0, atol=1e-8):
            raise UserError("transitions: every P[s, a] must be a probability distribution")
        phi = np.asarray(self.features, dtype=np.float64)
        if phi.ndim != 2 or phi.shape[0] != n:
            raise UserError(f"features must have shape ({n}, n_features), got {phi.shape}")
        start = np.asarray(self.start, dtype=np.float64)
        if start.shape != (n,) or (start < 0).any() or not np.isclose(start.sum(), 1.0):
            raise UserError(f"start must be a distribution over the {n} states")
        if not 0.0 <= self.discount < 1.0:
            raise UserError(f"discount must be in [0, 1), got {self.discount}")
        if self.reward is not None and np.shape(self.reward) != (n,):
            raise UserError(f"reward must have shape ({n},), got {np.shape(self.reward)}")
        if self.grid_shape is not None and self.grid_shape[0] * self.grid_shape[1] != n:
            raise UserError(f"grid_shape {self.grid_shape} does not hold {n} states")
        if self.feature_names and len(self.feature_names) != phi.shape[1]:
            raise UserError(f"{len(self.feature_names)} feature names for {phi.shape[1]} features")
        object.__setattr__(self, "transitions", P)
        object.__setattr__(self, "features", phi)
        object.__setattr__(self, "start", start)
        if self.reward is not None:
            object.__setattr__(self, "reward", np.asarray(self.reward, dtype=np.float64))

    @property
    def n_states(self) -> int:
        """Number of states."""
        return int(self.transitions.shape[0])

    @property
    def n_actions(self) -> int:
        """Number of actions."""
        return int(self.transitions.shape[1])


def grid_transitions(size: int, n_actions: int, slip: float) -> np.ndarray:
    """``P[s, a, s']`` of a ``size`` x ``size`` grid (see the module docs for the rules)."""
    rows, cols = np.divmod(np.arange(size * size), size)
    moves = _MOVES[:n_actions]
    r = np.clip(rows[:, None] + moves[None, :, 0], 0, size - 1)
    c = np.clip(cols[:, None] + moves[None, :, 1], 0, size - 1)
    target = r * size + c  # (S, A)
    det = np.zeros((size * size, n_actions, size * size))
    np.put_along_axis(det, target[..., None], 1.0, axis=-1)
    out: np.ndarray = (1.0 - slip) * det + slip * det.mean(axis=1, keepdims=True)
    return out


def _check(config: Any) -> None:
    name = type(config).__name__
    if not (isinstance(config.size, int) and config.size >= 2):
        raise UserError(f"{name}.size must be an integer >= 2, got {config.size!r}")
    if config.actions not in (4, 5):
        raise UserError(f"{name}.actions must be 4 or 5 (with stay), got {config.actions!r}")
    if not 0.0 <= config.slip <= 1.0:
        raise UserError(f"{name}.slip must be in [0, 1], got {config.slip}")
    if not 0.0 <= config.discount < 1.0:
        raise UserError(f"{name}.discount must be in [0, 1), got {config.discount}")
    if config.horizon is not None and not (isinstance(config.horizon, int) and config.horizon >= 1):
        raise UserError(
            f"{name}.horizon must be a positive integer or None, got {config.horizon!r}"
        )


def _cell(cell: Any, size: int, what: str) -> tuple[int, int]:
    try:
        r, c = (int(v) for v in cell)
    except (TypeError, ValueError) as exc:
        raise UserError(f"{what}: a cell is (row, col), got {cell!r}") from exc
    if not (0 <= r < size and 0 <= c < size):
        raise UserError(f"{what}: cell {cell!r} is outside the {size} x {size} grid")
    return r, c


@dataclass(frozen=True, kw_only=True)
class GridWorldConfig:
    """A grid world with rewarding goal cells (the self-driving IRL survey's three corners by default)."""

    size: int = 5
    """Cells per side."""
    actions: int = 4
    """4 (up, down, left, right) or 5 (and stay)."""
    slip: float = 0.0
    """Probability that the action is replaced by a uniformly random one."""
    goals: tuple[tuple[int, int], ...] | None = None
    """Rewarding cells (row, col); None: top right, bottom right and bottom left (the self-driving IRL survey)."""
    goal_reward: float = 1.0
    """Reward of a step taken from a goal cell."""
    step_reward: float = 0.0
    """Reward of a step taken from any other cell."""
    start: tuple[int, int] | None = None
    """Start cell; None: uniform over all cells."""
    features: str = "onehot"
    """``onehot`` (one indicator per cell), ``coords`` (row and column scaled to [0, 1]) or
    ``goal-distance`` (Manhattan distance to each goal, scaled to [0, 1])."""
    discount: float = 0.9
    """Discount of the MDP (planning, feature expectations, EVD)."""
    horizon: int | None = None
    """Steps per episode; None: ``2 * size``."""

    def __post_init__(self) -> None:
        _check(self)
        if self.features not in ("onehot", "coords", "goal-distance"):
            raise UserError(
                f"GridWorldConfig.features must be onehot, coords or goal-distance, got {self.features!r}"
            )
        goals = self.goal_cells()
        if len(set(goals)) != len(goals) or not goals:
            raise UserError("GridWorldConfig.goals: give one or more distinct cells")
        if self.start is not None:
            _cell(self.start, self.size, "GridWorldConfig.start")

    def goal_cells(self) -> tuple[tuple[int, int], ...]:
        """The goal cells, checked."""
        n = self.size - 1
        goals = self.goals if self.goals is not None else ((0, n), (n, n), (n, 0))
        return tuple(_cell(g, self.size, "GridWorldConfig.goals") for g in goals)

    def replace(self, **changes: Any) -> GridWorldConfig:
        """A copy with ``changes``."""
        return replace(self, **changes)

    def mdp(self) -> TabularMDP:
        """The world as a :class:`TabularMDP`."""
        n, S = self.size, self.size * self.size
        goals = self.goal_cells()
        reward = np.full(S, self.step_reward)
        for r, c in goals:
            reward[r * n + c] = self.goal_reward
        rows, cols = np.divmod(np.arange(S), n)
        if self.features == "onehot":
            phi = np.eye(S)
            names = tuple(f"cell_{r}_{c}" for r, c in zip(rows, cols, strict=True))
        elif self.features == "coords":
            phi = np.stack([rows, cols], axis=1) / (n - 1)
            names = ("row", "col")
        else:
            phi = np.stack([np.abs(rows - r) + np.abs(cols - c) for r, c in goals], 1) / (2 * n - 2)
            names = tuple(f"distance_goal_{r}_{c}" for r, c in goals)
        start = np.full(S, 1.0 / S)
        if self.start is not None:
            start = np.zeros(S)
            start[self.start[0] * n + self.start[1]] = 1.0
        return TabularMDP(
            transitions=grid_transitions(n, self.actions, self.slip),
            features=phi,
            start=start,
            discount=self.discount,
            reward=reward,
            grid_shape=(n, n),
            feature_names=names,
        )


@dataclass(frozen=True, kw_only=True)
class ObjectWorldConfig:
    """Levine et al.'s object world (see the module docs)."""

    size: int = 32
    """Cells per side."""
    n_objects: int = 50
    """Objects placed on distinct random cells."""
    n_colours: int = 2
    """Colours an object's outer and inner colour are drawn from (at least 2)."""
    near: tuple[float, float] = (3.0, 2.0)
    """Distances (Euclidean, in cells) that count as near outer colour 0 and outer colour 1."""
    features: str = "discrete"
    """``discrete``: for each outer and inner colour, indicators "the nearest object of that
    colour is within d" for d = 1 .. size; ``continuous``: those distances, divided by ``size``."""
    actions: int = 5
    """4 or 5 (with stay)."""
    slip: float = 0.3
    """Probability that the action is replaced by a uniformly random one."""
    discount: float = 0.9
    """Discount of the MDP."""
    horizon: int | None = None
    """Steps per episode; None: ``size``."""
    layout_seed: int = 0
    """Seed of the object placement and colours: the same seed is the same world."""

    def __post_init__(self) -> None:
        _check(self)
        if self.n_colours < 2:
            raise UserError(f"ObjectWorldConfig.n_colours must be >= 2, got {self.n_colours}")
        if not 1 <= self.n_objects <= self.size * self.size:
            raise UserError(
                f"ObjectWorldConfig.n_objects must be in 1..{self.size * self.size}, got {self.n_objects}"
            )
        if self.features not in ("continuous", "discrete"):
            raise UserError(
                f"ObjectWorldConfig.features must be continuous or discrete, got {self.features!r}"
            )
        if len(self.near) != 2 or min(self.near) <= 0:
            raise UserError(
                f"ObjectWorldConfig.near must be two positive distances, got {self.near}"
            )

    def replace(self, **changes: Any) -> ObjectWorldConfig:
        """A copy with ``changes``."""
        return replace(self, **changes)

    def objects(self) -> np.ndarray:
        """``(n_objects, 4)`` rows of (row, col, outer colour, inner colour)."""
        rng = np.random.default_rng(self.layout_seed)
        cells = rng.choice(self.size * self.size, self.n_objects, replace=False)
        colours = rng.integers(0, self.n_colours, size=(self.n_objects, 2))
        rows, cols = np.divmod(cells, self.size)
        return np.column_stack([rows, cols, colours])

    def mdp(self) -> TabularMDP:
        """The world as a :class:`TabularMDP`."""
        n, S, C = self.size, self.size * self.size, self.n_colours
        obj = self.objects()
        rows, cols = np.divmod(np.arange(S), n)
        dist = np.hypot(rows[:, None] - obj[None, :, 0], cols[:, None] - obj[None, :, 1])
        nearest = np.full((S, 2 * C), np.inf)  # outer colours, then inner colours
        for k in range(2):
            for c in range(C):
                mine = obj[:, 2 + k] == c
                if mine.any():
                    nearest[:, k * C + c] = dist[:, mine].min(axis=1)
        near0 = nearest[:, 0] <= self.near[0]
        near1 = nearest[:, 1] <= self.near[1]
        reward = np.where(near0 & near1, 1.0, np.where(near0, -1.0, 0.0))
        capped = np.minimum(nearest, n)  # a colour no object has is "far"
        names = [f"{k}_{c}" for k in ("outer", "inner") for c in range(C)]
        if self.features == "continuous":
            phi = capped / n
            feature_names = tuple(f"distance_{x}" for x in names)
        else:
            d = np.arange(1, n + 1)
            phi = (capped[:, :, None] <= d).reshape(S, -1).astype(np.float64)
            feature_names = tuple(f"{x}_within_{k}" for x in names for k in d)
        return TabularMDP(
            transitions=grid_transitions(n, self.actions, self.slip),
            features=phi,
            start=np.full(S, 1.0 / S),
            discount=self.discount,
            reward=reward,
            grid_shape=(n, n),
            feature_names=feature_names,
        )


class TabularEnv(gym.Env[np.int64, np.int64]):
    """A Gymnasium env that samples a :class:`TabularMDP` (observations are state indices).

    Args:
        mdp: the MDP; its ``reward`` is paid (zeros when it has none).
        horizon: steps before the episode is truncated.
        render_mode: None or ``rgb_array`` (grid MDPs: cells shaded by reward, the agent in red).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}  # noqa: RUF012

    def __init__(self, mdp: TabularMDP, horizon: int, render_mode: str | None = None) -> None:
        if render_mode not in (None, "rgb_array"):
            raise UserError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.mdp = mdp
        self.horizon = horizon
        self.render_mode = render_mode
        self.observation_space = spaces.Discrete(mdp.n_states)
        self.action_space = spaces.Discrete(mdp.n_actions)
        self._reward = mdp.reward if mdp.reward is not None else np.zeros(mdp.n_states)
        self._cdf = np.cumsum(mdp.transitions, axis=-1)
        self._state, self._t = 0, 0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.int64, dict[str, Any]]:
        """Draw a start state from ``mdp.start``."""
        super().reset(seed=seed)
        self._state = int(self.np_random.choice(self.mdp.n_states, p=self.mdp.start))
        self._t = 0
        return np.int64(self._state), {}

    def step(self, action: Any) -> tuple[np.int64, SupportsFloat, bool, bool, dict[str, Any]]:
        """Move by ``P[s, action]``; the reward is ``R(s)`` of the state moved from."""
        a = int(action)
        if not 0 <= a < self.mdp.n_actions:
            raise UserError(f"action must be in 0..{self.mdp.n_actions - 1}, got {action!r}")
        reward = float(self._reward[self._state])
        cdf = self._cdf[self._state, a]
        nxt = int(np.searchsorted(cdf, self.np_random.random() * cdf[-1], side="right"))
        self._state = min(nxt, self.mdp.n_states - 1)
        self._t += 1
        return np.int64(self._state), reward, False, self._t >= self.horizon, {}

    def render(self) -> np.ndarray | None:
        """An RGB image of the grid (None without ``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            return None
        if self.mdp.grid_shape is None:
            raise UserError("render: this MDP is not a grid")
        rows, cols = self.mdp.grid_shape
        r = self._reward
        span = max(float(np.abs(r).max()), 1e-9)
        shade = (r / span).reshape(rows, cols)
        img = np.full((rows, cols, 3), 235.0)
        img[shade > 0] = np.array([235.0, 235.0, 235.0]) - shade[shade > 0, None] * [200, 60, 200]
        img[shade < 0] = np.array([235.0, 235.0, 235.0]) + shade[shade < 0, None] * [60, 200, 200]
        img[divmod(self._state, cols)] = (220, 30, 30)
        cell = max(1, 256 // max(rows, cols))
        return np.kron(img, np.ones((cell, cell, 1))).astype(np.uint8)


def _env_kwargs(cls: type[Any], config: Any, kwargs: dict[str, Any]) -> Any:
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(kwargs) - names)
    if unknown:
        raise UserError(
            f"{cls.__name__}: unknown field(s) {', '.join(unknown)}; known: {', '.join(sorted(names))}"
        )
    base = config if config is not None else cls()
    return replace(base, **kwargs)


class GridWorldEnv(TabularEnv):
    """``apprentice/GridWorld-v0``, configured by a :class:`GridWorldConfig` or its fields.

    ``gymnasium.make(id, config=GridWorldConfig(size=8))`` or ``gymnasium.make(id, size=8)``.
    """

    def __init__(
        self,
        config: GridWorldConfig | None = None,
        render_mode: str | None = None,
        **fields_: Any,
    ) -> None:
        self.config: GridWorldConfig = _env_kwargs(GridWorldConfig, config, fields_)
        c = self.config
        super().__init__(c.mdp(), c.horizon or 2 * c.size, render_mode)


class ObjectWorldEnv(TabularEnv):
    """``apprentice/ObjectWorld-v0``, configured by an :class:`ObjectWorldConfig` or its fields."""

    def __init__(
        self,
        config: ObjectWorldConfig | None = None,
        render_mode: str | None = None,
        **fields_: Any,
    ) -> None:
        self.config: ObjectWorldConfig = _env_kwargs(ObjectWorldConfig, config, fields_)
        c = self.config
        super().__init__(c.mdp(), c.horizon or c.size, render_mode)


def tabular_mdp(env: Any) -> TabularMDP:
    """The :class:`TabularMDP` of an env (through wrappers), or a clear error."""
    mdp = getattr(getattr(env, "unwrapped", env), "mdp", None)
    if not isinstance(mdp, TabularMDP):
        spec = getattr(env, "spec", None)
        name = spec.id if spec is not None else type(env).__name__
        raise UserError(
            f"{name} has no known dynamics (no TabularMDP at env.unwrapped.mdp); tabular IRL "
            "runs on apprentice/GridWorld-v0, apprentice/ObjectWorld-v0 or an env exposing one"
        )
    return mdp


def mdp_of(env_id: str, **env_kwargs: Any) -> TabularMDP:
    """The :class:`TabularMDP` of env ``env_id`` (made with ``env_kwargs``, read and closed)."""
    from apprentice.envs import make

    env = make(env_id, **env_kwargs)
    try:
        return tabular_mdp(env)
    finally:
        env.close()
