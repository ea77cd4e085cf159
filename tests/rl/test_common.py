import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from apprentice.errors import UserError
from apprentice.nn import TorchPolicy
from apprentice.rl import PPO, PPOConfig
from apprentice.rl.common import (
    RewardScaler,
    RolloutCollector,
    RunningMeanStd,
    apply_reward_fn,
    as_vector_env,
    gae,
    policy_sampler,
    stagger_cuts,
)
from toy_envs import CountEnv

GAMMA = 0.9


def count_vec(n, mode=AutoresetMode.NEXT_STEP, horizon=3):
    return SyncVectorEnv([lambda: CountEnv(horizon) for _ in range(n)], autoreset_mode=mode)


def truncating_vec(n, mode, limit=3):
    """CountEnv that never terminates by itself, truncated after ``limit`` steps."""
    return SyncVectorEnv(
        [lambda: gym.wrappers.TimeLimit(CountEnv(1000), limit) for _ in range(n)],
        autoreset_mode=mode,
    )


def timed_vec(n, mode, limit=8):
    """CountEnv that never terminates, made as Gymnasium makes a task with a time limit."""
    if "test/Count-v0" not in gym.registry:
        gym.register("test/Count-v0", entry_point=lambda: CountEnv(1000))
    return gym.make_vec(
        "test/Count-v0",
        num_envs=n,
        vectorization_mode="sync",
        vector_kwargs={"autoreset_mode": mode},
        max_episode_steps=limit,
    )


def count_policy(seed=0):
    return TorchPolicy(spaces.Box(0, 100, (1,), np.float32), spaces.Discrete(2), seed=seed)


# -- GAE --------------------------------------------------------------------------------------
# Column 0: steps 0-1 form an episode that terminates at step 1 (V(s'_1) = 100 must be ignored);
#           step 2 starts a new one and is bootstrapped at the rollout's end.
# Column 1: an episode truncated at step 0 (bootstrapped from V(s'_0) = 4, no flow from step 1).
REWARDS = np.array([[1.0, 1.0], [2.0, 0.0], [3.0, 1.0]])
VALUES = np.array([[0.5, 2.0], [1.0, 1.0], [1.5, 0.5]])
NEXT_VALUES = np.array([[1.0, 4.0], [100.0, 0.5], [2.0, 1.0]])
TERMINATED = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 0.0]])
DONES = np.array([[0.0, 1.0], [1.0, 0.0], [0.0, 0.0]])
# deltas: column 0: 1 + .9*1 - .5 = 1.4, 2 - 1 = 1.0, 3 + .9*2 - 1.5 = 3.3
#         column 1: 1 + .9*4 - 2 = 2.6, 0 + .9*.5 - 1 = -0.55, 1 + .9*1 - .5 = 1.4
DELTAS = np.array([[1.4, 2.6], [1.0, -0.55], [3.3, 1.4]])


def run_gae(lam):
    return gae(REWARDS, VALUES, NEXT_VALUES, TERMINATED, DONES, GAMMA, lam)


def test_gae_hand_values():
    # lam = 0.5: A_t = delta_t + 0.45 (1 - done_t) A_{t+1}
    expected = np.array(
        [
            [1.4 + 0.45 * 1.0, 2.6],  # column 1: no flow across the truncation
            [1.0, -0.55 + 0.45 * 1.4],  # column 0: no flow across the termination
            [3.3, 1.4],
        ]
    )
    np.testing.assert_allclose(run_gae(0.5), expected, rtol=1e-12)


def test_gae_lambda_zero_gives_td_errors():
    np.testing.assert_allclose(run_gae(0.0), DELTAS, rtol=1e-12)


def test_gae_lambda_one_gives_discounted_returns_minus_values():
    # Monte Carlo returns within each episode, bootstrapped only where the episode was cut off
    returns = np.array(
        [
            [1 + GAMMA * 2, 1 + GAMMA * 4],
            [2.0, 0 + GAMMA * 1 + GAMMA**2 * 1.0],
            [3 + GAMMA * 2.0, 1 + GAMMA * 1.0],
        ]
    )
    np.testing.assert_allclose(run_gae(1.0), returns - VALUES, rtol=1e-12)


