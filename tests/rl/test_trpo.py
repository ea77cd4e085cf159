import math

import pytest
import torch
from torch import nn

from apprentice.envs import make_vec
from apprentice.errors import UserError
from apprentice.eval import evaluate
from apprentice.nn.heads import CategoricalHead, GaussianHead
from apprentice.rl.learner import load_learner
from apprentice.rl.trpo import (
    TRPO,
    TRPOConfig,
    conjugate_gradient,
    surrogate,
    trust_region_step,
)
from learner_checks import assert_same_actions, assert_same_state, learn_until, learner_state

# -- exact tests ------------------------------------------------------------------------------


def test_conjugate_gradient_solves_a_hand_system():
    # [[4, 1], [1, 3]] x = [1, 2]  ->  x = [1/11, 7/11]
    m = torch.tensor([[4.0, 1.0], [1.0, 3.0]], dtype=torch.float64)
    b = torch.tensor([1.0, 2.0], dtype=torch.float64)
    x = conjugate_gradient(lambda v: m @ v, b, iters=2)
    torch.testing.assert_close(x, torch.tensor([1 / 11, 7 / 11], dtype=torch.float64))


def test_conjugate_gradient_matches_linalg_solve():
    gen = torch.Generator().manual_seed(0)
    q = torch.randn(6, 6, generator=gen, dtype=torch.float64)
    m = q @ q.T + 0.5 * torch.eye(6, dtype=torch.float64)
    b = torch.randn(6, generator=gen, dtype=torch.float64)
    x = conjugate_gradient(lambda v: m @ v, b, iters=6)
    torch.testing.assert_close(x, torch.linalg.solve(m, b))

    def never(v):
        raise AssertionError("a zero right-hand side needs no product")

    assert torch.equal(conjugate_gradient(never, torch.zeros(6), iters=6), torch.zeros(6))


def test_surrogate_hand_values():
    logp = torch.log(torch.tensor([0.5, 0.2]))
    old = torch.log(torch.tensor([0.25, 0.4]))
    adv = torch.tensor([1.0, -2.0])
    # ratios 2 and 0.5: (2 * 1 + 0.5 * -2) / 2 = 0.5
    torch.testing.assert_close(surrogate(logp, old, adv), torch.tensor(0.5))


STEP = {"cg_iters": 10, "line_search_steps": 10, "line_search_shrink": 0.8}


def test_trust_region_step_lands_on_the_kl_bound_of_a_quadratic_problem():
    """Gaussian means with a fixed std: the KL is exactly quadratic, so the full step fits."""
    head = GaussianHead(3)
    sigma = torch.tensor([0.5, 1.0, 2.0])
    mu0 = torch.tensor([0.1, -0.2, 0.3])
    mu = nn.Parameter(mu0.clone())
    g = torch.tensor([1.0, -1.0, 0.5])
    old = torch.cat([mu0, sigma.log()])[None]

    def kl():
        return head.kl(old, torch.cat([mu, sigma.log()])[None]).mean()

    step = trust_region_step([mu], lambda: g @ mu, kl, max_kl=0.01, cg_damping=0.0, **STEP)
    # F = diag(1 / sigma^2): s = sigma^2 g, beta = sqrt(2 delta / g^T sigma^2 g)
    s = sigma**2 * g
    expected = mu0 + math.sqrt(2 * 0.01 / float(g @ s)) * s
    torch.testing.assert_close(mu.detach(), expected)
    assert step.step_fraction == 1.0
    assert step.kl == pytest.approx(0.01, rel=1e-4)
    assert step.objective == pytest.approx(float(g @ expected), rel=1e-6)


def test_trust_region_step_keeps_a_policy_within_the_kl_bound():
    gen = torch.Generator().manual_seed(0)
    head = CategoricalHead([4], scalar=True)
    obs = torch.randn(32, 3, generator=gen)
    actions = torch.randint(0, 4, (32,), generator=gen)
    adv = torch.randn(32, generator=gen)
    torch.manual_seed(0)
    net = nn.Linear(3, 4)
    with torch.no_grad():
        old = net(obs)
        old_logp = head.log_prob(old, actions)
    before = float(surrogate(old_logp, old_logp, adv))

    def objective():
        return surrogate(head.log_prob(net(obs), actions), old_logp, adv)

    def kl():
        return head.kl(old, net(obs)).mean()

    with torch.no_grad():
        start = [p.clone() for p in net.parameters()]
    for max_kl in (0.001, 0.05):
        with torch.no_grad():  # from the same start for each bound
            for p, p0 in zip(net.parameters(), start, strict=True):
                p.copy_(p0)
        step = trust_region_step(
            list(net.parameters()), objective, kl, max_kl=max_kl, cg_damping=0.1, **STEP
        )
        with torch.no_grad():
            true_kl, after = float(kl()), float(objective())
        assert 0 < step.step_fraction <= 1
        assert 0 < true_kl <= max_kl and true_kl == pytest.approx(step.kl)
        assert after > before and after == pytest.approx(step.objective)


