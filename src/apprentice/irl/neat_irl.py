"""NEAT-IRL (Budhraja & Oates 2016): evolve a state-value network whose greedy policy imitates.

NEAT (Stanley & Miikkulainen 2002, through neat-python) evolves a population of feed-forward
networks, each mapping a state's network input ``x(s)`` (its features, :func:`state_inputs`) to a
state value ``V(s)``. A network is judged by the greedy policy its values induce on the known
dynamics ``P``::

    Q(s, a) = sum_s' P[s, a, s'] V(s')          pi(s) = argmax_a Q(s, a)

compared with the demonstrated ``(state, action)`` pairs (:func:`fitness_terms`). The best
network's value table over all states is the result, with the reward that makes it optimal, by
inverting the Bellman optimality equation (:func:`bellman_reward`)::

    R(s) = V(s) - gamma * max_a sum_s' P[s, a, s'] V(s')

With this ``R``, ``V`` solves ``V = R + gamma max_a P V``, whose solution is unique (the backup is
a contraction): value iteration on ``R`` returns ``V``, and as ``R`` is a state reward it shifts
every ``Q(s, .)`` alike, so the optimal policy of ``R`` is the evolved greedy policy.

**Fitness.** Three terms, each computed on ``V`` rescaled to [0, 1] (a positive affine change of
``V`` changes no greedy choice)::

    fitness = agreement + margin_weight * margin - tie_weight * ties

* *agreement*: the fraction of demonstrated pairs the greedy policy matches. Actions that lead
  to the same distribution over network inputs are one choice (a move into a wall and ``stay``;
  under ``goal-distance`` features, two moves that bring the agent equally close to every goal):
  no value network can tell them apart, so the demonstrator's tie-break between them is neither
  rewarded nor punished. Among the remaining choices, those within
  :func:`~apprentice.rl.planning.optimal_actions`'s tolerance of the best are tied: a pair
  scores ``1 / k`` when its action is among ``k`` tied best choices (the chance that a greedy
  policy breaking ties uniformly takes it), so a constant ``V`` does not score 1.
* *margin* (the tie-break bonus): agreement over a few pairs takes few values (9 for 8 pairs) and
  plateaus, whole generations tying; the mean margin ``Q(s, a) - max_{other choices} Q(s, b)``
  (in [-1, 1]) orders them by how decisively they prefer the demonstrated actions.
* *ties*: the fraction of all states whose best choice is tied. Where ``V`` is flat (a
  saturated unit) the greedy action is arbitrary, and no demonstration can see it there.

With the defaults (0.05 each) each of the two terms moves the fitness by at most 0.05, so they
mostly order genomes of equal agreement. Over the grids tried while building this (5 x 5 and
7 x 7, one to three goals, 10 seeds each) they raised the mean agreement over all states by about
0.05 on the hardest and left it within noise elsewhere; the ``irl-neat`` suite measures the
ablation (both 0) on every grid (``apprentice bench run irl-neat --out DIR``).

**Features.** A network generalises from a handful of pairs only through what its inputs make
simple. ``goal-distance`` features (the Manhattan distance to each goal cell of
``apprentice/GridWorld-v0``) make any value that decreases with the distance to the nearest goal
right everywhere. That is not linear in them: with goals in opposite corners the two distances
always sum to the same number, so NEAT must grow a hidden node, and it does. From 4
demonstrations of length 2 it matches the expert on every state with one goal, and with two
whenever the demonstrations head to both goals (from those of one goal alone nobody can place
the other). ``coords`` (row and column) leave the goals' places to be inferred from the pairs:
enough for one goal, not for two from 8 pairs (the ``irl-neat`` suite has the figures).

**Network.** Feed-forward, ``sum`` aggregation, starting from the inputs fully connected to one
output and no hidden node (NEAT grows structure). The output node is linear by default
(``output_activation``): a squashing output saturates, and far-off states tie.

**Ties in the result.** The returned :class:`~apprentice.rl.planning.TabularPolicy` takes the
first best action (:func:`~apprentice.rl.planning.greedy` on ``P V``), as value iteration on the
reward does.

**Randomness.** neat-python draws from Python's global :mod:`random` module and has no generator
argument. :func:`neat_irl` seeds it with ``seed``, runs, and restores the state it found: the same
seed gives the same result (neat-python 2.0 orders species and parents deterministically) and
the caller's stream is left as it was. Two searches must not run in threads of one process at
once.

No peer library implements NEAT-IRL; the benchmark measures it against the expert's optimal
actions.
"""

