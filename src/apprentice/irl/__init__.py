"""Inverse reinforcement learning: rewards recovered from demonstrations.

- :mod:`apprentice.irl.maxent`: MaxEnt IRL (Ziebart 2008) and deep MaxEnt IRL (Wulfmeier 2015)
  on MDPs with known dynamics, with the expected value difference.
- :mod:`apprentice.irl.feature_maxent`: feature-based MaxEnt IRL without known dynamics, a
  linear reward over features the simulator reports (highway-env's driving features), its
  expectation estimated by an RL learner in the loop.
- :mod:`apprentice.irl.gcl`: guided cost learning (Finn 2016), sample-based MaxEnt IRL with an
  RL learner in the loop, for tasks whose dynamics are unknown.
- :mod:`apprentice.irl.apprenticeship`: apprenticeship learning (Abbeel & Ng 2004) by matching
  feature expectations, projection or max-margin; exact with known dynamics, sampled without.
- :mod:`apprentice.irl.neat_irl`: NEAT-IRL (Budhraja & Oates 2016), state-value networks evolved
  by NEAT until their greedy policy matches the demonstrations; MDPs with known dynamics.
- :mod:`apprentice.irl.preferences`: preference comparisons (Christiano et al. 2017), a reward
  fitted to answers about pairs of the learner's own clips, no demonstrations.
- :mod:`apprentice.irl.density`: the density reward (imitation's density baseline), the
  demonstrations' kernel density as the reward of an RL learner.
- :mod:`apprentice.irl.trex`: T-REX (Brown et al. 2019) and D-REX (Brown et al. 2020), a reward
  from ranked (or noise-ranked) demonstrations that can explain better than the best of them.
"""

from apprentice.irl.apprenticeship import (
    ApprenticeshipConfig,
    ApprenticeshipResult,
    EpisodeMixture,
    apprenticeship,
    empirical_feature_expectations,
    stationary_mixture,
)
from apprentice.irl.density import DensityConfig, DensityResult, density, density_reward
from apprentice.irl.feature_maxent import (
    FeatureMaxEntConfig,
    FeatureMaxEntResult,
    feature_maxent,
    maxent_gradient,
)
from apprentice.irl.gcl import GCL, GCLConfig, gcl, gcl_loss
from apprentice.irl.maxent import (
    DeepMaxEntConfig,
    MaxEntConfig,
    MaxEntResult,
    expected_value_difference,
    maxent_irl,
    optimal_value,
)
from apprentice.irl.neat_irl import NEATIRLConfig, NEATIRLResult, bellman_reward, neat_irl
from apprentice.irl.preferences import (
    PreferenceComparisons,
    PreferencesConfig,
    PreferencesResult,
    SyntheticPreferences,
    preferences,
)
from apprentice.irl.trex import DREXConfig, TREXConfig, TREXResult, drex, trex

__all__ = [
    "GCL",
    "ApprenticeshipConfig",
    "ApprenticeshipResult",
    "DREXConfig",
    "DeepMaxEntConfig",
    "DensityConfig",
    "DensityResult",
    "EpisodeMixture",
    "FeatureMaxEntConfig",
    "FeatureMaxEntResult",
    "GCLConfig",
    "MaxEntConfig",
    "MaxEntResult",
    "NEATIRLConfig",
    "NEATIRLResult",
    "PreferenceComparisons",
    "PreferencesConfig",
    "PreferencesResult",
    "SyntheticPreferences",
    "TREXConfig",
    "TREXResult",
    "apprenticeship",
    "bellman_reward",
    "density",
    "density_reward",
    "drex",
    "empirical_feature_expectations",
    "expected_value_difference",
    "feature_maxent",
    "gcl",
    "gcl_loss",
    "maxent_gradient",
    "maxent_irl",
    "neat_irl",
    "optimal_value",
    "preferences",
    "stationary_mixture",
    "trex",
]
