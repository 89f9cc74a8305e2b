"""What the training loop expects of an algorithm.

An algorithm sees Gymnasium spaces and arrays only. It acts (``act``), values states
(``value``), learns from a filled :class:`~agents.rollout.Rollout` (``update``) and can be saved
(``state_dict``). It never touches files, environments or the clock.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from agents.rollout import Demonstrations, Rollout


class AlgorithmError(ValueError):
    """Bad input to an algorithm (e.g. demonstrations that do not fit its spaces)."""


class Algorithm:
    """Base class of every registered algorithm."""

    name: ClassVar[str] = "algorithm"
    config_class: ClassVar[type]
    uses_demos: ClassVar[bool] = False
    """True if the algorithm needs demonstrations (the harness loads the task's default set)."""
    online: ClassVar[bool] = True
    """False for offline learners (BC): the loop then calls ``update(None)`` without collecting."""
    metric_names: ClassVar[tuple[str, ...]] = ()
    """The metrics ``update`` returns, in the order they appear as ``metrics.csv`` columns."""

    def __init__(
        self,
        observation_space: gym.Space,
        action_space: gym.Space,
        config: Any,
        demos: Demonstrations | None = None,
        total_steps: int = 1,
        seed: int = 0,
    ) -> None:
        self.observation_space = observation_space
        self.action_space = action_space
        self.config = config
        self.demos = demos
        self.total_steps = int(total_steps)
        self.seed = seed

    @property
    def rollout_steps(self) -> int:
        """Steps per env between updates."""
        return int(self.config.rollout_steps)

    def act(self, obs: np.ndarray, deterministic: bool = False) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Actions for a batch of raw observations, plus what the rollout should store."""
        raise NotImplementedError

    def value(self, obs: np.ndarray) -> np.ndarray:
        """``V(s)`` for a batch of raw observations."""
        raise NotImplementedError

    def update(self, rollout: Rollout | None) -> dict[str, float]:
        """Learn from one rollout (``None`` for offline learners); return metrics."""
        raise NotImplementedError

    def update_obs_normalizer(self, obs: np.ndarray) -> None:
        """Fold a rollout's raw observations into the normalization statistics."""

    def state_dict(self) -> dict[str, Any]:
        raise NotImplementedError

    def load_state_dict(self, state: dict[str, Any]) -> None:
        raise NotImplementedError
