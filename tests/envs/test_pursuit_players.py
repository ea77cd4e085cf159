"""Learned opponents, decentralised teams and the exact best response of the pursuit game."""

import numpy as np
import pytest
from gymnasium import spaces

import apprentice  # noqa: F401  (registers the envs)
from apprentice.envs.pursuit import PursuitConfig, PursuitEvasionEnv, PursuitVectorEnv, parallel_env
from apprentice.envs.pursuit.exact import best_response, unsolvable
from apprentice.envs.pursuit.game import observation_bounds
from apprentice.envs.pursuit.players import (
    Player,
    ego_observations,
    joint_index,
    split_joint,
    team_player,
)
from apprentice.errors import UserError
from apprentice.nn.torch_policy import TorchPolicy

SMALL = PursuitConfig(
    width=4,
    height=4,
    computer_speeds=(1, 2),
    human_windows=(2, 3),
    computer_windows=(2, 1),
    max_steps=8,
)
"""A game small enough to solve exactly in a few seconds (3 x 262,144 states)."""


def saved_team(tmp_path, config, team="computer", shared=False, seed=3):
    low, high = observation_bounds(config)
    k = config.n_computers if team == "computer" else config.n_humans
    if shared:
        obs = spaces.Box(np.concatenate([low, np.zeros(k)]), np.concatenate([high, np.ones(k)]))
        act: spaces.Space = spaces.Discrete(4)
    else:
        obs, act = spaces.Box(low, high), spaces.MultiDiscrete([4] * k)
    folder = tmp_path / f"{team}-{'shared' if shared else 'joint'}-{seed}"
    TorchPolicy(obs, act, seed=seed).save(folder)
    return str(folder)


def play_vector(config, n, seed, actions):
    """Each game's (obs, reward, all players' actions) until it ends, from the vector env."""
    env = PursuitVectorEnv(n, config)
    env.reset(seed=seed)
    games = [[] for _ in range(n)]
    done = np.zeros(n, dtype=bool)
    for t in range(config.max_steps):
        obs, reward, term, trunc, info = env.step(actions[t])
        for i in np.flatnonzero(~done):
            games[i].append((obs[i].copy(), reward[i], info["actions"][i].copy()))
        done |= term | trunc
    return games


@pytest.mark.parametrize("greedy", [True, False])
@pytest.mark.parametrize("shared", [False, True])
def test_learned_opponent_same_games_in_single_vector_and_pettingzoo(tmp_path, greedy, shared):
    config = PursuitConfig(
        computer=saved_team(tmp_path, PursuitConfig(), shared=shared), greedy_opponent=greedy
    )
    n = 5
    actions = np.random.default_rng(0).integers(0, 4, (config.max_steps, n, 1))
    games = play_vector(config, n, 40, actions)
    assert sum(len(g) for g in games) > n  # the games were played, not ended at once
    for i, game in enumerate(games):
        single = PursuitEvasionEnv(config)
        single.reset(seed=40 + i)
        both = parallel_env(config, agents="human")
        both.reset(seed=40 + i)
        for t, (obs, reward, played) in enumerate(game):
            o, r, *_, info = single.step(actions[t, i])
            po, pr, *_, pinfo = both.step({"human_0": int(actions[t, i, 0])})
            assert np.array_equal(o, obs) and r == reward
            assert np.array_equal(info["actions"], played)
            assert np.array_equal(po["human_0"], obs) and pr["human_0"] == pytest.approx(reward)
            assert np.array_equal(pinfo["human_0"]["actions"], played)
            assert np.array_equal(played[:1], actions[t, i])


def test_sampling_opponent_differs_from_greedy_and_repeats_with_the_seed(tmp_path):
    folder = saved_team(tmp_path, PursuitConfig())
    actions = np.random.default_rng(1).integers(0, 4, (50, 4, 1))
    greedy = play_vector(PursuitConfig(computer=folder), 4, 7, actions)
    sampled = play_vector(PursuitConfig(computer=folder, greedy_opponent=False), 4, 7, actions)
    again = play_vector(PursuitConfig(computer=folder, greedy_opponent=False), 4, 7, actions)
    played = lambda games: [[step[2].tolist() for step in g] for g in games]  # noqa: E731
    assert played(sampled) == played(again)
    assert played(sampled) != played(greedy)


