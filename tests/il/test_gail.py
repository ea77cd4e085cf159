"""GAIL: config checks, the discriminator-trained reward, learning CartPole from one trajectory."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from apprentice.data import Dataset, collect
from apprentice.errors import UserError
from apprentice.eval import References, evaluate, normalized_score
from apprentice.experts import scripted_expert
from apprentice.il import BCConfig
from apprentice.il.bc import warm_start
from apprentice.il.gail import GAIL, GAILConfig, gail
from apprentice.nn import Policy
from apprentice.rl import PPO, PPOConfig
from learner_checks import stop_once


def _demos(expert: Policy, n: int = 1, seed: int = 0) -> Dataset:
    env = gym.make_vec("CartPole-v1", num_envs=1)
    return Dataset.from_trajectories(
        collect(expert, env, n_episodes=n, seed=seed, deterministic=True), env=env
    )


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"reward": "wgan"}, "GAILConfig.reward"),
        ({"generator": "dqn"}, "GAILConfig.generator"),
        ({"disc_updates": 0}, "disc_updates"),
        ({"entropy_weight": -0.1}, "entropy_weight"),
    ],
)
def test_bad_config_is_a_user_error_naming_the_field(kwargs: dict, words: str) -> None:
    with pytest.raises(UserError, match=words):
        GAILConfig(**kwargs)


def test_reward_trains_the_discriminator_then_rewards_in_the_chosen_form() -> None:
    expert = scripted_expert("cartpole")
    demos = _demos(expert)
    run = GAIL(demos, GAILConfig(reward="positive", disc_updates=50), seed=0)
    rng = np.random.default_rng(0)
    obs = rng.normal(0, 0.5, (300, 4)).astype(np.float32)
    actions = rng.integers(0, 2, 300)
    before = {k: v.clone() for k, v in run.adversary.network.state_dict().items()}
    rewards = run.reward(obs, actions, obs, np.zeros(300, bool))
    assert rewards.shape == (300,)
    assert (rewards + run.adversary.reward_offset() >= 0).all()  # softplus, measured from z_abs
    changed = [
        k for k, v in run.adversary.network.state_dict().items() if not torch.equal(v, before[k])
    ]
    assert any("head" in k for k in changed)
    assert (
        run.adversary.metrics["disc_expert_accuracy"] > 0.5
        and run.adversary.metrics["disc_learner_accuracy"] > 0.5
    )
    flat = demos.transitions()
    expert_reward = run.reward(flat.obs, flat.actions, flat.next_obs, flat.terminated)
    assert expert_reward.mean() > rewards.mean()  # the expert's own pairs look like the expert


def test_entropy_weight_sets_the_generators_ent_coef() -> None:
    demos = _demos(scripted_expert("cartpole"))
    assert GAIL(demos, GAILConfig(entropy_weight=0.05)).learner.config.ent_coef == 0.05
    mine = PPO(PPOConfig(ent_coef=0.0), seed=0)
    assert (
        GAIL(demos, GAILConfig(entropy_weight=0.02), learner=mine).learner.config.ent_coef == 0.02
    )


def test_gail_learns_cartpole_from_one_trajectory(ppo_cartpole: Policy) -> None:
    demos = _demos(ppo_cartpole, seed=0)  # 500 steps (seed 1 ends at 394: imitated, ~0.94)
    result = gail("CartPole-v1", demos, 150_000, seed=0, progress=False)
    env = gym.make_vec("CartPole-v1", num_envs=8)
    score = evaluate(
        result.policy, env, 20, seed=1, deterministic=True, references=References(22.0, 500.0)
    ).normalized
    assert score is not None and score >= 0.95
    assert result.env_steps >= 150_000


def test_same_seed_same_run() -> None:
    demos = _demos(scripted_expert("cartpole"))
    cfg = GAILConfig(replay_size=2000, gradient_penalty=1.0)
    a = gail("CartPole-v1", demos, 4000, cfg, seed=5, progress=False)
    b = gail("CartPole-v1", demos, 4000, cfg, seed=5, progress=False)
    for name, t in a.reward.net.state_dict().items():
        assert torch.equal(t, b.reward.net.state_dict()[name]), name
    for name, t in a.policy.tensors().items():
        assert torch.equal(t, b.policy.tensors()[name]), name


def test_bc_warm_start_clones_the_expert_before_adversarial_training() -> None:
    expert = scripted_expert("cartpole")
    demos = _demos(expert, n=2)
    run = GAIL(demos, GAILConfig(bc=BCConfig()), seed=0)
    run.learner.setup("CartPole-v1")
    warm_start(run.learner.policy, demos, BCConfig(), seed=0, who="GAIL")
    flat = demos.transitions()
    agree = (run.learner.policy.act(flat.obs, deterministic=True) == flat.actions).mean()
    assert agree > 0.95
    run.learn("CartPole-v1", 2048, progress=False)  # the learner still trains its own parameters
    assert run.learner.env_steps >= 2048


def test_state_only_discriminates_transitions() -> None:
    demos = _demos(scripted_expert("cartpole"))
    run = GAIL(demos, GAILConfig(state_only=True, replay_size=500), seed=0)
    assert run.adversary.inputs(run.adversary.expert).shape == (
        demos.n_steps,
        8,
    )  # (s, s'): two observations
    run.learn("CartPole-v1", 2048, progress=False)
    assert run.adversary.replay is not None and len(run.adversary.replay["obs"]) == 500


def test_image_discriminator_trains_its_cnn_trunk() -> None:
    from gymnasium import spaces

    from apprentice.data import Trajectory

    obs_space = spaces.Box(0, 255, (40, 80, 3), np.uint8)
    rng = np.random.default_rng(0)
    frames = rng.integers(0, 255, (21, 40, 80, 3), dtype=np.uint8)
    traj = Trajectory(obs=frames, actions=rng.integers(0, 3, 20), truncated=True)
    demos = Dataset.from_trajectories(
        [traj], observation_space=obs_space, action_space=spaces.Discrete(3)
    )
    run = GAIL(demos, GAILConfig(disc_updates=3, disc_batch_size=8), seed=0)
    trunk = {k: v.clone() for k, v in run.adversary.network.trunk.state_dict().items()}
    learner_frames = rng.integers(0, 255, (10, 40, 80, 3), dtype=np.uint8)
    rewards = run.reward(learner_frames, rng.integers(0, 3, 10), learner_frames, np.zeros(10, bool))
    assert rewards.shape == (10,)
    changed = [
        k
        for k, v in run.adversary.network.trunk.state_dict().items()
        if not torch.equal(v, trunk[k])
    ]
    assert changed  # the CNN learns, not only the MLP head on frozen features


def test_an_env_that_does_not_fit_the_demonstrations_is_a_user_error() -> None:
    demos = _demos(scripted_expert("cartpole"))
    with pytest.raises(UserError, match="does not match the demonstrations"):
        gail("Acrobot-v1", demos, 1024, GAILConfig(), seed=0, progress=False)


def test_gail_learns_fixed_horizon_cartpole_from_one_demonstration() -> None:
    """Without episode ends to lean on (the seals benchmark's point), the discriminator must.

    Every episode lasts 500 steps; dropping the pole only freezes the observation. A replay
    that forgot the states the learner left behind rewarded them again (2 of 3 seeds reached
    500 with 4096 rows, 3 of 3 with the default 65536 and its 0.5 share).
    """
    env_id = "apprentice/FixedHorizonCartPole-v1"
    env = gym.make_vec(env_id, num_envs=1)
    demos = Dataset.from_trajectories(
        collect(scripted_expert("cartpole"), env, n_episodes=1, seed=0, deterministic=True),
        env=env,
    )

    def passes(policy: Policy) -> bool:
        result = evaluate(
            policy, gym.make_vec(env_id, num_envs=10), 10, seed=100, deterministic=True
        )
        return normalized_score(result.mean_return, References(random=22.0, expert=500.0)) >= 0.9

    learned = stop_once(passes, 200_000)
    assert passes(gail(env_id, demos, 200_000, seed=0, callback=learned, progress=False).policy)
