import time
from pathlib import Path

import gymnasium as gym
import minari
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.vector import SyncVectorEnv

from apprentice import load_dataset, save_dataset
from apprentice.data import Dataset, Trajectory, check_dataset, collect, concatenate, dataset_path
from apprentice.data import dataset as dataset_module
from apprentice.errors import DataError, UserError
from apprentice.experts import scripted_expert
from apprentice.nn import RandomPolicy
from toy_envs import ConstantPolicy, CountEnv


@pytest.fixture(autouse=True)
def minari_root(tmp_path, monkeypatch):
    root = tmp_path / "minari-root"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root


def cartpole_dataset(n_episodes=6, seed=0):
    env = gym.make_vec("CartPole-v1", num_envs=4)
    policy = RandomPolicy(env.single_observation_space, env.single_action_space, seed=seed)
    trajs = collect(policy, env, n_episodes=n_episodes, seed=seed)
    return Dataset.from_trajectories(
        trajs, env=env, env_id="CartPole-v1", expert="random", algorithm="uniform random"
    )


def test_bit_exact_round_trip_of_1000_cartpole_episodes(tmp_path):
    data = cartpole_dataset(n_episodes=1000)
    assert len(data) == 1000
    start = time.perf_counter()
    folder = save_dataset(data, tmp_path / "big")
    loaded = load_dataset(folder)
    elapsed = time.perf_counter() - start
    assert loaded == data
    for a, b in zip(data, loaded, strict=True):
        assert a.obs.dtype == b.obs.dtype and a.obs.tobytes() == b.obs.tobytes()
        assert a.actions.dtype == b.actions.dtype and a.actions.tobytes() == b.actions.tobytes()
        assert a.rewards.tobytes() == b.rewards.tobytes()
        assert (a.terminated, a.truncated) == (b.terminated, b.truncated)
    assert elapsed < 60, f"save+load of 1000 episodes took {elapsed:.1f}s"


def test_metadata_round_trip(tmp_path):
    data = cartpole_dataset()
    loaded = load_dataset(save_dataset(data, tmp_path / "d"))
    meta = loaded.metadata
    assert meta.env_id == "CartPole-v1"
    assert meta.expert == "random"
    assert meta.algorithm == "uniform random"
    assert meta.observation_space == gym.make("CartPole-v1").observation_space
    assert meta.action_space == spaces.Discrete(2)
    assert meta.dataset_id == "d-v0"
    stats = loaded.return_stats()
    assert stats is not None
    assert stats["mean"] == pytest.approx(np.mean([t.ret for t in data]))


def test_saved_by_id_under_minari_datasets_path_and_readable_by_minari(minari_root):
    data = cartpole_dataset()
    folder = save_dataset(data, "apprentice-test/cartpole-random-v0")
    assert folder == minari_root / "apprentice-test" / "cartpole-random-v0"
    assert dataset_path("apprentice-test/cartpole-random-v0") == folder
    assert load_dataset("apprentice-test/cartpole-random-v0") == data
    theirs = minari.load_dataset("apprentice-test/cartpole-random-v0")
    assert theirs.total_episodes == len(data)
    episode = next(theirs.iterate_episodes())
    np.testing.assert_array_equal(episode.observations, data[0].obs)
    np.testing.assert_array_equal(episode.actions, data[0].actions)


def test_loads_a_dataset_minari_wrote():
    from minari.data_collector import EpisodeBuffer

    env = gym.make("CartPole-v1")
    buffers = []
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        observations, actions, rewards, terms, truncs = [obs], [], [], [], []
        done = False
        while not done:
            a = int(scripted_expert("cartpole").act(obs[None])[0]) if seed else 0
            obs, r, te, tr, _ = env.step(a)
            observations.append(obs)
            actions.append(a)
            rewards.append(r)
            terms.append(te)
            truncs.append(tr)
            done = te or tr
        buffers.append(
            EpisodeBuffer(
                observations=np.array(observations),
                actions=np.array(actions),
                rewards=np.array(rewards),
                terminations=np.array(terms),
                truncations=np.array(truncs),
                infos={"step": np.arange(len(actions) + 1)},  # Minari also records the reset info
            )
        )
    with pytest.warns(UserWarning):
        minari.create_dataset_from_buffers(
            "theirs/cartpole-v0", buffers, env="CartPole-v1", algorithm_name="mixed"
        )
    loaded = load_dataset("theirs/cartpole-v0")
    assert len(loaded) == 3
    assert loaded.metadata.env_id == "CartPole-v1"
    assert loaded[0].terminated and loaded[1].truncated and len(loaded[1]) == 500
    assert [int(i["step"]) for i in loaded[0].infos] == list(range(1, len(loaded[0]) + 1))


