"""The ``apprentice`` command, run in this process as the console script runs it.

:func:`run_cli` calls :func:`apprentice.cli.main` with the arguments, in a working folder, with its
output captured and its exit status returned, as a shell would see them; that saves each call the
seconds a new Python spends importing torch. A few tests run the real console script in a
subprocess (:func:`run_process`) to show the two agree. Datasets that several tests only read are
made once per module. Most tests give ``--out`` as an absolute path; the tests named
``*_relative_*`` cover the relative paths a user types at a shell.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pytest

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


# --- shared datasets -------------------------------------------------------------------------


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("cli")


@pytest.fixture(scope="module")
def demos(workdir: Path) -> tuple[Path, Completed, Any]:
    """A 3-episode scripted CartPole dataset; (folder, the collect call, its --json)."""
    folder = workdir / "demos"
    proc = ok(
        collect(
            workdir,
            folder,
            "--json",
            "collect.json",
            "--description",
            "test demos",
            "--author",
            "Ada",
        )
    )
    return folder, proc, read_json(workdir / "collect.json")


# --- help ------------------------------------------------------------------------------------


def test_help_lists_verbs_in_flow_order(tmp_path: Path) -> None:
    proc = ok(run_process("--help", cwd=tmp_path))  # the console script itself, as a shell runs it
    assert "Usage: apprentice" in proc.stdout
    commands = proc.stdout.split("Commands", 1)[1]
    verbs = re.findall(r"^│ (\w+)\s", commands, re.MULTILINE)
    assert [v for v in verbs if v in ("quickstart", "demos", "eval")] == [
        "quickstart",
        "demos",
        "eval",
    ]


def test_no_arguments_prints_help(tmp_path: Path) -> None:
    proc = ok(run_cli(cwd=tmp_path))
    assert "Usage: apprentice" in proc.stdout


def test_demos_help_lists_its_verbs(tmp_path: Path) -> None:
    proc = ok(run_cli("demos", "--help", cwd=tmp_path))
    verbs = re.findall(r"^│ (\w+)\s", proc.stdout.split("Commands", 1)[1], re.MULTILINE)
    assert set(verbs) >= {"collect", "check", "info", "import", "export"}


def test_version(tmp_path: Path) -> None:
    from apprentice import __version__

    proc = ok(run_cli("--version", cwd=tmp_path))
    assert proc.stdout.strip() == f"apprentice {__version__}"


# --- demos collect / info / check ------------------------------------------------------------


def test_collect_reports_and_writes_dataset(demos: tuple[Path, Any, Any]) -> None:
    folder, proc, summary = demos
    assert (folder / "data" / "metadata.json").is_file()
    assert (folder / "data" / "main_data.hdf5").is_file()
    assert re.search(r"saved 3 episodes \(1500 steps, mean return 500\.00\)", proc.stdout)
    assert summary["path"] == str(folder)
    assert summary["episodes"] == 3
    assert summary["steps"] == 1500
    assert summary["returns"]["mean"] == 500.0
    assert summary["returns"]["min"] == summary["returns"]["max"] == 500.0


def test_info_shows_counts_and_expert(demos: tuple[Path, Any, Any], workdir: Path) -> None:
    folder, _, _ = demos
    proc = ok(run_cli("demos", "info", folder, "--json", "info.json", cwd=workdir))
    assert table_value(proc.stdout, "episodes") == "3"
    assert table_value(proc.stdout, "steps") == "1500"
    assert table_value(proc.stdout, "expert") == "scripted:cartpole"
    assert table_value(proc.stdout, "environment") == "CartPole-v1"
    assert table_value(proc.stdout, "action space") == "Discrete(2)"
    assert table_value(proc.stdout, "episode length (min/mean/max)") == "500 / 500.0 / 500"
    # CartPole-v1's time limit is 500 steps: every scripted episode is truncated, none terminated
    assert table_value(proc.stdout, "terminated / truncated") == "0 / 3"

    info = read_json(workdir / "info.json")
    assert info["episodes"] == 3
    assert info["steps"] == 1500
    assert info["expert"] == "scripted:cartpole"
    assert info["environment"] == "CartPole-v1"
    assert info["path"] == str(folder)
    assert info["dataset id"] == "demos-v0"
    assert info["return (mean ± std)"] == "500.00 ± 0.00"
    assert (info["description"], info["author"]) == ("test demos", "Ada")


def test_check_ok(demos: tuple[Path, Any, Any], workdir: Path) -> None:
    folder, _, _ = demos
    proc = ok(run_cli("demos", "check", folder, "--json", "check.json", cwd=workdir))
    assert proc.stdout.strip() == f"{folder}: ok"
    assert read_json(workdir / "check.json") == []


def test_collect_by_minari_id(tmp_path: Path) -> None:
    proc = ok(collect(tmp_path, "mytest/cartpole-v0", episodes=2))
    folder = tmp_path / "minari" / "mytest" / "cartpole-v0"
    assert (folder / "data" / "metadata.json").is_file()
    assert not (tmp_path / "mytest").exists(), "an id must not be saved as a folder in cwd"
    assert "saved 2 episodes" in proc.stdout

    info = ok(run_cli("demos", "info", "mytest/cartpole-v0", "--json", "i.json", cwd=tmp_path))
    assert table_value(info.stdout, "dataset id") == "mytest/cartpole-v0"
    data = read_json(tmp_path / "i.json")
    assert data["path"] == str(folder)
    assert data["dataset id"] == "mytest/cartpole-v0"
    assert (data["episodes"], data["steps"]) == (2, 1000)


def test_collect_refuses_existing_out_without_overwrite(tmp_path: Path) -> None:
    folder = tmp_path / "demos"
    ok(collect(tmp_path, folder, episodes=2))
    before = (folder / "data" / "main_data.hdf5").read_bytes()

    line = assert_user_error(collect(tmp_path, folder, episodes=1))
    assert "--overwrite" in line
    assert str(folder) in line
    assert (folder / "data" / "main_data.hdf5").read_bytes() == before
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []

    check = ok(run_cli("demos", "check", folder, cwd=tmp_path))
    assert check.stdout.strip().endswith(": ok")
    ok(run_cli("demos", "info", folder, "--json", "i.json", cwd=tmp_path))
    assert read_json(tmp_path / "i.json")["episodes"] == 2

    # and --overwrite does replace it
    ok(collect(tmp_path, folder, "--overwrite", episodes=1))
    ok(run_cli("demos", "info", folder, "--json", "i.json", cwd=tmp_path))
    assert read_json(tmp_path / "i.json")["episodes"] == 1
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_collect_relative_out(tmp_path: Path) -> None:
    """``--out DIR`` as typed at a shell: a path relative to the working directory."""
    proc = ok(collect(tmp_path, "rel-demos", episodes=1))
    assert "saved 1 episodes" in proc.stdout
    assert (tmp_path / "rel-demos" / "data" / "main_data.hdf5").is_file()
    check = ok(run_cli("demos", "check", "rel-demos", cwd=tmp_path))
    assert check.stdout.strip() == "rel-demos: ok"


# --- export / import -------------------------------------------------------------------------


def test_export_import_round_trip(demos: tuple[Path, Any, Any], workdir: Path) -> None:
    folder, _, _ = demos
    npz = workdir / "f.npz"
    proc = ok(run_cli("demos", "export", folder, "--out", npz, cwd=workdir))
    assert f"wrote {npz}" in proc.stdout
    with np.load(npz) as data:
        assert data["obs"].shape == (1500, 4)
        assert data["actions"].shape == (1500, 1)
        assert int(data["episode_starts"].sum()) == 3
        assert data["episode_returns"].tolist() == [500.0, 500.0, 500.0]
        assert data["final_obs"].shape == (3, 4)

    copy = workdir / "imported"
    proc = ok(
        run_cli(
            "demos",
            "import",
            npz,
            "--env",
            "CartPole-v1",
            "--out",
            copy,
            "--expert",
            "scripted:cartpole",
            cwd=workdir,
        )
    )
    assert "imported 3 episodes (1500 steps)" in proc.stdout
    # an apprentice export holds the final observations: nothing is dropped, no note printed
    assert "note:" not in proc.stderr

    ok(run_cli("demos", "info", folder, "--json", "orig.json", cwd=workdir))
    ok(run_cli("demos", "info", copy, "--json", "copy.json", cwd=workdir))
    orig, back = read_json(workdir / "orig.json"), read_json(workdir / "copy.json")
    for key in (
        "episodes",
        "steps",
        "environment",
        "expert",
        "observation space",
        "action space",
        "episode length (min/mean/max)",
        "terminated / truncated",
        "return (mean ± std)",
    ):
        assert back[key] == orig[key], key
    assert back["episodes"] == 3
    assert back["steps"] == 1500
    assert ok(run_cli("demos", "check", copy, cwd=workdir)).stdout.strip().endswith(": ok")


def test_export_refuses_existing_file_mentions_overwrite(tmp_path: Path) -> None:
    """The CLI's way to replace a file is ``--overwrite`` (the Python keyword means nothing here)."""
    folder = tmp_path / "demos"
    ok(collect(tmp_path, folder, episodes=1))
    npz = tmp_path / "f.npz"
    npz.write_bytes(b"keep me")
    line = assert_user_error(run_cli("demos", "export", folder, "--out", npz, cwd=tmp_path))
    assert npz.read_bytes() == b"keep me"
    assert "--overwrite" in line


