"""Apprenticeship learning via inverse reinforcement learning (Abbeel & Ng 2004).

The expert is assumed to act well under an unknown reward linear in known state features,
``R*(s) = w* . phi(s)`` with ``||w*||_2 <= 1``. A policy's value is then ``w* . mu(pi)``, with
its *feature expectations*

    mu(pi) = E[ sum_{t >= 0} gamma^t phi(s_t) | pi ]

so any policy whose ``mu`` is within ``eps`` of the expert's ``mu_E`` is within ``eps`` of the
expert's value, whatever ``w*`` is. The algorithm (the self-driving IRL survey, section 3.C) finds such policies:

1. pick a policy ``pi_0`` (uniformly random here) and compute ``mu_0``; ``i = 1``;
2. compute ``w_i`` and the margin ``t_i`` from ``mu_E`` and ``mu_0 .. mu_{i-1}``;
3. stop if ``t_i <= eps``;
4. ``pi_i`` = an optimal policy for ``R = w_i . phi`` (the RL step), ``mu_i = mu(pi_i)``;
5. ``i = i + 1`` and go back to 2.

Step 2 is one of (``ApprenticeshipConfig.method``):

* ``max-margin``: ``t_i = max_{||w||_2 <= 1} min_{j < i} w . (mu_E - mu_j)`` and ``w_i`` its
  maximiser (:func:`max_margin`, a second-order cone program solved with cvxpy). By minimax
  duality ``t_i`` is also the distance from ``mu_E`` to the convex hull of ``mu_0 .. mu_{i-1}``.
* ``projection``: ``mu_bar_0 = mu_0`` and, for ``i >= 2``, ``mu_bar_{i-1}`` is the orthogonal
  projection of ``mu_E`` onto the line through ``mu_bar_{i-2}`` and ``mu_{i-1}``
  (:func:`projection_step`); ``w_i = mu_E - mu_bar_{i-1}`` and ``t_i = ||mu_E - mu_bar_{i-1}||_2``.
  With an exact RL step the projection's coefficient lies in ``[0, 1]``; it is clipped there so
  that ``mu_bar`` stays a mixture of the ``mu_j`` when the RL step is approximate.

The output is a set of policies, not one. The *mixed policy* draws one ``pi_i`` per episode with
probability ``lambda_i`` and follows it for the whole episode (:class:`EpisodeMixture`, as in the
paper), where ``lambda`` solves the quadratic program ``min ||mu_E - sum_i lambda_i mu_i||_2``
over the simplex (:func:`mixture_weights`); its feature expectations are exactly
``sum_i lambda_i mu_i``. (:class:`~apprentice.nn.mixture.MixturePolicy` draws a component at
every *step*, which does not give ``sum_i lambda_i mu_i``, so it is not used.) On a tabular MDP
:func:`stationary_mixture` also gives one stationary policy with the same discounted
state-action occupancy, hence the same ``mu``. The best single policy is the ``pi_i`` whose
``mu_i`` is closest to ``mu_E``.

**Feature expectations, exactly or by Monte Carlo.**

* On an env with known dynamics (a :class:`~apprentice.envs.tabular.TabularMDP` at
  ``env.unwrapped.mdp``, or the MDP itself) ``mu`` is the *infinite* discounted sum, computed
  exactly from the discounted state visitation (:func:`~apprentice.rl.planning.
  feature_expectations`), and the RL step is exact value iteration under ``R = w . phi``. The
  infinite sum is Abbeel & Ng's definition and the one value iteration optimises; the grid
  worlds' episodes are truncated at a horizon ``T``, so demonstrations measure
  ``sum_{t <= T} gamma^t phi(s_t)``. When every demonstration was cut at the same ``T`` (a
  time-limited env's rollouts), the learner's ``mu`` is the same truncated sum, computed
  exactly; the RL step stays stationary value iteration, optimal for the infinite sum and
  nearly so for the truncated one.
* Elsewhere ``phi(s)`` is the observation itself (a flat ``Box`` of features, as
  ``apprentice/SensorCar-v0``'s), ``mu`` is estimated from rollouts
  (:func:`empirical_feature_expectations`) and the RL step trains a fresh apprentice RL learner
  (PPO by default, or DQN, ...) for ``rl_steps`` env steps on ``w / ||w||``.

An episode's sum includes ``s_0`` and its final observation: a terminated episode's last state
is visited and then nothing more accrues (SensorCar's crash flag is 1 only there). So that the
RL step optimises the same quantity, its reward pays ``w . phi(s)`` for the state a step starts
in and, on a terminating step, also ``gamma w . phi(s')`` for the terminal state (whose value a
learner takes as 0); a truncated step's ``s'`` is counted by the learner's bootstrap.

Maths for reference: Abbeel, P. & Ng, A. Y. (2004), *Apprenticeship learning via inverse
reinforcement learning*, ICML, sections 3 and 3.1.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any, ClassVar, Protocol, TypeGuard

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.vector import VectorEnv

from apprentice import registry
from apprentice.data.dataset import Dataset
from apprentice.data.rollout import collect
from apprentice.data.types import Trajectory
from apprentice.envs import make, make_vec
from apprentice.envs.tabular import TabularMDP
from apprentice.errors import UserError
from apprentice.nn.policy import Policy, RandomPolicy
from apprentice.progress import Progress
from apprentice.registry import Curve, Example, Kind, Task, Trained, register
from apprentice.rewards.state import LinearReward, TableReward
from apprentice.rl.learner import Learner, LearnerConfig
from apprentice.rl.planning import (
    TabularPolicy,
    feature_expectations,
    greedy,
    state_visitation,
    value_iteration,
)

METHODS = ("projection", "max-margin")
"""The two ways of choosing ``w_i`` and ``t_i`` (see the module docs)."""

Features = Callable[[np.ndarray], np.ndarray]
"""``phi``: a batch of observations ``(n, *obs_shape)`` -> features ``(n, k)``."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class ApprenticeshipConfig:
    """Settings of :func:`apprenticeship`; the RL learner's own settings are its config."""

    algo: ClassVar[str] = "apprenticeship"
    kind: ClassVar[Kind] = "reward"

    method: str = "projection"
    """``projection`` or ``max-margin`` (see the module docs)."""

    epsilon: float = 0.1
    """Stop once the margin ``t_i <= epsilon``, in the units of ``mu`` (a value gap of at most
    ``epsilon`` for any ``||w*||_2 <= 1``; note ``mu`` sums to about ``1 / (1 - gamma)``
    per unit feature)."""

    max_iterations: int = 30
    """RL steps at most (policies ``pi_1 .. pi_max``) if the margin does not reach epsilon."""

    discount: float | None = None
    """``gamma`` of the feature expectations; None: the tabular MDP's, or the RL learner's
    ``gamma``. Elsewhere it must equal the learner's ``gamma`` (a clear error otherwise)."""

    learner: str = "ppo"
    """Without tabular dynamics: the RL learner built when none is given (``ppo``, ``dqn``, ...,
    with its defaults and ``gamma = discount``); ``apprentice train`` sets its fields with
    ``--set learner.FIELD=VALUE`` (:func:`rl_learner`)."""

    rl_steps: int = 50_000
    """Without tabular dynamics: env steps each RL step trains a fresh learner for."""

    mc_episodes: int = 10
    """Without tabular dynamics: rollouts estimating each ``mu_i`` (seeded)."""

    deterministic: bool = True
    """Without tabular dynamics: the learned policies act by their most likely action in those
    rollouts (Abbeel & Ng's optimal policies are deterministic); play the best and the mixed
    policy the same way (``deterministic=`` of ``collect``/``evaluate``) to get the ``mu``
    measured here."""

    def __post_init__(self) -> None:
        name = type(self).__name__
        if self.method not in METHODS:
            raise UserError(f"{name}.method: {self.method!r} is not one of {', '.join(METHODS)}")
        if not (isinstance(self.epsilon, int | float) and self.epsilon > 0):
            raise UserError(f"{name}.epsilon must be a positive number, got {self.epsilon!r}")
        for field in ("max_iterations", "rl_steps", "mc_episodes"):
            value = getattr(self, field)
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
                raise UserError(f"{name}.{field} must be a positive integer, got {value!r}")
        if self.discount is not None and not 0.0 <= self.discount < 1.0:
            raise UserError(f"{name}.discount must be in [0, 1) or None, got {self.discount}")
        if self.learner not in registry.names("learner"):
            raise UserError(
                f"{name}.learner: {self.learner!r} is not one of "
                f"{', '.join(registry.names('learner'))}"
            )


