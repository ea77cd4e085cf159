"""``apprentice train bc|dagger|smile|gail|airl`` and ``apprentice train config``.

Budgets are tiny (a few BC epochs, one or two rounds of 200 steps): these tests check what the
commands write and refuse, not how well the learners learn.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from safetensors.torch import load_file

import apprentice.runs  # noqa: F401  (registers every algorithm)
from apprentice import registry
from cli_helpers import Completed, assert_user_error, collect, ok, read_json, run_cli

BC_BUDGET = ("--set", "epochs=5", "--eval-episodes", "2", "-q")
ROUND_BUDGET = (
    *("--set", "steps_per_round=200", "--set", "bc.epochs=5"),
    *("--eval-episodes", "2", "-q"),
)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("train")


@pytest.fixture(scope="module")
def demos(workdir: Path) -> Path:
    """A 3-episode scripted CartPole dataset (1500 steps; its metadata names the expert)."""
    folder = workdir / "demos"
    ok(collect(workdir, folder))
    return folder


def cartpole_obs(n: int = 64) -> np.ndarray:
    """A batch of CartPole observations around the upright state, some far from it."""
    rng = np.random.default_rng(0)
    return (rng.normal(size=(n, 4)) * [1.0, 1.0, 0.1, 1.0]).astype(np.float32)


def train(algo: str, cwd: Path, *args: str | Path) -> Completed:
    return run_cli("train", algo, *args, cwd=cwd)


def table_fields(text: str) -> list[str]:
    """The first column of a rich table's rows."""
    return re.findall(r"^│ (\S+)\s+│", text, re.MULTILINE)


# --- help and config -------------------------------------------------------------------------


def _panel(text: str, title: str) -> list[str]:
    """The command names listed in the help panel called ``title``."""
    body = text.split(f"─ {title} ─", 1)[1].split("╰", 1)[0]
    return re.findall(r"^│ ([\w-]+)\s", body, re.MULTILINE)


def test_train_help_lists_commands_by_kind(tmp_path: Path) -> None:
    proc = ok(run_cli("train", "--help", cwd=tmp_path))
    assert _panel(proc.stdout, "Imitation") == registry.names("imitation")
    assert _panel(proc.stdout, "Reward learning") == registry.names("reward")
    assert {"bc", "gail", "dac"} <= set(registry.names("imitation"))
    assert {"maxent", "preferences"} <= set(registry.names("reward"))
    assert _panel(proc.stdout, "Commands") == ["config"]


def test_each_command_takes_the_options_of_its_algorithm(tmp_path: Path) -> None:
    def options(algo: str) -> set[str]:
        return set(
            re.findall(r"(--[a-z-]+)", ok(run_cli("train", algo, "--help", cwd=tmp_path)).stdout)
        )

    shared = {"--out", "--demos", "--expert", "--set", "--seed", "--overwrite", "--eval-episodes"}
    assert shared <= options("bc") and not {"--steps", "--resume"} & options("bc")
    assert {"--resume", "--preset"} <= options("dagger") and "--steps" not in options("dagger")
    assert {"--steps", "--preset"} <= options("gail") and "--resume" not in options("gail")
    assert {"--time", "--target", "--eval-every"} <= options("dac") & options("gail")
    assert not {"--time", "--target"} & (options("bc") | options("dagger"))
    assert "--preset" not in options("maxent")


def test_top_level_help_lists_train(tmp_path: Path) -> None:
    proc = ok(run_cli("--help", cwd=tmp_path))
    verbs = re.findall(r"^│ (\w+)\s", proc.stdout.split("Commands", 1)[1], re.MULTILINE)
    assert "train" in verbs
    assert verbs.index("expert") < verbs.index("demos") < verbs.index("train")


def test_train_config_lists_nested_fields(tmp_path: Path) -> None:
    proc = ok(run_cli("train", "config", "dagger", cwd=tmp_path))
    fields = table_fields(proc.stdout)
    for name in ("rounds", "steps_per_round", "beta_schedule", "bc.learning_rate", "bc.epochs"):
        assert name in fields, proc.stdout
    assert "bc" not in fields  # a nested config is listed by its fields, not as one row
    assert re.search(r"^│ rounds\s+│ 4\s+│", proc.stdout, re.MULTILINE)
    assert re.search(r"^│ bc\.learning_rate\s+│ 0\.003\s+│", proc.stdout, re.MULTILINE)
    bc = table_fields(ok(run_cli("train", "config", "bc", cwd=tmp_path)).stdout)
    assert "learning_rate" in bc and "rounds" not in bc


