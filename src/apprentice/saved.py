"""Saved models: a folder with ``config.json`` and, when there are weights, ``model.safetensors``.

Policies (:mod:`apprentice.nn.policy`) and learned rewards (:mod:`apprentice.rewards.learned`)
are both saved this way: nothing pickled, written into a temporary folder and moved into place
whole, so a reader sees the old model or the new one, never half of either.
"""

from __future__ import annotations

import json
import shutil
import uuid
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from apprentice._fs import replace_folder
from apprentice.errors import DataError, UserError

FORMAT_VERSION = 1
CONFIG_FILE = "config.json"
WEIGHTS_FILE = "model.safetensors"


def write_model(
    folder: Path,
    config: Mapping[str, Any],
    tensors: Mapping[str, Any],
    *,
    overwrite: bool,
    noun: str,
) -> Path:
    """Write ``config`` (with ``format_version``) and ``tensors`` into ``folder``, atomically.

    Refuses to replace an existing folder unless ``overwrite``, and never replaces a folder that
    is not a saved model; ``noun`` ("policy", "reward") names the model in errors.
    """
    if folder.exists() and not overwrite:
        raise UserError(
            f"{folder}: already exists; choose another --out, or pass overwrite=True (--overwrite)"
        )
    if folder.exists() and not (folder / CONFIG_FILE).is_file():
        raise UserError(
            f"{folder}: exists and is not a {noun} folder, so it is not replaced; choose another --out"
        )
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = folder.parent / f".{folder.name}.partial-{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    try:
        full = {"format_version": FORMAT_VERSION, **config}
        (tmp / CONFIG_FILE).write_text(json.dumps(full, indent=2) + "\n")
        if tensors:
            from safetensors.torch import save_file

            save_file({k: v.detach().clone() for k, v in tensors.items()}, tmp / WEIGHTS_FILE)
        replace_folder(tmp, folder)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp)
    return folder


def read_model(folder: Path, *, noun: str, hint: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """``(config, tensors)`` of a folder written by :func:`write_model`.

    Checks that the config is readable and has a ``kind`` and both spaces; ``hint`` tells the
    user what to give instead of a folder that is not a saved ``noun``.
    """
    file = folder / CONFIG_FILE
    if not file.is_file():
        raise UserError(f"{folder}: not a {noun} folder (no {CONFIG_FILE}); {hint}")
    try:
        config = json.loads(file.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise DataError(f"{file}: unreadable {noun} config ({exc})") from exc
    is_dict = isinstance(config, dict)
    problems = [
        f"{key!r} missing or not {what}"
        for key, what, ok in (
            ("kind", "a string", is_dict and isinstance(config.get("kind"), str)),
            (
                "format_version",
                "an integer",
                is_dict and isinstance(config.get("format_version", 1), int),
            ),
            ("observation_space", "a space", is_dict and "observation_space" in config),
            ("action_space", "a space", is_dict and "action_space" in config),
        )
        if not ok
    ]
    if problems:
        raise DataError(f"{file}: unreadable {noun} config ({'; '.join(problems)})")
    if config.get("format_version", 1) > FORMAT_VERSION:
        raise DataError(
            f"{file}: written by a newer apprentice (format {config['format_version']}); upgrade"
        )
    tensors: dict[str, Any] = {}
    weights = folder / WEIGHTS_FILE
    if weights.is_file():
        from safetensors import SafetensorError
        from safetensors.torch import load_file

        try:
            tensors = load_file(weights)
        except (SafetensorError, OSError) as exc:
            raise DataError(f"{weights}: unreadable weights ({exc})") from exc
    return config, tensors


def load_weights(module: Any, tensors: Mapping[str, Any]) -> None:
    """``module.load_state_dict(tensors)``, a :class:`DataError` when they do not match."""
    try:
        module.load_state_dict(dict(tensors))
    except RuntimeError as exc:
        detail = " ".join(str(exc).split())[:300]
        raise DataError(f"model.safetensors does not match config.json ({detail})") from exc
