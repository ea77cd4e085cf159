"""Network builders, named so that a saved config can rebuild them without code."""

from __future__ import annotations

from collections.abc import Sequence

import torch
from torch import nn

ACTIVATIONS: dict[str, type[nn.Module]] = {
    "tanh": nn.Tanh,
    "relu": nn.ReLU,
    "leaky_relu": nn.LeakyReLU,
    "elu": nn.ELU,
}


def mlp(
    in_dim: int, out_dim: int, hidden_sizes: Sequence[int] = (64, 64), activation: str = "tanh"
) -> nn.Sequential:
    """A multilayer perceptron ``in_dim -> hidden... -> out_dim`` with no output activation."""
    if activation not in ACTIVATIONS:
        raise ValueError(f"activation: {activation!r} is not one of {sorted(ACTIVATIONS)}")
    layers: list[nn.Module] = []
    last = in_dim
    for width in hidden_sizes:
        layers += [nn.Linear(last, width), ACTIVATIONS[activation]()]
        last = width
    layers.append(nn.Linear(last, out_dim))
    return nn.Sequential(*layers)


def flat_dim(shape: Sequence[int]) -> int:
    """Number of elements of one observation of ``shape``."""
    return int(torch.Size(shape).numel())