def test_infos_round_trip_with_keys_missing_at_some_steps(tmp_path):
    env = SyncVectorEnv([lambda: CountEnv(horizon=4) for _ in range(2)])
    trajs = collect(ConstantPolicy(1), env, n_episodes=3, seed=0, record_infos=True)
    data = Dataset.from_trajectories(trajs, env=env)
    loaded = load_dataset(save_dataset(data, tmp_path / "infos"))
    assert loaded == data
    last = loaded[0].infos[-1]
    assert bool(last["is_success"]) and "is_success" not in loaded[0].infos[0]
    won = loaded.filter(lambda t: bool(t.infos[-1].get("is_success")))
    assert len(won) == 3


def test_images_and_box_actions_are_lossless(tmp_path):
    rng = np.random.default_rng(0)
    obs_space = spaces.Box(0, 255, (8, 8, 3), np.uint8)
    act_space = spaces.Box(-2.0, 2.0, (2,), np.float32)
    trajs = [
        Trajectory(
            obs=rng.integers(0, 256, (6, 8, 8, 3), dtype=np.uint8),
            actions=rng.uniform(-2, 2, (5, 2)).astype(np.float32),
            rewards=rng.normal(size=5),
            truncated=True,
        )
        for _ in range(3)
    ]
    data = Dataset.from_trajectories(trajs, observation_space=obs_space, action_space=act_space)
    assert load_dataset(save_dataset(data, tmp_path / "img")) == data


def test_never_overwrites_unless_asked_and_a_failed_save_keeps_the_old(tmp_path, monkeypatch):
    first = cartpole_dataset(seed=1)
    second = cartpole_dataset(seed=2)
    folder = save_dataset(first, tmp_path / "d")
    with pytest.raises(UserError, match="already exists"):
        save_dataset(second, folder)
    assert load_dataset(folder) == first

    def broken(dataset):
        yield from ()
        raise OSError("disk full")

    monkeypatch.setattr(dataset_module, "_buffers", broken)
    with pytest.raises(OSError, match="disk full"):
        save_dataset(second, folder, overwrite=True)
    monkeypatch.undo()
    assert load_dataset(folder) == first
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]  # no partial folders
    save_dataset(second, folder, overwrite=True)
    assert load_dataset(folder) == second


def test_missing_and_non_dataset_paths(tmp_path):
    with pytest.raises(UserError, match="no such dataset"):
        load_dataset(tmp_path / "nope")
    with pytest.raises(UserError, match="no such dataset.*MINARI_DATASETS_PATH"):
        load_dataset("nobody/nothing-v0")
    (tmp_path / "empty").mkdir()
    with pytest.raises(UserError, match="not a dataset"):
        load_dataset(tmp_path / "empty")


def test_dataset_checks_shapes_against_spaces():
    good = Trajectory(obs=np.zeros((3, 4), np.float32), actions=np.zeros(2, np.int64))
    env = gym.make("CartPole-v1")
    with pytest.raises(DataError, match=r"trajectory 1: obs has shape \(3, 3\)"):
        Dataset.from_trajectories(
            [good, Trajectory(obs=np.zeros((3, 3)), actions=np.zeros(2))], env=env
        )
    with pytest.raises(DataError, match="trajectory 0: empty"):
        Dataset.from_trajectories(
            [Trajectory(obs=np.zeros((1, 4)), actions=np.zeros(0, np.int64))], env=env
        )
    with pytest.raises(UserError, match="give env"):
        Dataset.from_trajectories([good])


def test_filter_take_split_concatenate():
    data = cartpole_dataset(n_episodes=10)
    long = data.filter(lambda t: len(t) > 20)
    assert all(len(t) > 20 for t in long)
    assert len(long) == sum(len(t) > 20 for t in data)
    assert data.take(3).trajectories == data.trajectories[:3]
    with pytest.raises(UserError, match="asked for 11"):
        data.take(11)
    train, val = data.split(0.3, seed=0)
    assert (len(train), len(val)) == (7, 3)
    assert sorted(map(id, train.trajectories + val.trajectories)) == sorted(map(id, data))
    assert data.split(0.3, seed=0)[1] == val
    both = concatenate([train, val])
    assert len(both) == 10 and both.n_steps == data.n_steps
    other = Dataset.from_trajectories(
        [Trajectory(obs=np.zeros((2, 1), np.float32), actions=np.zeros(1, np.int64))],
        env=CountEnv(),
    )
    with pytest.raises(UserError, match="observation_space"):
        concatenate([data, other])


