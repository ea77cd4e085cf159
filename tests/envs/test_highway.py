import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

from apprentice.data import collect
from apprentice.envs import make, make_vec
from apprentice.envs.highway import (
    ACTIONS,
    FEATURE_NAMES,
    HEADWAY_MAX,
    IDMMobil,
    driving_features,
    idm_mobil,
)
from apprentice.errors import UserError
from apprentice.eval import evaluate
from apprentice.eval.highway import (
    HighwayMetrics,
    HighwayRecorder,
    drive_highway,
    summarize_highway,
)
from apprentice.experts import resolve_expert
from apprentice.experts.scripted import SimulatorExpert

pytestmark = pytest.mark.filterwarnings("ignore:.*merge-v0 is out of date")

IDLE, FASTER = ACTIONS.index("IDLE"), ACTIONS.index("FASTER")


def run_episode(env, policy, seed):
    """One episode from reset(seed); returns the last info and the rewards and speeds."""
    env.reset(seed=seed)
    rewards, speeds = [], []
    while True:
        _, reward, terminated, truncated, info = env.step(policy(env))
        rewards.append(reward)
        speeds.append(info["speed"])
        if terminated or truncated:
            return info, rewards, speeds, terminated


def test_meta_action_indexes_are_highway_envs():
    env = make("merge-v0")
    assert env.unwrapped.action_type.actions == dict(enumerate(ACTIONS))


def test_expert_merges_without_collision_on_seeds_0_to_9():
    env = HighwayRecorder(make("merge-v0"))
    outcomes = [run_episode(env, idm_mobil, seed)[0]["highway"] for seed in range(10)]
    summary = summarize_highway(outcomes)
    assert summary.collision_rate == 0.0 and summary.merge_rate == 1.0
    # faster than the 20 m/s traffic it has to slow down for (measured: 21.4 m/s)
    assert summary.mean_speed > 21.0


def test_always_idle_collides_where_the_expert_does_not():
    # merge-v0 is not trivial: holding 30 m/s runs into the 20 m/s traffic ahead
    env = HighwayRecorder(make("merge-v0"))
    for seed in range(3):
        assert run_episode(env, lambda e: IDLE, seed)[0]["highway"]["collided"]


def test_yielding_to_the_merging_car_avoids_its_cut_in():
    # seed 11: the car from the ramp cuts in right in front of the ego (see IDMMobil step 2)
    env = HighwayRecorder(make("merge-v0"))
    careless = IDMMobil(yield_to_merging=False, lookahead=0)
    assert run_episode(env, careless.act_in, 11)[0]["highway"]["collided"]
    assert not run_episode(env, IDMMobil(lookahead=0).act_in, 11)[0]["highway"]["collided"]


def test_the_simulated_check_avoids_a_trap_the_rules_run_into():
    # seed 252: slow cars on both lanes, below the ego's lowest set-point (IDMMobil step 5)
    env = HighwayRecorder(make("merge-v0"))
    assert run_episode(env, IDMMobil(lookahead=0).act_in, 252)[0]["highway"]["collided"]
    assert not run_episode(env, idm_mobil, 252)[0]["highway"]["collided"]


def test_expert_drives_highway_fast_without_collision():
    env = HighwayRecorder(make("highway-fast-v0"))
    for seed in range(2):
        info, _, _, terminated = run_episode(env, idm_mobil, seed)
        metrics = info["highway"]
        assert not terminated and metrics["length"] == 30  # truncated at its 30 s duration
        assert not metrics["collided"] and metrics["merged"]  # merged: not collided, here


def test_expert_action_is_a_0d_int64_in_the_action_space_of_wrapped_and_bare_envs():
    env = make("merge-v0")
    env.reset(seed=0)
    for target in (env, env.unwrapped):
        action = idm_mobil(target)
        assert action.shape == () and action.dtype == np.int64
        assert env.action_space.contains(int(action))


def alone(speed, index):
    """merge-v0 with the ego alone on its lane at ``speed``, set-point ``index`` (20/25/30)."""
    env = make("merge-v0")
    env.reset(seed=0)
    ego = env.unwrapped.vehicle
    env.unwrapped.road.vehicles = [ego]
    ego.speed, ego.speed_index = speed, index
    ego.target_speed = ego.index_to_speed(index)
    return env, ego


@pytest.mark.parametrize(
    ("speed", "index", "expected"),
    [
        (30.0, 2, "IDLE"),  # at v0: a = 0
        (25.0, 1, "FASTER"),  # a = 3 (1 - (25/30)^4) = 1.55 > 0.5
        (20.0, 0, "FASTER"),  # a = 2.41
    ],
)
def test_speed_rule_on_an_empty_road(speed, index, expected):
    env, _ = alone(speed, index)
    assert IDMMobil().decide(env) == expected


