import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import apprentice  # noqa: F401  (registers the envs)
from apprentice.envs.pursuit import (
    PursuitConfig,
    PursuitEvasionEnv,
    PursuitGame,
    PursuitVectorEnv,
    chase,
    evader,
    observation_names,
    parallel_env,
)
from apprentice.envs.pursuit.game import (
    CAPTURED,
    COMPUTERS_WIN,
    FORWARD,
    HOME,
    HUMANS_WIN,
    LEFT,
    RIGHT,
    STAY,
    in_window,
)
from apprentice.errors import UserError

E, S, W, N = range(4)


def window_cells(x, y, theta, depth, width, size=20):
    cells = np.stack(np.meshgrid(np.arange(size), np.arange(size), indexing="ij"), -1).reshape(
        -1, 2
    )
    inside = in_window(np.array([x, y]), np.array(theta), np.array([depth, width]), cells)
    return {tuple(c) for c in cells[inside]}


@pytest.mark.parametrize(
    ("theta", "expected"),
    [
        (E, {(x, y) for x in (10, 11, 12) for y in (9, 10, 11)}),
        (S, {(x, y) for x in (9, 10, 11) for y in (10, 11, 12)}),
        (W, {(x, y) for x in (8, 9, 10) for y in (9, 10, 11)}),
        (N, {(x, y) for x in (9, 10, 11) for y in (8, 9, 10)}),
    ],
)
def test_capture_window_3x3_each_orientation(theta, expected):
    assert window_cells(10, 10, theta, 3, 3) == expected


def test_capture_window_5x5_and_rectangles():
    # 5 deep, 5 wide, facing east from (10, 10): x 10..14, y 8..12
    assert window_cells(10, 10, E, 5, 5) == {(x, y) for x in range(10, 15) for y in range(8, 13)}
    # 4 deep, 1 wide facing north: a line of cells ahead, the player's own cell included
    assert window_cells(3, 6, N, 4, 1) == {(3, 6), (3, 5), (3, 4), (3, 3)}
    # cut off at the border
    assert window_cells(0, 0, W, 3, 3, size=8) == {(0, 0), (0, 1)}


def game_with(cfg, pos, theta):
    game = PursuitGame(cfg, 1)
    game.reset(np.array([0]), [np.random.default_rng(0)])
    game.pos[0] = np.array(pos)
    game.theta[0] = np.array(theta)
    game._obs = None
    return game


def test_movement_turns_and_clamping():
    cfg = PursuitConfig(width=8, height=8, computer_speeds=(3, 5))
    game = game_with(cfg, [(0, 0), (6, 0), (4, 7)], [E, E, S])
    game.step(np.array([[LEFT]]), np.array([[FORWARD, FORWARD]]))
    assert game.theta[0].tolist() == [N, E, S]
    assert game.pos[0].tolist() == [
        [0, 0],
        [7, 0],
        [4, 7],
    ]  # speed 3 from x=6 -> 7; 5 from y=7 -> 7
    game.step(np.array([[RIGHT]]), np.array([[RIGHT, LEFT]]))
    assert game.theta[0].tolist() == [E, S, E]
    game.step(np.array([[FORWARD]]), np.array([[STAY, FORWARD]]))
    assert game.pos[0, 0].tolist() == [1, 0] and game.pos[0, 2].tolist() == [7, 7]


def test_step_reward_distance_and_time():
    cfg = PursuitConfig(distance_cost=0.02, step_cost=0.05)
    game = game_with(cfg, [(0, 0), (0, 7), (7, 0)], [E, N, S])
    res = game.step(np.array([[FORWARD]]), np.array([[STAY, STAY]]))
    # human at (1, 0), goal (7, 7): l1 = 13
    assert res.human_rewards[0, 0] == pytest.approx(-0.02 * 13 - 0.05)
    assert res.computer_rewards[0].tolist() == [0.0, 0.0]
    assert not res.terminated[0] and not res.truncated[0]


def test_capture_penalty_and_computer_reward():
    cfg = PursuitConfig(capture_reward=2.0)
    # computer 1 at (3, 2) facing south, 3x3 window covers x 2..4, y 2..4, holds the human at
    # (3, 4), who faces away (its window, y 4..8, misses the computer)
    game = game_with(cfg, [(3, 4), (3, 2), (7, 0)], [S, S, S])
    res = game.step(np.array([[STAY]]), np.array([[STAY, STAY]]))
    assert game.pos[0, 0].tolist() == [3, 4]
    assert res.human_rewards[0, 0] == -2.0
    assert res.computer_rewards[0].tolist() == [2.0, 0.0]
    assert game.status[0, 0] == CAPTURED
    assert res.terminated[0] and game.winner[0] == COMPUTERS_WIN


