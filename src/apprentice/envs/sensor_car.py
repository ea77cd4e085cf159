"""The three-sensor car in a maze of the self-driving IRL survey: ``apprentice/SensorCar-v0``.

A car (a small circle) drives through a walled arena with moving obstacles. It always moves
forward by ``speed`` each step; the action only chooses whether it first turns:

======  ===========  =====================================================================
action  name         effect
======  ===========  =====================================================================
0       ``straight`` move ``speed`` along the heading
1       ``left``     rotate the heading by ``+turn_angle`` (counter-clockwise), then move
2       ``right``    rotate the heading by ``-turn_angle`` (clockwise), then move
======  ===========  =====================================================================

Geometry: ``x`` to the right, ``y`` up, angles in degrees counter-clockwise from ``+x``
(rendering flips ``y`` so that up is up on the screen). One distance unit is one pixel when
rendered.

The car's only view of the world is three rays, cast from the car's centre at
``sensor_angles`` relative to the heading (left to right: +45, 0 and -45 degrees by default).
Each ray reports the distance to the nearest wall or obstacle it hits, capped at
``sensor_range``, and the colour of what it hit. Ray casting is analytic (ray against line
segments and circles), not pixel marching. The 8 features, all in ``[0, 1]``
(:data:`FEATURES`), are:

1-3. the three distances divided by ``sensor_range`` (left, front, right; 1 is nothing in range);
4-7. the fraction of the three sensors seeing black, yellow, brown and red (each count / 3);
8.   the crash flag, 1 when the car has hit something (and the episode ends), else 0.

Colours:

* **black**: the ray hits nothing within range (open space, the arena's background);
* **yellow**: rigid walls, the arena border and the interior maze segments (``wall_colour``);
* **brown**: moving obstacles (round, bouncing off the walls);
* **red**: pillars, round obstacles that stand still.

Each obstacle carries its own colour and velocity (:class:`Obstacle`), so a layout may mix the
kinds freely; the default layout has two brown obstacles and one red pillar, so every colour is
seen. (A fast red mover was tried as the second kind: it comes in from the sides, which no
sensor sees, and :func:`avoid` then survived only about 60% of random starts, against 97%
with the pillar.)

The default layout (:data:`DEFAULT_WALLS`, :data:`DEFAULT_OBSTACLES`): a 600 x 400 arena with
four interior walls, the car starting at (60, 60) facing up (+y).

Dynamics of one step: every obstacle moves by its velocity and bounces off any wall it then
overlaps (its velocity is reflected about the contact normal and it is pushed back out;
obstacles pass through one another); then the car turns and moves; then the sensors read. The
car crashes when its circle overlaps a wall or an obstacle: the episode terminates, with the
crash flag 1 in the returned observation. The start is fixed (IRL in the self-driving IRL survey needs the same
start state every episode) unless ``random_start`` jitters it with the seeded ``np_random``.

The reward is linear in the features of the new observation, ``r = w . phi(s')`` with
``w = reward_weights``. The registered id truncates episodes at 1000 steps.

:func:`avoid` is a scripted expert for this env (``scripted:sensor-car``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from apprentice.errors import UserError

ACTIONS = ("straight", "left", "right")
"""Action names, by index: 0 straight, 1 turn left (counter-clockwise), 2 turn right."""

FEATURES = (
    "distance_left",
    "distance_front",
    "distance_right",
    "black",
    "yellow",
    "brown",
    "red",
    "crash",
)
"""Names of the 8 observation features, in order."""

COLOURS = ("black", "yellow", "brown", "red")
"""Sensor colours, in feature order; black is open space, the others are objects' colours."""

RGB = {
    "black": (0, 0, 0),
    "yellow": (230, 200, 40),
    "brown": (140, 90, 40),
    "red": (220, 40, 40),
}
"""Rendering colour of each sensor colour."""

_CAR_RGB = (40, 200, 60)
_HEADING_RGB = (60, 110, 255)
_DOT_RGB = (255, 255, 255)