from __future__ import annotations

import os
import random
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from apprentice.data import Dataset
from apprentice.envs.tabular import TabularMDP, mdp_of, tabular_mdp
from apprentice.errors import UserError
from apprentice.irl.maxent import check_known_dynamics
from apprentice.progress import Progress
from apprentice.registry import Curve, Example, Kind, Task, Trained, register
from apprentice.rewards.state import TableReward
from apprentice.rl.planning import TabularPolicy, expert_agreement, greedy, optimal_actions

FEATURES = ("mdp", "coords", "mdp+coords")
"""What a network reads: the MDP's features, the cell's (row, col) in [0, 1], or both."""

_ACTIVATIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    # neat-python's formulas (neat/activations.py), over all states at once.
    "sigmoid": lambda z: 1.0 / (1.0 + np.exp(-np.clip(5.0 * z, -60.0, 60.0))),
    "tanh": lambda z: np.tanh(np.clip(2.5 * z, -60.0, 60.0)),
    "sin": lambda z: np.sin(np.clip(5.0 * z, -60.0, 60.0)),
    "gauss": lambda z: np.exp(-5.0 * np.clip(z, -3.4, 3.4) ** 2),
    "relu": lambda z: np.where(z > 0.0, z, 0.0),
    "identity": lambda z: z,
    "clamped": lambda z: np.clip(z, -1.0, 1.0),
    "abs": np.abs,
    "hat": lambda z: np.maximum(0.0, 1.0 - np.abs(z)),
}
ACTIVATIONS = tuple(_ACTIVATIONS)
"""The node activations a network may use (neat-python's, by its names)."""

_TINY = float(np.finfo(np.float64).tiny)
_RATES = (
    "activation_mutate_rate",
    "node_add_prob",
    "node_delete_prob",
    "conn_add_prob",
    "conn_delete_prob",
    "weight_mutate_rate",
    "weight_replace_rate",
)


