"""DAgger: beta schedules, expert-labeled rollouts, beating BC from one trajectory, resuming."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from apprentice.data import Dataset, collect, load_dataset
from apprentice.errors import DataError, UserError
from apprentice.eval import References, evaluate
from apprentice.experts import scripted_expert
from apprentice.il import BC, BCConfig, DAggerConfig, beta_at, dagger
from apprentice.il.interactive import labeled_rollout
from apprentice.nn import FunctionPolicy, Policy
from toy_envs import CountEnv

CARTPOLE = References(random=22.0, expert=500.0)


def test_beta_schedules() -> None:
    const = DAggerConfig(beta=0.4, rounds=4)
    linear = DAggerConfig(beta_schedule="linear", beta=0.8, rounds=4)
    expo = DAggerConfig(beta_schedule="exponential", beta=1.0, beta_decay=0.5, rounds=4)
    assert [beta_at(const, i) for i in range(1, 5)] == [0.4] * 4
    assert [beta_at(linear, i) for i in range(1, 5)] == pytest.approx([0.6, 0.4, 0.2, 0.0])
    assert [beta_at(expo, i) for i in range(1, 5)] == [1.0, 0.5, 0.25, 0.125]
    with pytest.raises(UserError, match="beta_schedule"):
        DAggerConfig(beta_schedule="cosine")
    with pytest.raises(UserError, match="beta"):
        DAggerConfig(beta=1.5)


def _count_env(mode: AutoresetMode) -> SyncVectorEnv:
    return SyncVectorEnv([lambda: CountEnv(horizon=5)] * 2, autoreset_mode=mode)


def _policies() -> tuple[Policy, Policy]:
    space = CountEnv().observation_space, CountEnv().action_space
    expert = FunctionPolicy(lambda obs: (obs[:, 0] % 2).astype(np.int64), *space)
    always_one = FunctionPolicy(lambda obs: np.ones(len(obs), np.int64), *space)
    return expert, always_one


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_labeled_rollout_labels_every_visited_state(mode: AutoresetMode) -> None:
    expert, learner = _policies()
    trajs, stats = labeled_rollout(_count_env(mode), learner, expert, 26, beta=0.0, seed=0)
    # 13 vector steps per copy: two whole 5-step episodes, then a piece cut by the end of the
    # rollout (NEXT_STEP spends one step on each reset, SAME_STEP does not)
    cut = 1 if mode is AutoresetMode.NEXT_STEP else 3
    assert [len(t) for t in trajs] == [5, 5, cut] * 2
    for t in trajs:
        assert np.array_equal(t.obs[:, 0], np.arange(len(t) + 1))
        assert np.array_equal(t.actions, np.arange(len(t)) % 2)  # the expert's labels
        assert t.rewards is None
        assert t.terminated == (len(t) == 5) and not t.truncated
    assert stats["episode_return"] == 5.0  # the learner drove: reward = its action, always 1
    _, by_expert = labeled_rollout(_count_env(mode), learner, expert, 26, beta=1.0, seed=0)
    assert by_expert["episode_return"] == 2.0  # the expert drove: actions 0, 1, 0, 1, 0


def test_labeled_rollout_mixes_per_step() -> None:
    expert, learner = _policies()
    env = SyncVectorEnv([lambda: CountEnv(horizon=5)] * 8)
    _, stats = labeled_rollout(env, learner, expert, 8 * 600, beta=0.5, seed=0)
    # expert steps earn 2/5 per step on average... per episode: 5 * (0.5 * 1 + 0.5 * 0.4) = 3.5
    assert stats["episode_return"] == pytest.approx(3.5, abs=0.1)


def _one_trajectory(expert: Policy, seed: int = 0) -> Dataset:
    env = gym.make_vec("CartPole-v1", num_envs=1)
    trajs = collect(expert, env, n_episodes=1, seed=seed, deterministic=True)
    return Dataset.from_trajectories(trajs, env=env, expert="ppo")


def test_dagger_beats_bc_from_one_trajectory(ppo_cartpole: Policy) -> None:
    # The first of the PPO expert's episodes seeded 0-7 from which BC alone falls short (about
    # half of them do; which ones depends on the machine's floating point, through the expert).
    env = gym.make_vec("CartPole-v1", num_envs=8)
    for episode_seed in range(8):
        demos = _one_trajectory(ppo_cartpole, seed=episode_seed)
        meta = demos.metadata
        bc = BC(meta.observation_space, meta.action_space, seed=0)
        bc.fit(demos, progress=False)
        bc_score = evaluate(bc.policy, env, 20, seed=1, deterministic=True, references=CARTPOLE)
        if bc_score.normalized is not None and bc_score.normalized < 0.7:
            break
    scores: list[float] = []

    def score(index: int, policy: Policy, info: dict) -> None:
        result = evaluate(policy, env, 20, seed=1, deterministic=True, references=CARTPOLE)
        assert result.normalized is not None
        scores.append(result.normalized)

    result = dagger(
        "CartPole-v1",
        demos,
        ppo_cartpole,
        DAggerConfig(rounds=3),
        seed=0,
        callback=score,
        progress=False,
    )
    assert bc_score.normalized is not None and bc_score.normalized < 0.7
    assert scores[0] == pytest.approx(bc_score.normalized)  # round 0 is that same BC
    assert scores[-1] >= 0.95 and scores[-1] > bc_score.normalized
    assert [r["round"] for r in result.rounds] == [0, 1, 2, 3]
    labeled = sum(r["labeled"] for r in result.rounds[1:])
    assert result.rounds[-1]["pairs"] == demos.n_steps + labeled
    assert result.env_steps == sum(r["env_steps"] for r in result.rounds[1:]) == 3 * 2000
    # every round trained its own policy (warm-started from a copy of the one before)
    assert len({id(p) for p in result.trained}) == 4


def _untimed(rounds: tuple[dict, ...]) -> list[dict]:
    return [{**r, "bc": {k: v for k, v in r["bc"].items() if k != "train_s"}} for r in rounds]


SMALL = DAggerConfig(rounds=2, steps_per_round=300, n_envs=4, bc=BCConfig(epochs=5))


def test_an_interrupted_run_continues_to_the_same_result(tmp_path) -> None:
    expert = scripted_expert("cartpole")
    demos = _one_trajectory(expert)
    whole = dagger(
        "CartPole-v1", demos, expert, SMALL, seed=1, folder=tmp_path / "a", progress=False
    )

    def stop_after_round_1(index: int, policy: Policy, info: dict) -> None:
        if index == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        dagger(
            "CartPole-v1",
            demos,
            expert,
            SMALL,
            seed=1,
            folder=tmp_path / "b",
            callback=stop_after_round_1,
            progress=False,
        )
    assert (tmp_path / "b" / "round-001" / "round.json").is_file()
    assert not (tmp_path / "b" / "round-002").exists()
    resumed = dagger(
        "CartPole-v1", demos, expert, SMALL, seed=1, folder=tmp_path / "b", progress=False
    )
    assert _untimed(resumed.rounds) == _untimed(whole.rounds)
    for name, t in whole.policy.tensors().items():
        assert torch.equal(t, resumed.policy.tensors()[name]), name
    a = load_dataset(tmp_path / "a" / "round-002" / "data")
    b = load_dataset(tmp_path / "b" / "round-002" / "data")
    assert a.trajectories == b.trajectories
    assert a.metadata.extra == {"round": 2, "beta": 0.0}


def test_a_torn_round_record_is_a_data_error_naming_it(tmp_path) -> None:
    expert = scripted_expert("cartpole")
    demos = _one_trajectory(expert)
    dagger("CartPole-v1", demos, expert, SMALL, seed=1, folder=tmp_path, progress=False)
    record = tmp_path / "round-002" / "round.json"
    record.write_text(record.read_text()[:20])
    with pytest.raises(DataError, match=r"round-002/round\.json: unreadable"):
        dagger("CartPole-v1", demos, expert, SMALL, seed=1, folder=tmp_path, progress=False)
    assert not list(tmp_path.rglob(".*partial*"))  # records are written whole or not at all


def test_a_folder_of_another_run_is_refused(tmp_path) -> None:
    expert = scripted_expert("cartpole")
    demos = _one_trajectory(expert)
    dagger("CartPole-v1", demos, expert, SMALL, seed=1, folder=tmp_path, progress=False)
    with pytest.raises(UserError, match="seed 1, not 2"):
        dagger("CartPole-v1", demos, expert, SMALL, seed=2, folder=tmp_path, progress=False)
    other = DAggerConfig(rounds=3, steps_per_round=300, n_envs=4, bc=BCConfig(epochs=6))
    with pytest.raises(UserError, match=r"config\.bc\.epochs 5, not 6; config\.rounds 2, not 3"):
        dagger("CartPole-v1", demos, expert, other, seed=1, folder=tmp_path, progress=False)
    other_demos = _one_trajectory(expert, seed=5)
    with pytest.raises(UserError, match=r"demos\.sha256"):
        dagger("CartPole-v1", other_demos, expert, SMALL, seed=1, folder=tmp_path, progress=False)


def test_env_that_does_not_match_the_demonstrations_is_refused() -> None:
    expert = scripted_expert("cartpole")
    demos = _one_trajectory(expert)
    with pytest.raises(UserError, match="built for"):
        dagger("Acrobot-v1", demos, expert, SMALL, progress=False)
