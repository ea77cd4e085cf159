"""Hand-written controllers for the Gymnasium classics and our own envs, usable as experts by name.

``sensor-car`` is :func:`apprentice.envs.sensor_car.avoid`, the wall- and obstacle-avoiding
driver of ``apprentice/SensorCar-v0``; ``pursuit-evader`` is
:func:`apprentice.envs.pursuit.evader` for Team Human of ``apprentice/PursuitEvasion-v0``, built
for the rules of the game it is given (its size, players, speeds, windows: ``--env-set``), as
``apprentice train teams`` builds its evader; given no env, for the default game.

Each is a batched NumPy function of the observation. ``scripted:NAME`` on the command line, or
:func:`scripted_expert` in Python, gives one as a :class:`~apprentice.nn.Policy`.

Some experts read the simulator rather than the observation (:data:`SIMULATOR`): ``pure-pursuit``
steers CarRacing-v3 (and ``apprentice/LaneFollowing-v0``, whatever its camera preprocessing) by
the track's geometry. Such a :class:`SimulatorExpert` is bound to the env copies it drives
(``collect``, ``evaluate``, DAgger and SMILe do it) and answers for all of them at once. Returns measured
with ``apprentice eval scripted:NAME ENV --episodes 100 --seed 0`` are in the README.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from apprentice.envs.driving import PurePursuit
from apprentice.envs.highway import idm_mobil
from apprentice.envs.pursuit import PursuitConfig, evader, game_config
from apprentice.envs.sensor_car import avoid
from apprentice.envs.tabular import GridWorldConfig, ObjectWorldConfig
from apprentice.errors import UserError
from apprentice.nn.policy import FunctionPolicy, Policy, register_kind


def cartpole(obs: np.ndarray) -> np.ndarray:
    """Push towards where the pole is falling: ``theta + 0.5 theta' + 0.05 x + 0.1 x' > 0``."""
    x, x_dot, theta, theta_dot = obs.T
    return np.asarray(theta + 0.5 * theta_dot + 0.05 * x + 0.1 * x_dot > 0, dtype=np.int64)


def mountain_car(obs: np.ndarray) -> np.ndarray:
    """Accelerate in the direction of motion, pumping energy until the car clears the hill."""
    return np.where(obs[:, 1] >= 0, 2, 0).astype(np.int64)


def acrobot(obs: np.ndarray) -> np.ndarray:
    """Torque in the direction the second joint swings, which pumps energy into the chain."""
    return np.where(obs[:, 5] > 0, 2, 0).astype(np.int64)


def pendulum(obs: np.ndarray) -> np.ndarray:
    """Energy-pumping swing-up, then a PD controller once the pole is near upright.

    With unit mass and length and ``g = 10``, the energy relative to resting upright is
    ``E = w^2 / 2 + g (cos(theta) - 1)``; the swing-up torque is ``clip(-5 w E, -2, 2)``, and
    above ``cos(theta) > 0.9`` the torque is ``clip(-(10 theta + 2 w), -2, 2)``.
    """
    cos, sin, w = obs.T
    theta = np.arctan2(sin, cos)
    energy = 0.5 * w**2 + 10.0 * (cos - 1.0)
    swing = np.clip(-5.0 * w * energy, -2.0, 2.0)
    hold = np.clip(-(10.0 * theta + 2.0 * w), -2.0, 2.0)
    return np.asarray(np.where(cos > 0.9, hold, swing)[:, None], dtype=np.float32)


class Planner:
    """The optimal policy of a tabular world's default config, planned on first use."""

    def __init__(self, config: Callable[[], Any]) -> None:
        self._config = config
        self._table: np.ndarray | None = None

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """The optimal action of each state index in ``obs``."""
        if self._table is None:
            from apprentice.rl.planning import optimal_policy

            self._table = optimal_policy(self._config().mdp()).table.argmax(axis=1)
        return self._table[np.asarray(obs, dtype=np.int64)]


