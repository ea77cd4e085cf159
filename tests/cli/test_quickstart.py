"""``apprentice quickstart`` (:mod:`apprentice.cli.quickstart`): the whole flow on CartPole-v1."""

from __future__ import annotations

import re
from pathlib import Path

from cli_helpers import Completed, ok, read_json, run_cli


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
