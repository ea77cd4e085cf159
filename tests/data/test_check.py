import json

import gymnasium as gym
import h5py
import numpy as np
import pytest

from apprentice.data import Dataset, check_dataset, collect, load_dataset, save_dataset
from apprentice.errors import DataError, UserError
from apprentice.nn import RandomPolicy


@pytest.fixture
def folder(tmp_path):
    env = gym.make_vec("CartPole-v1", num_envs=2)
    policy = RandomPolicy(env.single_observation_space, env.single_action_space, seed=0)
    data = Dataset.from_trajectories(collect(policy, env, n_episodes=8, seed=0), env=env)
    return save_dataset(data, tmp_path / "demos")


def replace(group, name, values):
    del group[name]
    group.create_dataset(name, data=values)


def test_reports_every_problem_of_a_corrupted_dataset(folder):
    with h5py.File(folder / "data" / "main_data.hdf5", "a") as f:
        f["episode_0/observations"][2, 1] = np.nan
        f["episode_1/actions"][0] = 7
        obs = f["episode_2/observations"][()]
        replace(f["episode_2"], "observations", obs[:-1])
        for name in ("actions", "rewards", "terminations", "truncations"):
            replace(f["episode_3"], name, f[f"episode_3/{name}"][()][:0])
        replace(f["episode_4"], "observations", f["episode_4/observations"][()].astype(np.float64))
        terms = f["episode_5/terminations"][()]
        terms[0] = True
        replace(f["episode_5"], "terminations", terms)
        truncs = f["episode_6/truncations"][()]
        truncs[0] = True
        replace(f["episode_6"], "truncations", truncs)
        obs = f["episode_7/observations"][()]
        obs[1, 2] = 3.0  # pole angle beyond the observation space's +-0.42 rad
        replace(f["episode_7"], "observations", obs)
    found = check_dataset(folder)
    problems = {(p.where, p.field): p.message for p in found}
    assert "NaN" in problems["episode 0", "observations"]
    assert "at 2" in problems["episode 0", "observations"]
    assert "outside Discrete(2)" in problems["episode 1", "actions"]
    assert "final observation is missing" in problems["episode 2", "observations"]
    assert "empty" in problems["episode 3", "actions"]
    assert "dtype float64" in problems["episode 4", "observations"]
    assert "before the last step" in problems["episode 5", "terminations"]
    assert "before the last step" in problems["episode 6", "truncations"]
    assert "outside" in problems["episode 7", "observations"]
    assert len(found) == len(problems) == 8  # one problem per corruption, nothing else


def test_reports_metadata_that_disagrees_with_the_file(folder):
    file = folder / "data" / "metadata.json"
    meta = json.loads(file.read_text())
    meta["total_episodes"] = 9
    file.write_text(json.dumps(meta))
    problems = check_dataset(folder)
    assert [(p.where, p.field) for p in problems] == [("metadata", "total_episodes")]
    file.write_text("{not json")
    (problem,) = check_dataset(folder)
    assert problem.where == "metadata" and "metadata.json" in problem.message
    file.write_bytes(b"\xff\xfe\x00garbage")  # not even text: a one-line problem, no traceback
    (problem,) = check_dataset(folder)
    assert problem.where == "metadata" and "metadata.json: not a JSON file" in problem.message
    with pytest.raises(DataError, match=r"metadata.json: not a JSON file \(byte 0xff"):
        load_dataset(folder)


def test_missing_field_and_unreadable_file(folder):
    with h5py.File(folder / "data" / "main_data.hdf5", "a") as f:
        del f["episode_0/rewards"]
    (problem,) = check_dataset(folder)
    assert (problem.where, problem.field, problem.message) == ("episode 0", "rewards", "missing")
    (folder / "data" / "main_data.hdf5").write_bytes(b"garbage")
    (problem,) = check_dataset(folder)
    assert problem.where == "file" and "cannot open" in problem.message


def test_not_a_dataset(tmp_path):
    with pytest.raises(UserError):
        check_dataset(tmp_path / "nothing")


def test_malformed_fields_are_reported_not_raised(folder):
    with h5py.File(folder / "data" / "main_data.hdf5", "a") as f:
        replace(f["episode_0"], "observations", np.float32(1.0))
        obs = f["episode_1/observations"][()]
        obs[0, 0] = np.inf
        replace(f["episode_1"], "observations", obs)
        del f["episode_1/actions"]
    problems = {(p.where, p.field): p.message for p in check_dataset(folder)}
    assert "single value" in problems["episode 0", "observations"]
    assert problems["episode 1", "actions"] == "missing"
    assert "NaN or inf" in problems["episode 1", "observations"]