# --- eval ------------------------------------------------------------------------------------


def test_eval_scripted_expert(tmp_path: Path) -> None:
    proc = ok(
        run_cli(
            "eval",
            "scripted:cartpole",
            "CartPole-v1",
            "--episodes",
            "8",
            "--json",
            "out.json",
            cwd=tmp_path,
        )
    )
    assert table_value(proc.stdout, "mean_return") == "500.0"
    assert table_value(proc.stdout, "episodes") == "8"
    result = read_json(tmp_path / "out.json")
    assert result["mean_return"] == 500.0
    assert result["n_episodes"] == 8
    assert result["returns"] == [500.0] * 8
    assert result["normalized"] is None
    assert result["references"] is None
    assert result["policy"] == "scripted:cartpole"
    assert result["env"] == "CartPole-v1"


@pytest.mark.parametrize(
    "game",
    [{"width": 12}, {"width": 10, "height": 9, "n_humans": 2}],
    ids=["wider", "larger-with-two-humans"],  # the second changes the observation's shape
)
def test_eval_scripted_evader_in_a_larger_game_plays_as_in_train_teams(
    tmp_path: Path, game: dict[str, int]
) -> None:
    from apprentice.envs.pursuit import PursuitConfig
    from apprentice.envs.pursuit.envs import EVAL_SEED, play_games

    games = 40
    env_set = [arg for key, value in game.items() for arg in ("--env-set", f"{key}={value}")]
    ok(
        run_cli(
            *("eval", "scripted:pursuit-evader", "apprentice/PursuitEvasion-v0", *env_set),
            *("--episodes", games, "--envs", games, "--seed", EVAL_SEED, "--json", "out.json"),
            cwd=tmp_path,
        )
    )
    result = read_json(tmp_path / "out.json")
    # train teams' win-rate matrix plays the evader against chase with play_games: one game per
    # copy, game i reset with seed EVAL_SEED + i, as this eval does
    in_teams = play_games(PursuitConfig(**game), "evader", "chase", games).mean()
    assert result["n_episodes"] == games
    assert result["success_rate"] == pytest.approx(in_teams)
    assert 0.0 < in_teams < 1.0  # a real game, not one decided at the start


