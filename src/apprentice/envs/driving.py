"""Lane following on CarRacing-v3 (the Duckietown thesis): preprocessing, controls, a pure-pursuit expert.

**Preprocessing.** The Duckietown thesis downscales Duckietown's camera image to 60x80, crops away the part without road to
40x80, optionally thresholds the lane markings in HSV to a binary image, and normalises to
[0, 1]. The same steps here, each an observation wrapper over ``uint8`` RGB images ``(H, W, 3)``:

- :class:`Crop`: keep rows ``top:bottom`` and columns ``left:right``;
- :class:`Resize`: bilinear resampling (Pillow) to ``(height, width)``;
- :class:`HSVThreshold`: 1 where hue, saturation and value are all within their ranges, else 0,
  shape ``(H, W, 1)``;
- :class:`Normalize`: ``uint8`` to ``float32`` in [0, 1];
- frame stacking is Gymnasium's own :class:`gymnasium.wrappers.FrameStackObservation`.

:func:`preprocess` composes them with the choices for Gymnasium's ``CarRacing-v3``: its 96x96
frame shows the track from above with the car near the bottom, and its bottom 12 rows are the
dashboard (speed, steering and gyro bars), which is not the road and changes with the car's own
state, so :data:`CAR_RACING_CROP` keeps rows 0-83; the view is then resized to 42x42 (half the
crop). CarRacing has no lane markings, so its threshold (:data:`CAR_RACING_ROAD`) picks the road
itself: grey, that is unsaturated and of middle value (the road is RGB 100-105 grey, HSV value
0.39-0.41; grass is saturation 0.56, the white kerbs value 0.99, the car saturation 1).

**Controls and the expert.** :class:`ThrottleSteering` gives the Duckietown thesis's ``(throttle, steering)``
actions; :class:`PurePursuit` drives by the track's geometry (:func:`centerline`,
:func:`car_state`, read from the simulator, not the camera). The metrics of an episode are
:mod:`apprentice.eval.driving`'s (``DrivingRecorder`` adds them to the last step's ``info``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from apprentice.errors import UserError

CAR_RACING_CROP = (0, 84, 0, 96)
"""``(top, bottom, left, right)`` of CarRacing's frame without its dashboard (rows 84-95)."""


@dataclass(frozen=True)
class HSVRange:
    """Inclusive ranges, each in [0, 1], of hue, saturation and value."""

    hue: tuple[float, float] = (0.0, 1.0)
    saturation: tuple[float, float] = (0.0, 1.0)
    value: tuple[float, float] = (0.0, 1.0)

    def __post_init__(self) -> None:
        for name in ("hue", "saturation", "value"):
            lo, hi = getattr(self, name)
            if not 0.0 <= lo <= hi <= 1.0:
                raise UserError(f"HSVRange.{name} must be (low, high) in [0, 1], got {(lo, hi)}")


CAR_RACING_ROAD = HSVRange(saturation=(0.0, 0.15), value=(0.3, 0.55))
"""CarRacing's road: grey (see the module docs)."""


def _image_space(env: gym.Env[Any, Any], what: str) -> spaces.Box:
    space = env.observation_space
    if not (
        isinstance(space, spaces.Box)
        and space.dtype == np.uint8
        and len(space.shape) == 3
        and space.shape[2] in (1, 3)
    ):
        raise UserError(f"{what} takes uint8 images (H, W, 1 or 3), not {space}")
    return space


class Crop(gym.ObservationWrapper[np.ndarray, Any, np.ndarray]):
    """Keep rows ``top:bottom`` and columns ``left:right`` of the image."""

    def __init__(self, env: gym.Env[Any, Any], top: int, bottom: int, left: int, right: int):
        super().__init__(env)
        h, w, c = _image_space(env, "Crop").shape
        if not (0 <= top < bottom <= h and 0 <= left < right <= w):
            raise UserError(f"Crop({top}, {bottom}, {left}, {right}) does not fit a {h}x{w} image")
        self.box = (top, bottom, left, right)
        self.observation_space = spaces.Box(0, 255, (bottom - top, right - left, c), np.uint8)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        """The cropped image."""
        top, bottom, left, right = self.box
        return np.ascontiguousarray(observation[top:bottom, left:right])


