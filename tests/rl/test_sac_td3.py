"""SAC, TD3 and CrossQ: hand-checked losses, the learner contract, and learning Pendulum."""

import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces

from apprentice.envs import make_vec
from apprentice.errors import UserError
from apprentice.eval import evaluate
from apprentice.nn.networks import mlp
from apprentice.nn.policy import load_policy
from apprentice.nn.squashed_policy import SquashedPolicy, squash_correction
from apprentice.rl import SAC, TD3, CrossQ, CrossQConfig, SACConfig, TD3Config, load_learner
from apprentice.rl.crossq import RenormTwinCritic
from apprentice.rl.offpolicy import TwinCritic, clipped_double_q_target, critic_loss
from apprentice.rl.sac import temperature_loss
from apprentice.rl.td3 import smoothed_target_actions
from learner_checks import assert_same_actions, assert_same_state, learn_until

ALGOS = {"sac": (SAC, SACConfig), "td3": (TD3, TD3Config), "crossq": (CrossQ, CrossQConfig)}
TINY = {
    "n_envs": 2,
    "buffer_size": 150,
    "learning_starts": 40,
    "batch_size": 16,
    "train_freq": 4,
    "hidden_sizes": (16,),
}
"""Exercises everything in a few hundred steps (the buffer wraps)."""


def tiny(name, **change):
    cls, config = ALGOS[name]
    return cls, config(**{**TINY, **change})


# -- exact tests ----------------------------------------------------------------------------------
def test_soft_and_clipped_double_q_targets_hand_values():
    rewards = torch.tensor([1.0, 2.0])
    terminated = torch.tensor([False, True])
    next_q = torch.tensor([[3.0, 5.0], [4.0, 1.0]])  # two critics, two transitions
    # TD3: r + gamma * min_i Q'_i, nothing past a terminal state
    td3 = clipped_double_q_target(rewards, terminated, next_q, 0.5)
    torch.testing.assert_close(td3, torch.tensor([1 + 0.5 * 3, 2.0]))
    # SAC: the soft value subtracts alpha * log pi(a'|s')
    log_prob = torch.tensor([-2.0, 0.5])
    sac = clipped_double_q_target(rewards, terminated, next_q, 0.5, log_prob, alpha=0.1)
    torch.testing.assert_close(sac, torch.tensor([1 + 0.5 * (3 + 0.2), 2.0]))
    q = torch.tensor([[2.0, 2.0], [3.0, 0.0]])
    y = torch.tensor([2.5, 2.0])
    # sum over critics of each one's mean squared error
    assert critic_loss(q, y).item() == pytest.approx((0.25 + 0) / 2 + (0.25 + 4) / 2)


def test_temperature_loss_hand_value_and_direction():
    log_alpha = torch.tensor(math.log(0.5), requires_grad=True)
    log_prob = torch.tensor([-1.0, -3.0], requires_grad=True)
    loss = temperature_loss(log_alpha, log_prob, target_entropy=-1.0)
    # -mean(log_alpha * (log_prob + H)) = -log(0.5) * mean(-2, -4) = 3 log(0.5)
    assert loss.item() == pytest.approx(3 * math.log(0.5))
    loss.backward()
    # entropy (mean -log_prob = 2) above the target (-1): the gradient lowers alpha
    assert log_alpha.grad.item() == pytest.approx(3.0)
    assert log_prob.grad is None  # the policy's log-densities are held fixed


def test_td3_target_smoothing_hand_values():
    target = torch.tensor([[0.0, 0.9], [-0.95, 0.2]])
    noise = torch.tensor([[0.7, 0.3], [-0.1, -0.6]])
    out = smoothed_target_actions(target, noise, noise_clip=0.5)
    # noise clipped to +-0.5, then the sum to [-1, 1]
    torch.testing.assert_close(out, torch.tensor([[0.5, 1.0], [-1.0, -0.3]]))