# -- the pure steps -------------------------------------------------------------------------


def projection_step(mean: np.ndarray, new: np.ndarray, expert: np.ndarray) -> np.ndarray:
    """Abbeel & Ng's projection update of ``mu_bar`` (section 3.1).

    ``mu_bar' = mu_bar + c (mu_new - mu_bar)`` with
    ``c = (mu_new - mu_bar) . (mu_E - mu_bar) / ||mu_new - mu_bar||^2``, the orthogonal
    projection of ``mu_E`` onto the line through ``mu_bar`` and ``mu_new``, with ``c`` clipped
    to ``[0, 1]`` (it lies there when ``mu_new`` comes from an exact RL step) and ``c = 0`` when
    ``mu_new == mu_bar``. The next weights and margin are ``w = mu_E - mu_bar'`` and
    ``t = ||w||_2``.

    Args:
        mean: ``mu_bar_{i-2}``, shape (k,).
        new: ``mu_{i-1}``, the newest policy's feature expectations, shape (k,).
        expert: ``mu_E``, shape (k,).

    Returns:
        ``mu_bar_{i-1}``, shape (k,).
    """
    mean, new, expert = (np.asarray(x, dtype=np.float64) for x in (mean, new, expert))
    step = new - mean
    norm2 = float(step @ step)
    if norm2 == 0.0:
        return mean.copy()
    c = float(np.clip(step @ (expert - mean) / norm2, 0.0, 1.0))
    out: np.ndarray = mean + c * step
    return out


def max_margin(expert: np.ndarray, features: np.ndarray) -> tuple[np.ndarray, float]:
    """``t = max_{||w||_2 <= 1} min_j w . (mu_E - mu_j)`` and its maximiser ``w``.

    Solved as the cone program ``max t`` s.t. ``w . (mu_E - mu_j) >= t`` for all ``j``,
    ``||w||_2 <= 1`` (cvxpy, Clarabel). ``t`` is the distance from ``mu_E`` to the convex hull of
    the ``mu_j`` when ``mu_E`` lies outside it, and 0 (with ``w`` arbitrary, possibly 0) inside.

    Args:
        expert: ``mu_E``, shape (k,).
        features: ``mu_0 .. mu_{i-1}``, shape (i, k).

    Returns:
        ``(w, t)``: ``w`` of shape (k,) with ``||w||_2 <= 1``, and the margin ``t``.
    """
    cp = _cvxpy()
    expert = np.asarray(expert, dtype=np.float64)
    mus = np.atleast_2d(np.asarray(features, dtype=np.float64))
    _check_features(expert, mus)
    w, t = cp.Variable(len(expert)), cp.Variable()
    problem = cp.Problem(cp.Maximize(t), [(expert - mus) @ w >= t, cp.norm(w, 2) <= 1])
    _solve(problem, "max-margin")
    return np.asarray(w.value, dtype=np.float64), float(t.value)