def test_goal_pays_captures_collected_on_the_way():
    cfg = PursuitConfig(goal_reward=1.0, capture_reward=0.5)
    # the human's 5x5 window facing east from (2, 7) covers x 2..6, y 5..9: computer 1 at (5, 6)
    game = game_with(cfg, [(1, 7), (5, 6), (0, 0)], [E, N, N])
    res = game.step(np.array([[FORWARD]]), np.array([[STAY, STAY]]))
    assert game.status[0].tolist() == [0, CAPTURED, 0]
    assert res.computer_rewards[0].tolist() == [-0.5, 0.0]
    assert res.human_rewards[0, 0] == pytest.approx(
        -0.01 * 5 - 0.01
    )  # the bonus waits for the goal
    game.pos[0, 0] = [6, 7]
    game._obs = None
    res = game.step(np.array([[FORWARD]]), np.array([[STAY, STAY]]))
    assert game.status[0, 0] == HOME
    assert res.human_rewards[0, 0] == pytest.approx(1.0 + 0.5)
    assert res.terminated[0] and game.winner[0] == HUMANS_WIN


def test_mutual_capture_and_goal_inside_a_window():
    cfg = PursuitConfig()
    # human faces east at (2, 2), computer faces west at (4, 2): each in the other's window
    game = game_with(cfg, [(2, 2), (4, 2), (0, 7)], [E, W, N])
    game.step(np.array([[STAY]]), np.array([[STAY, STAY]]))
    assert game.status[0, :2].tolist() == [CAPTURED, CAPTURED]
    # landing on the goal inside a computer's window is a capture, not a win
    game = game_with(cfg, [(6, 7), (7, 5), (0, 0)], [E, S, N])
    res = game.step(np.array([[FORWARD]]), np.array([[STAY, STAY]]))
    assert game.status[0, 0] == CAPTURED and game.winner[0] == COMPUTERS_WIN
    assert res.human_rewards[0, 0] == -1.0


def test_time_limit_truncates_and_computers_win():
    cfg = PursuitConfig(max_steps=3, starts=((0, 0, W), (7, 0, E), (0, 7, W)))
    game = PursuitGame(cfg, 1)
    game.reset(np.array([0]), [np.random.default_rng(0)])
    for t in range(3):
        res = game.step(np.array([[STAY]]), np.array([[STAY, STAY]]))
        assert res.truncated[0] == (t == 2) and not res.terminated[0]
    assert game.winner[0] == COMPUTERS_WIN


def test_two_humans_win_when_one_home_and_the_other_captured():
    cfg = PursuitConfig(n_humans=2, n_computers=1, computer_speeds=1, goals=((7, 7), (0, 7)))
    game = game_with(cfg, [(6, 7), (4, 2), (4, 0)], [E, N, S])
    res = game.step(np.array([[FORWARD, FORWARD]]), np.array([[STAY]]))
    # human 0 home; human 1 walked into the computer's window and was captured
    assert game.status[0, :2].tolist() == [HOME, CAPTURED]
    assert res.terminated[0] and game.winner[0] == HUMANS_WIN


def test_random_starts_obey_the_rules():
    cfg = PursuitConfig()
    game = PursuitGame(cfg, 500)
    game.reset(np.arange(500), [np.random.default_rng(i) for i in range(500)])
    cells = game.pos[..., 0] + 8 * game.pos[..., 1]
    assert all(len(set(c)) == 3 for c in cells.tolist())
    assert not (game.pos == [7, 7]).all(-1).any()
    for g in range(500):
        for c in (1, 2):
            assert not in_window(game.pos[g, 0], game.theta[g, 0], game.window[0], game.pos[g, c])
            assert not in_window(game.pos[g, c], game.theta[g, c], game.window[c], game.pos[g, 0])
    assert len({tuple(p) for p in game.pos[:, 0].tolist()}) > 20  # really random