def test_squashed_log_prob_is_the_change_of_variables():
    box = spaces.Box(-2.0, 2.0, (2,), np.float32)
    policy = SquashedPolicy(spaces.Box(-1, 1, (3,), np.float32), box, hidden_sizes=(8,), seed=0)
    x = policy.encode(np.random.default_rng(0).normal(size=(5, 3)).astype(np.float32))
    gen = torch.Generator().manual_seed(1)
    a, log_prob = policy.sample(x, gen)
    mean, log_std = policy.mean_log_std(x)
    u = torch.atanh(a.clamp(-1 + 1e-6, 1 - 1e-6))
    normal = torch.distributions.Normal(mean, log_std.exp())
    expected = normal.log_prob(u).sum(-1) - torch.log(1 - a.pow(2) + 1e-12).sum(-1)
    torch.testing.assert_close(log_prob, expected, rtol=1e-3, atol=1e-3)
    big = torch.tensor([[30.0, -30.0]])  # stable where 1 - tanh^2 underflows
    assert torch.isfinite(squash_correction(big)).all()
    # [-1, 1] maps onto the bounds and back
    env_a = policy.to_actions(torch.tensor([[-1.0, 0.5]]))
    np.testing.assert_allclose(env_a, [[-2.0, 1.0]])
    torch.testing.assert_close(policy.to_unit(env_a), torch.tensor([[-1.0, 0.5]]))


def test_twin_critic_members_are_independent_mlps():
    critic = TwinCritic(5, (7, 6), "relu")
    x = torch.randn(4, 5)
    out = critic(x)
    assert out.shape == (2, 4)
    for i in range(2):
        net = mlp(5, 1, (7, 6), "relu")
        with torch.no_grad():
            for layer, w, b in zip(net[::2], critic.weights, critic.biases, strict=True):
                layer.weight.copy_(w[i].T)
                layer.bias.copy_(b[i, 0])
        torch.testing.assert_close(out[i], net(x)[:, 0])
    assert not torch.equal(critic.weights[0][0], critic.weights[0][1])
    # frozen: the value's gradient reaches the input (the actor's actions), not the critics
    x = torch.randn(4, 5, requires_grad=True)
    critic(x, frozen=True).sum().backward()
    assert x.grad is not None and all(w.grad is None for w in critic.weights)


def test_sac_step_losses_equal_a_plain_computation():
    """The batched critics and the one-pass step give the losses of plain nn.Linear critics."""
    cls, cfg = tiny("sac")
    learner = cls(cfg, seed=0)
    learner.learn("Pendulum-v1", 60, progress=False)
    actor = learner.actor
    mb = learner.replay.sample(16, torch.Generator().manual_seed(0))
    x, next_x = actor.encode(mb["obs"]), actor.encode(mb["next_obs"])
    a = actor.to_unit(mb["actions"])
    r, done = torch.from_numpy(mb["rewards"]), torch.from_numpy(mb["terminated"]).float()

    def plain(critic):  # each member as its own nn.Sequential of nn.Linear layers
        nets = []
        for i in range(2):
            net = mlp(4, 1, (16,), "relu")  # Pendulum: 3 observed, 1 action
            with torch.no_grad():
                for layer, w, b in zip(net[::2], critic.weights, critic.biases, strict=True):
                    layer.weight.copy_(w[i].T)
                    layer.bias.copy_(b[i, 0])
            nets.append(net)
        return lambda s, u: torch.stack([n(torch.cat([s, u], -1))[:, 0] for n in nets])

    q, q_target = plain(learner.critic), plain(learner.critic_target)
    gen = torch.Generator()
    gen.set_state(learner.generator.get_state())
    alpha = learner.log_alpha.detach().exp()
    with torch.no_grad():
        pi, log_prob = actor.sample(x, gen)  # the step draws the actor's sample first
        next_a, next_log_prob = actor.sample(next_x, gen)
        soft = q_target(next_x, next_a).min(0).values - alpha * next_log_prob
        y = r + cfg.gamma * (1 - done) * soft
        expected_critic = ((q(x, a) - y) ** 2).mean(1).sum()
        expected_actor = (alpha * log_prob - q(x, pi).min(0).values).mean()
    from apprentice.rl.offpolicy import Minibatch

    metrics = learner._gradient_step(
        Minibatch(
            x=x, actions=a, rewards=r, terminated=torch.from_numpy(mb["terminated"]), next_x=next_x
        )
    )
    assert metrics["critic_loss"] == pytest.approx(float(expected_critic), rel=1e-5)
    assert metrics["actor_loss"] == pytest.approx(float(expected_actor), rel=1e-5, abs=1e-6)