def mixture_weights(expert: np.ndarray, features: np.ndarray) -> np.ndarray:
    """``lambda = argmin ||mu_E - sum_i lambda_i mu_i||_2`` s.t. ``lambda >= 0``, ``sum lambda = 1``.

    A quadratic program (cvxpy, Clarabel); the result is clipped at 0 and renormalised against
    solver round-off.

    Args:
        expert: ``mu_E``, shape (k,).
        features: ``mu_0 .. mu_n``, shape (n + 1, k).

    Returns:
        ``lambda``, shape (n + 1,).
    """
    cp = _cvxpy()
    expert = np.asarray(expert, dtype=np.float64)
    mus = np.atleast_2d(np.asarray(features, dtype=np.float64))
    _check_features(expert, mus)
    lam = cp.Variable(len(mus))
    problem = cp.Problem(
        cp.Minimize(cp.sum_squares(mus.T @ lam - expert)), [lam >= 0, cp.sum(lam) == 1]
    )
    _solve(problem, "mixture weights")
    out = np.clip(np.asarray(lam.value, dtype=np.float64), 0.0, None)
    normalised: np.ndarray = out / out.sum()
    return normalised


def empirical_feature_expectations(
    trajectories: Dataset | Sequence[Trajectory],
    discount: float,
    features: Features | None = None,
) -> np.ndarray:
    """Monte Carlo ``mu_hat = 1/m sum_i sum_{t=0}^{T_i} gamma^t phi(s_t^(i))`` (Abbeel & Ng eq. 5).

    Every observation of an episode counts, ``s_0`` and the final one included: a terminated
    episode simply stops accruing after its terminal state; a truncated one is cut at ``T_i``
    (short of the infinite sum by at most ``gamma^(T_i + 1) max|phi| / (1 - gamma)``).

    Args:
        trajectories: the episodes (a :class:`~apprentice.data.Dataset` or a sequence).
        discount: ``gamma`` in [0, 1).
        features: ``phi`` over a batch of observations; None: the observation itself, flattened.

    Returns:
        ``mu_hat``, shape (k,).
    """
    trajs = list(trajectories)
    if not trajs:
        raise UserError("empirical_feature_expectations: no trajectories given")
    if not 0.0 <= discount < 1.0:
        raise UserError(f"discount must be in [0, 1), got {discount}")
    total: np.ndarray | None = None
    for i, traj in enumerate(trajs):
        phi = _apply(features, traj.obs, f"trajectory {i}")
        mu = (discount ** np.arange(len(phi))) @ phi
        if total is not None and mu.shape != total.shape:
            raise UserError(
                f"trajectory {i}: {mu.shape[0]} features, the first trajectory has {total.shape[0]}"
            )
        total = mu if total is None else total + mu
    assert total is not None
    out: np.ndarray = total / len(trajs)
    return out


# -- the mixed policy -----------------------------------------------------------------------


class EpisodeMixture:
    """Abbeel & Ng's mixed policy: one ``pi_i`` per episode, drawn with probability ``lambda_i``.

    The drawn policy acts for the whole episode, so the feature expectations are
    ``sum_i lambda_i mu_i``. It is not a :class:`~apprentice.nn.policy.Policy`: ``act`` sees no
    episode boundaries, so the draw happens in :meth:`collect`. (On a tabular MDP,
    :func:`stationary_mixture` gives an ordinary policy with the same ``mu``.)

    Args:
        policies: the components ``pi_0 .. pi_n`` (any acting policies over the same spaces).
        weights: ``lambda``, non-negative, normalised to sum to one.
    """

    def __init__(self, policies: Sequence[Policy], weights: Sequence[float] | np.ndarray) -> None:
        lam = np.asarray(weights, dtype=np.float64)
        if not policies or lam.shape != (len(policies),):
            raise UserError(
                f"EpisodeMixture: {lam.size} weights for {len(policies)} policies; give one each"
            )
        if not np.isfinite(lam).all() or (lam < 0).any() or lam.sum() <= 0:
            raise UserError(
                f"EpisodeMixture: weights must be non-negative with a positive sum, got {lam}"
            )
        self.policies = list(policies)
        self.weights = lam / lam.sum()

    def assignments(self, n_episodes: int, seed: int | None = None) -> np.ndarray:
        """The component of each of ``n_episodes`` episodes, as :meth:`collect` draws them."""
        draw, _ = self._seeds(seed)
        rng = np.random.default_rng(draw)
        out: np.ndarray = rng.choice(len(self.policies), size=n_episodes, p=self.weights)
        return out

    def collect(
        self,
        env: gym.Env[Any, Any] | VectorEnv,
        n_episodes: int,
        *,
        seed: int | None = None,
        deterministic: bool = False,
    ) -> list[Trajectory]:
        """``n_episodes`` episodes, episode ``e`` played wholly by ``assignments(...)[e]``.

        Args:
            env: the env (see :func:`~apprentice.data.collect`).
            n_episodes: episodes to play.
            seed: seeds the draws, the env resets and the components' sampling.
            deterministic: the components act by their most likely action.

        Returns:
            The episodes, in the order of :meth:`assignments`.
        """
        if n_episodes < 1:
            raise UserError(
                f"EpisodeMixture.collect: n_episodes must be positive, got {n_episodes}"
            )
        which = self.assignments(n_episodes, seed)
        _, seeds = self._seeds(seed)
        out: list[Trajectory | None] = [None] * n_episodes
        for j in np.unique(which):
            slots = np.flatnonzero(which == j)
            episodes = collect(
                self.policies[j],
                env,
                n_episodes=len(slots),
                seed=seeds[j],
                deterministic=deterministic,
            )
            for slot, traj in zip(slots, episodes, strict=True):
                out[slot] = traj
        return [t for t in out if t is not None]

    def _seeds(self, seed: int | None) -> tuple[int | None, list[int | None]]:
        if seed is None:
            return None, [None] * len(self.policies)
        children = np.random.SeedSequence(seed).spawn(len(self.policies) + 1)
        ints = [int(c.generate_state(1)[0]) for c in children]
        return ints[0], list(ints[1:])


