import itertools
import math

import pytest
import torch
from torch.distributions import Categorical, Normal, kl_divergence

from apprentice.nn.heads import CategoricalHead, GaussianHead

NVEC = [3, 2, 4]


def logits(n_rows, n_cols, seed):
    return torch.randn(n_rows, n_cols, generator=torch.Generator().manual_seed(seed)) * 2


def split(params, nvec=NVEC):
    return [Categorical(logits=c) for c in torch.split(params, nvec, -1)]


# -- categorical ------------------------------------------------------------------------------
def test_discrete_log_prob_entropy_kl_match_torch():
    head = CategoricalHead([5], scalar=True)
    p, q = logits(16, 5, 0), logits(16, 5, 1)
    actions = torch.arange(16) % 5
    ref_p, ref_q = Categorical(logits=p), Categorical(logits=q)
    torch.testing.assert_close(head.log_prob(p, actions), ref_p.log_prob(actions))
    torch.testing.assert_close(head.entropy(p), ref_p.entropy())
    torch.testing.assert_close(head.kl(p, q), kl_divergence(ref_p, ref_q))
    torch.testing.assert_close(head.kl(p, p), torch.zeros(16), atol=1e-6, rtol=0)


def test_multidiscrete_log_prob_entropy_kl_are_sums_over_dimensions():
    head = CategoricalHead(NVEC, scalar=False)
    p, q = logits(12, sum(NVEC), 2), logits(12, sum(NVEC), 3)
    actions = torch.stack([torch.arange(12) % n for n in NVEC], -1)
    ref_p, ref_q = split(p), split(q)
    expected = sum(d.log_prob(actions[:, i]) for i, d in enumerate(ref_p))
    torch.testing.assert_close(head.log_prob(p, actions), expected)
    torch.testing.assert_close(head.entropy(p), sum(d.entropy() for d in ref_p))
    kl = sum(kl_divergence(a, b) for a, b in zip(ref_p, ref_q, strict=True))
    torch.testing.assert_close(head.kl(p, q), kl)


def test_multidiscrete_probabilities_sum_to_one_over_the_product_grid():
    head = CategoricalHead(NVEC, scalar=False)
    grid = torch.tensor(list(itertools.product(*(range(n) for n in NVEC))))
    assert len(grid) == 3 * 2 * 4
    for seed in range(3):
        params = logits(1, sum(NVEC), seed).expand(len(grid), -1)
        total = head.log_prob(params, grid).exp().sum()
        assert total.item() == pytest.approx(1.0, abs=1e-5)


def test_categorical_sample_frequencies_approach_probabilities():
    n = 40_000
    head = CategoricalHead([4], scalar=True)
    params = torch.tensor([[0.0, 1.0, -1.0, 2.0]]).expand(n, -1)
    actions = head.sample(params, torch.Generator().manual_seed(0))
    assert actions.shape == (n,) and actions.dtype == torch.int64
    freq = torch.bincount(actions, minlength=4).double() / n
    torch.testing.assert_close(freq, torch.softmax(params[0].double(), -1), atol=0.01, rtol=0)
    # a near-zero probability is (almost) never drawn
    tiny = torch.tensor([[0.0, -40.0, 0.0]]).expand(n, -1)
    assert (CategoricalHead([3], scalar=True).sample(tiny, None) == 1).sum() == 0


def test_multidiscrete_sample_marginals_approach_probabilities():
    n = 40_000
    head = CategoricalHead(NVEC, scalar=False)
    row = logits(1, sum(NVEC), 4)
    actions = head.sample(row.expand(n, -1), torch.Generator().manual_seed(1))
    assert actions.shape == (n, len(NVEC))
    for i, (chunk, k) in enumerate(zip(torch.split(row[0], NVEC), NVEC, strict=True)):
        freq = torch.bincount(actions[:, i], minlength=k).double() / n
        torch.testing.assert_close(freq, torch.softmax(chunk.double(), -1), atol=0.01, rtol=0)


def test_categorical_sampling_is_seeded_and_mode_is_argmax():
    head = CategoricalHead(NVEC, scalar=False)
    params = logits(64, sum(NVEC), 5)
    a = head.sample(params, torch.Generator().manual_seed(3))
    b = head.sample(params, torch.Generator().manual_seed(3))
    assert torch.equal(a, b)
    expected = torch.stack([c.argmax(-1) for c in torch.split(params, NVEC, -1)], -1)
    assert torch.equal(head.mode(params), expected)
    scalar = CategoricalHead([5], scalar=True)
    p = logits(8, 5, 6)
    assert torch.equal(scalar.mode(p), p.argmax(-1))


# -- Gaussian ---------------------------------------------------------------------------------
def gaussian_params(n, dim, seed):
    g = torch.Generator().manual_seed(seed)
    return torch.cat([torch.randn(n, dim, generator=g), torch.randn(n, dim, generator=g) * 0.5], -1)


def test_gaussian_log_prob_entropy_kl_match_torch():
    dim = 3
    head = GaussianHead(dim)
    assert head.n_params == 6
    p, q = gaussian_params(10, dim, 0), gaussian_params(10, dim, 1)
    actions = torch.randn(10, dim, generator=torch.Generator().manual_seed(2))
    ref_p = Normal(p[:, :dim], p[:, dim:].exp())
    ref_q = Normal(q[:, :dim], q[:, dim:].exp())
    torch.testing.assert_close(head.log_prob(p, actions), ref_p.log_prob(actions).sum(-1))
    torch.testing.assert_close(head.entropy(p), ref_p.entropy().sum(-1))
    torch.testing.assert_close(head.kl(p, q), kl_divergence(ref_p, ref_q).sum(-1))
    torch.testing.assert_close(head.kl(p, p), torch.zeros(10), atol=1e-6, rtol=0)


def test_gaussian_log_prob_accepts_flat_or_shaped_actions_and_mode_is_mean():
    head = GaussianHead(4)
    p = gaussian_params(5, 4, 3)
    a = torch.randn(5, 2, 2)
    torch.testing.assert_close(head.log_prob(p, a), head.log_prob(p, a.reshape(5, 4)))
    assert torch.equal(head.mode(p), p[:, :4])


def test_gaussian_samples_have_the_right_mean_and_std():
    n = 40_000
    head = GaussianHead(2)
    row = torch.tensor([[1.0, -2.0, math.log(0.5), math.log(3.0)]])
    x = head.sample(row.expand(n, -1), torch.Generator().manual_seed(0))
    assert x.shape == (n, 2)
    torch.testing.assert_close(x.mean(0), torch.tensor([1.0, -2.0]), atol=0.05, rtol=0)
    torch.testing.assert_close(x.std(0), torch.tensor([0.5, 3.0]), atol=0.0, rtol=0.02)
    again = head.sample(row.expand(n, -1), torch.Generator().manual_seed(0))
    assert torch.equal(x, again)


def test_log_prob_gradients_flow_to_the_parameters():
    for head, params, actions in (
        (CategoricalHead(NVEC, scalar=False), logits(4, 9, 0), torch.zeros(4, 3, dtype=torch.long)),
        (GaussianHead(2), gaussian_params(4, 2, 0), torch.zeros(4, 2)),
    ):
        params = params.clone().requires_grad_(True)
        (head.log_prob(params, actions).sum() + head.entropy(params).sum()).backward()
        assert params.grad is not None and torch.isfinite(params.grad).all()
        assert params.grad.abs().sum() > 0
