"""The person at the keyboard as an expert (``KeyboardExpert``), with scripted answers."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from apprentice import load_dataset
from apprentice.data import Dataset, collect
from apprentice.errors import UserError
from apprentice.experts import resolve_expert, scripted_expert
from apprentice.experts.human import KeyboardExpert
from apprentice.il import BCConfig, DAggerConfig, dagger

CARTPOLE_OBS = spaces.Box(-np.inf, np.inf, (4,), np.float32)


class Person:
    """Answers prompts from a script (or always the same answer), recording prompts and lines."""

    def __init__(self, answers: Iterable[str] | None = None, *, always: str | None = None):
        self.answers = None if answers is None else list(answers)
        self.always = always
        self.prompts: list[str] = []
        self.shown: list[str] = []

    def ask(self, prompt: str) -> str:
        self.prompts.append(prompt)
        if self.answers is None:
            assert self.always is not None
            return self.always
        assert self.answers, f"asked more often than scripted: {prompt!r}"
        return self.answers.pop(0)

    def show(self, line: str) -> None:
        self.shown.append(line)

    def expert(self, obs_space: gym.Space, act_space: gym.Space) -> KeyboardExpert:
        return KeyboardExpert(obs_space, act_space, ask=self.ask, show=self.show)


def states(person: Person) -> list[str]:
    """The ``state N: ...`` lines shown (one per observation asked about)."""
    return [line for line in person.shown if line.startswith("state ")]


# --- answers -------------------------------------------------------------------------------


def test_discrete_answers_one_per_observation_in_order() -> None:
    person = Person(["1", "0"])
    expert = person.expert(CARTPOLE_OBS, spaces.Discrete(2))
    obs = np.array([[0.1, 0.2, 0.3, 0.4], [-1.5, 2.0, 0.0, 7.25]], dtype=np.float32)
    actions = expert.act(obs, deterministic=True)
    assert actions.shape == (2,)
    assert actions.dtype == np.int64
    assert actions.tolist() == [1, 0]
    assert len(person.prompts) == 2
    assert "0 to 1" in person.prompts[0]  # the prompt says what to answer
    # each observation is shown before its question, in order, numbered from 1
    assert states(person) == [
        "state 1: " + np.array2string(obs[0], precision=3, suppress_small=True),
        "state 2: " + np.array2string(obs[1], precision=3, suppress_small=True),
    ]
    assert "7.25" in person.shown[1]
    assert expert.asked == 2
    # the count goes on over calls
    person.answers = ["0"]
    assert expert.act(obs[:1]).tolist() == [0]
    assert states(person)[-1].startswith("state 3: ")
    assert expert.asked == 3


def test_discrete_answer_with_start() -> None:
    person = Person(["-1", "1"])
    expert = person.expert(CARTPOLE_OBS, spaces.Discrete(3, start=-1))
    assert expert.act(np.zeros((2, 4), np.float32)).tolist() == [-1, 1]
    assert "-1 to 1" in person.prompts[0]


@pytest.mark.parametrize("wrong", ["7", "x", "", "1 0", "0.5"])
def test_invalid_discrete_answer_is_explained_and_asked_again(wrong: str) -> None:
    person = Person([wrong, "1"])
    expert = person.expert(CARTPOLE_OBS, spaces.Discrete(2))
    actions = expert.act(np.zeros((1, 4), np.float32))
    assert actions.tolist() == [1]
    assert len(person.prompts) == 2  # asked again after the wrong answer
    assert person.prompts[0] == person.prompts[1]
    complaints = [line for line in person.shown if not line.startswith("state ")]
    assert len(complaints) == 1
    assert repr(wrong) in complaints[0]
    assert "try again" in complaints[0]
    assert "0 to 1" in complaints[0]
    assert len(states(person)) == 1  # the state is shown once, not per attempt
    assert expert.asked == 1  # one state labeled


def test_multidiscrete_answer() -> None:
    space = spaces.MultiDiscrete([3, 2], start=[-1, 0])
    person = Person(["5 0", "1 0"])  # 5 is outside -1..1: asked again
    expert = person.expert(CARTPOLE_OBS, space)
    actions = expert.act(np.zeros((1, 4), np.float32))
    assert actions.shape == (1, 2)
    assert actions.dtype == space.dtype
    assert actions.tolist() == [[1, 0]]
    assert space.contains(actions[0])
    assert "-1..1, 0..1" in person.prompts[0]
    assert len(person.prompts) == 2


def test_box_answer() -> None:
    space = spaces.Box(-1.0, 1.0, (2,), np.float32)
    person = Person(["0.5", "2 0", "0.5 -0.25"])  # too few numbers, then out of bounds
    expert = person.expert(CARTPOLE_OBS, space)
    actions = expert.act(np.zeros((1, 4), np.float32))
    assert actions.shape == (1, 2)
    assert actions.dtype == np.float32
    np.testing.assert_array_equal(actions, np.array([[0.5, -0.25]], np.float32))
    assert len(person.prompts) == 3
    assert "2 numbers" in person.prompts[0]


def test_box_answer_of_a_matrix_shape() -> None:
    space = spaces.Box(-1.0, 1.0, (2, 2), np.float32)
    person = Person(["0.1, 0.2, 0.3, 0.4"])  # commas are accepted as separators
    actions = person.expert(CARTPOLE_OBS, space).act(np.zeros((1, 4), np.float32))
    assert actions.shape == (1, 2, 2)
    np.testing.assert_allclose(actions[0], [[0.1, 0.2], [0.3, 0.4]])


@pytest.mark.parametrize("stop", ["q", "Q", "quit", " exit "])
def test_q_stops(stop: str) -> None:
    person = Person([stop])
    expert = person.expert(CARTPOLE_OBS, spaces.Discrete(2))
    with pytest.raises(KeyboardInterrupt):
        expert.act(np.zeros((2, 4), np.float32))
    assert len(person.prompts) == 1


def test_image_observations_are_refused() -> None:
    image = spaces.Box(0, 255, (64, 64, 3), np.uint8)
    with pytest.raises(UserError, match="image"):
        KeyboardExpert(image, spaces.Discrete(2), ask=Person(always="0").ask)


def test_unreadable_action_space_is_refused() -> None:
    with pytest.raises(UserError, match="MultiBinary"):
        KeyboardExpert(CARTPOLE_OBS, spaces.MultiBinary(2))


def test_resolve_expert_human() -> None:
    expert = resolve_expert("human", CARTPOLE_OBS, spaces.Discrete(2))
    assert isinstance(expert, KeyboardExpert)
    assert expert.observation_space == CARTPOLE_OBS
    assert expert.action_space == spaces.Discrete(2)
    with pytest.raises(UserError, match="image"):
        resolve_expert("human", spaces.Box(0, 255, (3, 64, 64), np.uint8), spaces.Discrete(2))


# --- DAgger with a person ------------------------------------------------------------------


@pytest.fixture(scope="module")
def one_demo() -> Dataset:
    env = gym.make("CartPole-v1")
    expert = scripted_expert("cartpole", env.observation_space, env.action_space)
    trajs = collect(expert, env, n_episodes=1, seed=0, deterministic=True)
    env.close()
    return Dataset.from_trajectories(trajs, env="CartPole-v1", expert="scripted:cartpole")


def run_dagger(
    env: str | gym.Env, demos: Dataset, person: Person, folder: Path, steps: int
) -> Callable[[], Dataset]:
    config = DAggerConfig(rounds=1, steps_per_round=steps, n_envs=1, bc=BCConfig(epochs=3))
    expert = person.expert(demos.metadata.observation_space, demos.metadata.action_space)
    result = dagger(env, demos, expert, config, seed=0, folder=folder, progress=False)
    assert len(result.rounds) == 2
    return lambda: load_dataset(folder / "round-001" / "data")


def test_dagger_stores_the_persons_answers_as_labels(one_demo: Dataset, tmp_path: Path) -> None:
    person = Person(always="1")
    labeled = run_dagger("CartPole-v1", one_demo, person, tmp_path / "rounds", 10)()
    actions = np.concatenate([traj.actions for traj in labeled])
    assert len(actions) == labeled.n_steps > 0
    assert (actions == 1).all()  # the person's answers, not the learner's own actions
    # the person is asked once per stored state: never on a NEXT_STEP reset step
    assert len(person.prompts) == len(states(person)) == labeled.n_steps
    # every labeled state is one the person was shown
    shown = {line.split(": ", 1)[1] for line in states(person)}
    for traj in labeled:
        for row in traj.obs[:-1]:
            assert np.array2string(row, precision=3, suppress_small=True) in shown


def test_dagger_does_not_ask_the_person_about_reset_steps(
    one_demo: Dataset, tmp_path: Path
) -> None:
    # episodes of 4 steps: in 10 steps, two end (steps 4 and 9) and are each followed by a
    # NEXT_STEP reset step (steps 5 and 10), in which the vector env ignores the action
    env = gym.make("CartPole-v1", max_episode_steps=4)
    person = Person(always="1")
    labeled = run_dagger(env, one_demo, person, tmp_path / "rounds", 10)()
    assert [len(traj) for traj in labeled] == [4, 4]
    assert [traj.truncated for traj in labeled] == [True, True]
    assert labeled.n_steps == 8
    # the person answered exactly the 8 stored states, in order; the episodes' final states
    # (what a reset step would have shown) were never asked about
    assert len(person.prompts) == 8
    shown = [line.split(": ", 1)[1] for line in states(person)]
    stored = [
        np.array2string(row, precision=3, suppress_small=True)
        for traj in labeled
        for row in traj.obs[:-1]
    ]
    assert shown == stored
