import dataclasses

import numpy as np
import pytest
import torch
from gymnasium.vector import SyncVectorEnv

from apprentice import load_policy
from apprentice.data import collect
from apprentice.envs import make_vec
from apprentice.errors import UserError
from apprentice.eval import evaluate
from apprentice.rl import PPO, A2CConfig, PPOConfig, load_learner
from apprentice.rl.common import standardize
from apprentice.rl.ppo import clipped_surrogate, value_loss
from learner_checks import assert_same_state, learn_until, learner_state, stop_once
from toy_envs import ImageEnv, MultiDiscreteEnv

# PPOConfig's schedules decay over each learn call, so the budget also sets the schedule.
# CartPole with the defaults: 100k steps -> 500 for seeds 0-4 (at 80k, 149-379: too early).
CARTPOLE_STEPS = 100_000
# Pendulum: 61k steps -> -249 / -269 / -343 (seeds 0 / 1 / 2); 82k -> -225 / -238 / -240.
PENDULUM_STEPS = 81_920
PENDULUM = PPOConfig(
    n_envs=8,
    n_steps=256,
    gamma=0.9,
    gae_lambda=0.95,
    learning_rate=1e-3,
    n_epochs=10,
    batch_size=256,
    clip_range=0.2,
    normalize_reward=True,  # reaches about -550 instead of -240 at this budget without it
)
SMALL = PPOConfig(n_envs=4, n_steps=64, batch_size=64, n_epochs=2)


def cartpole_score(policy, n_episodes=20):
    env = make_vec("CartPole-v1", 4)
    return evaluate(policy, env, n_episodes=n_episodes, deterministic=True, seed=1).mean_return


def cart_positions(policy):
    trajs = collect(policy, make_vec("CartPole-v1", 4), n_episodes=8, seed=1, deterministic=True)
    return np.concatenate([t.obs[:, 0] for t in trajs])


@pytest.fixture(scope="module")
def cartpole_learner():
    learner = PPO(PPOConfig(), seed=0)
    learner.learn("CartPole-v1", CARTPOLE_STEPS, progress=False)
    return learner


# -- losses -----------------------------------------------------------------------------------
def test_clipped_surrogate_hand_values():
    # (ratio, advantage) -> min(r A, clip(r, 0.8, 1.2) A)
    cases = [
        (1.1, 2.0, 2.2),  # inside the clip range
        (1.5, 1.0, 1.2),  # above it, A > 0: clipped
        (0.5, 1.0, 0.5),  # below it, A > 0: the unclipped term is the smaller
        (0.5, -1.0, -0.8),  # below it, A < 0: clipped
        (1.5, -1.0, -1.5),  # above it, A < 0: the unclipped term is the smaller
    ]
    ratio = torch.tensor([c[0] for c in cases], dtype=torch.float64)
    adv = torch.tensor([c[1] for c in cases], dtype=torch.float64)
    old = torch.tensor([-1.0, -0.3, -2.0, -0.7, -1.2], dtype=torch.float64)
    logp = (old + ratio.log()).requires_grad_(True)
    loss = clipped_surrogate(logp, old, adv, 0.2)
    assert loss.item() == pytest.approx(-sum(c[2] for c in cases) / 5)  # -0.32
    loss.backward()
    # d/dlogp of -r A / n is -r A / n where unclipped; clipped terms have no gradient
    grad = -(ratio * adv) / 5
    grad[[1, 3]] = 0.0
    assert logp.grad is not None
    torch.testing.assert_close(logp.grad, grad)


def test_clipped_surrogate_at_ratio_one_is_minus_mean_advantage():
    adv = torch.tensor([3.0, -1.0, 0.5, 0.1])
    logp = torch.tensor([-0.2, -1.0, -3.0, -0.5])
    assert clipped_surrogate(logp, logp, adv, 0.1).item() == pytest.approx(-0.65)


def test_value_loss_with_and_without_clipping():
    values = torch.tensor([1.0, 2.0, 3.0])
    old = torch.tensor([1.5, 1.5, 1.5])
    returns = torch.tensor([0.0, 2.0, 5.0])
    assert value_loss(values, old, returns, 0.0).item() == pytest.approx((1 + 0 + 4) / 3)
    # predictions move at most 0.2 from the old ones: 1.3, 1.7, 1.7
    expected = (1.3**2 + 0.3**2 + 3.3**2) / 3
    assert value_loss(values, old, returns, 0.2).item() == pytest.approx(expected, rel=1e-6)