def test_gae_does_not_bootstrap_terminal_steps_or_flow_across_resets():
    base = run_gae(0.95)
    # the terminated step's V(s') is never used
    other = NEXT_VALUES.copy()
    other[1, 0] = -7.0
    np.testing.assert_array_equal(gae(REWARDS, VALUES, other, TERMINATED, DONES, GAMMA, 0.95), base)
    # what happens after an episode's end does not change its advantages
    later = REWARDS.copy()
    later[1:, 1] += 10.0
    later[2, 0] += 10.0
    changed = gae(later, VALUES, NEXT_VALUES, TERMINATED, DONES, GAMMA, 0.95)
    np.testing.assert_array_equal(changed[0, 1], base[0, 1])
    np.testing.assert_array_equal(changed[:2, 0], base[:2, 0])
    # ...but the truncated step's bootstrap value does
    boot = NEXT_VALUES.copy()
    boot[0, 1] += 1.0
    moved = gae(REWARDS, VALUES, boot, TERMINATED, DONES, GAMMA, 0.95)
    assert moved[0, 1] == pytest.approx(base[0, 1] + GAMMA)


# -- normalisation ----------------------------------------------------------------------------
def test_running_mean_std_matches_numpy_over_batches():
    rng = np.random.default_rng(0)
    batches = [rng.normal(3.0, 2.0, (n, 3)) * [1, 10, 0.1] for n in (1, 7, 50, 200, 3)]
    rms = RunningMeanStd((3,))
    for b in batches:
        rms.update(b)
    rms.update(np.empty((0, 3)))  # an empty batch changes nothing
    data = np.concatenate(batches)
    # equal up to the prior (mean 0, var 1) of weight 1e-4 the statistics start from
    np.testing.assert_allclose(rms.mean, data.mean(0), rtol=1e-5)
    np.testing.assert_allclose(rms.var, data.var(0), rtol=1e-5, atol=1e-6)
    assert rms.count == pytest.approx(len(data))
    restored = RunningMeanStd((3,))
    restored.load(rms.state())
    np.testing.assert_array_equal(restored.mean, rms.mean)
    np.testing.assert_array_equal(restored.var, rms.var)


def test_reward_scaler_divides_by_return_std_and_clips():
    # discounted returns (gamma 0.5) within CountEnv's episodes of 3 steps: 5, 7.5, 8.75
    expected_std = np.sqrt(np.var([5.0, 7.5, 8.75]))
    for clip, expected in ((10.0, 5.0 / expected_std), (3.0, 3.0)):
        rollout = RolloutCollector(count_vec(2), seed=0).collect(policy_sampler(count_policy()), 8)
        rollout.rewards = np.where(rollout.valid, 5.0, 0.0).astype(np.float32)
        scaler = RewardScaler(2, gamma=0.5, clip=clip)
        scaler(rollout)
        assert np.sqrt(scaler.rms.var) == pytest.approx(expected_std, rel=1e-3)
        np.testing.assert_allclose(rollout.rewards[rollout.valid], expected, rtol=1e-3)
        assert np.all(rollout.rewards[~rollout.valid] == 0)


