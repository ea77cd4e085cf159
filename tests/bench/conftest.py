"""What the tests of ``apprentice bench`` share: a suite file written in the test's folder."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest


@pytest.fixture
def suite_file(tmp_path: Path) -> Callable[[str], Path]:
    """``suite_file(text)``: ``text`` written to ``tmp_path/suite.toml``, that path."""

    def written(text: str) -> Path:
        (tmp_path / "suite.toml").write_text(text)
        return tmp_path / "suite.toml"

    return written