def test_subsample_every_kth_step():
    data = cartpole_dataset(n_episodes=5)
    sub = data.subsample(4, seed=0)
    flat = data.transitions()
    assert abs(len(sub) - data.n_steps / 4) <= len(data)
    # every kept row is a real transition of the data, and rows of one trajectory are 4 apart
    first = data[0]
    rows = [i for i in range(len(sub)) if any((sub.obs[i] == first.obs[:-1]).all(axis=1))]
    steps = [int(np.flatnonzero((first.obs[:-1] == sub.obs[i]).all(axis=1))[0]) for i in rows]
    assert np.all(np.diff(steps) == 4) and steps[0] < 4
    assert len(data.subsample(1)) == len(flat)
    with pytest.raises(UserError):
        data.subsample(0)


def test_save_refuses_empty_dataset(tmp_path):
    data = cartpole_dataset().filter(lambda t: False)
    with pytest.raises(UserError, match="no trajectories"):
        save_dataset(data, tmp_path / "x")


def test_check_passes_a_sound_dataset(tmp_path):
    assert check_dataset(save_dataset(cartpole_dataset(), tmp_path / "ok")) == []


def test_overwrite_never_replaces_a_folder_that_is_not_a_dataset(tmp_path):
    precious = tmp_path / "thesis"
    precious.mkdir()
    (precious / "chapter1.tex").write_text("years of work")
    with pytest.raises(UserError, match="not a dataset, so it is not replaced"):
        save_dataset(cartpole_dataset(), precious, overwrite=True)
    assert (precious / "chapter1.tex").read_text() == "years of work"


def test_relative_target_is_saved_where_asked(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    folder = save_dataset(cartpole_dataset(), "rel/demos")
    assert folder == tmp_path / "rel" / "demos"
    assert load_dataset("rel/demos") == load_dataset(folder)


def test_mixed_datasets_keep_what_each_episode_has(tmp_path):
    env = SyncVectorEnv([lambda: CountEnv(horizon=3) for _ in range(2)])
    with_infos = collect(ConstantPolicy(1), env, n_episodes=2, seed=0, record_infos=True)
    plain = collect(ConstantPolicy(0), env, n_episodes=2, seed=0)
    no_rewards = [Trajectory(obs=t.obs, actions=t.actions, terminated=True) for t in plain]
    data = concatenate(
        [Dataset.from_trajectories(part, env=env) for part in (with_infos, plain, no_rewards)]
    )
    loaded = load_dataset(save_dataset(data, tmp_path / "mixed"))
    assert loaded == data
    assert [t.infos is not None for t in loaded] == [True, True, False, False, False, False]
    assert [t.rewards is not None for t in loaded] == [True, True, True, True, False, False]


def test_empty_and_nested_infos_round_trip(tmp_path):
    env = gym.make_vec("CartPole-v1", num_envs=2)  # its info dicts are all empty
    trajs = collect(scripted_expert("cartpole"), env, n_steps=20, seed=0, record_infos=True)
    nested = Trajectory(
        obs=np.zeros((4, 4), np.float32),
        actions=np.zeros(3, np.int64),
        rewards=np.ones(3),
        infos=({"a": 1}, {"a": 2, "sub": {"x": 1.5}}, {"a": 3}),
    )
    data = Dataset.from_trajectories([*trajs, nested], env=env)
    loaded = load_dataset(save_dataset(data, tmp_path / "infos"))
    assert loaded == data
    assert loaded[0].infos == ({},) * len(loaded[0])
    assert [set(i) for i in loaded[-1].infos] == [{"a"}, {"a", "sub"}, {"a"}]
    assert float(loaded[-1].infos[1]["sub"]["x"]) == 1.5


def test_dtypes_must_match_the_spaces():
    env = gym.make("CartPole-v1")
    wrong = Trajectory(obs=np.zeros((3, 4), np.float64), actions=np.zeros(2, np.int64))
    with pytest.raises(DataError, match=r"obs have dtype float64, the space says float32; cast"):
        Dataset.from_trajectories([wrong], env=env)
    int32_actions = Trajectory(obs=np.zeros((3, 4), np.float32), actions=np.zeros(2, np.int32))
    assert len(Dataset.from_trajectories([int32_actions], env=env)) == 1


def test_trajectories_do_not_share_the_callers_memory():
    obs = np.zeros((3, 4), np.float32)
    traj = Trajectory(obs=obs, actions=np.zeros(2, np.int64))
    obs[0, 0] = 9.0
    assert traj.obs[0, 0] == 0.0


def test_where_a_target_is_saved(tmp_path, monkeypatch, minari_root):
    monkeypatch.chdir(tmp_path)
    assert dataset_module.save_target("ns/name-v1") == (
        minari_root / "ns" / "name-v1",
        "ns/name-v1",
    )
    (tmp_path / "results").mkdir()
    assert dataset_module.save_target("results/cartpole-v0") == (
        Path("results/cartpole-v0"),
        "cartpole-v0",
    )
    assert dataset_module.save_target("./plain") == (Path("plain"), "plain-v0")
