"""``apprentice demos collect|info|check|export|import|filter`` (:mod:`apprentice.cli.demos`).

Datasets that several tests only read are made once per module.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cli_helpers import (
    Completed,
    assert_user_error,
    collect,
    ok,
    read_json,
    run_cli,
    run_process,
    table_value,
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


def test_demos_help_lists_its_verbs(tmp_path: Path) -> None:
    proc = ok(run_cli("demos", "--help", cwd=tmp_path))
    verbs = re.findall(r"^│ (\w+)\s", proc.stdout.split("Commands", 1)[1], re.MULTILINE)
    assert set(verbs) >= {"collect", "check", "info", "import", "export"}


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
