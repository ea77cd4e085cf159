import json

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces

from apprentice import load_policy
from apprentice.errors import DataError, UserError
from apprentice.experts import resolve_expert, scripted_expert
from apprentice.nn import FunctionPolicy, RandomPolicy, TorchPolicy

OBS = spaces.Box(-1.0, 1.0, (3,), np.float32)
ACTION_SPACES = {
    "discrete": spaces.Discrete(4, start=1),
    "multidiscrete": spaces.MultiDiscrete([3, 2, 4]),
    "box": spaces.Box(np.array([-1.0, 0.0], np.float32), np.array([1.0, 5.0], np.float32)),
}


def test_a_run_folder_loads_as_its_policy(tmp_path):
    policy = TorchPolicy(OBS, ACTION_SPACES["discrete"], hidden_sizes=(8,), seed=1)
    policy.save(tmp_path / "run" / "policy")  # what `apprentice expert train --out run` leaves
    (tmp_path / "run" / "train.json").write_text("{}")
    obs = np.random.default_rng(0).uniform(-1, 1, (16, 3)).astype(np.float32)
    loaded = load_policy(tmp_path / "run")
    np.testing.assert_array_equal(
        policy.act(obs, deterministic=True), loaded.act(obs, deterministic=True)
    )
    with pytest.raises(UserError, match="empty"):
        (tmp_path / "empty").mkdir()
        load_policy(tmp_path / "empty")


@pytest.mark.parametrize("name", ACTION_SPACES)
def test_torch_policy_save_load_gives_identical_actions(tmp_path, name):
    act_space = ACTION_SPACES[name]
    policy = TorchPolicy(OBS, act_space, hidden_sizes=(16, 8), activation="relu", seed=3)
    obs = np.random.default_rng(0).uniform(-1, 1, (64, 3)).astype(np.float32)
    folder = policy.save(tmp_path / "p")
    assert sorted(p.name for p in folder.iterdir()) == ["config.json", "model.safetensors"]
    loaded = load_policy(folder)
    assert isinstance(loaded, TorchPolicy)
    np.testing.assert_array_equal(
        policy.act(obs, deterministic=True), loaded.act(obs, deterministic=True)
    )
    policy.seed(7)
    loaded.seed(7)
    sampled = policy.act(obs)
    np.testing.assert_array_equal(sampled, loaded.act(obs))
    assert all(act_space.contains(a) for a in sampled)
    torch.testing.assert_close(policy.log_prob(obs, sampled), loaded.log_prob(obs, sampled))


def test_torch_policy_distributions_are_normalised():
    policy = TorchPolicy(OBS, ACTION_SPACES["multidiscrete"], seed=0)
    obs = np.zeros((2, 3), np.float32)
    grid = np.array(np.meshgrid(range(3), range(2), range(4), indexing="ij")).reshape(3, -1).T
    total = sum(
        policy.log_prob(np.repeat(obs[:1], len(grid), 0), grid).exp().sum().item() for _ in [0]
    )
    assert total == pytest.approx(1.0, abs=1e-5)
    discrete = TorchPolicy(OBS, ACTION_SPACES["discrete"], seed=0)
    probs = [discrete.log_prob(obs[:1], np.array([a])).exp().item() for a in range(1, 5)]
    assert sum(probs) == pytest.approx(1.0, abs=1e-6)


def test_torch_policy_discrete_observations_are_one_hot():
    policy = TorchPolicy(spaces.Discrete(5), spaces.Discrete(2), seed=0)
    encoded = policy.encode(np.array([0, 4]))
    np.testing.assert_array_equal(encoded.numpy(), np.eye(5)[[0, 4]])
    assert policy.act(np.array([1, 2, 3])).shape == (3,)


def test_same_seed_same_weights_and_actions():
    a = TorchPolicy(OBS, ACTION_SPACES["box"], seed=5)
    b = TorchPolicy(OBS, ACTION_SPACES["box"], seed=5)
    obs = np.zeros((4, 3), np.float32)
    for (ka, va), (kb, vb) in zip(a.tensors().items(), b.tensors().items(), strict=True):
        assert ka == kb and torch.equal(va, vb)
    np.testing.assert_array_equal(a.act(obs), b.act(obs))