@dataclass(frozen=True, kw_only=True)
class NEATIRLConfig:
    """NEAT-IRL settings; the rest of neat-python's configuration is fixed by this module."""

    algo: ClassVar[str] = "neat-irl"
    kind: ClassVar[Kind] = "reward"

    population_size: int = 100
    """Genomes per generation."""
    generations: int = 60
    """Generations at most (the benchmark's grids gain nothing from more)."""
    fitness_target: float | None = None
    """Stop after the first generation whose best fitness reaches this; None: run them all. The
    fitness is at most ``1 + margin_weight`` (see the module docs)."""
    margin_weight: float = 0.05
    """Weight of the mean margin of the demonstrated actions (see the module docs; 0: off)."""
    tie_weight: float = 0.05
    """Weight of the fraction of states whose best choice is tied, subtracted (0: off)."""
    features: str = "mdp"
    """Network inputs: ``mdp``, the MDP's features (for the grid world, its
    ``GridWorldConfig.features``: ``goal-distance`` is what two goals need); ``coords``, the
    cell's row and column scaled to [0, 1] (grid MDPs); ``mdp+coords``, both."""
    activations: tuple[str, ...] = ("tanh",)
    """Activations hidden nodes may have (a new node gets the first); see :data:`ACTIVATIONS`."""
    activation_mutate_rate: float = 0.0
    """Probability per node and generation of switching to another of ``activations``."""
    output_activation: str = "identity"
    """The output node's activation, whatever its gene says (``identity``: ``V`` is unbounded)."""
    hidden: int = 0
    """Hidden nodes of the first generation's networks (NEAT starts minimal: 0)."""
    node_add_prob: float = 0.2
    """Probability per genome and generation of splitting a connection with a new node."""
    node_delete_prob: float = 0.1
    """Probability of deleting a hidden node."""
    conn_add_prob: float = 0.3
    """Probability of adding a connection."""
    conn_delete_prob: float = 0.1
    """Probability of deleting a connection."""
    weight_mutate_rate: float = 0.8
    """Probability per connection of perturbing its weight (node biases share the rates)."""
    weight_mutate_power: float = 0.5
    """Standard deviation of a weight or bias perturbation."""
    weight_replace_rate: float = 0.1
    """Probability per connection of drawing its weight afresh, from N(0, 1)."""
    compatibility_threshold: float = 3.0
    """Genetic distance under which two genomes belong to one species."""
    max_stagnation: int = 20
    """Generations a species may go without improving before it is dropped (the 2 best stay)."""
    elitism: int = 2
    """Best genomes of each species copied unchanged into the next generation."""
    survival_threshold: float = 0.2
    """Fraction of each species (the fittest) that breeds."""

    def __post_init__(self) -> None:
        name = type(self).__name__
        for f, least in (
            ("population_size", 2),
            ("generations", 1),
            ("hidden", 0),
            ("max_stagnation", 1),
            ("elitism", 0),
        ):
            value = getattr(self, f)
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= least):
                raise UserError(f"{name}.{f} must be an integer >= {least}, got {value!r}")
        if self.elitism >= self.population_size:
            raise UserError(
                f"{name}.elitism ({self.elitism}) must be below population_size "
                f"({self.population_size})"
            )
        for f in _RATES:
            if not 0.0 <= getattr(self, f) <= 1.0:
                raise UserError(
                    f"{name}.{f} must be a probability in [0, 1], got {getattr(self, f)}"
                )
        if self.weight_mutate_rate + self.weight_replace_rate > 1.0:
            raise UserError(
                f"{name}: weight_mutate_rate + weight_replace_rate must be at most 1, got "
                f"{self.weight_mutate_rate} + {self.weight_replace_rate}"
            )
        if not 0.0 < self.survival_threshold <= 1.0:
            raise UserError(
                f"{name}.survival_threshold must be in (0, 1], got {self.survival_threshold}"
            )
        for f in ("weight_mutate_power", "compatibility_threshold"):
            if not getattr(self, f) > 0:
                raise UserError(f"{name}.{f} must be positive, got {getattr(self, f)}")
        for f in ("margin_weight", "tie_weight"):
            if not getattr(self, f) >= 0:
                raise UserError(f"{name}.{f} must be >= 0, got {getattr(self, f)}")
        if self.features not in FEATURES:
            raise UserError(
                f"{name}.features must be one of {', '.join(FEATURES)}, got {self.features!r}"
            )
        given: Any = self.activations
        if isinstance(given, list):  # as a saved config.json holds it
            given = tuple(given)
            object.__setattr__(self, "activations", given)
        if not isinstance(given, tuple) or not given:
            raise UserError(f"{name}.activations must be a non-empty tuple of names, got {given!r}")
        unknown = [a for a in (*self.activations, self.output_activation) if a not in _ACTIVATIONS]
        if unknown:
            raise UserError(
                f"{name}: unknown activation {', '.join(map(repr, unknown))}; known: "
                f"{', '.join(ACTIVATIONS)}"
            )


@dataclass(frozen=True)
class GenerationStats:
    """What the per-generation callback receives."""

    generation: int
    """0-based index of the generation just evaluated."""
    best_fitness: float
    """Best fitness in this generation."""
    best_agreement: float
    """Demonstration agreement of that genome."""
    mean_fitness: float
    """Mean fitness of the generation."""
    species: int
    """Number of species."""


@dataclass(frozen=True)
class NEATIRLResult:
    """What :func:`neat_irl` returns: the best genome's values, its greedy policy and reward."""

    values: np.ndarray
    """``V[s]`` of the fittest genome evaluated (the first of equals), shape (n_states,)."""
    policy: TabularPolicy
    """Its greedy policy (ties: the first best action)."""
    reward: TableReward
    """``R = V - gamma max_a P V`` (:func:`bellman_reward`): its optimal policy is ``policy``."""
    fitness: float
    """That genome's fitness."""
    agreement: float
    """Its demonstration agreement (:func:`fitness_terms`)."""
    best_fitness: np.ndarray
    """Best fitness of each generation, shape (generations,)."""
    generations: int
    """Generations run (fewer than configured when ``fitness_target`` was reached)."""
    train_s: float
    """Seconds the search took."""
    nodes: int
    """Nodes of that genome (the output and hidden ones)."""
    connections: int
    """Its enabled connections."""


