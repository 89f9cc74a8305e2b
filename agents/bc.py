"""Behaviour cloning: maximum likelihood of the demos' actions, offline.

The policy is the actor every learner acts with (``agents.acting``: Gaussian with a
state-independent log-std for Box actions, categorical for Discrete); it sees observations and
actions only. Observations are normalized with the demos' own statistics, fixed at the start and
saved with the model. The training loop calls ``update(None)``; each call is ``rollout_steps``
gradient steps (``steps_per_update``), so a BC curve is over gradient steps, evaluated like every
other learner's (deterministic, dense reward).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, ClassVar

import gymnasium as gym
import torch

from agents.acting import ActorAlgorithm
from agents.base import setting
from agents.optim import FlatAdam
from agents.rollout import Demonstrations


@dataclass
class BCConfig:
    """BC settings (the actor's net settings are the PPO core's names)."""

    hidden: tuple[int, ...] = setting((64, 64), items={"low": 1})
    """Actor hidden widths."""
    activation: str = setting("tanh", choices=("tanh", "relu"))
    """Hidden activation: tanh or relu."""
    log_std_init: float = setting(0.0, low=-20, high=20)
    """Initial log-std of the Gaussian (Box actions)."""
    tanh_mean: bool = False
    """Squash the Gaussian mean with tanh."""
    normalize_obs: bool = True
    """Normalize observations with the demos' mean and std (fixed, saved with the model)."""
    learning_rate: float = setting(1e-3, low=0, low_open=True)
    """Adam step size."""
    batch_size: int = setting(256, low=1)
    """Demo transitions per gradient step."""
    steps_per_update: int = setting(100, low=1)
    """Gradient steps per ``update`` call (the loop's unit; the budget counts gradient steps)."""
    fit_std: bool = True
    """Fit the Gaussian's log-std too (maximum likelihood); False fits the mean only."""


class BC(ActorAlgorithm):
    """Behaviour cloning on the demos (offline; observations and actions only)."""

    name: ClassVar[str] = "bc"
    config_class: ClassVar[type] = BCConfig
    uses_demos: ClassVar[bool] = True
    online: ClassVar[bool] = False
    metric_names: ClassVar[tuple[str, ...]] = ("bc/loss", "bc/action_error", "charts/learning_rate")

    def __init__(self, observation_space: gym.Space, action_space: gym.Space, config: BCConfig | None = None,
                 demos: Demonstrations | None = None, total_steps: int = 1, seed: int = 0) -> None:
        config = config or BCConfig()
        # Without demos it is a policy being loaded (load_policy): it acts but cannot train.
        super().__init__(observation_space, action_space, config, demos, total_steps, seed)
        fitted = [p for name, p in self.actor.named_parameters() if name != "log_std" or config.fit_std]
        self.optimizer = FlatAdam(fitted, config.learning_rate)
        self.sample_rng = torch.Generator().manual_seed(int(seed))
        if self.demo_obs is not None and self.demo_actions is not None:
            if self.discrete:
                self.demo_actions = self.demo_actions.reshape(-1).long()  # the categorical's class indices
            self.obs_normalizer.update(self.demo_obs)

    @property
    def rollout_steps(self) -> int:
        return int(self.config.steps_per_update)

    # ---------------------------------------------------------------- learning
    def bc_loss(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Negative log-likelihood of the demo actions (joint over action dimensions), batch mean."""
        return -self.actor(self.actor_view(self.obs_normalizer(obs))).log_prob(actions).mean()

    def update(self, rollout: Any = None) -> dict[str, float]:
        demo_obs, demo_actions = self.require_demos()
        c = self.config
        loss = torch.zeros(())
        for _ in range(c.steps_per_update):
            idx = torch.randint(0, len(demo_obs), (c.batch_size,), generator=self.sample_rng)
            loss = self.bc_loss(demo_obs[idx], demo_actions[idx])
            self.optimizer.zero_grad()
            loss.backward()
            self.optimizer.step()
        self.refresh_acting()
        with torch.no_grad():
            mode = self.actor(self.actor_view(self.obs_normalizer(demo_obs))).mode()
            if self.discrete:
                error = float((mode != demo_actions).float().mean())  # the share of actions missed
            else:
                error = float((mode - demo_actions).abs().mean())
        return {"bc/loss": float(loss.detach()), "bc/action_error": error, "charts/learning_rate": c.learning_rate}

    # ---------------------------------------------------------------- persistence
    def state_dict(self) -> dict[str, Any]:
        return {"actor": self.actor.state_dict(), "obs_normalizer": self.obs_normalizer.state_dict(),
                "optimizer": self.optimizer.state_dict(), "sample_rng": self.sample_rng.get_state(),
                "act_rng": self.act_rng.bit_generator.state, "config": asdict(self.config)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.actor.load_state_dict(state["actor"])
        self.obs_normalizer.load_state_dict(state["obs_normalizer"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.sample_rng.set_state(state["sample_rng"])
        self.act_rng.bit_generator.state = state["act_rng"]
        self.refresh_acting()

    @classmethod
    def load_policy(cls, exported: dict[str, Any], observation_space: gym.Space, action_space: gym.Space) -> BC:
        policy = cls(observation_space, action_space, BCConfig(**exported["config"]))
        policy.actor.load_state_dict(exported["actor"])
        policy.obs_normalizer.load_state_dict(exported["obs_normalizer"])
        policy.refresh_acting()
        return policy
