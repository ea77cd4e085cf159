import numpy as np
import pytest

from apprentice.errors import UserError
from apprentice.eval.driving import (
    DrivingMetrics,
    driving_metrics,
    lap_length,
    project,
    summarize_driving,
)

# A 10 x 10 square loop, counter-clockwise: 40 long.
SQUARE = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]])


def along(distances):
    """Points on the square's centre line at the given arc lengths."""
    out = []
    for d in np.asarray(distances, dtype=float) % 40.0:
        side, u = divmod(d, 10.0)
        corner, nxt = SQUARE[int(side)], SQUARE[(int(side) + 1) % 4]
        out.append(corner + (nxt - corner) * u / 10.0)
    return np.array(out)


def test_projection_by_hand():
    s, d = project(np.array([[3.0, -2.0], [10.0, 4.0], [1.0, 9.0], [12.0, 12.0]]), SQUARE)
    assert s.tolist() == pytest.approx([3.0, 14.0, 29.0, 20.0])
    assert d.tolist() == pytest.approx([2.0, 0.0, 1.0, np.hypot(2, 2)])
    assert lap_length(SQUARE) == 40.0
    closed = np.vstack([SQUARE, SQUARE[:1]])  # a loop that repeats its first point
    assert lap_length(closed) == 40.0


def test_one_lap_on_the_centre_line():
    pos = along(np.arange(0.0, 40.0, 0.5))
    m = driving_metrics(pos, np.ones(len(pos), bool), SQUARE, dt=0.1)
    assert m.distance == pytest.approx(39.5)
    assert m.lateral_deviation == pytest.approx(0.0, abs=1e-12)
    assert m.infractions == 0.0
    assert m.survival_time == pytest.approx(7.9)  # 80 positions: the start and 79 steps


def test_two_laps_count_twice_and_an_offset_is_the_lateral_deviation():
    pos = along(np.arange(0.0, 80.0, 1.0))
    m = driving_metrics(pos, np.ones(80, bool), SQUARE, dt=1.0)
    assert m.distance == pytest.approx(79.0)
    shifted = along(np.arange(1.0, 9.0, 0.5)) + np.array([0.0, 0.5])  # bottom side, 0.5 inside
    m = driving_metrics(shifted, np.ones(len(shifted), bool), SQUARE, dt=1.0)
    assert m.lateral_deviation == pytest.approx(0.5)
    assert m.distance == pytest.approx(7.5)


def test_a_car_that_circles_gains_no_distance():
    t = np.linspace(0, 20 * np.pi, 400)  # ten turns of a circle of radius 1 around (5, 1)
    pos = np.stack([5 + np.cos(t), 1 + np.sin(t)], axis=1)
    m = driving_metrics(pos, np.ones(len(pos), bool), SQUARE, dt=0.05)
    # at most the circle's extent along the track (2), however many turns
    assert m.distance <= 2.0 + 1e-9
    assert m.survival_time == pytest.approx(19.95)


def test_reversing_and_driving_back_over_covered_ground_count_nothing():
    back = along(np.arange(20.0, 10.0, -0.5))
    assert driving_metrics(back, np.ones(len(back), bool), SQUARE, dt=1.0).distance == 0.0
    there_and_back = along(np.concatenate([np.arange(0, 5.5, 0.5), np.arange(5, -0.5, -0.5)]))
    flags = np.ones(len(there_and_back), bool)
    assert driving_metrics(there_and_back, flags, SQUARE, dt=1.0).distance == pytest.approx(5.0)
    again = along(
        np.concatenate([np.arange(0, 5.5, 0.5), np.arange(5, 0, -0.5), np.arange(0, 8.5, 0.5)])
    )
    assert driving_metrics(
        again, np.ones(len(again), bool), SQUARE, dt=1.0
    ).distance == pytest.approx(8.0)


