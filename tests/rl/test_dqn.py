import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode

from apprentice.data.types import Transitions
from apprentice.envs import make_vec
from apprentice.errors import DataError, UserError
from apprentice.eval import evaluate
from apprentice.nn.policy import load_policy
from apprentice.nn.q_policy import QPolicy
from apprentice.rl.dqn import (
    DQN,
    DQNConfig,
    ReplayBuffer,
    linear_epsilon,
    polyak,
    td_loss,
    td_targets,
)
from apprentice.rl.learner import load_learner
from learner_checks import learn_until
from toy_envs import CountEnv


@pytest.fixture(autouse=True, scope="module")
def one_thread():
    """Small networks are fastest (and bitwise reproducible) on one thread."""
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


TINY = DQNConfig(
    n_envs=2,
    buffer_size=100,
    learning_starts=40,
    batch_size=16,
    train_freq=8,
    gradient_steps=4,
    target_update_interval=20,
    tau=0.5,
    double_dqn=True,
    hidden_sizes=(16,),
)
"""A config that exercises everything in a few hundred steps (the buffer wraps)."""


def parameters(learner):
    return [p.detach().clone() for p in learner.q_policy.module.parameters()]


# -- exact tests --------------------------------------------------------------------------------
def test_td_targets_hand_values():
    rewards = torch.tensor([1.0, 2.0, -1.0])
    terminated = torch.tensor([False, True, False])
    next_q_target = torch.tensor([[1.0, 3.0], [5.0, 2.0], [-2.0, -4.0]])
    next_q_online = torch.tensor([[4.0, 0.0], [0.0, 4.0], [0.0, 1.0]])
    # vanilla: r + 0.5 * max_a Q'(s', a), no bootstrap where terminated
    vanilla = td_targets(rewards, terminated, next_q_target, None, 0.5, double=False)
    torch.testing.assert_close(vanilla, torch.tensor([1 + 0.5 * 3, 2.0, -1 + 0.5 * -2]))
    # double: the online net picks a* = (0, 1, 1), the target net values it
    double = td_targets(rewards, terminated, next_q_target, next_q_online, 0.5, double=True)
    torch.testing.assert_close(double, torch.tensor([1 + 0.5 * 1, 2.0, -1 + 0.5 * -4]))
    # terminated as floats works the same
    as_float = td_targets(rewards, terminated.float(), next_q_target, None, 0.5, double=False)
    torch.testing.assert_close(as_float, vanilla)
    with pytest.raises(ValueError, match="next_q_online"):
        td_targets(rewards, terminated, next_q_target, None, 0.5, double=True)


def test_td_loss_hand_values():
    q = torch.tensor([0.0, 3.0, -1.0], requires_grad=True)
    y = torch.tensor([0.5, 0.0, -1.0])
    # Huber, delta 1: 0.5 * 0.5^2, |3| - 0.5, 0
    huber = td_loss(q, y, huber=True)
    assert huber.item() == pytest.approx((0.125 + 2.5 + 0.0) / 3)
    huber.backward()
    torch.testing.assert_close(q.grad, torch.tensor([-0.5, 1.0, 0.0]) / 3)
    assert td_loss(q, y, huber=False).item() == pytest.approx((0.25 + 9.0 + 0.0) / 3)


def test_polyak_and_epsilon_schedule_hand_values():
    online, target = torch.nn.Linear(1, 1), torch.nn.Linear(1, 1)
    with torch.no_grad():
        online.weight.fill_(1.0), online.bias.fill_(-2.0)
        target.weight.fill_(3.0), target.bias.fill_(2.0)
    polyak(target, online, 0.25)
    assert (target.weight.item(), target.bias.item()) == pytest.approx((2.5, 1.0))
    polyak(target, online, 1.0)
    assert (target.weight.item(), target.bias.item()) == (1.0, -2.0)

    cfg = DQNConfig(
        exploration_fraction=0.2, exploration_initial_eps=1.0, exploration_final_eps=0.1
    )
    assert [linear_epsilon(cfg, p) for p in (0.0, 0.1, 0.2, 0.7)] == pytest.approx(
        [1.0, 0.55, 0.1, 0.1]
    )
    assert linear_epsilon(DQNConfig(exploration_fraction=0.0), 0.0) == 0.04


@pytest.mark.parametrize(
    "change",
    [{"gamma": 1.5}, {"tau": 0.0}, {"batch_size": 0}, {"exploration_final_eps": -0.1}],
)
def test_bad_config_fails_at_construction(change):
    with pytest.raises(UserError, match=next(iter(change))):
        DQNConfig(**change)


