"""Gymnasium spaces to and from JSON, with Minari's serializer (the format its datasets use)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from apprentice.errors import DataError


def space_to_json(space: gym.Space[Any]) -> str:
    """A JSON string describing ``space``."""
    from minari.serialization import serialize_space

    try:
        text: str = serialize_space(space)
    except NotImplementedError as exc:
        raise DataError(f"cannot save a {type(space).__name__} space ({exc})") from exc
    return text


def space_from_json(text: str | dict[str, Any], where: str) -> gym.Space[Any]:
    """The space described by ``text``; ``where`` names the file or field for the error."""
    from minari.serialization import deserialize_space

    try:
        space: gym.Space[Any] = deserialize_space(text)
    except (KeyError, ValueError, TypeError, NotImplementedError) as exc:
        raise DataError(f"{where}: unreadable space description ({exc})") from exc
    return space
