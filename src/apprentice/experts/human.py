"""A person as the expert, answering at the keyboard: DAgger's labels from a human.

:class:`KeyboardExpert` shows each observation it is asked about and reads the person's action
from the terminal, so ``apprentice train dagger ENV --expert human`` has a person label the
states the learner visits, one at a time. It answers any ``Discrete``, ``MultiDiscrete`` or
``Box`` action space: an index, one index per dimension, or one number per dimension, separated
by spaces. A wrong answer is explained and asked again; ``q`` stops the run (as Ctrl-C does),
and DAgger's finished rounds stay saved for ``--resume``. Image observations cannot be shown in
a terminal, and are refused.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from apprentice.errors import UserError
from apprentice.nn.networks import image_layout
from apprentice.nn.policy import Policy, check_batch


def _describe(space: gym.Space[Any]) -> str:
    if isinstance(space, spaces.Discrete):
        return f"an action index from {space.start} to {space.start + space.n - 1}"
    if isinstance(space, spaces.MultiDiscrete):
        ranges = ", ".join(
            f"{s}..{s + n - 1}" for s, n in zip(space.start, space.nvec, strict=True)
        )
        return f"{len(space.nvec)} indices separated by spaces ({ranges})"
    assert isinstance(space, spaces.Box)
    return f"{int(np.prod(space.shape))} numbers separated by spaces, within [{space.low.min()}, {space.high.max()}]"


class KeyboardExpert(Policy):
    """Asks a person for the action in each observation, at the terminal.

    Args:
        observation_space: the env's single observation space (not an image).
        action_space: Discrete, MultiDiscrete or Box.
        ask: reads one answer given a prompt (``input`` by default; tests pass their own).
        show: prints a line (``print`` by default).
    """

    kind = ""  # a person cannot be saved

    def __init__(
        self,
        observation_space: gym.Space[Any],
        action_space: gym.Space[Any],
        *,
        ask: Callable[[str], str] = input,
        show: Callable[[str], None] = print,
    ) -> None:
        if image_layout(observation_space) is not None:
            raise UserError(
                "expert human: image observations cannot be shown at the terminal; label "
                "vector-observation tasks this way"
            )
        if not isinstance(action_space, spaces.Discrete | spaces.MultiDiscrete | spaces.Box):
            raise UserError(f"expert human: cannot read {type(action_space).__name__} actions")
        super().__init__(observation_space, action_space)
        self._ask = ask
        self._show = show
        self.asked = 0
        """How many states the person has labeled."""

    def _parse(self, text: str) -> np.ndarray:
        space = self.action_space
        parts = text.replace(",", " ").split()
        if isinstance(space, spaces.Discrete):
            if len(parts) != 1:
                raise ValueError("one index")
            value = np.asarray(int(parts[0]), dtype=space.dtype)
        elif isinstance(space, spaces.MultiDiscrete):
            value = np.asarray([int(p) for p in parts], dtype=space.dtype)
        else:
            value = np.asarray([float(p) for p in parts], dtype=space.dtype)
            if value.size == int(np.prod(space.shape or ())):
                value = value.reshape(space.shape)
        if not space.contains(value):
            raise ValueError("outside the action space")
        return value

    def act(self, obs: np.ndarray, *, deterministic: bool = False) -> np.ndarray:
        """One answer per observation, in order."""
        check_batch(obs, self.observation_space)
        out = []
        for row in np.asarray(obs):
            shown = np.array2string(np.asarray(row).reshape(-1), precision=3, suppress_small=True)
            self._show(f"state {self.asked + 1}: {shown}")
            while True:
                text = self._ask(f"action ({_describe(self.action_space)}; q to stop): ").strip()
                if text.lower() in ("q", "quit", "exit"):
                    raise KeyboardInterrupt
                try:
                    out.append(self._parse(text))
                    break
                except ValueError:
                    self._show(f"  {text!r} is not {_describe(self.action_space)}; try again")
            self.asked += 1
        return np.stack(out)