@dataclass(frozen=True)
class FitnessTerms:
    """The parts of a genome's fitness (:func:`fitness_terms`)."""

    agreement: float
    """Mean match of the demonstrated pairs, in [0, 1]."""
    margin: float
    """Mean margin of the demonstrated actions, in [-1, 1]."""
    ties: float
    """Fraction of all states whose best choice is tied, in [0, 1]."""

    def fitness(self, margin_weight: float, tie_weight: float) -> float:
        """``agreement + margin_weight * margin - tie_weight * ties``."""
        return self.agreement + margin_weight * self.margin - tie_weight * self.ties


def demonstration_pairs(
    demos: Dataset | tuple[np.ndarray, np.ndarray], n_states: int, n_actions: int
) -> tuple[np.ndarray, np.ndarray]:
    """The demonstrated ``(states, actions)``: int64 arrays of one length, checked.

    Args:
        demos: a :class:`~apprentice.data.Dataset` recorded in a tabular env (``Discrete``
            observations and actions; each step's observation with its action, the final
            observation dropped), or a ``(states, actions)`` pair of integer arrays.
        n_states: states of the MDP.
        n_actions: actions of the MDP.
    """
    if isinstance(demos, Dataset):
        obs_space, act_space = demos.metadata.observation_space, demos.metadata.action_space
        if not (isinstance(obs_space, spaces.Discrete) and isinstance(act_space, spaces.Discrete)):
            raise UserError(
                "NEAT-IRL needs demonstrations with Discrete observations (state indices) and "
                f"actions, got {obs_space} and {act_space}; record them in "
                "apprentice/GridWorld-v0 or another tabular env"
            )
        if (int(obs_space.n), int(act_space.n)) != (n_states, n_actions):
            raise UserError(
                f"NEAT-IRL: the demonstrations were recorded with {obs_space.n} states and "
                f"{act_space.n} actions, the MDP has {n_states} and {n_actions}"
            )
        if not sum(len(t) for t in demos):
            raise UserError("NEAT-IRL: the dataset holds no steps")
        states = np.concatenate([np.asarray(t.obs[:-1]).reshape(-1) for t in demos])
        actions = np.concatenate([np.asarray(t.actions).reshape(-1) for t in demos])
    else:
        try:
            states, actions = (np.asarray(x) for x in demos)
        except (TypeError, ValueError) as exc:
            raise UserError(
                "NEAT-IRL: give the demonstrations as a Dataset or a (states, actions) pair"
            ) from exc
        if states.ndim != 1 or states.shape != actions.shape or not len(states):
            raise UserError(
                "NEAT-IRL: states and actions must be 1-D arrays of one non-zero length, got "
                f"shapes {states.shape} and {actions.shape}"
            )
    for what, x, n in (("states", states, n_states), ("actions", actions, n_actions)):
        if not np.issubdtype(x.dtype, np.integer) or (x < 0).any() or (x >= n).any():
            raise UserError(f"NEAT-IRL: the demonstrated {what} must be integers in 0..{n - 1}")
    return states.astype(np.int64), actions.astype(np.int64)


def state_inputs(mdp: TabularMDP, features: str) -> np.ndarray:
    """The network input of every state for ``features`` (see :data:`FEATURES`), (S, n_inputs)."""
    parts = []
    if features in ("mdp", "mdp+coords"):
        parts.append(mdp.features)
    if features in ("coords", "mdp+coords"):
        if mdp.grid_shape is None:
            raise UserError(
                f"NEATIRLConfig.features={features!r} needs a grid MDP (one with grid_shape); "
                "use features='mdp'"
            )
        rows, cols = np.divmod(np.arange(mdp.n_states), mdp.grid_shape[1])
        scale = np.maximum(np.array(mdp.grid_shape, dtype=np.float64) - 1, 1)
        parts.append(np.stack([rows, cols], axis=1) / scale)
    out: np.ndarray = np.concatenate(parts, axis=1).astype(np.float64)
    return out


