"""Guided cost learning: the loss against hand computation, the importance weights' densities,
and a learned CartPole reward that trains a fresh PPO after a save and a load."""

from __future__ import annotations

import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from apprentice.data import Dataset, collect
from apprentice.errors import UserError
from apprentice.eval import References, evaluate
from apprentice.experts import scripted_expert
from apprentice.il import GAILConfig
from apprentice.irl import GCL, GCLConfig, gcl, gcl_loss
from apprentice.nn import Policy
from apprentice.nn.policy import RandomPolicy
from apprentice.rewards import LearnedReward, load_reward
from apprentice.rl import PPO, PPOConfig
from learner_checks import learn_until, stop_once

CARTPOLE = References(22.0, 500.0)


def _demos(n: int = 1, seed: int = 0) -> Dataset:
    env = gym.make_vec("CartPole-v1", num_envs=1)
    expert = scripted_expert("cartpole")
    return Dataset.from_trajectories(
        collect(expert, env, n_episodes=n, seed=seed, deterministic=True), env=env
    )


def _score(policy: Policy) -> float:
    env = gym.make_vec("CartPole-v1", num_envs=8)
    score = evaluate(policy, env, 20, seed=1, deterministic=True, references=CARTPOLE).normalized
    assert score is not None
    return score


def test_loss_equals_the_hand_computed_value() -> None:
    # 2 demonstration rows, 3 generator rows; the background is all 5
    demo_r = torch.tensor([1.0, 2.0], requires_grad=True)
    sample_r = torch.tensor([0.0, 1.0, -1.0])
    log_q = torch.log(torch.tensor([0.5, 1.0, 0.5, 0.25, 1.0]))
    loss = gcl_loss(demo_r, torch.cat([demo_r, sample_r]), log_q)
    # exp(r) / q over the background: 2e, e^2, 2, 4e, 1/e
    e = math.e
    expected = -(1.0 + 2.0) / 2 + math.log((2 * e + e**2 + 2 + 4 * e + 1 / e) / 5)
    assert float(loss.detach()) == pytest.approx(expected, abs=1e-6)
    # d/dr_i = -1/N + w_i, w the normalised importance weights of the demos' background rows
    loss.backward()  # type: ignore[no-untyped-call]
    total = 2 * e + e**2 + 2 + 4 * e + 1 / e
    assert demo_r.grad is not None
    assert demo_r.grad.tolist() == pytest.approx([-0.5 + 2 * e / total, -0.5 + e**2 / total])


def test_loss_is_stable_for_large_rewards() -> None:
    r = torch.tensor([1000.0, 1001.0])
    loss = gcl_loss(r, torch.cat([r, torch.tensor([999.0])]), torch.zeros(3))
    expected = -1000.5 + 1001 + math.log((math.exp(-1) + 1 + math.exp(-2)) / 3)
    assert float(loss) == pytest.approx(expected, abs=1e-4)


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"reward": "wgan"}, "GCLConfig.reward"),
        ({"generator": "dqn"}, "GCLConfig.generator"),
        ({"disc_updates": 0}, "GCLConfig.disc_updates"),
        ({"disc_batch_size": -1}, "GCLConfig.disc_batch_size"),
        ({"replay_size": -1}, "GCLConfig.replay_size"),
        ({"hidden_sizes": ()}, "GCLConfig.hidden_sizes"),
    ],
)
def test_bad_config_is_a_user_error_naming_the_field(kwargs: dict, words: str) -> None:
    with pytest.raises(UserError, match=words):
        GCLConfig(**kwargs)


def test_bad_inputs_are_user_errors() -> None:
    demos = _demos()
    with pytest.raises(UserError, match="takes a GCLConfig, not a GAILConfig"):
        GCL(demos, GAILConfig())  # type: ignore[arg-type]
    empty = Dataset.from_trajectories([], env="CartPole-v1")
    with pytest.raises(UserError, match="hold no steps"):
        gcl("CartPole-v1", empty, 1000, progress=False)


def test_the_loss_weights_generator_rows_by_their_sampler_and_demos_by_the_current_policy() -> None:
    demos = _demos()
    run = GCL(demos, GCLConfig(replay_size=100), seed=0)
    assert run.adversary.network.reads == "state"  # the default: a reward of the state
    run.learner.setup("CartPole-v1")
    policy = run.learner.policy
    rng = np.random.default_rng(0)
    obs = rng.normal(0, 0.1, (6, 4)).astype(np.float32)
    actions = rng.integers(0, 2, 6)
    terminated = np.array([False, False, True, False, False, False])
    with torch.no_grad():
        sampler_log_pi = policy.log_prob(obs, actions)  # type: ignore[attr-defined]
    run.reward(obs, actions, obs, terminated)
    rows = run.adversary.replay
    assert rows is not None
    # one absorbing row after the terminated step, whose density is 1
    assert rows["absorbing"].tolist() == [False] * 6 + [True]
    assert rows["log_q"].tolist() == pytest.approx([*sampler_log_pi.tolist(), 0.0])
    # the policy moves on; the replayed rows keep their sampler's density
    with torch.no_grad():
        for p in run.learner.policy.module.parameters():  # type: ignore[attr-defined]
            p.add_(0.5)
    run.reward(obs[:1], actions[:1], obs[:1], terminated[:1])
    assert run.adversary.replay is not None
    assert run.adversary.replay["log_q"][:6].tolist() == pytest.approx(rows["log_q"][:6].tolist())
    # the loss: demonstrations weighted by the current policy, in the background too
    expert = {k: v[:3] for k, v in run.adversary.expert.items()}
    learner = {k: v[:7] for k, v in rows.items()}
    loss, metrics = run.adversary.loss(expert, learner)
    with torch.no_grad():
        r_demo = run.adversary.network(expert["obs"])
        r_gen = torch.cat(
            [run.adversary.network(learner["obs"][:6]), run.adversary.z_abs.reshape(1)]
        )
        demo_log_q = run.learner.policy.log_prob(expert["obs"], expert["actions"])  # type: ignore[attr-defined]
    weights = torch.cat([r_demo - demo_log_q, r_gen - learner["log_q"]]).exp()
    expected = -r_demo.mean() + torch.log(weights.mean())
    assert float(loss.detach()) == pytest.approx(float(expected), abs=1e-5)
    assert metrics["irl_demo_weight"] == pytest.approx(float(weights[:3].sum() / weights.sum()))


