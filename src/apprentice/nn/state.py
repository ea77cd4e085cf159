"""Training state as named tensors, for checkpoints written with safetensors (never pickled)."""

from __future__ import annotations

import torch

__all__ = ["generator_tensor", "load_optimizer_tensors", "optimizer_tensors"]


def optimizer_tensors(optimizer: torch.optim.Optimizer, prefix: str) -> dict[str, torch.Tensor]:
    """An optimizer's per-parameter state as flat named tensors."""
    out: dict[str, torch.Tensor] = {}
    for idx, per_param in optimizer.state_dict()["state"].items():
        for key, value in per_param.items():
            out[f"{prefix}.{idx}.{key}"] = torch.as_tensor(value)
    return out


def load_optimizer_tensors(
    optimizer: torch.optim.Optimizer, tensors: dict[str, torch.Tensor], prefix: str
) -> None:
    """Restore :func:`optimizer_tensors` into ``optimizer`` (its hyperparameters stay)."""
    state: dict[int, dict[str, torch.Tensor]] = {}
    for name, value in tensors.items():
        if name.startswith(prefix + "."):
            idx, key = name[len(prefix) + 1 :].split(".", 1)
            state.setdefault(int(idx), {})[key] = value.clone()
    full = optimizer.state_dict()
    full["state"] = state
    optimizer.load_state_dict(full)


def generator_tensor(generator: torch.Generator) -> torch.Tensor:
    """A torch generator's state as a tensor."""
    return generator.get_state()