def outcome_classes(transitions: np.ndarray, inputs: np.ndarray) -> np.ndarray:
    """``rep[s, a]``: the first action that no value network can tell from ``a`` in ``s``.

    Shape (S, A). Two actions are one choice in ``s`` (``rep[s, a] == rep[s, b]``) when they lead
    to the same distribution over network inputs: states with equal input rows are merged and
    the merged next-state distributions compared.
    """
    _, group = np.unique(inputs, axis=0, return_inverse=True)
    group = np.asarray(group).reshape(-1)
    merged = transitions @ np.eye(int(group.max()) + 1)[group]  # P[s, a, group]
    same = np.isclose(merged[:, :, None, :], merged[:, None, :, :], rtol=0.0, atol=1e-12).all(-1)
    rep: np.ndarray = same.argmax(axis=2)  # the first True; ``a`` itself at the latest
    return rep


def fitness_terms(
    values: np.ndarray,
    transitions: np.ndarray,
    states: np.ndarray,
    actions: np.ndarray,
    rep: np.ndarray,
) -> FitnessTerms:
    """How well the greedy policy of ``values`` (S,) matches the demonstrated pairs.

    ``V`` is rescaled to [0, 1], ``(V - min V) / max(max V - min V, 1e-6 max |V|)`` (differences
    below a millionth of ``V``'s size are rounding, not preference), and ``Q = P V``. Choices are
    :func:`outcome_classes` (``rep``), ties those of
    :func:`~apprentice.rl.planning.optimal_actions`; ``k(s)`` counts the tied best choices in
    ``s``. For a pair ``(s, a)``::

        match(s, a)  = 1 / k(s) if a is among the best, else 0
        margin(s, a) = clip(Q(s, a) - max_{b: rep[s, b] != rep[s, a]} Q(s, b), -1, 1)

        agreement = mean match      margin = mean margin      ties = mean over all s of [k(s) > 1]
    """
    scale = max(float(values.max() - values.min()), 1e-6 * float(np.abs(values).max()), _TINY)
    Q = transitions @ ((values - values.min()) / scale)
    best = optimal_actions(Q)
    k = (best & (rep == np.arange(Q.shape[1]))).sum(axis=1)
    agreement = np.where(best[states, actions], 1.0 / k[states], 0.0).mean()
    other = rep[states] != rep[states, actions][:, None]
    rivals = np.where(other, Q[states], -np.inf).max(axis=1)
    margin = np.clip(Q[states, actions] - rivals, -1.0, 1.0)  # no other choice (-inf): 1
    return FitnessTerms(float(agreement), float(margin.mean()), float((k > 1).mean()))


def bellman_reward(mdp: TabularMDP, values: np.ndarray) -> np.ndarray:
    """The state reward whose optimal value is ``V``: ``R = V - gamma max_a P V``.

    ``R(s) = V(s) - gamma max_a sum_s' P[s, a, s'] V(s')`` (see the module docs).
    """
    out: np.ndarray = values - mdp.discount * (mdp.transitions @ values).max(axis=1)
    return out


def _neat() -> Any:
    try:
        import neat
    except ImportError as exc:  # the `neat` extra
        raise UserError("NEAT-IRL needs neat-python: pip install 'apprentice[irl]'") from exc
    return neat


def network_values(
    genome: Any, neat_config: Any, inputs: np.ndarray, *, output_activation: str | None = None
) -> np.ndarray:
    """``V`` of every row of ``inputs`` under ``genome``'s network, shape (len(inputs),).

    Computes what :class:`neat.nn.FeedForwardNetwork` computes one input at a time (its layers,
    ``sum`` aggregation, neat-python's activation formulas) for all rows at once;
    ``output_activation`` replaces the output node's own activation when given.
    """
    net = _neat().nn.FeedForwardNetwork.create(genome, neat_config)
    zero = np.zeros(len(inputs))
    values: dict[int, np.ndarray] = {k: inputs[:, i] for i, k in enumerate(net.input_nodes)}
    with np.errstate(over="ignore", invalid="ignore"):
        for node, _act, _agg, bias, response, links in net.node_evals:
            total = sum((values[i] * w for i, w in links), zero)
            name = genome.nodes[node].activation
            if output_activation is not None and node in net.output_nodes:
                name = output_activation
            values[node] = _ACTIVATIONS[name](bias + response * total)
    out = values.get(net.output_nodes[0], zero)  # an output no connection reaches reads 0
    return np.broadcast_to(out, zero.shape).astype(np.float64)