# --- bc --------------------------------------------------------------------------------------


def test_train_bc(demos: Path, workdir: Path) -> None:
    from apprentice import load_dataset, load_policy

    out = workdir / "bc"
    proc = ok(
        train(
            "bc",
            workdir,
            "CartPole-v1",
            *("--demos", demos, "--out", out, "--expert", "scripted:cartpole"),
            *(*BC_BUDGET, "--json", "bc.json"),
        )
    )
    assert f"policy in {out / 'policy'}" in proc.stdout
    assert proc.stdout.startswith("bc on CartPole-v1: 1500 demonstrated steps, 5 epochs")
    assert len(proc.stdout.strip().splitlines()) == 1

    summary = read_json(out / "train.json")
    assert summary == read_json(workdir / "bc.json")
    assert summary["algo"] == "bc" and summary["env_id"] == "CartPole-v1"
    assert summary["figures"]["bc"]["epochs"] == 5
    assert summary["config"]["epochs"] == 5
    assert summary["demos"]["steps"] == load_dataset(demos).n_steps == 1500
    assert summary["demos"]["episodes"] == 3
    assert summary["env_steps"] == 0
    assert "rounds" not in summary["figures"]
    assert summary["kind"] == "imitation" and summary["reward"] is None
    assert summary["eval"]["episodes"] == 2
    assert isinstance(summary["eval"]["mean_return"], float)
    # --expert scripted:cartpole sets the normalized score's references
    refs = summary["eval"]["references"]
    assert refs["expert"] == 500.0 and refs["random"] < 100.0
    expected = (summary["eval"]["mean_return"] - refs["random"]) / (refs["expert"] - refs["random"])
    assert summary["eval"]["normalized"] == pytest.approx(expected)
    assert summary["policy"] == str(out / "policy")

    assert {p.name for p in out.iterdir()} == {"policy", "runs", "args.json", "train.json"}
    assert list((out / "runs").glob("bc-*/events.out.tfevents*"))
    assert read_json(out / "args.json")["seed"] == 0

    policy = load_policy(out / "policy")
    obs = cartpole_obs()
    actions = policy.act(obs, deterministic=True)
    assert actions.shape == (len(obs),)
    assert set(actions.tolist()) <= {0, 1}
    assert len(set(actions.tolist())) == 2  # pushes both ways, depending on the state


def test_train_bc_scores_against_the_datasets_expert(demos: Path, workdir: Path) -> None:
    out = workdir / "bc-plain"
    proc = ok(train("bc", workdir, "CartPole-v1", "--demos", demos, "--out", out, *BC_BUDGET))
    assert "normalized" in proc.stdout and not proc.stderr.strip()
    summary = read_json(out / "train.json")
    assert summary["expert"] == "scripted:cartpole"  # the one the dataset names
    assert summary["eval"]["references"]["expert"] == 500.0


def test_an_expert_that_is_not_here_costs_only_the_normalized_score(
    demos: Path, workdir: Path
) -> None:
    from apprentice import load_dataset, save_dataset
    from apprentice.data import Dataset

    folder = workdir / "elsewhere"  # recorded by an expert this machine does not have
    trajs = list(load_dataset(demos))
    save_dataset(Dataset.from_trajectories(trajs, env="CartPole-v1", expert="runs/gone"), folder)
    out = workdir / "bc-elsewhere"
    proc = ok(train("bc", workdir, "CartPole-v1", "--demos", folder, "--out", out, *BC_BUDGET))
    assert "normalized" not in proc.stdout
    notes = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(notes) == 1 and notes[0].startswith("note: ") and "runs/gone" in notes[0]
    assert "--expert" in notes[0]
    summary = read_json(out / "train.json")
    assert summary["expert"] is None
    assert summary["eval"]["normalized"] is None and summary["eval"]["references"] is None
    # dagger needs that expert to label, so there it is an error, before --out is touched
    line = assert_user_error(
        train("dagger", workdir, "CartPole-v1", "--demos", folder, "--out", workdir / "dg-x")
    )
    assert "runs/gone" in line and not (workdir / "dg-x").exists()


