"""Errors a user can act on.

Library code raises :class:`UserError` (or a subclass) for mistakes the caller can fix: a bad
field, a missing file, an unknown environment. The CLI prints such errors as one line and exits
with status 2; anything else is a bug and keeps its traceback.
"""

from __future__ import annotations


class UserError(Exception):
    """A mistake in the caller's input, with a message that says what to do about it."""


class DataError(UserError, ValueError):
    """Data that breaks the demonstration contract (shapes, dtypes, lengths, values)."""


class Note(UserWarning):
    """Something the user should know about a run that is not an error (the CLI prints it)."""