# -- rollouts ---------------------------------------------------------------------------------
def test_next_step_reset_steps_are_invalid_and_left_out():
    collector = RolloutCollector(count_vec(2), seed=0)
    rollout = collector.collect(policy_sampler(count_policy()), 8)
    # steps 0-2 are an episode of 3, step 3 only resets, steps 4-6 the next episode, step 7 resets
    valid = np.array([True, True, True, False] * 2)
    np.testing.assert_array_equal(rollout.valid, np.stack([valid, valid], 1))
    np.testing.assert_array_equal(rollout.obs[:, 0, 0].numpy(), [0, 1, 2, 3, 0, 1, 2, 3, 0])
    np.testing.assert_array_equal(rollout.terminated[:, 0], [0, 0, 1, 0, 0, 0, 1, 0])
    assert rollout.n_valid == 12 and rollout.final_obs == {}
    # the final observation (3) is never a state the losses see
    flat_obs = rollout.flat("obs")
    assert flat_obs.shape == (12, 1)
    assert set(flat_obs[:, 0].tolist()) == {0.0, 1.0, 2.0}
    assert rollout.flat("actions").shape == (12,)
    # rewards are CountEnv's (the action) on valid steps, 0 on reset steps
    np.testing.assert_array_equal(
        rollout.flat("rewards").numpy(), rollout.flat("env_actions").numpy().astype(np.float32)
    )
    assert np.all(rollout.rewards[~rollout.valid] == 0)
    # the observation after each valid step is the one that followed it (the final one at the end)
    np.testing.assert_array_equal(rollout.next_obs()[rollout.valid], flat_obs.numpy() + 1)


def test_next_step_invalid_step_carries_into_the_next_rollout():
    collector = RolloutCollector(count_vec(1), seed=0)
    policy = count_policy()
    first = collector.collect(policy_sampler(policy), 3)
    assert first.valid.all() and first.terminated[2, 0]
    second = collector.collect(policy_sampler(policy), 3)
    np.testing.assert_array_equal(second.valid[:, 0], [False, True, True])
    assert second.obs[0, 0, 0] == 3.0  # the first row is the previous episode's final obs
    stats = collector.stats.pop()
    assert stats["episode_length"] == 3.0 and stats["episodes"] == 1.0


