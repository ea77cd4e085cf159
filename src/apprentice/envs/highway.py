"""Highway driving on highway-env (the self-driving IRL survey's merge): an IDM/MOBIL expert, features and metrics.

The self-driving IRL survey motivates inverse RL with a car merging onto a congested road. highway-env's
``merge-v0`` is that scene seen from the main road: the ego vehicle drives the highway's two
lanes (``a -> b -> c -> d``) past an access ramp (``j -> k -> b``, then the acceleration lane
``b -> c`` lane 2, which ends at an obstacle) from which a car merges, in traffic that keeps to
the lanes' 20 m/s speed limit. An episode ends when the ego crashes or passes x = 370 m, about
12-17 decisions at 1 Hz. ``highway-fast-v0`` is three lanes of traffic for 30 decisions. Both act
with ``DiscreteMetaAction``: 0 ``LANE_LEFT``, 1 ``IDLE``, 2 ``LANE_RIGHT``, 3 ``FASTER``,
4 ``SLOWER`` (:data:`ACTIONS`), where FASTER and SLOWER move the ego's speed set-point one
step through 20, 25 and 30 m/s.

Everything here reads the simulator (``env.unwrapped.road`` and ``env.unwrapped.vehicle``),
never the observation, and works on the outer, wrapped env:

- :func:`idm_mobil`, the expert (:class:`IDMMobil`'s defaults), registered as
  ``scripted:idm-mobil``: highway-env's own IDM car-following and MOBIL lane changes evaluated
  for the ego, mapped to a meta-action;
- :func:`driving_features`, the ego's state as interpretable features (:data:`FEATURE_NAMES`);
- the metrics of an episode (collision, mean speed, merge success) are
  :mod:`apprentice.eval.highway`'s.

highway-env is the optional extra ``highway`` (``pip install 'apprentice[highway]'``); importing
this module does not import it.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from apprentice.errors import UserError

__all__ = [
    "ACTIONS",
    "FEATURE_NAMES",
    "HEADWAY_MAX",
    "LOOKAHEAD_SPEED",
    "SHIELD_ORDER",
    "IDMMobil",
    "driving_features",
    "highway_sim",
    "idm_mobil",
    "is_merge",
    "on_ramp",
]

ACTIONS = ("LANE_LEFT", "IDLE", "LANE_RIGHT", "FASTER", "SLOWER")
"""``DiscreteMetaAction``'s meta-actions in index order (highway-env's ``ACTIONS_ALL``)."""

LOOKAHEAD_SPEED = 25.0
"""The fastest closing speed (m/s) :class:`IDMMobil`'s check allows for (step 5)."""

SHIELD_ORDER = ("SLOWER", "IDLE", "LANE_LEFT", "LANE_RIGHT", "FASTER")
"""The order in which :class:`IDMMobil`'s check tries other actions (step 5)."""

FEATURE_NAMES = ("speed", "lane", "headway", "crashed", "on_merge_lane")
"""The entries of :func:`driving_features`, in order."""

HEADWAY_MAX = 3.0
"""Time headway (s) at and above which the ``headway`` feature is 1."""


def highway_sim(env: gym.Env[Any, Any]) -> Any:
    """``env.unwrapped``, checked to be a highway-env env with a road and an ego vehicle."""
    try:
        from highway_env.envs.common.abstract import AbstractEnv
    except ImportError as exc:
        raise UserError(
            f"reading highway-env's simulator needs highway-env ({exc}); "
            "install it with pip install 'apprentice[highway]'"
        ) from exc
    inner = env.unwrapped
    if not isinstance(inner, AbstractEnv):
        raise UserError(
            f"{type(inner).__name__} is not a highway-env env: the IDM/MOBIL expert, the driving "
            "features and the highway metrics read highway-env's road and ego vehicle (use "
            "merge-v0, highway-fast-v0 or another highway-env id)"
        )
    if inner.road is None or inner.vehicle is None:
        raise UserError(f"{type(inner).__name__} has no road or ego vehicle yet; reset it first")
    return inner


def is_merge(inner: Any) -> bool:
    """Whether the highway-env env ``inner`` is a merge one (merge-v0 and its kin)."""
    from highway_env.envs.merge_env import MergeEnv

    return isinstance(inner, MergeEnv)