def test_standardize():
    x = torch.tensor([1.0, 2.0, 3.0, 6.0])
    out = standardize(x)
    assert out.mean().item() == pytest.approx(0.0, abs=1e-6)
    assert out.std().item() == pytest.approx(1.0, rel=1e-6)
    assert torch.equal(standardize(torch.tensor([4.0])), torch.tensor([4.0]))


# -- learning ---------------------------------------------------------------------------------
def test_ppo_learns_cartpole(cartpole_learner):
    assert cartpole_learner.env_steps >= CARTPOLE_STEPS
    assert cartpole_score(cartpole_learner.policy) >= 475


def test_ppo_learns_pendulum():
    def score(policy):
        env = make_vec("Pendulum-v1", 4)
        return evaluate(policy, env, n_episodes=10, deterministic=True, seed=1).mean_return

    learner = PPO(PENDULUM, seed=0)
    policy = learn_until(learner, "Pendulum-v1", PENDULUM_STEPS, lambda p: score(p) >= -400)
    assert score(policy) >= -400  # a random policy scores about -1200


def test_reward_fn_replaces_the_env_reward():
    # pays for being to the left (or, mirrored, to the right): the cart drifts that way
    def shaped(sign):
        return lambda obs, actions, next_obs, terminated: (1.0 + sign * next_obs[:, 0]).astype(
            np.float32
        )

    def drifts(sign):
        def passes(policy):
            x = sign * cart_positions(policy)
            return x.mean() > 0.4 and (x > 0.5).mean() > 0.3

        return passes

    logged = []
    stops = stop_once(drifts(-1.0), CARTPOLE_STEPS)

    def log_and_check(learner, metrics):
        logged.append(metrics)
        return stops(learner, metrics)

    learner = PPO(PPOConfig(), seed=0)
    policy = learner.learn(
        "CartPole-v1",
        CARTPOLE_STEPS,
        reward_fn=shaped(-1.0),
        callback=log_and_check,
        progress=False,
    )
    right = learn_until(
        PPO(PPOConfig(), seed=0), "CartPole-v1", CARTPOLE_STEPS, drifts(1.0), reward_fn=shaped(1.0)
    )
    assert drifts(-1.0)(policy) and drifts(1.0)(right)
    # the logged returns stay the env's: CartPole pays 1 per step
    with_episodes = [m for m in logged if "episode_return" in m]
    assert with_episodes
    for m in with_episodes:
        assert m["episode_return"] == pytest.approx(m["episode_length"])


# -- determinism and checkpoints --------------------------------------------------------------
def test_same_seed_same_parameters():
    runs = []
    for seed in (5, 5, 6):
        learner = PPO(SMALL, seed=seed)
        learner.learn("CartPole-v1", 1024, progress=False)
        runs.append(learner)
    assert_same_state(runs[0], runs[1], optimizer_key="optimizer.")
    a, c = learner_state(runs[0]), learner_state(runs[2])
    assert not torch.equal(a["policy.net.0.weight"], c["policy.net.0.weight"])


@pytest.mark.parametrize(
    "config",
    [
        SMALL,
        PPOConfig(
            n_envs=4,
            n_steps=64,
            batch_size=64,
            n_epochs=2,
            normalize_obs=True,
            normalize_reward=True,
            clip_range_vf=0.2,
        ),
    ],
    ids=["default", "normalized"],
)
def test_checkpoint_continues_exactly(tmp_path, config):
    learner = PPO(config, seed=3)
    learner.learn("CartPole-v1", 512, progress=False)
    path = learner.save(tmp_path / "ckpt")
    obs = np.random.default_rng(0).normal(0, 1, (32, 4)).astype(np.float32)
    loaded = load_learner(path)
    assert isinstance(loaded, PPO) and loaded.config == config
    np.testing.assert_array_equal(
        loaded.policy.act(obs, deterministic=True), learner.policy.act(obs, deterministic=True)
    )
    alone = load_policy(path / "policy")
    np.testing.assert_array_equal(
        alone.act(obs, deterministic=True), learner.policy.act(obs, deterministic=True)
    )
    assert_same_state(learner, loaded, optimizer_key="optimizer.")
    learner.learn("CartPole-v1", 512, progress=False)
    loaded.learn("CartPole-v1", 512, progress=False)
    assert_same_state(learner, loaded, optimizer_key="optimizer.")
    if config.normalize_obs:
        assert learner.obs_rms is not None and loaded.obs_rms is not None
        np.testing.assert_array_equal(learner.obs_rms.mean, loaded.obs_rms.mean)
        assert not torch.equal(learner.torch_policy.module.obs_mean, torch.zeros(4))
    if config.normalize_reward:
        assert learner.reward_scaler is not None and loaded.reward_scaler is not None
        np.testing.assert_array_equal(learner.reward_scaler.rms.var, loaded.reward_scaler.rms.var)


