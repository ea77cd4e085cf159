"""Checks shared by the learners' tests: a learner's whole state, compared tensor by tensor."""

import numpy as np
import torch


def learner_state(learner):
    """Every tensor of a learner: policy weights and statistics, critics, optimizers, generators."""
    out = {f"policy.{k}": v for k, v in learner.policy.tensors().items()}
    out.update(learner.state_tensors())
    return out


def assert_same_state(a, b, *, optimizer_key=None):
    """Two learners hold identical state (and, given ``optimizer_key``, it covers that optimizer)."""
    sa, sb = learner_state(a), learner_state(b)
    assert sa.keys() == sb.keys()
    if optimizer_key is not None:
        assert any(k.startswith(optimizer_key) for k in sa)
    different = [k for k in sa if not torch.equal(sa[k], sb[k])]
    assert not different, different
    assert a.env_steps == b.env_steps and a.n_updates == b.n_updates


def assert_same_actions(a, b, n=64):
    """Two policies pick the same most likely actions on ``n`` sampled observations."""
    space = a.observation_space
    space.seed(0)
    obs = np.stack([space.sample() for _ in range(n)])
    np.testing.assert_array_equal(a.act(obs, deterministic=True), b.act(obs, deterministic=True))


def stop_once(passes, steps, checks=8):
    """A learner callback that ends training at the first of ``checks`` checks, evenly spaced
    over ``steps`` env steps, at which ``passes(policy)`` holds.

    A learning test asserts ``passes(policy)`` afterwards, so it proves what it proved with the
    whole budget (the learner reaches the bar within ``steps``) without training past the point
    where that is proven.
    """
    every = max(1, steps // checks)
    due = [every]

    def check(learner, _):
        if learner.env_steps < due[0]:
            return None
        due[0] = learner.env_steps + every
        return False if passes(learner.policy) else None

    return check


def learn_until(learner, env, steps, passes, checks=8, **kwargs):
    """``learner.learn(env, steps)``, ended early by :func:`stop_once`; the policy."""
    check = stop_once(passes, steps, checks)
    return learner.learn(env, steps, callback=check, progress=False, **kwargs)