def test_ground_gained_off_the_road_is_not_counted_and_is_an_infraction():
    pos = along(np.arange(0.0, 11.0, 1.0))  # 0..10
    road = np.ones(11, bool)
    road[3:6] = False  # steps 3, 4, 5 off the road
    m = driving_metrics(pos, road, SQUARE, dt=0.5)
    # counted: 0->1, 1->2, 2->3 is a step into the grass (not counted), 3..6 off, 6->7..9->10
    assert m.distance == pytest.approx(6.0)
    assert m.infractions == pytest.approx(1.5)


def test_summary_is_the_median_of_five_episodes():
    runs = [DrivingMetrics(float(i), 10.0 * i, 0.1 * i, float(5 - i)) for i in range(5)]
    med = summarize_driving(runs)
    assert med.to_dict() == pytest.approx(
        {"survival_time": 2.0, "distance": 20.0, "lateral_deviation": 0.2, "infractions": 3.0}
    )


def test_errors():
    with pytest.raises(UserError, match="centerline"):
        project(np.zeros((1, 2)), np.zeros((2, 2)))
    with pytest.raises(UserError, match="coincide"):
        project(np.zeros((1, 2)), np.array([[0, 0], [0, 0], [1, 1]]))
    with pytest.raises(UserError, match=r"T \+ 1 >= 1"):
        driving_metrics(np.zeros((0, 2)), np.ones(0, bool), SQUARE, dt=1.0)
    with pytest.raises(UserError, match="flags"):
        driving_metrics(np.zeros((3, 2)), np.ones(2, bool), SQUARE, dt=1.0)
    with pytest.raises(UserError, match="dt"):
        driving_metrics(np.zeros((3, 2)), np.ones(3, bool), SQUARE, dt=0.0)
    with pytest.raises(UserError, match="no episodes"):
        summarize_driving([])


# --- driving a real CarRacing track: drive(), the paths plot, the GIF -------------------------


def test_drive_measures_each_episode_on_held_out_tracks_and_draws_them(tmp_path):
    import gymnasium as gym

    import apprentice  # noqa: F401  (registers the envs)
    from apprentice.envs.driving import EVAL_TRACKS
    from apprentice.eval.driving import drive, render_episode
    from apprentice.eval.plots import driven_paths
    from apprentice.experts import resolve_expert

    env = gym.make("apprentice/LaneFollowing-v0")
    expert = resolve_expert("scripted:pure-pursuit", env.observation_space, env.action_space)
    episodes = drive(expert, "apprentice/LaneFollowing-v0", 2, seed=0, tracks="eval", seconds=2.0)
    assert len(episodes) == 2
    for ep in episodes:
        assert EVAL_TRACKS[0] <= ep.track_seed < EVAL_TRACKS[0] + EVAL_TRACKS[1]
        assert ep.path.shape == (101, 2)  # the start and 100 steps
        assert ep.metrics.survival_time == pytest.approx(2.0)
        assert ep.metrics.infractions == 0.0 and ep.metrics.distance > 5.0
        assert ep.track.shape[1] == 2 and len(ep.track) > 100
    assert episodes[0].track_seed != episodes[1].track_seed
    again = drive(expert, "apprentice/LaneFollowing-v0", 2, seed=0, tracks="eval", seconds=2.0)
    assert [e.metrics for e in again] == [e.metrics for e in episodes]  # same seed, same drive
    png = driven_paths(episodes, tmp_path / "paths.png", title="expert")
    assert png.stat().st_size > 10_000
    gif = tmp_path / "episode.gif"
    metrics = render_episode(
        expert, "apprentice/LaneFollowing-v0", gif, seed=0, tracks="eval", seconds=0.5
    )
    from PIL import Image

    with Image.open(gif) as image:
        assert image.n_frames == 13 and image.size == (600, 400)  # every 2nd of 25 steps
    assert metrics is not None and metrics.survival_time == pytest.approx(0.5)
    with pytest.raises(UserError, match="GIF"):
        render_episode(expert, "apprentice/LaneFollowing-v0", tmp_path / "x.mp4")
    with pytest.raises(UserError, match="no episodes"):
        driven_paths([], tmp_path / "none.png")