def test_observation_layout():
    env = PursuitEvasionEnv()
    obs, _ = env.reset(seed=3)
    names = observation_names(env.config)
    assert len(names) == obs.shape[0] == 18
    v = dict(zip(names, obs, strict=True))
    assert (v["h0_goal_x"], v["h0_goal_y"]) == (7, 7)
    assert v["h0_to_goal"] == abs(v["h0_x"] - 7) + abs(v["h0_y"] - 7)
    assert v["h0_to_c1"] == abs(v["h0_x"] - v["c1_x"]) + abs(v["h0_y"] - v["c1_y"])
    assert env.observation_space.contains(obs)


def test_gymnasium_env_checker_and_make():
    env = gym.make("apprentice/PursuitEvasion-v0")
    check_env(env.unwrapped)
    env = gym.make("apprentice/PursuitEvasion-v0", computer="collaborative", joint_action=True)
    assert env.action_space == gym.spaces.Discrete(4)
    check_env(env.unwrapped)
    check_env(gym.make("apprentice/PursuitEvasion-v0", team="computer").unwrapped)


def test_pettingzoo_parallel_api():
    from pettingzoo.test import parallel_api_test

    parallel_api_test(parallel_env(), num_cycles=200)
    env = parallel_env(n_humans=2, n_computers=3, computer_speeds=2, width=10, height=10)
    parallel_api_test(env, num_cycles=200)


def play(env, policy, seed, steps=200):
    out = []
    obs, _ = env.reset(seed=seed)
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(policy(obs[None])[0])
        out.append((obs.copy(), r, term, trunc, info["won"]))
        if term or trunc:
            obs, _ = env.reset()
    return out


def test_same_seed_same_game():
    cfg = PursuitConfig()
    a = play(PursuitEvasionEnv(cfg), evader(cfg), seed=7)
    b = play(PursuitEvasionEnv(cfg), evader(cfg), seed=7)
    c = play(PursuitEvasionEnv(cfg), evader(cfg), seed=8)
    assert all(np.array_equal(x[0], y[0]) and x[1:] == y[1:] for x, y in zip(a, b, strict=True))
    assert any(not np.array_equal(x[0], y[0]) for x, y in zip(a, c, strict=True))


@pytest.mark.parametrize("computer", ["chase", "collaborative"])
def test_vector_env_equals_single_envs(computer):
    cfg = PursuitConfig(computer=computer)
    n, steps = 6, 120
    vec = gym.make_vec("apprentice/PursuitEvasion-v0", num_envs=n, computer=computer)
    assert isinstance(vec, PursuitVectorEnv)
    policy = evader(cfg)
    obs, _ = vec.reset(seed=100)
    singles = [PursuitEvasionEnv(cfg) for _ in range(n)]
    single_obs = [e.reset(seed=100 + i)[0] for i, e in enumerate(singles)]
    ended = [False] * n
    for _ in range(steps):
        assert np.array_equal(obs, np.stack(single_obs))
        actions = policy(obs)
        obs, rewards, terms, truncs, info = vec.step(actions)
        for i, env in enumerate(singles):
            if ended[i]:
                single_obs[i], _ = env.reset()
                r, term, trunc, won = 0.0, False, False, False
            else:
                single_obs[i], r, term, trunc, inf = env.step(actions[i])
                won = inf["won"]
            assert (rewards[i], terms[i], truncs[i], info["won"][i]) == pytest.approx(
                (r, term, trunc, won)
            )
            ended[i] = term or trunc


def test_collect_from_vector_env_records_outcomes():
    from apprentice.data import collect

    cfg = PursuitConfig()
    vec = PursuitVectorEnv(8)
    from apprentice.nn.policy import FunctionPolicy

    policy = FunctionPolicy(evader(cfg), vec.single_observation_space, vec.single_action_space)
    trajs = collect(policy, vec, n_episodes=40, seed=0, record_infos=True)
    won = [t.infos[-1]["won"] for t in trajs]
    assert 0 < sum(won) < 40
    for t, w in zip(trajs, won, strict=True):
        assert t.terminated or t.truncated
        assert (t.rewards[-1] > 0) == w  # a win is the goal's reward


def test_chase_takes_the_shortest_path():
    # a lone computer (speed 1, window 1x1 = its own cell) chasing a human that stays still: the
    # shortest path from (0, 0) facing east to (3, 2) is 3 moves + 1 turn + 2 moves = 6 actions
    cfg = PursuitConfig(
        n_computers=1,
        computer_speeds=1,
        computer_windows=(1, 1),
        human_windows=(1, 1),
        starts=((3, 2, N), (0, 0, E)),
        max_steps=50,
    )
    env = PursuitEvasionEnv(cfg)
    env.reset(seed=0)
    steps = 0
    while True:
        _, _, term, trunc, _ = env.step(np.array([STAY]))
        steps += 1
        if term or trunc:
            break
    assert term and steps == 6
    assert env.game.winner[0] == COMPUTERS_WIN