@dataclass(frozen=True, kw_only=True)
class Obstacle:
    """A round obstacle, moving at a constant speed between bounces (or standing still)."""

    x: float
    """Start position, x."""

    y: float
    """Start position, y."""

    radius: float
    """Radius, positive."""

    vx: float = 0.0
    """Velocity, x (distance per step)."""

    vy: float = 0.0
    """Velocity, y (distance per step); the speed must be below ``radius`` so that it cannot
    pass through a thin wall between two steps."""

    colour: str = "brown"
    """What the sensors see: ``yellow``, ``brown`` or ``red``."""


DEFAULT_WALLS: tuple[tuple[float, float, float, float], ...] = (
    (200.0, 0.0, 200.0, 140.0),
    (400.0, 400.0, 400.0, 260.0),
    (90.0, 280.0, 260.0, 280.0),
    (340.0, 120.0, 510.0, 120.0),
)
"""The default interior walls, segments ``(x0, y0, x1, y1)`` in the 600 x 400 arena: two walls
rising from the floor and hanging from the ceiling, and two floating ones."""

DEFAULT_OBSTACLES: tuple[Obstacle, ...] = (
    Obstacle(x=300.0, y=200.0, radius=18.0, vx=0.8, vy=0.5, colour="brown"),
    Obstacle(x=100.0, y=340.0, radius=14.0, vx=-0.6, vy=0.3, colour="brown"),
    Obstacle(x=480.0, y=200.0, radius=20.0, colour="red"),
)
"""The default obstacles: two brown ones moving diagonally, and a red pillar standing still."""

DEFAULT_REWARD_WEIGHTS = (0.1, 0.2, 0.1, 0.05, -0.05, -0.1, -0.2, -0.9)
"""Default ``w`` (norm 0.96, within the self-driving IRL survey's ``||w|| <= 1``): reward open distance on each
sensor (the front most) and seeing black; penalise seeing walls and obstacles (moving brown
ones more than walls, red pillars most); penalise the crash strongly."""


def _floats(value: Any, name: str, n: int | None = None) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise UserError(
            f"SensorCarConfig.{name}: expected a sequence of numbers, got {value!r}"
        ) from exc
    if n is not None and len(out) != n:
        raise UserError(f"SensorCarConfig.{name}: expected {n} numbers, got {len(out)} ({value!r})")
    if not all(math.isfinite(v) for v in out):
        raise UserError(f"SensorCarConfig.{name}: all numbers must be finite, got {value!r}")
    return out


def _obstacle(value: Any, i: int) -> Obstacle:
    if isinstance(value, Obstacle):
        return value
    if isinstance(value, dict):
        try:
            return Obstacle(**value)
        except TypeError as exc:
            raise UserError(
                f"SensorCarConfig.obstacles[{i}]: {exc}; give x, y, radius, vx, vy, colour"
            ) from exc
    if isinstance(value, Sequence) and 5 <= len(value) <= 6:
        colour = str(value[5]) if len(value) == 6 else "brown"
        x, y, r, vx, vy = _floats(value[:5], f"obstacles[{i}]")
        return Obstacle(x=x, y=y, radius=r, vx=vx, vy=vy, colour=colour)
    raise UserError(
        f"SensorCarConfig.obstacles[{i}]: expected an Obstacle or (x, y, radius, vx, vy[, colour]),"
        f" got {value!r}"
    )