def test_slows_down_behind_a_slow_car_and_overtakes_it_by_mobil():
    env, ego = alone(30.0, 2)
    road = env.unwrapped.road
    lane = road.network.get_lane(ego.lane_index)
    s = lane.local_coordinates(ego.position)[0]
    road.vehicles.append(type(ego)(road, lane.position(s + 40.0, 0.0), speed=20.0))
    # the left lane is free: MOBIL gains more than 0.2 m/s^2 there
    assert IDMMobil().decide(env) == "LANE_LEFT"
    # with a car beside it on the left lane, it cannot; it brakes instead
    left = road.network.get_lane((*ego.lane_index[:2], 0))
    road.vehicles.append(type(ego)(road, left.position(s - 2.0, 0.0), speed=30.0))
    assert IDMMobil().decide(env) == "SLOWER"


def test_expert_is_deterministic():
    a = [run_episode(make("merge-v0"), idm_mobil, 3)[1] for _ in range(2)]
    assert a[0] == a[1]


def test_recorder_reports_a_collision():
    env = HighwayRecorder(make("merge-v0"))
    info, rewards, speeds, terminated = run_episode(env, lambda e: IDLE, 0)
    assert terminated and info["crashed"]
    assert info["highway"] == {
        "collided": True,
        "mean_speed": pytest.approx(np.mean(speeds)),
        "merged": False,
        "return": pytest.approx(sum(rewards)),
        "length": len(rewards),
    }
    assert info["is_success"] is False
    assert env.last == HighwayMetrics.from_dict(info["highway"])


def test_recorder_reports_a_merge():
    env = HighwayRecorder(make("merge-v0"))
    info, rewards, speeds, terminated = run_episode(env, idm_mobil, 0)
    assert terminated and not info["crashed"]
    assert env.unwrapped.vehicle.position[0] > 370  # past the merge: merge-v0's end
    assert info["highway"]["merged"] and info["is_success"]
    assert info["highway"]["length"] == len(rewards)
    assert info["highway"]["return"] == pytest.approx(sum(rewards))
    assert info["highway"]["mean_speed"] == pytest.approx(np.mean(speeds))


def test_an_episode_cut_short_has_not_merged():
    env = HighwayRecorder(gym.wrappers.TimeLimit(make("merge-v0"), max_episode_steps=3))
    info, rewards, _, terminated = run_episode(env, idm_mobil, 0)
    assert not terminated and len(rewards) == 3
    assert info["highway"]["collided"] is False and info["highway"]["merged"] is False


def test_recorder_resets_its_record_between_episodes():
    env = HighwayRecorder(make("merge-v0"))
    first = run_episode(env, lambda e: IDLE, 0)[0]["highway"]
    second = run_episode(env, lambda e: IDLE, 0)[0]["highway"]
    assert first == second


def test_features_at_the_start_of_merge_v0():
    env = make("merge-v0")
    env.reset(seed=0)
    features = driving_features(env)
    assert features.shape == (len(FEATURE_NAMES),) == (5,) and features.dtype == np.float32
    values = dict(zip(FEATURE_NAMES, features.tolist(), strict=True))
    # the ego starts at 30 m/s (the top of the 20-30 reward range) on the right lane
    assert values["speed"] == 1.0 and values["lane"] == 1.0
    assert values["crashed"] == 0.0 and values["on_merge_lane"] == 0.0
    assert 0.0 <= values["headway"] <= 1.0


def test_headway_by_hand():
    env = make("merge-v0")
    env.reset(seed=0)
    road, ego = env.unwrapped.road, env.unwrapped.vehicle
    road.vehicles = [ego]
    assert driving_features(env)[2] == 1.0  # no vehicle ahead
    lane = road.network.get_lane(ego.lane_index)
    s = lane.local_coordinates(ego.position)[0]
    other = type(ego)(road, lane.position(s + 25.0, 0.0), speed=20.0)
    road.vehicles.append(other)
    # bumper to bumper 25 - 5 = 20 m at 30 m/s: 2/3 s
    assert driving_features(env)[2] == pytest.approx((20.0 / 30.0) / HEADWAY_MAX, rel=1e-5)


def test_features_on_the_ramp_and_after_a_crash():
    env = make("merge-v0")
    env.reset(seed=0)
    ego = env.unwrapped.vehicle
    ramp = env.unwrapped.road.network.get_lane(("j", "k", 0))
    ego.position = ramp.position(50.0, 0.0)
    ego.on_state_update()
    features = dict(zip(FEATURE_NAMES, driving_features(env), strict=True))
    assert features["on_merge_lane"] == 1.0 and features["lane"] == 0.0

    env.reset(seed=0)
    while not env.step(IDLE)[2]:
        pass
    features = driving_features(env)
    assert features[FEATURE_NAMES.index("crashed")] == 1.0
    assert np.all((features >= 0) & (features <= 1))


