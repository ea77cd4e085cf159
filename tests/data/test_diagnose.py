"""``demos check --report`` (:mod:`apprentice.data.diagnose`): a dataset's quality."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np

from apprentice.data import Dataset, Trajectory, save_dataset
from apprentice.data.diagnose import diagnose, robust_z
from cli_helpers import assert_user_error, collect, ok, read_json, run_cli

BOX = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)


def _episode(n: int, seed: int, *, actions: np.ndarray | None = None) -> Trajectory:
    rng = np.random.default_rng(seed)
    obs = rng.uniform(-1, 1, size=(n + 1, 2)).astype(np.float32)
    acts = rng.uniform(-0.5, 0.5, size=(n, 2)).astype(np.float32) if actions is None else actions
    return Trajectory(obs=obs, actions=acts, rewards=np.ones(n, np.float32), truncated=True)


def _dataset(trajs: list[Trajectory]) -> Dataset:
    return Dataset.from_trajectories(trajs, observation_space=BOX, action_space=BOX)


def test_the_robust_z_score_ignores_tiny_differences_and_flags_a_far_value() -> None:
    z = robust_z(np.array([500.0, 500.0, 499.0, 500.0, 120.0]))
    assert z[2] < 1 and z[4] > 10  # the scale is at least 5% of the median (25 steps)
    np.testing.assert_allclose(robust_z(np.array([1.0, 2.0, 3.0])), [1 / 1.4826, 0, 1 / 1.4826])


def test_outliers_constant_saturated_and_duplicate_episodes_are_each_named() -> None:
    normal = [_episode(100, seed) for seed in range(6)]
    short = _episode(10, 10)  # episode 6: length (and return) far from the others'
    still = _episode(100, 11, actions=np.full((100, 2), 0.2, np.float32))  # 7
    clipped = _episode(100, 12, actions=np.tile(np.float32([1.0, -0.3]), (100, 1)))  # 8
    found = diagnose(_dataset([*normal, short, still, clipped, normal[2]]), coverage=False)
    by_kind: dict[str, set[int]] = {}
    for f in found.findings:
        by_kind.setdefault(f.kind, set()).update(f.episodes)
    assert {6} <= by_kind["outlier"]
    assert by_kind["constant"] == {7, 8}  # a controller stuck at one output, twice
    assert by_kind["saturated"] == {8}  # and at the action space's bound
    assert by_kind["duplicate"] == {9}  # the copy of episode 2
    messages = " | ".join(map(str, found.findings))
    assert "length: episode(s) 6 (10) far from the median 100" in messages
    assert "duplicate episodes (identical step for step): 2 = 9" in messages
    assert not found.clean and found.coverage is None


def test_a_clean_dataset_is_said_so_in_one_line_with_its_coverage(tmp_path: Path) -> None:
    ok(collect(tmp_path, "demos", episodes=4))  # the scripted CartPole controller
    proc = ok(
        run_cli(
            "demos",
            "check",
            "demos",
            "--report",
            "--plot",
            "report.png",
            "--json",
            "r.json",
            cwd=tmp_path,
        )
    )
    first, plotted = proc.stdout.strip().splitlines()
    assert first.startswith("demos: ok; 4 episodes with no outliers") and "coverage:" in first
    assert plotted.startswith("plot: ") and (tmp_path / "report.png").stat().st_size > 10_000
    report = read_json(tmp_path / "r.json")
    assert report["findings"] == [] and 0 < report["coverage"] < 1  # narrower than random play
    assert report["lengths"] == [500.0] * 4


def test_a_plot_without_the_report_is_refused_before_any_work(tmp_path: Path) -> None:
    ok(collect(tmp_path, "demos", episodes=2))
    line = assert_user_error(run_cli("demos", "check", "demos", "--plot", "p.png", cwd=tmp_path))
    assert "--plot draws the --report" in line and not (tmp_path / "p.png").exists()
    line = assert_user_error(
        run_cli("demos", "check", "demos", "--report", "--plot", "p.jpg", cwd=tmp_path)
    )
    assert "give a .png file" in line


def test_the_report_of_a_saved_dataset_lists_its_findings(tmp_path: Path) -> None:
    trajs = [_episode(50, s) for s in range(5)] + [_episode(50, 1)]  # episode 5 repeats 1
    save_dataset(_dataset(trajs), tmp_path / "d")
    proc = ok(run_cli("demos", "check", "d", "--report", "--no-coverage", cwd=tmp_path))
    lines = proc.stdout.strip().splitlines()
    assert lines[0] == "d: duplicate episodes (identical step for step): 1 = 5"
    assert lines[-1] == "d: 1 finding(s) to look at"
    assert "coverage: not measured (--no-coverage)" in proc.stdout