def stationary_mixture(
    mdp: TabularMDP,
    policies: Sequence[TabularPolicy],
    weights: Sequence[float] | np.ndarray,
    discount: float | None = None,
) -> TabularPolicy:
    """One stationary policy whose discounted occupancy is the episode mixture's.

    With ``d_i(s)`` the discounted state visitation of ``pi_i``, the mixture visits
    ``(s, a)`` with ``rho(s, a) = sum_i lambda_i d_i(s) pi_i(a|s)``; the policy
    ``pi(a|s) = rho(s, a) / sum_a rho(s, a)`` (uniform where ``rho(s) = 0``) has exactly that
    occupancy (the discounted occupancy measures are exactly those of stationary policies; Puterman
    1994, section 6.9; Syed, Bowling & Schapire 2008), so ``mu(pi) = sum_i lambda_i mu_i``.

    Args:
        mdp: the MDP (its transitions and start).
        policies: tabular ``pi_i``.
        weights: ``lambda``.
        discount: ``gamma``; None: the MDP's.
    """
    lam = EpisodeMixture(policies, weights).weights
    gamma = mdp.discount if discount is None else discount
    occupancy = np.zeros((mdp.n_states, mdp.n_actions))
    for weight, policy in zip(lam, policies, strict=True):
        if not isinstance(policy, TabularPolicy) or policy.table.shape != occupancy.shape:
            raise UserError("stationary_mixture: every policy must be a TabularPolicy of the MDP")
        d = state_visitation(mdp.transitions, policy.table, mdp.start, discount=gamma)
        occupancy += weight * d[:, None] * policy.table
    visits = occupancy.sum(axis=1, keepdims=True)
    seen = visits[:, 0] > 1e-12
    table = np.full_like(occupancy, 1.0 / mdp.n_actions)
    table[seen] = occupancy[seen] / visits[seen]
    return TabularPolicy(table)


# -- the loop -------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Iteration:
    """What the per-iteration callback receives, once ``pi_i`` is trained and measured."""

    index: int
    """``i``: the policy just trained is ``pi_i`` (1-based; ``pi_0`` is the random start)."""
    margin: float
    """``t_i``, computed before training ``pi_i``."""
    weights: np.ndarray
    """``w_i`` that ``pi_i`` was trained on, shape (k,)."""
    features: np.ndarray
    """``mu_i``, shape (k,)."""
    distance: float
    """``||mu_i - mu_E||_2``."""
    gain: float
    """``w_i . (mu_i - mu_E) / ||w_i||``, >= 0 for an exact RL step (see
    :attr:`ApprenticeshipResult.gains`)."""
    train_s: float
    """Wall time since the run started."""


IterationCallback = Callable[[Iteration], bool | None]
"""Called after each RL step; returning False stops the run (after its final margin)."""


@dataclasses.dataclass(frozen=True)
class ApprenticeshipResult:
    """What :func:`apprenticeship` returns. Index ``j`` runs over the policies ``pi_0 .. pi_n``."""

    expert_features: np.ndarray
    """``mu_E``, shape (k,)."""
    features: np.ndarray
    """``mu_0 .. mu_n``, shape (n + 1, k)."""
    weights: np.ndarray
    """``w_1 .. w_{n+1}``, shape (n + 1, k): row ``j`` is computed from ``mu_0 .. mu_j`` and
    trains ``pi_{j+1}`` (the last row trains nothing: the run stopped there)."""
    margins: np.ndarray
    """``t_1 .. t_{n+1}``, shape (n + 1,), alongside ``weights``; the last is the final margin."""
    policies: tuple[Policy, ...]
    """``pi_0 .. pi_n``."""
    mixture_weights: np.ndarray
    """``lambda``, shape (n + 1,) (:func:`mixture_weights`)."""
    mixture: EpisodeMixture
    """The mixed policy: one ``pi_j`` per episode, drawn with probability ``lambda_j``."""
    best_index: int
    """``j`` of the single policy whose ``mu_j`` is closest to ``mu_E``."""
    reward: TableReward | LinearReward
    """The recovered reward ``w . phi`` with ``w = w_b / ||w_b||_2``, where ``w_b`` trained the
    best single policy (``b = best_index >= 1``; the last ``w`` if ``pi_0`` is the best): the
    reward whose optimal policy came closest to the expert. A :class:`TableReward`
    ``R = phi @ w`` on a tabular MDP, else a :class:`LinearReward` over the observation."""
    converged: bool
    """Whether the final margin reached ``epsilon``."""
    stationary_policy: TabularPolicy | None
    """Tabular MDPs: :func:`stationary_mixture`, one policy with the mixture's ``mu``."""
    learner: LearnerConfig | None
    """Without tabular dynamics: the config of the RL steps' learners (None: no RL step ran)."""
    train_s: float
    """Wall time of the run."""

    @property
    def best_policy(self) -> Policy:
        """``pi_b``, the single policy closest to the expert in feature expectations."""
        return self.policies[self.best_index]

    @property
    def mixture_features(self) -> np.ndarray:
        """``sum_j lambda_j mu_j``: the mixed policy's feature expectations."""
        out: np.ndarray = self.mixture_weights @ self.features
        return out

    @property
    def mixture_distance(self) -> float:
        """``||mu_E - sum_j lambda_j mu_j||_2``."""
        return float(np.linalg.norm(self.expert_features - self.mixture_features))

    @property
    def gains(self) -> np.ndarray:
        """``w_j . (mu_j - mu_E) / ||w_j||`` for ``j = 1 .. n``, shape (n,).

        How far ``pi_j`` beats the expert under the reward it was trained on. An exact RL step
        makes it >= 0 (the expert is among the policies it maximises over); a negative value
        flags an RL step that fell short, the usual reason a margin stalls.
        """
        w = self.weights[: len(self.policies) - 1]
        out: np.ndarray = ((self.features[1:] - self.expert_features) * w).sum(1) / np.linalg.norm(
            w, axis=1
        )
        return out

    @property
    def distances(self) -> np.ndarray:
        """``||mu_j - mu_E||_2`` for each policy, shape (n + 1,)."""
        out: np.ndarray = np.linalg.norm(self.features - self.expert_features, axis=1)
        return out


