"""The ``apprentice`` command itself (:mod:`apprentice.cli`): its help, its version, and the one
line and exit status 2 of a user mistake, whichever verb it is made with.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from cli_helpers import assert_user_error, ok, run_cli, run_process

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


def test_version(tmp_path: Path) -> None:
    from apprentice import __version__

    proc = ok(run_cli("--version", cwd=tmp_path))
    assert proc.stdout.strip() == f"apprentice {__version__}"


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
