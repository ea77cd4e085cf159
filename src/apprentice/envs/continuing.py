"""Continuing-physics fixed horizons: MuJoCo tasks that never end before their 1,000 steps.

The other kind of fixed horizon to :mod:`apprentice.envs.fixed_horizon`'s absorbing one, and the
one imitation's benchmark uses (the seals MuJoCo tasks, Gleave et al. 2022): the robot is never
declared unhealthy, so it may fall, lie there or get up again while the physics runs on to the
time limit, and the observation carries the torso's position (``x``, which the plain tasks leave
out), so that where the robot got to is part of its state. A learner here visits states no
demonstration has, from which only the reward it learned can bring it back.

``apprentice/Continuing<Task>`` is registered for Gymnasium's v5 tasks in :data:`TASKS`, as
Gymnasium's own task with ``terminate_when_unhealthy=False`` (where the task has the argument),
``exclude_current_positions_from_observation=False`` and a 1,000-step limit. seals itself
subclasses the v4 tasks for Gymnasium 0.29, so the same settings are given to v5 through its
own arguments here.
"""

from __future__ import annotations

import gymnasium as gym

PREFIX = "apprentice/Continuing"
HORIZON = 1000
"""Steps of every episode (seals' and the tasks' own time limit)."""
TASKS = {
    "Hopper-v5": True,
    "Walker2d-v5": True,
    "Ant-v5": True,
    "Humanoid-v5": True,
    "HalfCheetah-v5": False,
    "Swimmer-v5": False,
}
"""Task -> whether it ends when unhealthy (HalfCheetah and Swimmer never do)."""


def continuing_id(env_id: str) -> str:
    """``Hopper-v5`` -> ``apprentice/ContinuingHopper-v5``."""
    return f"{PREFIX}{env_id}"


def register_continuing() -> None:
    """Register the continuing variant of every task in :data:`TASKS` (once)."""
    for task, unhealthy in TASKS.items():
        env_id = continuing_id(task)
        if env_id in gym.registry or task not in gym.registry:
            continue
        kwargs: dict[str, bool] = {"exclude_current_positions_from_observation": False}
        if unhealthy:
            kwargs["terminate_when_unhealthy"] = False
        gym.register(
            id=env_id,
            entry_point=gym.registry[task].entry_point,
            kwargs=kwargs,
            max_episode_steps=HORIZON,
        )