def test_eval_normalized_with_expert(tmp_path: Path) -> None:
    ok(
        run_cli(
            "eval",
            "scripted:cartpole",
            "CartPole-v1",
            "--episodes",
            "8",
            "--expert",
            "scripted:cartpole",
            "--json",
            "out.json",
            cwd=tmp_path,
        )
    )
    result = read_json(tmp_path / "out.json")
    refs = result["references"]
    assert set(refs) == {"random", "expert"}
    assert refs["expert"] == 500.0
    assert refs["random"] < 100.0  # a random CartPole policy lasts ~20 steps
    assert result["normalized"] == pytest.approx(1.0, abs=1e-9)


def test_eval_normalized_with_reference_returns(tmp_path: Path) -> None:
    ok(
        run_cli(
            "eval",
            "random",
            "CartPole-v1",
            "--episodes",
            "8",
            "--random-return",
            "20",
            "--expert-return",
            "500",
            "--json",
            "out.json",
            cwd=tmp_path,
        )
    )
    result = read_json(tmp_path / "out.json")
    assert result["references"] == {"random": 20.0, "expert": 500.0}
    assert result["n_episodes"] == 8
    assert result["mean_return"] == pytest.approx(sum(result["returns"]) / 8)
    assert result["normalized"] == pytest.approx((result["mean_return"] - 20.0) / 480.0)
    assert math.isfinite(result["normalized"])


# --- user mistakes ---------------------------------------------------------------------------