def apprenticeship(
    env: str | gym.Env[Any, Any] | TabularMDP,
    expert: np.ndarray | Dataset | Sequence[Trajectory],
    config: ApprenticeshipConfig | None = None,
    *,
    learner: Any = None,
    env_kwargs: Mapping[str, Any] | None = None,
    seed: int = 0,
    callback: IterationCallback | None = None,
    progress: bool = True,
) -> ApprenticeshipResult:
    """Run apprenticeship learning (see the module docs) and return its policies and reward.

    Args:
        env: an env id or env, or a :class:`~apprentice.envs.tabular.TabularMDP`. With known
            dynamics (the MDP, or an env exposing one at ``env.unwrapped.mdp``) everything is
            exact; otherwise the observation must be a flat ``Box`` of features.
        expert: ``mu_E`` itself (shape (k,)), or demonstrations (a Dataset or trajectories)
            from which it is estimated by :func:`empirical_feature_expectations`.
        config: the algorithm's settings.
        learner: without tabular dynamics, the RL step's learner: a learner config
            (``PPOConfig(...)``, ``DQNConfig(...)``, ...; a fresh learner per RL step) or a
            function ``seed -> Learner`` returning a fresh, untrained one; None: ``config.learner``
            with its defaults. With tabular dynamics no learner is trained, and giving one is an
            error.
        env_kwargs: keyword arguments of the env made from the id ``env`` (``gymnasium.make``'s:
            the world's settings, ``max_episode_steps``): every env of the run, the tabular MDP
            read, the RL steps' and the rollouts' envs, is made with them. Only with an env id.
        seed: seeds ``pi_0``, every learner and every rollout: the same seed, the same result.
        callback: called after each RL step (see :class:`Iteration`).
        progress: show a progress bar over the iterations on a terminal.
    """
    cfg = config or ApprenticeshipConfig()
    start_time = time.perf_counter()
    kwargs = dict(env_kwargs or {})
    if kwargs and not isinstance(env, str):
        raise UserError(
            f"apprenticeship: env_kwargs ({', '.join(kwargs)}) make the env from its id; got a "
            f"{type(env).__name__}: give the id, or make the env with them"
        )
    mdp = env if isinstance(env, TabularMDP) else _known_mdp(env, kwargs)
    rng = np.random.default_rng(seed)
    problem: _Problem
    if mdp is not None:
        if learner is not None:
            raise UserError(
                "apprenticeship: the world has known dynamics, so every RL step is exact value "
                "iteration and no RL learner is trained; drop the learner (--set learner.FIELD=V)"
            )
        problem = _TabularProblem(mdp, cfg)
    else:
        assert not isinstance(env, TabularMDP)
        problem = _SampledProblem(env, cfg, learner, kwargs)
    try:
        if isinstance(expert, Dataset) or _is_trajectories(expert):
            mu_e = empirical_feature_expectations(expert, problem.discount, problem.phi)
            if isinstance(problem, _TabularProblem):
                problem.horizon = _common_horizon(expert)
        else:
            mu_e = np.asarray(expert, dtype=np.float64)
        if mu_e.shape != (problem.n_features,):
            raise UserError(
                f"apprenticeship: the expert's feature expectations have shape {mu_e.shape}; "
                f"the features have {problem.n_features} entries"
            )
        policies = [problem.initial(int(rng.integers(2**31)))]
        mus = [problem.measure(policies[0], int(rng.integers(2**31)))]
        weights: list[np.ndarray] = []
        margins: list[float] = []
        mu_bar = mus[0]

        def margin() -> tuple[np.ndarray, float]:
            """``w_i`` and ``t_i`` from ``mu_0 .. mu_{i-1}``."""
            nonlocal mu_bar
            if cfg.method == "max-margin":
                return max_margin(mu_e, np.stack(mus))
            if len(mus) > 1:
                mu_bar = projection_step(mu_bar, mus[-1], mu_e)
            return mu_e - mu_bar, float(np.linalg.norm(mu_e - mu_bar))

        stop = False
        with Progress(
            cfg.max_iterations,
            f"apprenticeship ({cfg.method})",
            unit="RL steps",
            disable=not progress,
        ) as bar:
            while True:
                w, t = margin()
                weights.append(w)
                margins.append(t)
                converged = t <= cfg.epsilon
                if converged or stop or len(policies) > cfg.max_iterations:
                    break
                policy = problem.solve(w / np.linalg.norm(w), int(rng.integers(2**31)))
                mu = problem.measure(policy, int(rng.integers(2**31)))
                policies.append(policy)
                mus.append(mu)
                bar.advance()
                info = Iteration(
                    index=len(policies) - 1,
                    margin=t,
                    weights=w,
                    features=mu,
                    distance=float(np.linalg.norm(mu - mu_e)),
                    gain=float(w @ (mu - mu_e) / np.linalg.norm(w)),
                    train_s=time.perf_counter() - start_time,
                )
                stop = callback is not None and callback(info) is False
        features = np.stack(mus)
        lam = mixture_weights(mu_e, features)
        best = int(np.argmin(np.linalg.norm(features - mu_e, axis=1)))
        w_best = weights[best - 1] if best >= 1 else weights[-1]
        norm = float(np.linalg.norm(w_best))
        w_unit = w_best / norm if norm > 0 else w_best
        stationary = None
        if isinstance(problem, _TabularProblem):
            tables = [p for p in policies if isinstance(p, TabularPolicy)]
            stationary = stationary_mixture(problem.mdp, tables, lam, problem.discount)
        return ApprenticeshipResult(
            expert_features=mu_e,
            features=features,
            weights=np.stack(weights),
            margins=np.asarray(margins),
            policies=tuple(policies),
            mixture_weights=lam,
            mixture=EpisodeMixture(policies, lam),
            best_index=best,
            reward=problem.reward(w_unit),
            converged=converged,
            stationary_policy=stationary,
            learner=getattr(problem, "learner", None),
            train_s=time.perf_counter() - start_time,
        )
    finally:
        problem.close()


