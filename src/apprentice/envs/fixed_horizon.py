"""Fixed-horizon variants of any task: episodes always last the time limit.

Imitation that learns from where episodes end is easy to fool itself with: a reward that is never
negative makes a learner survive on CartPole whatever the reward says, and GAIL can score 1.0
there with a discriminator that learned nothing. The seals benchmark (Gleave et al. 2022)
removes the shortcut by fixing every episode's length; :class:`FixedHorizon` does the same for
any Gymnasium task, as seals' ``AbsorbAfterDoneWrapper`` does:

- when the task terminates, the episode goes on in an absorbing state until the time limit: the
  terminal observation repeats and every further step pays ``absorb_reward`` (0 by default);
- ``terminated`` is never True; only the time limit ends an episode (``truncated``).

What ended the episode is thus part of the observation (CartPole's pole past 12 degrees,
MountainCar's flag reached) and the task's return is unchanged: ending CartPole early forfeits
the +1s that staying up would have paid, reaching MountainCar's flag stops the -1s, so scores
compare with the terminating task's directly.

``apprentice/FixedHorizon<Name>-v<N>`` makes the fixed-horizon variant of ``<Name>-v<N>`` (for
example ``apprentice/FixedHorizonCartPole-v1``, ``apprentice/FixedHorizonHopper-v5``), with the
task's own time limit; any such id is registered the first time it is made.
"""

from __future__ import annotations

import re
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np

from apprentice.errors import UserError

PREFIX = "apprentice/FixedHorizon"
FIXED_HORIZON_TASKS = (
    "CartPole-v1",
    "Acrobot-v1",
    "MountainCar-v0",
    "LunarLander-v3",
    "Hopper-v5",
    "Walker2d-v5",
    "Ant-v5",
)
"""Tasks whose variants are registered when :mod:`apprentice` is imported (so that plain
``gymnasium.make`` finds them); any other task's is registered the first time it is made."""
_ID = re.compile(r"^apprentice/FixedHorizon(?P<name>[A-Za-z0-9_]+-v\d+)$")


class FixedHorizon(gym.Wrapper[Any, Any, Any, Any]):
    """After a termination, the last observation repeats with ``absorb_reward`` until truncation.

    Wrap the task *without* its time limit (the registered ids put the task's own limit outside
    this wrapper), or nothing ever ends an episode.
    """

    def __init__(self, env: gym.Env[Any, Any], absorb_reward: float = 0.0) -> None:
        super().__init__(env)
        self.absorb_reward = float(absorb_reward)
        self._absorbed: Any = None

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Reset the task; the episode is live again."""
        self._absorbed = None
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        """Step the task, or (after its termination) stay in the absorbing state."""
        if self._absorbed is not None:
            return np.copy(self._absorbed), self.absorb_reward, False, False, {"absorbed": True}
        obs, reward, terminated, truncated, info = self.env.step(action)
        if terminated:
            self._absorbed = np.copy(obs)
            info = {**info, "absorbed": True}
        return obs, reward, False, bool(truncated), info


def _make(inner_id: str, absorb_reward: float = 0.0, **kwargs: Any) -> gym.Env[Any, Any]:
    """The task ``inner_id`` without its time limit, in :class:`FixedHorizon`."""
    env = gym.make(inner_id, max_episode_steps=None, disable_env_checker=True, **kwargs)
    while isinstance(env, gym.wrappers.TimeLimit | gym.wrappers.OrderEnforcing):
        env = env.env
    return FixedHorizon(env, absorb_reward)


def fixed_horizon_id(env_id: str) -> str:
    """The fixed-horizon variant's id of ``env_id`` (``CartPole-v1`` -> ``apprentice/FixedHorizonCartPole-v1``)."""
    return f"{PREFIX}{env_id}"


def register_fixed_horizon(env_id: str) -> bool:
    """Register ``env_id`` if it names a fixed-horizon variant of a registered task; True if so.

    The variant keeps the task's time limit, which it needs: a task without one is refused.
    """
    match = _ID.match(env_id)
    if match is None:
        return False
    if env_id in gym.registry:
        return True
    inner = match["name"]
    if inner not in gym.registry:
        return False
    limit = gym.registry[inner].max_episode_steps
    if limit is None:
        raise UserError(
            f"{env_id}: {inner} has no time limit, so its fixed-horizon variant would never end; "
            "wrap it in FixedHorizon yourself and put a gymnasium.wrappers.TimeLimit around it"
        )
    gym.register(
        id=env_id,
        entry_point="apprentice.envs.fixed_horizon:_make",
        kwargs={"inner_id": inner},
        max_episode_steps=limit,
    )
    return True
