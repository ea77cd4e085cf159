"""The density reward's kernel density against scikit-learn's, on the sizes a run scores.

A run of ``apprentice train density`` scores every rollout of its learner: PPO's default
rollout is 32 env copies x 32 steps = 1,024 transitions, against every demonstrated step (11
CartPole episodes: 5,500 points of 6 numbers, state and one-hot action). This times one such
call both ways, prints the ratio, and each one's largest distance from the exact log-density
(SciPy's logsumexp over every point, float64). scikit-learn's tree estimate drifts from it where
the density is low. scikit-learn is not a dependency of apprentice; install it to run this
(``pip install scikit-learn``).

    python benchmarks/density_speed.py
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import torch
from scipy.special import logsumexp
from sklearn.neighbors import KernelDensity

from apprentice.rewards.density import log_density

REPEATS = 20


def best_of(fn: Callable[..., object], *args: object, repeats: int = REPEATS) -> float:
    """The fastest of ``repeats`` calls of ``fn(*args)``, in seconds."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn(*args)
        times.append(time.perf_counter() - start)
    return min(times)


def exact(points: np.ndarray, queries: np.ndarray, bandwidth: float) -> np.ndarray:
    """The Gaussian KDE's log-density by brute force, query by query."""
    n, d = points.shape
    norm = np.log(n) + 0.5 * d * np.log(2 * np.pi * bandwidth**2)
    return np.array(
        [logsumexp(-((points - q) ** 2).sum(1) / (2 * bandwidth**2)) - norm for q in queries]
    )


def main() -> None:
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    print(f"one thread; the best of {REPEATS} calls; bandwidth 0.5 on standardised inputs")
    print(
        f"{'points':>7} {'dims':>5} {'queries':>8} {'sklearn ms':>11} {'ours ms':>8} "
        f"{'ratio':>6} {'sklearn err':>12} {'ours err':>9}"
    )
    for n, d, q in ((5_500, 6, 1_024), (11_000, 10, 1_024), (50_000, 17, 1_024)):
        points, queries = rng.normal(size=(n, d)), rng.normal(size=(q, d)) * 1.2
        model = KernelDensity(kernel="gaussian", bandwidth=0.5).fit(points)
        p_t, q_t = torch.from_numpy(points), torch.from_numpy(queries)
        theirs = model.score_samples(queries)
        ours = log_density(p_t, q_t, 0.5).numpy()
        t_sk = best_of(model.score_samples, queries, repeats=5)
        t_ours = best_of(log_density, p_t, q_t, 0.5)
        truth = exact(points, queries, 0.5)
        err_sk, err_ours = (float(np.abs(x - truth).max()) for x in (theirs, ours))
        print(
            f"{n:>7} {d:>5} {q:>8} {t_sk * 1e3:>11.1f} {t_ours * 1e3:>8.1f} "
            f"{t_sk / t_ours:>5.1f}x {err_sk:>12.1e} {err_ours:>9.1e}"
        )


if __name__ == "__main__":
    main()
