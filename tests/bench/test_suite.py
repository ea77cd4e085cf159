"""Suite files: the shipped ones load, and a mistake is refused in one line before anything runs."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from apprentice.bench import load_suite
from apprentice.bench.suite import Cell
from apprentice.errors import UserError
from cli_helpers import assert_user_error, run_cli

GOOD = """
name = "tiny"
title = "a tiny imitation suite"
kind = "imitation"

[grid]
task = ["CartPole-v1"]
learner = ["bc", "gail"]
demos = [1, 2]
seed = [0, 1]

[quick]
seed = [0]

[settings.gail]
steps = 2048
set = ["learner.n_steps=64", "disc_updates=2"]

[[peers]]
lib = "imitation"
learners = ["gail"]
demos = [1]
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "suite.toml"
    path.write_text(text)
    return path


def test_grid_expands_with_quick_seeds_and_peers(tmp_path: Path) -> None:
    suite = load_suite(write(tmp_path, GOOD))
    cells = suite.cells()
    assert len(cells) == 8  # 1 task x 2 learners x 2 demos x 2 seeds
    assert len(suite.cells(quick=True)) == 4
    assert len(suite.cells(seeds=[0, 1, 2])) == 12
    with_peer = suite.cells(peers=["imitation"])
    peer = [c for c in with_peer if c.params["lib"] == "imitation"]
    assert len(peer) == 2 and all(
        c.params["learner"] == "gail" and c.params["demos"] == 1 for c in peer
    )
    gail = next(c for c in cells if c.params["learner"] == "gail")
    assert gail.settings == {"steps": 2048, "set": ["learner.n_steps=64", "disc_updates=2"]}
    assert next(c for c in cells if c.params["learner"] == "bc").settings == {}
    # keys: the grid point and settings, never the suite's name; distinct per cell
    assert len({c.key for c in with_peer}) == len(with_peer)
    renamed = Cell("other", gail.kind, gail.params, gail.settings)
    assert renamed.key == gail.key
    assert gail.label == "CartPole-v1 gail demos=1 seed=0"


def test_only_keeps_the_named_values_of_an_axis(tmp_path: Path) -> None:
    suite = load_suite(write(tmp_path, GOOD))
    cells = suite.cells(only={"learner": ["gail"], "demos": ["2"]}, peers=["imitation"])
    assert sorted((c.params["learner"], c.params["demos"], c.params["seed"]) for c in cells) == [
        ("gail", 2, 0),
        ("gail", 2, 1),
    ]  # imitation's cells are demos=1 only: none left
    assert [c.key for c in cells] == [
        c.key for c in suite.cells() if c.params["learner"] == "gail" and c.params["demos"] == 2
    ]  # the same cells, so a narrowed run fills the full run's records
    with pytest.raises(UserError, match=r"no axis 'learners' \(its axes: task, learner"):
        suite.cells(only={"learners": ["gail"]})
    with pytest.raises(UserError, match=r"3 not in the grid of suite 'tiny' \(its demos: 1, 2\)"):
        suite.cells(only={"demos": ["3"]})


def test_a_learner_s_tasks_pick_its_cells_and_leave_its_key_alone(tmp_path: Path) -> None:
    text = GOOD.replace('task = ["CartPole-v1"]', 'task = ["CartPole-v1", "Acrobot-v1"]')
    everywhere = load_suite(write(tmp_path, text)).cells()
    only = load_suite(
        write(tmp_path, text.replace("steps = 2048", 'steps = 2048\ntasks = ["Acrobot-v1"]'))
    )
    gail = [c for c in only.cells() if c.params["learner"] == "gail"]
    assert {c.params["task"] for c in gail} == {"Acrobot-v1"} and len(gail) == 4
    assert len([c for c in only.cells() if c.params["learner"] == "bc"]) == 8  # untouched
    assert all("tasks" not in c.settings for c in gail)  # the same cells as the full grid's
    assert {c.key for c in gail} <= {c.key for c in everywhere}