def test_save_refuses_to_overwrite_unless_asked(tmp_path):
    learner = PPO(SMALL, seed=0)
    learner.learn("CartPole-v1", 256, progress=False)
    path = learner.save(tmp_path / "ckpt")
    with pytest.raises(UserError, match="already exists"):
        learner.save(path)
    learner.learn("CartPole-v1", 256, progress=False)
    learner.save(path, overwrite=True)
    assert load_learner(path).env_steps == learner.env_steps == 512
    (tmp_path / "other").mkdir()
    with pytest.raises(UserError, match="not a learner checkpoint"):
        learner.save(tmp_path / "other", overwrite=True)
    with pytest.raises(UserError, match="not a learner checkpoint"):
        load_learner(tmp_path / "other")


def test_resume_finishes_the_saved_learn_call(tmp_path):
    def save_once(learner, _):
        if learner.n_updates == 2:
            learner.save(tmp_path / "mid")

    PPO(SMALL, seed=0).learn("CartPole-v1", 1024, callback=save_once, progress=False)
    loaded = load_learner(tmp_path / "mid")
    assert loaded.env_steps == 512 and loaded.span == (0, 1024)
    loaded.resume("CartPole-v1", progress=False)
    assert loaded.env_steps == 1024


# -- spaces -----------------------------------------------------------------------------------
def test_ppo_on_multidiscrete_actions():
    env = SyncVectorEnv([MultiDiscreteEnv for _ in range(4)])
    learner = PPO(PPOConfig(n_envs=4, n_steps=32, batch_size=64, learning_rate=3e-3), seed=0)
    policy = learner.learn(env, 2048, progress=False)  # the env asserts every action is valid
    space = env.single_action_space
    rollout = learner.collect()
    assert rollout.actions.shape == (32, 4, 2)
    assert all(space.contains(a) for a in rollout.env_actions.reshape(-1, 2))
    assert set(rollout.env_actions[..., 0].ravel()) <= {-1, 0, 1}
    obs = np.random.default_rng(0).uniform(-1, 1, (64, 2)).astype(np.float32)
    greedy = policy.act(obs, deterministic=True)
    assert all(space.contains(a) for a in greedy)
    # a bandit with the best action (1, 0): learned within 2k steps
    assert (greedy == [1, 0]).all(1).mean() > 0.9


@pytest.mark.parametrize("channels_first", [False, True])
def test_ppo_on_image_observations(channels_first):
    env = SyncVectorEnv([lambda: ImageEnv(channels_first=channels_first) for _ in range(2)])
    learner = PPO(PPOConfig(n_envs=2, n_steps=64, batch_size=64, n_epochs=4), seed=0)
    policy = learner.learn(env, 384, progress=False)
    assert learner.torch_policy.architecture["network"] == "cnn"
    assert learner.env_steps == 384
    shape = env.single_observation_space.shape
    obs = np.stack([np.full(shape, 20, np.uint8), np.full(shape, 220, np.uint8)])
    assert all(env.single_action_space.contains(a) for a in policy.act(obs))
    assert policy.act(obs, deterministic=True).shape == (2,)


# -- errors and control -----------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"n_epochs": 0}, "n_epochs"),
        ({"batch_size": -1}, "batch_size"),
        ({"clip_range": 0.0}, "clip_range"),
        ({"target_kl": -0.1}, "target_kl"),
        ({"lr_schedule": "cosine"}, "lr_schedule"),
        ({"clip_schedule": "step"}, "clip_schedule"),
        ({"gamma": 1.5}, "gamma"),
        ({"n_envs": 0}, "n_envs"),
        ({"activation": "gelu"}, "activation"),
        ({"hidden_sizes": ()}, "hidden_sizes"),
    ],
)
def test_bad_config_fields_are_named(kwargs, field):
    with pytest.raises(UserError, match=field):
        PPOConfig(**kwargs)


def test_wrong_config_class_and_mismatched_env_are_refused():
    with pytest.raises(UserError, match="PPO takes a PPOConfig, got A2CConfig"):
        PPO(A2CConfig())
    learner = PPO(SMALL, seed=0)
    learner.learn("CartPole-v1", 256, progress=False)
    with pytest.raises(UserError, match="the learner was built for .* the env is"):
        learner.learn("Acrobot-v1", 256, progress=False)
    with pytest.raises(UserError, match="the learner was built for"):
        learner.learn("Pendulum-v1", 256, progress=False)
    with pytest.raises(UserError, match="total_steps must be at least 1"):
        learner.learn("CartPole-v1", 0, progress=False)
    with pytest.raises(UserError, match="no policy yet"):
        _ = PPO(SMALL).policy