class Resize(gym.ObservationWrapper[np.ndarray, Any, np.ndarray]):
    """Bilinear resampling of the image to ``(height, width)`` (Pillow)."""

    def __init__(self, env: gym.Env[Any, Any], height: int, width: int):
        super().__init__(env)
        c = _image_space(env, "Resize").shape[2]
        if height < 1 or width < 1:
            raise UserError(f"Resize: height and width must be positive, got {height}x{width}")
        self.size = (height, width)
        self.observation_space = spaces.Box(0, 255, (height, width, c), np.uint8)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        """The resized image."""
        from PIL import Image

        h, w = self.size
        squeeze = observation.shape[2] == 1
        image = Image.fromarray(observation[..., 0] if squeeze else observation)
        out = np.asarray(image.resize((w, h), Image.Resampling.BILINEAR), dtype=np.uint8)
        return out[..., None] if squeeze else out


class HSVThreshold(gym.ObservationWrapper[np.ndarray, Any, np.ndarray]):
    """1 where the pixel's hue, saturation and value are all in ``band``, else 0: ``(H, W, 1)``."""

    def __init__(self, env: gym.Env[Any, Any], band: HSVRange = CAR_RACING_ROAD):
        super().__init__(env)
        h, w, c = _image_space(env, "HSVThreshold").shape
        if c != 3:
            raise UserError("HSVThreshold takes RGB images (3 channels)")
        self.band = band
        self.observation_space = spaces.Box(0, 1, (h, w, 1), np.uint8)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        """The binary mask."""
        from matplotlib.colors import rgb_to_hsv

        hsv = rgb_to_hsv(observation.astype(np.float32) / 255.0)
        inside = np.ones(observation.shape[:2], dtype=bool)
        for k, name in enumerate(("hue", "saturation", "value")):
            lo, hi = getattr(self.band, name)
            inside &= (hsv[..., k] >= lo) & (hsv[..., k] <= hi)
        return inside[..., None].astype(np.uint8)


class Normalize(gym.ObservationWrapper[np.ndarray, Any, np.ndarray]):
    """``uint8`` images to ``float32`` in [0, 1] (binary masks, already 0/1, are kept as 0/1)."""

    def __init__(self, env: gym.Env[Any, Any]):
        super().__init__(env)
        space = _image_space(env, "Normalize")
        self._scale = 1.0 if int(space.high.max()) == 1 else 255.0
        self.observation_space = spaces.Box(0.0, 1.0, space.shape, np.float32)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        """The image in [0, 1]."""
        out: np.ndarray = (observation.astype(np.float32) / self._scale).astype(np.float32)
        return out


def preprocess(
    env: gym.Env[Any, Any],
    *,
    crop: tuple[int, int, int, int] | None = CAR_RACING_CROP,
    size: tuple[int, int] | None = (42, 42),
    threshold: HSVRange | None = None,
    normalize: bool = True,
    stack: int = 1,
) -> gym.Env[Any, Any]:
    """The Duckietown thesis's pipeline: crop, resize, optional HSV threshold, normalise, optional stack.

    The defaults are CarRacing-v3's (see the module docs); ``threshold=CAR_RACING_ROAD`` gives
    the binary road mask. Cropping comes first, so the dashboard never blends into the view.
    """
    if crop is not None:
        env = Crop(env, *crop)
    if size is not None:
        env = Resize(env, *size)
    if threshold is not None:
        env = HSVThreshold(env, threshold)
    if normalize:
        env = Normalize(env)
    if stack < 1:
        raise UserError(f"preprocess: stack must be at least 1, got {stack}")
    if stack > 1:
        env = StackChannels(gym.wrappers.FrameStackObservation(env, stack))
    return env


class StackChannels(gym.ObservationWrapper[np.ndarray, Any, np.ndarray]):
    """``(k, H, W, C)`` frame stacks as one ``(H, W, k * C)`` image, oldest frame first.

    Gymnasium's :class:`~gymnasium.wrappers.FrameStackObservation` stacks on a new first axis;
    the CNNs read one image whose channels are the frames'.
    """

    def __init__(self, env: gym.Env[Any, Any]):
        super().__init__(env)
        space = env.observation_space
        if not (isinstance(space, spaces.Box) and len(space.shape) == 4):
            raise UserError(f"StackChannels takes stacks of images (k, H, W, C), got {space}")
        k, h, w, c = space.shape
        merge = self._merge
        self.observation_space = spaces.Box(
            merge(space.low),
            merge(space.high),
            (h, w, k * c),
            space.dtype,
        )

    @staticmethod
    def _merge(stack: np.ndarray) -> np.ndarray:
        k, h, w, c = stack.shape
        return np.ascontiguousarray(np.moveaxis(stack, 0, 2).reshape(h, w, k * c))

    def observation(self, observation: np.ndarray) -> np.ndarray:
        """The stack as one image."""
        return self._merge(np.asarray(observation))


