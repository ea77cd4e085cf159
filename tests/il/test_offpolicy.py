"""DAC, SQIL and IQ-Learn: their losses and labels by hand, learning, save/load and exact resume."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from apprentice.data import Dataset, collect
from apprentice.errors import UserError
from apprentice.eval import evaluate
from apprentice.experts import scripted_expert
from apprentice.il import DAC, SQIL, DACConfig, IQLearn, IQLearnConfig, SQILConfig, iq_loss
from apprentice.il.offpolicy import absorbing_value, soft_value
from apprentice.nn import RandomPolicy, load_policy
from apprentice.rewards import load_reward
from apprentice.rl import DQN, SAC, TD3, DQNConfig, SACConfig
from apprentice.rl.replay import MixedReplay, ReplayBuffer
from learner_checks import assert_same_actions, assert_same_state, stop_once
from toy_envs import HomingEnv, HomingExpert


def _demos(env_id: str = "CartPole-v1", n: int = 1, expert: str = "cartpole") -> Dataset:
    env = gym.make_vec(env_id, num_envs=1)
    trajs = collect(scripted_expert(expert), env, n_episodes=n, seed=0, deterministic=True)
    return Dataset.from_trajectories(trajs, env=env)


def _dqn(seed: int = 0, **kw: object) -> DQN:
    cfg = dict(
        n_envs=1,
        learning_starts=64,
        train_freq=16,
        gradient_steps=8,
        batch_size=32,
        hidden_sizes=(32, 32),
        buffer_size=512,
    )
    return DQN(DQNConfig(**{**cfg, **kw}), seed=seed)  # type: ignore[arg-type]


# -- the pieces, by hand ---------------------------------------------------------------------
def test_iq_loss_matches_a_hand_computation() -> None:
    q = torch.tensor([1.0, 2.0, 0.5, -1.0])
    v = torch.tensor([1.5, 2.5, 1.0, 0.0])
    next_v = torch.tensor([1.0, 0.0, 2.0, 1.0])
    terminated = torch.tensor([False, True, False, False])
    expert = torch.tensor([True, True, False, False])
    gamma, chi2 = 0.9, 0.5
    y = [0.9, 0.0, 1.8, 0.9]
    r = [1.0 - 0.9, 2.0, 0.5 - 1.8, -1.0 - 0.9]
    want = -(r[0] + r[1]) / 2 + np.mean([1.5 - 0.9, 2.5, 1.0 - 1.8, -0.9])
    want += np.mean(np.square(r)) / (4 * chi2)
    loss, parts = iq_loss(q, v, next_v, terminated, expert, gamma, chi2, "value")
    assert float(loss) == pytest.approx(want, rel=1e-6)
    assert parts["iq_expert_reward"] == pytest.approx((r[0] + r[1]) / 2, rel=1e-6)
    assert y[1] == 0.0  # the terminal row does not bootstrap
    # "v0": the value term is (1 - gamma) times the demonstrated states' mean value
    want_v0 = -(r[0] + r[1]) / 2 + (1 - gamma) * (1.5 + 2.5) / 2
    want_v0 += np.mean(np.square(r)) / (4 * chi2)
    loss, _ = iq_loss(q, v, next_v, terminated, expert, gamma, chi2, "v0")
    assert float(loss) == pytest.approx(want_v0, rel=1e-6)


@pytest.mark.parametrize("form", ["value", "v0"])
@pytest.mark.parametrize("ends", [(False, True, False, True), (False, False, False, True)])
def test_iq_loss_with_absorbing_states_takes_the_minimising_value(
    form: str, ends: tuple[bool, ...]
) -> None:
    """Terminated rows bootstrap from V_abs, each followed by an absorbing row (weight
    1 / (1 - gamma)); V_abs is the loss's minimiser, found here as a parabola's vertex."""
    q = np.array([1.0, 2.0, 0.5, -1.0])
    v = np.array([1.5, 2.5, 1.0, 0.0])
    next_v = np.array([1.0, 0.0, 2.0, 1.0])
    terminated = np.array(ends)
    expert = np.array([True, True, False, False])
    gamma, chi2 = 0.9, 0.5

    def by_hand(v_abs: float) -> float:
        k = int(terminated.sum())  # one absorbing row after each terminated row
        qq = np.concatenate([q, [v_abs] * k])
        vv = np.concatenate([v, [v_abs] * k])
        yy = np.concatenate(
            [np.where(terminated, gamma * v_abs, gamma * next_v), [gamma * v_abs] * k]
        )
        ee = np.concatenate([expert, expert[terminated]])
        ww = np.concatenate([np.ones(4), [10.0] * k])
        r = qq - yy
        expert_term = -(ww * r)[ee].sum() / ww[ee].sum()
        if form == "v0":
            value_term = (1 - gamma) * (ww * vv)[ee].sum() / ww[ee].sum()
        else:
            value_term = (ww * (vv - yy)).sum() / ww.sum()
        return expert_term + value_term + (ww * r**2).sum() / ww.sum() / (4 * chi2)

    points = np.array([-3.0, 0.0, 3.0])
    a, b, _ = np.polyfit(points, [by_hand(x) for x in points], 2)
    vertex = -b / (2 * a)
    t = {k: torch.tensor(x) for k, x in dict(q=q, v=v, next_v=next_v).items()}
    t["q"].requires_grad_(True)
    got = absorbing_value(t["q"], torch.tensor(terminated), torch.tensor(expert), gamma, chi2, form)
    assert float(got) == pytest.approx(vertex, rel=1e-6)
    assert not got.requires_grad
    loss, _ = iq_loss(
        t["q"],
        t["v"],
        t["next_v"],
        torch.tensor(terminated),
        torch.tensor(expert),
        gamma,
        chi2,
        form,
        absorbing=True,
    )
    assert float(loss.detach()) == pytest.approx(by_hand(vertex), rel=1e-6)


def test_soft_value_is_temperature_times_logsumexp() -> None:
    q = torch.tensor([[1.0, 2.0], [0.0, 0.0]])
    want = 0.5 * np.log(np.exp(2.0) + np.exp(4.0)), 0.5 * np.log(2.0)
    np.testing.assert_allclose(soft_value(q, 0.5).numpy(), want, rtol=1e-6)


def test_mixed_replay_draws_its_share_of_demonstrations_and_labels_them() -> None:
    demos = _demos().transitions()
    buffer = ReplayBuffer(100, gym.spaces.Box(-np.inf, np.inf, (4,), np.float32))
    buffer.add(
        type(demos)(
            obs=np.full((10, 4), 7.0, np.float32),
            actions=np.zeros(10, np.int64),
            next_obs=np.full((10, 4), 7.0, np.float32),
            terminated=np.zeros(10, bool),
            truncated=np.zeros(10, bool),
            rewards=np.full(10, 5.0, np.float32),
        )
    )
    mb = MixedReplay(buffer, demos, 0.25, labels=(0.0, 1.0)).sample(64, torch.Generator())
    assert mb["expert"].sum() == 16 and mb["expert"][:16].all()
    assert np.all(mb["obs"][~mb["expert"]] == 7.0)  # the rest are the learner's rows
    np.testing.assert_array_equal(mb["rewards"], mb["expert"].astype(np.float32))  # SQIL's 1 / 0
    relabelled = MixedReplay(buffer, demos, 0.5).sample(
        8, torch.Generator(), lambda o, a, n, t: np.full(len(o), 3.0, np.float32)
    )
    np.testing.assert_array_equal(relabelled["rewards"], 3.0)


def test_sqil_trains_dqn_on_one_and_zero_labels() -> None:
    run = SQIL(_demos(), learner=_dqn())
    run.setup("CartPole-v1")
    run.learner.collect()
    seen: list[dict[str, np.ndarray]] = []
    td = DQN.td_objective
    run.learner.objective = lambda lrn, mb: (seen.append(mb), td(lrn, mb))[1]  # type: ignore[attr-defined]
    run.learner.env_steps = 10_000  # past learning_starts
    run.learner.update(None)  # type: ignore[arg-type]
    assert seen and all(
        np.array_equal(mb["rewards"], mb["expert"].astype(np.float32)) for mb in seen
    )
    assert all(mb["expert"].mean() == 0.5 for mb in seen)


@pytest.mark.parametrize("form", ["positive", "logit"])
def test_dac_rewards_are_the_current_logits_minus_the_absorbing_states(form: str) -> None:
    demos = _demos()
    run = DAC(demos, DACConfig(disc_ratio=1.0, reward=form), learner=_dqn())
    run.setup("CartPole-v1")
    batch = run.learner.collect(run.adversary.score)
    adv = run.adversary
    with torch.no_grad():
        z = adv.network(batch.obs, batch.actions)
    # -log(1 - sigmoid(z)) = softplus(z); log D - log(1 - D) = z
    by_hand = torch.nn.functional.softplus if form == "positive" else (lambda x: x)
    np.testing.assert_allclose(
        run.adversary.score(batch.obs, batch.actions, batch.next_obs, batch.terminated),
        (by_hand(z) - by_hand(adv.z_abs.detach())).numpy(),
        rtol=1e-5,
    )
    before = run.adversary.score(batch.obs, batch.actions, batch.next_obs, batch.terminated)
    run.after_update(run.learner, {})  # the discriminator trains on the replay
    assert run.disc_steps == run.learner.env_steps  # disc_ratio 1
    mb = run.learner.replay.sample(16, torch.Generator().manual_seed(0), run.adversary.score)
    again = run.learner.replay.sample(16, torch.Generator().manual_seed(0))
    np.testing.assert_allclose(
        mb["rewards"],
        run.adversary.score(again["obs"], again["actions"], again["next_obs"], again["terminated"]),
    )
    assert not np.allclose(
        before, run.adversary.score(batch.obs, batch.actions, batch.next_obs, batch.terminated)
    )


@pytest.mark.parametrize(
    ("make", "words"),
    [
        (lambda: IQLearnConfig(generator="td3"), "IQLearnConfig.generator"),
        (lambda: IQLearnConfig(value_loss="v1"), "IQLearnConfig.value_loss"),
        (lambda: SQILConfig(demo_fraction=1.5), "demo_fraction"),
        (lambda: DACConfig(reward="wgan"), "DACConfig.reward"),
        (lambda: IQLearnConfig(chi2=0), "chi2"),
    ],
)
def test_bad_config_is_a_user_error_naming_the_field(make, words: str) -> None:
    with pytest.raises(UserError, match=words):
        make()


def test_a_learner_the_algorithm_cannot_run_on_is_refused() -> None:
    with pytest.raises(UserError, match="runs on dqn, sac"):
        IQLearn(_demos(), learner=TD3(seed=0))


# -- learning, saving, resuming ----------------------------------------------------------------
ALGOS = {"sqil": SQIL, "iq-learn": IQLearn, "dac": DAC}


def _homing(continuous: bool = False) -> gym.vector.SyncVectorEnv:
    return gym.vector.SyncVectorEnv([lambda: HomingEnv(continuous) for _ in range(4)])


def _homing_demos(continuous: bool = False) -> Dataset:
    env = _homing(continuous)
    trajs = collect(HomingExpert(continuous), env, n_episodes=16, seed=0)
    return Dataset.from_trajectories(trajs, env=env)


def _normalized(policy, continuous: bool = False) -> float:
    env = _homing(continuous)
    r = evaluate(policy, env, 40, seed=100, deterministic=True).mean_return
    rnd = RandomPolicy(env.single_observation_space, env.single_action_space)
    rnd.seed(0)
    r_rnd = evaluate(rnd, env, 40, seed=100).mean_return
    r_exp = evaluate(HomingExpert(continuous), env, 40, seed=100).mean_return
    return (r - r_rnd) / (r_exp - r_rnd)


def _small(continuous: bool, seed: int = 0):
    """A learner small enough to learn the homing task in seconds (soft target updates)."""
    if continuous:
        cfg = SACConfig(n_envs=4, learning_starts=200, hidden_sizes=(32, 32), batch_size=64)
        return SAC(cfg, seed=seed)
    return _dqn(
        seed,
        n_envs=4,
        learning_starts=200,
        train_freq=8,
        gradient_steps=16,
        batch_size=64,
        buffer_size=10_000,
        exploration_fraction=0.3,
        learning_rate=5e-4,
        tau=0.01,
        target_update_interval=1,
    )


@pytest.mark.parametrize(
    ("algo", "continuous", "steps"),
    [
        ("sqil", False, 5000),
        ("iq-learn", False, 8000),
        ("dac", False, 5000),
    ],
)
def test_learns_the_homing_task_from_a_few_demonstrations(
    algo: str, continuous: bool, steps: int
) -> None:
    run = ALGOS[algo](_homing_demos(continuous), learner=_small(continuous), seed=0)
    passes = lambda p: _normalized(p, continuous) >= 0.9  # noqa: E731
    policy = run.learn(
        _homing(continuous), steps, callback=stop_once(passes, steps), progress=False
    )
    assert passes(policy)
    if algo == "iq-learn" and not continuous:  # its reward prefers stepping towards the origin
        reward = run.learned_reward()
        x, done = np.array([[1.0], [-1.0]], np.float32), np.zeros(2, bool)
        toward, away = np.array([0, 2]), np.array([2, 0])
        assert np.all(reward(x, toward, x, done) > reward(x, away, x, done))


@pytest.mark.parametrize(
    ("algo", "continuous"),
    [("sqil", False), ("iq-learn", False), ("dac", False), ("iq-learn", True), ("dac", True)],
)
def test_save_load_and_resume_continue_exactly(algo: str, continuous: bool, tmp_path) -> None:
    """Discrete actions on DQN, Box actions on SAC (IQ-Learn's soft value there is SAC's)."""
    demos = _homing_demos(continuous)
    # a short fit of IQ-Learn's exported reward: what is checked is that it saves and loads
    config = IQLearnConfig(reward_steps=100) if algo == "iq-learn" else None
    run = ALGOS[algo](demos, config, learner=_small(continuous, seed=3), seed=3)
    run.learn(_homing(continuous), 300, progress=False)
    run.save(tmp_path / "ckpt")
    run.learn(_homing(continuous), 300, progress=False)
    loaded = ALGOS[algo].load(tmp_path / "ckpt", demos, config, seed=3)
    loaded.learn(_homing(continuous), 300, progress=False)
    assert_same_state(run.learner, loaded.learner, optimizer_key="optimizer")
    if algo == "dac":
        for k, v in run.adversary.module.state_dict().items():
            assert torch.equal(v, loaded.adversary.module.state_dict()[k]), k
        assert run.disc_steps == loaded.disc_steps
    policy = run.learner.policy
    assert_same_actions(policy, load_policy(policy.save(tmp_path / "policy")))
    reward = run.learned_reward()
    if algo == "sqil":
        assert reward is None  # SQIL's labels are constants, not a reward of the task
        return
    saved = load_reward(reward.save(tmp_path / "reward"))
    assert saved.source == algo
    t = demos.transitions()
    np.testing.assert_allclose(
        saved(t.obs, t.actions, t.next_obs, t.terminated),
        reward(t.obs, t.actions, t.next_obs, t.terminated),
        rtol=1e-6,
    )
