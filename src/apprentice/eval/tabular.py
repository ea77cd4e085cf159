"""The ``optimal-actions`` metric: on a world with known dynamics, where the policy acts optimally.

Inverse RL on a tabular world (``apprentice/GridWorld-v0``, ``apprentice/ObjectWorld-v0``, any
env exposing a :class:`~apprentice.envs.tabular.TabularMDP` with its true reward) can be judged
on every state at once, not on the states some episodes visit: the share of states whose most
likely action is optimal under the true reward,

    optimal_share = (1 / S) * sum_s [ pi(s) in argmax_a Q*(s, a) ]

tie-aware: where several actions are optimal (within
:func:`~apprentice.rl.planning.optimal_actions`' tolerance), any of them counts
(:func:`~apprentice.rl.planning.expert_agreement`). ``Q*`` comes
from value iteration on the true reward at the MDP's discount. The optimal policy scores 1. No
episode is played, so the number of episodes, their seeds and ``deterministic`` change nothing.
"""

from __future__ import annotations

from typing import Any

from apprentice.envs import make
from apprentice.envs.tabular import tabular_mdp
from apprentice.errors import UserError
from apprentice.eval.metrics import Measured, register_metric


def _optimal_actions(
    policy: Any,
    env_id: str,
    episodes: int,
    *,
    n_envs: int,
    seed: int,
    deterministic: bool,
    progress: bool = False,
    **env_kwargs: Any,
) -> Measured:
    """The ``optimal-actions`` metric of ``policy`` on ``env_id`` (see the module docstring)."""
    from apprentice.rl.planning import expert_agreement  # torch: not when the CLI starts

    with make(env_id, **env_kwargs) as env:
        mdp = tabular_mdp(env)
    if mdp.reward is None:
        raise UserError(f"--metrics optimal-actions: {env_id} does not know its true reward")
    share = expert_agreement(mdp, policy)
    rows: list[dict[str, Any]] = [
        {"metric": "states", "value": int(mdp.n_states)},
        {"metric": "optimal_share", "value": share},
    ]
    data = {"states": int(mdp.n_states), "optimal_share": share}
    return Measured(figures={"optimal_share": share}, rows=rows, data=data)


register_metric(
    "optimal-actions",
    summary="worlds with known dynamics: the share of states whose most likely action is "
    "optimal under the true reward (ties count); plays no episode",
    headline="optimal_share",
    measure=_optimal_actions,
    most_envs=1,
)