def test_replay_buffer_wraps_around():
    buffer = ReplayBuffer(3, spaces.Box(0, 10, (1,), np.float32))

    def batch(values):
        v = np.array(values, np.float32)
        n = len(v)
        return Transitions(
            obs=v[:, None],
            actions=np.arange(n),
            rewards=v,
            next_obs=v[:, None] + 1,
            terminated=v > 2,
            truncated=np.zeros(n, bool),
        )

    buffer.add(batch([0, 1]))
    assert (buffer.pos, buffer.size) == (2, 2)
    buffer.add(batch([2, 3]))
    assert (buffer.pos, buffer.size) == (1, 3)
    np.testing.assert_array_equal(buffer.rewards, [3, 1, 2])
    np.testing.assert_array_equal(buffer.next_obs[:, 0], [4, 2, 3])
    np.testing.assert_array_equal(buffer.terminated, [True, False, False])
    buffer.add(batch([4, 5, 6, 7]))  # more than fits: only the newest three stay
    assert (buffer.pos, buffer.size) == (2, 3)
    np.testing.assert_array_equal(buffer.rewards, [6, 7, 5])


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_collect_stores_true_transitions(mode):
    # copy 0 terminates at t = 5; copy 1 is truncated by a time limit at t = 3
    env = gym.vector.SyncVectorEnv(
        [lambda: CountEnv(5), lambda: gym.wrappers.TimeLimit(CountEnv(5), 3)],
        autoreset_mode=mode,
    )
    cfg = DQNConfig(n_envs=2, train_freq=12, learning_starts=0, hidden_sizes=(8,))
    learner = DQN(cfg, seed=0)
    learner.setup(env)
    batch = learner.collect()
    buf = learner.buffer
    # NEXT_STEP: copy 0 stores 5 + 5 steps (2 resets left out), copy 1 3 + 3 + 3 (3 resets);
    # SAME_STEP: every step is a transition
    next_step = mode == AutoresetMode.NEXT_STEP
    assert buf.size == len(batch.obs) == (19 if next_step else 24)
    assert learner.env_steps == 24
    obs, nxt = buf.obs[: buf.size, 0], buf.next_obs[: buf.size, 0]
    np.testing.assert_array_equal(nxt, obs + 1)  # no reset step, true final observations
    np.testing.assert_array_equal(buf.terminated[: buf.size], nxt == 5)
    assert batch.truncated.sum() == (3 if next_step else 4)
    assert np.all(nxt[batch.truncated] == 3)
    assert not batch.terminated[batch.truncated].any()  # truncated transitions bootstrap
    np.testing.assert_array_equal(buf.rewards[: buf.size], buf.actions[: buf.size])
    assert learner.episode_stats["episodes"] == (5 if next_step else 6)


def test_terminal_state_at_the_time_limit_is_terminated():
    env = gym.vector.SyncVectorEnv([lambda: gym.wrappers.TimeLimit(CountEnv(3), 3)])
    learner = DQN(DQNConfig(n_envs=1, train_freq=4, hidden_sizes=(8,)), seed=0)
    learner.setup(env)
    batch = learner.collect()
    np.testing.assert_array_equal(batch.next_obs[:, 0], [1, 2, 3])
    np.testing.assert_array_equal(batch.terminated, [False, False, True])
    assert not batch.truncated.any()


# -- learning -------------------------------------------------------------------------------------
def test_learns_cartpole():
    cfg = DQNConfig(hidden_sizes=(64, 64))

    def score(policy):
        env = make_vec("CartPole-v1", 4)
        return evaluate(policy, env, n_episodes=20, deterministic=True, seed=1).mean_return

    policy = learn_until(DQN(cfg, seed=0), "CartPole-v1", 40_000, lambda p: score(p) >= 475)
    assert score(policy) >= 475


def test_reward_fn_replaces_env_reward():
    """CountEnv pays the action (1 is best); a reward_fn paying for action 0 reverses the optimum."""
    cfg = DQNConfig(
        n_envs=2,
        learning_starts=200,
        train_freq=8,
        gradient_steps=8,
        gamma=0.9,
        exploration_fraction=0.3,
        learning_rate=3e-3,
        hidden_sizes=(32,),
    )
    calls = []

    def pays_for_zero(obs, actions, next_obs, terminated):
        calls.append((obs.shape, actions.shape, next_obs.shape, terminated.dtype))
        return torch.from_numpy((actions == 0).astype(np.float32))

    def count_envs():
        return gym.vector.SyncVectorEnv([lambda: CountEnv(5)] * 2)

    states = np.arange(5, dtype=np.float32)[:, None]
    env_learner = DQN(cfg, seed=0)
    env_learner.learn(count_envs(), 1200, progress=False)
    np.testing.assert_array_equal(env_learner.policy.act(states, deterministic=True), 1)

    learner = DQN(cfg, seed=0)
    learner.learn(count_envs(), 1200, reward_fn=pays_for_zero, progress=False)
    np.testing.assert_array_equal(learner.policy.act(states, deterministic=True), 0)
    buf = learner.buffer
    np.testing.assert_array_equal(buf.rewards[: buf.size], buf.actions[: buf.size] == 0)
    # one batched call per collect, then one per minibatch drawn (relabelling replayed rewards)
    assert len(calls) == learner.n_updates + learner.gradient_steps
    n = calls[0][1][0]
    assert 0 < n <= 16 and calls[0] == ((n, 1), (n,), (n, 1), np.dtype(bool))
    assert ((cfg.batch_size, 1), (cfg.batch_size,)) in [c[:2] for c in calls]
    # episode statistics stay the env's: a near-greedy policy for action 0 earns little of it
    assert learner.episode_stats["episode_return"] < 1.0


