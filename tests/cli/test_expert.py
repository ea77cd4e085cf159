"""``apprentice expert train|presets|config`` (:mod:`apprentice.cli.expert`)."""

from __future__ import annotations

from pathlib import Path

from cli_helpers import assert_user_error, ok, read_json, run_cli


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