# -- the two settings: exact (tabular) and sampled ------------------------------------------


class _Problem(Protocol):
    """What the loop needs of a setting: features, pi_0, the RL step, mu, the reward."""

    discount: float
    n_features: int

    def phi(self, obs: np.ndarray) -> np.ndarray:
        """The features of a batch of observations."""
        ...

    def initial(self, seed: int) -> Policy:
        """``pi_0``."""
        ...

    def solve(self, w: np.ndarray, seed: int) -> Policy:
        """The RL step: a policy (near-)optimal for ``R = w . phi``."""
        ...

    def measure(self, policy: Policy, seed: int) -> np.ndarray:
        """``mu(policy)``."""
        ...

    def reward(self, w: np.ndarray) -> TableReward | LinearReward:
        """The reward ``w . phi``, savable."""
        ...

    def close(self) -> None:
        """Release what the setting made."""
        ...


class _TabularProblem:
    """Exact: value iteration for the RL step; ``mu`` over ``horizon`` states, or infinite."""

    def __init__(self, mdp: TabularMDP, cfg: ApprenticeshipConfig) -> None:
        self.mdp = mdp
        self.horizon: int | None = None
        self.discount = mdp.discount if cfg.discount is None else cfg.discount
        self.n_features = mdp.features.shape[1]

    def phi(self, obs: np.ndarray) -> np.ndarray:
        s = np.asarray(obs).astype(np.int64).reshape(-1)
        if (s < 0).any() or (s >= self.mdp.n_states).any():
            raise UserError(
                f"demonstrations: states must be in 0..{self.mdp.n_states - 1} (the MDP's), "
                f"got {s.min()}..{s.max()}"
            )
        out: np.ndarray = self.mdp.features[s]
        return out

    def initial(self, seed: int) -> Policy:
        return TabularPolicy(
            np.full((self.mdp.n_states, self.mdp.n_actions), 1.0 / self.mdp.n_actions)
        )

    def solve(self, w: np.ndarray, seed: int) -> Policy:
        _, Q = value_iteration(self.mdp.transitions, self.mdp.features @ w, self.discount)
        return TabularPolicy(greedy(Q))

    def measure(self, policy: Policy, seed: int) -> np.ndarray:
        assert isinstance(policy, TabularPolicy)
        m = self.mdp
        return feature_expectations(
            m.transitions,
            policy.table,
            m.start,
            m.features,
            horizon=self.horizon,
            discount=self.discount,
        )

    def reward(self, w: np.ndarray) -> TableReward:
        return TableReward(
            self.mdp.features @ w,
            spaces.Discrete(self.mdp.n_actions),
            source=ApprenticeshipConfig.algo,
        )

    def close(self) -> None:
        pass


class _TrainingReward:
    """The RL step's reward: ``w . s``, plus ``gamma w . s'`` when ``s'`` is terminal (module docs)."""

    def __init__(self, w: np.ndarray, discount: float) -> None:
        self.w, self.discount = w, discount

    def __call__(
        self, obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray, terminated: np.ndarray
    ) -> np.ndarray:
        n = len(obs)
        here = np.asarray(obs, dtype=np.float64).reshape(n, -1) @ self.w
        there = np.asarray(next_obs, dtype=np.float64).reshape(n, -1) @ self.w
        out: np.ndarray = (here + self.discount * np.asarray(terminated, bool) * there).astype(
            np.float32
        )
        return out


