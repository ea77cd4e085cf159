import gymnasium as gym
import pytest
import torch
from torch import nn
from torch.nn import functional

from apprentice.envs import make_vec
from apprentice.errors import UserError
from apprentice.eval import evaluate
from apprentice.rl.acktr import ACKTR, KFAC, ACKTRConfig, trust_region_lr
from apprentice.rl.learner import load_learner
from learner_checks import assert_same_actions, assert_same_state, learn_until, learner_state
from toy_envs import ImageEnv

DAMPING = 0.1

# -- exact tests ------------------------------------------------------------------------------


def feed(kfac, layer, x, g):
    """One K-FAC statistics step whose output gradients are exactly ``g``."""
    with kfac.capture():
        out = layer(x)
    kfac.update_stats((out * g).sum())


def damped_inverse(m):
    return torch.linalg.inv(m + DAMPING * torch.eye(len(m), dtype=m.dtype))


def test_linear_preconditioned_gradient_matches_hand_formula():
    gen = torch.Generator().manual_seed(0)
    layer = nn.Linear(3, 2).double()
    kfac = KFAC([layer], damping=DAMPING, stat_decay=0.0, update_every=1)
    x = torch.randn(5, 3, generator=gen, dtype=torch.float64)
    g = torch.randn(5, 2, generator=gen, dtype=torch.float64)
    feed(kfac, layer, x, g)

    a = torch.cat([x, torch.ones(5, 1, dtype=torch.float64)], 1)
    a_hand, g_hand = a.T @ a / 5, g.T @ g / 5
    torch.testing.assert_close(kfac.factors[0].A, a_hand)
    torch.testing.assert_close(kfac.factors[0].G, g_hand)

    grad_w = torch.randn(2, 3, generator=gen, dtype=torch.float64)
    grad_b = torch.randn(2, generator=gen, dtype=torch.float64)
    layer.weight.grad, layer.bias.grad = grad_w.clone(), grad_b.clone()
    curvature = kfac.precondition()
    grad = torch.cat([grad_w, grad_b[:, None]], 1)
    expected = damped_inverse(g_hand) @ grad @ damped_inverse(a_hand)
    torch.testing.assert_close(layer.weight.grad, expected[:, :3])
    torch.testing.assert_close(layer.bias.grad, expected[:, 3])
    assert curvature == pytest.approx(float((grad * expected).sum()))


def test_running_factors_and_refresh_interval():
    gen = torch.Generator().manual_seed(1)
    layer = nn.Linear(2, 2, bias=False).double()
    kfac = KFAC([layer], damping=DAMPING, stat_decay=0.75, update_every=2)
    xs = [torch.randn(4, 2, generator=gen, dtype=torch.float64) for _ in range(3)]
    gs = [torch.randn(4, 2, generator=gen, dtype=torch.float64) for _ in range(3)]
    a_hat = [x.T @ x / 4 for x in xs]
    g_hat = [g.T @ g / 4 for g in gs]

    def preconditioned(grad):
        layer.weight.grad = grad.clone()
        kfac.precondition()
        return layer.weight.grad

    grad = torch.randn(2, 2, generator=gen, dtype=torch.float64)
    feed(kfac, layer, xs[0], gs[0])  # starts at the first estimate; eigens refreshed (step 0)
    first = damped_inverse(g_hat[0]) @ grad @ damped_inverse(a_hat[0])
    torch.testing.assert_close(preconditioned(grad), first)

    feed(kfac, layer, xs[1], gs[1])  # step 1: factors move, the inverse does not
    a1, g1 = 0.75 * a_hat[0] + 0.25 * a_hat[1], 0.75 * g_hat[0] + 0.25 * g_hat[1]
    torch.testing.assert_close(kfac.factors[0].A, a1)
    torch.testing.assert_close(kfac.factors[0].G, g1)
    torch.testing.assert_close(preconditioned(grad), first)

    feed(kfac, layer, xs[2], gs[2])  # step 2: refreshed from the running factors
    a2, g2 = 0.75 * a1 + 0.25 * a_hat[2], 0.75 * g1 + 0.25 * g_hat[2]
    expected = damped_inverse(g2) @ grad @ damped_inverse(a2)
    torch.testing.assert_close(preconditioned(grad), expected)


def test_conv_factors_match_hand_patches():
    gen = torch.Generator().manual_seed(2)
    conv = nn.Conv2d(2, 3, kernel_size=2, stride=2, padding=1).double()
    kfac = KFAC([conv], damping=DAMPING, stat_decay=0.0, update_every=1)
    x = torch.randn(2, 2, 3, 3, generator=gen, dtype=torch.float64)
    out_shape = conv(x).shape
    assert out_shape == (2, 3, 2, 2)  # T = 4 positions
    g = torch.randn(out_shape, generator=gen, dtype=torch.float64)
    feed(kfac, conv, x, g)

    padded = functional.pad(x, (1, 1, 1, 1))
    a_sum = torch.zeros(9, 9, dtype=torch.float64)
    g_sum = torch.zeros(3, 3, dtype=torch.float64)
    for b in range(2):
        for i in range(2):
            for j in range(2):
                patch = padded[b, :, 2 * i : 2 * i + 2, 2 * j : 2 * j + 2].reshape(-1)
                a = torch.cat([patch, torch.ones(1, dtype=torch.float64)])
                a_sum += torch.outer(a, a)
                g_sum += torch.outer(g[b, :, i, j], g[b, :, i, j])
    a_hand = a_sum / (2 * 4)  # mean over images and positions
    g_hand = g_sum / 2  # sum over positions, mean over images
    f = kfac.factors[0]
    assert f.A.shape == (9, 9) and f.G.shape == (3, 3)
    torch.testing.assert_close(f.A, a_hand)
    torch.testing.assert_close(f.G, g_hand)

    grad_w = torch.randn(3, 2, 2, 2, generator=gen, dtype=torch.float64)
    grad_b = torch.randn(3, generator=gen, dtype=torch.float64)
    conv.weight.grad, conv.bias.grad = grad_w.clone(), grad_b.clone()
    kfac.precondition()
    grad = torch.cat([grad_w.reshape(3, 8), grad_b[:, None]], 1)
    expected = damped_inverse(g_hand) @ grad @ damped_inverse(a_hand)
    torch.testing.assert_close(conv.weight.grad, expected[:, :8].reshape(3, 2, 2, 2))
    torch.testing.assert_close(conv.bias.grad, expected[:, 8])