def test_gcl_reward_trains_a_fresh_ppo_on_cartpole(tmp_path: Path) -> None:
    """The key test: the learned reward, saved and loaded, is all a fresh PPO learns from."""
    demos = _demos()  # one 500-step episode of the scripted controller
    learned = stop_once(lambda p: _score(p) >= 0.9, 100_000)  # within the 100k budget
    result = gcl("CartPole-v1", demos, 100_000, seed=0, callback=learned, progress=False)
    assert 0 < result.env_steps <= 100_000 and result.train_s > 0
    assert _score(result.policy) >= 0.9  # the guided policy itself imitates
    result.reward.save(tmp_path / "reward")
    reward = load_reward(tmp_path / "reward")
    assert isinstance(reward, LearnedReward) and reward.source == "gcl"
    # it rates the expert's states above a random policy's
    env = gym.make_vec("CartPole-v1", num_envs=1)
    random = RandomPolicy(env.single_observation_space, env.single_action_space, seed=0)
    others = Dataset.from_trajectories(collect(random, env, n_episodes=20, seed=5), env=env)
    mean_reward = [
        float(reward(f.obs, f.actions, f.next_obs, f.terminated).mean())
        for f in (demos.transitions(), others.transitions())
    ]
    assert mean_reward[0] > mean_reward[1] + 0.5
    # a far-sighted learner, as for AIRL's reward (tests/il/test_airl.py)
    fresh = PPO(PPOConfig(normalize_reward=True, gamma=0.995), seed=0)
    passes = lambda p: _score(p) >= 0.9  # noqa: E731
    assert passes(learn_until(fresh, "CartPole-v1", 100_000, passes, reward_fn=reward))


def test_save_load_gives_identical_rewards(tmp_path: Path) -> None:
    result = gcl("CartPole-v1", _demos(), 2048, seed=0, progress=False)
    reward = result.reward
    assert reward.form == "logit" and reward.net.reads == "state"
    reward.save(tmp_path / "reward")
    loaded = load_reward(tmp_path / "reward")
    assert isinstance(loaded, LearnedReward)
    assert (loaded.form, loaded.offset, loaded.source) == ("logit", reward.offset, "gcl")
    rng = np.random.default_rng(0)
    obs = rng.normal(0, 0.5, (50, 4)).astype(np.float32)
    actions, done = rng.integers(0, 2, 50), np.zeros(50, bool)
    assert np.array_equal(loaded(obs, actions, obs, done), reward(obs, actions, obs, done))


def test_same_seed_same_run() -> None:
    demos = _demos()
    cfg = GCLConfig(replay_size=1000)
    a = gcl("CartPole-v1", demos, 4096, cfg, seed=3, progress=False)
    b = gcl("CartPole-v1", demos, 4096, cfg, seed=3, progress=False)
    c = gcl("CartPole-v1", demos, 4096, cfg, seed=4, progress=False)
    flat = demos.transitions()
    args = (flat.obs, flat.actions, flat.next_obs, flat.terminated)
    assert np.array_equal(a.reward(*args), b.reward(*args))
    assert a.reward.offset == b.reward.offset
    for name, t in a.policy.tensors().items():
        assert torch.equal(t, b.policy.tensors()[name]), name
    assert not np.array_equal(a.reward(*args), c.reward(*args))


def test_state_action_reward_and_continuous_actions() -> None:
    run = GCL(_demos(), GCLConfig(state_only=False), seed=0)
    assert run.adversary.network.reads == "state-action"
    env = gym.make_vec("Pendulum-v1", num_envs=1)
    demos = Dataset.from_trajectories(
        collect(scripted_expert("pendulum"), env, n_episodes=1, seed=0, deterministic=True), env=env
    )
    result = gcl("Pendulum-v1", demos, 2048, GCLConfig(state_only=False), seed=0, progress=False)
    flat = demos.transitions()
    rewards = result.reward(flat.obs, flat.actions, flat.next_obs, flat.terminated)
    assert rewards.shape == (demos.n_steps,) and np.isfinite(rewards).all()
    assert result.reward.net.reads == "state-action"
