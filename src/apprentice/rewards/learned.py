"""A learned reward: a trained network read as a :data:`~apprentice.rl.common.RewardFn`.

GAIL exports its discriminator in its reward form; AIRL exports its reward term ``g`` measured
from the absorbing state's (see :mod:`apprentice.il.airl`). Either saves like a policy (a folder
with ``config.json`` and ``model.safetensors``, nothing pickled), loads with :func:`load_reward`
without the code that trained it, and can be handed to any learner's ``learn(reward_fn=...)``
or to ``apprentice expert train --reward``.
"""

from __future__ import annotations

import copy
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from apprentice.errors import DataError, UserError
from apprentice.rewards.density import DensityReward, load_density
from apprentice.rewards.discriminator import REWARD_FORMS, Discriminator, reward_from_logits
from apprentice.rewards.features import LinearFeatureReward
from apprentice.rewards.preference import EnsembleReward, load_ensemble
from apprentice.rewards.state import LinearReward, TableReward, load_state_reward
from apprentice.saved import CONFIG_FILE, load_weights, read_model, write_model
from apprentice.spaces import space_from_json, space_to_json

KIND = "learned-reward"


class LearnedReward:
    """``r = form(z(x)) - offset`` for a network ``z`` over ``(s, a)``, ``(s, s')`` or ``s``.

    Args:
        net: the network (copied, so later training of the original does not change it).
        form: one of :data:`~apprentice.rewards.discriminator.REWARD_FORMS` (``logit``: ``z``).
        offset: subtracted from every reward.
        source: what trained it ("gail", "airl"), recorded in the saved config.
    """

    def __init__(
        self, net: Discriminator, *, form: str = "logit", offset: float = 0.0, source: str = ""
    ) -> None:
        if form not in REWARD_FORMS:
            raise UserError(f"reward form {form!r} is not one of {', '.join(REWARD_FORMS)}")
        self.net = copy.deepcopy(net).eval()
        self.form, self.offset, self.source = form, float(offset), source

    @property
    def observation_space(self) -> Any:
        """The observation space the reward reads."""
        return self.net.observation_space

    @property
    def action_space(self) -> Any:
        """The action space it was trained with."""
        return self.net.action_space

    def __call__(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        next_obs: np.ndarray,
        terminated: np.ndarray,
    ) -> np.ndarray:
        """Rewards of a batch of transitions (``terminated`` unused), float32, shape ``(batch,)``."""
        with torch.no_grad():
            z = self.net(obs, actions, next_obs)
            r = reward_from_logits(z, self.form) - self.offset
        out: np.ndarray = r.numpy().astype(np.float32)
        return out

    def save(self, path: str | os.PathLike[str], *, overwrite: bool = False) -> Path:
        """Write to folder ``path``; refuses to replace one unless ``overwrite``."""
        net = self.net
        config = {
            "kind": KIND,
            "source": self.source,
            "observation_space": space_to_json(net.observation_space),
            "action_space": space_to_json(net.action_space),
            "reads": net.reads,
            "hidden_sizes": list(net.hidden_sizes),
            "activation": net.activation,
            "form": self.form,
            "offset": self.offset,
        }
        return write_model(Path(path), config, net.state_dict(), overwrite=overwrite, noun="reward")


RewardModel = (
    LearnedReward
    | EnsembleReward
    | DensityReward
    | TableReward
    | LinearReward
    | LinearFeatureReward
)
"""Any reward :func:`load_reward` returns."""


def load_reward(path: str | os.PathLike[str]) -> RewardModel:
    """Load the reward/ folder of a gail, airl or IRL run (any reward model's ``save``)."""
    folder = Path(path)
    hint = "give the reward/ folder of a gail, airl, preferences, density or IRL run"
    config, tensors = read_model(folder, noun="reward", hint=hint)
    file = folder / CONFIG_FILE
    kinds = (
        KIND,
        EnsembleReward.kind,
        DensityReward.kind,
        TableReward.kind,
        LinearReward.kind,
        LinearFeatureReward.kind,
    )
    if config["kind"] not in kinds:
        raise UserError(f"{file}: holds a {config['kind']!r}, not a learned reward; {hint}")
    try:
        if config["kind"] == LinearFeatureReward.kind:
            return LinearFeatureReward(
                tensors["values"].numpy(),
                str(config["features"]),
                space_from_json(config["observation_space"], f"{file}, observation_space"),
                space_from_json(config["action_space"], f"{file}, action_space"),
                names=tuple(config.get("names", ())),
                source=str(config.get("source", "")),
            )
        if config["kind"] == DensityReward.kind:
            return load_density(
                config,
                tensors,
                space_from_json(config["observation_space"], f"{file}, observation_space"),
                space_from_json(config["action_space"], f"{file}, action_space"),
            )
        if config["kind"] == EnsembleReward.kind:
            return load_ensemble(
                config,
                tensors,
                space_from_json(config["observation_space"], f"{file}, observation_space"),
                space_from_json(config["action_space"], f"{file}, action_space"),
            )
        if config["kind"] != KIND:
            return load_state_reward(
                config,
                tensors,
                space_from_json(config["observation_space"], f"{file}, observation_space"),
                space_from_json(config["action_space"], f"{file}, action_space"),
            )
        net = Discriminator(
            space_from_json(config["observation_space"], f"{file}, observation_space"),
            space_from_json(config["action_space"], f"{file}, action_space"),
            reads=config["reads"],
            hidden_sizes=tuple(config["hidden_sizes"]),
            activation=config["activation"],
        )
        load_weights(net, tensors)
        return LearnedReward(
            net, form=config["form"], offset=config["offset"], source=config.get("source", "")
        )
    except (KeyError, TypeError, ValueError, UserError) as exc:
        if isinstance(exc, DataError):
            raise
        raise DataError(f"{file}: not a readable learned reward ({exc})") from exc
