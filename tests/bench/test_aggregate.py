"""Aggregates against hand-computed values on fixed tables."""

from __future__ import annotations

import runpy
from pathlib import Path

import numpy as np
import pytest

from apprentice.bench import aggregate

ROOT = Path(__file__).resolve().parents[2]


def records(table: dict[tuple[str, str], list[float]]) -> list[dict]:
    out = []
    for (learner, task), values in table.items():
        for seed, v in enumerate(values):
            key = f"{learner}-{task}-{seed}"
            cell = {"task": task, "learner": learner, "seed": seed, "lib": "apprentice"}
            out.append({"key": key, "status": "ok", "cell": cell, "result": {"score": v}})
    return out


def test_matrices_are_runs_by_tasks_and_keep_the_latest_ok_record() -> None:
    recs = records({("a", "t1"): [1, 2, 3], ("a", "t2"): [4, 5]})
    recs.append({"key": "a-t1-0", "status": "failed", "cell": recs[0]["cell"], "error": "x"})
    done = aggregate.ok(recs)
    assert len(done) == 4  # a-t1-0's latest record failed
    m = aggregate.matrices(done, "score")["a"]
    assert m.shape == (2, 2)  # as many runs per task as the task with the fewest
    np.testing.assert_array_equal(m, [[2, 4], [3, 5]])


def test_iqm_is_the_mean_of_the_middle_half() -> None:
    scores = np.array([[0.0, 10.0], [1.0, 3.0], [2.0, 4.0], [100.0, -50.0]])  # 8 runs
    # sorted: -50, 0, 1, 2, 3, 4, 10, 100 -> the middle four: 1, 2, 3, 4
    assert aggregate.iqm(scores) == pytest.approx(2.5)


def test_the_bootstrap_is_stratified_and_matches_one_done_by_hand() -> None:
    # every run of a task scores the same: resampling runs within tasks changes nothing, so a
    # stratified interval collapses to the point (one that resampled across tasks would not)
    flat = np.tile(np.array([[0.1, 0.5, 0.9, 0.3]]), (5, 1))
    est = aggregate.iqm_estimates({"m": flat}, reps=500)["m"]
    assert est.point == pytest.approx(0.4) and est.low == pytest.approx(0.4)
    assert est.high == pytest.approx(0.4)
    assert (est.runs, est.tasks) == (5, 4)

    rng = np.random.default_rng(3)
    scores = rng.normal(size=(10, 3)) + np.array([0.0, 1.0, 2.0])
    est = aggregate.iqm_estimates({"m": scores}, reps=4000)["m"]
    assert est.point == pytest.approx(aggregate.iqm(scores))
    # the same stratified percentile bootstrap, written out
    draws = np.random.default_rng(0)
    boot = []
    for _ in range(4000):
        idx = draws.integers(0, 10, size=(10, 3))
        boot.append(aggregate.iqm(np.take_along_axis(scores, idx, axis=0)))
    low, high = np.percentile(boot, [2.5, 97.5])
    assert est.low == pytest.approx(low, abs=0.05)
    assert est.high == pytest.approx(high, abs=0.05)
    assert est.low < est.point < est.high
    # the same records, the same interval
    assert aggregate.iqm_estimates({"m": scores}, reps=4000)["m"] == est


def test_the_fast_statistics_equal_rliables() -> None:
    from rliable import metrics

    rng = np.random.default_rng(1)
    for shape in ((5, 3), (8, 2), (7, 1)):
        x = rng.integers(0, 4, size=shape).astype(float)  # ties, as scores near 1 have
        y = rng.integers(0, 4, size=(shape[0] + 1, shape[1])).astype(float)
        assert aggregate.iqm(x) == pytest.approx(float(metrics.aggregate_iqm(x)))
        assert aggregate.probability_of_improvement(x, y) == pytest.approx(
            float(metrics.probability_of_improvement(x, y))
        )


def test_probability_of_improvement_by_hand() -> None:
    x = np.array([[3.0, 1.0], [4.0, 1.0]])
    y = np.array([[1.0, 1.0], [2.0, 5.0]])
    # task 1: x's {3, 4} against y's {1, 2}: all four pairs favour x -> 1
    # task 2: x's {1, 1} against y's {1, 5}: two ties (1/2 each), two losses -> 0.25
    est = aggregate.improvement({"x": x, "y": y}, [("x", "y")], reps=200)[("x", "y")]
    assert est.point == pytest.approx((1.0 + 0.25) / 2)
    assert 0.0 <= est.low <= est.point <= est.high <= 1.0


def test_profiles_count_runs_above_each_tau() -> None:
    scores = {"m": np.array([[0.0, 0.5], [1.0, 0.75]])}
    taus = np.array([-0.1, 0.25, 0.6, 0.9, 1.0])
    dist, cis = aggregate.profiles(scores, taus, reps=100)
    np.testing.assert_allclose(dist["m"], [1.0, 0.75, 0.5, 0.25, 0.0])
    assert cis["m"].shape == (2, 5)


def test_the_batched_bootstrap_gives_rliables_intervals_to_the_last_digit() -> None:
    # rliable's own stratified bootstraps (benchmarks/bootstrap.py, one statistic per Python
    # call) on matrices with ties, with different numbers of runs, and with a single run
    reference = runpy.run_path(str(ROOT / "benchmarks" / "bootstrap.py"))["rliable_interval"]
    rng = np.random.default_rng(7)
    scores = {
        "x": rng.integers(0, 4, size=(5, 3)) / 3,
        "y": rng.integers(0, 4, size=(3, 3)) / 3,
        "z": rng.random((5, 3)),
        "one": rng.random((1, 3)),
    }
    taus = np.linspace(-0.1, 1.1, 13)
    for reps in (300, 2000):
        got = aggregate.iqm_estimates(scores, reps=reps, seed=3)
        for name, x in scores.items():
            point, bounds = reference(
                [x], lambda a: np.array([aggregate.iqm(a)]), reps=reps, seed=3
            )
            assert got[name] == aggregate.Estimate(point[0], *bounds[:, 0], *x.shape)
        pairs = [("x", "y"), ("x", "z"), ("y", "one")]
        got_pairs = aggregate.improvement(scores, pairs, reps=reps, seed=3)
        for a, b in pairs:
            point, bounds = reference(
                [scores[a], scores[b]],
                lambda s, t: np.array([aggregate.probability_of_improvement(s, t)]),
                reps=reps,
                seed=3,
            )
            runs = min(scores[a].shape[0], scores[b].shape[0])
            assert got_pairs[(a, b)] == aggregate.Estimate(point[0], *bounds[:, 0], runs, 3)
        dist, cis = aggregate.profiles({"y": scores["y"]}, taus, reps=reps, seed=3)
        point, bounds = reference(
            [scores["y"]], lambda a: (a.reshape(-1, 1) > taus).mean(axis=0), reps=reps, seed=3
        )
        np.testing.assert_array_equal(dist["y"], point)
        np.testing.assert_array_equal(cis["y"], bounds)