def test_train_bc_overwrite_replaces_the_run(demos: Path, workdir: Path) -> None:
    out = workdir / "bc-over"
    args = ("CartPole-v1", "--demos", demos, "--out", out, *BC_BUDGET)
    ok(train("bc", workdir, *args))
    line = assert_user_error(train("bc", workdir, *args))
    assert str(out) in line and "--overwrite" in line and "--resume" not in line
    ok(train("bc", workdir, *args, "--overwrite", "--set", "epochs=3", "--seed", "4"))
    summary = read_json(out / "train.json")
    assert summary["figures"]["bc"]["epochs"] == 3 and summary["seed"] == 4
    assert len(list((out / "runs").iterdir())) == 1  # the old run's logs went with it
    # a mistake found while checking the new run costs nothing of the saved one
    before = {p.relative_to(out): p.stat().st_mtime_ns for p in out.rglob("*")}
    for mistake in (("--expert", workdir / "no-such-expert"), ("--set", "loss=mse")):
        assert_user_error(train("bc", workdir, *args, "--overwrite", *mistake))
        assert {p.relative_to(out): p.stat().st_mtime_ns for p in out.rglob("*")} == before


# --- dagger and smile ------------------------------------------------------------------------


def test_train_dagger_uses_the_datasets_expert(demos: Path, workdir: Path) -> None:
    from apprentice import load_dataset, load_policy

    assert load_dataset(demos).metadata.expert == "scripted:cartpole"
    out = workdir / "dagger"
    proc = ok(
        train(
            "dagger",
            workdir,
            *("CartPole-v1", "--demos", demos, "--out", out, "--set", "rounds=1", *ROUND_BUDGET),
        )
    )
    assert "1 rounds, 200 env steps" in proc.stdout
    assert "normalized" in proc.stdout  # the dataset's expert also sets the references
    summary = read_json(out / "train.json")
    assert summary["expert"] == "scripted:cartpole"
    assert read_json(out / "args.json")["expert"] is None  # taken from the dataset, not given
    assert summary["config"]["rounds"] == 1 and summary["config"]["bc"]["epochs"] == 5
    assert [r["round"] for r in summary["figures"]["rounds"]] == [0, 1]
    assert summary["env_steps"] == summary["figures"]["rounds"][1]["env_steps"] == 200
    assert summary["figures"]["rounds"][0]["pairs"] == 1500
    assert summary["figures"]["rounds"][1]["pairs"] == 1500 + 200  # DAgger aggregates the data
    assert summary["eval"]["normalized"] is not None

    rounds = out / "rounds"
    for index in (0, 1):
        assert (
            read_json(rounds / f"round-{index:03d}" / "round.json")
            == summary["figures"]["rounds"][index]
        )
    assert not (rounds / "round-000" / "data").exists()
    labeled = load_dataset(rounds / "round-001" / "data")
    assert labeled.n_steps == 200
    # the labels are the scripted expert's actions in the visited states
    from apprentice.experts import scripted_expert

    meta = labeled.metadata
    expert = scripted_expert("cartpole", meta.observation_space, meta.action_space)
    for traj in labeled:
        assert (expert.act(traj.obs[:-1], deterministic=True) == traj.actions).all()
    assert read_json(rounds / "run.json")["algorithm"] == "dagger"

    # the final policy is the last round's
    obs = cartpole_obs()
    final = load_policy(out / "policy").act(obs, deterministic=True)
    last = load_policy(rounds / "round-001" / "policy").act(obs, deterministic=True)
    np.testing.assert_array_equal(final, last)
    assert list((out / "runs").glob("dagger-*/events.out.tfevents*"))


def test_train_smile_writes_a_mixture(demos: Path, workdir: Path) -> None:
    from apprentice import load_policy
    from apprentice.nn.mixture import MixturePolicy

    out = workdir / "smile"
    ok(
        train(
            "smile",
            workdir,
            *("CartPole-v1", "--demos", demos, "--out", out, "--set", "rounds=1", *ROUND_BUDGET),
        )
    )
    config = read_json(out / "policy" / "config.json")
    assert config["kind"] == "mixture"
    assert len(config["components"]) == 2
    assert config["weights"] == pytest.approx([0.5, 0.5])  # beta = 0.5, one round
    summary = read_json(out / "train.json")
    assert summary["expert"] == "scripted:cartpole"
    assert (
        summary["figures"]["rounds"][1]["pairs"] == 200
    )  # SMILe trains each round on its own labels
    policy = load_policy(out / "policy")
    assert isinstance(policy, MixturePolicy)
    actions = policy.act(cartpole_obs(), deterministic=True)
    assert actions.shape == (64,) and set(actions.tolist()) <= {0, 1}


