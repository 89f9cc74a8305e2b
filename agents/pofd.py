"""POfD (Kang, Jie & Feng, ICML 2018): policy optimization from demonstrations, on the PPO core.

GAIL's discriminator and reward ``r_D = -log(1 - D(s, a))`` (``agents.gail``), mixed with the
environment's sparse reward ``r``, in either of the two forms in use:

* ``mix="add"`` (the POfD paper's objective, rewritten as a reshaped reward): ``r + lambda r_D``;
* ``mix="convex"`` (``fiberleif/POfD``'s re-implementation): ``lambda r_D + (1 - lambda) r``.

``lambda`` (the paper's lambda_1) starts at ``pofd_lambda`` and, with ``lambda_decay_steps > 0``,
decays linearly to ``lambda_min`` over that many env steps (whether the paper anneals it is not
confirmed; off by default). The discriminator scores ``(s_t, a_t)``, not ``(s_{t+1}, a_t)`` as the
re-implementation does by mistake.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import gymnasium as gym
import torch

from agents.base import AlgorithmError, setting
from agents.gail import GAIL, GAILConfig
from agents.rollout import Demonstrations, Rollout

MIXES = ("add", "convex")


@dataclass
class POfDConfig(GAILConfig):
    """POfD settings: GAIL's, and how the discriminator reward is mixed with the environment's."""

    pofd_lambda: float = setting(0.1, low=0)
    """Weight lambda of the discriminator reward (fiberleif/POfD's reward_coeff default: 0.1)."""
    mix: str = setting("add", choices=MIXES)
    """``add``: r + lambda r_D (the paper); ``convex``: lambda r_D + (1 - lambda) r (the re-implementation)."""
    lambda_decay_steps: int = setting(0, low=0)
    """Env steps over which lambda decays linearly to ``lambda_min`` (0: constant)."""
    lambda_min: float = setting(0.0, low=0)
    """Floor of lambda's decay."""


def lambda_schedule(step: int, config: POfDConfig) -> float:
    """``lambda`` at env step ``step``: constant, or linear from ``pofd_lambda`` to ``lambda_min``."""
    if config.lambda_decay_steps <= 0:
        return float(config.pofd_lambda)
    frac = min(1.0, step / config.lambda_decay_steps)
    return float(config.pofd_lambda + frac * (config.lambda_min - config.pofd_lambda))


def mix_rewards(env_reward: torch.Tensor, disc_reward: torch.Tensor, lam: float, mix: str) -> torch.Tensor:
    """The reward the update sees (see the module docstring for the two forms)."""
    if mix == "add":
        return env_reward + lam * disc_reward
    if mix == "convex":
        return lam * disc_reward + (1.0 - lam) * env_reward
    raise AlgorithmError(f"unknown mix {mix!r} (valid: {', '.join(MIXES)})")


class POfD(GAIL):
    """POfD: PPO on the sparse reward mixed with GAIL's discriminator reward."""

    name: ClassVar[str] = "pofd"
    config_class: ClassVar[type] = POfDConfig
    metric_names: ClassVar[tuple[str, ...]] = GAIL.metric_names + ("pofd/lambda",)

    def __init__(self, observation_space: gym.Space, action_space: gym.Space, config: POfDConfig | None = None,
                 demos: Demonstrations | None = None, total_steps: int = 1, seed: int = 0) -> None:
        config = config or POfDConfig()
        if config.mix not in MIXES:
            raise AlgorithmError(f"unknown mix {config.mix!r} (valid: {', '.join(MIXES)})")
        if config.mix == "convex" and not 0.0 <= config.pofd_lambda <= 1.0:
            raise AlgorithmError("the convex mix needs 0 <= pofd_lambda <= 1")
        super().__init__(observation_space, action_space, config, demos, total_steps, seed)
        self.lam = lambda_schedule(0, config)

    def update_rewards(self, rollout: Rollout) -> tuple[torch.Tensor, dict[str, float]]:
        self.lam = lambda_schedule(rollout.global_step, self.config)
        disc = self.discriminator_reward(rollout)
        mixed = mix_rewards(rollout.rewards, disc, self.lam, self.config.mix)
        return mixed, {"gail/reward_mean": float(disc.mean()), "pofd/lambda": self.lam}
