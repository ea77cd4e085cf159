"""Files: reading the ones a user gives, and replacing them without ever leaving one half written.

:func:`read_text` and :func:`read_json` read a file a user gave (a suite, a run folder's records,
a dataset's metadata) and turn one that is not what it should be (a PNG, text in another
encoding, a syntax error) into a :class:`~apprentice.errors.DataError` that names the file and
says what to do: the CLI's one line, never a traceback.
"""

from __future__ import annotations

import json
import shutil
import uuid
from pathlib import Path
from typing import Any

from apprentice.errors import DataError


def read_text(path: Path, *, what: str, hint: str) -> str:
    """The text of ``path``, read as UTF-8.

    Args:
        path: the file.
        what: what the file should be, for the error: ``"a TOML file"``.
        hint: what the user should do instead, for the error.

    Raises:
        DataError: naming ``path``, when its bytes are not UTF-8 text (a binary file, another
            encoding). A missing file raises :class:`FileNotFoundError`, as ``open`` does.
    """
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        byte = exc.object[exc.start : exc.start + 1].hex()
        raise DataError(
            f"{path}: not {what} (byte 0x{byte} at offset {exc.start} is not UTF-8 text); {hint}"
        ) from None


def read_json(path: Path, *, hint: str) -> Any:
    """The JSON value in ``path``; a :class:`DataError` naming it when it is not JSON text."""
    text = read_text(path, what="a JSON file", hint=hint)
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise DataError(f"{path}: not valid JSON ({exc}); {hint}") from None


def replace_folder(new: Path, target: Path) -> None:
    """Move the complete folder ``new`` to ``target``, replacing what is there.

    The old ``target`` is moved aside first and deleted only once ``new`` is in place; if the move
    fails, the old folder is put back.
    """
    if not target.exists():
        new.rename(target)
        return
    backup = target.parent / f".{target.name}.old-{uuid.uuid4().hex[:8]}"
    target.rename(backup)
    try:
        new.rename(target)
    except BaseException:
        backup.rename(target)
        raise
    shutil.rmtree(backup)


def write_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` so that a reader sees the old file or the new, never half."""
    tmp = path.parent / f".{path.name}.partial-{uuid.uuid4().hex[:8]}"
    try:
        tmp.write_text(text)
        tmp.replace(path)
    finally:
        if tmp.exists():
            tmp.unlink()
