"""``apprentice/SensorCar-v0``: geometry against hand values, dynamics, seeding, rendering."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import apprentice  # noqa: F401  (registers the env)
from apprentice.envs.sensor_car import (
    ACTIONS,
    COLOURS,
    FEATURES,
    Obstacle,
    SensorCarConfig,
    SensorCarEnv,
    cast_rays,
)
from apprentice.errors import UserError
from apprentice.experts import scripted_expert

ENV_ID = "apprentice/SensorCar-v0"
BLACK, YELLOW, BROWN, RED = (3 + COLOURS.index(c) for c in ("black", "yellow", "brown", "red"))


def empty(**kw: object) -> SensorCarEnv:
    """A 400 x 300 box with no interior walls or obstacles, the car at (100, 150) facing +x."""
    base: dict[str, object] = dict(
        width=400.0,
        height=300.0,
        walls=(),
        obstacles=(),
        start_x=100.0,
        start_y=150.0,
        start_heading=0.0,
        sensor_range=400.0,
    )
    base.update(kw)
    return SensorCarEnv(SensorCarConfig(**base))  # type: ignore[arg-type]


def test_constants_and_spaces() -> None:
    env = gym.make(ENV_ID)
    assert len(FEATURES) == 8 and ACTIONS == ("straight", "left", "right")
    assert env.observation_space == gym.spaces.Box(0.0, 1.0, (8,), np.float32)
    assert env.action_space == gym.spaces.Discrete(3)
    assert env.spec is not None and env.spec.max_episode_steps == 1000
    env.close()


@pytest.mark.parametrize("random_start", [False, True])
def test_env_checker(random_start: bool) -> None:
    env = gym.make(ENV_ID, render_mode="rgb_array", random_start=random_start)
    check_env(env.unwrapped, skip_render_check=False)
    env.close()


def test_overrides_reach_the_config() -> None:
    env = gym.make(ENV_ID, sensor_range=100.0, sensor_angles=[30, 0, -30])
    config = env.unwrapped.config  # type: ignore[attr-defined]
    assert config.sensor_range == 100.0
    assert config.sensor_angles == (30.0, 0.0, -30.0)
    with pytest.raises(UserError, match="sensor_rang"):
        SensorCarEnv(sensor_rang=100.0)


def test_features_in_unit_interval_over_random_rollout() -> None:
    env = SensorCarEnv()
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=0)
    crashes = 0
    for _ in range(3000):
        assert env.observation_space.contains(obs)
        assert math.isclose(float(obs[BLACK : RED + 1].sum()), 1.0, abs_tol=1e-6)
        obs, _, terminated, truncated, info = env.step(int(rng.integers(3)))
        assert not truncated
        assert obs[7] == float(terminated) == float(info["crashed"])
        if terminated:
            crashes += 1
            assert env.observation_space.contains(obs)
            obs, _ = env.reset()
    assert crashes > 0  # a random driver does crash, so both flag values were checked


def test_sensor_distances_match_hand_geometry() -> None:
    # Nothing but the border: front ray to x = 400 (300 away), the +-45 degree rays to
    # y = 300 and y = 0 (150 / sin 45 away).
    env = empty()
    obs, _ = env.reset()
    diag = 150.0 / math.sin(math.radians(45.0))
    np.testing.assert_allclose(obs[:3], [diag / 400.0, 300.0 / 400.0, diag / 400.0], rtol=1e-6)
    assert obs[YELLOW] == 1.0 and obs[BLACK] == 0.0 and obs[7] == 0.0
    np.testing.assert_allclose(env.sensor_hits[1], [400.0, 150.0], atol=1e-9)

    # A shorter range sees nothing: every ray reads 1 and sees black.
    obs, _ = empty(sensor_range=100.0).reset()
    np.testing.assert_allclose(obs, [1, 1, 1, 1, 0, 0, 0, 0])

    # An interior wall at x = 200: front 100 away, the diagonal rays 100 / cos 45 away.
    obs, _ = empty(walls=((200.0, 0.0, 200.0, 300.0),), sensor_range=200.0).reset()
    side = 100.0 / math.cos(math.radians(45.0))
    np.testing.assert_allclose(obs[:3], [side / 200, 100 / 200, side / 200], rtol=1e-6)

    # A brown circle of radius 20 centred 150 ahead: the front ray hits it 130 away.
    env = empty(obstacles=(Obstacle(x=250.0, y=150.0, radius=20.0),))
    obs, _ = env.reset()
    assert obs[1] == pytest.approx(130.0 / 400.0)
    assert obs[BROWN] == pytest.approx(1 / 3) and obs[YELLOW] == pytest.approx(2 / 3)

    # Red walls are seen as red.
    obs, _ = empty(wall_colour="red").reset()
    assert obs[RED] == 1.0


def test_cast_rays_segments_and_circles() -> None:
    # A vertical segment across the +x axis, a horizontal one (parallel to the +-x rays) at y = 2.
    segs = np.array([[5.0, -1.0, 5.0, 1.0], [0.0, 2.0, 10.0, 2.0]])
    centres = np.array([[3.0, 0.0]])
    dirs = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])
    t, hit = cast_rays(np.zeros(2), dirs, segs, centres, np.array([1.0]), 100.0)
    # +x hits the circle first (at 2), +y the horizontal segment (at 2), -x nothing.
    np.testing.assert_allclose(t, [2.0, 2.0, 100.0])
    np.testing.assert_array_equal(hit, [2, 1, -1])
    t, hit = cast_rays(np.zeros(2), dirs, segs, np.zeros((0, 2)), np.zeros(0), 100.0)
    np.testing.assert_allclose(t, [5.0, 2.0, 100.0])
    # Inside a circle, every ray reads 0.
    t, _ = cast_rays(np.array([3.0, 0.2]), dirs, segs, centres, np.array([1.0]), 100.0)
    np.testing.assert_allclose(t, 0.0)


def test_crash_into_wall_terminates_with_flag_and_linear_reward() -> None:
    # Car radius 8 at x = 100 facing the border x = 130: it overlaps once x > 122, at step 8.
    env = empty(width=130.0)
    obs, _ = env.reset()
    for step in range(1, 9):
        obs, reward, terminated, truncated, info = env.step(0)
        assert reward == pytest.approx(float(np.dot(env.config.reward_weights, obs)))
        assert terminated == (step == 8) and not truncated
    assert obs[7] == 1.0 and info["crashed"] and info["distance"] == pytest.approx(24.0)
    assert reward == pytest.approx(float(np.dot(env.config.reward_weights, obs)))
    assert reward < 0
    with pytest.raises(UserError, match="reset"):
        env.step(0)


def test_crash_into_obstacle() -> None:
    env = empty(obstacles=(Obstacle(x=140.0, y=150.0, radius=10.0, colour="red"),))
    env.reset()
    outcomes = [env.step(0)[2] for _ in range(6)]
    # The centres start 40 apart and overlap once 40 - 3 k < 8 + 10, first at step k = 8.
    assert not any(outcomes)
    _, _, t7, _, _ = env.step(0)
    obs, _, t8, _, info = env.step(0)
    assert (t7, t8) == (False, True) and info["crashed"] and obs[7] == 1.0
    assert obs[RED] > 0


@pytest.mark.parametrize(("action", "sign"), [(1, 1.0), (2, -1.0), (0, 0.0)])
def test_turns_rotate_then_move_forward(action: int, sign: float) -> None:
    env = empty(turn_angle=15.0, speed=3.0)
    env.reset()
    _, _, _, _, info = env.step(action)
    heading = sign * 15.0
    assert info["heading"] == pytest.approx(heading % 360.0)
    rad = math.radians(heading)
    assert (info["x"], info["y"]) == pytest.approx(
        (100 + 3 * math.cos(rad), 150 + 3 * math.sin(rad))
    )
    assert info["distance"] == pytest.approx(3.0)
    _, _, _, _, info = env.step(action)
    assert info["heading"] == pytest.approx((2 * heading) % 360.0)
    assert info["distance"] == pytest.approx(6.0)


def test_obstacles_move_and_bounce_off_border_and_walls() -> None:
    # One obstacle heading for the left border, one for an interior horizontal wall at y = 100.
    env = empty(
        start_x=300.0,
        start_y=50.0,
        start_heading=90.0,
        height=400.0,
        walls=((150.0, 100.0, 250.0, 100.0),),
        obstacles=(
            Obstacle(x=50.0, y=300.0, radius=10.0, vx=-4.0),
            Obstacle(x=200.0, y=150.0, radius=10.0, vx=1.0, vy=-3.0),
        ),
    )
    env.reset()
    xs, ys, vxs, vys = [], [], [], []
    for _ in range(30):
        _, _, terminated, _, _ = env.step(0)
        assert not terminated
        xs.append(env.obstacle_xy[0, 0])
        ys.append(env.obstacle_xy[1, 1])
        vxs.append(env.obstacle_v[0, 0])
        vys.append(env.obstacle_v[1, 1])
    assert xs[0] == pytest.approx(46.0)  # moved by its velocity
    assert min(xs) >= 10.0 - 1e-9 and min(ys) >= 110.0 - 1e-9  # never inside a wall
    assert vxs[0] == -4.0 and vxs[-1] == 4.0 and xs[-1] > xs[15]  # bounced back
    assert vys[0] == -3.0 and vys[-1] == 3.0 and ys[-1] > 150.0
    assert env.obstacle_v[1, 0] == 1.0  # reflection about the wall's normal keeps vx


def test_same_seed_same_trajectory() -> None:
    def rollout(seed: int) -> tuple[np.ndarray, list[float]]:
        env = gym.make(ENV_ID, random_start=True)
        actions = np.random.default_rng(123).integers(3, size=300)
        obs, _ = env.reset(seed=seed)
        out, rewards = [obs], []
        for a in actions:
            obs, r, terminated, truncated, _ = env.step(int(a))
            out.append(obs)
            rewards.append(float(r))
            if terminated or truncated:
                obs, _ = env.reset()
                out.append(obs)
        return np.stack(out), rewards

    a, b = rollout(7), rollout(7)
    np.testing.assert_array_equal(a[0], b[0])
    assert a[1] == b[1]
    c = rollout(8)
    assert not np.array_equal(a[0][0], c[0][0])  # random_start really depends on the seed
    # Without random_start the start is fixed whatever the seed.
    env = SensorCarEnv()
    o1, i1 = env.reset(seed=1)
    o2, _ = env.reset(seed=2)
    np.testing.assert_array_equal(o1, o2)
    assert (i1["x"], i1["y"], i1["heading"]) == (60.0, 60.0, 90.0)


def test_rgb_array_render() -> None:
    env = SensorCarEnv(render_mode="rgb_array")
    env.reset()
    env.step(0)
    img = env.render()
    assert isinstance(img, np.ndarray)
    assert img.shape == (400, 600, 3) and img.dtype == np.uint8
    colours = {tuple(c) for c in img.reshape(-1, 3)}
    for rgb in ((0, 0, 0), (230, 200, 40), (140, 90, 40), (220, 40, 40), (40, 200, 60)):
        assert rgb in colours  # background, walls, brown and red obstacles, the car
    assert (255, 255, 255) in colours and (60, 110, 255) in colours  # sensor dots, heading
    x, y = env.car_xy  # heading up (90 degrees): the line runs up, the car's rear is green
    assert tuple(img[round(400 - y) + 4, round(x)]) == (40, 200, 60)
    assert tuple(img[round(400 - y) - 4, round(x)]) == (60, 110, 255)
    env.close()


def test_human_render_with_dummy_video(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    env = SensorCarEnv(render_mode="human")
    env.reset()
    assert env.render() is None
    env.step(0)
    env.close()
    env.close()  # twice is harmless


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"width": -1.0}, "width"),
        ({"speed": 20.0}, "speed"),
        ({"turn_angle": 0.0}, "turn_angle"),
        ({"sensor_angles": (0.0, 45.0, -45.0)}, "sensor_angles"),
        ({"sensor_angles": (45.0, -45.0)}, "sensor_angles"),
        ({"sensor_range": 0.0}, "sensor_range"),
        ({"reward_weights": (1.0, 2.0)}, "reward_weights"),
        ({"wall_colour": "black"}, "wall_colour"),
        ({"walls": ((1.0, 1.0, 1.0, 1.0),)}, r"walls\[0\]"),
        ({"obstacles": (Obstacle(x=300, y=200, radius=5, colour="green"),)}, "colour"),
        ({"obstacles": (Obstacle(x=300, y=200, radius=5, vx=6),)}, r"obstacles\[0\]"),
        ({"obstacles": (Obstacle(x=5, y=200, radius=10),)}, r"obstacles\[0\]"),
        ({"obstacles": (Obstacle(x=900, y=200, radius=10),)}, r"obstacles\[0\]"),
        ({"start_x": 200.0, "start_y": 130.0}, "start_x"),
        ({"start_x": -50.0}, "start_x"),
        ({"start_jitter": -1.0}, "start_jitter"),
        ({"obstacle_phase_steps": 0}, "obstacle_phase_steps"),
    ],
)
def test_bad_config_names_the_field(kw: dict[str, object], field: str) -> None:
    with pytest.raises(UserError, match=field):
        SensorCarConfig(**kw)  # type: ignore[arg-type]


def test_obstacles_as_tuples() -> None:
    config = SensorCarConfig(obstacles=[(300, 200, 10, 1, 0, "red")])  # type: ignore[list-item]
    assert config.obstacles == (Obstacle(x=300, y=200, radius=10, vx=1, vy=0, colour="red"),)


def test_scripted_expert_survives_full_episode_seeing_every_colour() -> None:
    policy = scripted_expert("sensor-car")
    env = gym.make(ENV_ID)
    obs, _ = env.reset(seed=0)
    seen = np.zeros(4, dtype=bool)
    steps = 0
    terminated = truncated = False
    while not (terminated or truncated):
        obs, _, terminated, truncated, info = env.step(policy.act(obs[None])[0])
        seen |= obs[BLACK : RED + 1] > 0
        steps += 1
    assert (steps, terminated, truncated) == (1000, False, True)
    assert not info["crashed"] and info["distance"] == pytest.approx(3000.0)
    assert seen.all(), f"colours never seen: {np.array(COLOURS)[~seen]}"
    env.close()