USER_ERRORS = {
    "unknown env": (["eval", "random", "Foo-v1"], ["Foo-v1"]),
    "unknown env (collect)": (
        ["demos", "collect", "Foo-v1", "--expert", "random", "--out", "x"],
        ["Foo-v1"],
    ),
    "missing dataset": (["demos", "info", "nope-dir"], ["nope-dir"]),
    "missing dataset (check)": (["demos", "check", "nope-dir"], ["nope-dir"]),
    "folder that is no dataset": (["demos", "info", "notpolicy"], ["notpolicy", "not a dataset"]),
    "bad option": (["eval", "random", "CartPole-v1", "--bogus"], ["--bogus"]),
    "unknown verb": (["bogusverb"], ["bogusverb"]),
    "invalid value": (["eval", "random", "CartPole-v1", "--episodes", "0"], ["--episodes"]),
    "invalid value (collect)": (
        ["demos", "collect", "CartPole-v1", "--expert", "random", "--out", "x", "--episodes", "0"],
        ["--episodes"],
    ),
    "scripted expert for the wrong env": (
        ["eval", "scripted:acrobot", "CartPole-v1"],
        ["scripted:acrobot", "Acrobot-v1"],
    ),
    "unknown scripted expert": (["eval", "scripted:nope", "CartPole-v1"], ["scripted:nope"]),
    "scripted evader in a game where the agent plays Team Computer": (
        [
            *("eval", "scripted:pursuit-evader", "apprentice/PursuitEvasion-v0"),
            *("--env-set", "team=computer"),
        ],
        ["scripted:pursuit-evader", "team=computer", "team=human"],
    ),
    "non-policy folder as policy": (
        ["eval", "notpolicy", "CartPole-v1"],
        ["notpolicy", "not a policy folder"],
    ),
    "only --random-return": (
        ["eval", "random", "CartPole-v1", "--random-return", "20"],
        ["--random-return", "--expert-return"],
    ),
    "only --expert-return": (
        ["eval", "random", "CartPole-v1", "--expert-return", "500"],
        ["--random-return", "--expert-return"],
    ),
    "--expert and reference returns": (
        [
            *("eval", "random", "CartPole-v1", "--expert", "random"),
            *("--random-return", "20", "--expert-return", "500"),
        ],
        ["--expert"],
    ),
    "missing npz": (
        ["demos", "import", "missing.npz", "--env", "CartPole-v1", "--out", "x"],
        ["missing.npz"],
    ),
    "import with unknown env": (
        ["demos", "import", "missing.npz", "--env", "Foo-v1", "--out", "x"],
        ["Foo-v1"],
    ),
    "env id naming a module that is not there": (
        ["eval", "random", "nomodule:Bar-v0"],
        ["nomodule:Bar-v0", "install"],
    ),
    "expert train with an unknown algorithm": (
        ["expert", "train", "CartPole-v1", "--algo", "sax", "--out", "x"],
        ["sax", "ppo"],
    ),
    "expert train of a continuous-action learner on discrete actions": (
        ["expert", "train", "CartPole-v1", "--algo", "sac", "--out", "x"],
        ["SAC", "Box", "PPO or DQN"],
    ),
    "expert train with an unknown preset mode": (
        ["expert", "train", "CartPole-v1", "--preset", "fast", "--out", "x"],
        ["--preset 'fast'", "auto", "none"],
    ),
    "expert train with an unknown vectorization": (
        ["expert", "train", "Pendulum-v1", "--vectorize", "threads", "--out", "x"],
        ["--vectorize 'threads'"],
    ),
    "expert train --set of an unknown field": (
        ["expert", "train", "CartPole-v1", "--set", "lr=1", "--out", "x"],
        ["lr", "learning_rate"],
    ),
    "expert train --set with a bad value": (
        ["expert", "train", "CartPole-v1", "--set", "n_epochs=many", "--out", "x"],
        ["n_epochs", "many"],
    ),
    "expert train --set out of range": (
        ["expert", "train", "CartPole-v1", "--set", "gamma=1.5", "--out", "x"],
        ["gamma"],
    ),
    "expert train into a folder that is not a run": (
        ["expert", "train", "CartPole-v1", "--out", "notpolicy"],
        ["notpolicy", "already exists"],
    ),
    "expert train --resume without a checkpoint": (
        ["expert", "train", "CartPole-v1", "--resume", "--out", "x"],
        ["x", "checkpoint"],
    ),
    "expert config of an unknown algorithm": (["expert", "config", "sax"], ["sax"]),
    "--json into a folder": (
        ["eval", "random", "CartPole-v1", "--episodes", "2", "--json", "notpolicy"],
        ["notpolicy"],
    ),
    "quickstart --out onto a file": (
        ["quickstart", "--out", "notpolicy/readme.txt"],
        ["readme.txt"],
    ),
    "collect --overwrite onto a folder that is no dataset": (
        [
            "demos",
            "collect",
            "CartPole-v1",
            "--expert",
            "random",
            "--out",
            "notpolicy",
            "--overwrite",
        ],
        ["notpolicy", "not replaced"],
    ),
    "unknown preset": (
        ["train", "bc", "CartPole-v1", "--demos", "x", "--out", "x", "--preset", "racing"],
        ["--preset", "lane-following"],
    ),
    "env-set without =": (
        ["eval", "random", "CartPole-v1", "--env-set", "tracks", "--episodes", "1"],
        ["--env-set", "KEY=VALUE"],
    ),
    "unknown metrics": (
        ["eval", "random", "CartPole-v1", "--metrics", "laps", "--episodes", "1"],
        ["--metrics", "driving"],
    ),
    "plot without driving metrics": (
        ["eval", "random", "CartPole-v1", "--plot", "x.png", "--episodes", "1"],
        ["--plot", "--metrics driving"],
    ),
    "render to a video": (
        ["eval", "random", "CartPole-v1", "--render", "x.mp4", "--episodes", "1"],
        ["GIF"],
    ),
}


