"""Every random stream of a run, derived from its one seed.

=========================  ====================================================================
stream                     seed
=========================  ====================================================================
python ``random``, torch   the run seed
numpy's global generator   the run seed mod 2**32
the algorithm              the run seed (its own generators, e.g. acting noise, derive from it)
training envs' reset       ``1_000_003 * seed + step`` (step 0, or the step a resume restarts at)
evaluation episode ``i``   ``1_000_003 + 7_919 * seed + i`` (the same start states at every evaluation)
demo pipeline round ``r``  ``10_000 + 101 * seed + DEMO_ROUNDS[r]`` (fresh start states per round)
=========================  ====================================================================
"""

from __future__ import annotations

import random
from dataclasses import dataclass

import numpy as np
import torch

DEMO_ROUNDS = {"random": 0, "expert_selection": 1000, "expert": 5000, "partial_selection": 9000,
               "partial": 15_000, "noise": 20_000, "demos": 30_000}
"""Offsets of the demo pipeline's rounds: no score is measured on the episodes that selected its policy."""

SEED_MAX = 2**32 - 1
"""Largest run seed: every seed derived from it (at most ``1_000_003 * SEED_MAX`` plus a step or an episode) stays
a non-negative int64, which Gymnasium, numpy and torch all take."""


@dataclass(frozen=True)
class RunSeeds:
    """The seeds of one run."""

    seed: int
    """The run seed (``train.seed``)."""

    @property
    def algorithm(self) -> int:
        return self.seed

    def train_envs(self, step: int) -> int:
        """The training envs' reset seed when the loop starts at ``step``."""
        return self.seed * 1_000_003 + step

    @property
    def evaluation(self) -> int:
        """The first evaluation episode's start-state seed (episode i: this + i)."""
        return 1_000_003 + 7919 * self.seed

    def demo_rounds(self) -> dict[str, int]:
        """The demo pipeline's round seeds by round name."""
        base = 10_000 + 101 * self.seed
        return {name: base + offset for name, offset in DEMO_ROUNDS.items()}

    def seed_globals(self) -> None:
        """Seed python's, numpy's and torch's global generators."""
        random.seed(self.seed)
        np.random.seed(self.seed % 2**32)
        torch.manual_seed(self.seed)