def test_callback_returning_false_stops_learning():
    calls = []

    def stop_after_two(learner, metrics):
        calls.append(metrics)
        return len(calls) < 2

    learner = PPO(SMALL, seed=0)
    learner.learn("CartPole-v1", 100_000, callback=stop_after_two, progress=False)
    assert len(calls) == 2 and learner.n_updates == 2
    assert learner.env_steps == 2 * SMALL.n_envs * SMALL.n_steps
    assert {"policy_loss", "value_loss", "entropy", "approx_kl", "steps_per_second"} <= set(
        calls[0]
    )


def test_schedules_and_target_kl():
    logged = []
    config = PPOConfig(n_envs=4, n_steps=64, batch_size=64, n_epochs=10, target_kl=1e-9)
    PPO(config, seed=0).learn(
        "CartPole-v1", 1024, callback=lambda _, m: logged.append(m), progress=False
    )
    lrs = [m["learning_rate"] for m in logged]
    clips = [m["clip_range"] for m in logged]
    assert len(lrs) == 4 and lrs == sorted(lrs, reverse=True) and lrs[0] < config.learning_rate
    assert clips[-1] == pytest.approx(0.0) and clips[0] == pytest.approx(0.2 * 0.75)
    # as in SB3, progress is measured after each rollout: the last update has step size 0
    assert lrs[-1] == 0.0
    # the approximate KL exceeds the target after the first epoch: one pass of 4 minibatches...
    assert [m["gradient_steps"] for m in logged[:-1]] == [4, 4, 4]
    # ...except when the step size is 0 and the policy cannot move: all 10 epochs
    assert logged[-1]["gradient_steps"] == 40 and logged[-1]["approx_kl"] == 0.0


def test_collect_and_update_called_directly_use_the_initial_schedule_values():
    # an adversarial trainer drives collect/update itself: outside learn() the linear schedules
    # must not read as finished (lr 0, clip 0), or the policy would never move
    learner = PPO(SMALL, seed=0)
    learner.setup("CartPole-v1")
    before = [p.detach().clone() for p in learner.policy_module.parameters()]
    metrics = learner.update(learner.collect())
    assert metrics["learning_rate"] == SMALL.learning_rate
    assert metrics["clip_range"] == SMALL.clip_range
    after = list(learner.policy_module.parameters())
    assert any(not torch.equal(a, b) for a, b in zip(before, after, strict=True))


def test_setup_with_the_attached_env_continues_its_episodes():
    env = make_vec("CartPole-v1", 4)
    learner = PPO(SMALL, seed=0)
    learner.setup(env)
    learner.collect()
    obs = learner.collector.obs.copy()
    learner.setup(env)  # same env: no reset
    np.testing.assert_array_equal(learner.collector.obs, obs)


def test_replaced_parameters_are_a_clear_error_not_a_silent_stall():
    import copy

    learner = PPO(SMALL, seed=0)
    learner.setup("CartPole-v1")
    clone = copy.deepcopy(learner)
    with pytest.raises(UserError, match="no longer share"):
        clone.update(clone.collect())


def test_training_runs_on_the_configured_threads():
    seen = []
    learner = PPO(dataclasses.replace(SMALL, threads=2), seed=0)
    before = torch.get_num_threads()
    learner.learn(
        "CartPole-v1", 256, callback=lambda *_: seen.append(torch.get_num_threads()), progress=False
    )
    assert seen == [2] and torch.get_num_threads() == before
    auto = PPO(SMALL, seed=0)
    auto.learn(
        "CartPole-v1", 256, callback=lambda *_: seen.append(torch.get_num_threads()), progress=False
    )
    assert seen[-1] == 1  # automatic: one thread for an MLP policy


@pytest.mark.parametrize(
    "change",
    [
        lambda state: state.pop("env_steps"),
        lambda state: state.update(span="soon"),
        lambda state: state.update(format_version=99),
        lambda state: state.update(rng={"bit_generator": "nope"}),
    ],
    ids=["missing field", "bad span", "newer format", "bad generator"],
)
def test_corrupt_checkpoint_is_a_clear_data_error(tmp_path, change):
    import json

    from apprentice.errors import DataError

    learner = PPO(SMALL, seed=0)
    learner.learn("CartPole-v1", 256, progress=False)
    folder = learner.save(tmp_path / "ckpt")
    state = json.loads((folder / "learner.json").read_text())
    change(state)
    (folder / "learner.json").write_text(json.dumps(state))
    with pytest.raises(DataError, match="learner.json"):
        load_learner(folder)