def test_saved_policy_plays_the_human_team_too(tmp_path):
    folder = saved_team(tmp_path, PursuitConfig(), team="human")
    env = PursuitVectorEnv(3, team="computer", human=folder)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.zeros((3, 2), dtype=np.int64))
    player = team_player(PursuitConfig(), "human", folder)
    assert player.name == folder and not player.stochastic
    assert info["actions"].shape == (3, 3)


def test_mixture_draws_one_member_per_game(tmp_path):
    # chase and a policy that always stays: each game follows exactly one of them throughout
    config = PursuitConfig()

    class Still(Player):
        def act(self, obs, u=None):
            return np.zeros((len(obs), 2), dtype=np.int64)

    still = Still(config, "computer", "still")
    chase = team_player(config, "computer", "chase")
    mixture = team_player(config, "computer", ["chase", saved_team(tmp_path, config)])
    assert mixture.name.startswith("chase + ")
    from apprentice.envs.pursuit.players import MixturePlayer

    mix = MixturePlayer(config, "computer", "mix", [chase, still])
    env = PursuitVectorEnv(64, config, opponent=mix)
    obs, _ = env.reset(seed=3)
    kinds = np.full(64, -1)
    over = np.zeros(64, dtype=bool)
    for _ in range(4):
        played = chase(obs)
        obs, _, term, trunc, info = env.step(np.zeros((64, 1), dtype=np.int64))
        is_chase = (info["actions"][:, 1:] == played).all(1)
        is_still = (info["actions"][:, 1:] == 0).all(1)
        assert (is_chase | is_still | over).all()
        kind = np.where(is_chase & ~is_still, 0, np.where(is_still & ~is_chase, 1, -1))
        assert ((kind < 0) | (kinds < 0) | (kind == kinds) | over).all()
        kinds = np.where((kinds < 0) & ~over, kind, kinds)
        over |= term | trunc
    assert set(kinds.tolist()) >= {0, 1}


def test_decentralised_vector_env_one_sub_env_per_player(tmp_path):
    config = PursuitConfig(n_humans=2, n_computers=3, width=10, height=10, computer_speeds=2)
    env = PursuitVectorEnv(6, config, decentralised=True)
    assert env.n_games == 3 and env.single_action_space == spaces.Discrete(4)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (6, len(observation_bounds(config)[0]) + 2)
    joint = PursuitVectorEnv(3, config)
    jobs, _ = joint.reset(seed=0)
    assert np.array_equal(obs.reshape(3, 2, -1), ego_observations(jobs, config, "human"))
    # player 1's view puts it first: its x is player 0's x of the joint view of the second human
    assert np.array_equal(obs[1, :4], jobs[0, 4:8]) and obs[1, -1] == 1.0
    acts = np.random.default_rng(0).integers(0, 4, (6,))
    obs2, reward, term, *_ = env.step(acts)
    jobs2, jreward, jterm, *_ = joint.step(acts.reshape(3, 2))
    assert np.array_equal(obs2.reshape(3, 2, -1)[:, 0, :-2], jobs2)
    assert np.array_equal(reward, np.repeat(jreward, 2)) and np.array_equal(
        term, np.repeat(jterm, 2)
    )
    odd = PursuitVectorEnv(5, config, decentralised=True)  # the third game's second human stays
    assert odd.n_games == 3 and odd.reset(seed=0)[0].shape[0] == 5
    assert odd.step(np.zeros(5, dtype=np.int64))[1].shape == (5,)
    with pytest.raises(UserError, match="make_vec"):
        PursuitEvasionEnv(config, decentralised=True)
    # a saved shared policy plays a whole team as an opponent
    shared = saved_team(tmp_path, config, team="computer", shared=True)
    player = team_player(config, "computer", shared)
    assert player.act(jobs).shape == (3, 3)
    assert np.allclose(player.probs(jobs).sum(1), 1.0)


