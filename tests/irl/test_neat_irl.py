import random

import gymnasium as gym
import neat
import numpy as np
import pytest
from gymnasium import spaces

from apprentice.data import Dataset, Trajectory, collect
from apprentice.envs.tabular import GridWorldConfig, GridWorldEnv, TabularMDP, grid_transitions
from apprentice.errors import UserError
from apprentice.irl.neat_irl import (
    ACTIVATIONS,
    GenerationStats,
    NEATIRLConfig,
    bellman_reward,
    demonstration_pairs,
    fitness_terms,
    neat_config,
    neat_irl,
    network_values,
    outcome_classes,
    state_inputs,
)
from apprentice.rewards import TableReward, load_reward
from apprentice.rl.planning import optimal_actions, optimal_policy, value_iteration

UP, DOWN, LEFT, RIGHT, STAY = range(5)
TWO_GOALS = ((0, 4), (4, 0))
SMALL = NEATIRLConfig(population_size=30, generations=8)


def demos(goals, features, *, seed, length=2, n=4):
    """The self-driving IRL survey's demonstrations: ``n`` episodes of the optimal policy from random starts."""
    env = GridWorldEnv(
        GridWorldConfig(size=5, actions=5, goals=goals, features=features, horizon=length)
    )
    episodes = collect(optimal_policy(env.mdp), env, n_episodes=n, seed=seed, deterministic=True)
    return env, Dataset.from_trajectories(episodes, env=env)


def agreement_with_expert(env, policy):
    """Fraction of states where the learned action is one of the expert's optimal actions."""
    mdp = env.unwrapped.mdp
    _, Q = value_iteration(mdp.transitions, mdp.reward, mdp.discount)
    return optimal_actions(Q)[np.arange(mdp.n_states), policy.table.argmax(1)].mean()


def goals_headed_to(env, dataset):
    mdp, size = env.mdp, env.config.size
    goals = {r * size + c for r, c in env.config.goal_cells()}
    expert = optimal_policy(mdp).table.argmax(1)
    ends = set()
    for traj in dataset:
        s = int(traj.obs[0])
        while s not in goals:
            s = int(mdp.transitions[s, expert[s]].argmax())
        ends.add(s)
    return ends


def two_by_two():
    """A 2 x 2 grid with 5 actions, inputs = (row, col): every state its own input."""
    P = grid_transitions(2, 5, 0.0)
    inputs = np.array([[0.0, 0.0], [0.0, 1.0], [1.0, 0.0], [1.0, 1.0]])
    return P, inputs, outcome_classes(P, inputs)


# --- exact: the fitness, the outcome classes, the Bellman inversion, the network -----------------


def test_fitness_terms_by_hand():
    P, _, rep = two_by_two()
    # From (0,0): up, left and stay stay put (one choice); down -> (1,0); right -> (0,1).
    assert rep[0].tolist() == [UP, DOWN, UP, RIGHT, UP]
    states, actions = np.array([0, 0]), np.array([RIGHT, DOWN])

    # V = 0, 1, 2, 3 (scaled: 0, 1/3, 2/3, 1): down is the unique best from (0,0).
    terms = fitness_terms(np.array([0.0, 1.0, 2.0, 3.0]), P, states, actions, rep)
    assert terms.agreement == 0.5  # right misses, down matches
    assert terms.margin == pytest.approx(((1 / 3 - 2 / 3) + (2 / 3 - 1 / 3)) / 2)
    assert terms.ties == 0.0

    # V = 0, 1, 1, 2: down and right tie from (0,0); no other state ties.
    terms = fitness_terms(np.array([0.0, 1.0, 1.0, 2.0]), P, states, actions, rep)
    assert terms.agreement == pytest.approx((1 / 2 + 1 / 2) / 2)
    assert terms.margin == 0.0 and terms.ties == 0.25
    assert terms.fitness(0.05, 0.2) == pytest.approx(0.5 - 0.2 * 0.25)

    # A constant V ties all three choices everywhere: 1/3 per pair, not a free match.
    terms = fitness_terms(np.full(4, 7.0), P, states, actions, rep)
    assert terms.agreement == pytest.approx(1 / 3) and terms.ties == 1.0 and terms.margin == 0.0

    # Values that differ by rounding only are flat, not a preference.
    nearly = 1e6 + np.array([0.0, 1e-9, 2e-9, 3e-9])
    assert fitness_terms(nearly, P, states, actions, rep).ties == 1.0


def test_the_scale_and_shift_of_v_change_nothing():
    P, _, rep = two_by_two()
    V = np.array([0.3, -1.0, 2.0, 0.5])
    states, actions = np.array([0, 1, 2, 3]), np.array([DOWN, LEFT, RIGHT, STAY])
    a = fitness_terms(V, P, states, actions, rep)
    b = fitness_terms(4.0 * V - 10.0, P, states, actions, rep)
    assert (b.agreement, b.margin, b.ties) == pytest.approx((a.agreement, a.margin, a.ties))
    assert 0 < a.agreement < 1