def test_batch_renorm_hand_values():
    """Warm-up: batch statistics; after: renormalised towards the running ones, r and d clipped."""
    critic = RenormTwinCritic(1, (), "relu", momentum=0.5, eps=0.0, warmup=1, n=1)
    h = torch.tensor([[[1.0], [3.0]]])  # one member, two rows: mean 2, std 1
    # warm-up step: (h - 2) / 1; the running mean moves halfway from 0 to 2, the var from 1 to 1
    torch.testing.assert_close(
        critic.normalise(0, h, False, False), torch.tensor([[[-1.0], [1.0]]])
    )
    assert critic.mean0.item() == 2.0 / 2 and critic.var0.item() == 1.0
    # renormalised: r = std / running std = 1, d = (2 - 1) / 1 = 1: the batch is shifted by +1
    out = critic.normalise(0, h, False, True)
    torch.testing.assert_close(out, torch.tensor([[[0.0], [2.0]]]))
    # a batch 10x as spread: r clipped to 3, so the rows land at +-3 (+ d)
    wide = torch.tensor([[[-10.0], [10.0]]])
    mean, std = critic.mean0.item(), critic.var0.sqrt().item()
    d = max(-5.0, min(5.0, (0.0 - mean) / std))
    torch.testing.assert_close(
        critic.normalise(0, wide, False, True), torch.tensor([[[-3.0 + d], [3.0 + d]]])
    )
    # frozen: the running statistics, nothing updated
    before = critic.mean0.clone()
    frozen = critic.normalise(0, h, True, True)
    torch.testing.assert_close(frozen, (h - before) / critic.var0.sqrt())
    assert torch.equal(critic.mean0, before)


def test_crossq_one_joint_pass_and_no_targets():
    cls, cfg = tiny("crossq", learning_starts=20, renorm_warmup=0)
    learner = cls(cfg, seed=0)
    learner.learn("Pendulum-v1", 40, progress=False)
    assert learner.critic_target is None
    assert int(learner.critic.steps) == learner.gradient_steps == 20  # one training pass a step
    assert "critic_target.weights.0" not in learner.state_tensors()


# -- the learner contract ------------------------------------------------------------------------
@pytest.mark.parametrize("name", ALGOS)
def test_same_seed_same_state(name):
    cls, cfg = tiny(name)
    runs = [cls(cfg, seed=s) for s in (3, 3, 4)]
    for learner in runs:
        learner.learn("Pendulum-v1", 120, progress=False)
    assert runs[0].gradient_steps == 80  # utd 1 after 40 random steps
    assert_same_state(runs[0], runs[1])
    assert not torch.equal(runs[0].critic.weights[0].detach(), runs[2].critic.weights[0].detach())


@pytest.mark.parametrize("name", ALGOS)
def test_resume_continues_exactly(name, tmp_path):
    cls, cfg = tiny(name, normalize_obs=True)
    learner = cls(cfg, seed=5)
    learner.learn("Pendulum-v1", 96, progress=False)
    learner.save(tmp_path / "ckpt")
    learner.learn("Pendulum-v1", 96, progress=False)
    assert learner.buffer.size == cfg.buffer_size  # wrapped: new rows overwrote old ones
    loaded = load_learner(tmp_path / "ckpt")
    assert isinstance(loaded, cls)
    loaded.learn("Pendulum-v1", 96, progress=False)
    assert_same_state(learner, loaded, optimizer_key="optimizer")
    assert learner.buffer.pos == loaded.buffer.pos
    assert learner.gradient_steps == loaded.gradient_steps


@pytest.mark.parametrize("name", ALGOS)
def test_saved_policy_acts_identically(name, tmp_path):
    cls, cfg = tiny(name, normalize_obs=True)
    learner = cls(cfg, seed=0)
    policy = learner.learn("Pendulum-v1", 80, progress=False)
    loaded = load_policy(policy.save(tmp_path / "policy"))
    assert isinstance(loaded, SquashedPolicy) and loaded.stochastic == (name != "td3")
    assert_same_actions(policy, loaded)
    obs = np.random.default_rng(0).normal(size=(32, 3)).astype(np.float32)
    acts = loaded.act(obs)
    assert acts.shape == (32, 1) and np.all(np.abs(acts) <= 2.0)