def test_features_stay_in_range_along_expert_episodes():
    env = make("highway-fast-v0")
    env.reset(seed=0)
    for _ in range(10):
        features = driving_features(env)
        assert np.all((features >= 0) & (features <= 1)), features
        env.step(idm_mobil(env))


def test_summarize_highway_by_hand():
    episodes = [
        HighwayMetrics(collided=True, mean_speed=20.0, merged=False, episode_return=2.0, length=4),
        {"collided": False, "mean_speed": 24.0, "merged": True, "return": 10.0, "length": 16},
    ]
    summary = summarize_highway(episodes)
    assert summary.to_dict() == {
        "n_episodes": 2,
        "collision_rate": 0.5,
        "mean_speed": 22.0,
        "merge_rate": 0.5,
        "mean_return": 6.0,
        "mean_length": 10.0,
    }
    with pytest.raises(UserError, match="no episodes"):
        summarize_highway([])
    with pytest.raises(UserError, match="missing 'merged'"):
        summarize_highway([{"collided": False, "mean_speed": 1.0, "return": 0.0, "length": 1}])


def test_scripted_name_resolves_and_collects_whole_episodes():
    venv = make_vec("merge-v0", 2, vectorization_mode="sync")
    expert = resolve_expert(
        "scripted:idm-mobil", venv.single_observation_space, venv.single_action_space
    )
    assert isinstance(expert, SimulatorExpert)
    trajs = collect(expert, venv, n_episodes=4, seed=0)
    again = collect(expert, venv, n_episodes=4, seed=0)
    venv.close()
    assert len(trajs) == 4
    for traj in trajs:
        assert traj.terminated and not traj.truncated  # whole episodes, each past the merge
        assert len(traj.obs) == len(traj.actions) + 1 and traj.obs.shape[1:] == (5, 5)
        assert 12 <= len(traj.actions) <= 17  # 340 m at 20-30 m/s, one decision a second
    for a, b in zip(trajs, again, strict=True):
        np.testing.assert_array_equal(a.actions, b.actions)


def test_drive_highway_and_evaluate_report_merges():
    expert = resolve_expert("scripted:idm-mobil", *spaces("merge-v0"))
    metrics = drive_highway(expert, "merge-v0", episodes=2, n_envs=2, seed=5)
    assert [m.merged for m in metrics] == [True, True]
    venv = make_vec("merge-v0", 2, vectorization_mode="sync", wrappers=[HighwayRecorder])
    result = evaluate(expert, venv, 2, seed=5)
    venv.close()
    assert result.success_rate == 1.0  # the recorder's is_success
    assert list(result.returns) == pytest.approx([m.episode_return for m in metrics])


def spaces(env_id):
    env = make(env_id)
    out = env.observation_space, env.action_space
    env.close()
    return out


def test_non_highway_env_is_a_clear_error():
    env = gym.make("CartPole-v1")
    env.reset(seed=0)
    for call in (idm_mobil, driving_features, HighwayRecorder):
        with pytest.raises(UserError, match="CartPoleEnv is not a highway-env env"):
            call(env)


def test_other_action_types_are_a_clear_error():
    # speed changes only: DiscreteMetaAction without its lane changes
    env = make("merge-v0", config={"action": {"type": "DiscreteMetaAction", "lateral": False}})
    env.reset(seed=0)
    with pytest.raises(UserError, match="DiscreteMetaAction"):
        idm_mobil(env)


def test_config_is_checked():
    with pytest.raises(UserError, match="speed"):
        IDMMobil(speed=0.0)
    with pytest.raises(UserError, match="politeness"):
        IDMMobil(politeness=2.0)
    with pytest.raises(UserError, match="emergency_braking"):
        IDMMobil(emergency_braking=-1.0)
    with pytest.raises(UserError, match="lookahead"):
        IDMMobil(lookahead=-1)
    with pytest.raises(UserError, match="slower_below < 0 < faster_above"):
        IDMMobil(faster_above=0.0)


def test_importing_apprentice_does_not_import_highway_env_and_make_does():
    code = (
        "import sys, apprentice, apprentice.experts, apprentice.envs.highway\n"
        "assert 'highway_env' not in sys.modules\n"
        "from apprentice.envs import make\n"
        "make('merge-v0')\n"
        "assert 'highway_env' in sys.modules\n"
    )
    subprocess.run([sys.executable, "-W", "ignore", "-c", code], check=True)


def test_expert_drives_an_env_that_renders():
    # the simulated check copies the env without its viewer
    env = make("merge-v0", render_mode="rgb_array")
    env.reset(seed=0)
    assert env.render().shape == (150, 600, 3)
    assert env.action_space.contains(int(idm_mobil(env)))