def test_train_dagger_resume_continues_and_matches_an_uninterrupted_run(
    demos: Path, workdir: Path
) -> None:
    from apprentice import load_policy

    args = ("CartPole-v1", "--demos", demos, "--set", "rounds=2", *ROUND_BUDGET)
    a, b = workdir / "resume-a", workdir / "resume-b"
    ok(train("dagger", workdir, *args, "--out", a))
    ok(train("dagger", workdir, *args, "--out", b))
    # an interruption during round 2: rounds 0 and 1 are finished on disk, nothing else is
    shutil.rmtree(b / "rounds" / "round-002")
    shutil.rmtree(b / "policy")
    (b / "train.json").unlink()
    finished = (b / "rounds" / "round-001" / "round.json").stat().st_mtime_ns

    proc = ok(run_cli("train", "dagger", "--out", b, "--resume", cwd=workdir))
    assert "2 rounds, 400 env steps" in proc.stdout
    assert (b / "rounds" / "round-001" / "round.json").stat().st_mtime_ns == finished  # kept
    assert (b / "rounds" / "round-002" / "round.json").is_file()

    sa, sb = read_json(a / "train.json"), read_json(b / "train.json")
    assert sb["env_steps"] == sa["env_steps"] == 400
    assert sb["config"] == sa["config"] and sb["seed"] == sa["seed"] == 0
    for key in ("round", "pairs", "env_steps"):
        assert [r.get(key) for r in sb["figures"]["rounds"]] == [
            r.get(key) for r in sa["figures"]["rounds"]
        ]
    assert sb["eval"]["mean_return"] == sa["eval"]["mean_return"]

    obs = cartpole_obs()
    np.testing.assert_array_equal(
        load_policy(b / "policy").act(obs, deterministic=True),
        load_policy(a / "policy").act(obs, deterministic=True),
    )
    wa = load_file(a / "policy" / "model.safetensors")
    wb = load_file(b / "policy" / "model.safetensors")
    assert wa.keys() == wb.keys()
    for name in wa:
        assert (wa[name] == wb[name]).all(), name

    # a finished run has nothing to resume; it is left as it was
    line = assert_user_error(run_cli("train", "dagger", "--out", b, "--resume", cwd=workdir))
    assert "finished, nothing to resume" in line and "--overwrite" in line
    assert read_json(b / "train.json") == sb
    # --resume with a different seed than the interrupted run's is refused
    (b / "train.json").unlink()
    line = assert_user_error(
        run_cli("train", "dagger", "--out", b, "--resume", "--seed", "1", cwd=workdir)
    )
    assert "started with seed 0, not 1" in line


# --- user mistakes ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def expertless_demos(demos: Path, workdir: Path) -> Path:
    """The scripted demonstrations, saved again with no expert named."""
    from apprentice import load_dataset, save_dataset
    from apprentice.data import Dataset

    folder = workdir / "expertless"
    trajs = list(load_dataset(demos))
    save_dataset(Dataset.from_trajectories(trajs, env="CartPole-v1", expert=None), folder)
    assert load_dataset(folder).metadata.expert is None
    return folder


def test_dagger_needs_an_expert(expertless_demos: Path, workdir: Path) -> None:
    out = workdir / "no-expert"
    proc = train("dagger", workdir, "CartPole-v1", "--demos", expertless_demos, "--out", out)
    line = assert_user_error(proc)
    assert "--expert" in line and "dagger" in line
    assert not out.exists()


def test_out_exists_without_overwrite(demos: Path, workdir: Path) -> None:
    out = workdir / "taken"
    (out / "rounds").mkdir(parents=True)  # what an interrupted dagger run leaves
    line = assert_user_error(
        train("dagger", workdir, "CartPole-v1", "--demos", demos, "--out", out)
    )
    assert "already exists" in line and "--overwrite" in line and "--resume" in line
    assert [p.name for p in out.iterdir()] == ["rounds"]


def test_overwrite_refuses_a_folder_not_written_by_train(demos: Path, workdir: Path) -> None:
    out = workdir / "foreign"
    out.mkdir()
    (out / "notes.txt").write_text("mine\n")
    line = assert_user_error(
        train("bc", workdir, "CartPole-v1", "--demos", demos, "--out", out, "--overwrite")
    )
    assert "not replaced" in line
    assert (out / "notes.txt").read_text() == "mine\n"