def test_same_step_every_step_is_valid_and_final_obs_are_kept():
    rollout = RolloutCollector(count_vec(2, AutoresetMode.SAME_STEP), seed=0).collect(
        policy_sampler(count_policy()), 6
    )
    assert rollout.valid.all() and rollout.n_valid == 12
    np.testing.assert_array_equal(rollout.obs[:, 1, 0].numpy(), [0, 1, 2, 0, 1, 2, 0])
    assert sorted(rollout.final_obs) == [(2, 0), (2, 1), (5, 0), (5, 1)]
    for value in rollout.final_obs.values():
        np.testing.assert_array_equal(value, [3.0])
    nxt = rollout.next_obs()
    np.testing.assert_array_equal(nxt[:, 0, 0], [1, 2, 3, 1, 2, 3])
    np.testing.assert_array_equal(rollout.obs[1:].numpy()[2, 0], [0.0])  # obs is not modified


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_learner_bootstraps_truncations_from_the_final_observation(mode):
    learner = PPO(PPOConfig(n_steps=8, gae_lambda=0.0, gamma=GAMMA), seed=0)
    learner.setup(truncating_vec(2, mode))
    rollout = learner.collect()
    assert rollout.advantages is not None and rollout.returns is not None
    obs = rollout.obs[:-1].numpy()
    with torch.no_grad():
        v = learner.values(obs.reshape(-1, 1)).reshape(8, 2).numpy()
        v_next = learner.values(rollout.next_obs().reshape(-1, 1)).reshape(8, 2).numpy()
    ended = rollout.truncated & rollout.valid
    assert ended.sum() >= 2 and not rollout.terminated.any()
    # lam = 0: every advantage is a TD error bootstrapped from the true next observation
    expected = rollout.rewards + GAMMA * v_next - v
    adv = rollout.advantages.numpy()
    np.testing.assert_allclose(adv[rollout.valid], expected[rollout.valid], rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(rollout.next_obs()[ended][:, 0], 3.0)
    np.testing.assert_allclose(rollout.returns.numpy(), adv + v, rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_staggered_starts_spread_fixed_length_episodes_over_the_time_limit(mode):
    vec = timed_vec(4, mode)
    np.testing.assert_array_equal(stagger_cuts(vec), [0, 2, 4, 6])
    collector = RolloutCollector(vec, seed=0, stagger=True)
    rollout = collector.collect(policy_sampler(count_policy()), 20)
    ends = [np.flatnonzero(rollout.truncated[:, i]).tolist() for i in range(4)]
    # copy i's first episode is cut after 2i steps, then every episode lasts the limit (8);
    # NEXT_STEP spends one reset step after a time limit's truncation, none after a cut
    if mode == AutoresetMode.NEXT_STEP:
        assert ends == [[7, 16], [1, 9, 18], [3, 11], [5, 13]]
    else:
        assert ends == [[7, 15], [1, 9, 17], [3, 11, 19], [5, 13]]
    assert rollout.valid[[2, 4, 6], [1, 2, 3]].all()  # the step after a cut is a real one
    assert not rollout.terminated.any()
    nxt = rollout.next_obs()
    for i, cut in ((1, 2), (2, 4), (3, 6)):
        assert nxt[cut - 1, i, 0] == cut  # bootstrapped from the state it was cut in
        assert rollout.obs[cut, i, 0] == 0  # and the next episode starts afresh
    # the cut episodes are not counted among the finished ones
    stats = collector.stats.pop()
    assert stats["episode_length"] == 8.0
    assert stats["episodes"] == (6.0 if mode == AutoresetMode.NEXT_STEP else 7.0)


def test_staggered_starts_only_where_copies_can_be_reset_alone():
    assert stagger_cuts(timed_vec(1, AutoresetMode.NEXT_STEP)) is None
    assert stagger_cuts(count_vec(2)) is None  # no time limit
    assert stagger_cuts(gym.make_vec("CartPole-v1", num_envs=4)) is None  # its own vector env
    rollout = RolloutCollector(count_vec(2), seed=0).collect(policy_sampler(count_policy()), 8)
    assert not rollout.truncated.any()


def test_learner_does_not_bootstrap_terminations():
    learner = PPO(PPOConfig(n_steps=6, gae_lambda=0.0, gamma=GAMMA), seed=0)
    learner.setup(count_vec(2, AutoresetMode.SAME_STEP))
    rollout = learner.collect()
    assert rollout.advantages is not None
    with torch.no_grad():
        v = learner.values(rollout.obs[:-1].numpy().reshape(-1, 1)).reshape(6, 2).numpy()
    term = rollout.terminated
    assert term.sum() == 4
    np.testing.assert_allclose(
        rollout.advantages.numpy()[term], (rollout.rewards - v)[term], rtol=1e-5, atol=1e-6
    )


def test_disabled_autoreset_is_refused():
    env = count_vec(2, AutoresetMode.DISABLED)
    with pytest.raises(UserError, match="autoreset mode .*DISABLED.* not supported"):
        as_vector_env(env, 2)
    with pytest.raises(UserError, match="NEXT_STEP"):
        PPO(seed=0).learn(env, 100, progress=False)


def test_as_vector_env_accepts_ids_single_envs_and_refuses_others():
    assert as_vector_env("CartPole-v1", 3).num_envs == 3
    single = as_vector_env(CountEnv(), 5)
    assert single.num_envs == 1 and single.single_action_space == spaces.Discrete(2)
    with pytest.raises(UserError, match="env must be an env id"):
        as_vector_env(42, 1)  # type: ignore[arg-type]


# -- reward functions -------------------------------------------------------------------------
def test_apply_reward_fn_replaces_rewards_on_valid_steps_only():
    rollout = RolloutCollector(count_vec(2), seed=0).collect(policy_sampler(count_policy()), 8)
    seen = {}

    def reward_fn(obs, actions, next_obs, terminated):
        seen.update(obs=obs, actions=actions, next_obs=next_obs, terminated=terminated)
        return 10.0 * obs[:, 0] + actions + 0.5

    env_rewards = rollout.rewards.copy()
    apply_reward_fn(rollout, reward_fn)
    assert seen["obs"].shape == (12, 1) and seen["next_obs"].shape == (12, 1)
    assert seen["actions"].shape == (12,) and seen["terminated"].shape == (12,)
    np.testing.assert_array_equal(seen["next_obs"], seen["obs"] + 1)
    np.testing.assert_array_equal(seen["terminated"], seen["obs"][:, 0] == 2)
    valid = rollout.valid
    expected = 10.0 * rollout.obs[:-1, :, 0].numpy() + rollout.env_actions + 0.5
    np.testing.assert_allclose(rollout.rewards[valid], expected[valid])
    assert np.all(rollout.rewards[~valid] == 0)
    assert not np.array_equal(rollout.rewards, env_rewards)


def test_apply_reward_fn_accepts_torch_and_rejects_wrong_shapes():
    rollout = RolloutCollector(count_vec(2), seed=0).collect(policy_sampler(count_policy()), 8)
    apply_reward_fn(rollout, lambda o, a, n, t: torch.ones(len(o), requires_grad=True))
    assert rollout.rewards[rollout.valid].tolist() == [1.0] * 12
    with pytest.raises(UserError, match=r"reward_fn returned shape \(12, 1\); expected \(12,\)"):
        apply_reward_fn(rollout, lambda o, a, n, t: np.ones((len(o), 1)))
    with pytest.raises(UserError, match="reward_fn returned shape"):
        apply_reward_fn(rollout, lambda o, a, n, t: 1.0)


def test_parse_overrides_types_optional_and_tuple_fields() -> None:
    from apprentice.config import parse_overrides
    from apprentice.il import GAILConfig
    from apprentice.irl import DeepMaxEntConfig
    from apprentice.irl.neat_irl import NEATIRLConfig

    assert parse_overrides(DeepMaxEntConfig, ["discount=0.9", "hidden_sizes=16,8"]) == {
        "discount": 0.9,
        "hidden_sizes": (16, 8),
    }
    assert parse_overrides(DeepMaxEntConfig, ["discount=none"]) == {"discount": None}
    assert parse_overrides(GAILConfig, ["entropy_weight=0.01"]) == {"entropy_weight": 0.01}
    assert parse_overrides(NEATIRLConfig, ["activations=tanh,relu"]) == {
        "activations": ("tanh", "relu")
    }
    with pytest.raises(UserError, match="not a valid"):
        parse_overrides(DeepMaxEntConfig, ["discount=high"])


def test_a_config_field_is_set_whole_and_the_later_item_wins() -> None:
    from apprentice.config import parse_overrides
    from apprentice.il import BCConfig, DAggerConfig, GAILConfig

    preset = ["bc.epochs=15", "bc.patience=3"]
    assert parse_overrides(GAILConfig, [*preset, "bc=none"]) == {"bc": None}  # from scratch
    on = parse_overrides(GAILConfig, ["bc=none", "bc.epochs=3"])["bc"]
    assert on == BCConfig(epochs=3)  # a field after none switches it on, from the defaults
    assert parse_overrides(GAILConfig, [*preset, "bc=default"]) == {"bc": BCConfig()}
    with pytest.raises(UserError, match=r"^--set 'bc=yes': bc is a BCConfig: give bc=default, "):
        parse_overrides(GAILConfig, ["bc=yes"])
    with pytest.raises(
        UserError, match="give bc=default or its fields"
    ):  # DAgger's is not optional
        parse_overrides(DAggerConfig, ["bc=none"])


def test_auto_threads_gives_a_cnn_every_core_up_to_the_cap(monkeypatch) -> None:
    import os

    from apprentice.rl.learner import auto_threads

    cores = len(os.sched_getaffinity(0))
    monkeypatch.delenv("APPRENTICE_THREADS", raising=False)
    assert auto_threads("mlp") == 1 and auto_threads("cnn") == cores
    monkeypatch.setenv("APPRENTICE_THREADS", "1")
    assert auto_threads("cnn") == 1 and auto_threads("mlp") == 1
    monkeypatch.setenv("APPRENTICE_THREADS", "64")
    assert auto_threads("small-cnn") == cores
    for bad in ("two", "0"):
        monkeypatch.setenv("APPRENTICE_THREADS", bad)
        with pytest.raises(UserError, match="APPRENTICE_THREADS"):
            auto_threads("cnn")