def test_moves_no_value_network_can_tell_apart_are_one_choice():
    config = GridWorldConfig(size=3, actions=5, goals=((2, 2),), features="goal-distance")
    mdp = config.mdp()
    # From (0,0), down and right both reach distance 3 of the only goal: one choice.
    distance = outcome_classes(mdp.transitions, state_inputs(mdp, "mdp"))
    assert distance[0].tolist() == [UP, DOWN, UP, DOWN, UP]
    coords = outcome_classes(mdp.transitions, state_inputs(mdp, "coords"))
    assert coords[0].tolist() == [UP, DOWN, UP, RIGHT, UP]
    both = state_inputs(mdp, "mdp+coords")
    assert both.shape == (9, 3) and np.array_equal(both[:, 1:], state_inputs(mdp, "coords"))


def test_bellman_inversion_makes_the_evolved_values_optimal():
    env, dataset = demos(TWO_GOALS, "goal-distance", seed=2)
    result = neat_irl(env, dataset, SMALL, seed=0)
    mdp = env.mdp
    R = result.reward.table
    assert np.allclose(R, bellman_reward(mdp, result.values))
    V, Q = value_iteration(mdp.transitions, R, mdp.discount)
    scale = np.abs(result.values).max()
    assert np.allclose(V, result.values, atol=1e-8 * scale)
    # The reward's optimal policy is the greedy policy: its action is optimal in every state,
    # and where one action is optimal, it is that one.
    chosen = result.policy.table.argmax(1)
    mask = optimal_actions(Q)
    assert mask[np.arange(mdp.n_states), chosen].all()
    unique = mask.sum(1) == 1
    assert unique.any()
    assert np.array_equal(Q.argmax(1)[unique], chosen[unique])
    assert np.array_equal(optimal_policy(mdp, R).table[unique], result.policy.table[unique])


def test_vectorised_values_match_neat_feed_forward_networks():
    config = NEATIRLConfig(
        population_size=20,
        activations=ACTIVATIONS,
        activation_mutate_rate=0.5,
        node_add_prob=0.8,
        conn_add_prob=0.8,
    )
    inputs = np.random.default_rng(0).uniform(-1, 1, (7, 3))
    conf = neat_config(config, 3)
    saved = random.getstate()
    try:
        random.seed(0)
        population = neat.Population(conf)
        checked = set()

        def evaluate(genomes, _):
            for _key, genome in genomes:
                ours = network_values(genome, conf, inputs)
                net = neat.nn.FeedForwardNetwork.create(genome, conf)
                theirs = [net.activate(list(x))[0] for x in inputs]
                np.testing.assert_allclose(ours, theirs, rtol=1e-12, atol=1e-12)
                checked.update(n.activation for n in genome.nodes.values())
                genome.fitness = float(len(genome.connections))

        population.run(evaluate, 6)
    finally:
        random.setstate(saved)
    assert len(checked) >= 5  # activations beyond the first were exercised


# --- learning: the self-driving IRL survey's grids ------------------------------------------------------------------


def test_one_goal_from_four_demonstrations_of_length_two():
    env, dataset = demos(((1, 3),), "goal-distance", seed=0)
    assert sum(len(t) for t in dataset) == 8
    result = neat_irl(env, dataset, seed=0)
    assert result.agreement == 1.0
    assert agreement_with_expert(env, result.policy) >= 0.9


def test_two_goals_from_four_demonstrations_of_length_two():
    # goal-distance features: V need only decrease with the distance to the nearest goal. The
    # demonstrations must head to both goals: from one goal's alone nobody can place the other.
    env, dataset = demos(TWO_GOALS, "goal-distance", seed=2)
    assert len(goals_headed_to(env, dataset)) == 2
    result = neat_irl(env, dataset, seed=2)
    assert agreement_with_expert(env, result.policy) >= 0.9
    assert result.generations == NEATIRLConfig().generations
    assert result.best_fitness.shape == (result.generations,)
    assert result.train_s > 0 and result.nodes >= 1 and result.connections >= 1


# --- determinism, saving, callbacks --------------------------------------------------------------


def test_same_seed_same_result_and_the_global_random_state_is_left_alone():
    env, dataset = demos(TWO_GOALS, "goal-distance", seed=3)
    random.seed(123)
    before = random.getstate()
    a = neat_irl(env, dataset, SMALL, seed=7)
    assert random.getstate() == before
    b = neat_irl(env, dataset, SMALL, seed=7)
    c = neat_irl(env, dataset, SMALL, seed=8)
    assert np.array_equal(a.values, b.values)
    assert np.array_equal(a.best_fitness, b.best_fitness)
    assert np.array_equal(a.policy.table, b.policy.table)
    assert np.array_equal(a.reward.table, b.reward.table)
    assert not np.array_equal(a.values, c.values)


