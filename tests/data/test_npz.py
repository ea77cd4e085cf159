import gymnasium as gym
import numpy as np
import pytest

from apprentice.data import Dataset, collect, export_npz, import_npz
from apprentice.errors import DataError, UserError
from apprentice.experts import scripted_expert
from apprentice.nn import RandomPolicy


def dataset(n_episodes=5, max_steps=None):
    kwargs = {} if max_steps is None else {"max_episode_steps": max_steps}
    env = gym.make_vec("CartPole-v1", num_envs=2, **kwargs)
    policy = RandomPolicy(env.single_observation_space, env.single_action_space, seed=0)
    return Dataset.from_trajectories(
        collect(policy, env, n_episodes=n_episodes, seed=0), env=env, env_id="CartPole-v1"
    )


def test_export_has_the_expert_dataset_layout(tmp_path):
    data = dataset()
    path = export_npz(data, tmp_path / "demo.npz")
    with np.load(path) as npz:
        n = data.n_steps
        assert npz["obs"].shape == (n, 4)
        assert npz["actions"].shape == (n, 1)  # stable-baselines stored Discrete actions as (N, 1)
        assert npz["rewards"].shape == (n,)
        assert npz["episode_starts"].sum() == len(data) and npz["episode_starts"][0]
        np.testing.assert_allclose(npz["episode_returns"], data.returns())


def test_round_trip_is_exact(tmp_path):
    data = dataset()
    back = import_npz(export_npz(data, tmp_path / "demo.npz"), env="CartPole-v1")
    assert back.trajectories == data.trajectories
    assert back.metadata.env_id == "CartPole-v1"
    with pytest.raises(UserError, match="already exists"):
        export_npz(data, tmp_path / "demo.npz")


def stable_baselines_file(path, trajs):
    """What stable-baselines' generate_expert_traj wrote: no final observations."""
    obs = np.concatenate([t.obs[:-1] for t in trajs])
    starts = np.concatenate([np.arange(len(t)) == 0 for t in trajs])
    np.savez(
        path,
        obs=obs,
        actions=np.concatenate([t.actions for t in trajs]).reshape(-1, 1),
        rewards=np.concatenate([t.rewards for t in trajs]),
        episode_returns=np.array([t.ret for t in trajs]),
        episode_starts=starts,
    )


def test_import_of_a_file_without_final_observations(tmp_path):
    env = gym.make_vec("CartPole-v1", num_envs=2, max_episode_steps=50)
    trajs = collect(scripted_expert("cartpole"), env, n_episodes=2, seed=0)
    trajs += collect(
        RandomPolicy(env.single_observation_space, env.single_action_space),
        env,
        n_episodes=2,
        seed=1,
    )
    stable_baselines_file(tmp_path / "sb.npz", trajs)
    with pytest.warns(UserWarning, match=r"4 of \d+ steps dropped"):
        data = import_npz(tmp_path / "sb.npz", env=gym.make("CartPole-v1", max_episode_steps=50))
    assert len(data) == 4
    for original, imported in zip(trajs, data, strict=True):
        assert len(imported) == len(original) - 1
        np.testing.assert_array_equal(imported.obs, original.obs[:-1])
        np.testing.assert_array_equal(imported.actions, original.actions[:-1])
        assert imported.truncated == (len(original) == 50)
        assert imported.terminated == (len(original) < 50)


def test_import_errors_name_the_file_and_key(tmp_path):
    np.savez(tmp_path / "bad.npz", obs=np.zeros((3, 4)), actions=np.zeros(3))
    with pytest.raises(
        DataError, match=r"bad\.npz: missing key\(s\) rewards, episode_returns, episode_starts"
    ):
        import_npz(tmp_path / "bad.npz", env="CartPole-v1")
    np.savez(
        tmp_path / "short.npz",
        obs=np.zeros((3, 4)),
        actions=np.zeros(2),
        rewards=np.zeros(3),
        episode_returns=np.zeros(1),
        episode_starts=np.array([True, False, False]),
    )
    with pytest.raises(DataError, match=r"short\.npz: key 'actions' has 2 rows, 'obs' has 3"):
        import_npz(tmp_path / "short.npz", env="CartPole-v1")
    with pytest.raises(UserError, match="no such file"):
        import_npz(tmp_path / "missing.npz", env="CartPole-v1")
    (tmp_path / "junk.npz").write_text("not a zip")
    with pytest.raises(DataError, match="not a readable"):
        import_npz(tmp_path / "junk.npz", env="CartPole-v1")
    with pytest.raises(UserError, match="give env"):
        import_npz(tmp_path / "short.npz")


def test_import_casts_old_float64_files_to_the_space_dtype(tmp_path):
    from apprentice.data import check_dataset, save_dataset

    data = dataset()
    trajs = [t for t in data]
    obs = np.concatenate([t.obs[:-1] for t in trajs]).astype(np.float64)
    np.savez(
        tmp_path / "old.npz",
        obs=obs,
        actions=np.concatenate([t.actions for t in trajs]).astype(np.int32).reshape(-1, 1),
        rewards=np.concatenate([t.rewards for t in trajs]),
        episode_returns=data.returns(),
        episode_starts=np.concatenate([np.arange(len(t)) == 0 for t in trajs]),
    )
    with pytest.warns(UserWarning, match="steps dropped"):
        imported = import_npz(tmp_path / "old.npz", env="CartPole-v1")
    assert imported[0].obs.dtype == np.float32
    assert check_dataset(save_dataset(imported, tmp_path / "ds")) == []
    np.savez(tmp_path / "rounds.npz", **{**dict(np.load(tmp_path / "old.npz")), "obs": obs + 1e-12})
    with pytest.warns(UserWarning) as caught:
        import_npz(tmp_path / "rounds.npz", env="CartPole-v1")
    messages = [str(w.message) for w in caught]
    assert any("'obs' cast from float64 to the space's float32" in m for m in messages), messages
    assert any("steps dropped" in m for m in messages), messages


def test_export_creates_the_parent_folder(tmp_path):
    path = export_npz(dataset(n_episodes=2), tmp_path / "new" / "dir" / "demo.npz")
    assert path.is_file()
