"""Gymnasium's MuJoCo tasks (the ``mujoco`` extra, in ``test``): experts train, save and resume on them."""

import numpy as np
import pytest

from apprentice.envs import make_vec
from apprentice.envs.vector import fastest_vectorization, raw_steps_per_second
from apprentice.errors import Note
from apprentice.rl import SAC, TD3, SACConfig, TD3Config, load_learner
from apprentice.runs.expert import ExpertArgs, choose_preset, train_expert
from learner_checks import assert_same_state

SMALL = {"learning_starts": 64, "batch_size": 32, "hidden_sizes": (32, 32), "buffer_size": 1000}


def test_sac_and_td3_step_hopper_and_resume_exactly(tmp_path):
    for cls, config in ((SAC, SACConfig), (TD3, TD3Config)):
        learner = cls(config(**SMALL), seed=1)
        learner.learn("Hopper-v5", 160, progress=False)
        assert learner.gradient_steps == 160 - 64
        learner.save(tmp_path / cls.__name__)
        learner.learn("Hopper-v5", 80, progress=False)
        loaded = load_learner(tmp_path / cls.__name__)
        loaded.learn("Hopper-v5", 80, progress=False)
        assert_same_state(learner, loaded)
        obs = np.zeros((2, 11), np.float32)
        assert learner.policy.act(obs, deterministic=True).shape == (2, 3)


def test_mujoco_presets_and_expert_train(tmp_path):
    preset = choose_preset("Hopper-v5", None, "auto")
    assert (preset.name, preset.steps) == ("Hopper-v5/crossq", 100_000)
    preset = choose_preset("Hopper-v5", "td3", "auto")
    assert (preset.name, preset.steps) == ("Hopper-v5/td3", 300_000)
    assert preset.settings["hidden_sizes"] == [400, 300]
    args = ExpertArgs(
        env="HalfCheetah-v5", steps=200, eval_episodes=1, overrides=("hidden_sizes=16",)
    )
    with pytest.warns(Note, match=r"preset: HalfCheetah-v5/td3 \(200 steps\) from rl-zoo"):
        result = train_expert(args, tmp_path / "cheetah", progress=False)
    assert result.algo == "td3" and result.env_steps == 200
    assert result.figures["preset"] == "HalfCheetah-v5/td3"
    assert result.eval.episodes == 1 and np.isfinite(result.eval.mean_return)


def test_vectorization_is_measured_for_a_simulator_bound_task():
    assert raw_steps_per_second("Hopper-v5", 0.05) > 100
    choice = fastest_vectorization("Hopper-v5", 2)
    if choice.measured:  # more than one core: both modes were timed, the faster taken
        assert choice.mode == max(choice.measured, key=choice.measured.get)
    env = make_vec("Walker2d-v5", 2, vectorization_mode="async")
    try:
        obs, _ = env.reset(seed=0)
        assert obs.shape == (2, 17)
    finally:
        env.close()