def _ini(config: NEATIRLConfig, n_inputs: int) -> str:
    """neat-python's INI configuration: the exposed fields, and this module's choices for the rest."""
    c = config

    def gene(name: str, rates: bool = True) -> str:
        mutate, power, replace = (
            (c.weight_mutate_rate, c.weight_mutate_power, c.weight_replace_rate)
            if rates
            else (0.0, 0.0, 0.0)
        )
        mean, stdev = (0.0, 1.0) if rates else (1.0, 0.0)
        return (
            f"{name}_init_mean = {mean}\n{name}_init_stdev = {stdev}\n"
            f"{name}_init_type = gaussian\n{name}_max_value = 30.0\n{name}_min_value = -30.0\n"
            f"{name}_mutate_rate = {mutate}\n{name}_mutate_power = {power}\n"
            f"{name}_replace_rate = {replace}\n"
        )

    return f"""[NEAT]
pop_size = {c.population_size}
fitness_criterion = max
fitness_threshold = 1e300
reset_on_extinction = True
no_fitness_termination = True

[DefaultGenome]
num_inputs = {n_inputs}
num_outputs = 1
num_hidden = {c.hidden}
feed_forward = True
initial_connection = full_direct
compatibility_disjoint_coefficient = 1.0
compatibility_weight_coefficient = 0.5
conn_add_prob = {c.conn_add_prob}
conn_delete_prob = {c.conn_delete_prob}
node_add_prob = {c.node_add_prob}
node_delete_prob = {c.node_delete_prob}
single_structural_mutation = False
structural_mutation_surer = default
activation_default = {c.activations[0]}
activation_options = {" ".join(c.activations)}
activation_mutate_rate = {c.activation_mutate_rate}
aggregation_default = sum
aggregation_options = sum
aggregation_mutate_rate = 0.0
{gene("bias")}{gene("weight")}{gene("response", rates=False)}enabled_default = True
enabled_mutate_rate = 0.01

[DefaultSpeciesSet]
compatibility_threshold = {c.compatibility_threshold}

[DefaultStagnation]
species_fitness_func = max
max_stagnation = {c.max_stagnation}
species_elitism = 2

[DefaultReproduction]
elitism = {c.elitism}
survival_threshold = {c.survival_threshold}
min_species_size = 2
"""


def neat_config(config: NEATIRLConfig, n_inputs: int) -> Any:
    """The :class:`neat.Config` of ``config`` for ``n_inputs`` inputs and one output.

    neat-python reads its configuration from an INI file only; this writes one to a temporary
    folder, which is gone when this returns.
    """
    neat = _neat()
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "neat.ini")
        with open(path, "w") as f:
            f.write(_ini(config, n_inputs))
        return neat.Config(
            neat.DefaultGenome,
            neat.DefaultReproduction,
            neat.DefaultSpeciesSet,
            neat.DefaultStagnation,
            path,
        )


