"""Exact planning on a known MDP, and the tabular policy it produces.

Value iteration, soft value iteration, policy evaluation, state-visitation frequencies and
feature expectations.

All functions take the transition tensor ``P[s, a, s']`` and a reward ``R`` of shape ``(S,)``
(a state reward, paid for the state a step starts in) or ``(S, A)``. The backups are::

    Q(s, a) = R(s, a) + gamma * sum_s' P[s, a, s'] V(s')
    V(s)    = max_a Q(s, a)                                   value iteration
    V(s)    = tau * log sum_a exp(Q(s, a) / tau)              soft value iteration
    pi(a|s) = exp((Q(s, a) - V(s)) / tau)                     its (maximum-entropy) policy

Soft value iteration uses a log-sum-exp shifted by the maximum, so it neither overflows nor
loses the small terms; with ``tau -> 0`` it becomes value iteration. Over a finite ``horizon``
it runs ``horizon`` backups from ``V = 0`` and returns a policy per time step, as Ziebart's
MaxEnt IRL needs; without one it iterates the discounted backup to its fixed point.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from scipy import sparse
from scipy.sparse import linalg as splinalg

from apprentice.errors import UserError
from apprentice.nn.policy import Policy, check_batch, register_kind


class Dynamics:
    """``P[s, a, s']`` kept as a sparse ``(S * A, S)`` matrix: what every function here runs on.

    Grid worlds have a handful of successors per state, so a backup ``P @ V`` and a forward
    step ``d_t -> d_t+1`` cost ``O(S * A)`` instead of the dense ``O(S^2 * A)``. Build it once
    and pass it instead of the array when planning repeatedly on one MDP (IRL does).
    """

    S: int
    """Number of states."""
    A: int
    """Number of actions."""
    flat: sparse.csr_array
    """``P`` reshaped to (S * A, S), row ``s * A + a``."""

    def __init__(self, P: np.ndarray | Dynamics) -> None:
        if isinstance(P, Dynamics):
            self.S, self.A, self.flat = P.S, P.A, P.flat
            return
        P = np.asarray(P, dtype=np.float64)
        if P.ndim != 3 or P.shape[0] != P.shape[2]:
            raise UserError(f"transitions must have shape (S, A, S), got {P.shape}")
        self.S, self.A = int(P.shape[0]), int(P.shape[1])
        self.flat = sparse.csr_array(P.reshape(self.S * self.A, self.S))

    def expect(self, V: np.ndarray) -> np.ndarray:
        """``sum_s' P[s, a, s'] V(s')``, shape (S, A)."""
        out: np.ndarray = (self.flat @ V).reshape(self.S, self.A)
        return out

    def push(self, weights: np.ndarray) -> np.ndarray:
        """``sum_s,a weights[s, a] P[s, a, s']``, shape (S,): one step of a state distribution."""
        out: np.ndarray = self.flat.T @ weights.reshape(-1)
        return out

    def under(self, policy: np.ndarray) -> sparse.csr_array:
        """``P_pi[s, s'] = sum_a pi(a|s) P[s, a, s']`` of a stationary (S, A) policy."""
        rows = np.repeat(np.arange(self.S), self.A)
        mix = sparse.csr_array(
            (policy.reshape(-1), (rows, np.arange(self.S * self.A))),
            shape=(self.S, self.S * self.A),
        )
        out: sparse.csr_array = mix @ self.flat
        return out


def _reward(P: Dynamics, R: np.ndarray) -> np.ndarray:
    R = np.asarray(R, dtype=np.float64)
    if R.shape == (P.S,):
        return np.broadcast_to(R[:, None], (P.S, P.A))
    if R.shape == (P.S, P.A):
        return R
    raise UserError(f"reward must have shape ({P.S},) or ({P.S}, {P.A}), got {R.shape}")


def _logsumexp(Q: np.ndarray, tau: float) -> np.ndarray:
    top = Q.max(axis=-1)
    out: np.ndarray = top + tau * np.log(np.exp((Q - top[..., None]) / tau).sum(axis=-1))
    return out


def value_iteration(
    P: np.ndarray | Dynamics,
    R: np.ndarray,
    discount: float,
    *,
    tol: float = 1e-10,
    max_iter: int = 100_000,
) -> tuple[np.ndarray, np.ndarray]:
    """Optimal ``(V, Q)`` of the discounted MDP, to ``max |V_k+1 - V_k| <= tol``."""
    dyn, Rsa = _check(P, R, discount)
    V = np.zeros(dyn.S)
    for _ in range(max_iter):
        Q = Rsa + discount * dyn.expect(V)
        new = Q.max(axis=1)
        if np.abs(new - V).max() <= tol:
            return new, Q
        V = new
    raise UserError(
        f"value iteration did not converge in {max_iter} iterations (discount {discount})"
    )


@dataclass(frozen=True)
class SoftPlan:
    """What :func:`soft_value_iteration` returns."""

    V: np.ndarray
    """Soft values: (S,) discounted, or (horizon, S) with ``V[t]`` the value with ``horizon - t``
    steps to go."""
    Q: np.ndarray
    """Soft action values, (S, A) or (horizon, S, A)."""
    policy: np.ndarray
    """``pi(a|s)``, (S, A) stationary or (horizon, S, A), one per time step."""


def soft_value_iteration(
    P: np.ndarray | Dynamics,
    R: np.ndarray,
    discount: float = 1.0,
    *,
    horizon: int | None = None,
    temperature: float = 1.0,
    tol: float = 1e-10,
    max_iter: int = 100_000,
) -> SoftPlan:
    """The maximum-entropy (soft) optimal values and policy (see the module docs).

    Args:
        P: transitions ``P[s, a, s']`` (or their :class:`Dynamics`).
        R: reward (S,) or (S, A).
        discount: ``gamma``; may be 1 with a ``horizon``.
        horizon: finite horizon (time-dependent policy); None: the discounted fixed point.
        temperature: ``tau`` > 0.
        tol: discounted: stop when no value moves by more than this.
        max_iter: discounted: give up (an error) after this many backups.
    """
    if temperature <= 0:
        raise UserError(f"temperature must be positive, got {temperature}")
    if horizon is None:
        dyn, Rsa = _check(P, R, discount)
        V = np.zeros(dyn.S)
        for _ in range(max_iter):
            Q = Rsa + discount * dyn.expect(V)
            new = _logsumexp(Q, temperature)
            if np.abs(new - V).max() <= tol:
                return SoftPlan(new, Q, np.exp((Q - new[:, None]) / temperature))
            V = new
        raise UserError(f"soft value iteration did not converge in {max_iter} iterations")
    if not (isinstance(horizon, int) and horizon >= 1):
        raise UserError(f"horizon must be a positive integer, got {horizon!r}")
    dyn, Rsa = _check(P, R, discount, finite=True)
    Vs, Qs = np.zeros((horizon, dyn.S)), np.zeros((horizon, dyn.S, dyn.A))
    V = np.zeros(dyn.S)
    for t in reversed(range(horizon)):
        Qs[t] = Rsa + discount * dyn.expect(V)
        Vs[t] = V = _logsumexp(Qs[t], temperature)
    return SoftPlan(Vs, Qs, np.exp((Qs - Vs[..., None]) / temperature))


def policy_evaluation(
    P: np.ndarray | Dynamics, R: np.ndarray, policy: np.ndarray, discount: float
) -> np.ndarray:
    """``V^pi`` of a stationary ``policy`` (S, A), exactly: solves ``(I - gamma P_pi) V = R_pi``."""
    dyn, Rsa = _check(P, R, discount)
    pi = _policy(policy, dyn)
    if pi.ndim != 2:
        raise UserError("policy_evaluation takes a stationary policy of shape (S, A)")
    system = sparse.identity(dyn.S, format="csc") - discount * dyn.under(pi).tocsc()
    V: np.ndarray = splinalg.spsolve(system, (pi * Rsa).sum(axis=1))
    return V


def state_visitation(
    P: np.ndarray | Dynamics,
    policy: np.ndarray,
    start: np.ndarray,
    *,
    horizon: int | None = None,
    discount: float | None = None,
) -> np.ndarray:
    """Expected state-visitation frequencies ``D(s)`` of ``policy`` from ``start``.

    With ``horizon`` T: ``D = sum_{t<T} d_t`` where ``d_0 = start`` and
    ``d_t+1(s') = sum_s,a d_t(s) pi_t(a|s) P[s, a, s']`` (so ``D`` sums to T; ``policy`` may be
    (T, S, A)). With ``discount`` instead: ``D = sum_t gamma^t d_t``, solved exactly (it sums to
    ``1 / (1 - gamma)``). With both: ``D = sum_{t<T} gamma^t d_t``.
    """
    dyn = Dynamics(P)
    pi = _policy(policy, dyn)
    d = np.asarray(start, dtype=np.float64)
    if d.shape != (dyn.S,):
        raise UserError(f"start must have shape ({dyn.S},), got {d.shape}")
    if horizon is None and discount is None:
        raise UserError("state_visitation: give a horizon, a discount or both")
    if discount is not None and horizon is None:
        if not 0 <= discount < 1 or pi.ndim != 2:
            raise UserError("discounted visitation needs 0 <= discount < 1 and a (S, A) policy")
        system = sparse.identity(dyn.S, format="csc") - discount * dyn.under(pi).T.tocsc()
        out: np.ndarray = splinalg.spsolve(system, d)
        return out
    assert horizon is not None
    if not (isinstance(horizon, int) and horizon >= 1):
        raise UserError(f"horizon must be a positive integer, got {horizon!r}")
    if pi.ndim == 3 and pi.shape[0] < horizon:
        raise UserError(f"the policy has {pi.shape[0]} time steps, the horizon is {horizon}")
    gamma = 1.0 if discount is None else discount
    total = np.zeros_like(d)
    for t in range(horizon):
        total += gamma**t * d
        if t + 1 < horizon:
            d = dyn.push(d[:, None] * (pi[t] if pi.ndim == 3 else pi))
    return total


def feature_expectations(
    P: np.ndarray | Dynamics,
    policy: np.ndarray,
    start: np.ndarray,
    features: np.ndarray,
    *,
    horizon: int | None = None,
    discount: float | None = None,
) -> np.ndarray:
    """``mu = sum_s D(s) phi(s)`` for the visitation ``D`` of :func:`state_visitation`."""
    D = state_visitation(P, policy, start, horizon=horizon, discount=discount)
    out: np.ndarray = D @ np.asarray(features, dtype=np.float64)
    return out


def greedy(Q: np.ndarray) -> np.ndarray:
    """The deterministic policy (one-hot rows, shape of ``Q``) taking the first best action."""
    pi = np.zeros_like(Q, dtype=np.float64)
    np.put_along_axis(pi, Q.argmax(axis=-1)[..., None], 1.0, axis=-1)
    return pi


def optimal_actions(Q: np.ndarray, *, atol: float = 1e-6) -> np.ndarray:
    """Boolean mask (S, A) of the actions within ``atol`` (relative to the value scale) of the best."""
    top = Q.max(axis=-1, keepdims=True)
    scale = max(float(np.abs(Q).max()), 1.0)
    mask: np.ndarray = top - atol * scale <= Q
    return mask


def expert_agreement(mdp: Any, policy: Policy) -> float:
    """Share of states where ``policy``'s action is one the MDP's true reward makes optimal."""
    _, Q = value_iteration(mdp.transitions, mdp.reward, mdp.discount)
    best = optimal_actions(Q)
    chosen = policy.act(np.arange(mdp.n_states), deterministic=True)
    return float(best[np.arange(mdp.n_states), chosen].mean())


def _check(
    P: np.ndarray | Dynamics, R: np.ndarray, discount: float, *, finite: bool = False
) -> tuple[Dynamics, np.ndarray]:
    dyn = Dynamics(P)
    if finite and not 0.0 <= discount <= 1.0:
        raise UserError(f"discount must be in [0, 1], got {discount}")
    if not finite and not 0.0 <= discount < 1.0:
        raise UserError(f"discount must be in [0, 1) without a horizon, got {discount}")
    return dyn, _reward(dyn, R)


def _policy(policy: np.ndarray, dyn: Dynamics) -> np.ndarray:
    pi = np.asarray(policy, dtype=np.float64)
    shape = (dyn.S, dyn.A)
    if pi.shape[-2:] != shape or pi.ndim not in (2, 3):
        raise UserError(f"policy must have shape {shape} or (T, *{shape}), got {pi.shape}")
    return pi


class TabularPolicy(Policy):
    """A table ``pi[s, a]`` over a ``Discrete`` observation and action space.

    ``act(deterministic=True)`` takes the most probable action; otherwise actions are sampled
    with the policy's own generator (:meth:`seed`). Saves as ``kind="tabular"``.
    """

    kind = "tabular"

    def __init__(self, table: np.ndarray, *, seed: int | None = None) -> None:
        table = np.asarray(table, dtype=np.float64)
        if table.ndim != 2 or (table < 0).any() or not np.allclose(table.sum(1), 1.0, atol=1e-6):
            raise UserError("TabularPolicy: the table must be (S, A) rows of probabilities")
        super().__init__(spaces.Discrete(table.shape[0]), spaces.Discrete(table.shape[1]))
        self.table = table / table.sum(axis=1, keepdims=True)
        self._cdf = np.cumsum(self.table, axis=1)
        self._rng = np.random.default_rng(seed)

    def seed(self, seed: int | None) -> None:
        """Reseed the sampling of actions."""
        self._rng = np.random.default_rng(seed)

    def act(self, obs: np.ndarray, *, deterministic: bool = False) -> np.ndarray:
        """Actions for a batch of state indices."""
        obs = np.asarray(obs)
        check_batch(obs, self.observation_space)
        s = obs.astype(np.int64)
        if (s < 0).any() or (s >= self.table.shape[0]).any():
            raise UserError(f"act: states must be in 0..{self.table.shape[0] - 1}")
        if deterministic:
            best: np.ndarray = self.table[s].argmax(axis=1).astype(np.int64)
            return best
        u = self._rng.random(len(s))[:, None]
        a: np.ndarray = (self._cdf[s] < u * self._cdf[s, -1:]).sum(axis=1)
        out: np.ndarray = np.minimum(a, self.table.shape[1] - 1).astype(np.int64)
        return out

    def tensors(self) -> dict[str, Any]:
        """The table, as ``table``."""
        return {"table": torch.from_numpy(self.table.copy())}


def _load(
    config: Any, tensors: Any, obs_space: gym.Space[Any], act_space: gym.Space[Any]
) -> TabularPolicy:
    table = tensors["table"].numpy()
    if not (
        isinstance(obs_space, spaces.Discrete)
        and isinstance(act_space, spaces.Discrete)
        and table.shape == (obs_space.n, act_space.n)
    ):
        raise ValueError(f"a {table.shape} table does not fit {obs_space} -> {act_space}")
    return TabularPolicy(table)


register_kind("tabular", _load)


def optimal_policy(
    mdp: Any, reward: np.ndarray | None = None, *, dynamics: Dynamics | None = None
) -> TabularPolicy:
    """The deterministic optimal policy of a :class:`~apprentice.envs.tabular.TabularMDP`.

    Plans with value iteration under ``reward`` (default: the MDP's true reward); ties go to
    the first best action. ``dynamics``: the MDP's :class:`Dynamics`, when already built.
    """
    R = mdp.reward if reward is None else reward
    if R is None:
        raise UserError("optimal_policy: the MDP has no reward; pass one")
    _, Q = value_iteration(dynamics or mdp.transitions, R, mdp.discount)
    return TabularPolicy(greedy(Q))