def test_load_errors(tmp_path):
    with pytest.raises(UserError, match="not a policy folder"):
        load_policy(tmp_path)
    policy = TorchPolicy(OBS, spaces.Discrete(2), hidden_sizes=(4,))
    folder = policy.save(tmp_path / "p")
    with pytest.raises(UserError, match="already exists"):
        policy.save(folder)
    config = json.loads((folder / "config.json").read_text())
    (folder / "config.json").write_text(
        json.dumps({**config, "architecture": {**config["architecture"], "hidden_sizes": [5]}})
    )
    with pytest.raises(DataError, match="does not match config.json"):
        load_policy(folder)
    (folder / "config.json").write_text(json.dumps({**config, "kind": "pickle"}))
    with pytest.raises(DataError, match="unknown policy kind 'pickle'"):
        load_policy(folder)
    (folder / "config.json").write_text("{")
    with pytest.raises(DataError, match="unreadable policy config"):
        load_policy(folder)


def test_random_policy_is_batched_in_bounds_and_seeded(tmp_path):
    for act_space in ACTION_SPACES.values():
        policy = RandomPolicy(OBS, act_space, seed=1)
        actions = policy.act(np.zeros((100, 3), np.float32))
        assert len(actions) == 100 and all(act_space.contains(a) for a in actions)
        again = RandomPolicy(OBS, act_space, seed=1).act(np.zeros((100, 3), np.float32))
        np.testing.assert_array_equal(actions, again)
    loaded = load_policy(RandomPolicy(OBS, ACTION_SPACES["box"]).save(tmp_path / "r"))
    assert isinstance(loaded, RandomPolicy) and loaded.action_space == ACTION_SPACES["box"]
    with pytest.raises(UserError, match="batch of observations"):
        RandomPolicy(OBS, spaces.Discrete(2)).act(np.zeros(3))


def test_function_policy_batched_and_per_row():
    batched = FunctionPolicy(lambda o: (o[:, 0] > 0).astype(int), OBS, spaces.Discrete(2))
    per_row = FunctionPolicy(lambda o: int(o[0] > 0), OBS, spaces.Discrete(2), batched=False)
    obs = np.array([[0.5, 0, 0], [-0.5, 0, 0]], np.float32)
    np.testing.assert_array_equal(batched.act(obs), [1, 0])
    np.testing.assert_array_equal(per_row.act(obs), [1, 0])
    with pytest.raises(UserError, match="cannot be saved"):
        batched.save("/tmp/never-written")


def test_scripted_expert_saves_by_name_and_resolves(tmp_path):
    env = gym.make("CartPole-v1")
    expert = resolve_expert("scripted:cartpole", env.observation_space, env.action_space)
    loaded = load_policy(expert.save(tmp_path / "s"))
    obs = np.random.default_rng(0).normal(size=(32, 4)).astype(np.float32)
    np.testing.assert_array_equal(expert.act(obs), loaded.act(obs))
    assert not (tmp_path / "s" / "model.safetensors").exists()
    assert isinstance(
        resolve_expert("random", env.observation_space, env.action_space), RandomPolicy
    )
    with pytest.raises(UserError, match="no such controller"):
        scripted_expert("nothing")
    torch_policy = TorchPolicy(spaces.Box(-1, 1, (2,)), spaces.Discrete(2)).save(tmp_path / "t")
    with pytest.raises(UserError, match="the environment is"):
        resolve_expert(torch_policy, env.observation_space, env.action_space)