def neat_irl(
    env: gym.Env[Any, Any] | TabularMDP,
    demos: Dataset | tuple[np.ndarray, np.ndarray],
    config: NEATIRLConfig | None = None,
    *,
    seed: int = 0,
    callback: Callable[[GenerationStats], None] | None = None,
    progress: bool = False,
) -> NEATIRLResult:
    """Evolve a state-value network whose greedy policy matches ``demos`` (see the module docs).

    Args:
        env: a tabular env (its :class:`~apprentice.envs.tabular.TabularMDP` is read through
            wrappers) or the MDP itself.
        demos: a dataset recorded in that env, or ``(states, actions)`` integer arrays.
        config: the settings (default ``NEATIRLConfig()``).
        seed: seeds neat-python's generator, Python's global :mod:`random`, whose state is
            restored afterwards.
        callback: called with each generation's :class:`GenerationStats`.
        progress: show a progress bar over the generations.
    """
    neat = _neat()
    config = NEATIRLConfig() if config is None else config
    if not isinstance(config, NEATIRLConfig):
        raise UserError(f"neat_irl: config must be a NEATIRLConfig, got {type(config).__name__}")
    action_space: gym.Space[Any]
    if isinstance(env, TabularMDP):
        mdp, action_space = env, spaces.Discrete(env.n_actions)
    else:
        mdp, action_space = tabular_mdp(env), env.action_space
    states, actions = demonstration_pairs(demos, mdp.n_states, mdp.n_actions)
    inputs = state_inputs(mdp, config.features)
    P = mdp.transitions
    rep = outcome_classes(P, inputs)
    nconf = neat_config(config, inputs.shape[1])
    floor = -1.0 - config.margin_weight - config.tie_weight  # below every finite V's fitness

    best: dict[str, Any] = {"fitness": -np.inf}
    history: list[float] = []
    species = [0]

    def evaluate(genomes: Sequence[tuple[int, Any]], _: Any) -> None:
        fits, top = [], (-np.inf, 0.0)
        for _key, genome in genomes:
            V = network_values(genome, nconf, inputs, output_activation=config.output_activation)
            fit, agree = floor, 0.0
            if np.isfinite(V).all():
                terms = fitness_terms(V, P, states, actions, rep)
                fit, agree = terms.fitness(config.margin_weight, config.tie_weight), terms.agreement
            genome.fitness = fit
            fits.append(fit)
            top = max(top, (fit, agree), key=lambda x: x[0])
            if fit > best["fitness"]:
                best.update(
                    fitness=fit,
                    agreement=agree,
                    values=V.copy(),
                    nodes=len(genome.nodes),
                    connections=sum(bool(c.enabled) for c in genome.connections.values()),
                )
        history.append(top[0])
        if callback is not None:
            callback(
                GenerationStats(len(history) - 1, top[0], top[1], float(np.mean(fits)), species[0])
            )

    saved = random.getstate()
    start = time.perf_counter()
    try:
        random.seed(seed)
        population = neat.Population(nconf)
        with Progress(
            config.generations, "NEAT-IRL", unit="generations", disable=not progress
        ) as bar:
            for _ in range(config.generations):
                species[0] = len(population.species.species)
                population.run(evaluate, 1)  # evaluates, then breeds the next generation
                bar.advance()
                if config.fitness_target is not None and history[-1] >= config.fitness_target:
                    break
    finally:
        random.setstate(saved)
    wall = time.perf_counter() - start

    V = best["values"]
    return NEATIRLResult(
        values=V,
        policy=TabularPolicy(greedy(P @ V)),
        reward=TableReward(bellman_reward(mdp, V), action_space, source=config.algo),
        fitness=float(best["fitness"]),
        agreement=float(best["agreement"]),
        best_fitness=np.array(history),
        generations=len(history),
        train_s=wall,
        nodes=int(best["nodes"]),
        connections=int(best["connections"]),
    )


def train(config: NEATIRLConfig, task: Task) -> Trained:
    """The run contract's ``make``: NEAT-IRL on the task's world."""
    mdp = mdp_of(task.env_id, **task.env_kwargs)
    found = neat_irl(mdp, task.demonstrations(), config, seed=task.seed, progress=task.progress)
    figures: dict[str, Any] = {
        "generations": int(found.generations),
        "fitness": float(found.fitness),
        "agreement": float(found.agreement),
        "best_fitness": [float(f) for f in found.best_fitness],
        "nodes": int(found.nodes),
        "connections": int(found.connections),
    }
    headline = f"{found.generations} generations, fitness {found.fitness:.3f}"
    if mdp.reward is not None:
        figures["expert_agreement"] = agree = expert_agreement(mdp, found.policy)
        headline += f", agrees with the expert on {agree:.0%} of states"
    return Trained(
        policy=found.policy,
        reward=found.reward,
        figures=figures,
        headline=headline,
        curve=Curve(values=figures["best_fitness"], ylabel="best fitness", xlabel="generation"),
        reward_map=found.reward.table,
    )


register(
    NEATIRLConfig,
    make=train,
    summary="NEAT-IRL (Budhraja & Oates 2016): evolve (neat-python) a network from state "
    "features to state values whose greedy policy agrees with the demonstrations; its reward "
    "is the Bellman inversion of those values.",
    check=check_known_dynamics,
    example=Example(
        env="apprentice/GridWorld-v0",
        expert="scripted:gridworld",
        demos=4,
        steps=None,
        settings=("population_size=10", "generations=2"),
    ),
)
