"""Runs: the drivers that compose the algorithms into what the CLI's verbs do.

A run resolves its inputs, checks all of them before its ``--out`` folder is touched, trains,
evaluates, and writes the run folder atomically (:mod:`apprentice.runs.folder`); every run
returns a :class:`~apprentice.runs.result.RunResult`. This is the only layer that writes run
folders, and the only one that knows every algorithm: importing it imports the algorithm
packages, so that every algorithm is registered (:mod:`apprentice.registry`).

- :mod:`apprentice.runs.expert`: an RL expert trained on a task's reward (``expert train``);
- :mod:`apprentice.runs.imitation`: any imitation or reward learner (``train ALGO``);
- :mod:`apprentice.runs.quickstart`: the whole flow on CartPole-v1 (``quickstart``);
- :mod:`apprentice.runs.demos`: recording and summarising demonstrations (``demos``);
- :mod:`apprentice.runs.evaluation`: evaluating a named policy (``eval``).
"""

import apprentice.il
import apprentice.irl
import apprentice.rl  # noqa: F401  (each algorithm registers itself when imported)
from apprentice.runs.expert import ExpertArgs, train_expert
from apprentice.runs.imitation import ImitationArgs, train_imitation
from apprentice.runs.quickstart import QuickstartConfig, run_quickstart
from apprentice.runs.result import Evaluation, RunResult

__all__ = [
    "Evaluation",
    "ExpertArgs",
    "ImitationArgs",
    "QuickstartConfig",
    "RunResult",
    "run_quickstart",
    "train_expert",
    "train_imitation",
]
