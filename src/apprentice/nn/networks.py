"""Network builders, named so that a saved config can rebuild them without code.

:func:`build_network` picks the encoder from the observation space: an MLP for vectors and
discrete observations, a CNN for images. An image is a ``Box`` of rank 3; its channel axis is
the shorter of the first and the last (``(3, 64, 64)`` is channel-first, ``(96, 96, 12)``
channel-last), and the network always sees channel-first input.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import torch
from gymnasium import spaces
from torch import nn

from apprentice.errors import UserError

ACTIVATIONS: dict[str, type[nn.Module]] = {
    "tanh": nn.Tanh,
    "relu": nn.ReLU,
    "leaky_relu": nn.LeakyReLU,
    "elu": nn.ELU,
}

NATURE_CONV = ((32, 8, 4), (64, 4, 2), (64, 3, 1))
"""(channels, kernel, stride) of the DQN-paper ("Nature") CNN, for images of 36 pixels and up."""
SMALL_CONV = ((16, 3, 1), (32, 3, 1))
"""A lighter stack for small images (grid renderings and tests)."""


def mlp(
    in_dim: int, out_dim: int, hidden_sizes: Sequence[int] = (64, 64), activation: str = "tanh"
) -> nn.Sequential:
    """A multilayer perceptron ``in_dim -> hidden... -> out_dim`` with no output activation."""
    if activation not in ACTIVATIONS:
        raise UserError(f"activation: {activation!r} is not one of {sorted(ACTIVATIONS)}")
    layers: list[nn.Module] = []
    last = in_dim
    for width in hidden_sizes:
        layers += [nn.Linear(last, width), ACTIVATIONS[activation]()]
        last = width
    layers.append(nn.Linear(last, out_dim))
    return nn.Sequential(*layers)


def cnn(
    in_shape: Sequence[int],
    out_dim: int,
    conv: Sequence[Sequence[int]] = NATURE_CONV,
    hidden_sizes: Sequence[int] = (512,),
) -> nn.Sequential:
    """Conv layers (ReLU) over a channel-first image, then an MLP head (ReLU) to ``out_dim``."""
    channels, height, width = (int(d) for d in in_shape)
    layers: list[nn.Module] = []
    for out_ch, kernel, stride in conv:
        layers += [nn.Conv2d(channels, out_ch, kernel, stride), nn.ReLU()]
        channels = out_ch
        height, width = (height - kernel) // stride + 1, (width - kernel) // stride + 1
        if height < 1 or width < 1:
            raise UserError(f"image of shape {tuple(in_shape)} is too small for conv layers {conv}")
    layers.append(nn.Flatten())
    return nn.Sequential(*layers, mlp(channels * height * width, out_dim, hidden_sizes, "relu"))


def flat_dim(shape: Sequence[int]) -> int:
    """Number of elements of one observation of ``shape``."""
    return int(torch.Size(shape).numel())


def image_layout(space: gym.Space[Any]) -> str | None:
    """``"chw"`` or ``"hwc"`` for an image observation space, None for anything else."""
    if not isinstance(space, spaces.Box) or len(space.shape) != 3:
        return None
    return "hwc" if space.shape[-1] < space.shape[0] else "chw"


def input_dim(space: gym.Space[Any]) -> int:
    """Width of a vector (or one-hot) encoding of ``space``."""
    if isinstance(space, spaces.Discrete):
        return int(space.n)
    if isinstance(space, spaces.Box | spaces.MultiDiscrete | spaces.MultiBinary):
        return flat_dim(space.shape)
    raise UserError(
        f"{type(space).__name__} observation spaces are not supported; flatten them "
        "(gymnasium.wrappers.FlattenObservation)"
    )


def default_architecture(
    space: gym.Space[Any], hidden_sizes: Sequence[int] = (64, 64), activation: str = "tanh"
) -> dict[str, Any]:
    """The architecture :func:`build_network` uses for ``space`` unless told otherwise."""
    layout = image_layout(space)
    if layout is None:
        return {"network": "mlp", "hidden_sizes": list(hidden_sizes), "activation": activation}
    shape = space.shape
    assert shape is not None
    side = min(shape[:2]) if layout == "hwc" else min(shape[1:])
    conv = NATURE_CONV if side >= 36 else SMALL_CONV
    return {"network": "cnn", "conv": [list(c) for c in conv], "hidden_sizes": [512]}


def build_network(
    space: gym.Space[Any], out_dim: int, architecture: Mapping[str, Any]
) -> nn.Module:
    """The network named by ``architecture`` (see :func:`default_architecture`)."""
    kind = architecture.get("network", "mlp")
    if kind == "mlp":
        return mlp(
            input_dim(space),
            out_dim,
            architecture.get("hidden_sizes", (64, 64)),
            architecture.get("activation", "tanh"),
        )
    if kind == "cnn":
        layout = image_layout(space)
        if layout is None:
            raise UserError(f"a CNN needs image observations (a rank-3 Box), got {space}")
        shape = space.shape
        assert shape is not None
        chw = (shape[2], shape[0], shape[1]) if layout == "hwc" else tuple(shape)
        try:
            return cnn(
                chw,
                out_dim,
                architecture.get("conv", NATURE_CONV),
                architecture.get("hidden_sizes", (512,)),
            )
        except UserError as exc:  # name the space's own shape, not the channel-first one
            raise UserError(
                f"image observations of shape {tuple(shape)} ({layout.upper()}) are too small "
                f"for conv layers {architecture.get('conv', NATURE_CONV)}; use larger images"
            ) from exc
    raise UserError(f"unknown network {kind!r}; use 'mlp' or 'cnn'")
