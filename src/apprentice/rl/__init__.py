"""RL learners: PPO, A2C, TRPO, ACKTR, DQN, SAC, TD3 and CrossQ on Gymnasium vector envs.

All follow :class:`~apprentice.rl.learner.Learner`: ``learn(env, total_steps, *, reward_fn=None,
callback=None) -> Policy``, with ``setup``/``collect``/``update`` callable one by one, and
checkpoints from which :func:`load_learner` restores the learner's whole state (envs restart
from a seeded reset, as every ``learn`` call's do).
"""

from apprentice.rl.a2c import A2C, A2CConfig
from apprentice.rl.acktr import ACKTR, ACKTRConfig
from apprentice.rl.common import RewardFn
from apprentice.rl.crossq import CrossQ, CrossQConfig
from apprentice.rl.dqn import DQN, DQNConfig
from apprentice.rl.learner import Learner, load_learner
from apprentice.rl.onpolicy import OnPolicyConfig
from apprentice.rl.ppo import PPO, PPOConfig
from apprentice.rl.sac import SAC, SACConfig
from apprentice.rl.td3 import TD3, TD3Config
from apprentice.rl.trpo import TRPO, TRPOConfig

__all__ = [
    "A2C",
    "ACKTR",
    "DQN",
    "PPO",
    "SAC",
    "TD3",
    "TRPO",
    "A2CConfig",
    "ACKTRConfig",
    "CrossQ",
    "CrossQConfig",
    "DQNConfig",
    "Learner",
    "OnPolicyConfig",
    "PPOConfig",
    "RewardFn",
    "SACConfig",
    "TD3Config",
    "TRPOConfig",
    "load_learner",
]