def test_other_parameters_keep_their_gradient_and_count_with_identity():
    layer = nn.Linear(2, 1)
    extra = nn.Parameter(torch.zeros(2))
    module = nn.Module()
    module.layer, module.extra = layer, extra
    kfac = KFAC([module], damping=DAMPING, stat_decay=0.0, update_every=1)
    assert kfac.other_params == [extra]
    extra.grad = torch.tensor([3.0, 4.0])
    # layer never captured: its gradient stays and counts with F = I too
    layer.weight.grad, layer.bias.grad = torch.tensor([[1.0, 0.0]]), torch.tensor([2.0])
    assert kfac.precondition() == pytest.approx(25.0 + 1.0 + 4.0)
    assert torch.equal(extra.grad, torch.tensor([3.0, 4.0]))


def test_trust_region_lr_hand_values():
    # sqrt(2 * 0.001 / 0.5) = 0.0632...
    assert trust_region_lr(0.25, 0.001, 0.5) == pytest.approx(0.063245553)
    assert trust_region_lr(0.25, 0.001, 1e-6) == 0.25  # a flat direction: the lr caps it
    assert trust_region_lr(0.25, 0.001, 0.0) == 0.25


def test_unsupported_conv_is_refused():
    with pytest.raises(UserError, match="groups=1"):
        KFAC([nn.Conv2d(2, 2, 3, groups=2)], damping=0.1, stat_decay=0.9, update_every=1)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("kl_clip", 0.0),
        ("kfac_damping", 0.0),
        ("kfac_update", 0),
        ("stat_decay", 1.0),
        ("momentum", 1.5),
        ("max_grad_norm", 0.5),
    ],
)
def test_bad_config_values_name_the_field(field, value):
    with pytest.raises(UserError, match=field):
        ACKTRConfig(**{field: value})


# -- learning ---------------------------------------------------------------------------------


def test_learns_cartpole():
    torch.set_num_threads(1)

    def score(policy):
        env = make_vec("CartPole-v1", 4)
        return evaluate(policy, env, n_episodes=20, deterministic=True, seed=1).mean_return

    learner = ACKTR(ACKTRConfig(), seed=0)
    policy = learn_until(learner, "CartPole-v1", 150_000, lambda p: score(p) >= 475)
    assert score(policy) >= 475


def image_env(n):
    return gym.vector.SyncVectorEnv([ImageEnv for _ in range(n)])


def test_learns_image_task_through_conv_layers():
    """Bright image -> action 1, dark -> 0; 6 steps an episode, so 6 is the optimum."""
    torch.set_num_threads(1)
    learner = ACKTR(ACKTRConfig(n_envs=8, n_steps=8), seed=0)
    policy = learner.learn(image_env(8), 1024, progress=False)
    assert any(isinstance(m, nn.Conv2d) for m in learner.kfacs["actor"].layers)
    result = evaluate(policy, image_env(4), n_episodes=20, deterministic=True, seed=1)
    assert result.mean_return == 6.0


# -- conformance: determinism, save/load, resume ------------------------------------------------

SHORT = {
    "CartPole-v1": ACKTRConfig(n_envs=4, n_steps=16, kfac_update=2),
    "Pendulum-v1": ACKTRConfig(
        n_envs=4, n_steps=16, kfac_update=2, normalize_obs=True, normalize_reward=True
    ),
}
STEPS = 192  # three updates: refreshes at the first and third


@pytest.mark.parametrize("env_id", SHORT)
def test_same_seed_same_parameters(env_id):
    runs = [ACKTR(SHORT[env_id], seed=3) for _ in range(2)]
    for learner in runs:
        learner.learn(env_id, STEPS, progress=False)
    assert_same_state(*runs)
    assert "kfac.actor.0.QA" in learner_state(runs[0]) and "kfac.critic.0.G" in learner_state(
        runs[0]
    )
    other = ACKTR(SHORT[env_id], seed=4)
    other.learn(env_id, STEPS, progress=False)
    assert not torch.equal(
        learner_state(other)["policy.net.0.weight"], learner_state(runs[0])["policy.net.0.weight"]
    )


@pytest.mark.parametrize("env_id", SHORT)
def test_save_load_gives_identical_actions(tmp_path, env_id):
    learner = ACKTR(SHORT[env_id], seed=0)
    learner.learn(env_id, STEPS, progress=False)
    loaded = load_learner(learner.save(tmp_path / "ckpt"))
    assert isinstance(loaded, ACKTR) and loaded.config == learner.config
    assert_same_actions(learner.policy, loaded.policy)


@pytest.mark.parametrize("env_id", SHORT)
def test_resume_equals_uninterrupted(tmp_path, env_id):
    learner = ACKTR(SHORT[env_id], seed=1)
    learner.learn(env_id, STEPS, progress=False)
    path = learner.save(tmp_path / "ckpt")
    learner.learn(env_id, STEPS, progress=False)
    loaded = load_learner(path)
    loaded.learn(env_id, STEPS, progress=False)
    assert loaded.env_steps == learner.env_steps
    assert_same_state(learner, loaded)
