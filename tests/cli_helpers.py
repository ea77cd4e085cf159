"""What the tests of the ``apprentice`` command share: the command, run in this process as the
console script runs it.

:func:`run_cli` calls :func:`apprentice.cli.main` with the arguments, in a working folder, with its
output captured and its exit status returned, as a shell would see them; that saves each call the
seconds a new Python spends importing torch. A few tests run the real console script in a
subprocess (:func:`run_process`) to show the two agree. Most tests give ``--out`` as an absolute
path; the tests named ``*_relative_*`` cover the relative paths a user types at a shell. The tests
of each CLI module are in ``tests/cli/test_<module>.py``.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from apprentice.cli import main

TIMEOUT_S = 180


@dataclass(frozen=True)
class Completed:
    """What a shell sees of a finished command: exit status, standard output and error."""

    returncode: int
    stdout: str
    stderr: str


@contextlib.contextmanager
def _environment(cwd: Path, env: dict[str, str]) -> Any:
    saved = {key: os.environ.get(key) for key in env}
    old = Path.cwd()
    os.environ.update(env)
    os.chdir(cwd)
    try:
        yield
    finally:
        os.chdir(old)
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def _env(cwd: Path) -> dict[str, str]:
    return {"APPRENTICE_QUIET": "1", "MINARI_DATASETS_PATH": str(cwd / "minari")}


def run_cli(*args: str | os.PathLike[str], cwd: Path) -> Completed:
    """``apprentice ARGS`` in ``cwd``, quiet, with Minari datasets under ``cwd/minari``."""
    out, err = io.StringIO(), io.StringIO()
    code = 0
    with (
        _environment(cwd, _env(cwd)),
        contextlib.redirect_stdout(out),
        contextlib.redirect_stderr(err),
    ):
        try:
            main([str(a) for a in args])
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else int(exc.code is not None)
    return Completed(code, out.getvalue(), err.getvalue())


def run_process(*args: str | os.PathLike[str], cwd: Path) -> Completed:
    """``python -m apprentice ARGS`` in a new process, as :func:`run_cli` otherwise."""
    proc = subprocess.run(
        [sys.executable, "-m", "apprentice", *map(str, args)],
        cwd=cwd,
        env={**os.environ, **_env(cwd)},
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
        check=False,
    )
    return Completed(proc.returncode, proc.stdout, proc.stderr)


def ok(proc: Completed) -> Completed:
    """Assert the command succeeded, showing its output when it did not."""
    assert proc.returncode == 0, (
        f"exit {proc.returncode}\n--- stdout\n{proc.stdout}\n--- stderr\n{proc.stderr}"
    )
    assert "Traceback" not in proc.stderr
    return proc


def assert_user_error(proc: Completed) -> str:
    """Assert the CLI's contract for a user mistake; return the error line."""
    detail = f"exit {proc.returncode}\n--- stdout\n{proc.stdout}\n--- stderr\n{proc.stderr}"
    assert proc.returncode == 2, detail
    assert "Traceback" not in proc.stderr, detail
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, detail
    assert lines[0].startswith("apprentice: error: "), detail
    assert len(lines[0]) > len("apprentice: error: "), detail
    return lines[0]


def read_json(path: Path) -> Any:
    return json.loads(path.read_text())


def table_value(text: str, key: str) -> str:
    """The value cell of the ``key`` row of a two-column rich table."""
    match = re.search(rf"^│ {re.escape(key)}\s*│\s*(.*?)\s*│$", text, re.MULTILINE)
    assert match is not None, f"no row {key!r} in\n{text}"
    return match.group(1)


def collect(cwd: Path, out: str | Path, *extra: str, episodes: int = 3) -> Completed:
    return run_cli(
        "demos",
        "collect",
        "CartPole-v1",
        "--expert",
        "scripted:cartpole",
        "--episodes",
        str(episodes),
        "--out",
        out,
        *extra,
        cwd=cwd,
    )


def collect_merge(tmp_path: Path, *extra: str) -> Completed:
    """Two idm-mobil episodes of merge-v0 into ``tmp_path/d``."""
    return ok(
        run_cli(
            *("demos", "collect", "merge-v0", "--expert", "scripted:idm-mobil"),
            *("--out", tmp_path / "d", "--episodes", "2", "--envs", "2", *extra),
            cwd=tmp_path,
        )
    )


def train_feature_maxent(tmp_path: Path, *extra: str) -> Completed:
    """``train feature-maxent`` on ``tmp_path/d`` into ``tmp_path/irl``."""
    return run_cli(
        *("train", "feature-maxent", "merge-v0", "--demos", tmp_path / "d"),
        *("--out", tmp_path / "irl", "--eval-episodes", "2", *extra),
        cwd=tmp_path,
    )
