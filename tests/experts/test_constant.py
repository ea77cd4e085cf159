"""``constant:ACTION``: the same action in every state, written as its action space holds it."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from apprentice.errors import UserError
from apprentice.experts import resolve_expert

OBS = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)


def test_a_constant_policy_takes_its_action_in_every_state() -> None:
    box = gym.spaces.Box(np.float32([-1, 0, 0]), np.float32([1, 1, 1]))
    policy = resolve_expert("constant:0,0.3,0", OBS, box)  # straight, a little throttle
    acts = policy.act(np.zeros((4, 3), np.float32))
    assert acts.shape == (4, 3) and acts.dtype == np.float32
    assert np.array_equal(acts, np.tile(np.float32([0, 0.3, 0]), (4, 1)))
    discrete = resolve_expert("constant:4", OBS, gym.spaces.Discrete(5)).act(np.zeros((2, 3)))
    assert discrete.tolist() == [4, 4] and discrete.dtype == np.int64
    multi = resolve_expert("constant:1,0", OBS, gym.spaces.MultiDiscrete([2, 3]))
    assert multi.act(np.zeros((2, 3))).tolist() == [[1, 0], [1, 0]]


@pytest.mark.parametrize(
    ("spec", "space", "message"),
    [
        ("constant:5", gym.spaces.Discrete(5), r"^constant:5: not an action of Discrete\(5\)$"),
        ("constant:up", gym.spaces.Discrete(5), "takes whole numbers, e.g. constant:0"),
        (
            "constant:0.5",
            gym.spaces.Box(-2, 2, (2,)),
            "takes 2 number.s., got 1; e.g. constant:-2,-2",
        ),
        ("constant:3", gym.spaces.Box(-2, 2, (1,)), "not an action of Box"),
    ],
)
def test_a_constant_that_is_not_an_action_is_refused_in_one_line(
    spec: str, space: gym.Space, message: str
) -> None:
    with pytest.raises(UserError, match=message):
        resolve_expert(spec, OBS, space)