@dataclass(frozen=True)
class Scripted:
    """A registered controller and the environment it is written for."""

    fn: Callable[[Any], np.ndarray]
    """The controller: of an observation batch (SCRIPTED) or of an env (SIMULATOR); for a
    controller with a ``build``, the one for ``env_id``'s defaults."""
    env_id: str
    build: Callable[[Any], Callable[[np.ndarray], np.ndarray] | None] | None = None
    """For a controller written for every variant of its env (the pursuit game's sizes and
    teams): ``build(env)`` is the controller for the variant ``env`` is (a UserError when it
    cannot play it), None when the variant cannot be read from ``env``."""


def _evader_for(env: Any) -> Callable[[np.ndarray], np.ndarray] | None:
    """:func:`~apprentice.envs.pursuit.evader` for the rules of the pursuit game ``env`` plays."""
    config = game_config(env)
    if config is None:
        return None
    if config.team != "human" or config.decentralised or config.joint_action:
        raise UserError(
            "scripted:pursuit-evader moves all of Team Human with one MultiDiscrete action, but "
            f"this game has team={config.team}, decentralised={config.decentralised}, "
            f"joint_action={config.joint_action}; play it with team=human (the default), "
            "decentralised=false and joint_action=false"
        )
    return evader(config)


SCRIPTED: Mapping[str, Scripted] = {
    "cartpole": Scripted(cartpole, "CartPole-v1"),
    "mountaincar": Scripted(mountain_car, "MountainCar-v0"),
    "acrobot": Scripted(acrobot, "Acrobot-v1"),
    "pendulum": Scripted(pendulum, "Pendulum-v1"),
    "sensor-car": Scripted(avoid, "apprentice/SensorCar-v0"),
    "pursuit-evader": Scripted(
        evader(PursuitConfig()), "apprentice/PursuitEvasion-v0", build=_evader_for
    ),
    "gridworld": Scripted(Planner(GridWorldConfig), "apprentice/GridWorld-v0"),
    "objectworld": Scripted(Planner(ObjectWorldConfig), "apprentice/ObjectWorld-v0"),
}


class ScriptedPolicy(FunctionPolicy):
    """A registered controller as a policy; saves as a reference to its name.

    A controller with a :attr:`Scripted.build` is rebuilt by :meth:`bind` for the env it acts
    in (``collect``, ``evaluate`` and DAgger bind every policy to the env they step).
    """

    kind = "scripted"

    def __init__(
        self,
        name: str,
        observation_space: gym.Space[Any],
        action_space: gym.Space[Any],
        *,
        fn: Callable[[np.ndarray], np.ndarray] | None = None,
    ):
        super().__init__(SCRIPTED[name].fn if fn is None else fn, observation_space, action_space)
        self.name = name

    def bind(self, env: Any) -> None:
        """Play the variant of the env ``env`` is (a controller with a ``build``; else nothing)."""
        build = SCRIPTED[self.name].build
        fn = None if build is None else build(env)
        if fn is not None:
            self.fn = fn

    def config(self) -> dict[str, Any]:
        """The controller's name."""
        return {"name": self.name}


SIMULATOR: Mapping[str, Scripted] = {
    "pure-pursuit": Scripted(PurePursuit().act_in, "apprentice/LaneFollowing-v0"),
    "idm-mobil": Scripted(idm_mobil, "merge-v0"),
}
"""Controllers of an env copy's simulator state, ``fn(env) -> action``, by name."""