@dataclass(frozen=True, kw_only=True)
class SensorCarConfig:
    """The arena, the car, its sensors and the reward of ``apprentice/SensorCar-v0``.

    Lengths are in distance units (pixels when rendered), angles in degrees counter-clockwise.
    Sequences given as lists are stored as tuples.
    """

    width: float = 600.0
    """Arena width (x from 0 to ``width``); its border is a wall."""

    height: float = 400.0
    """Arena height (y from 0 to ``height``)."""

    car_radius: float = 8.0
    """Radius of the car's circle; it crashes when the circle touches a wall or obstacle."""

    speed: float = 3.0
    """Distance moved every step; at most ``car_radius``, so that the car cannot pass through a
    thin wall between two steps."""

    turn_angle: float = 10.0
    """Heading change of a turning step, in degrees (0 < angle <= 90)."""

    sensor_angles: tuple[float, float, float] = (45.0, 0.0, -45.0)
    """Directions of the three sensors relative to the heading, in degrees, left to right
    (strictly decreasing, within [-180, 180])."""

    sensor_range: float = 150.0
    """Longest distance a sensor sees; readings are divided by it."""

    start_x: float = 60.0
    """The car's fixed start, x."""

    start_y: float = 60.0
    """The car's fixed start, y."""

    start_heading: float = 90.0
    """The car's fixed start heading, in degrees (0 is +x, 90 is +y)."""

    walls: tuple[tuple[float, float, float, float], ...] = DEFAULT_WALLS
    """Interior walls, as line segments ``(x0, y0, x1, y1)``; the arena border is always added."""

    obstacles: tuple[Obstacle, ...] = DEFAULT_OBSTACLES
    """Round obstacles (or ``(x, y, radius, vx, vy[, colour])`` tuples); moving ones bounce off
    walls and pass through one another."""

    wall_colour: str = "yellow"
    """What the sensors see on a wall: ``yellow``, ``brown`` or ``red``."""

    reward_weights: tuple[float, ...] = DEFAULT_REWARD_WEIGHTS
    """``w``, 8 numbers: the reward is ``w . phi`` of the new observation (see :data:`FEATURES`).
    The self-driving IRL survey's apprenticeship learning assumes ``||w|| <= 1``; this is not enforced."""

    random_start: bool = False
    """Jitter the car's start and the obstacles' phases at every reset (with the env's seeded
    ``np_random``); off by default, as the self-driving IRL survey needs a fixed start state."""

    start_jitter: float = 20.0
    """With ``random_start``: the start's x and y move by up to this much (uniformly)."""

    heading_jitter: float = 30.0
    """With ``random_start``: the start heading turns by up to this many degrees (uniformly)."""

    obstacle_phase_steps: int = 200
    """With ``random_start``: each obstacle is first moved for a uniform number of steps in
    ``[0, obstacle_phase_steps)``."""

    def __post_init__(self) -> None:
        """Normalise sequences to tuples and check every field."""
        set_ = object.__setattr__
        for name in ("width", "height", "car_radius", "speed", "sensor_range"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise UserError(f"SensorCarConfig.{name} must be a positive number, got {value!r}")
        if self.speed > self.car_radius:
            raise UserError(
                f"SensorCarConfig.speed ({self.speed}) must be at most car_radius "
                f"({self.car_radius}), or the car could pass through a wall; lower speed"
            )
        if not 0 < self.turn_angle <= 90:
            raise UserError(f"SensorCarConfig.turn_angle must be in (0, 90], got {self.turn_angle}")
        angles = _floats(self.sensor_angles, "sensor_angles", 3)
        if not (180 >= angles[0] > angles[1] > angles[2] >= -180):
            raise UserError(
                f"SensorCarConfig.sensor_angles must be strictly decreasing (left to right) "
                f"within [-180, 180], got {angles}"
            )
        set_(self, "sensor_angles", angles)
        for name in ("start_x", "start_y", "start_heading"):
            if not math.isfinite(getattr(self, name)):
                raise UserError(f"SensorCarConfig.{name} must be finite, got {getattr(self, name)}")
        walls = tuple(_floats(w, f"walls[{i}]", 4) for i, w in enumerate(self.walls))
        for i, (x0, y0, x1, y1) in enumerate(walls):
            if math.hypot(x1 - x0, y1 - y0) == 0:
                raise UserError(f"SensorCarConfig.walls[{i}] has zero length: {walls[i]}")
        set_(self, "walls", walls)
        obstacles = tuple(_obstacle(o, i) for i, o in enumerate(self.obstacles))
        set_(self, "obstacles", obstacles)
        for i, o in enumerate(obstacles):
            where = f"SensorCarConfig.obstacles[{i}]"
            _floats((o.x, o.y, o.radius, o.vx, o.vy), f"obstacles[{i}]")
            if not o.radius > 0:
                raise UserError(f"{where}.radius must be positive, got {o.radius}")
            if math.hypot(o.vx, o.vy) >= o.radius:
                raise UserError(
                    f"{where}: speed {math.hypot(o.vx, o.vy):.3g} must be below its radius "
                    f"{o.radius}, or it could pass through a wall; slow it down"
                )
            if o.colour not in COLOURS[1:]:
                raise UserError(f"{where}.colour must be one of {COLOURS[1:]}, got {o.colour!r}")
        if self.wall_colour not in COLOURS[1:]:
            raise UserError(
                f"SensorCarConfig.wall_colour must be one of {COLOURS[1:]}, got {self.wall_colour!r}"
            )
        set_(self, "reward_weights", _floats(self.reward_weights, "reward_weights", len(FEATURES)))
        for name in ("start_jitter", "heading_jitter"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise UserError(f"SensorCarConfig.{name} must be >= 0, got {value}")
        steps = self.obstacle_phase_steps
        if not (isinstance(steps, int) and not isinstance(steps, bool) and steps >= 1):
            raise UserError(
                f"SensorCarConfig.obstacle_phase_steps must be a positive integer, got "
                f"{self.obstacle_phase_steps!r}"
            )
        # The layout itself: obstacles clear of walls, the fixed start clear of everything.
        segs = _segments(self)
        for i, o in enumerate(obstacles):
            gap = _point_segment_distance(np.array([[o.x, o.y]]), segs).min()
            if gap < o.radius or not _inside(self, np.array([o.x, o.y]), o.radius):
                raise UserError(
                    f"SensorCarConfig.obstacles[{i}] at ({o.x}, {o.y}) overlaps a wall or lies "
                    f"outside the {self.width} x {self.height} arena; move it"
                )
        clash = _clash(self, np.array([self.start_x, self.start_y]), segs, _obstacle_xy(self), 0.0)
        if clash:
            raise UserError(
                f"SensorCarConfig.start_x/start_y: the car at ({self.start_x}, {self.start_y}) "
                f"overlaps {clash}; move the start"
            )


def _segments(config: SensorCarConfig) -> np.ndarray:
    """All walls as an (n, 4) array of segments: the border first, then the interior walls."""
    w, h = config.width, config.height
    border = [(0.0, 0.0, w, 0.0), (w, 0.0, w, h), (w, h, 0.0, h), (0.0, h, 0.0, 0.0)]
    return np.array(border + list(config.walls), dtype=np.float64)


def _inside(config: SensorCarConfig, xy: np.ndarray, r: float) -> bool:
    """Whether the circle of centre ``xy`` and radius ``r`` lies inside the arena."""
    return bool(r <= xy[0] <= config.width - r and r <= xy[1] <= config.height - r)


def _obstacle_xy(config: SensorCarConfig) -> np.ndarray:
    return np.array([(o.x, o.y) for o in config.obstacles], dtype=np.float64).reshape(-1, 2)


def _point_segment_distance(points: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """Distances, shape (n_points, n_segs), from each point to each segment."""
    closest = _closest_points(points, segs)
    return np.asarray(np.linalg.norm(points[:, None, :] - closest, axis=-1))


def _closest_points(points: np.ndarray, segs: np.ndarray) -> np.ndarray:
    """Closest point on each segment to each point, shape (n_points, n_segs, 2).

    With segment ``a + u (b - a)``, ``u = clip((p - a) . (b - a) / |b - a|^2, 0, 1)``.
    """
    a, e = segs[:, :2], segs[:, 2:] - segs[:, :2]
    u = np.einsum("psk,sk->ps", points[:, None, :] - a, e) / np.einsum("sk,sk->s", e, e)
    return np.asarray(a + np.clip(u, 0.0, 1.0)[..., None] * e)


def _clash(
    config: SensorCarConfig, xy: np.ndarray, segs: np.ndarray, obs_xy: np.ndarray, margin: float
) -> str:
    """What the car at ``xy``, grown by ``margin``, overlaps (a wall, an obstacle); ``""`` if nothing."""
    r = config.car_radius + margin
    if _point_segment_distance(xy[None], segs).min() < r or not _inside(config, xy, r):
        return "a wall (or lies outside the arena)"
    radii = np.array([o.radius for o in config.obstacles])
    hit = np.flatnonzero(np.linalg.norm(obs_xy - xy, axis=1) < radii + r)
    return f"obstacle {int(hit[0])}" if hit.size else ""


def cast_rays(
    origin: np.ndarray,
    directions: np.ndarray,
    segs: np.ndarray,
    centres: np.ndarray,
    radii: np.ndarray,
    max_range: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Distance to, and index of, the nearest segment or circle along each ray.

    Ray ``p + t d`` (``|d| = 1``, ``t >= 0``) against segment ``a + u e`` (``0 <= u <= 1``):
    with ``cross(x, y) = x_0 y_1 - x_1 y_0``, ``t = cross(a - p, e) / cross(d, e)`` and
    ``u = cross(a - p, d) / cross(d, e)`` (parallel segments are never hit). Against the circle
    of centre ``c`` and radius ``r``: ``t = -b - sqrt(b^2 - k)`` with ``b = d . (p - c)`` and
    ``k = |p - c|^2 - r^2``, or ``t = 0`` when ``p`` is inside (``k <= 0``).

    Args:
        origin: the rays' common origin, shape (2,).
        directions: unit directions, shape (n_rays, 2).
        segs: segments ``(x0, y0, x1, y1)``, shape (n_segs, 4).
        centres: circle centres, shape (n_circles, 2).
        radii: circle radii, shape (n_circles,).
        max_range: distances are capped here.

    Returns:
        ``(t, hit)``, each shape (n_rays,): the distance (``max_range`` when nothing is nearer)
        and what was hit, ``-1`` for nothing, ``0 .. n_segs - 1`` for a segment and
        ``n_segs + j`` for circle ``j``.
    """
    d = directions
    a, e = segs[:, :2], segs[:, 2:] - segs[:, :2]
    ap = a - origin
    denom = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
    cross_ap_e = ap[:, 0] * e[:, 1] - ap[:, 1] * e[:, 0]
    cross_ap_d = ap[None, :, 0] * d[:, None, 1] - ap[None, :, 1] * d[:, None, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_seg = cross_ap_e[None, :] / denom
        u = cross_ap_d / denom
    ok = (np.abs(denom) > 1e-12) & (t_seg >= 0.0) & (u >= 0.0) & (u <= 1.0)
    t_seg = np.where(ok, t_seg, np.inf)

    pc = origin - centres
    b = d @ pc.T
    k = np.einsum("ck,ck->c", pc, pc) - radii**2
    disc = b**2 - k[None, :]
    with np.errstate(invalid="ignore"):
        t_circ = -b - np.sqrt(disc)
    t_circ = np.where((disc >= 0.0) & (t_circ >= 0.0), t_circ, np.inf)
    t_circ = np.where(k[None, :] <= 0.0, 0.0, t_circ)

    t_all = np.concatenate([t_seg, t_circ], axis=1)
    hit = np.argmin(t_all, axis=1)
    t = t_all[np.arange(len(d)), hit]
    hit = np.where(t <= max_range, hit, -1)
    return np.minimum(t, max_range), hit


class SensorCarEnv(gym.Env[np.ndarray, np.int64]):
    """The three-sensor car of the self-driving IRL survey (see the module docstring for the rules).

    Args:
        config: the arena, car and reward; the default layout when omitted.
        render_mode: ``None``, ``"human"`` (a pygame window) or ``"rgb_array"``.
        **overrides: fields of :class:`SensorCarConfig` to replace in ``config``, so that
            ``gymnasium.make("apprentice/SensorCar-v0", sensor_range=100.0)`` works.

    Attributes:
        car_xy: the car's centre, shape (2,).
        heading: the car's heading, in radians.
        obstacle_xy: obstacle centres, shape (n, 2).
        obstacle_v: obstacle velocities, shape (n, 2).
        distance: path length travelled since reset.
        sensor_hits: where each sensor ray ends (its hit point, or its range end), shape (3, 2).
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 30}  # noqa: RUF012

    def __init__(
        self,
        config: SensorCarConfig | None = None,
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        config = config or SensorCarConfig()
        if overrides:
            known = {f.name for f in fields(SensorCarConfig)}
            unknown = sorted(set(overrides) - known)
            if unknown:
                raise UserError(
                    f"SensorCarEnv: unknown option(s) {', '.join(unknown)}; SensorCarConfig's "
                    f"fields are {', '.join(sorted(known))}"
                )
            config = replace(config, **overrides)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise UserError(
                f"SensorCarEnv: render_mode {render_mode!r} is not one of "
                f"{self.metadata['render_modes']} (or None)"
            )
        self.config = config
        self.render_mode = render_mode
        self.observation_space = spaces.Box(0.0, 1.0, (len(FEATURES),), np.float32)
        self.action_space = spaces.Discrete(len(ACTIONS))
        self._segs = _segments(config)
        self._radii = np.array([o.radius for o in config.obstacles], dtype=np.float64)
        self._colour_of = np.array(
            [COLOURS.index(config.wall_colour)] * len(self._segs)
            + [COLOURS.index(o.colour) for o in config.obstacles]
            + [0]  # index -1: nothing hit, black
        )
        self._sensor_rad = np.radians(np.array(config.sensor_angles))
        self._turn = (0.0, math.radians(config.turn_angle), -math.radians(config.turn_angle))
        self._weights = np.array(config.reward_weights, dtype=np.float64)
        self.car_xy = np.array([config.start_x, config.start_y], dtype=np.float64)
        self.heading = math.radians(config.start_heading)
        self.obstacle_xy = _obstacle_xy(config)
        self.obstacle_v = np.array(
            [(o.vx, o.vy) for o in config.obstacles], dtype=np.float64
        ).reshape(-1, 2)
        self.distance = 0.0
        self.sensor_hits = np.repeat(self.car_xy[None], 3, axis=0)
        self._crashed = False
        self._started = False
        self._window: Any = None
        self._clock: Any = None

    # -- dynamics -----------------------------------------------------------------------------

    def _move_obstacles(self, moving: np.ndarray | None = None) -> None:
        """Move the obstacles (those where ``moving``) one step and bounce them off walls.

        An obstacle overlapping a wall after its move (centre closer than its radius to the
        segment's closest point ``q``) is pushed out along ``n = (c - q) / |c - q|`` and, when
        moving into the wall, its velocity is reflected: ``v <- v - 2 (v . n) n``.
        """
        if not len(self.obstacle_xy):
            return
        step = self.obstacle_v if moving is None else self.obstacle_v * moving[:, None]
        xy = self.obstacle_xy + step
        r = self._radii
        gap = xy[:, None, :] - _closest_points(xy, self._segs)
        touching = np.einsum("isk,isk->is", gap, gap) < (r * r)[:, None]
        if moving is not None:
            touching &= moving[:, None]
        if touching.any():  # a bounce: settle the walls one by one, in order
            v = self.obstacle_v.copy()
            for seg in self._segs:
                g = xy - _closest_points(xy, seg[None])[:, 0]
                dist = np.sqrt(np.einsum("ik,ik->i", g, g))
                hit = dist < r if moving is None else (dist < r) & moving
                if hit.any():
                    n = g[hit] / np.maximum(dist[hit], 1e-12)[:, None]
                    xy[hit] += n * (r[hit] - dist[hit])[:, None]
                    vn = np.einsum("ik,ik->i", v[hit], n)
                    v[hit] -= 2.0 * np.minimum(vn, 0.0)[:, None] * n
            self.obstacle_v = v
        self.obstacle_xy = xy

    def _observe(self) -> np.ndarray:
        """Cast the sensor rays and check for a crash; the 8 features."""
        angles = self.heading + self._sensor_rad
        dirs = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        r = self.config.sensor_range
        t, hit = cast_rays(self.car_xy, dirs, self._segs, self.obstacle_xy, self._radii, r)
        self.sensor_hits = self.car_xy + t[:, None] * dirs
        counts = np.bincount(self._colour_of[hit], minlength=len(COLOURS))
        car_r = self.config.car_radius
        g = self.car_xy - _closest_points(self.car_xy[None], self._segs)[0]
        crashed = bool(np.einsum("sk,sk->s", g, g).min() < car_r**2)
        if len(self.obstacle_xy):
            g = self.obstacle_xy - self.car_xy
            crashed |= bool((np.einsum("ik,ik->i", g, g) < (self._radii + car_r) ** 2).any())
        self._crashed = crashed
        phi = np.concatenate([t / r, counts / 3.0, [float(crashed)]])
        return np.asarray(np.clip(phi, 0.0, 1.0), dtype=np.float32)

    def _info(self) -> dict[str, Any]:
        return {
            "crashed": self._crashed,
            "distance": self.distance,
            "x": float(self.car_xy[0]),
            "y": float(self.car_xy[1]),
            "heading": math.degrees(self.heading) % 360.0,
        }

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Put the car at its start (jittered with ``random_start``) and the obstacles at theirs.

        Args:
            seed: seeds ``np_random`` (only used with ``random_start``).
            options: unused.

        Returns:
            The first observation (crash flag 0) and the info dict.
        """
        super().reset(seed=seed)
        c = self.config
        self.obstacle_xy = _obstacle_xy(c)
        self.obstacle_v = np.array([(o.vx, o.vy) for o in c.obstacles], dtype=np.float64).reshape(
            -1, 2
        )
        xy = np.array([c.start_x, c.start_y], dtype=np.float64)
        heading = math.radians(c.start_heading)
        if c.random_start:
            rng = self.np_random
            phases = rng.integers(0, c.obstacle_phase_steps, size=len(c.obstacles))
            for k in range(int(phases.max(initial=0))):
                self._move_obstacles(moving=phases > k)
            for _ in range(1000):
                cand = xy + rng.uniform(-c.start_jitter, c.start_jitter, size=2)
                if not _clash(c, cand, self._segs, self.obstacle_xy, margin=c.car_radius):
                    break
            else:
                raise UserError(
                    "SensorCarConfig.start_jitter: found no clear random start near "
                    f"({c.start_x}, {c.start_y}) in 1000 tries; lower start_jitter or move the start"
                )
            xy = cand
            heading += math.radians(rng.uniform(-c.heading_jitter, c.heading_jitter))
        self.car_xy, self.heading = xy, heading
        self.distance = 0.0
        self._started = True
        obs = self._observe()
        if self.render_mode == "human":
            self.render()
        return obs, self._info()

    def step(
        self, action: np.int64 | int
    ) -> tuple[np.ndarray, SupportsFloat, bool, bool, dict[str, Any]]:
        """Move the obstacles, turn (or not) and move the car, read the sensors.

        Args:
            action: 0 straight, 1 turn left, 2 turn right (:data:`ACTIONS`).

        Returns:
            ``(obs, reward, terminated, truncated, info)``: ``reward = w . obs``, ``terminated``
            when the car crashed, ``truncated`` always False (the registered id's
            ``TimeLimit`` truncates at 1000 steps); ``info`` has ``crashed``, ``distance``
            (path length so far), ``x``, ``y`` and ``heading`` (degrees).
        """
        if not self._started or self._crashed:
            raise UserError(
                "SensorCarEnv.step: call reset() first"
                + (" (the car crashed, the episode is over)" if self._crashed else "")
            )
        a = int(action)
        if not 0 <= a < len(ACTIONS):
            raise UserError(
                f"SensorCarEnv.step: action must be 0, 1 or 2 {ACTIONS}, got {action!r}"
            )
        self._move_obstacles()
        self.heading = (self.heading + self._turn[a]) % (2.0 * math.pi)
        speed = self.config.speed
        self.car_xy = self.car_xy + speed * np.array(
            [math.cos(self.heading), math.sin(self.heading)]
        )
        self.distance += speed
        obs = self._observe()
        reward = float(np.dot(self._weights, obs))
        if self.render_mode == "human":
            self.render()
        return obs, reward, self._crashed, False, self._info()

    # -- rendering ----------------------------------------------------------------------------

    def render(self) -> np.ndarray | None:
        """Draw the arena as the self-driving IRL survey's figure does.

        Walls and obstacles in their colours, the car green with a blue heading line, white
        dots where the sensor rays end.

        Returns:
            With ``render_mode="rgb_array"``, an (height, width, 3) uint8 image; otherwise None
            (``"human"`` draws to a window).
        """
        if self.render_mode is None:
            gym.logger.warn("SensorCarEnv.render: no render_mode was given at construction")
            return None
        os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
        try:
            import pygame
        except ImportError as exc:
            raise gym.error.DependencyNotInstalled(
                'rendering SensorCar needs pygame: pip install "apprentice[games]"'
            ) from exc
        c = self.config
        size = (round(c.width), round(c.height))

        def px(p: np.ndarray) -> tuple[int, int]:
            return round(float(p[0])), round(c.height - float(p[1]))

        surface = pygame.Surface(size)
        surface.fill(RGB["black"])
        for seg in self._segs:
            pygame.draw.line(surface, RGB[c.wall_colour], px(seg[:2]), px(seg[2:]), 3)
        for o, xy in zip(c.obstacles, self.obstacle_xy, strict=True):
            pygame.draw.circle(surface, RGB[o.colour], px(xy), round(o.radius))
        car = px(self.car_xy)
        nose = self.car_xy + 1.6 * c.car_radius * np.array(
            [math.cos(self.heading), math.sin(self.heading)]
        )
        pygame.draw.circle(surface, _CAR_RGB, car, round(c.car_radius))
        pygame.draw.line(surface, _HEADING_RGB, car, px(nose), 2)
        for hit in self.sensor_hits:
            pygame.draw.circle(surface, _DOT_RGB, px(hit), 2)

        if self.render_mode == "human":
            if self._window is None:
                pygame.display.init()
                pygame.display.set_caption("apprentice/SensorCar-v0")
                self._window = pygame.display.set_mode(size)
                self._clock = pygame.time.Clock()
            pygame.event.pump()
            self._window.blit(surface, (0, 0))
            pygame.display.flip()
            self._clock.tick(self.metadata["render_fps"])
            return None
        return np.ascontiguousarray(np.transpose(pygame.surfarray.array3d(surface), (1, 0, 2)))

    def close(self) -> None:
        """Close the pygame window, if one was opened."""
        if self._window is not None:
            import pygame

            pygame.display.quit()
            pygame.quit()
            self._window = None
            self._clock = None


def avoid(obs: np.ndarray) -> np.ndarray:
    """Scripted expert: drive straight, and steer away from whatever comes close.

    With ``l, f, r`` the left, front and right readings (fractions of ``sensor_range``), the
    car turns towards the more open side (left when ``l >= r``) when ``f < 0.6`` or
    ``min(l, r) < 0.4``; otherwise it goes straight. Written for the default sensor angles.

    Args:
        obs: observations, shape (n, 8).

    Returns:
        Actions, shape (n,), int64: 0 straight, 1 left, 2 right.
    """
    obs = np.asarray(obs)
    left, front, right = obs[:, 0], obs[:, 1], obs[:, 2]
    danger = (front < 0.6) | (np.minimum(left, right) < 0.4)
    turn = np.where(left >= right, 1, 2)
    return np.where(danger, turn, 0).astype(np.int64)


__all__ = [
    "ACTIONS",
    "COLOURS",
    "FEATURES",
    "Obstacle",
    "SensorCarConfig",
    "SensorCarEnv",
    "avoid",
    "cast_rays",
]