@pytest.mark.parametrize("name", ALGOS)
def test_update_to_data_ratio(name):
    cls, cfg = tiny(name, utd_ratio=0.5, train_freq=3)
    learner = cls(cfg, seed=0)
    learner.learn("Pendulum-v1", 100, progress=False)  # 17 collects of 6 steps: 102 env steps
    assert learner.env_steps == 102
    assert learner.gradient_steps == math.floor(0.5 * (102 - 40))


@pytest.mark.parametrize("name", ALGOS)
def test_reward_fn_relabels_replayed_transitions(name):
    """A reward that changes after collection reaches every minibatch drawn afterwards."""
    cls, cfg = tiny(name, learning_starts=0)
    learner = cls(cfg, seed=0)
    learner.setup("Pendulum-v1")
    level = [1.0]

    def reward_fn(obs, actions, next_obs, terminated):
        assert actions.shape == (len(obs), 1) and terminated.dtype == bool
        return np.full(len(obs), level[0], np.float32)

    seen = []
    step = learner._gradient_step

    def spy(mb):
        seen.append(mb.rewards.clone())
        return step(mb)

    learner._gradient_step = spy
    batch = learner.collect(reward_fn=reward_fn)
    np.testing.assert_array_equal(batch.rewards, 1.0)  # stored as collected
    level[0] = 7.0  # the learned reward moves on before the update
    learner.update(batch)
    assert seen and all(torch.all(r == 7.0) for r in seen)
    assert np.all(learner.buffer.rewards[: learner.buffer.size] == 1.0)


@pytest.mark.parametrize("name", ALGOS)
def test_learns_pendulum(name):
    """Swing-up within a small budget: a random policy scores about -1200, solved about -150."""
    cls, config = ALGOS[name]
    extra, steps = {
        "sac": ({"learning_rate": 1e-3}, 6000),
        "td3": ({}, 8000),
        "crossq": ({}, 4000),
    }[name]
    cfg = config(learning_starts=1000, hidden_sizes=(64, 64), **extra)

    def score(policy):
        env = make_vec("Pendulum-v1", 4)
        return evaluate(policy, env, n_episodes=8, deterministic=True, seed=1).mean_return

    policy = learn_until(cls(cfg, seed=0), "Pendulum-v1", steps, lambda p: score(p) >= -250)
    assert score(policy) >= -250


# -- errors ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ALGOS)
def test_unsupported_spaces_are_clear_errors(name):
    cls, cfg = tiny(name)
    with pytest.raises(UserError, match=r"Box \(continuous\) action space.*PPO or DQN"):
        cls(cfg, seed=0).learn("CartPole-v1", 10, progress=False)
    vec = spaces.Box(-1, 1, (3,), np.float32)
    with pytest.raises(UserError, match="infinite"):
        cls(cfg, observation_space=vec, action_space=spaces.Box(-np.inf, np.inf, (2,)))
    image = spaces.Box(0, 255, (32, 32, 3), np.uint8)
    with pytest.raises(UserError, match="vector observations.*PPO"):
        cls(cfg, observation_space=image, action_space=spaces.Box(-1, 1, (2,), np.float32))


@pytest.mark.parametrize(
    "change", [{"tau": 0.0}, {"utd_ratio": 0.0}, {"gamma": 1.5}, {"batch_size": 0}]
)
def test_bad_config_fails_at_construction(change):
    for config in (SACConfig, TD3Config):
        with pytest.raises(UserError, match=next(iter(change))):
            config(**change)


def test_env_copies_step_together():
    cls, cfg = tiny("sac", n_envs=3)
    learner = cls(cfg, seed=0)
    env = gym.vector.SyncVectorEnv([lambda: gym.make("Pendulum-v1")] * 3)
    learner.learn(env, 60, progress=False)
    assert learner.env_steps == 60 and learner.buffer.size == 60


class MySAC(SAC):
    """A user's SAC that keeps SACConfig: two classes claim ``sac``."""

    config_class = SACConfig


def test_a_checkpoint_loads_as_the_class_that_wrote_it(tmp_path):
    for cls in (MySAC, SAC):
        _, cfg = tiny("sac")
        learner = cls(cfg, seed=0)
        learner.learn("Pendulum-v1", 64, progress=False)
        assert type(load_learner(learner.save(tmp_path / cls.__name__))) is cls
