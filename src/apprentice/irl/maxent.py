"""Maximum-entropy IRL on a known MDP: linear (Ziebart et al. 2008) and deep (Wulfmeier et al. 2015).

The demonstrations are paths ``zeta`` of length ``T``; MaxEnt IRL models them as
``p(zeta) ∝ exp(sum_t r_theta(s_t))`` under the dynamics and maximises their log-likelihood.
Its gradient with respect to the reward of each state is the difference of two visitation
frequencies::

    dL/dr(s) = D_E(s) - D_theta(s)

``D_E`` counts the demonstrated visits per path (``sum_t`` of the states actions were taken in,
divided by the number of paths); ``D_theta`` is the expected count under the maximum-entropy
policy of ``r_theta``, found exactly in two passes:

1. backward: finite-horizon soft value iteration (:func:`~apprentice.rl.planning.
   soft_value_iteration`, a log-sum-exp backup, never a hard max) gives ``pi_t(a|s)``;
2. forward: ``d_0`` = the demonstrations' start states, ``d_t+1 = d_t pi_t P``, and
   ``D_theta = sum_t w_t d_t`` with ``w_t`` the fraction of paths still running at ``t``
   (exact when the paths have one length, as rollouts of a time-limited env do).

The reward ``r_theta(s)`` is ``theta . phi(s)`` (:class:`MaxEntConfig`) or an MLP of the
state's features, coordinates or one-hot index (:class:`DeepMaxEntConfig`); both are trained
with Adam on ``-sum_s (D_E - D_theta)(s) r_theta(s)`` (the negative log-likelihood's gradient),
plus an L2 penalty. The result is a reward table over all states (:class:`~apprentice.rewards.
state.TableReward`) and the policy optimal under it.

When the MDP's true reward is known, every iteration reports the **expected value difference**
(:func:`expected_value_difference`): how much value the policy optimal under the learned reward
loses, under the true reward, against the true optimum.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
import torch
from gymnasium import spaces

from apprentice.config import check_fields
from apprentice.data.types import Trajectory
from apprentice.envs.tabular import TabularMDP, mdp_of
from apprentice.errors import UserError
from apprentice.nn.networks import ACTIVATIONS, mlp
from apprentice.progress import Progress
from apprentice.registry import Curve, Example, Kind, Task, Trained, register
from apprentice.rewards.state import TableReward
from apprentice.rl.planning import (
    Dynamics,
    TabularPolicy,
    expert_agreement,
    greedy,
    policy_evaluation,
    soft_value_iteration,
    value_iteration,
)


@dataclass(frozen=True, kw_only=True)
class MaxEntConfig:
    """Linear MaxEnt IRL: ``r(s) = theta . phi(s)`` over the MDP's features."""

    algo: ClassVar[str] = "maxent"
    kind: ClassVar[Kind] = "reward"

    iterations: int = 200
    """Gradient steps (each one backward and one forward pass)."""
    learning_rate: float = 0.05
    """Adam's step size."""
    l2: float = 0.0
    """Weight of ``||theta||^2`` (of all weights, for deep MaxEnt) in the loss."""
    discount: float | None = None
    """Discount of the backward pass; None: the MDP's (the demonstrator's). 1 is Ziebart's
    undiscounted finite-horizon model."""
    evd_every: int = 10
    """With a known true reward, report the EVD every this many iterations (and after the
    last); 0: only after the last. Each costs two value iterations."""

    def __post_init__(self) -> None:
        check_fields(
            self, positive=("iterations", "learning_rate"), nonnegative=("l2", "evd_every")
        )
        if self.discount is not None and not 0.0 < self.discount <= 1.0:
            raise UserError(
                f"{type(self).__name__}.discount must be in (0, 1], got {self.discount}"
            )


