import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from apprentice.data import collect
from apprentice.errors import UserError
from apprentice.experts import scripted_expert
from apprentice.nn import RandomPolicy
from toy_envs import ConstantPolicy, CountEnv, FlakyExpert, HashPolicy


def cartpole_policy():
    return scripted_expert("cartpole")


def sync_env(n, mode, **kwargs):
    return SyncVectorEnv(
        [lambda: gym.make("CartPole-v1", **kwargs) for _ in range(n)], autoreset_mode=mode
    )


def by_content(trajs):
    return sorted(trajs, key=lambda t: t.obs.tobytes())


def random_policy(env):
    return RandomPolicy(env.single_observation_space, env.single_action_space, seed=0)


def test_counts_episodes_and_keeps_terminal_observations():
    env = gym.make_vec("CartPole-v1", num_envs=4)
    trajs = collect(random_policy(env), env, n_episodes=10, seed=0)
    assert len(trajs) == 10
    for t in trajs:
        assert t.terminated and not t.truncated
        x, theta = t.obs[-1, 0], t.obs[-1, 2]
        assert abs(x) > 2.4 or abs(theta) > 0.2095  # the final observation is the terminal one
        assert np.all(np.abs(t.obs[:-1, 2]) <= 0.2095)  # ...and no earlier one is
        assert t.rewards is not None and len(t.rewards) == len(t) and t.ret == len(t)


def test_counts_truncations_on_time_limit():
    env = gym.make_vec("CartPole-v1", num_envs=3, max_episode_steps=20)
    trajs = collect(cartpole_policy(), env, n_episodes=7, seed=1)
    assert len(trajs) == 7
    assert all(t.truncated and not t.terminated and len(t) == 20 for t in trajs)


@pytest.mark.parametrize("mode", [AutoresetMode.SAME_STEP, AutoresetMode.DISABLED])
def test_all_autoreset_modes_give_the_same_episodes(mode):
    policy = HashPolicy()
    reference = collect(policy, sync_env(3, AutoresetMode.NEXT_STEP), n_episodes=9, seed=3)
    other = collect(policy, sync_env(3, mode), n_episodes=9, seed=3)
    assert len(reference) == 9
    # NEXT_STEP spends one extra step per reset, so episodes may end in another order
    assert by_content(reference) == by_content(other)


def test_mixed_terminations_and_truncations_across_modes():
    results = []
    for mode in AutoresetMode:
        env = sync_env(4, mode, max_episode_steps=30)
        trajs = collect(FlakyExpert(cartpole_policy(), p=0.4), env, n_episodes=12, seed=5)
        assert len(trajs) == 12
        for t in trajs:
            assert t.truncated == (len(t) == 30) and t.terminated == (len(t) < 30)
        results.append(trajs)
    n_truncated = sum(t.truncated for t in results[0])
    assert 0 < n_truncated < 12  # the test needs both kinds of ending
    assert by_content(results[0]) == by_content(results[1]) == by_content(results[2])


def test_matches_a_hand_written_single_env_loop():
    policy = FlakyExpert(cartpole_policy(), p=0.2)
    env = gym.make_vec("CartPole-v1", num_envs=1, vectorization_mode="sync")
    trajs = collect(policy, env, n_episodes=2, seed=11)
    single = gym.make("CartPole-v1")
    obs, _ = single.reset(seed=11)
    for traj in trajs:
        all_obs, acts = [obs], []
        while True:
            a = policy.act(obs[None])[0]
            acts.append(a)
            obs, _, terminated, truncated, _ = single.step(a)
            all_obs.append(obs)
            if terminated or truncated:
                break
        np.testing.assert_array_equal(traj.obs, np.stack(all_obs))
        np.testing.assert_array_equal(traj.actions, np.array(acts))
        assert traj.terminated == terminated and traj.truncated == truncated
        obs, _ = single.reset()


def test_single_env_is_accepted():
    trajs = collect(ConstantPolicy(1), CountEnv(horizon=5), n_episodes=3, seed=0)
    assert len(trajs) == 3
    for t in trajs:
        np.testing.assert_array_equal(t.obs[:, 0], np.arange(6))
        assert t.ret == 5.0 and t.terminated


