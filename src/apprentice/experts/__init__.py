"""Experts: scripted controllers, and the one way to name any expert (``resolve_expert``)."""

from __future__ import annotations

import os
from typing import Any

import gymnasium as gym

from apprentice.errors import UserError
from apprentice.experts.constant import PREFIX as CONSTANT
from apprentice.experts.constant import constant_policy
from apprentice.experts.scripted import SCRIPTED, ScriptedPolicy, scripted_expert
from apprentice.nn.policy import Policy, RandomPolicy, load_policy

__all__ = ["SCRIPTED", "ScriptedPolicy", "constant_policy", "resolve_expert", "scripted_expert"]


def resolve_expert(
    spec: str | os.PathLike[str],
    observation_space: gym.Space[Any],
    action_space: gym.Space[Any],
    *,
    seed: int | None = None,
    env: Any = None,
) -> Policy:
    """The policy named by ``spec``: random, scripted:NAME, constant:ACTION, human or a folder.

    A folder is a policy's or a run's; ``constant:ACTION`` takes ``ACTION`` in every state
    (:mod:`~apprentice.experts.constant`). ``human`` is a person answering at the keyboard (:class:`~apprentice.experts.human.
    KeyboardExpert`); a run is a folder ``apprentice expert train`` or ``train`` wrote. The
    policy is checked against the environment's spaces. ``env``, the env (or vector env) it
    will act in, when there is one: a scripted controller is built for it (see
    :func:`~apprentice.experts.scripted.scripted_expert`).
    """
    text = os.fspath(spec)
    if text == "human":
        from apprentice.experts.human import KeyboardExpert  # torch: only when a person labels

        return KeyboardExpert(observation_space, action_space)
    if text == "random":
        return RandomPolicy(observation_space, action_space, seed=seed)
    if text.startswith(CONSTANT):  # the same action everywhere (apprentice.experts.constant)
        return constant_policy(text[len(CONSTANT) :], observation_space, action_space)
    if text.startswith("scripted:"):
        return scripted_expert(text.split(":", 1)[1], observation_space, action_space, env=env)
    policy = load_policy(text)  # a policy folder, or a run folder holding one
    if (
        policy.action_space != action_space
        or policy.observation_space.shape != observation_space.shape
    ):
        raise UserError(
            f"{text}: the policy acts in {policy.observation_space} -> {policy.action_space}, "
            f"the environment is {observation_space} -> {action_space}"
        )
    return policy
