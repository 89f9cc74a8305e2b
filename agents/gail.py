"""GAIL (Ho & Ermon 2016) on the shared PPO core: imitation by a state-action discriminator.

Per iteration (``extra_updates``): ``disc_steps`` steps of a discriminator ``D(s, a) = sigmoid(logit)``
trained with binary cross-entropy on logits, demo samples labelled 1 and the rollout's (executed)
agent samples labelled 0. The policy then learns (``update_rewards``) from ``-log(1 - D(s, a))``, the
discriminator's reward after its update; the environment's reward is not used. Switches, both off by
default: a gradient penalty on the discriminator's input (WGAN-GP style, toward 0 at the demos) and a
Bernoulli-entropy bonus of its output (``fiberleif/POfD``'s ``entcoeff``).

POfD (``agents.pofd``) is this class with the environment reward mixed back in.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import torch
from torch import nn
from torch.nn import functional as F

from agents.base import setting
from agents.nets import action_feature_dim, action_features, discriminator_step, mlp
from agents.optim import FlatAdam
from agents.ppo import PPO, PPOConfig
from agents.rollout import Demonstrations, Rollout


@dataclass
class GAILConfig(PPOConfig):
    """GAIL settings: the PPO core's (shared with every learner on a domain) and the discriminator's."""

    disc_hidden: tuple[int, ...] = setting((64, 64), items={"low": 1})
    """Discriminator hidden widths (tanh)."""
    disc_lr: float = setting(3e-4, low=0, low_open=True)
    """Discriminator Adam step size."""
    disc_steps: int = setting(10, low=0)
    """Discriminator gradient steps per iteration."""
    disc_batch_size: int = setting(256, low=1)
    """Demo and agent samples per discriminator step (each)."""
    grad_penalty: float = setting(0.0, low=0)
    """Weight of a gradient penalty on the discriminator's input at demo samples (0: off)."""
    disc_entropy_coef: float = setting(0.0, low=0)
    """Weight of the Bernoulli entropy of D subtracted from its loss (fiberleif/POfD: 1e-3; 0: off)."""


class SADiscriminator(nn.Module):
    """``logit D(s, a)``: observations (already normalized) and action features (one-hot if Discrete)."""

    def __init__(self, obs_dim: int, action_space: gym.Space, hidden: tuple[int, ...]):
        super().__init__()
        self.action_space = action_space
        self.net = mlp(obs_dim + action_feature_dim(action_space), hidden, 1, "tanh", out_gain=1.0)

    def forward(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([obs, action_features(actions, self.action_space)], -1)).squeeze(-1)


def discriminator_loss(logits_demo: torch.Tensor, logits_agent: torch.Tensor) -> torch.Tensor:
    """Binary cross-entropy on logits, demos labelled 1, agent samples 0 (each set's mean, summed)."""
    return (F.binary_cross_entropy_with_logits(logits_demo, torch.ones_like(logits_demo))
            + F.binary_cross_entropy_with_logits(logits_agent, torch.zeros_like(logits_agent)))


def bernoulli_entropy(logits: torch.Tensor) -> torch.Tensor:
    """Mean entropy of ``Bernoulli(sigmoid(logits))``."""
    p = torch.sigmoid(logits)
    return (-(p * F.logsigmoid(logits) + (1 - p) * F.logsigmoid(-logits))).mean()


def gail_reward(logits: torch.Tensor) -> torch.Tensor:
    """``-log(1 - D) = softplus(logit)``: positive, larger where D takes the sample for a demo."""
    return F.softplus(logits)