def test_n_steps_returns_whole_episodes():
    env = SyncVectorEnv([lambda: CountEnv(horizon=5) for _ in range(2)])
    trajs = collect(ConstantPolicy(0), env, n_steps=12, seed=0)
    assert sum(len(t) for t in trajs) >= 12
    assert all(len(t) == 5 and t.terminated for t in trajs)


def test_episode_quota_is_spread_over_copies():
    # copy i of 4 has horizon i + 2: taking the first 6 episodes to finish would favour short ones
    env = SyncVectorEnv([lambda h=h: CountEnv(horizon=h) for h in (2, 3, 4, 5)])
    trajs = collect(ConstantPolicy(1), env, n_episodes=6, seed=0)
    assert sorted(len(t) for t in trajs) == [2, 2, 3, 3, 4, 5]


def test_records_infos_per_step():
    env = SyncVectorEnv([lambda: CountEnv(horizon=4) for _ in range(2)])
    for mode in AutoresetMode:
        env = SyncVectorEnv([lambda: CountEnv(horizon=4) for _ in range(2)], autoreset_mode=mode)
        trajs = collect(ConstantPolicy(1), env, n_episodes=4, seed=0, record_infos=True)
        for t in trajs:
            assert t.infos is not None
            assert [int(i["t"]) for i in t.infos] == [1, 2, 3, 4]
            assert "is_success" not in t.infos[0] and bool(t.infos[-1]["is_success"])


def test_same_seed_same_result_and_different_seed_differs():
    env = gym.make_vec("CartPole-v1", num_envs=4)
    a = collect(random_policy(env), env, n_episodes=8, seed=42)
    b = collect(random_policy(env), env, n_episodes=8, seed=42)
    c = collect(random_policy(env), env, n_episodes=8, seed=43)
    assert a == b
    assert a != c


def test_bad_arguments():
    env = CountEnv()
    with pytest.raises(UserError, match="exactly one"):
        collect(ConstantPolicy(0), env, n_episodes=1, n_steps=1)
    with pytest.raises(UserError, match="exactly one"):
        collect(ConstantPolicy(0), env)
    with pytest.raises(UserError, match="positive"):
        collect(ConstantPolicy(0), env, n_episodes=0)
    with pytest.raises(UserError, match="gymnasium Env"):
        collect(ConstantPolicy(0), "CartPole-v1", n_episodes=1)


def per_copy_reference(policy, n_copies, quota, seed, max_steps):
    """Each copy's episodes from a plain single-env loop seeded with ``seed + i``."""
    out = []
    for i in range(n_copies):
        env = gym.make("CartPole-v1", max_episode_steps=max_steps)
        obs, _ = env.reset(seed=seed + i)
        for _ in range(quota[i]):
            all_obs, acts = [obs], []
            while True:
                a = policy.act(obs[None])[0]
                obs, _, terminated, truncated, _ = env.step(a)
                all_obs.append(obs)
                acts.append(a)
                if terminated or truncated:
                    break
            out.append((np.stack(all_obs).tobytes(), np.array(acts).tobytes(), terminated))
            obs, _ = env.reset()
    return sorted(out)


@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_each_copy_matches_its_own_single_env_loop(mode):
    # long and short episodes, several per copy: exercises the history's growing and sliding
    policy = FlakyExpert(cartpole_policy(), p=0.25)
    n_copies, n_episodes = 3, 10
    env = sync_env(n_copies, mode, max_episode_steps=300)
    got = collect(policy, env, n_episodes=n_episodes, seed=7)
    quota = [n_episodes // n_copies + (i < n_episodes % n_copies) for i in range(n_copies)]
    lengths = [len(t) for t in got]
    assert max(lengths) > 64 and min(lengths) < 64
    assert sorted(
        (t.obs.tobytes(), t.actions.astype(np.int64).tobytes(), t.terminated) for t in got
    ) == per_copy_reference(policy, n_copies, quota, 7, 300)


def test_dict_observation_spaces_are_refused_clearly():
    env = gym.make_vec("Blackjack-v1", num_envs=2, vectorization_mode="sync")
    with pytest.raises(UserError, match="Tuple observation spaces are not supported"):
        collect(HashPolicy(), env, n_episodes=1)
