"""``apprentice train`` (:mod:`apprentice.cli.train`), the tests not in the imitation and IRL
folders' ``test_train_cli.py``: feature MaxEnt IRL on highway-env's merge.
"""

from __future__ import annotations

from pathlib import Path

from cli_helpers import collect_merge, ok, read_json, run_cli, train_feature_maxent


def test_highway_feature_maxent_from_collect_to_a_retrained_expert(tmp_path: Path) -> None:
    """Tiny sizes: the CLI path of feature MaxEnt IRL, its saved reward and RL on that reward."""
    collect_merge(tmp_path, "--features", "driving", "--deterministic")
    sizes = ["iterations=2", "rl_steps=64", "mc_episodes=1", "n_envs=2", "learner.n_steps=16"]
    ok(train_feature_maxent(tmp_path, *(a for item in sizes for a in ("--set", item))))
    record = read_json(tmp_path / "irl" / "train.json")
    assert record["figures"]["iterations"] == 2 and len(record["figures"]["gaps"]) == 2
    assert record["figures"]["learner"]["algo"] == "ppo"
    assert record["figures"]["learner"]["n_steps"] == 16  # --set learner.* reaches the loop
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
            "--set",
            "n_steps=32",  # one rollout of the 64 steps (the safe defaults' 256 would be 512)
            "--eval-episodes",
            "1",
            "--out",
            tmp_path / "rl",
            cwd=tmp_path,
        )
    )
    assert read_json(tmp_path / "rl" / "train.json")["env_steps"] == 64
