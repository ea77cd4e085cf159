import numpy as np
import pytest
import torch
from gymnasium.vector import SyncVectorEnv

from apprentice import load_policy
from apprentice.envs import make_vec
from apprentice.errors import UserError
from apprentice.eval import evaluate
from apprentice.rl import A2C, A2CConfig, load_learner
from apprentice.rl.a2c import policy_gradient_loss
from learner_checks import assert_same_state, learn_until, learner_state
from toy_envs import MultiDiscreteEnv

# A2C's constant step size makes CartPole noisy around 200k steps (seeds 1-4 scored 176, 327, 135
# and 164 there); by 400k seeds 0-4 all score 500 (20 deterministic episodes each).
CARTPOLE_STEPS = 400_000
SMALL = A2CConfig(n_envs=4, n_steps=8)


def test_policy_gradient_loss_hand_values():
    logp = torch.tensor([-0.5, -2.0, -1.0], requires_grad=True)
    adv = torch.tensor([2.0, -1.0, 0.5], requires_grad=True)
    loss = policy_gradient_loss(logp, adv)
    assert loss.item() == pytest.approx(-(-1.0 + 2.0 - 0.5) / 3)
    loss.backward()
    assert logp.grad is not None
    torch.testing.assert_close(logp.grad, -adv.detach() / 3)
    assert adv.grad is None  # the advantages are constants


def test_a2c_learns_cartpole():
    def score(policy):
        env = make_vec("CartPole-v1", 4)
        return evaluate(policy, env, n_episodes=20, deterministic=True, seed=1).mean_return

    learner = A2C(A2CConfig(), seed=0)
    policy = learn_until(learner, "CartPole-v1", CARTPOLE_STEPS, lambda p: score(p) >= 475)
    assert score(policy) >= 475


def test_same_seed_same_parameters():
    runs = []
    for seed in (2, 2, 3):
        learner = A2C(SMALL, seed=seed)
        learner.learn("CartPole-v1", 1024, progress=False)
        runs.append(learner)
    assert_same_state(runs[0], runs[1], optimizer_key="optimizer.")
    assert not torch.equal(
        learner_state(runs[0])["policy.net.0.weight"], learner_state(runs[2])["policy.net.0.weight"]
    )


@pytest.mark.parametrize(
    "config",
    [SMALL, A2CConfig(n_envs=4, n_steps=8, normalize_obs=True, normalize_reward=True)],
    ids=["default", "normalized"],
)
def test_checkpoint_continues_exactly(tmp_path, config):
    learner = A2C(config, seed=1)
    learner.learn("CartPole-v1", 512, progress=False)
    path = learner.save(tmp_path / "ckpt")
    loaded = load_learner(path)
    assert isinstance(loaded, A2C) and loaded.config == config
    obs = np.random.default_rng(0).normal(0, 1, (32, 4)).astype(np.float32)
    expected = learner.policy.act(obs, deterministic=True)
    np.testing.assert_array_equal(loaded.policy.act(obs, deterministic=True), expected)
    np.testing.assert_array_equal(
        load_policy(path / "policy").act(obs, deterministic=True), expected
    )
    learner.learn("CartPole-v1", 512, progress=False)
    loaded.learn("CartPole-v1", 512, progress=False)
    assert_same_state(learner, loaded, optimizer_key="optimizer.")
    with pytest.raises(UserError, match="already exists"):
        learner.save(path)


def test_a2c_on_box_and_multidiscrete_actions():
    learner = A2C(A2CConfig(n_envs=2, n_steps=16), seed=0)
    policy = learner.learn("Pendulum-v1", 320, progress=False)
    space = learner.env.single_action_space  # type: ignore[union-attr]
    rollout = learner.collect()
    # the Gaussian's samples are kept unclipped for the loss; the env gets them clipped
    assert np.all(np.abs(rollout.env_actions) <= 2.0)
    np.testing.assert_array_equal(
        rollout.env_actions, np.clip(rollout.actions.numpy(), -2, 2).reshape(16, 2, 1)
    )
    obs = np.random.default_rng(0).normal(0, 1, (16, 3)).astype(np.float32)
    assert all(space.contains(a) for a in policy.act(obs))
    env = SyncVectorEnv([MultiDiscreteEnv for _ in range(2)])
    md = A2C(A2CConfig(n_envs=2, n_steps=16), seed=0)
    md_policy = md.learn(env, 320, progress=False)  # the env asserts every action is valid
    assert all(
        env.single_action_space.contains(a) for a in md_policy.act(obs[:, :2], deterministic=True)
    )


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"rms_alpha": 1.5}, "rms_alpha"),
        ({"rms_eps": 0.0}, "rms_eps"),
        ({"n_steps": 0}, "n_steps"),
        ({"learning_rate": -1e-3}, "learning_rate"),
        ({"vf_coef": -0.5}, "vf_coef"),
        ({"lr_schedule": "cosine"}, "lr_schedule"),
    ],
)
def test_bad_config_fields_are_named(kwargs, field):
    with pytest.raises(UserError, match=field):
        A2CConfig(**kwargs)


def test_callback_returning_false_stops_learning():
    learner = A2C(SMALL, seed=0)
    learner.learn("CartPole-v1", 10_000, callback=lambda _l, _m: False, progress=False)
    assert learner.n_updates == 1 and learner.env_steps == 32