@pytest.fixture(scope="module")
def mistakes_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("mistakes")
    (folder / "notpolicy").mkdir()
    (folder / "notpolicy" / "readme.txt").write_text("not a policy\n")
    return folder


@pytest.mark.parametrize(("args", "words"), USER_ERRORS.values(), ids=USER_ERRORS.keys())
def test_user_mistake_is_one_line_exit_2(
    args: list[str], words: list[str], mistakes_dir: Path
) -> None:
    proc = run_cli(*args, cwd=mistakes_dir)
    line = assert_user_error(proc)
    assert proc.stdout.strip() == ""
    for word in words:
        assert word in line
    assert not (mistakes_dir / "x").exists()


# --- demos check on a broken dataset ---------------------------------------------------------


def _replace(group: Any, name: str, data: np.ndarray) -> None:
    del group[name]
    group.create_dataset(name, data=data)


@pytest.mark.parametrize(
    ("field", "value"),
    [("observations", np.nan), ("observations", np.inf), ("actions", 7), ("rewards", np.nan)],
)
def test_every_verb_that_reads_demonstrations_refuses_values_no_learner_can_use(
    tmp_path: Path, field: str, value: float
) -> None:
    import h5py

    folder, saved = tmp_path / "demos", tmp_path / "saved-run"
    ok(collect(tmp_path, folder, episodes=2))
    budget = ("--set", "epochs=1", "--eval-episodes", "1")
    ok(
        run_cli(
            "train", "bc", "CartPole-v1", "--demos", folder, "--out", saved, *budget, cwd=tmp_path
        )
    )
    with h5py.File(folder / "data" / "main_data.hdf5", "r+") as h5:
        data = h5["episode_1"][field][()]
        data[3] = value
        _replace(h5["episode_1"], field, data)
    before = {p.relative_to(tmp_path): p.stat().st_mtime_ns for p in tmp_path.rglob("*")}
    verbs = [
        ["train", "bc", "CartPole-v1", "--demos", folder, "--out", tmp_path / "bc"],
        ["train", "bc", "CartPole-v1", "--demos", folder, "--out", saved, "--overwrite"],
        ["train", "gail", "CartPole-v1", "--demos", folder, "--out", tmp_path / "gail"],
        ["train", "dagger", "CartPole-v1", "--demos", folder, "--out", tmp_path / "dagger"],
        ["demos", "info", folder],
        ["demos", "export", folder, "--out", tmp_path / "x.npz"],
        ["demos", "filter", folder, "--min-return", "0", "--out", tmp_path / "kept"],
    ]
    for args in verbs:
        line = assert_user_error(run_cli(*args, cwd=tmp_path))
        assert f"{folder}, episode 1: {field}:" in line, line
        assert "demos check" in line
    assert {p.relative_to(tmp_path): p.stat().st_mtime_ns for p in tmp_path.rglob("*")} == before
    # demos check still lists every problem
    assert run_cli("demos", "check", folder, cwd=tmp_path).returncode == 2


def test_import_of_a_file_that_is_no_npz_is_one_line(tmp_path: Path) -> None:
    for name, content in (("zip.npz", b"PK\x03\x04 truncated"), ("text.npz", b"obs,actions\n")):
        (tmp_path / name).write_bytes(content)
        args = ("demos", "import", tmp_path / name, "--env", "CartPole-v1", "--out", "x")
        line = assert_user_error(run_cli(*args, cwd=tmp_path))
        assert name in line and "not a readable .npz" in line
    assert not (tmp_path / "x").exists()
    proc = run_process(
        "demos", "import", tmp_path / "zip.npz", "--env", "CartPole-v1", "--out", "x", cwd=tmp_path
    )
    assert_user_error(proc)  # the console script itself: one line, exit 2, no traceback


