"""AIRL: f and the logits against hand computation, the absorbing state, and learning CartPole
from one trajectory, then training a fresh PPO on the exported reward."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from apprentice.data import Dataset, collect
from apprentice.errors import UserError
from apprentice.eval import References, evaluate
from apprentice.experts import scripted_expert
from apprentice.il import AIRL, AIRLConfig, airl
from apprentice.nn import Policy
from apprentice.rl import PPO, PPOConfig
from learner_checks import learn_until, stop_once

CARTPOLE = References(22.0, 500.0)


def _demos(expert: Policy, n: int = 1, seed: int = 0) -> Dataset:
    env = gym.make_vec("CartPole-v1", num_envs=1)
    return Dataset.from_trajectories(
        collect(expert, env, n_episodes=n, seed=seed, deterministic=True), env=env
    )


def _score(policy: Policy) -> float:
    env = gym.make_vec("CartPole-v1", num_envs=8)
    score = evaluate(policy, env, 20, seed=1, deterministic=True, references=CARTPOLE).normalized
    assert score is not None
    return score


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"reward": "wgan"}, "AIRLConfig.reward"),
        ({"absorbing_learning_rate": 0.0}, "absorbing_learning_rate"),
        ({"replay_size": -1}, "replay_size"),
    ],
)
def test_bad_config_is_a_user_error_naming_the_field(kwargs: dict, words: str) -> None:
    with pytest.raises(UserError, match=words):
        AIRLConfig(**kwargs)


def test_logits_are_f_minus_log_pi_and_the_absorbing_logit() -> None:
    demos = _demos(scripted_expert("cartpole"))
    run = AIRL(demos, AIRLConfig(), seed=0)
    run.learner.setup("CartPole-v1")
    with torch.no_grad():
        run.adversary.z_abs.fill_(-1.5)
    rng = np.random.default_rng(0)
    obs = rng.normal(0, 0.1, (4, 4)).astype(np.float32)
    nxt = rng.normal(0, 0.1, (4, 4)).astype(np.float32)
    actions = np.array([0, 1, 1, 0])
    terminated = np.array([False, True, False, False])
    rows = run.adversary.rows(obs, actions, nxt, terminated)
    # one absorbing row follows the terminated transition, weighted 1 / (1 - gamma)
    assert rows["absorbing"].tolist() == [False] * 4 + [True]
    assert rows["weight"].tolist() == pytest.approx([1, 1, 1, 1, 1 / (1 - run.gamma)])
    g, h = run.adversary.nets.g, run.adversary.nets.h
    with torch.no_grad():
        z = run.adversary.logits(rows)
        gamma = run.gamma
        expected_f = g(obs) + gamma * torch.tensor([1.0, 0.0, 1.0, 1.0]) * h(nxt) - h(obs)
        log_pi = run.learner.policy.log_prob(obs, actions)
    assert z[:4].tolist() == pytest.approx((expected_f - log_pi).tolist(), abs=1e-6)
    assert float(z[4]) == pytest.approx(-1.5)
    # the generator's reward (positive form) is measured from the absorbing state's
    with torch.no_grad():
        r = run.adversary.rewards({k: v[:4] for k, v in rows.items()})
    softplus = torch.nn.functional.softplus
    assert r.tolist() == pytest.approx(
        (softplus(expected_f - log_pi) - softplus(torch.tensor(-1.5))).tolist(), abs=1e-6
    )
    # the exported reward is g - z_abs, with no policy term
    exported = run.learned_reward()
    got = exported(obs, actions, nxt, terminated)
    assert got.tolist() == pytest.approx((g(obs).detach() + 1.5).tolist(), abs=1e-6)


def test_absorbing_logit_learns_whether_ending_looks_like_the_expert() -> None:
    """Expert episodes that end (MountainCar's flag) raise z_abs; never ending lowers it."""
    ends = _demos(scripted_expert("cartpole"))
    assert not ends.transitions().terminated.any()  # the controller balances to the time limit
    rng = np.random.default_rng(0)
    obs = rng.normal(0, 0.5, (256, 4)).astype(np.float32)
    actions = rng.integers(0, 2, 256)
    terminated = rng.random(256) < 0.1  # a learner that drops the pole
    run = AIRL(ends, AIRLConfig(disc_updates=20), seed=0)
    run.learner.setup("CartPole-v1")
    run.reward(obs, actions, obs, terminated)
    assert float(run.adversary.z_abs.detach()) < -1.0  # ending is the learner's, not the expert's
    assert run.adversary.reward_offset() < 0.5


def test_state_action_reward_and_no_absorbing_state() -> None:
    demos = _demos(scripted_expert("cartpole"))
    run = AIRL(demos, AIRLConfig(state_only=False, absorbing=False), seed=0)
    assert run.adversary.nets.g.reads == "state-action" and run.adversary.nets.h.reads == "state"
    rows = run.adversary.rows(
        np.zeros((3, 4), np.float32),
        np.zeros(3, int),
        np.zeros((3, 4), np.float32),
        np.ones(3, bool),
    )
    assert not rows["absorbing"].any() and len(rows["absorbing"]) == 3


def test_airl_learns_cartpole_and_its_reward_trains_a_fresh_ppo(ppo_cartpole: Policy) -> None:
    demos = _demos(ppo_cartpole, seed=0)
    learned = stop_once(lambda p: _score(p) >= 0.95, 200_000)
    result = airl("CartPole-v1", demos, 200_000, seed=1, callback=learned, progress=False)
    assert _score(result.policy) >= 0.95
    # a far-sighted learner: with gamma 0.98 (a 50-step horizon) dropping the pole after 100
    # steps costs little, and the reward of one demonstration has bumps worth rushing to
    fresh = PPO(PPOConfig(normalize_reward=True, gamma=0.995), seed=1)
    passes = lambda p: _score(p) >= 0.9  # noqa: E731
    policy = learn_until(fresh, "CartPole-v1", 200_000, passes, reward_fn=result.reward)
    assert passes(policy)


def test_same_seed_same_run() -> None:
    demos = _demos(scripted_expert("cartpole"))
    cfg = AIRLConfig(replay_size=1000)
    a = airl("CartPole-v1", demos, 4096, cfg, seed=3, progress=False)
    b = airl("CartPole-v1", demos, 4096, cfg, seed=3, progress=False)
    assert a.reward.offset == b.reward.offset
    for name, t in a.reward.net.state_dict().items():
        assert torch.equal(t, b.reward.net.state_dict()[name]), name
    for name, t in a.policy.tensors().items():
        assert torch.equal(t, b.policy.tensors()[name]), name


@pytest.mark.parametrize("algo", ["gail", "airl"])
def test_continuous_actions(algo: str) -> None:
    """Box actions (Pendulum): the discriminator reads them, AIRL's log pi is a Gaussian's."""
    from apprentice.il import GAILConfig, gail

    env = gym.make_vec("Pendulum-v1", num_envs=1)
    demos = Dataset.from_trajectories(
        collect(scripted_expert("pendulum"), env, n_episodes=1, seed=0, deterministic=True), env=env
    )
    run, config = (gail, GAILConfig()) if algo == "gail" else (airl, AIRLConfig(state_only=False))
    result = run("Pendulum-v1", demos, 2048, config, seed=0, progress=False)  # type: ignore[operator]
    flat = demos.transitions()
    rewards = result.reward(flat.obs, flat.actions, flat.next_obs, flat.terminated)
    assert rewards.shape == (demos.n_steps,) and np.isfinite(rewards).all()
    assert result.env_steps >= 2048