def test_the_reward_saves_and_loads_with_identical_values(tmp_path):
    env, dataset = demos(((1, 3),), "goal-distance", seed=1)
    result = neat_irl(env, dataset, SMALL, seed=1)
    assert result.reward.source == "neat-irl" and result.reward.action_space == env.action_space
    back = load_reward(result.reward.save(tmp_path / "reward"))
    assert isinstance(back, TableReward) and back.source == "neat-irl"
    assert np.array_equal(back.table, result.reward.table)
    states = np.arange(env.mdp.n_states)
    assert np.array_equal(back.values(states), result.reward.values(states))


def test_callback_sees_every_generation_and_the_target_stops_early():
    env, dataset = demos(((1, 3),), "goal-distance", seed=0)
    seen: list[GenerationStats] = []
    result = neat_irl(env, dataset, SMALL, seed=0, callback=seen.append, progress=True)
    assert [s.generation for s in seen] == list(range(SMALL.generations))
    assert [s.best_fitness for s in seen] == result.best_fitness.tolist()
    assert all(s.species >= 1 and s.mean_fitness <= s.best_fitness for s in seen)
    assert result.fitness == max(result.best_fitness)
    stopped = neat_irl(env, dataset, NEATIRLConfig(population_size=30, fitness_target=-1.0), seed=0)
    assert stopped.generations == 1


def test_demonstrations_as_arrays_on_a_bare_mdp():
    mdp = GridWorldConfig(size=3, actions=5, goals=((2, 2),), features="goal-distance").mdp()
    states, actions = np.array([0, 1, 4, 8]), np.array([DOWN, DOWN, RIGHT, STAY])
    result = neat_irl(mdp, (states, actions), SMALL, seed=0)
    assert result.reward.action_space == spaces.Discrete(5)
    assert result.values.shape == (9,) and result.policy.table.shape == (9, 5)


# --- errors --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("population_size", 1, "population_size must be an integer >= 2"),
        ("generations", 0, "generations must be an integer >= 1"),
        ("generations", 2.5, "generations must be an integer"),
        ("elitism", 100, "elitism .100. must be below population_size"),
        ("node_add_prob", 1.5, "node_add_prob must be a probability"),
        ("weight_replace_rate", 0.5, "weight_mutate_rate \\+ weight_replace_rate"),
        ("survival_threshold", 0.0, "survival_threshold must be in"),
        ("weight_mutate_power", 0.0, "weight_mutate_power must be positive"),
        ("margin_weight", -0.1, "margin_weight must be >= 0"),
        ("features", "pixels", "features must be one of mdp, coords, mdp\\+coords"),
        ("activations", "tanh", "activations must be a non-empty tuple"),
        ("activations", ("tanh", "swish"), "unknown activation 'swish'"),
        ("output_activation", "softmax", "unknown activation 'softmax'"),
    ],
)
def test_config_errors(field, value, message):
    with pytest.raises(UserError, match=f"NEATIRLConfig.*{message}"):
        NEATIRLConfig(**{field: value})


def test_demonstration_errors():
    with pytest.raises(UserError, match="1-D arrays of one non-zero length"):
        demonstration_pairs((np.array([0, 1]), np.array([0])), 4, 5)
    with pytest.raises(UserError, match="actions must be integers in 0..4"):
        demonstration_pairs((np.array([0]), np.array([5])), 4, 5)
    with pytest.raises(UserError, match="states must be integers in 0..3"):
        demonstration_pairs((np.array([0.5]), np.array([0])), 4, 5)
    with pytest.raises(UserError, match="a Dataset or a"):
        demonstration_pairs(42, 4, 5)  # type: ignore[arg-type]
    box = Dataset.from_trajectories(
        [Trajectory(obs=np.zeros((2, 2), np.float32), actions=np.array([0]))],
        observation_space=spaces.Box(-1, 1, (2,)),
        action_space=spaces.Discrete(5),
    )
    with pytest.raises(UserError, match="Discrete observations"):
        demonstration_pairs(box, 4, 5)
    other = Dataset.from_trajectories(
        [Trajectory(obs=np.array([0, 1]), actions=np.array([0]))],
        observation_space=spaces.Discrete(9),
        action_space=spaces.Discrete(5),
    )
    with pytest.raises(UserError, match="recorded with 9 states and 5 actions, the MDP has 4"):
        demonstration_pairs(other, 4, 5)


def test_env_and_feature_errors():
    with pytest.raises(UserError, match="no known dynamics"):
        neat_irl(gym.make("CartPole-v1"), (np.array([0]), np.array([0])), SMALL)
    mdp = GridWorldConfig(size=2).mdp()
    bare = TabularMDP(mdp.transitions, mdp.features, mdp.start, mdp.discount)  # no grid_shape
    with pytest.raises(UserError, match="needs a grid MDP"):
        neat_irl(bare, (np.array([0]), np.array([0])), NEATIRLConfig(features="coords"))
    with pytest.raises(UserError, match="config must be a NEATIRLConfig"):
        neat_irl(mdp, (np.array([0]), np.array([0])), {"generations": 3})  # type: ignore[arg-type]


def test_a_saved_config_with_lists_loads():
    assert NEATIRLConfig(activations=["tanh", "relu"]).activations == ("tanh", "relu")  # type: ignore[arg-type]