def on_ramp(inner: Any) -> bool:
    """Whether the ego is on the access ramp or its acceleration lane.

    highway-env marks exactly those lanes ``forbidden`` (no lane change into them): merge-v0's
    ``j -> k``, ``k -> b`` and ``b -> c`` lane 2. No highway lane is.
    """
    return bool(inner.road.network.get_lane(inner.vehicle.lane_index).forbidden)


# -- the expert -------------------------------------------------------------------------------


class _Unobserved:
    """An observation type that observes nothing, for the lookahead's copies of the simulator.

    The rules read the simulator; highway-env's Kinematics observation (built with pandas) was
    a third of a lookahead's cost (4 merge-v0 episodes: 4.64 s before, 2.83 s after).
    """

    def observe(self) -> None:
        """Nothing."""
        return None


_UNOBSERVED = _Unobserved()


@dataclass(frozen=True, kw_only=True)
class IDMMobil:
    """highway-env's IDM and MOBIL, evaluated for the ego and mapped to a meta-action.

    A shadow :class:`highway_env.vehicle.behavior.IDMVehicle` takes the ego's position, speed
    and lanes on a view of the road without the ego. Each decision, in order:

    1. **MOBIL lane change.** For each side lane the ego may enter (highway-env's own test:
       ``is_reachable_from``, which also keeps it off the ramp), if ``mobil(lane)`` accepts the
       change (the new follower need not brake harder than 2 m/s^2, and the ego gains at least
       0.2 m/s^2) and the ego itself need not brake harder than ``lane_change_braking`` behind
       its new leader: ``LANE_LEFT`` or ``LANE_RIGHT``.
    2. **IDM acceleration** behind the leader of its lane (and of the lane it is moving into):

       ``a = a_max (1 - (v / v0)^delta) - a_max (s*(v, dv) / d)^2``,
       ``s* = d0 + v T + v dv / (2 sqrt(a_max b))``

       with highway-env's constants (``a_max = 3``, ``b = 5`` m/s^2, ``d0 = 10`` m,
       ``T = 1.5`` s, ``delta = 4``) and ``v0`` the desired speed (``speed``). With
       ``yield_to_merging``, the leader is the nearest vehicle ahead in the lane *or* ahead on
       the ramp or changing into the lane within two lane widths: the ego makes room for a car
       that may merge in front of it. (highway-env's merging car looks for followers only on
       the lane segment it enters, so it cuts in front of an ego still on the previous segment;
       without yielding, rules 1-4 collided in 16 of merge-v0's seeds 0-99.)
    3. **Emergency escape.** The set-points stop at 20 m/s, below which the ego cannot slow.
       When it is at that set-point and the IDM asks for more than ``emergency_braking``, it
       changes to a reachable side lane where it brakes less and the follower is more than
       ``2 m + 1.5 s x`` (the follower's excess speed) behind, if there is one.
    4. **Speed.** ``SLOWER`` if ``a < slower_below`` or if the set-point nearest to
       ``v + a / f`` (``f``: the policy frequency, so the speed the IDM would reach by the next
       decision) is below the current one; else ``FASTER`` if ``a > faster_above``; else
       ``IDLE``.
    5. **Check by simulation** (a small planner; ``lookahead`` decisions, 0 to skip it). A copy
       of the simulator acts the chosen meta-action, then steps 1-4, for ``lookahead``
       decisions; it keeps the vehicles within ``LOOKAHEAD_SPEED x lookahead / f + 30 m`` of
       the ego, which are all that can reach it meanwhile. If the ego collides there, the
       other available meta-actions are tried in :data:`SHIELD_ORDER`, and the first without
       a collision is taken (if all collide, the one that collides last). Traffic can slow
       below the ego's lowest set-point (the merging car brakes the main road), where rules
       1-4 alone trap the ego between slow cars: they collided in 4 of merge-v0's seeds 0-299.

    The road it reads is a view on which neighbours are found across lane segments
    (``neighbour_vehicles_connected_lanes``, as merge-v1 does): on merge-v0's road the vehicle
    ahead on the next segment is not seen, and the expert ran into it after overtaking.

    The desired speed is the top set-point (30 m/s, the top of merge-v0's reward speed range)
    rather than the lanes' speed limit, which highway-env's own IDM vehicles keep to (20 m/s on
    merge-v0; 30 m/s on highway-fast-v0).

    Measured with one episode per seed, ``reset(seed=s)``: merge-v0 seeds 0-299, no collision
    (all merged), mean speed 22.4 m/s; highway-fast-v0 seeds 0-49, no collision, mean speed
    21.7 m/s. The check costs about three simulator steps per decision (merge-v0: about 0.8 s
    an episode instead of 0.2 s).
    """

    speed: float | None = None
    """Desired speed v0 (m/s); None: the ego's top speed set-point."""

    yield_to_merging: bool = True
    """Follow vehicles ahead on the ramp or changing into the ego's lane, too (see step 2)."""

    politeness: float = 0.0
    """MOBIL's politeness: the weight of the followers' accelerations (highway-env's: 0)."""

    lane_change_braking: float = 2.0
    """The hardest braking (m/s^2) the ego accepts behind its new leader to change lanes."""

    emergency_braking: float = 6.0
    """IDM braking (m/s^2) at the lowest set-point that triggers an escape (step 3)."""

    faster_above: float = 0.5
    """IDM acceleration (m/s^2) above which the set-point goes up (step 4)."""

    slower_below: float = -1.0
    """IDM acceleration (m/s^2) below which the set-point goes down (step 4)."""

    lookahead: int = 3
    """Decisions simulated ahead to check each action (step 5); 0: no check."""

    def __post_init__(self) -> None:
        if self.speed is not None and not self.speed > 0:
            raise UserError(f"IDMMobil.speed must be positive or None, got {self.speed}")
        if not 0.0 <= self.politeness <= 1.0:
            raise UserError(f"IDMMobil.politeness must be in [0, 1], got {self.politeness}")
        for name in ("lane_change_braking", "emergency_braking"):
            if not getattr(self, name) > 0:
                raise UserError(f"IDMMobil.{name} must be positive, got {getattr(self, name)}")
        if self.lookahead < 0:
            raise UserError(f"IDMMobil.lookahead must be >= 0 decisions, got {self.lookahead}")
        if not self.slower_below < 0 < self.faster_above:
            raise UserError(
                f"IDMMobil needs slower_below < 0 < faster_above, got {self.slower_below} "
                f"and {self.faster_above}"
            )

    def decide(self, env: gym.Env[Any, Any]) -> str:
        """The meta-action's name (one of :data:`ACTIONS`) for ``env``'s current state."""
        inner = highway_sim(env)
        indexes = _meta_actions(inner)
        if inner.vehicle.crashed:
            return "IDLE"
        preferred = self._rule(inner)
        if self.lookahead == 0:
            return preferred
        survived = {preferred: self._survives(inner, preferred, indexes)}
        if survived[preferred] == self.lookahead:
            return preferred
        available = {ACTIONS[i] for i in inner.get_available_actions()}
        for name in SHIELD_ORDER:
            if name in available and name not in survived:
                survived[name] = self._survives(inner, name, indexes)
                if survived[name] == self.lookahead:
                    return name
        return max(survived, key=lambda name: survived[name])  # the first to crash latest

    def _survives(self, inner: Any, first: str, indexes: Mapping[str, int]) -> int:
        """Decisions (up to ``lookahead``) a copy of the simulator runs without a collision.

        The copy acts ``first``, then by the rules; it keeps only the vehicles that could
        reach the ego within the lookahead (see step 5).
        """
        # a copy without the env's viewer and video recorder, which renders nothing
        memo: dict[int, Any] = {
            id(part): None
            for part in (
                getattr(inner, "viewer", None),
                getattr(inner, "_record_video_wrapper", None),
            )
            if part is not None
        }
        sim = copy.deepcopy(inner, memo)
        sim.render_mode = None
        sim.observation_type = _UNOBSERVED  # the rules read the simulator, not observations
        reach = LOOKAHEAD_SPEED * self.lookahead / float(inner.config["policy_frequency"]) + 30.0
        sim.road.vehicles = [
            sim.vehicle,
            *sim.road.close_vehicles_to(sim.vehicle, reach, sort=False),
        ]
        for k in range(self.lookahead):
            name = first if k == 0 else self._rule(sim)
            sim.step(indexes[name])
            if sim.vehicle.crashed:
                return k
        return self.lookahead

    def _rule(self, inner: Any) -> str:
        """Steps 1-4: the IDM/MOBIL decision."""
        ego, road = inner.vehicle, inner.road
        if ego.crashed:
            return "IDLE"
        view, me = self._shadow(road, ego)
        network = road.network
        changing = ego.lane_index != ego.target_lane_index
        if not changing and abs(ego.speed) >= 1:  # MOBIL decides only for a moving vehicle
            for lane_index in network.side_lanes(ego.lane_index):
                if not network.get_lane(lane_index).is_reachable_from(ego.position):
                    continue
                leader = self._leader(view, ego, lane_index)
                if me.mobil(lane_index) and (
                    me.acceleration(me, leader) >= -self.lane_change_braking
                ):
                    return _side(ego, lane_index)
        acc = float(me.acceleration(me, self._leader(view, ego, ego.lane_index)))
        if changing:
            target = self._leader(view, ego, ego.target_lane_index)
            acc = min(acc, float(me.acceleration(me, target)))
        elif acc < -self.emergency_braking and ego.speed_index == 0:
            escape = self._escape(view, ego, me, acc)
            if escape is not None:
                return _side(ego, escape)
        return self._speed_action(ego, acc, 1.0 / float(inner.config["policy_frequency"]))

    def _speed_action(self, ego: Any, acc: float, horizon: float) -> str:
        """FASTER, SLOWER or IDLE for the IDM's acceleration ``acc`` (step 4)."""
        wanted = int(ego.speed_to_index(ego.speed + acc * horizon))
        if acc < self.slower_below or wanted < ego.speed_index:
            return "SLOWER"
        if acc > self.faster_above:
            return "FASTER"
        return "IDLE"

    def act_in(self, env: gym.Env[Any, Any]) -> np.ndarray:
        """The meta-action's index in ``env``'s action space, a 0-d int64 array."""
        name = self.decide(env)
        return np.asarray(_meta_actions(env.unwrapped)[name], dtype=np.int64)

    # -- helpers ---------------------------------------------------------------------------
    def _shadow(self, road: Any, ego: Any) -> tuple[Any, Any]:
        """A view of ``road`` without the ego, and an IDM vehicle in the ego's state on it."""
        from highway_env.vehicle.behavior import IDMVehicle

        view = copy.copy(road)  # shares the network and objects; only the vehicle list differs
        view.vehicles = [v for v in road.vehicles if v is not ego]
        # look for neighbours across lane segments too (merge-v0's road does not; merge-v1's does)
        view.neighbour_vehicles_connected_lanes = True
        speed = self.speed if self.speed is not None else float(np.max(ego.target_speeds))
        me = IDMVehicle(
            view,
            np.array(ego.position, dtype=np.float64),
            heading=float(ego.heading),
            speed=float(ego.speed),
            target_lane_index=ego.target_lane_index,
            target_speed=speed,
            route=ego.route,
        )
        me.POLITENESS = self.politeness
        me.lane_index = ego.lane_index
        # IDM caps the desired speed at the lane's speed limit: drop the cap on a private copy
        me.lane = copy.copy(road.network.get_lane(ego.lane_index))
        me.lane.speed_limit = None
        return view, me

    def _leader(self, view: Any, ego: Any, lane_index: Any) -> Any:
        """The vehicle the ego follows in ``lane_index`` (see step 2), or None."""
        front, _ = view.neighbour_vehicles(ego, lane_index)
        if not self.yield_to_merging:
            return front
        lane = view.network.get_lane(lane_index)
        here = lane.local_coordinates(ego.position)[0]
        best = np.inf if front is None else lane.local_coordinates(front.position)[0]
        for v in view.vehicles:
            if v.lane_index is None or v.lane_index == lane_index:
                continue  # the lane's own vehicles are neighbour_vehicles' business
            target = getattr(v, "target_lane_index", v.lane_index)
            cutting_in = target != v.lane_index and target[2] == lane_index[2]
            if not (view.network.get_lane(v.lane_index).forbidden or cutting_in):
                continue
            s, lateral = lane.local_coordinates(v.position)
            if here < s < best and abs(lateral) < 2.0 * lane.width_at(s):
                front, best = v, s
        return front

    def _escape(self, view: Any, ego: Any, me: Any, acc: float) -> Any:
        """The side lane to escape to (step 3), or None.

        Of the reachable side lanes where the ego brakes less than ``acc`` and the gap behind
        is safe, the one with the mildest braking.
        """
        network = view.network
        best, best_acc = None, acc
        for lane_index in network.side_lanes(ego.lane_index):
            if not network.get_lane(lane_index).is_reachable_from(ego.position):
                continue
            lane_acc = float(me.acceleration(me, self._leader(view, ego, lane_index)))
            _, rear = view.neighbour_vehicles(ego, lane_index)
            if rear is not None:
                lane = network.get_lane(lane_index)
                gap = (
                    lane.local_coordinates(ego.position)[0]
                    - lane.local_coordinates(rear.position)[0]
                    - ego.LENGTH
                )
                if gap < 2.0 + 1.5 * max(0.0, float(rear.speed - ego.speed)):
                    continue
            if lane_acc > best_acc:
                best, best_acc = lane_index, lane_acc
        return best


