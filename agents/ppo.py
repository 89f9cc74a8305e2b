"""PPO with a clipped surrogate: the shared on-policy core.

GAIL, POfD and HYPO are this class with nets and state of their own; they change what the core
does only through the hooks :class:`PPOHooks` declares:

* ``extra_updates``: extra updates per iteration, run before the policy update
  (a discriminator, HYPO's guider);
* ``update_rewards``: the reward the update sees (GAIL's discriminator reward, POfD's mix);
* ``extra_loss``: extra terms in the policy loss (HYPO's KL to the guider);
* and, from acting (:class:`agents.acting.ActorAlgorithm`), ``act_extras`` (per-step arrays the
  rollout stores: HYPO's guider distribution at collection) and ``acting_copies`` (more nets to act with).

One update is one named pipeline, in this order: ``extra_updates``, ``update_rewards``,
``prepare_batch`` (GAE, the flat batch), ``update_epochs`` passes of ``minibatch_step`` (one
gradient step, with ``extra_loss``), ``explained_variance``.

``ppo`` itself trains on the environment's reward alone: the sparse reward as a baseline, the
dense reward as the expert.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from dataclasses import fields as dataclass_fields
from typing import Any, ClassVar

import gymnasium as gym
import torch

from agents.acting import ActorAlgorithm
from agents.base import setting
from agents.nets import Distribution
from agents.optim import FlatAdam
from agents.ppo_loss import GaussianPPOLoss
from agents.rollout import Demonstrations, Rollout, compute_gae


@dataclass
class PPOConfig:
    """PPO settings (defaults: SB3/CleanRL's MuJoCo PPO, with 8 envs x 256 steps = 2048)."""

    rollout_steps: int = setting(256, low=1)
    """Steps per env between updates (batch = rollout_steps x num_envs)."""
    learning_rate: float = setting(3e-4, low=0, low_open=True)
    """Adam step size for actor and critic."""
    anneal_lr: bool = False
    """Decay the learning rate linearly to 0 over the run's budget."""
    adam_eps: float = setting(1e-5, low=0, low_open=True)
    """Adam epsilon."""
    gamma: float = setting(0.99, low=0, high=1)
    """Discount factor."""
    gae_lambda: float = setting(0.95, low=0, high=1)
    """GAE lambda."""
    update_epochs: int = setting(10, low=1)
    """Passes over the batch per update."""
    minibatch_size: int = setting(64, low=1)
    """Transitions per gradient step."""
    clip_coef: float = setting(0.2, low=0, low_open=True)
    """Surrogate clipping range epsilon."""
    clip_vloss: bool = False
    """Clip the value loss around the old values (CleanRL's default; SB3's is off)."""
    norm_adv: bool = True
    """Standardize advantages per minibatch."""
    ent_coef: float = setting(0.0, low=0)
    """Entropy bonus weight."""
    vf_coef: float = setting(0.5, low=0)
    """Value loss weight."""
    max_grad_norm: float = setting(0.5, low=0, low_open=True)
    """Global gradient-norm clip."""
    target_kl: float | None = setting(None, low=0, low_open=True)
    """Stop the epochs early when the approximate KL exceeds this (None: never)."""
    per_dim_ratio: bool = False
    """Clip the ratio per action dimension (HYPO's official code) instead of the joint ratio."""
    average_action_dims: bool = False
    """Average the entropy (and HYPO's KL) over action dimensions instead of summing (HYPO's code)."""
    hidden: tuple[int, ...] = setting((64, 64), items={"low": 1})
    """Hidden layer widths of actor and critic."""
    activation: str = setting("tanh", choices=("tanh", "relu"))
    """Hidden activation: tanh or relu."""
    log_std_init: float = setting(0.0, low=-20, high=20)
    """Initial log standard deviation of the Gaussian policy."""
    tanh_mean: bool = False
    """Squash the Gaussian mean with tanh (HYPO's official policy)."""
    normalize_obs: bool = True
    """Normalize observations with running statistics (saved with the model)."""
    fused_loss: bool = True
    """Gaussian policies: compute the loss's gradient in closed form (agents.ppo_loss; same values, faster)."""


class PPOHooks:
    """What an algorithm on the PPO core may override; the defaults are plain PPO.

    ``PPO.update`` calls ``extra_updates`` once, then ``update_rewards`` once, then ``extra_loss`` on
    every minibatch; the metrics each returns join the update's (declare them in ``metric_names``).
    """

    def extra_updates(self, rollout: Rollout) -> dict[str, float]:
        """Updates run before the policy update (discriminators, guiders); returns metrics."""
        return {}

    def update_rewards(self, rollout: Rollout) -> tuple[torch.Tensor, dict[str, float]]:
        """The reward the update sees, ``[T, N]`` (run without gradients), and its metrics. Default: the
        environment's reward."""
        return rollout.rewards, {}

    def extra_loss(self, batch: dict[str, torch.Tensor], dist: Distribution) -> tuple[torch.Tensor, dict[str, float]]:
        """A term added to one minibatch's policy loss, and its metrics. ``batch`` holds the rollout's
        standard fields and its extras by name; ``dist`` is the actor's distribution on ``batch["obs"]``."""
        return torch.zeros(()), {}


PPO_LOSS_METRICS = ("losses/policy_loss", "losses/value_loss", "losses/entropy", "losses/approx_kl", "losses/clipfrac")
"""The metrics every minibatch step returns, in :meth:`PPO.minibatch_step`'s order."""


class PPO(PPOHooks, ActorAlgorithm):
    """Proximal policy optimization (clipped surrogate, GAE, truncation bootstrapping)."""

    name: ClassVar[str] = "ppo"
    config_class: ClassVar[type] = PPOConfig
    metric_names: ClassVar[tuple[str, ...]] = (
        "losses/policy_loss",
        "losses/value_loss",
        "losses/entropy",
        "losses/approx_kl",
        "losses/clipfrac",
        "losses/explained_variance",
        "charts/learning_rate",
    )
    undefined_metrics: ClassVar[tuple[str, ...]] = ("losses/explained_variance",)

    def __init__(
        self,
        observation_space: gym.Space,
        action_space: gym.Space,
        config: PPOConfig | None = None,
        demos: Demonstrations | None = None,
        total_steps: int = 1,
        seed: int = 0,
    ) -> None:
        config = config or self.config_class()
        super().__init__(observation_space, action_space, config, demos, total_steps, seed)
        self.optimizer = FlatAdam(
            list(self.actor.parameters()) + list(self.critic.parameters()), config.learning_rate, config.adam_eps
        )
        # Divisor of the joint entropy/KL when they are averaged over action dimensions.
        self.action_dims = 1 if self.discrete or not config.average_action_dims else int(action_space.shape[0])
        self.num_updates = 0
        # The closed-form loss stands in for policy_loss/value_loss only where a subclass kept them.
        self.fused_loss = (
            config.fused_loss
            and not self.discrete
            and type(self).policy_loss is PPO.policy_loss
            and type(self).value_loss is PPO.value_loss
        )

    # ---------------------------------------------------------------- learning
    def learning_rate_now(self, global_step: int) -> float:
        c = self.config
        if not c.anneal_lr:
            return c.learning_rate
        return c.learning_rate * max(0.0, 1.0 - global_step / max(1, self.total_steps))

    def policy_loss(
        self, dist: Distribution, actions: torch.Tensor, old_log_probs: torch.Tensor, advantages: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Clipped surrogate loss; returns ``(loss, log_ratio, clipped_fraction)``.

        With ``per_dim_ratio`` the ratio is clipped per action dimension and the loss averaged over
        dimensions (HYPO's official code); otherwise the joint ratio is used (standard PPO).
        """
        eps = self.config.clip_coef
        if self.config.per_dim_ratio and not self.discrete:
            log_ratio = dist.log_prob_per_dim(actions) - old_log_probs
            adv = advantages.unsqueeze(-1)
        else:
            log_ratio = dist.log_prob(actions) - old_log_probs
            adv = advantages
        ratio = log_ratio.exp()
        surrogate = torch.max(-adv * ratio, -adv * torch.clamp(ratio, 1 - eps, 1 + eps))
        clipped = ((ratio - 1.0).abs() > eps).float().mean()
        return surrogate.mean(), log_ratio, clipped

    def value_loss(self, values: torch.Tensor, old_values: torch.Tensor, returns: torch.Tensor) -> torch.Tensor:
        """Half mean squared error, optionally clipped around the old values (CleanRL)."""
        if not self.config.clip_vloss:
            return 0.5 * (values - returns).pow(2).mean()
        eps = self.config.clip_coef
        clipped = old_values + torch.clamp(values - old_values, -eps, eps)
        return 0.5 * torch.max((values - returns).pow(2), (clipped - returns).pow(2)).mean()

    def update(self, rollout: Rollout | None) -> dict[str, float]:
        assert rollout is not None, "PPO learns from rollouts"
        c = self.config
        metrics: dict[str, float] = dict(self.extra_updates(rollout))
        with torch.no_grad():
            rewards, reward_metrics = self.update_rewards(rollout)
        metrics.update(reward_metrics)
        lr = self.learning_rate_now(rollout.global_step)
        self.optimizer.lr = lr
        batch = self.prepare_batch(rollout, rewards)
        size = batch["obs"].shape[0]
        mb = min(c.minibatch_size, size)
        sums: dict[str, float] = {}
        count = 0
        for _ in range(c.update_epochs):
            order = torch.randperm(size)
            shuffled = {key: value[order] for key, value in batch.items()}  # one gather per epoch, then views
            for start in range(0, size - mb + 1, mb):
                step_metrics = self.minibatch_step({key: value[start : start + mb] for key, value in shuffled.items()})
                for key, value in step_metrics.items():
                    sums[key] = sums.get(key, 0.0) + value
                count += 1
            if c.target_kl is not None and step_metrics["losses/approx_kl"] > c.target_kl:
                break
        metrics.update({key: value / max(count, 1) for key, value in sums.items()})
        metrics["losses/explained_variance"] = self.explained_variance(batch)
        metrics["charts/learning_rate"] = lr
        self.num_updates += 1
        self.refresh_acting()
        return metrics

    def prepare_batch(self, rollout: Rollout, rewards: torch.Tensor) -> dict[str, torch.Tensor]:
        """The flat training batch: GAE advantages and returns of ``rewards`` (``[T, N]``, what
        ``update_rewards`` gave), normalized observations (the normalizer is frozen during the update),
        and the rollout's extras."""
        c = self.config
        with torch.no_grad():
            advantages, returns = compute_gae(
                rewards, rollout.values, rollout.next_values, rollout.terminated, rollout.ended,
                c.gamma, c.gae_lambda,
            )
            obs = self.obs_normalizer(rollout.flat("obs"))
            if c.per_dim_ratio and not self.discrete:
                old_log_probs = self.actor(obs).log_prob_per_dim(rollout.flat("actions"))
            else:
                old_log_probs = rollout.flat("log_probs")
        batch = {
            "obs": obs,
            "actions": rollout.flat("actions"),
            "env_actions": rollout.flat("env_actions"),
            "old_log_probs": old_log_probs,
            "old_values": rollout.flat("values"),
            "advantages": advantages.reshape(-1),
            "returns": returns.reshape(-1),
            **{key: rollout.flat(key) for key in rollout.extras},
        }
        if self.discrete:
            batch["actions"] = batch["actions"].reshape(-1)
        return batch

    def minibatch_step(self, minibatch: dict[str, torch.Tensor]) -> dict[str, float]:
        """One gradient step on the clipped surrogate, value loss, entropy and ``extra_loss``."""
        c = self.config
        dist = self.actor(minibatch["obs"])
        adv = minibatch["advantages"]
        if c.norm_adv and adv.numel() > 1:
            adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        new_values = self.critic(minibatch.get("critic_obs", minibatch["obs"]))
        if self.fused_loss:
            loss, pg_loss, v_loss, entropy, log_ratio, clipfrac = GaussianPPOLoss.apply(
                dist.mean, dist.log_std, new_values, minibatch["actions"], minibatch["old_log_probs"], adv,
                minibatch["returns"], minibatch["old_values"], c.clip_coef, c.ent_coef, c.vf_coef,
                c.clip_vloss, c.per_dim_ratio, self.action_dims,
            )
        else:
            pg_loss, log_ratio, clipfrac = self.policy_loss(dist, minibatch["actions"], minibatch["old_log_probs"], adv)
            entropy = dist.entropy().mean() / self.action_dims
            v_loss = self.value_loss(new_values, minibatch["old_values"], minibatch["returns"])
            loss = pg_loss - c.ent_coef * entropy + c.vf_coef * v_loss
        extra, extra_metrics = self.extra_loss(minibatch, dist)
        loss = loss + extra
        self.optimizer.zero_grad()
        loss.backward()
        self.optimizer.clip_grad_norm(c.max_grad_norm)
        self.optimizer.step()
        with torch.no_grad():
            approx_kl = ((log_ratio.exp() - 1) - log_ratio).mean()
            # one conversion for the five (each .item() is a separate call); the same float32 values
            values = torch.stack([pg_loss, v_loss, entropy, approx_kl, clipfrac]).tolist()
        return {
            **dict(zip(PPO_LOSS_METRICS, values, strict=True)),
            **{k: float(v) for k, v in extra_metrics.items()},
        }

    @staticmethod
    def explained_variance(batch: dict[str, torch.Tensor]) -> float:
        """``1 - Var(returns - V) / Var(returns)`` of the values at collection (NaN if returns are constant)."""
        with torch.no_grad():
            var_returns = batch["returns"].var()
            explained = 1.0 - (batch["returns"] - batch["old_values"]).var() / var_returns
            return float(explained) if var_returns > 0 else float("nan")

    # ---------------------------------------------------------------- persistence
    def state_dict(self) -> dict[str, Any]:
        return {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "obs_normalizer": self.obs_normalizer.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "num_updates": self.num_updates,
            "config": asdict(self.config),
            "act_rng": self.act_rng.bit_generator.state,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.obs_normalizer.load_state_dict(state["obs_normalizer"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.num_updates = int(state.get("num_updates", 0))
        if "act_rng" in state:
            self.act_rng.bit_generator.state = state["act_rng"]
        self.refresh_acting()

    @classmethod
    def load_policy(cls, exported: dict[str, Any], observation_space: gym.Space, action_space: gym.Space) -> PPO:
        names = {f.name for f in dataclass_fields(PPOConfig)}
        settings = {k: v for k, v in exported["config"].items() if k in names}  # pickled: tuples stay tuples
        policy = cls._acting_policy(exported, observation_space, action_space, PPOConfig(**settings))
        policy.actor.load_state_dict(exported["actor"])
        policy.obs_normalizer.load_state_dict(exported["obs_normalizer"])
        policy.refresh_acting()
        return policy

    @classmethod
    def _acting_policy(cls, exported: dict[str, Any], observation_space: gym.Space, action_space: gym.Space,
                       config: PPOConfig) -> PPO:
        # Acting needs the PPO core's nets only: an algorithm built on it (HYPO) acts as a PPO with the
        # same net settings, without its demos.
        return PPO(observation_space, action_space, config)