def win_rate(policy_fn, cfg, games=600, seed=0):
    vec = PursuitVectorEnv(games, cfg)
    obs, _ = vec.reset(seed=seed)
    result = np.full(games, -1)
    for _ in range(cfg.max_steps + 1):
        obs, _, term, trunc, info = vec.step(policy_fn(obs))
        new = (term | trunc) & (result < 0)
        result[new] = info["won"][new]
    assert (result >= 0).all()
    return result.mean()


def test_scripted_evader_beats_random_play():
    cfg = PursuitConfig()
    rng = np.random.default_rng(0)
    random_rate = win_rate(lambda o: rng.integers(0, 4, (len(o), 1)), cfg)
    evader_rate = win_rate(evader(cfg), cfg)
    assert random_rate < 0.05
    assert evader_rate > 0.3


def test_computer_team_as_the_learner():
    env = PursuitEvasionEnv(team="computer")
    assert env.action_space == gym.spaces.MultiDiscrete([4, 4])
    rng = np.random.default_rng(0)

    def games_won(policy):
        obs, _ = env.reset(seed=0)
        won = games = 0
        while games < 100:
            obs, r, term, trunc, info = env.step(policy(obs[None])[0])
            assert r == round(r) and -2 <= r <= 2  # +C per human captured, -C when captured
            if term or trunc:
                won, games = won + info["won"], games + 1
                obs, _ = env.reset()
        return won

    assert games_won(chase(env.config)) > games_won(lambda o: rng.integers(0, 4, (1, 2))) + 10


def test_render_rgb_array(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    env = PursuitEvasionEnv(render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    # red (human), green (computers) and the grid are drawn
    assert ((frame[..., 0] > 200) & (frame[..., 1] < 80)).any()
    assert ((frame[..., 1] > 150) & (frame[..., 0] < 80)).any()
    env.step(np.array([FORWARD]))
    assert env.render().shape == frame.shape


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [
        ("width", 0, "width"),
        ("computer_speeds", (3, 5, 7), "computer_speeds"),
        ("human_windows", (5, 4), "odd"),
        ("goals", ((9, 9),), "outside"),
        ("starts", ((0, 0, 0), (0, 0, 1), (3, 3, 0)), "same cell"),
        ("computer", "bait", "strategy"),
        ("team", "both", "team"),
    ],
)
def test_bad_config_is_a_clear_error(field, value, words):
    with pytest.raises(UserError, match=words):
        PursuitEvasionEnv(**{field: value})


def test_unknown_field_and_finished_game():
    with pytest.raises(UserError, match="no field colour"):
        PursuitEvasionEnv(colour="red")
    env = PursuitEvasionEnv(max_steps=1)
    env.reset(seed=0)
    env.step(np.array([STAY]))
    with pytest.raises(UserError, match="reset"):
        env.step(np.array([STAY]))


def test_pettingzoo_rewards_and_agents_leaving():
    starts = ((3, 5, S), (3, 1, S), (7, 0, E))
    env = parallel_env(starts=starts)
    obs, _ = env.reset(seed=0)
    assert env.agents == ["human_0", "computer_0", "computer_1"]
    assert all(o.shape == (18,) for o in obs.values())
    _, rewards, terms, truncs, infos = env.step(
        {"human_0": STAY, "computer_0": FORWARD, "computer_1": STAY}
    )
    assert rewards == {"human_0": -1.0, "computer_0": 1.0, "computer_1": 0.0}
    assert all(terms.values()) and not any(truncs.values())
    assert infos["human_0"]["winner"] == COMPUTERS_WIN
    assert env.agents == []
    # two humans: a captured one leaves, the game goes on for the others
    env = parallel_env(
        n_humans=2, computer_speeds=(3, 5), starts=((3, 5, S), (0, 7, E), (3, 1, S), (7, 0, E))
    )
    env.reset(seed=0)
    _, _, terms, _, _ = env.step(
        {"human_0": STAY, "human_1": STAY, "computer_0": FORWARD, "computer_1": STAY}
    )
    assert terms["human_0"] and not terms["human_1"]
    assert env.agents == ["human_1", "computer_0", "computer_1"]