USER_ERRORS = {
    "resume on bc": (["bc", "CartPole-v1", "--demos", "DEMOS", "--resume"], ["--resume", "bc"]),
    "resume without a run": (["dagger", "--resume"], ["args.json"]),
    "missing --demos": (["bc", "CartPole-v1"], ["--demos"]),
    "unknown field": (
        ["bc", "CartPole-v1", "--demos", "DEMOS", "--set", "nosuchfield=1"],
        ["nosuchfield", "BCConfig", "epochs"],
    ),
    "unknown nested field": (
        ["dagger", "CartPole-v1", "--demos", "DEMOS", "--set", "bc.nosuch=1"],
        ["nosuch", "BCConfig", "learning_rate"],
    ),
    "nested field of a plain field": (
        ["dagger", "CartPole-v1", "--demos", "DEMOS", "--set", "rounds.x=1"],
        ["rounds.x", "DAggerConfig"],
    ),
    "bad value": (
        ["dagger", "CartPole-v1", "--demos", "DEMOS", "--set", "rounds=many"],
        ["rounds", "many"],
    ),
    "unknown beta schedule": (
        ["dagger", "CartPole-v1", "--demos", "DEMOS", "--set", "beta_schedule=cosine"],
        ["beta_schedule", "cosine"],
    ),
    "mse on Discrete actions": (
        ["bc", "CartPole-v1", "--demos", "DEMOS", "--set", "loss=mse"],
        ["loss", "mse", "Discrete"],
    ),
    "unknown algorithm for config": (["config", "vail"], ["vail", "bc, dac, dagger"]),
    "resume on gail": (
        ["gail", "CartPole-v1", "--demos", "DEMOS", "--resume"],
        ["--resume", "train gail --help"],
    ),
    "steps on bc": (["bc", "CartPole-v1", "--demos", "DEMOS", "--steps", "5"], ["--steps"]),
    "learner field on bc": (
        ["bc", "CartPole-v1", "--demos", "DEMOS", "--set", "learner.n_envs=2"],
        ["learner", ", ".join(sorted(a.name for a in registry.algorithms() if a.learner)[:-1])],
    ),
    "unknown learner field": (
        ["gail", "CartPole-v1", "--demos", "DEMOS", "--set", "learner.nosuch=2"],
        ["learner.nosuch", "PPOConfig"],
    ),
    "bad reward form": (
        ["airl", "CartPole-v1", "--demos", "DEMOS", "--set", "reward=wgan"],
        ["AIRLConfig.reward", "wgan"],
    ),
    "missing dataset": (["bc", "CartPole-v1", "--demos", "nothere"], ["nothere"]),
}


@pytest.mark.parametrize(("args", "words"), USER_ERRORS.values(), ids=USER_ERRORS.keys())
def test_user_mistake_is_one_line_exit_2(
    args: list[str], words: list[str], demos: Path, tmp_path: Path
) -> None:
    args = [str(demos) if a == "DEMOS" else a for a in args]
    out = [] if args[0] == "config" else ["--out", "run"]
    proc = run_cli("train", *args, *out, cwd=tmp_path)
    line = assert_user_error(proc)
    assert proc.stdout.strip() == ""
    for word in words:
        assert word in line, line


# --- gail and airl ---------------------------------------------------------------------------

ADVERSARIAL_BUDGET = (
    *("--steps", "1024", "--set", "learner.n_envs=4", "--set", "learner.n_steps=128"),
    *("--eval-episodes", "2", "-q"),
)


