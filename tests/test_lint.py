"""The code is ruff- and mypy-clean: checked here so that CI enforces it."""

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def run(*args):
    return subprocess.run(args, cwd=ROOT, capture_output=True, text=True)


@pytest.mark.parametrize(
    "command",
    [
        ["ruff", "check", "src", "tests", "benchmarks", "docs/_hooks"],
        ["ruff", "format", "--check", "src", "tests", "benchmarks", "docs/_hooks"],
    ],
    ids=["ruff-check", "ruff-format"],
)
def test_ruff(command):
    assert shutil.which("ruff"), "ruff is not installed: pip install -e '.[test]'"
    result = run(*command)
    assert result.returncode == 0, result.stdout + result.stderr


def test_mypy_strict():
    result = run(sys.executable, "-m", "mypy")
    assert result.returncode == 0, result.stdout + result.stderr