class SimulatorExpert(Policy):
    """A controller that reads each env copy's simulator, not the observation it is given.

    :meth:`bind` gives it the copies of the vector env being stepped (``collect`` and the
    interactive learners call it); :meth:`act` then returns one action per copy, in copy
    order, for the whole batch. It saves, like :class:`ScriptedPolicy`, as its name.
    """

    kind = "scripted"
    reads_env = True

    def __init__(self, name: str, observation_space: gym.Space[Any], action_space: gym.Space[Any]):
        super().__init__(observation_space, action_space)
        self.name = name
        self._control = SIMULATOR[name].fn
        self._envs: list[gym.Env[Any, Any]] | None = None

    def bind(self, env: Any) -> None:
        """Drive the copies of ``env``: a :class:`~gymnasium.vector.SyncVectorEnv` or one env."""
        from gymnasium.vector import SyncVectorEnv

        if isinstance(env, SyncVectorEnv):
            self._envs = list(env.envs)
        elif isinstance(env, gym.Env):
            self._envs = [env]
        else:
            raise UserError(
                f"scripted:{self.name} reads each env copy's simulator, so it needs a "
                f"SyncVectorEnv (or one env), not {type(env).__name__}"
            )

    def act(self, obs: np.ndarray, *, deterministic: bool = False) -> np.ndarray:
        """The controller's action in each bound copy (``obs`` only gives the batch size)."""
        if self._envs is None:
            raise UserError(
                f"scripted:{self.name} reads the simulator: bind it to the env it drives "
                "(SimulatorExpert.bind), as collect, evaluate and DAgger do"
            )
        if len(obs) != len(self._envs):
            raise UserError(
                f"scripted:{self.name} answers for all {len(self._envs)} env copies at once, "
                f"got a batch of {len(obs)}"
            )
        return np.stack([np.asarray(self._control(e)) for e in self._envs])

    def config(self) -> dict[str, Any]:
        """The controller's name."""
        return {"name": self.name}


def scripted_expert(
    name: str,
    observation_space: gym.Space[Any] | None = None,
    action_space: gym.Space[Any] | None = None,
    *,
    env: Any = None,
) -> ScriptedPolicy | SimulatorExpert:
    """The controller registered as ``name``, checked against the given spaces.

    Without spaces, those of the controller's own environment are used. ``env`` (a Gymnasium
    env or vector env): the env it will act in; a controller written for every variant of its
    env (:attr:`Scripted.build`, the pursuit evader) is then built for that variant and takes
    its spaces. A simulator controller (:data:`SIMULATOR`) takes any observations; its env is
    checked when it drives.
    """
    if name in SIMULATOR:
        if observation_space is None or action_space is None:
            from apprentice.envs import make  # makes highway-env's ids known too

            env = make(SIMULATOR[name].env_id)
            observation_space = observation_space or env.observation_space
            action_space = action_space or env.action_space
            env.close()
        return SimulatorExpert(name, observation_space, action_space)
    if name not in SCRIPTED:
        raise UserError(
            f"scripted:{name}: no such controller; known: "
            f"{', '.join(sorted([*SCRIPTED, *SIMULATOR]))}"
        )
    entry = SCRIPTED[name]
    fn = None if env is None or entry.build is None else entry.build(env)
    if fn is not None:
        single = isinstance(env, gym.Env)
        own_obs = env.observation_space if single else env.single_observation_space
        own_act = env.action_space if single else env.single_action_space
    else:
        with gym.make(entry.env_id) as own:
            own_obs, own_act = own.observation_space, own.action_space
    for given, own, what in (
        (observation_space, own_obs, "observation"),
        (action_space, own_act, "action"),
    ):
        if given is not None and (given.shape != own.shape or type(given) is not type(own)):
            raise UserError(
                f"scripted:{name}: written for {entry.env_id} ({type(own).__name__} {what}s of "
                f"shape {own.shape}), but the environment has {type(given).__name__} {what}s of "
                f"shape {given.shape}; known controllers: "
                + ", ".join(f"scripted:{k} ({v.env_id})" for k, v in sorted(SCRIPTED.items()))
            )
    return ScriptedPolicy(name, observation_space or own_obs, action_space or own_act, fn=fn)


register_kind(
    "scripted", lambda config, tensors, obs, act: scripted_expert(str(config["name"]), obs, act)
)
