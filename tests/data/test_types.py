import numpy as np
import pytest

from apprentice.data import Trajectory, Transitions, flatten
from apprentice.errors import DataError


def make_traj(n=3, terminated=True, rewards=True, infos=None):
    return Trajectory(
        obs=np.arange((n + 1) * 2, dtype=np.float32).reshape(n + 1, 2),
        actions=np.arange(n) % 2,
        rewards=np.ones(n) if rewards else None,
        terminated=terminated,
        truncated=not terminated,
        infos=infos,
    )


def test_trajectory_length_and_return():
    traj = make_traj(4)
    assert len(traj) == 4
    assert traj.ret == 4.0


def test_missing_final_observation_names_field_and_shapes():
    with pytest.raises(DataError, match=r"Trajectory\.obs.*4 observations.*\(3, 2\).*\(3,\)"):
        Trajectory(obs=np.zeros((3, 2)), actions=np.zeros(3))


def test_rewards_shape_is_checked():
    with pytest.raises(DataError, match=r"Trajectory\.rewards.*\(3,\).*\(2,\)"):
        Trajectory(obs=np.zeros((4, 2)), actions=np.zeros(3), rewards=np.zeros(2))


def test_terminated_and_truncated_may_both_hold():
    # Gymnasium reports both when a terminal state is reached at the time limit (CartPole's
    # vector env does at step 500); both flags are kept as given.
    traj = Trajectory(obs=np.zeros((2, 1)), actions=np.zeros(1), terminated=True, truncated=True)
    assert traj.terminated and traj.truncated


def test_infos_length_is_checked():
    with pytest.raises(DataError, match=r"Trajectory\.infos.*3 info dicts.*got 1"):
        make_traj(3, infos=[{}])


def test_scalar_fields_rejected():
    with pytest.raises(DataError, match=r"Trajectory\.obs"):
        Trajectory(obs=np.float32(1.0), actions=np.zeros(0))


def test_trajectory_is_frozen_and_read_only():
    traj = make_traj()
    with pytest.raises(AttributeError):
        traj.terminated = False  # type: ignore[misc]
    with pytest.raises(ValueError):
        traj.obs[0, 0] = 5.0


def test_equality_is_exact():
    a, b = make_traj(), make_traj()
    assert a == b
    c = Trajectory(
        obs=a.obs.astype(np.float64), actions=a.actions, rewards=a.rewards, terminated=True
    )
    assert a != c  # dtype differs
    d = make_traj(infos=[{"x": np.array([1.0])}, {"x": np.array([2.0])}, {"x": np.array([3.0])}])
    e = make_traj(infos=[{"x": np.array([1.0])}, {"x": np.array([2.0])}, {"x": np.array([3.0])}])
    assert d == e


def test_flatten_keeps_terminated_and_truncated_apart():
    t1 = make_traj(2, terminated=True)
    t2 = make_traj(3, terminated=False)
    batch = flatten([t1, t2])
    assert len(batch) == 5
    np.testing.assert_array_equal(batch.terminated, [False, True, False, False, False])
    np.testing.assert_array_equal(batch.truncated, [False, False, False, False, True])
    np.testing.assert_array_equal(batch.next_obs[0], t1.obs[1])
    np.testing.assert_array_equal(batch.obs[2], t2.obs[0])
    np.testing.assert_array_equal(batch.next_obs[-1], t2.obs[-1])
    assert batch.rewards is not None and batch.rewards.sum() == 5


def test_flatten_drops_rewards_when_any_missing():
    assert flatten([make_traj(), make_traj(rewards=False)]).rewards is None


def test_transitions_validation_names_field():
    with pytest.raises(DataError, match=r"Transitions\.actions.*leading dimension 3.*\(2,\)"):
        Transitions(
            obs=np.zeros((3, 2)),
            actions=np.zeros(2),
            next_obs=np.zeros((3, 2)),
            terminated=np.zeros(3, bool),
            truncated=np.zeros(3, bool),
        )
    with pytest.raises(DataError, match=r"Transitions\.terminated.*bool"):
        Transitions(
            obs=np.zeros((3, 2)),
            actions=np.zeros(3),
            next_obs=np.zeros((3, 2)),
            terminated=np.zeros(3),
            truncated=np.zeros(3, bool),
        )
    with pytest.raises(DataError, match=r"Transitions\.next_obs"):
        Transitions(
            obs=np.zeros((3, 2)),
            actions=np.zeros(3),
            next_obs=np.zeros((3, 3)),
            terminated=np.zeros(3, bool),
            truncated=np.zeros(3, bool),
        )


def test_transitions_indexing():
    batch = flatten([make_traj(4)])
    part = batch[np.array([0, 3])]
    assert len(part) == 2
    np.testing.assert_array_equal(part.obs[1], batch.obs[3])
    assert batch[1:3] == flatten([make_traj(4)])[1:3]