class _SampledProblem:
    """Sampled: a fresh RL learner per RL step, ``mu`` from seeded rollouts."""

    def __init__(
        self,
        env: str | gym.Env[Any, Any],
        cfg: ApprenticeshipConfig,
        learner: Any,
        env_kwargs: Mapping[str, Any],
    ) -> None:
        self.cfg = cfg
        self.env_kwargs = dict(env_kwargs)
        self.learner: LearnerConfig | None = None
        """The config of the learners the RL steps trained (None until one ran)."""
        self._owned: list[Any] = []
        if isinstance(env, str):
            self.env: gym.Env[Any, Any] = make(env, **self.env_kwargs)
            self._owned.append(self.env)
        elif isinstance(env, gym.Env):
            self.env = env
        else:
            raise UserError(
                f"apprenticeship: env must be an env id, a gymnasium.Env or a TabularMDP, got "
                f"{type(env).__name__}"
            )
        obs_space, act_space = self.env.observation_space, self.env.action_space
        if not _features_observed(obs_space):
            raise UserError(
                f"apprenticeship: without known dynamics the observation is the feature vector "
                f"phi(s), so it must be a flat Box; got {obs_space}"
            )
        self.obs_space, self.act_space = obs_space, act_space
        self.n_features = int(obs_space.shape[0])
        self.make_learner, gamma = _learner_factory(learner, cfg)
        if gamma is not None and cfg.discount is not None and not np.isclose(gamma, cfg.discount):
            raise UserError(
                f"ApprenticeshipConfig.discount ({cfg.discount}) differs from the learner's gamma "
                f"({gamma}); the RL step must optimise the discount of the feature expectations: "
                "make them equal, or leave discount None"
            )
        discount = cfg.discount if cfg.discount is not None else gamma
        if discount is None:
            raise UserError(
                "apprenticeship: the learner has no gamma; set ApprenticeshipConfig.discount"
            )
        self.discount = float(discount)
        self.vec: VectorEnv | None = None
        self.env_id = env if isinstance(env, str) else None

    def _vector_env(self, n_envs: int) -> VectorEnv:
        if self.vec is None:
            if self.env_id is not None:
                self.vec = make_vec(self.env_id, n_envs, **self.env_kwargs)
            else:
                single = self.env
                self.vec = gym.vector.SyncVectorEnv([lambda: single])
            self._owned.append(self.vec)
        return self.vec

    def phi(self, obs: np.ndarray) -> np.ndarray:
        return _observation_features(obs)

    def initial(self, seed: int) -> Policy:
        return RandomPolicy(self.obs_space, self.act_space, seed=seed)

    def solve(self, w: np.ndarray, seed: int) -> Policy:
        learner = self.make_learner(seed)
        gamma = learner.config.gamma
        if not np.isclose(gamma, self.discount):
            raise UserError(
                f"apprenticeship: the learner's gamma ({gamma}) differs from the discount of the "
                f"feature expectations ({self.discount}); make them equal"
            )
        self.learner = learner.config
        vec = self._vector_env(learner.config.n_envs)
        return learner.learn(
            vec,
            self.cfg.rl_steps,
            reward_fn=_TrainingReward(w, self.discount),
            progress=False,
        )

    def measure(self, policy: Policy, seed: int) -> np.ndarray:
        trajs = collect(
            policy,
            self.env,
            n_episodes=self.cfg.mc_episodes,
            seed=seed,
            deterministic=self.cfg.deterministic,
        )
        return empirical_feature_expectations(trajs, self.discount)

    def reward(self, w: np.ndarray) -> LinearReward:
        return LinearReward(w, self.obs_space, self.act_space, source=ApprenticeshipConfig.algo)

    def close(self) -> None:
        for thing in self._owned:
            thing.close()


def rl_learner(
    config: ApprenticeshipConfig,
    seed: int,
    observation_space: gym.Space[Any] | None = None,
    action_space: gym.Space[Any] | None = None,
) -> Learner | None:
    """The RL step's learner: ``config.learner`` with its defaults, ``gamma = discount`` if set.

    Its registration's ``learner``: ``apprentice train`` builds it and sets its fields from
    ``--set learner.FIELD=VALUE``; every RL step then trains a fresh learner of its config. None
    for observations that are not a flat ``Box``: a grid world's states, planned exactly (see
    the module docs; the sampled path takes only features as observations).
    """
    if observation_space is not None and not _features_observed(observation_space):
        return None
    return registry.learner(config.learner)(_default_learner_config(config), seed=seed)


def _default_learner_config(config: ApprenticeshipConfig) -> Any:
    """``config.learner``'s defaults, ``gamma = discount`` if set: the RL steps' config."""
    learner_config: Any = registry.learner(config.learner).config_class()
    if config.discount is not None:
        learner_config = dataclasses.replace(learner_config, gamma=config.discount)
    return learner_config


def _learner_factory(
    learner: Any, cfg: ApprenticeshipConfig
) -> tuple[Callable[[int], Learner], float | None]:
    """``seed -> fresh Learner`` and the learner's ``gamma`` when known up front."""
    if learner is None:
        learner = _default_learner_config(cfg)
    if isinstance(learner, Learner):
        raise UserError(
            "apprenticeship: every RL step trains a fresh learner; pass its config, or a "
            "function seed -> Learner, instead of a Learner"
        )
    if callable(learner) and not dataclasses.is_dataclass(learner):
        probe = learner(0)  # an untrained learner: only its config is read
        if not isinstance(probe, Learner):
            raise UserError(
                f"apprenticeship: the learner function returned a {type(probe).__name__}, not a "
                "Learner"
            )
        return learner, probe.config.gamma
    matches = [
        registry.learner(a.name)
        for a in registry.algorithms("learner")
        if type(learner) is a.config
    ]
    if not matches:
        raise UserError(
            f"apprenticeship: learner must be a learner config (PPOConfig, DQNConfig, ...) or a "
            f"function seed -> Learner, got {type(learner).__name__}"
        )
    cls, config = matches[0], learner
    return (lambda seed: cls(config, seed=seed)), config.gamma


def _known_mdp(env: Any, env_kwargs: Mapping[str, Any]) -> TabularMDP | None:
    if isinstance(env, str):
        with make(env, **env_kwargs) as copy:
            return _known_mdp(copy, {})
    mdp = getattr(getattr(env, "unwrapped", env), "mdp", None)
    return mdp if isinstance(mdp, TabularMDP) else None