@dataclass(frozen=True, kw_only=True)
class DeepMaxEntConfig(MaxEntConfig):
    """Deep MaxEnt IRL: ``r(s)`` an MLP of the state's ``inputs``."""

    algo: ClassVar[str] = "deep-maxent"

    iterations: int = 500
    """Gradient steps (each one backward and one forward pass)."""
    learning_rate: float = 0.003
    """Adam's step size. 0.003 for 500 steps: on the 32x32 object world with 64
    demonstrations, 0.01 for 200 steps overfit one world of five (EVD 9% of the optimal value
    after 100 steps, 26% after 200; layout seed 1, a throwaway probe)."""
    l2: float = 1e-4
    """Weight of the squared weights of the network in the loss."""
    hidden_sizes: tuple[int, ...] = (32, 32)
    """Widths of the hidden layers."""
    activation: str = "relu"
    """Hidden activation."""
    inputs: str = "features"
    """What the network reads: ``features`` (the MDP's ``phi``), ``coords`` (row and column of a
    grid MDP, scaled to [0, 1]) or ``onehot`` (the state's index)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.inputs not in ("features", "coords", "onehot"):
            raise UserError(
                f"DeepMaxEntConfig.inputs must be features, coords or onehot, got {self.inputs!r}"
            )
        if self.activation not in ACTIVATIONS:
            raise UserError(
                f"DeepMaxEntConfig.activation must be one of {sorted(ACTIVATIONS)}, "
                f"got {self.activation!r}"
            )
        if not self.hidden_sizes or min(self.hidden_sizes) < 1:
            raise UserError("DeepMaxEntConfig.hidden_sizes: give one or more positive widths")


@dataclass(frozen=True)
class MaxEntResult:
    """What :func:`maxent_irl` returns."""

    reward: TableReward
    """The learned reward of every state (saves and loads; a RewardFn for any learner)."""
    policy: TabularPolicy
    """The deterministic policy optimal (value iteration, the MDP's discount) under it."""
    history: list[dict[str, float]] = field(default_factory=list)
    """Per iteration: ``loss`` (negative log-likelihood up to a constant), ``grad_norm``
    (``||D_E - D_theta||_1``) and, with a known true reward, ``evd``."""
    train_s: float = 0.0
    """Wall time."""


Callback = Callable[[int, dict[str, float]], bool | None]
"""Called after each iteration with its index and figures; returning False stops the run."""


def demo_states(
    trajectories: Sequence[Trajectory], n_states: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(D_E, start, weights)`` of tabular demonstrations (see the module docs).

    ``D_E`` is the mean count of visits per path, ``start`` the distribution of first states,
    ``weights[t]`` the fraction of paths with a step ``t``.
    """
    if not trajectories:
        raise UserError("MaxEnt IRL: no demonstrations")
    lengths = np.array([len(t.actions) for t in trajectories])
    if lengths.min() < 1:
        raise UserError("MaxEnt IRL: a demonstration has no steps")
    visits = np.zeros(n_states)
    start = np.zeros(n_states)
    for i, t in enumerate(trajectories):
        s = np.asarray(t.obs).astype(np.int64).reshape(-1)
        if (s < 0).any() or (s >= n_states).any():
            raise UserError(
                f"MaxEnt IRL: demonstration {i} visits states outside 0..{n_states - 1}; "
                "record it in the same world (its observations are state indices)"
            )
        np.add.at(visits, s[: lengths[i]], 1.0)
        start[s[0]] += 1.0
    n = len(trajectories)
    weights = (lengths[None, :] > np.arange(lengths.max())[:, None]).mean(axis=1)
    return visits / n, start / n, weights


def expected_visits(
    P: np.ndarray | Dynamics,
    reward: np.ndarray,
    start: np.ndarray,
    weights: np.ndarray,
    discount: float,
) -> np.ndarray:
    """``D_theta``: backward soft value iteration over ``len(weights)`` steps, then forward."""
    dyn = Dynamics(P)
    plan = soft_value_iteration(dyn, reward, discount, horizon=len(weights))
    d, total = start.copy(), np.zeros_like(start)
    for t, w in enumerate(weights):
        total += w * d
        if t + 1 < len(weights):
            d = dyn.push(d[:, None] * plan.policy[t])
    return total


def expected_value_difference(
    mdp: TabularMDP,
    reward: np.ndarray,
    *,
    optimum: float | None = None,
    dynamics: Dynamics | None = None,
) -> float:
    """``E_s0[V*(s0) - V^pi(s0)]`` under the true reward, ``pi`` optimal for ``reward``.

    Both values use the MDP's discount and start distribution; ``pi`` takes the first best
    action, as :func:`~apprentice.rl.planning.optimal_policy` does. ``optimum`` (
    :func:`optimal_value`) and ``dynamics`` save recomputing them.
    """
    if mdp.reward is None:
        raise UserError("expected_value_difference: the MDP's true reward is unknown")
    dyn = dynamics or Dynamics(mdp.transitions)
    if optimum is None:
        optimum = optimal_value(mdp, dynamics=dyn)
    _, Q = value_iteration(dyn, reward, mdp.discount)
    V_pi = policy_evaluation(dyn, mdp.reward, greedy(Q), mdp.discount)
    return optimum - float(mdp.start @ V_pi)


def optimal_value(mdp: TabularMDP, *, dynamics: Dynamics | None = None) -> float:
    """``E_s0[V*(s0)]`` under the true reward (what a relative EVD is divided by)."""
    if mdp.reward is None:
        raise UserError("optimal_value: the MDP's true reward is unknown")
    V, _ = value_iteration(dynamics or mdp.transitions, mdp.reward, mdp.discount)
    return float(mdp.start @ V)


def _inputs(mdp: TabularMDP, config: MaxEntConfig) -> np.ndarray:
    which = config.inputs if isinstance(config, DeepMaxEntConfig) else "features"
    if which == "features":
        return mdp.features
    if which == "onehot":
        return np.eye(mdp.n_states)
    if mdp.grid_shape is None:
        raise UserError("DeepMaxEntConfig.inputs='coords' needs a grid MDP")
    rows, cols = np.divmod(np.arange(mdp.n_states), mdp.grid_shape[1])
    return np.stack([rows / max(mdp.grid_shape[0] - 1, 1), cols / max(mdp.grid_shape[1] - 1, 1)], 1)


def _model(config: MaxEntConfig, in_dim: int) -> torch.nn.Module:
    if isinstance(config, DeepMaxEntConfig):
        return mlp(in_dim, 1, config.hidden_sizes, config.activation)
    linear = torch.nn.Linear(in_dim, 1, bias=False)
    torch.nn.init.zeros_(linear.weight)
    return linear


def maxent_irl(
    mdp: TabularMDP,
    demos: Any,
    config: MaxEntConfig | None = None,
    *,
    seed: int = 0,
    callback: Callback | None = None,
    progress: bool = True,
) -> MaxEntResult:
    """Learn a state reward from ``demos`` on ``mdp`` (see the module docs).

    Args:
        mdp: the known world (``env.unwrapped.mdp`` of a tabular env).
        demos: a :class:`~apprentice.data.Dataset` or a sequence of trajectories whose
            observations are the MDP's state indices.
        config: :class:`MaxEntConfig` (linear, the default) or :class:`DeepMaxEntConfig`.
        seed: seeds the network's initial weights (deep MaxEnt).
        callback: see :data:`Callback`.
        progress: show a progress bar.
    """
    config = config if config is not None else MaxEntConfig()
    if not isinstance(config, MaxEntConfig):
        raise UserError(
            f"maxent_irl takes a MaxEntConfig or DeepMaxEntConfig, not {type(config).__name__}"
        )
    trajectories = list(getattr(demos, "trajectories", demos))
    D_E, start, weights = demo_states(trajectories, mdp.n_states)
    X = torch.as_tensor(_inputs(mdp, config), dtype=torch.float32)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        model = _model(config, X.shape[1])
    optimizer = torch.optim.Adam(model.parameters(), lr=config.learning_rate)
    D_E_t = torch.as_tensor(D_E, dtype=torch.float32)
    history: list[dict[str, float]] = []
    dyn = Dynamics(mdp.transitions)
    discount = mdp.discount if config.discount is None else config.discount
    optimum = optimal_value(mdp, dynamics=dyn) if mdp.reward is not None else None
    begin = time.perf_counter()
    name = "deep MaxEnt IRL" if isinstance(config, DeepMaxEntConfig) else "MaxEnt IRL"
    with Progress(config.iterations, name, unit="iterations", disable=not progress) as bar:
        for i in range(config.iterations):
            r = model(X).squeeze(-1)
            R = r.detach().double().numpy()
            D = expected_visits(dyn, R, start, weights, discount)
            diff = D_E_t - torch.as_tensor(D, dtype=torch.float32)
            l2 = sum((p**2).sum() for p in model.parameters())
            loss = -(diff * r).sum() + config.l2 * l2
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            row = {"loss": float(loss.detach()), "grad_norm": float(diff.abs().sum())}
            last = i + 1 == config.iterations
            if optimum is not None and (last or (config.evd_every and i % config.evd_every == 0)):
                row["evd"] = expected_value_difference(mdp, R, optimum=optimum, dynamics=dyn)
            history.append(row)
            bar.advance()
            if callback is not None and callback(i, row) is False:
                break
    with torch.no_grad():
        table = model(X).squeeze(-1).double().numpy()
    _, Q = value_iteration(dyn, table, mdp.discount)
    return MaxEntResult(
        reward=TableReward(table, spaces.Discrete(mdp.n_actions), source=config.algo),
        policy=TabularPolicy(greedy(Q)),
        history=history,
        train_s=time.perf_counter() - begin,
    )


def check_known_dynamics(
    config: Any, env_id: str, demos: Any, env_kwargs: Mapping[str, Any]
) -> None:
    """The run contract's ``check`` of a tabular IRL algorithm: the world has known dynamics."""
    mdp_of(env_id, **env_kwargs)


def train(config: MaxEntConfig, task: Task) -> Trained:
    """The run contract's ``make``: MaxEnt IRL on the task's world, EVD when its reward is known."""
    mdp = mdp_of(task.env_id, **task.env_kwargs)
    result = maxent_irl(mdp, task.demonstrations(), config, seed=task.seed, progress=task.progress)
    iterations = len(result.history)
    figures: dict[str, Any] = {"iterations": iterations, "train_s": result.train_s}
    headline, curve = f"{iterations} iterations", None
    if mdp.reward is not None:
        evd, best = expected_value_difference(mdp, result.reward.table), optimal_value(mdp)
        rows = [(i, h["evd"]) for i, h in enumerate(result.history) if "evd" in h]
        figures.update(
            expert_agreement=expert_agreement(mdp, result.policy),
            evd=evd,
            optimal_value=best,
            evd_history=[{"iteration": i, "evd": e} for i, e in rows],
        )
        curve = Curve(
            values=[e for _, e in rows],
            steps=[i for i, _ in rows],
            ylabel="expected value difference",
        )
        headline += f", EVD {evd:.3f} ({evd / best if best else 0.0:.1%} of the optimal value)"
    return Trained(
        policy=result.policy,
        reward=result.reward,
        figures=figures,
        headline=headline,
        curve=curve,
        reward_map=result.reward.table,
    )


register(
    MaxEntConfig,
    make=train,
    summary="MaxEnt IRL (Ziebart et al. 2008) on a world with known dynamics "
    "(apprentice/GridWorld-v0, apprentice/ObjectWorld-v0): a reward linear in the state "
    "features; EVD, reward and value maps in OUT.",
    check=check_known_dynamics,
    example=Example(
        env="apprentice/GridWorld-v0",
        expert="scripted:gridworld",
        demos=4,
        steps=None,
        settings=("iterations=20",),
    ),
)
register(
    DeepMaxEntConfig,
    make=train,
    summary="Deep MaxEnt IRL (Wulfmeier et al. 2015): MaxEnt IRL with an MLP reward over the "
    "state's features, coordinates or index (--set inputs=coords).",
    check=check_known_dynamics,
    example=Example(
        env="apprentice/GridWorld-v0",
        expert="scripted:gridworld",
        demos=4,
        steps=None,
        settings=("iterations=20",),
    ),
)