def test_only_on_the_command_line_is_refused_in_one_line_before_anything_runs(
    tmp_path: Path,
) -> None:
    path = write(tmp_path, GOOD)
    proc = run_cli("bench", "run", path, "--only", "learner", "--out", tmp_path / "o", cwd=tmp_path)
    assert "write AXIS=VALUE" in assert_user_error(proc)
    proc = run_cli(
        "bench", "run", path, "--only", "learner=smile", "--out", tmp_path / "o", cwd=tmp_path
    )
    assert "smile not in the grid of suite 'tiny'" in assert_user_error(proc)
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (('task = ["CartPole-v1"]', 'task = ["CartPol-v1"]'), "task 'CartPol-v1'"),
        (('learner = ["bc", "gail"]', 'learner = ["bc", "gial"]'), "learner 'gial'"),
        (('title = "a tiny imitation suite"', 'titel = "x"'), "unknown field 'titel'"),
        (("seed = [0, 1]", "seeds = [0, 1]"), "unknown axis 'seeds'"),
        (("steps = 2048", "stepz = 2048"), "unknown field 'stepz'"),
        (('"disc_updates=2"', '"disc_updatez=2"'), "no field 'disc_updatez'"),
        (('"learner.n_steps=64"', '"learner.n_stepz=64"'), "no field 'n_stepz'"),
        (('kind = "imitation"', 'kind = "imitatoin"'), "unknown kind 'imitatoin'"),
        (("demos = [1, 2]", 'demos = ["one"]'), "'one' is not a int"),
        (('learners = ["gail"]', 'learners = ["gail=smile"]'), "imitation has no 'smile'"),
        (('learners = ["gail"]', 'learners = ["airl"]'), "'airl' is not in the grid"),
        (("[quick]", "[quick"), "not valid TOML"),
        (("steps = 2048", 'steps = 2048\ntasks = ["Pendulum-v1"]'), "tasks: a list of the grid's"),
        (("steps = 2048", 'steps = 2048\ntasks = "CartPole-v1"'), "got 'CartPole-v1'"),
        (
            ('kind = "imitation"', 'kind = "imitation"\nratios = ["train_s"]'),
            "not one of the columns",
        ),
        (
            ('kind = "imitation"', 'kind = "imitation"\ncolumns = ["x"]\nratios = "x"'),
            "ratios is a list",
        ),
    ],
)
def test_a_bad_suite_is_refused_in_one_line(
    tmp_path: Path, change: tuple[str, str], message: str
) -> None:
    old, new = change
    assert old in GOOD
    path = write(tmp_path, GOOD.replace(old, new, 1))
    with pytest.raises(UserError, match=message.replace("(", r"\(")):
        load_suite(path)


def test_ratios_need_a_peer_to_divide_by(tmp_path: Path) -> None:
    alone = GOOD.split("[[peers]]")[0].replace(
        'kind = "imitation"', 'kind = "imitation"\ncolumns = ["x"]\nratios = ["x"]'
    )
    with pytest.raises(UserError, match=r"the suite runs no \[\[peers\]\]"):
        load_suite(write(tmp_path, alone))


NOT_TEXT = {"utf16-garbage": b"\xff\xfe\x00garbage", "png": b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR"}
"""Bytes that are no UTF-8 text: what a user gives when they pick the wrong file."""


@pytest.mark.parametrize("name", ["suite.toml", "figure.png"])
@pytest.mark.parametrize("data", NOT_TEXT.values(), ids=NOT_TEXT.keys())
def test_a_file_that_is_not_text_is_refused_in_one_line_naming_it(
    tmp_path: Path, name: str, data: bytes
) -> None:
    path = tmp_path / name
    path.write_bytes(data)
    out = tmp_path / "out"
    line = assert_user_error(run_cli("bench", "run", path, "--out", out, cwd=tmp_path))
    assert f"{path}: not a suite file" in line and "not UTF-8 text" in line
    assert "classic-imitation" in line  # what to give instead
    assert not out.exists()


def test_the_cli_refuses_a_bad_suite_before_anything_runs(tmp_path: Path) -> None:
    path = write(tmp_path, GOOD.replace('task = ["CartPole-v1"]', 'task = ["CartPol-v1"]'))
    out = tmp_path / "out"
    line = assert_user_error(run_cli("bench", path, "--out", out, cwd=tmp_path))
    assert "suite.toml" in line and "CartPol-v1" in line
    assert not out.exists()  # nothing was started or written
    line = assert_user_error(run_cli("bench", "no-such-suite", cwd=tmp_path))
    assert "classic-imitation" in line  # the shipped suites are listed
    line = assert_user_error(run_cli("bench", "noop", "--seeds", "0,x", cwd=tmp_path))
    assert "--seeds" in line


def test_bench_list_names_the_shipped_suites(tmp_path: Path) -> None:
    proc = run_cli("bench", "list", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "classic-imitation" in proc.stdout and "noop" in proc.stdout


def test_every_shipped_suite_loads_in_a_fresh_interpreter() -> None:
    # what `apprentice bench NAME` does first: nothing imported before but the bench package
    code = (
        "from apprentice.bench import load_suite, shipped\n"
        "names = shipped()\n"
        "assert {'classic-imitation', 'imitation', 'irl-evd', 'noop'} <= set(names)\n"
        "for n in names:\n"
        "    suite = load_suite(n)\n"
        "    assert suite.cells() and suite.cells(quick=True), n\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