def test_check_names_every_problem(tmp_path: Path) -> None:
    import h5py

    folder = tmp_path / "broken"
    ok(collect(tmp_path, folder, episodes=4))
    with h5py.File(folder / "data" / "main_data.hdf5", "r+") as h5:
        obs = h5["episode_0/observations"][()]
        obs[3, 1] = np.nan
        h5["episode_0/observations"][...] = obs

        actions = h5["episode_1/actions"][()]
        actions[5] = 7  # CartPole's actions are Discrete(2)
        h5["episode_1/actions"][...] = actions

        ep2 = h5["episode_2"]
        _replace(ep2, "observations", ep2["observations"][()][:-1])

        ep3 = h5["episode_3"]
        for name in ("actions", "rewards", "terminations", "truncations"):
            _replace(ep3, name, ep3[name][()][:0])
        _replace(ep3, "observations", ep3["observations"][()][:1])

    proc = run_cli("demos", "check", folder, "--json", "problems.json", cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert not proc.stdout.strip().endswith(": ok")

    text = " ".join(proc.stderr.split())  # independent of how the console wraps lines
    for expected in (
        r"episode 0: observations: NaN",
        r"episode 1: actions: outside Discrete\(2\)",
        r"episode 2: observations: .*final observation",
        r"episode 3: actions: empty",
    ):
        assert re.search(expected, text), f"{expected!r} not in\n{proc.stderr}"
    assert "4 problem(s)" in text

    problems = read_json(tmp_path / "problems.json")
    by_where = {p["where"]: p for p in problems}
    assert len(problems) == 4, problems
    assert set(by_where) == {"episode 0", "episode 1", "episode 2", "episode 3"}
    assert by_where["episode 0"]["field"] == "observations"
    assert "NaN" in by_where["episode 0"]["message"]
    assert "(at 3)" in by_where["episode 0"]["message"]
    assert by_where["episode 1"]["field"] == "actions"
    assert "outside" in by_where["episode 1"]["message"]
    assert "(at 5)" in by_where["episode 1"]["message"]
    assert by_where["episode 2"]["field"] == "observations"
    assert "final observation" in by_where["episode 2"]["message"]
    assert "empty" in by_where["episode 3"]["message"]


def test_check_prints_one_line_per_problem(tmp_path: Path) -> None:
    """Each problem is one ``DATASET: episode N: field: message`` line, whatever its length."""
    import h5py

    folder = tmp_path / "a-dataset-folder-with-a-rather-long-name-as-real-paths-often-have"
    ok(collect(tmp_path, folder, episodes=1))
    with h5py.File(folder / "data" / "main_data.hdf5", "r+") as h5:
        ep = h5["episode_0"]
        _replace(ep, "observations", ep["observations"][()][:-1])

    proc = run_cli("demos", "check", folder, cwd=tmp_path)
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert lines == [
        f"{folder}: episode 0: observations: 500 for 500 actions: the final observation is missing",
        f"{folder}: 1 problem(s)",
    ]


# --- expert train ----------------------------------------------------------------------------


def test_expert_train_collect_resume(tmp_path: Path) -> None:
    run = tmp_path / "run"
    args = ["expert", "train", "CartPole-v1", "--algo", "a2c", "--steps", "2000", "--out", run]
    proc = ok(
        run_cli(
            *args, "--set", "n_envs=4", "--eval-episodes", "3", "--json", "t.json", cwd=tmp_path
        )
    )
    assert "a2c on CartPole-v1:" in proc.stdout
    summary = read_json(tmp_path / "t.json")
    assert summary == read_json(run / "train.json")
    assert summary["algo"] == "a2c" and summary["config"]["n_envs"] == 4
    assert summary["env_steps"] >= 2000 and summary["eval"]["episodes"] == 3
    assert {p.name for p in run.iterdir()} >= {"policy", "checkpoint", "runs", "train.json"}
    assert any((run / "runs").glob("*/events.out.tfevents*"))
    # the run folder is an expert for demos collect
    ok(
        run_cli(
            "demos",
            "collect",
            "CartPole-v1",
            "--expert",
            run,
            "--episodes",
            "2",
            "--out",
            "d",
            cwd=tmp_path,
        )
    )
    # a second train into it needs --overwrite; a finished run has nothing to resume
    assert "--overwrite" in assert_user_error(run_cli(*args, cwd=tmp_path))
    resume = ["expert", "train", "CartPole-v1", "--out", run, "--resume"]
    assert "finished" in assert_user_error(run_cli(*resume, cwd=tmp_path))
    # --overwrite replaces the whole run, not a mix of old and new
    ok(
        run_cli(
            *args[:3],
            "--algo",
            "ppo",
            "--steps",
            "1024",
            "--out",
            run,
            "--overwrite",
            "--set",
            "n_envs=4",
            "--eval-episodes",
            "2",
            cwd=tmp_path,
        )
    )
    assert read_json(run / "train.json")["algo"] == "ppo"
    assert read_json(run / "checkpoint" / "learner.json")["algo"] == "ppo"
    assert read_json(run / "policy" / "config.json")["kind"] == "torch"


def test_expert_train_resumes_an_interrupted_run(tmp_path: Path) -> None:
    from apprentice.rl import A2C, A2CConfig

    run = tmp_path / "run"
    learner = A2C(A2CConfig(n_envs=4), seed=3)

    def interrupt(lrn: A2C, metrics: dict[str, float]) -> bool:
        if lrn.env_steps < 1000:
            return True
        lrn.save(run / "checkpoint")  # what --checkpoint-every leaves behind, mid-run
        return False

    learner.learn("CartPole-v1", 4000, callback=interrupt, progress=False)
    saved = read_json(run / "checkpoint" / "learner.json")
    assert 1000 <= saved["env_steps"] < 4000 and saved["span"] == [0, 4000]
    base = ["expert", "train", "CartPole-v1", "--out", run, "--resume"]
    assert "--algo" in assert_user_error(run_cli(*base, "--algo", "ppo", cwd=tmp_path))
    assert "--steps" in assert_user_error(run_cli(*base, "--steps", "10", cwd=tmp_path))
    ok(run_cli(*base, "--eval-episodes", "2", cwd=tmp_path))
    summary = read_json(run / "train.json")
    assert summary["algo"] == "a2c" and summary["seed"] == 3
    assert 4000 <= summary["env_steps"] < 4000 + 4 * 8
    assert read_json(run / "checkpoint" / "learner.json")["span"] is None  # finished


def test_expert_train_over_a_run_interrupted_before_its_first_checkpoint(tmp_path: Path) -> None:
    run = tmp_path / "run"
    (run / "runs" / "ppo-early").mkdir(parents=True)  # all such a run leaves behind
    args = ["expert", "train", "CartPole-v1", "--steps", "512", "--out", run, "--set", "n_envs=4"]
    assert "--overwrite" in assert_user_error(run_cli(*args, cwd=tmp_path))
    ok(run_cli(*args, "--overwrite", "--eval-episodes", "2", cwd=tmp_path))
    assert read_json(run / "train.json")["algo"] == "ppo"


def test_expert_train_uses_the_task_preset_and_says_so(tmp_path: Path) -> None:
    run = tmp_path / "pendulum"
    args = [
        "expert",
        "train",
        "Pendulum-v1",
        "--steps",
        "300",
        "--out",
        run,
        "--eval-episodes",
        "1",
    ]
    proc = ok(
        run_cli(*args, "--set", "learning_starts=200", "--set", "hidden_sizes=16", cwd=tmp_path)
    )
    assert "preset: Pendulum-v1/sac (300 steps) from rl-zoo hyperparams/sac.yml" in proc.stderr
    summary = read_json(run / "train.json")
    assert summary["algo"] == "sac" and summary["figures"]["preset"] == "Pendulum-v1/sac"
    # the preset's learning rate, then --set over the preset's learning_starts
    assert (
        summary["config"]["learning_rate"] == 1e-3 and summary["config"]["learning_starts"] == 200
    )
    assert read_json(run / "args.json")["preset"] == "Pendulum-v1/sac"
    none = tmp_path / "none"
    args = [
        "expert",
        "train",
        "Pendulum-v1",
        "--steps",
        "300",
        "--out",
        none,
        "--eval-episodes",
        "1",
    ]
    proc = ok(run_cli(*args, "--preset", "none", "--set", "hidden_sizes=16", cwd=tmp_path))
    assert "preset: default/sac (300 steps) from safe defaults" in proc.stderr
    assert read_json(none / "train.json")["config"]["learning_rate"] == 3e-4


def test_expert_presets_lists_the_tasks(tmp_path: Path) -> None:
    proc = ok(run_cli("expert", "presets", cwd=tmp_path))
    for text in ("LunarLander-v3", "Hopper-v5", "td3", "dqn"):
        assert text in proc.stdout


def test_expert_config_lists_fields(tmp_path: Path) -> None:
    proc = ok(run_cli("expert", "config", "ppo", cwd=tmp_path))
    for field in ("clip_range", "n_epochs", "learning_rate", "normalize_obs"):
        assert field in proc.stdout


# --- quickstart ------------------------------------------------------------------------------


def _check_quickstart(proc: Completed, out: Path) -> None:
    ok(proc)
    assert re.search(r"^│ random\s+│", proc.stdout, re.MULTILINE), proc.stdout
    assert re.search(r"^│ expert\b", proc.stdout, re.MULTILINE), proc.stdout
    match = re.search(r"demonstrations: 10 episodes, (\d+) steps", proc.stdout)
    assert match is not None and int(match.group(1)) >= 4750, proc.stdout  # a PPO expert

    results = read_json(out / "results.json")
    rows = {row["policy"].split()[0]: row for row in results["rows"]}
    assert set(rows) == {"random", "expert", "bc", "dagger", "gail", "airl"}
    assert rows["random"]["normalized"] == 0.0
    assert rows["expert"]["normalized"] == 1.0
    assert rows["expert"]["return"] >= 475.0  # PPO trained by the quickstart
    # imitators of the 10 demonstrations (gail and airl: of the first), saved beside the expert
    for name in ("bc", "dagger", "gail", "airl"):
        assert rows[name]["normalized"] >= 0.9, rows[name]
        assert rows[name]["train_s"] > 0
        assert (out / name / "config.json").is_file()
    for name in ("gail", "airl"):
        assert read_json(out / f"{name}-reward" / "config.json")["source"] == name
    assert rows["random"]["return"] < rows["expert"]["return"]
    assert results["demos"]["episodes"] == 10

    events = [p.name for p in (out / "runs").glob("*/*")]
    assert any(name.startswith("events.out.tfevents") for name in events), events
    assert (out / "demos" / "data" / "main_data.hdf5").is_file()


def test_quickstart_relative_out(tmp_path: Path) -> None:
    # one full run: a relative --out is the harder case; an absolute one resolves trivially
    _check_quickstart(run_cli("quickstart", "--out", "Q", cwd=tmp_path), tmp_path / "Q")


# --- lane following: collect with the simulator expert, driving metrics, paths, a GIF ---------


def test_lane_following_collect_eval_driving_plot_and_render(tmp_path: Path) -> None:
    lane = "apprentice/LaneFollowing-v0"
    proc = ok(
        run_cli(
            "demos",
            "collect",
            lane,
            "--expert",
            "scripted:pure-pursuit",
            "--out",
            tmp_path / "d",
            "--episodes",
            "2",
            "--envs",
            "2",
            "--env-set",
            "seconds=0.5",
            cwd=tmp_path,
        )
    )
    assert "saved 2 episodes (50 steps" in proc.stdout
    ok(
        run_cli(
            "train",
            "bc",
            lane,
            "--demos",
            tmp_path / "d",
            "--out",
            tmp_path / "bc",
            "--preset",
            "lane-following",
            "--set",
            "epochs=2",
            "--eval-episodes",
            "1",
            cwd=tmp_path,
        )
    )
    trained = read_json(tmp_path / "bc" / "train.json")
    assert trained["config"]["learning_rate"] == 1e-3  # the preset's
    assert trained["config"]["epochs"] == 2  # --set wins over the preset
    ok(
        run_cli(
            "eval",
            "scripted:pure-pursuit",
            lane,
            "--metrics",
            "driving",
            "--episodes",
            "2",
            "--env-set",
            "tracks=eval",
            "--env-set",
            "seconds=1",
            "--plot",
            tmp_path / "p.png",
            "--render",
            tmp_path / "r.gif",
            "--json",
            tmp_path / "e.json",
            cwd=tmp_path,
        )
    )
    data = read_json(tmp_path / "e.json")
    assert len(data["episodes"]) == 2 and data["episodes"][0]["track"] >= 1_000_000
    assert data["median"]["survival_time"] == pytest.approx(1.0)
    assert data["median"]["infractions"] == 0.0 and data["median"]["distance"] > 1.0
    assert (tmp_path / "p.png").stat().st_size > 0 and (tmp_path / "r.gif").stat().st_size > 0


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


def test_highway_merge_collect_and_eval_metrics(tmp_path: Path) -> None:
    proc = collect_merge(tmp_path)
    assert "saved 2 episodes" in proc.stdout
    ok(
        run_cli(
            "eval",
            "scripted:idm-mobil",
            "merge-v0",
            "--metrics",
            "highway",
            "--episodes",
            "3",
            "--json",
            tmp_path / "h.json",
            cwd=tmp_path,
        )
    )
    data = read_json(tmp_path / "h.json")
    assert data["summary"]["collision_rate"] == 0.0 and data["summary"]["merge_rate"] == 1.0
    assert len(data["episodes"]) == 3
    # feature MaxEnt IRL needs the features recorded with the demonstrations
    line = assert_user_error(train_feature_maxent(tmp_path))
    assert "info['features']" in line and "--features" in line


def test_highway_feature_maxent_from_collect_to_a_retrained_expert(tmp_path: Path) -> None:
    """Tiny sizes: the CLI path of feature MaxEnt IRL, its saved reward and RL on that reward."""
    collect_merge(tmp_path, "--features", "driving", "--deterministic")
    sizes = ["iterations=2", "rl_steps=64", "mc_episodes=1", "n_envs=2"]
    ok(train_feature_maxent(tmp_path, *(a for item in sizes for a in ("--set", item))))
    record = read_json(tmp_path / "irl" / "train.json")
    assert record["figures"]["iterations"] == 2 and len(record["figures"]["gaps"]) == 2
    assert set(record["figures"]["weights"]) == {
        "speed",
        "lane",
        "headway",
        "crashed",
        "on_merge_lane",
    }
    assert record["figures"]["expert_features"]["crashed"] == 0.0
    assert (tmp_path / "irl" / "curve.png").stat().st_size > 0
    config = read_json(tmp_path / "irl" / "reward" / "config.json")
    assert config["kind"] == "feature-reward" and config["features"] == "driving"
    ok(
        run_cli(
            "expert",
            "train",
            "merge-v0",
            "--reward",
            tmp_path / "irl" / "reward",
            "--steps",
            "64",
            "--set",
            "n_envs=2",
            "--eval-episodes",
            "1",
            "--out",
            tmp_path / "rl",
            cwd=tmp_path,
        )
    )
    assert read_json(tmp_path / "rl" / "train.json")["env_steps"] >= 64