class GAIL(PPO):
    """GAIL: PPO on the reward -log(1 - D(s, a)) of a demos-vs-agent discriminator."""

    name: ClassVar[str] = "gail"
    config_class: ClassVar[type] = GAILConfig
    uses_demos: ClassVar[bool] = True
    metric_names: ClassVar[tuple[str, ...]] = PPO.metric_names + (
        "disc/loss", "disc/acc_demo", "disc/acc_agent", "gail/reward_mean",
    )

    def __init__(self, observation_space: gym.Space, action_space: gym.Space, config: GAILConfig | None = None,
                 demos: Demonstrations | None = None, total_steps: int = 1, seed: int = 0) -> None:
        config = config or self.config_class()
        super().__init__(observation_space, action_space, config, demos, total_steps, seed)
        self.require_demos()
        # The discriminator has random streams of its own (init and sampling), so the PPO core draws
        # exactly what it would without it: POfD with lambda 0 is PPO, to the digit.
        with torch.random.fork_rng():
            torch.manual_seed(int(seed) + 7_777)
            self.disc = SADiscriminator(self.actor_input_dim, self.action_space, config.disc_hidden)
        self.disc_rng = torch.Generator().manual_seed(int(seed) + 8_888)
        self.disc_optimizer = FlatAdam(list(self.disc.parameters()), config.disc_lr)

    def discriminator_reward(self, rollout: Rollout) -> torch.Tensor:
        """``-log(1 - D(s, a))`` of every rollout step, ``[T, N]`` (executed actions; ``[T, N, n_agents]`` on a
        team's rollout, 0 where the agent could not act)."""
        obs, actions, shape, could_act = self.rollout_rows(rollout)
        with torch.no_grad():
            logits = self.disc(self.actor_view(self.obs_normalizer(obs)), actions)
        reward = gail_reward(logits)
        if could_act is not None:
            reward = reward * could_act
        return reward.reshape(shape)

    # ---------------------------------------------------------------- the PPO core's hooks
    def extra_updates(self, rollout: Rollout) -> dict[str, float]:
        return self.update_discriminator(rollout)

    def update_rewards(self, rollout: Rollout) -> tuple[torch.Tensor, dict[str, float]]:
        reward = self.discriminator_reward(rollout)
        return reward, {"gail/reward_mean": float(reward.mean())}

    def update_discriminator(self, rollout: Rollout) -> dict[str, float]:
        c = self.config
        agent_obs, agent_actions, _ = self.agent_transitions(rollout)
        agent_obs = self.actor_view(self.obs_normalizer(agent_obs))
        metrics: dict[str, float] = {}
        for _ in range(c.disc_steps):
            d_idx = torch.randint(0, len(self.demo_obs), (c.disc_batch_size,), generator=self.disc_rng)
            a_idx = torch.randint(0, len(agent_obs), (c.disc_batch_size,), generator=self.disc_rng)
            demo_obs = self.actor_view(self.obs_normalizer(self.demo_obs[d_idx]))
            demo_act = self.demo_actions[d_idx]
            if c.grad_penalty > 0:
                demo_obs = demo_obs.clone().requires_grad_(True)
            logits_d = self.disc(demo_obs, demo_act)
            logits_a = self.disc(agent_obs[a_idx], agent_actions[a_idx])
            loss = discriminator_loss(logits_d, logits_a)
            if c.disc_entropy_coef > 0:
                loss = loss - c.disc_entropy_coef * bernoulli_entropy(torch.cat([logits_d, logits_a]))
            if c.grad_penalty > 0:
                (grad,) = torch.autograd.grad(logits_d.sum(), demo_obs, create_graph=True)
                loss = loss + c.grad_penalty * grad.pow(2).sum(-1).mean()
            metrics = discriminator_step(self.disc_optimizer, loss, logits_d, logits_a)
        return metrics

    # ---------------------------------------------------------------- persistence
    def state_dict(self) -> dict[str, Any]:
        state = super().state_dict()
        state.update(disc=self.disc.state_dict(), disc_optimizer=self.disc_optimizer.state_dict(),
                     disc_rng=self.disc_rng.get_state())
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self.disc.load_state_dict(state["disc"])
        self.disc_optimizer.load_state_dict(state["disc_optimizer"])
        self.disc_rng.set_state(state["disc_rng"])