# --- track geometry, controls and the expert -----------------------------------------------------


def _check_line(centerline: np.ndarray) -> np.ndarray:
    line = np.asarray(centerline, dtype=np.float64)
    if line.ndim != 2 or line.shape[1] != 2 or len(line) < 3:
        raise UserError(
            f"centerline: expected (N >= 3, 2) points of a closed loop, got {line.shape}"
        )
    if np.allclose(line[0], line[-1]):
        line = line[:-1]  # the loop may repeat its first point at the end
    return line


def project(points: np.ndarray, centerline: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(arc length, distance)`` of each point's nearest point on the closed ``centerline``.

    The arc length is measured from the centre line's first point in its direction, in
    ``[0, lap length)``; the distance is the (unsigned) lateral offset.
    """
    line = _check_line(centerline)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    a, b = line, np.roll(line, -1, axis=0)
    seg = b - a
    length = np.linalg.norm(seg, axis=1)
    if (length <= 0).any():
        raise UserError("centerline: two consecutive points coincide")
    start = np.concatenate([[0.0], np.cumsum(length)[:-1]])
    # for every point and segment: the clamped projection parameter and the distance
    rel = p[:, None, :] - a[None, :, :]
    u = np.clip((rel * seg[None]).sum(-1) / length[None] ** 2, 0.0, 1.0)
    nearest = a[None] + u[..., None] * seg[None]
    dist = np.linalg.norm(p[:, None, :] - nearest, axis=-1)
    k = dist.argmin(axis=1)
    rows = np.arange(len(p))
    return start[k] + u[rows, k] * length[k], dist[rows, k]


def lap_length(centerline: np.ndarray) -> float:
    """Length of the closed centre line."""
    line = _check_line(centerline)
    return float(np.linalg.norm(np.roll(line, -1, axis=0) - line, axis=1).sum())


class ThrottleSteering(gym.ActionWrapper[Any, np.ndarray, np.ndarray]):
    """The Duckietown thesis's controls: ``(throttle in [0, 1], steering in [-1, 1])``, -1 full left.

    Mapped onto CarRacing's ``(steer, gas, brake)`` as ``(steering, throttle, 0)``.
    """

    def __init__(self, env: gym.Env[Any, Any]):
        super().__init__(env)
        space = env.action_space
        if not (isinstance(space, spaces.Box) and space.shape == (3,)):
            raise UserError(f"ThrottleSteering wraps CarRacing's (steer, gas, brake), not {space}")
        self.action_space = spaces.Box(
            np.array([0.0, -1.0], np.float32), np.array([1.0, 1.0], np.float32)
        )

    def action(self, action: np.ndarray) -> np.ndarray:
        """``(throttle, steering)`` -> ``(steer, gas, brake)``."""
        throttle, steering = np.clip(np.asarray(action, dtype=np.float64), [0, -1], [1, 1])
        return np.array([steering, throttle, 0.0])


@dataclass(frozen=True)
class CarState:
    """What the expert and the metrics read from the simulator (not from the camera)."""

    position: np.ndarray
    """(x, y) of the car's body."""
    forward: np.ndarray
    """Unit vector of its heading."""
    speed: float
    """Magnitude of its velocity."""
    on_road: bool
    """Whether any wheel touches a road tile."""


def _car_racing(env: gym.Env[Any, Any]) -> Any:
    inner = env.unwrapped
    if getattr(inner, "car", None) is None or not hasattr(inner, "track"):
        raise UserError(
            f"{type(inner).__name__} is not a CarRacing env that has been reset "
            "(no car and track to read)"
        )
    return inner


def car_state(env: gym.Env[Any, Any]) -> CarState:
    """The car's pose, speed and whether it is on the road (CarRacing's Box2D state)."""
    car = _car_racing(env).car
    return CarState(
        position=np.array(car.hull.position, dtype=np.float64),
        forward=np.array(car.hull.GetWorldVector((0, 1)), dtype=np.float64),
        speed=float(np.linalg.norm(np.array(car.hull.linearVelocity, dtype=np.float64))),
        on_road=any(len(w.tiles) > 0 for w in car.wheels),
    )


def centerline(env: gym.Env[Any, Any]) -> np.ndarray:
    """The track's centre line, ``(N, 2)``, a closed loop in the driving direction."""
    return np.array([point[2:4] for point in _car_racing(env).track], dtype=np.float64)


@dataclass(frozen=True, kw_only=True)
class PurePursuit:
    """A pure-pursuit driver that reads the track geometry (the Duckietown thesis's expert).

    It aims at the point ``lookahead`` ahead of its projection on the centre line: the
    steering is ``-gain * angle`` to that point (positive angles to the left). It drives at
    ``fast`` on straights and ``slow`` where the centre line bends by more than ``bend`` radians
    over the next ``4 * lookahead`` (the Duckietown thesis slowed its expert in corners), with throttle
    ``kv * (target - speed)`` and no brake.
    """

    lookahead: float = 12.0
    """Distance ahead along the centre line of the point aimed at (track units)."""
    gain: float = 2.0
    """Steering per radian of angle to that point."""
    fast: float = 45.0
    """Target speed on straights (track units per second)."""
    slow: float = 25.0
    """Target speed in bends."""
    bend: float = 0.3
    """Bend (radians) above which the slow speed is the target."""
    kv: float = 0.1
    """Throttle per unit of speed below the target."""

    def __post_init__(self) -> None:
        for name in ("lookahead", "gain", "fast", "slow", "bend", "kv"):
            if not getattr(self, name) > 0:
                raise UserError(f"PurePursuit.{name} must be positive, got {getattr(self, name)}")

    def control(self, state: CarState, line: np.ndarray) -> np.ndarray:
        """``(throttle, steering)`` for the car in ``state`` on the centre line ``line``."""
        s, _ = project(state.position[None], line)
        here, target = _along(line, s[0]), _along(line, s[0] + self.lookahead)
        beyond = _along(line, s[0] + 4 * self.lookahead)
        steering = float(
            np.clip(-self.gain * _angle(state.forward, target - state.position), -1, 1)
        )
        bend = abs(_angle(target - here, beyond - target))
        speed = self.fast if bend < self.bend else self.slow
        throttle = float(np.clip(self.kv * (speed - state.speed), 0.0, 1.0))
        return np.array([throttle, steering], dtype=np.float32)

    def act_in(self, env: gym.Env[Any, Any]) -> np.ndarray:
        """The action for ``env``'s current state, in ``env``'s own action space.

        A :class:`ThrottleSteering` env gets ``(throttle, steering)``; CarRacing's own
        ``(steer, gas, brake)`` gets ``(steering, throttle, 0)``.
        """
        throttle, steering = self.control(car_state(env), centerline(env))
        shape = env.action_space.shape
        if shape == (2,):
            return np.array([throttle, steering], dtype=np.float32)
        if shape == (3,):
            return np.array([steering, throttle, 0.0], dtype=np.float32)
        raise UserError(
            f"pure pursuit drives CarRacing's (steer, gas, brake) or ThrottleSteering's "
            f"(throttle, steering), not {env.action_space}"
        )


TRAIN_TRACKS = (0, 1_000_000)
"""``(first, count)`` of the track seeds demonstrations and training draw from."""
EVAL_TRACKS = (1_000_000, 1_000_000)
"""``(first, count)`` of the held-out track seeds evaluation draws from (disjoint from training)."""
TRACK_POOLS = {"train": TRAIN_TRACKS, "eval": EVAL_TRACKS}


class TrackSeeds(gym.Wrapper[Any, Any, Any, Any]):
    """Every episode on a track ("map") drawn from the seeds ``first .. first + count - 1``.

    CarRacing builds its track (and, with ``domain_randomize``, its colours) from the seed its
    reset is given. This wrapper's own generator, seeded by the seed its reset is given (once,
    as Gymnasium seeds), draws each episode's track seed, so a seeded run sees the same tracks
    and the pools of :data:`TRAIN_TRACKS` and :data:`EVAL_TRACKS` never share one.
    """

    def __init__(self, env: gym.Env[Any, Any], first: int, count: int):
        super().__init__(env)
        if first < 0 or count < 1:
            raise UserError(f"TrackSeeds: need first >= 0 and count >= 1, got {first}, {count}")
        self.first, self.count = int(first), int(count)
        self._rng: np.random.Generator | None = None
        self.track: int | None = None
        """The seed of the current episode's track."""

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        """Reset onto the next drawn track; ``info["track"]`` is its seed."""
        if seed is not None or self._rng is None:
            self._rng = np.random.default_rng(seed)
        self.track = self.first + int(self._rng.integers(self.count))
        obs, info = self.env.reset(seed=self.track, options=options)
        return obs, {**info, "track": self.track}


class OffRoadEnd(gym.Wrapper[Any, Any, Any, Any]):
    """Terminate the episode once the car has been off the road for ``seconds`` on end.

    CarRacing itself only ends an episode when the car leaves the playfield; Duckietown, whose
    metrics the Duckietown thesis reports, ends it when the car leaves the road, which is what makes survival
    time a measure. ``info["off_road"]`` says whether no wheel touches the road.
    """

    def __init__(self, env: gym.Env[Any, Any], seconds: float = 1.0):
        super().__init__(env)
        if not seconds > 0:
            raise UserError(f"OffRoadEnd: seconds must be positive, got {seconds}")
        fps = float(env.metadata.get("render_fps", 50))
        self.limit = max(1, round(seconds * fps))
        self._off = 0

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        """Reset the off-road count."""
        self._off = 0
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        """Step; terminate after ``limit`` consecutive steps off the road."""
        obs, reward, terminated, truncated, info = self.env.step(action)
        off = not car_state(self.env).on_road
        self._off = self._off + 1 if off else 0
        return (
            obs,
            reward,
            terminated or self._off >= self.limit,
            truncated,
            {**info, "off_road": off},
        )


def lane_following(
    *,
    threshold: bool = False,
    size: tuple[int, int] = (42, 42),
    stack: int = 1,
    tracks: str = "train",
    domain_randomize: bool | None = None,
    normalize: bool = False,
    seconds: float = 15.0,
    off_road_seconds: float = 1.0,
    render_mode: str | None = None,
) -> gym.Env[Any, Any]:
    """``apprentice/LaneFollowing-v0``: the Duckietown thesis's task on CarRacing-v3, camera to controls.

    CarRacing-v3 at 50 FPS on tracks drawn by :class:`TrackSeeds` from the ``tracks`` pool
    (``train`` or the held-out ``eval``), with :class:`ThrottleSteering` controls and
    :func:`preprocess`'s pipeline: the dashboard cropped, resized to ``size``, the road
    thresholded to a binary image if ``threshold``, ``stack`` frames as channels. Episodes last
    ``seconds`` (the Duckietown thesis's evaluation episodes: 15 s) and end early once the car has been off
    the road for ``off_road_seconds`` (:class:`OffRoadEnd`), as Duckietown's end when it leaves
    the road.

    ``domain_randomize`` (CarRacing's random road, grass and background colours at every reset)
    defaults to on for RGB images on training tracks and off otherwise: a fixed threshold cannot
    find a road of random colour, and the held-out tracks are driven in the standard colours.
    Observations stay ``uint8`` (the networks scale them to [0, 1], and datasets stay four times
    smaller) unless ``normalize``.
    """
    if tracks not in TRACK_POOLS:
        raise UserError(
            f"lane_following: tracks must be one of {sorted(TRACK_POOLS)}, got {tracks!r}"
        )
    if domain_randomize is None:
        domain_randomize = tracks == "train" and not threshold
    if domain_randomize and threshold:
        raise UserError(
            "lane_following: a fixed HSV threshold cannot find a road of random colour; "
            "give threshold=False or domain_randomize=False"
        )
    if not seconds > 0:
        raise UserError(f"lane_following: seconds must be positive, got {seconds}")
    env = gym.make(
        "CarRacing-v3",
        domain_randomize=domain_randomize,
        render_mode=render_mode,
        max_episode_steps=max(1, round(seconds * 50)),
    )
    env = OffRoadEnd(TrackSeeds(env, *TRACK_POOLS[tracks]), off_road_seconds)
    env = ThrottleSteering(env)
    return preprocess(
        env,
        size=tuple(size),  # type: ignore[arg-type]
        threshold=CAR_RACING_ROAD if threshold else None,
        normalize=normalize,
        stack=stack,
    )


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    """Signed angle from ``a`` to ``b`` (counter-clockwise positive)."""
    return float(np.arctan2(a[0] * b[1] - a[1] * b[0], a @ b))


def _along(line: np.ndarray, s: float) -> np.ndarray:
    """The point at arc length ``s`` (wrapped around the loop) of the closed ``line``."""
    seg = np.linalg.norm(np.roll(line, -1, axis=0) - line, axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    s = s % cum[-1]
    k = int(np.searchsorted(cum, s, side="right") - 1)
    a, b = line[k], line[(k + 1) % len(line)]
    out: np.ndarray = a + (s - cum[k]) / seg[k] * (b - a)
    return out