def test_trust_region_step_restores_the_parameters_when_no_step_improves():
    theta0 = torch.tensor([0.3, -0.7])
    theta = nn.Parameter(theta0.clone())
    g = torch.tensor([1.0, 2.0])

    def objective():  # improves along g only for tiny steps: every tried step loses
        return g @ theta - 1e6 * (theta - theta0).pow(2).sum()

    def kl():
        return 0.5 * (theta - theta0).pow(2).sum()

    step = trust_region_step(
        [theta],
        objective,
        kl,
        max_kl=0.01,
        cg_iters=5,
        cg_damping=0.0,
        line_search_steps=3,
        line_search_shrink=0.5,
    )
    assert torch.equal(theta.detach(), theta0)
    assert step.step_fraction == 0.0 and step.kl == 0.0


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("max_kl", 0.0),
        ("cg_iters", 0),
        ("cg_damping", -0.1),
        ("line_search_steps", 0),
        ("line_search_shrink", 1.0),
        ("n_critic_updates", 0),
        ("critic_batch_size", 0),
        ("vf_coef", 0.5),
    ],
)
def test_bad_config_values_name_the_field(field, value):
    with pytest.raises(UserError, match=field):
        TRPOConfig(**{field: value})


# -- learning ---------------------------------------------------------------------------------


def mean_return(policy, env_id):
    env = make_vec(env_id, 4)
    return evaluate(policy, env, n_episodes=20, deterministic=True, seed=1).mean_return


def test_learns_cartpole():
    torch.set_num_threads(1)
    learner = TRPO(TRPOConfig(), seed=0)
    passes = lambda p: mean_return(p, "CartPole-v1") >= 475  # noqa: E731
    assert passes(learn_until(learner, "CartPole-v1", 60_000, passes))


PENDULUM = TRPOConfig(
    n_steps=256,
    gamma=0.9,
    gae_lambda=0.95,
    max_kl=0.02,
    normalize_obs=True,
    normalize_reward=True,
)


def test_learns_pendulum():
    """A random policy scores about -1200 and a good swing-up about -150."""
    torch.set_num_threads(1)
    learner = TRPO(PENDULUM, seed=0)
    passes = lambda p: mean_return(p, "Pendulum-v1") >= -300  # noqa: E731
    assert passes(learn_until(learner, "Pendulum-v1", 50_000, passes))


# -- conformance: determinism, save/load, resume ------------------------------------------------

SHORT = {
    "CartPole-v1": TRPOConfig(n_envs=4, n_steps=32, n_critic_updates=2),
    "Pendulum-v1": TRPOConfig(
        n_envs=2, n_steps=64, n_critic_updates=2, normalize_obs=True, normalize_reward=True
    ),
}


@pytest.mark.parametrize("env_id", SHORT)
def test_same_seed_same_parameters(env_id):
    runs = [TRPO(SHORT[env_id], seed=3) for _ in range(2)]
    for learner in runs:
        learner.learn(env_id, 256, progress=False)
    assert_same_state(*runs)
    other = TRPO(SHORT[env_id], seed=4)
    other.learn(env_id, 256, progress=False)
    assert not torch.equal(
        learner_state(other)["policy.net.0.weight"], learner_state(runs[0])["policy.net.0.weight"]
    )


@pytest.mark.parametrize("env_id", SHORT)
def test_save_load_gives_identical_actions(tmp_path, env_id):
    learner = TRPO(SHORT[env_id], seed=0)
    learner.learn(env_id, 256, progress=False)
    loaded = load_learner(learner.save(tmp_path / "ckpt"))
    assert isinstance(loaded, TRPO) and loaded.config == learner.config
    assert_same_actions(learner.policy, loaded.policy)


@pytest.mark.parametrize("env_id", SHORT)
def test_resume_equals_uninterrupted(tmp_path, env_id):
    learner = TRPO(SHORT[env_id], seed=1)
    learner.learn(env_id, 256, progress=False)
    path = learner.save(tmp_path / "ckpt")
    learner.learn(env_id, 256, progress=False)
    loaded = load_learner(path)
    loaded.learn(env_id, 256, progress=False)
    assert loaded.env_steps == learner.env_steps
    assert_same_state(learner, loaded)