def _side(ego: Any, lane_index: Any) -> str:
    """The lane change towards ``lane_index`` (lower lane ids are to the left)."""
    return "LANE_LEFT" if lane_index[2] < ego.lane_index[2] else "LANE_RIGHT"


def _meta_actions(inner: Any) -> Mapping[str, int]:
    """``{name: index}`` of the env's ``DiscreteMetaAction``, checked to hold all five."""
    from highway_env.envs.common.action import DiscreteMetaAction

    action_type = inner.action_type
    if not isinstance(action_type, DiscreteMetaAction) or set(action_type.actions_indexes) != set(
        ACTIONS
    ):
        raise UserError(
            f"the IDM/MOBIL expert drives with DiscreteMetaAction's five meta-actions "
            f"({', '.join(ACTIONS)}); {type(inner).__name__} is configured with "
            f"{type(action_type).__name__} ({inner.action_space}). Use the env's default "
            'config["action"] = {"type": "DiscreteMetaAction"}'
        )
    indexes: Mapping[str, int] = action_type.actions_indexes
    return indexes


_DEFAULT = IDMMobil()


def idm_mobil(env: gym.Env[Any, Any]) -> np.ndarray:
    """The IDM/MOBIL expert's meta-action for ``env`` (:class:`IDMMobil`'s defaults).

    ``env`` is a highway-env env, wrapped or not (``merge-v0``, ``highway-fast-v0``, ...);
    the action is a 0-d int64 array. ``scripted:idm-mobil`` names it.
    """
    return _DEFAULT.act_in(env)


