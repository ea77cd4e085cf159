import importlib
import os
from typing import Any

import pytest
import torch

# Small networks train faster on one thread than on two on this class of machine; the suite's
# results do not depend on it (each test fixes its own seeds).
torch.set_num_threads(1)
# The suite runs one worker per core (pytest-xdist): a CNN that took every core would fight the
# other worker for it (1.8x slower), so the learners' automatic thread count is capped at one.
os.environ.setdefault("APPRENTICE_THREADS", "1")


@pytest.fixture
def apprenticeship_envs(monkeypatch: pytest.MonkeyPatch) -> list[dict[str, Any]]:
    """The keyword arguments of every env apprenticeship learning makes, in order."""
    module = importlib.import_module("apprentice.irl.apprenticeship")  # not the function
    made: list[dict[str, Any]] = []

    def spying(real: Any) -> Any:
        def spy(env_id: str, *args: Any, **kwargs: Any) -> Any:
            made.append(kwargs)
            return real(env_id, *args, **kwargs)

        return spy

    for name in ("make", "make_vec"):
        monkeypatch.setattr(module, name, spying(getattr(module, name)))
    return made