def test_the_scripted_evader_is_built_for_the_game_it_plays(tmp_path):
    from apprentice.envs.pursuit import PursuitConfig, PursuitVectorEnv, evader

    config = PursuitConfig(width=12, height=10)
    venv = PursuitVectorEnv(16, config)
    obs, _ = venv.reset(seed=0)
    own = evader(config)(obs)
    spaces_ = (venv.single_observation_space, venv.single_action_space)
    given = resolve_expert("scripted:pursuit-evader", *spaces_, env=venv)
    np.testing.assert_array_equal(given.act(obs), own)
    # without the env (a dataset's spaces, a saved policy), the default game's evader until
    # collect, evaluate or DAgger bind it to the env it acts in
    unbound = resolve_expert("scripted:pursuit-evader", *spaces_)
    loaded = load_policy(unbound.save(tmp_path / "evader"))
    for policy in (unbound, loaded):
        policy.bind(venv)
        np.testing.assert_array_equal(policy.act(obs), own)


def test_seeding_a_policy_leaves_torch_global_rng_alone():
    torch.manual_seed(123)
    expected = torch.rand(3)
    torch.manual_seed(123)
    TorchPolicy(OBS, spaces.Discrete(2), seed=9)
    torch.testing.assert_close(torch.rand(3), expected)


def test_overwrite_never_replaces_a_folder_that_is_not_a_policy(tmp_path):
    (tmp_path / "notes.txt").write_text("keep me")
    with pytest.raises(UserError, match="not a policy folder, so it is not replaced"):
        RandomPolicy(OBS, spaces.Discrete(2)).save(tmp_path, overwrite=True)
    assert (tmp_path / "notes.txt").read_text() == "keep me"
    first = RandomPolicy(OBS, spaces.Discrete(2)).save(tmp_path / "p")
    RandomPolicy(OBS, spaces.Discrete(3)).save(first, overwrite=True)
    assert load_policy(first).action_space == spaces.Discrete(3)


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"kind": None}, "'kind' missing or not a string"),
        ({"format_version": "2"}, "'format_version' missing or not an integer"),
        ({"observation_space": None}, "unreadable space"),
        ({"architecture": {"network": "mlp", "activation": "gelu"}}, "do not make a torch policy"),
    ],
)
def test_corrupted_policy_configs_give_clear_errors(tmp_path, change, words):
    folder = TorchPolicy(OBS, spaces.Discrete(2), hidden_sizes=(4,)).save(tmp_path / "p")
    config = json.loads((folder / "config.json").read_text())
    (folder / "config.json").write_text(json.dumps({**config, **change}))
    with pytest.raises(DataError, match=words):
        load_policy(folder)


def test_missing_space_in_config(tmp_path):
    folder = TorchPolicy(OBS, spaces.Discrete(2), hidden_sizes=(4,)).save(tmp_path / "p")
    config = json.loads((folder / "config.json").read_text())
    del config["action_space"]
    (folder / "config.json").write_text(json.dumps(config))
    with pytest.raises(DataError, match="'action_space' missing"):
        load_policy(folder)


def test_random_policy_covers_integer_box_bounds():
    space = spaces.Box(0, 3, (2,), np.int64)
    actions = RandomPolicy(OBS, space, seed=0).act(np.zeros((2000, 3), np.float32))
    assert set(np.unique(actions).tolist()) == {0, 1, 2, 3}


def test_torch_policy_rejects_an_unbatched_observation():
    with pytest.raises(UserError, match=r"batch of observations of shape \(batch, \*\(3,\)\)"):
        TorchPolicy(OBS, spaces.Discrete(2)).act(np.zeros(3, np.float32))


def test_unseeded_torch_policies_sample_differently():
    obs = np.zeros((256, 3), np.float32)
    a = TorchPolicy(OBS, spaces.Discrete(2), seed=0)
    b = TorchPolicy(OBS, spaces.Discrete(2), seed=0)
    a.seed(None)
    b.seed(None)
    assert not np.array_equal(a.act(obs), b.act(obs))


def test_copy_is_independent_and_samples_alike() -> None:
    env = gym.make("CartPole-v1")
    policy = TorchPolicy(env.observation_space, env.action_space, seed=0)
    twin = policy.copy()
    obs = np.random.default_rng(0).normal(size=(200, 4)).astype(np.float32)
    assert np.array_equal(twin.act(obs), policy.act(obs))  # same weights, same sampling state
    with torch.no_grad():
        next(twin.parameters()).add_(1.0)
    assert not torch.equal(next(twin.parameters()), next(policy.parameters()))