def test_reward_fn_with_wrong_shape_is_a_clear_error():
    learner = DQN(TINY, seed=0)
    learner.setup("CartPole-v1")
    with pytest.raises(UserError, match="one reward per transition"):
        learner.collect(reward_fn=lambda o, a, n, t: np.zeros((len(o), 2)))


# -- reproducibility and checkpoints --------------------------------------------------------------
def test_same_seed_same_parameters():
    runs = [DQN(TINY, seed=s) for s in (3, 3, 4)]
    for learner in runs:
        learner.learn("CartPole-v1", 160, progress=False)
    assert runs[0].gradient_steps > 0
    a, b, c = (parameters(learner) for learner in runs)
    assert all(torch.equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(torch.equal(x, z) for x, z in zip(a, c, strict=True))


def test_saved_policy_acts_identically(tmp_path):
    learner = DQN(TINY, seed=0)
    policy = learner.learn("CartPole-v1", 96, progress=False)
    obs = np.random.default_rng(0).normal(size=(256, 4)).astype(np.float32)
    loaded = load_policy(policy.save(tmp_path / "policy"))
    assert isinstance(loaded, QPolicy) and loaded.epsilon == 0.0
    np.testing.assert_array_equal(
        loaded.act(obs, deterministic=True), policy.act(obs, deterministic=True)
    )
    np.testing.assert_array_equal(loaded.act(obs), policy.act(obs, deterministic=True))
    torch.testing.assert_close(loaded.q_values(obs), policy.q_values(obs))


def test_q_policy_epsilon_greedy_round_trip(tmp_path):
    obs_space, act_space = spaces.Box(-1, 1, (3,), np.float32), spaces.Discrete(3, start=1)
    policy = QPolicy(obs_space, act_space, hidden_sizes=(8,), epsilon=0.5, seed=1)
    obs = np.random.default_rng(1).uniform(-1, 1, (400, 3)).astype(np.float32)
    greedy = policy.act(obs, deterministic=True)
    assert set(np.unique(greedy)) <= {1, 2, 3}
    loaded = load_policy(policy.save(tmp_path / "q"))
    assert isinstance(loaded, QPolicy) and loaded.epsilon == 0.5
    policy.seed(7), loaded.seed(7)
    sampled = policy.act(obs)
    np.testing.assert_array_equal(sampled, loaded.act(obs))
    assert all(act_space.contains(a) for a in sampled)
    changed = (sampled != greedy).mean()  # half explore, two thirds of those pick another action
    assert 0.25 < changed < 0.42
    with pytest.raises(UserError, match="epsilon"):
        QPolicy(obs_space, act_space, epsilon=1.5)


def test_corrupted_q_policy_is_a_data_error(tmp_path):
    policy = QPolicy(spaces.Box(-1, 1, (3,), np.float32), spaces.Discrete(2), hidden_sizes=(8,))
    folder = policy.save(tmp_path / "q")
    config = folder / "config.json"
    config.write_text(config.read_text().replace('"epsilon": 0.0', '"epsilon": 2.0'))
    with pytest.raises(DataError, match="do not make a q policy"):
        load_policy(folder)


def test_resume_continues_exactly(tmp_path):
    steps = 128
    learner = DQN(TINY, seed=5)
    learner.learn("CartPole-v1", steps, progress=False)
    learner.save(tmp_path / "ckpt")
    learner.learn("CartPole-v1", steps, progress=False)
    assert learner.buffer.size == TINY.buffer_size  # full: new transitions overwrite old ones

    loaded = load_learner(tmp_path / "ckpt")
    assert isinstance(loaded, DQN)
    loaded.learn("CartPole-v1", steps, progress=False)
    for x, y in zip(parameters(learner), parameters(loaded), strict=True):
        torch.testing.assert_close(x, y, rtol=0, atol=0)
    for x, y in zip(learner.target_net.parameters(), loaded.target_net.parameters(), strict=True):
        torch.testing.assert_close(x, y, rtol=0, atol=0)
    np.testing.assert_array_equal(learner.buffer.obs, loaded.buffer.obs)
    assert (learner.buffer.pos, learner.env_steps, learner.gradient_steps) == (
        loaded.buffer.pos,
        loaded.env_steps,
        loaded.gradient_steps,
    )


# -- errors -----------------------------------------------------------------------------------------
def test_box_actions_are_a_clear_error():
    box = spaces.Box(-1, 1, (1,), np.float32)
    with pytest.raises(UserError, match="Discrete action space"):
        QPolicy(spaces.Box(-1, 1, (3,), np.float32), box)
    with pytest.raises(UserError, match="DQN needs a Discrete action space.*PPO"):
        DQN(DQNConfig(n_envs=1), seed=0).learn("Pendulum-v1", 10, progress=False)
