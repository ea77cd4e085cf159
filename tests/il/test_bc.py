"""Behaviour cloning: the loss by hand, learning on CartPole, images, continuous and multi-discrete actions."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces

from apprentice.data import Dataset, Trajectory, collect
from apprentice.errors import UserError
from apprentice.eval import References, evaluate
from apprentice.experts import scripted_expert
from apprentice.il import BC, BCConfig, bc_loss
from apprentice.nn import Policy, load_policy
from apprentice.nn.torch_policy import TorchPolicy

LINEAR = {"network": "mlp", "hidden_sizes": [], "activation": "tanh"}


def _linear_policy(obs_space: gym.Space, act_space: gym.Space, w: list, b: list) -> TorchPolicy:
    policy = TorchPolicy(obs_space, act_space, architecture=LINEAR)
    with torch.no_grad():
        policy.module.net[0].weight.copy_(torch.tensor(w))
        policy.module.net[0].bias.copy_(torch.tensor(b))
    return policy


def test_nll_loss_equals_hand_computed_value() -> None:
    policy = _linear_policy(
        spaces.Box(-1, 1, (2,)), spaces.Discrete(2), [[1.0, 0.0], [0.0, -1.0]], [0.0, 0.5]
    )
    x = torch.tensor([[1.0, 2.0], [0.0, -1.0]])
    actions = torch.tensor([0, 1])
    # logits: row 0 = [1, -1.5], row 1 = [0, 1.5]
    lp0 = 1.0 - math.log(math.exp(1.0) + math.exp(-1.5))
    lp1 = 1.5 - math.log(math.exp(0.0) + math.exp(1.5))
    nll = -(lp0 + lp1) / 2

    def entropy(a: float, b: float) -> float:
        z = math.exp(a) + math.exp(b)
        p, q = math.exp(a) / z, math.exp(b) / z
        return -(p * math.log(p) + q * math.log(q))

    ent = (entropy(1.0, -1.5) + entropy(0.0, 1.5)) / 2
    l2 = 1.0 + 1.0 + 0.25
    total, data = bc_loss(policy, x, actions, loss="nll", ent_weight=0.1, l2_weight=0.01)
    assert data.item() == pytest.approx(nll, rel=1e-6)
    assert total.item() == pytest.approx(nll - 0.1 * ent + 0.01 * l2, rel=1e-6)


def test_mse_loss_equals_hand_computed_value() -> None:
    policy = _linear_policy(
        spaces.Box(-1, 1, (2,)), spaces.Box(-2, 2, (2,)), [[1.0, 0.0], [1.0, 1.0]], [0.0, -1.0]
    )
    x = torch.tensor([[1.0, 2.0], [0.5, 0.5]])
    actions = torch.tensor([[0.0, 2.0], [1.0, 0.0]])
    # means: row 0 = [1, 2], row 1 = [0.5, 0]; squared errors 1, 0, 0.25, 0
    _, data = bc_loss(policy, x, actions, loss="mse")
    assert data.item() == pytest.approx(1.25 / 4, rel=1e-6)


def _cartpole_demos(n: int, seed: int = 0) -> Dataset:
    env = gym.make_vec("CartPole-v1", num_envs=4)
    trajs = collect(scripted_expert("cartpole"), env, n_episodes=n, seed=seed, deterministic=True)
    return Dataset.from_trajectories(trajs, env=env, expert="scripted:cartpole")


def test_bc_from_ten_cartpole_trajectories_reaches_expert_level(ppo_cartpole: Policy) -> None:
    env = gym.make_vec("CartPole-v1", num_envs=8)
    trajs = collect(ppo_cartpole, env, n_episodes=10, seed=0, deterministic=True)
    demos = Dataset.from_trajectories(trajs, env=env, expert="ppo")
    assert demos.n_steps >= 4900  # the PPO expert's episodes last (nearly) 500 steps
    bc = BC(env.single_observation_space, env.single_action_space, seed=0)
    report = bc.fit(demos, progress=False)
    result = evaluate(
        bc.policy, env, 20, seed=1, deterministic=True, references=References(22.0, 500.0)
    )
    assert result.normalized is not None and result.normalized >= 0.9
    assert report.n_train + report.n_val == demos.n_steps
    assert report.n_val == round(0.2 * demos.n_steps)
    # the weights kept are those of the best validation epoch
    assert report.val_loss == min(v for _, v in report.history if v is not None)


def test_same_seed_same_policy_and_save_load_identical(tmp_path) -> None:
    demos = _cartpole_demos(2)
    space = (demos.metadata.observation_space, demos.metadata.action_space)
    cfg = BCConfig(epochs=5)
    a, b = BC(*space, cfg, seed=3), BC(*space, cfg, seed=3)
    ra, rb = a.fit(demos, progress=False), b.fit(demos, progress=False)
    assert ra.history == rb.history
    for name, t in a.policy.tensors().items():
        assert torch.equal(t, b.policy.tensors()[name]), name
    obs = demos.transitions().obs[:200]
    a.policy.save(tmp_path / "p")
    loaded = load_policy(tmp_path / "p")
    assert np.array_equal(
        loaded.act(obs, deterministic=True), a.policy.act(obs, deterministic=True)
    )


def test_early_stopping_stops_and_restores_the_best_epoch() -> None:
    demos = _cartpole_demos(1)
    space = (demos.metadata.observation_space, demos.metadata.action_space)
    report = BC(*space, BCConfig(epochs=500, patience=3, learning_rate=0.05), seed=0).fit(
        demos, progress=False
    )
    assert report.stopped_early
    assert report.epochs == report.best_epoch + 3
    assert report.val_loss == report.history[report.best_epoch - 1][1]


def _linear_controller_data(n_traj: int, seed: int) -> tuple[Dataset, np.ndarray]:
    rng = np.random.default_rng(seed)
    k = np.array([[0.5, -1.0, 0.25], [-0.75, 0.2, 0.6]], dtype=np.float32)
    trajs = []
    for _ in range(n_traj):
        obs = rng.uniform(-1, 1, (21, 3)).astype(np.float32)
        trajs.append(Trajectory(obs=obs, actions=obs[:-1] @ k.T, terminated=True))
    data = Dataset.from_trajectories(
        trajs,
        observation_space=spaces.Box(-1, 1, (3,), np.float32),
        action_space=spaces.Box(-3, 3, (2,), np.float32),
    )
    return data, k


@pytest.mark.parametrize("loss", ["mse", "nll"])
def test_continuous_bc_learns_a_linear_controller(loss: str) -> None:
    data, k = _linear_controller_data(50, seed=0)
    meta = data.metadata
    cfg = BCConfig(loss=loss, activation="relu", epochs=300, patience=30)
    bc = BC(meta.observation_space, meta.action_space, cfg, seed=0)
    bc.fit(data, progress=False)
    test = np.random.default_rng(1).uniform(-0.9, 0.9, (500, 3)).astype(np.float32)
    err = np.abs(bc.policy.act(test, deterministic=True) - test @ k.T)
    assert err.mean() < 0.05 and err.max() < 0.3
    std = torch.exp(bc.policy.module.log_std).detach().numpy()
    assert np.all(std < 0.2)  # fitted to the residuals (mse) or learned (nll), not left at 1


def test_multidiscrete_bc_learns_each_dimension() -> None:
    rng = np.random.default_rng(0)
    space = spaces.MultiDiscrete([3, 2], start=[-1, 0])
    trajs = []
    for _ in range(40):
        obs = rng.uniform(-1, 1, (11, 2)).astype(np.float32)
        acts = np.stack([np.sign(obs[:-1, 0]), (obs[:-1, 1] > 0)], -1).astype(np.int64)
        trajs.append(Trajectory(obs=obs, actions=acts, terminated=True))
    obs_space = spaces.Box(-1, 1, (2,), np.float32)
    data = Dataset.from_trajectories(trajs, observation_space=obs_space, action_space=space)
    bc = BC(obs_space, space, BCConfig(epochs=100), seed=0)
    bc.fit(data, progress=False)
    test = rng.uniform(-1, 1, (400, 2)).astype(np.float32)
    test = test[np.all(np.abs(test) > 0.1, axis=1)]  # away from the decision boundaries
    want = np.stack([np.sign(test[:, 0]), test[:, 1] > 0], -1).astype(np.int64)
    got = bc.policy.act(test, deterministic=True)
    assert got.shape == want.shape and (got == want).mean() > 0.97


def _image_data(n: int, seed: int) -> Dataset:
    """40x80 RGB frames; the label is the side (left/right) of a bright vertical bar."""
    rng = np.random.default_rng(seed)
    trajs = []
    for _ in range(n):
        frames = rng.integers(0, 60, (9, 40, 80, 3), dtype=np.uint8)
        cols = rng.integers(0, 72, 9)
        for f, c in zip(frames, cols, strict=True):
            f[:, c : c + 8] = 230
        labels = (cols[:-1] >= 36).astype(np.int64)
        trajs.append(Trajectory(obs=frames, actions=labels, terminated=True))
    return Dataset.from_trajectories(
        trajs,
        observation_space=spaces.Box(0, 255, (40, 80, 3), np.uint8),
        action_space=spaces.Discrete(2),
    )


def test_small_cnn_learns_a_synthetic_image_task_and_reloads(tmp_path) -> None:
    data, test = _image_data(40, seed=0), _image_data(10, seed=1)
    meta = data.metadata
    calls = []

    def augment(x: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        calls.append(tuple(x.shape))
        return x + 0.01 * torch.randn(x.shape, generator=generator)

    bc = BC(
        meta.observation_space, meta.action_space, BCConfig(network="small-cnn", epochs=15), seed=0
    )
    report = bc.fit(data, augment=augment, progress=False)
    assert bc.policy.architecture == {"network": "small-cnn"}
    assert any(isinstance(m, torch.nn.BatchNorm2d) for m in bc.policy.module.modules())
    assert calls and all(c[1:] == (3, 40, 80) for c in calls)  # channel-first, training only
    assert len(calls) == report.gradient_steps
    obs, labels = test.transitions().obs, test.transitions().actions
    assert (bc.policy.act(obs, deterministic=True) == labels).mean() >= 0.95
    bc.policy.save(tmp_path / "cnn")
    loaded = load_policy(tmp_path / "cnn")
    assert np.array_equal(
        loaded.act(obs, deterministic=True), bc.policy.act(obs, deterministic=True)
    )
    assert np.array_equal(
        loaded.act(obs[:1], deterministic=True), bc.policy.act(obs[:1], deterministic=True)
    )


def test_without_validation_every_epoch_runs_and_the_last_is_kept() -> None:
    demos = _cartpole_demos(1)
    space = (demos.metadata.observation_space, demos.metadata.action_space)
    report = BC(*space, BCConfig(epochs=7, val_fraction=0.0), seed=0).fit(demos, progress=False)
    assert (report.epochs, report.best_epoch, report.n_val, report.val_loss) == (7, 7, 0, None)
    assert report.n_train == demos.n_steps and not report.stopped_early


def test_an_interrupted_fit_leaves_the_policy_acting_with_running_statistics() -> None:
    data = _image_data(4, seed=0)
    bc = BC(
        data.metadata.observation_space, data.metadata.action_space, BCConfig(network="small-cnn")
    )

    def interrupt(x: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        assert bc.policy.module.training  # batch norm learns while fitting...
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        bc.fit(data, augment=interrupt, progress=False)
    assert not bc.policy.module.training  # ...and acts with its running statistics after


@pytest.mark.parametrize(
    ("kwargs", "words"),
    [
        ({"loss": "l1"}, "BCConfig.loss"),
        ({"val_fraction": 1.0}, "val_fraction"),
        ({"batch_size": 0}, "batch_size"),
        ({"loss": "mse", "ent_weight": 0.1}, "ent_weight"),
        ({"hidden_sizes": ()}, "hidden_sizes"),
    ],
)
def test_bad_config_is_a_user_error_naming_the_field(kwargs: dict, words: str) -> None:
    with pytest.raises(UserError, match=words):
        BCConfig(**kwargs)


def test_mismatches_are_user_errors() -> None:
    demos = _cartpole_demos(1)
    obs_space, act_space = demos.metadata.observation_space, demos.metadata.action_space
    with pytest.raises(UserError, match="mse"):
        BC(obs_space, act_space, BCConfig(loss="mse"))
    with pytest.raises(UserError, match="small-cnn"):
        BC(obs_space, act_space, BCConfig(network="small-cnn"))
    images = _image_data(1, seed=0).metadata
    with pytest.raises(UserError, match="network 'mlp' reads vectors"):
        BC(images.observation_space, images.action_space, BCConfig(network="mlp"))
    other = BC(spaces.Box(-1, 1, (3,), np.float32), act_space)
    with pytest.raises(UserError, match="dataset holds"):
        other.fit(demos, progress=False)
    tiny = Dataset.from_trajectories(
        [Trajectory(obs=np.zeros((2, 4), np.float32), actions=np.zeros(1, np.int64))],
        observation_space=obs_space,
        action_space=act_space,
    )
    with pytest.raises(UserError, match="val_fraction=0"):
        BC(obs_space, act_space).fit(tiny, progress=False)