def _common_horizon(expert: Dataset | Sequence[Trajectory]) -> int | None:
    """``T + 1`` states when every demonstration was cut at the same ``T`` steps, else None."""
    trajs = list(getattr(expert, "trajectories", expert))
    lengths = {len(t.actions) for t in trajs}
    if len(lengths) == 1 and all(t.truncated and not t.terminated for t in trajs):
        return lengths.pop() + 1
    return None


def _is_trajectories(value: Any) -> TypeGuard[Sequence[Trajectory]]:
    return isinstance(value, list | tuple) and bool(value) and isinstance(value[0], Trajectory)


def _features_observed(space: gym.Space[Any]) -> TypeGuard[spaces.Box]:
    """The sampled path's observations: a flat ``Box``, the feature vector itself."""
    return isinstance(space, spaces.Box) and len(space.shape) == 1


def _observation_features(obs: np.ndarray) -> np.ndarray:
    obs = np.asarray(obs, dtype=np.float64)
    out: np.ndarray = obs.reshape(len(obs), -1)
    return out


def _apply(features: Features | None, obs: np.ndarray, where: str) -> np.ndarray:
    phi = _observation_features(obs) if features is None else np.asarray(features(obs), float)
    if phi.ndim != 2 or len(phi) != len(obs):
        raise UserError(
            f"{where}: the features of {len(obs)} observations have shape {phi.shape}; "
            f"expected ({len(obs)}, k)"
        )
    if not np.isfinite(phi).all():
        raise UserError(f"{where}: the features are not all finite")
    return phi


def _check_features(expert: np.ndarray, mus: np.ndarray) -> None:
    if expert.ndim != 1 or mus.ndim != 2 or mus.shape[1] != len(expert):
        raise UserError(
            f"feature expectations: expected mu_E of shape (k,) and mu_j of shape (n, k), got "
            f"{expert.shape} and {mus.shape}"
        )
    if not (np.isfinite(expert).all() and np.isfinite(mus).all()):
        raise UserError("feature expectations: not all finite")


def _cvxpy() -> Any:
    try:
        import cvxpy
    except ImportError as exc:  # pragma: no cover - the `irl` extra
        raise UserError(
            "apprenticeship learning needs cvxpy for its max-margin and mixture programs: "
            "pip install 'apprentice[irl]'"
        ) from exc
    return cvxpy


def _solve(problem: Any, what: str) -> None:
    cp = _cvxpy()
    try:
        problem.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        raise UserError(f"{what}: the solver failed ({exc})") from exc
    if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
        raise UserError(f"{what}: the program is {problem.status}")


__all__ = [
    "METHODS",
    "ApprenticeshipConfig",
    "ApprenticeshipResult",
    "EpisodeMixture",
    "Iteration",
    "IterationCallback",
    "apprenticeship",
    "empirical_feature_expectations",
    "max_margin",
    "mixture_weights",
    "projection_step",
    "rl_learner",
    "stationary_mixture",
]


def train(config: ApprenticeshipConfig, task: Task) -> Trained:
    """The run contract's ``make``: apprenticeship learning in the task's env.

    On a tabular world the policy saved is the stationary policy with the mixture's feature
    expectations (exact); elsewhere the mixture picks a policy per episode, which no saved
    policy does, so the single policy closest to the expert is saved.

    Every env is made with ``task.env_kwargs``. The RL steps train fresh learners of
    ``task.learner``'s config (the run's :func:`rl_learner` with ``--set learner.*``); a world
    with known dynamics trains none, and refuses a learner whose settings were changed.
    """
    given = None if task.learner is None else task.learner.config
    if given == _default_learner_config(config):
        given = None  # the defaults: what apprenticeship builds when given none
    res = apprenticeship(
        task.env_id,
        task.demonstrations(),
        config,
        learner=given,
        env_kwargs=task.env_kwargs,
        seed=task.seed,
        progress=task.progress,
    )
    stationary = res.stationary_policy is not None
    figures: dict[str, Any] = {
        "iterations": len(res.margins) - 1,
        "converged": bool(res.converged),
        "margins": [float(t) for t in res.margins],
        "final_margin": float(res.margins[-1]),
        "gains": [float(g) for g in res.gains],
        "mixture_weights": [float(x) for x in res.mixture_weights],
        "mixture_distance": float(res.mixture_distance),
        "best_index": int(res.best_index),
        "best_distance": float(res.distances[res.best_index]),
        "saved_policy": "stationary mixture" if stationary else "best",
    }
    if res.learner is not None:
        figures["learner"] = {"algo": res.learner.algo, **dataclasses.asdict(res.learner)}
    return Trained(
        policy=res.stationary_policy if res.stationary_policy is not None else res.best_policy,
        reward=res.reward,
        env_steps=0 if stationary else figures["iterations"] * config.rl_steps,  # the RL steps'
        figures=figures,
        headline=f"{figures['iterations']} iterations, margin {res.margins[-1]:.4f}, "
        f"||mu - mu_E|| {res.mixture_distance:.4f}",
        curve=Curve(values=figures["margins"], ylabel="margin t(i)"),
        reward_map=getattr(res.reward, "table", None),
    )


register(
    ApprenticeshipConfig,
    make=train,
    summary="Apprenticeship learning (Abbeel & Ng 2004): match the demonstrations' feature "
    "expectations (projection or --set method=max-margin); exact on grid worlds, with an RL "
    "learner elsewhere (the features are the observation, as apprentice/SensorCar-v0's; "
    "--set learner.FIELD=V sets it, rl_steps its env steps per RL step).",
    learner=rl_learner,
    example=Example(
        env="apprentice/GridWorld-v0",
        expert="scripted:gridworld",
        demos=4,
        steps=None,
        settings=("max_iterations=3",),
    ),
)
