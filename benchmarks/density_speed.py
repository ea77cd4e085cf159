"""The density reward's kernel density against scikit-learn's, on the sizes a run scores.

A run of ``apprentice train density`` scores every rollout of its learner: PPO's default
rollout is 32 env copies x 32 steps = 1,024 transitions, against every demonstrated step (11
CartPole episodes: 5,500 points of 6 numbers, state and one-hot action). This times one such
call both ways, checks that they agree, and prints the ratio. scikit-learn is not a dependency
of apprentice; install it to run this (``pip install scikit-learn``).

    python benchmarks/density_speed.py
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import torch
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


def main() -> None:
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    print(f"one thread; the best of {REPEATS} calls; bandwidth 0.5 on standardised inputs")
    print(
        f"{'points':>7} {'dims':>5} {'queries':>8} {'sklearn ms':>11} {'ours ms':>8} {'ratio':>6} {'max |diff|':>11}"
    )
    for n, d, q in ((5_500, 6, 1_024), (11_000, 10, 1_024), (50_000, 17, 1_024)):
        points, queries = rng.normal(size=(n, d)), rng.normal(size=(q, d)) * 1.2
        model = KernelDensity(kernel="gaussian", bandwidth=0.5).fit(points)
        p_t, q_t = torch.from_numpy(points), torch.from_numpy(queries)
        theirs = model.score_samples(queries)
        ours = log_density(p_t, q_t, 0.5).numpy()
        t_sk = best_of(model.score_samples, queries, repeats=5)
        t_ours = best_of(log_density, p_t, q_t, 0.5)
        diff = float(np.abs(ours - theirs).max())
        print(
            f"{n:>7} {d:>5} {q:>8} {t_sk * 1e3:>11.1f} {t_ours * 1e3:>8.1f} "
            f"{t_sk / t_ours:>5.1f}x {diff:>11.1e}"
        )


if __name__ == "__main__":
    main()