@pytest.mark.parametrize("algo", ["gail", "airl"])
def test_train_adversarial_saves_policy_and_reward(algo: str, demos: Path, workdir: Path) -> None:
    from apprentice import load_policy
    from apprentice.rewards import load_reward

    out = workdir / algo
    warm = ("--set", "bc.epochs=3")  # setting a field of the optional bc config switches it on
    proc = ok(
        train(
            algo, workdir, "CartPole-v1", "--demos", demos, "--out", out, *warm, *ADVERSARIAL_BUDGET
        )
    )
    assert proc.stdout.startswith(f"{algo} on CartPole-v1: 1500 demonstrated steps, 1024 env steps")
    assert f"reward in {out / 'reward'}" in proc.stdout
    summary = read_json(out / "train.json")
    assert summary["env_steps"] == 1024 and summary["figures"]["learner"]["n_envs"] == 4
    assert summary["config"]["bc"]["epochs"] == 3
    assert summary["start_eval"]["episodes"] == 2  # the BC start, scored as the final policy
    assert "its BC start scored" in proc.stdout
    assert summary["figures"]["learner"]["normalize_obs"] is True  # the built generator's default
    assert summary["eval"]["normalized"] is not None  # the dataset names its expert
    assert {p.name for p in out.iterdir()} == {
        "policy",
        "reward",
        "runs",
        "args.json",
        "train.json",
    }
    reward = load_reward(out / "reward")
    assert reward.source == algo
    obs = cartpole_obs()
    values = reward(obs, np.zeros(len(obs), np.int64), obs, np.zeros(len(obs), bool))
    assert values.shape == (len(obs),) and np.isfinite(values).all()
    assert load_policy(out / "policy").act(obs).shape == (len(obs),)


def test_expert_train_on_a_learned_reward(demos: Path, workdir: Path) -> None:
    out = workdir / "gail-reward"
    ok(train("gail", workdir, "CartPole-v1", "--demos", demos, "--out", out, *ADVERSARIAL_BUDGET))
    expert = workdir / "ppo-on-reward"
    ok(
        run_cli(
            "expert",
            "train",
            "CartPole-v1",
            "--out",
            expert,
            "--reward",
            out / "reward",
            "--steps",
            "512",
            "--set",
            "n_envs=2",
            "--eval-episodes",
            "2",
            "-q",
            cwd=workdir,
        )
    )
    summary = read_json(expert / "train.json")
    assert summary["reward"] == str((out / "reward").resolve())
    assert read_json(expert / "args.json")["reward"] == summary["reward"]  # for --resume
    line = assert_user_error(
        run_cli(
            "expert",
            "train",
            "Acrobot-v1",
            "--out",
            workdir / "x",
            "--reward",
            out / "reward",
            cwd=workdir,
        )
    )
    assert "--reward" in line and "Acrobot-v1" in line
    line = assert_user_error(
        run_cli(
            "expert",
            "train",
            "CartPole-v1",
            "--out",
            workdir / "y",
            "--reward",
            out / "policy",
            cwd=workdir,
        )
    )
    assert "not a learned reward" in line


# --- dac, sqil and iq-learn ------------------------------------------------------------------

OFF_POLICY_BUDGET = (
    *("--steps", "600", "--set", "learner.learning_starts=100"),
    *("--set", "learner.hidden_sizes=32,32", "--set", "checkpoint_every=256"),
    *("--eval-episodes", "2", "-q"),
)


def test_train_off_policy_saves_policy_reward_and_a_checkpoint_that_resumes(
    demos: Path, workdir: Path
) -> None:
    algo = "iq-learn"  # DAC and SQIL share its run contract (apprentice.il.offpolicy)
    from apprentice import load_policy
    from apprentice.rewards import load_reward

    out = workdir / algo
    proc = ok(
        train(algo, workdir, "CartPole-v1", "--demos", demos, "--out", out, *OFF_POLICY_BUDGET)
    )
    assert proc.stdout.startswith(f"{algo} on CartPole-v1: 1500 demonstrated steps, ")
    summary = read_json(out / "train.json")
    assert summary["figures"]["learner"]["algo"] == "dqn"  # auto: Discrete actions
    assert summary["figures"]["learner"]["hidden_sizes"] == [32, 32]
    assert summary["env_steps"] >= 600
    assert (out / "rounds" / "checkpoint" / "learner" / "learner.json").is_file()
    reward = load_reward(out / "reward")
    obs = cartpole_obs()
    values = reward(obs, np.zeros(len(obs), np.int64), obs, np.zeros(len(obs), bool))
    assert values.shape == (len(obs),) and np.isfinite(values).all()
    assert load_policy(out / "policy").act(obs).shape == (len(obs),)
    (out / "train.json").unlink()  # as if the run had been stopped after its last checkpoint
    shutil.rmtree(out / "policy")
    again = ok(train(algo, workdir, "CartPole-v1", "--out", out, "--resume", "-q"))
    assert again.stdout.startswith(f"{algo} on CartPole-v1")
    assert read_json(out / "train.json")["env_steps"] == summary["env_steps"]  # same end