# -- features ---------------------------------------------------------------------------------


def driving_features(env: gym.Env[Any, Any]) -> np.ndarray:
    """The ego's current state as :data:`FEATURE_NAMES`, float32 of shape (5,), each in [0, 1].

    - ``speed``: the speed mapped linearly from the env's ``reward_speed_range`` (20-30 m/s on
      merge-v0 and highway-fast-v0) to [0, 1], clipped;
    - ``lane``: the lane id over the highest lane id of the ego's road segment, counting only
      the lanes a vehicle may change into (so merge-v0's acceleration lane is left out): 0 the
      leftmost lane, 1 the rightmost;
    - ``headway``: the time headway to the vehicle ahead in the lane (bumper-to-bumper gap over
      the ego's speed) over :data:`HEADWAY_MAX`, clipped; 1 with no vehicle ahead;
    - ``crashed``: 1 once the ego has collided;
    - ``on_merge_lane``: 1 on the access ramp or its acceleration lane (never on a highway).
    """
    inner = highway_sim(env)
    ego, road = inner.vehicle, inner.road
    low, high = inner.config.get("reward_speed_range", (20.0, 30.0))
    speed = np.clip((ego.speed - low) / (high - low), 0.0, 1.0)
    start, end, lane_id = ego.lane_index
    lanes = road.network.graph[start][end]
    open_ids = [i for i, lane in enumerate(lanes) if not lane.forbidden]
    lane = np.clip(lane_id / max(max(open_ids, default=0), 1), 0.0, 1.0)
    front, _ = road.neighbour_vehicles(ego)
    if front is None:
        headway = 1.0
    else:
        gap = ego.lane_distance_to(front) - (ego.LENGTH + front.LENGTH) / 2
        seconds = max(gap, 0.0) / max(float(ego.speed), 1e-6)
        headway = min(seconds / HEADWAY_MAX, 1.0)
    return np.array(
        [speed, lane, headway, float(ego.crashed), float(on_ramp(inner))], dtype=np.float32
    )