def test_joint_index_round_trip_and_policy_probs(tmp_path):
    a = np.random.default_rng(0).integers(0, 4, (20, 3))
    assert np.array_equal(split_joint(joint_index(a), 3), a)
    config = PursuitConfig()
    player = team_player(config, "computer", saved_team(tmp_path, config), greedy=False)
    obs, _ = PursuitVectorEnv(8, config).reset(seed=0)
    probs = player.probs(obs)
    import torch

    with torch.no_grad():
        logits = player.policy.dist_params(obs)
    p0, p1 = torch.softmax(logits[:, :4], -1).numpy(), torch.softmax(logits[:, 4:], -1).numpy()
    # joint index a0 + 4 a1
    assert np.allclose(probs.reshape(8, 4, 4), p1[:, :, None] * p0[:, None, :])


def test_bad_opponent_names_are_clear_errors(tmp_path):
    with pytest.raises(UserError, match="neither a Team Computer strategy"):
        PursuitVectorEnv(2, computer="no-such-folder")
    wrong = saved_team(tmp_path, PursuitConfig(n_computers=3, computer_speeds=3))
    with pytest.raises(UserError, match="cannot play Team Computer"):
        PursuitVectorEnv(2, computer=wrong)
    with pytest.raises(UserError, match="agents="):
        parallel_env(agents="both")


class SoftChase(Player):
    """Chase with probability 0.6, else a uniformly random joint action: a stochastic team."""

    stochastic = True

    def __init__(self, config):
        super().__init__(config, "computer", "soft chase")
        self.chase = team_player(config, "computer", "chase")

    def probs(self, obs):
        return 0.6 * self.chase.probs(obs) + 0.4 / 16

    def act(self, obs, u=None):
        cdf = self.probs(obs).cumsum(1)
        return split_joint(np.minimum((cdf < u[:, None] * cdf[:, -1:]).sum(1), 15), 2)


def test_exact_best_response_matches_monte_carlo_against_a_stochastic_team():
    soft = SoftChase(SMALL)
    br = best_response(SMALL, soft, keep_values=True)
    n = 6000
    env = PursuitVectorEnv(n, SMALL, opponent=soft)
    obs, _ = env.reset(seed=5)
    exact = br.value(obs).mean()
    won = np.full(n, -1)
    for step in range(SMALL.max_steps):
        rows = np.flatnonzero(won < 0)
        acts = np.zeros((n, 1), dtype=np.int64)
        acts[rows] = br.act(obs[rows], SMALL.max_steps - step)
        obs, _, term, trunc, info = env.step(acts)
        new = (term | trunc) & (won < 0)
        won[new] = info["won"][new]
    assert (won >= 0).all()
    se = np.sqrt(exact * (1 - exact) / n)
    assert abs(won.mean() - exact) < 4 * se, (won.mean(), exact)
    assert 0.2 < exact < 0.95  # the check is not trivial


def test_exact_slices_equal_state_by_state_values_and_deterministic_path():
    chase = team_player(SMALL, "computer", "chase")
    fast = best_response(SMALL, chase, keep_values=True)  # one next state per human action

    class OneHot(Player):  # the same team through the general (stochastic) path
        stochastic = True

        def probs(self, obs):
            return chase.probs(obs)

        def act(self, obs, u=None):
            return chase.act(obs)

    slow = best_response(SMALL, OneHot(SMALL, "computer", "chase"), keep_values=True)
    assert np.allclose(fast.values, slow.values)
    obs, _ = PursuitVectorEnv(200, SMALL).reset(seed=1)
    q = slow.solver.q_at(obs, slow.history[SMALL.max_steps - 1])
    assert np.allclose(q.max(1), slow.value(obs))
    # more steps never lower the best response's chances
    assert (np.diff(np.stack(fast.history)[:, :-2], axis=0) >= -1e-6).all()


def test_exact_best_response_refuses_what_it_cannot_solve():
    assert unsolvable(PursuitConfig()) is None and unsolvable(SMALL) is None
    assert "2 humans" in str(unsolvable(PursuitConfig(n_humans=2)))
    assert "random goals" in str(unsolvable(PursuitConfig(random_goals=True)))
    assert "102,036,996 states" in str(unsolvable(PursuitConfig(width=9, height=9)))
    with pytest.raises(UserError, match="one human"):
        best_response(PursuitConfig(n_humans=2))
    with pytest.raises(UserError, match="states"):
        best_response(PursuitConfig(n_computers=3, computer_speeds=3))
    with pytest.raises(UserError, match="drawn once per game"):
        best_response(SMALL, team_player(SMALL, "computer", ["chase", "collaborative"]))
