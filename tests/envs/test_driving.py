import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from apprentice.envs.driving import (
    CAR_RACING_CROP,
    CAR_RACING_ROAD,
    Crop,
    HSVRange,
    HSVThreshold,
    Normalize,
    Resize,
    centerline,
    lap_length,
    preprocess,
)
from apprentice.errors import UserError

GREY, GRASS, WHITE, RED, DASH = (
    (102, 102, 102),
    (100, 228, 100),
    (253, 253, 253),
    (202, 0, 0),
    (0, 0, 0),
)


def frame() -> np.ndarray:
    """A CarRacing-like 96x96 frame: grass, a vertical road with a kerb and a car, a dashboard."""
    img = np.zeros((96, 96, 3), np.uint8)
    img[:] = GRASS
    img[:, 30:60] = GREY
    img[:, 28:30] = WHITE
    img[66:78, 44:48] = RED
    img[84:] = DASH
    return img


class Camera(gym.Env):
    """Shows :func:`frame` (shifted by the step count) whatever the action."""

    observation_space = spaces.Box(0, 255, (96, 96, 3), np.uint8)
    action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return frame(), {}

    def step(self, action):
        self.t += 1
        return np.roll(frame(), self.t, axis=1), 0.0, False, self.t >= 5, {}


def test_crop_keeps_the_box_and_drops_the_dashboard():
    env = Crop(Camera(), *CAR_RACING_CROP)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (84, 96, 3) and env.observation_space.shape == (84, 96, 3)
    assert np.array_equal(obs, frame()[:84])
    assert not (obs == 0).all(axis=-1).any()  # no dashboard pixel left


def test_resize_shapes_and_a_uniform_image_stays_uniform():
    env = Resize(Crop(Camera(), 0, 84, 0, 96), 42, 48)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (42, 48, 3) and obs.dtype == np.uint8
    assert (obs[:, :10] == GRASS).all()  # far from any edge: exactly the grass colour
    mask = Resize(HSVThreshold(Camera()), 24, 24).reset(seed=0)[0]
    assert mask.shape == (24, 24, 1)


def test_hsv_threshold_marks_the_road_only():
    env = HSVThreshold(Crop(Camera(), *CAR_RACING_CROP), CAR_RACING_ROAD)
    obs, _ = env.reset(seed=0)
    assert obs.shape == (84, 96, 1) and set(np.unique(obs)) == {0, 1}
    road = obs[..., 0].astype(bool)
    expected = np.zeros((84, 96), bool)
    expected[:, 30:60] = True
    expected[66:78, 44:48] = False  # the car is not road
    assert np.array_equal(road, expected)  # grass, kerb and car are 0


def test_normalize_and_the_whole_pipeline():
    env = preprocess(Camera())
    obs, _ = env.reset(seed=0)
    assert obs.shape == (42, 42, 3) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    assert obs[:, :5].max() == pytest.approx(228 / 255)  # the grass, scaled
    binary = preprocess(Camera(), threshold=CAR_RACING_ROAD, stack=4)
    obs, _ = binary.reset(seed=0)
    assert obs.shape == (42, 42, 4) and set(np.unique(obs)) <= {0.0, 1.0}
    assert binary.observation_space.shape == (42, 42, 4)  # frames as channels, oldest first
    assert binary.observation_space.contains(obs)
    obs, *_ = binary.step(binary.action_space.sample())
    assert not np.array_equal(obs[..., -1], obs[..., -2])  # the newest frame moved
    assert Normalize(HSVThreshold(Camera())).reset(seed=0)[0].max() == 1.0


def test_errors():
    with pytest.raises(UserError, match="does not fit"):
        Crop(Camera(), 0, 100, 0, 96)
    with pytest.raises(UserError, match="uint8 images"):
        Resize(Normalize(Camera()), 10, 10)
    with pytest.raises(UserError, match="RGB"):
        HSVThreshold(HSVThreshold(Camera()))
    with pytest.raises(UserError, match="HSVRange.value"):
        HSVRange(value=(0.8, 0.2))
    with pytest.raises(UserError, match="stack"):
        preprocess(Camera(), stack=0)


# --- controls, the expert, the recorder ------------------------------------------------------

SQUARE = np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 100.0], [0.0, 100.0]])


def test_pure_pursuit_steers_towards_the_line_and_slows_for_bends():
    from apprentice.envs.driving import CarState, PurePursuit

    driver = PurePursuit()
    on_line = CarState(np.array([20.0, 0.0]), np.array([1.0, 0.0]), 10.0, True)
    throttle, steering = driver.control(on_line, SQUARE)
    assert steering == pytest.approx(0.0, abs=1e-9) and throttle == pytest.approx(1.0)
    left_of_line = CarState(np.array([20.0, 3.0]), np.array([1.0, 0.0]), 10.0, True)
    assert driver.control(left_of_line, SQUARE)[1] > 0  # the line is to its right: steer right
    right_of_line = CarState(np.array([20.0, -3.0]), np.array([1.0, 0.0]), 10.0, True)
    assert driver.control(right_of_line, SQUARE)[1] < 0
    # 70 along the bottom side the corner at 100 is within 4 look-aheads: slow (25), so at
    # speed 30 no throttle; on the straight at 20 it would still accelerate
    near_corner = CarState(np.array([70.0, 0.0]), np.array([1.0, 0.0]), 30.0, True)
    assert driver.control(near_corner, SQUARE)[0] == 0.0
    straight = CarState(np.array([20.0, 0.0]), np.array([1.0, 0.0]), 30.0, True)
    assert driver.control(straight, SQUARE)[0] == pytest.approx(1.0)
    with pytest.raises(UserError, match="lookahead"):
        PurePursuit(lookahead=0.0)


def test_throttle_steering_maps_onto_car_racings_controls():
    from apprentice.envs.driving import ThrottleSteering

    env = ThrottleSteering(Camera())
    assert env.action_space.shape == (2,)
    assert env.action(np.array([0.7, -0.25])).tolist() == [-0.25, 0.7, 0.0]
    assert env.action(np.array([2.0, -3.0])).tolist() == [-1.0, 1.0, 0.0]
    with pytest.raises(UserError, match="ThrottleSteering"):
        ThrottleSteering(gym.make("CartPole-v1"))


def test_the_expert_drives_a_car_racing_track_without_infractions():
    from apprentice.envs.driving import PurePursuit, ThrottleSteering, car_state
    from apprentice.eval.driving import DrivingRecorder

    env = DrivingRecorder(ThrottleSteering(gym.make("CarRacing-v3")))
    env.reset(seed=1)
    driver = PurePursuit()
    assert car_state(env).on_road
    done, info, steps = False, {}, 0
    while not done:
        _, _, terminated, truncated, info = env.step(driver.act_in(env))
        done, steps = terminated or truncated, steps + 1
    metrics = info["driving"]
    assert info.get("lap_finished") is True  # track seed 1: a whole lap within 1000 steps
    assert metrics["infractions"] == 0.0
    assert metrics["distance"] >= 0.95 * lap_length(centerline(env))
    assert metrics["lateral_deviation"] < 2.0  # the road's half width is 6.7
    assert metrics["survival_time"] == pytest.approx(steps / 50)
    assert env.last is not None and env.last.distance == metrics["distance"]
