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

NETWORKS = ("mlp", "cnn", "small-cnn", "pilotnet")
"""Names :func:`build_network` knows (``architecture["network"]``)."""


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


class Rescale(nn.Module):
    """A fixed (not learned) affine map ``x * scale + shift``: PilotNet's normalisation layer."""

    def __init__(self, scale: float, shift: float) -> None:
        super().__init__()
        self.scale, self.shift = float(scale), float(shift)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """``x * scale + shift``."""
        return x * self.scale + self.shift


def small_cnn(in_shape: Sequence[int], out_dim: int) -> nn.Sequential:
    """The Duckietown thesis's lane-following CNN (Duckietown BC and DAgger, its Figure 25).

    Three blocks of ``Conv2d(5x5, padding 2) -> BatchNorm2d -> LeakyReLU -> MaxPool2d`` with 16, 32
    and 64 filters; the first two pools halve the resolution (2x2, stride 2), the third keeps it
    (3x3, stride 1, padding 1); then one linear layer to ``out_dim``. On the seed's 40x80 images
    the linear layer reads 64 x 10 x 20 = 12800 features, the figure the seed gives.
    """
    channels, height, width = (int(d) for d in in_shape)
    if height < 4 or width < 4:
        raise UserError(f"small-cnn needs images of at least 4x4 pixels, got {tuple(in_shape)}")
    layers: list[nn.Module] = []
    for i, out_ch in enumerate((16, 32, 64)):
        pool = nn.MaxPool2d(2) if i < 2 else nn.MaxPool2d(3, stride=1, padding=1)
        layers += [
            nn.Conv2d(channels, out_ch, 5, padding=2),
            nn.BatchNorm2d(out_ch),
            nn.LeakyReLU(),
            pool,
        ]
        channels = out_ch
    features = 64 * (height // 2 // 2) * (width // 2 // 2)
    return nn.Sequential(*layers, nn.Flatten(), nn.Linear(features, out_dim))


PILOTNET_CONV = ((24, 5, 2), (36, 5, 2), (48, 5, 2), (64, 3, 1), (64, 3, 1))
"""PilotNet's five conv layers (channels, kernel, stride): three strided 5x5, two plain 3x3."""


def pilotnet(in_shape: Sequence[int], out_dim: int) -> nn.Sequential:
    """NVIDIA's PilotNet (Bojarski et al. 2016), the steering network of the self-driving IRL survey.

    A fixed normalisation layer (the encoder's ``[0, 1]`` pixels mapped to ``[-1, 1]``), the five
    conv layers of :data:`PILOTNET_CONV` and three fully connected layers of 100, 50 and 10 units
    before the output, with ReLU activations (the paper does not name one). Images must be at
    least 61 pixels on each side (the paper's are 66x200).
    """
    channels, height, width = (int(d) for d in in_shape)
    layers: list[nn.Module] = [Rescale(2.0, -1.0)]
    for out_ch, kernel, stride in PILOTNET_CONV:
        layers += [nn.Conv2d(channels, out_ch, kernel, stride), nn.ReLU()]
        channels = out_ch
        height, width = (height - kernel) // stride + 1, (width - kernel) // stride + 1
        if height < 1 or width < 1:
            raise UserError(
                f"pilotnet needs images of at least 61x61 pixels (the paper's are 66x200), "
                f"got {tuple(in_shape)}"
            )
    layers.append(nn.Flatten())
    return nn.Sequential(*layers, mlp(channels * height * width, out_dim, (100, 50, 10), "relu"))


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


def named_architecture(
    space: gym.Space[Any],
    network: str = "auto",
    hidden_sizes: Sequence[int] = (64, 64),
    activation: str = "tanh",
) -> dict[str, Any]:
    """The architecture dict :func:`build_network` reads for a network name.

    Names: ``auto`` (see :func:`default_architecture`), ``mlp``, ``cnn`` (Nature CNN, or the small
    stack below 36 px), ``small-cnn`` (:func:`small_cnn`) or ``pilotnet`` (:func:`pilotnet`).
    """
    if network not in ("auto", *NETWORKS):
        raise UserError(f"network: {network!r} is not one of auto, {', '.join(NETWORKS)}")
    if network == "mlp":
        if image_layout(space) is not None:
            raise UserError(
                f"network 'mlp' reads vectors, and {space} holds images; use cnn, small-cnn or "
                "pilotnet (or auto)"
            )
        return {"network": "mlp", "hidden_sizes": list(hidden_sizes), "activation": activation}
    if network != "auto" and image_layout(space) is None:
        raise UserError(
            f"network {network!r} needs image observations (a rank-3 Box), got {space}; "
            "use network 'mlp' or 'auto'"
        )
    if network in ("small-cnn", "pilotnet"):
        return {"network": network}
    return default_architecture(space, hidden_sizes, activation)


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
    if kind in ("cnn", "small-cnn", "pilotnet"):
        layout = image_layout(space)
        if layout is None:
            raise UserError(
                f"a {kind} network needs image observations (a rank-3 Box), got {space}"
            )
        shape = space.shape
        assert shape is not None
        chw = (shape[2], shape[0], shape[1]) if layout == "hwc" else tuple(shape)
        if kind == "small-cnn":
            return small_cnn(chw, out_dim)
        if kind == "pilotnet":
            return pilotnet(chw, out_dim)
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
    raise UserError(f"unknown network {kind!r}; use one of {', '.join(NETWORKS)}")


def check_network_fields(config: Any) -> None:
    """A :class:`UserError` for a config's bad ``activation`` or ``hidden_sizes``."""
    name = type(config).__name__
    if config.activation not in ACTIVATIONS:
        raise UserError(
            f"{name}.activation: {config.activation!r} is not one of {sorted(ACTIVATIONS)}"
        )
    if not config.hidden_sizes or any(h < 1 for h in config.hidden_sizes):
        raise UserError(f"{name}.hidden_sizes: {config.hidden_sizes} must be positive widths")
