"""LOGO (Rengarajan et al., ICLR 2022): learning guidance from offline demonstrations, two TRPO steps.

Per iteration (as ``DesikRengarajan/LOGO``'s ``update_params``):

1. the discriminator ``D(s, a)`` (demos labelled 1, the rollout's executed actions 0; one Adam step on
   the whole rollout against the whole demo set, as LOGO's) and the demo reward ``-log(1 - D)``
   (LOGO writes ``-log D_policy`` with the labels the other way round: the same reward);
2. two critics fitted by L-BFGS with an L2 penalty: ``V`` on the sparse reward and ``V_demo`` on the
   demo reward; GAE advantages of each, standardized;
3. policy improvement: a TRPO step on the sparse reward's advantage, ``KL(pi_k || pi) <= max_kl``;
4. policy guidance: a TRPO step on the demo reward's advantage (importance ratio against ``pi_k``,
   the policy that collected the rollout) with ``KL(pi_{k+1/2} || pi) <= delta_k``, skipped once
   ``delta_k <= delta_off``;
5. ``delta``: after ``delta_warmup`` iterations, ``delta <- max(delta_min, delta_decay * delta)``
   whenever this iteration's mean training return beats the mean of the previous ``delta_window``.

Differences from LOGO's code, deliberate: GAE stops at time limits and bootstraps from the true final
observation (LOGO's sampler bootstraps from the next episode's first state there); observations are
normalized (the learner core every algorithm shares on a domain); the rollout is the shared 8 x 512
steps (LOGO: 20,000 per iteration), so ``delta_warmup`` and the decay count our iterations; nets are
64-64 (LOGO: 128-128) and float32.
"""

from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch

from agents.acting import ActorAlgorithm
from agents.base import AlgorithmError, setting
from agents.gail import SADiscriminator, discriminator_loss, gail_reward
from agents.nets import Critic, NumpyMLP, discriminator_step
from agents.optim import FlatAdam
from agents.rollout import Demonstrations, Rollout, compute_gae
from agents.trpo import trpo_step


@dataclass
class LOGOConfig:
    """LOGO settings. The first block is the learner core every on-policy algorithm shares on a domain."""

    rollout_steps: int = setting(512, low=1)
    """Steps per env between updates."""
    gamma: float = setting(0.995, low=0, high=1)
    """Discount factor."""
    gae_lambda: float = setting(0.97, low=0, high=1)
    """GAE lambda."""
    norm_adv: bool = True
    """Standardize each advantage over the rollout (LOGO's estimate_advantages)."""
    hidden: tuple[int, ...] = setting((64, 64), items={"low": 1})
    """Hidden widths of the policy and both critics."""
    activation: str = setting("tanh", choices=("tanh", "relu"))
    """Hidden activation: tanh or relu."""
    log_std_init: float = setting(0.0, low=-20, high=20)
    """Initial log-std of the Gaussian (LOGO: 0)."""
    tanh_mean: bool = False
    """Squash the Gaussian mean with tanh."""
    normalize_obs: bool = True
    """Normalize observations by running statistics (LOGO: none)."""
    # --- TRPO
    max_kl: float = setting(0.01, low=0, low_open=True)
    """Trust region of the improvement step (LOGO: 0.01)."""
    damping: float = setting(0.01, low=0)
    """Fisher damping (LOGO: 0.01)."""
    cg_iters: int = setting(10, low=1)
    """Conjugate-gradient iterations."""
    backtracks: int = setting(10, low=1)
    """Line-search halvings."""
    accept_ratio: float = setting(0.1, low=0, high=1)
    """Line search: least actual/expected improvement."""
    critic_iters: int = setting(25, low=1)
    """L-BFGS iterations per critic fit (LOGO: 25)."""
    critic_l2: float = setting(1e-3, low=0)
    """L2 penalty of the critic fit (LOGO: 1e-3)."""
    # --- guidance
    delta_0: float = setting(0.01, low=0, low_open=True)
    """Initial trust region delta of the guidance step (LOGO's Hopper: 0.01)."""
    delta_decay: float = setting(0.95, low=0, high=1, low_open=True)
    """delta <- delta * delta_decay when the return improved (LOGO: 0.95)."""
    delta_warmup: int = setting(50, low=0)
    """Iterations before delta may decay (LOGO's K_delta: 50)."""
    delta_window: int = setting(10, low=1)
    """Previous iterations whose mean return the current one must beat (LOGO: 10)."""
    delta_min: float = setting(5e-7, low=0)
    """Floor of delta (LOGO: 5e-7)."""
    delta_off: float = setting(6e-7, low=0)
    """The guidance step is skipped once delta is at or below this (LOGO: 6e-7)."""
    disc_hidden: tuple[int, ...] = setting((64, 64), items={"low": 1})
    """Discriminator hidden widths (tanh)."""
    disc_lr: float = setting(3e-4, low=0, low_open=True)
    """Discriminator Adam step size (LOGO: 3e-4)."""
    disc_steps: int = setting(1, low=0)
    """Discriminator steps per iteration, each on the whole rollout and the whole demo set (LOGO: 1)."""


def delta_update(delta: float, iteration: int, current_return: float, recent: list[float],
                 config: LOGOConfig) -> float:
    """LOGO's schedule: decay by ``delta_decay`` (floored) once past the warm-up, when the current
    mean training return beats the mean of the ``recent`` ones."""
    if iteration < config.delta_warmup or not recent or not np.isfinite(current_return):
        return delta
    if current_return > float(np.mean(recent)):
        return max(config.delta_min, delta * config.delta_decay)
    return delta


class LOGO(ActorAlgorithm):
    """LOGO: TRPO on the sparse reward, then a TRPO step toward the demos in a shrinking trust region."""

    name: ClassVar[str] = "logo"
    config_class: ClassVar[type] = LOGOConfig
    uses_demos: ClassVar[bool] = True
    metric_names: ClassVar[tuple[str, ...]] = (
        "losses/value_loss", "losses/entropy", "logo/improve_kl", "logo/guide_kl", "logo/delta",
        "logo/improve_accepted", "logo/guide_accepted", "logo/demo_reward_mean", "logo/train_return",
        "disc/loss", "disc/acc_demo", "disc/acc_agent",
    )
    undefined_metrics: ClassVar[tuple[str, ...]] = ("logo/train_return",)

    def __init__(self, observation_space: gym.Space, action_space: gym.Space, config: LOGOConfig | None = None,
                 demos: Demonstrations | None = None, total_steps: int = 1, seed: int = 0) -> None:
        config = config or LOGOConfig()
        # Without demos it is a policy being loaded: it acts but cannot train.
        super().__init__(observation_space, action_space, config, demos, total_steps, seed)
        c = config
        self.critic_demo = Critic(self.obs_dim, c.hidden, c.activation)
        self.disc = SADiscriminator(self.obs_dim, action_space, c.disc_hidden)
        self.disc_optimizer = FlatAdam(list(self.disc.parameters()), c.disc_lr)
        self.delta = float(c.delta_0)
        self.iteration = 0
        self.recent_returns: deque[float] = deque(maxlen=c.delta_window)
        self.episode_acc: np.ndarray | None = None

    # ---------------------------------------------------------------- acting
    def acting_copies(self) -> dict[str, Any]:
        return {**super().acting_copies(), "critic_demo": NumpyMLP(self.critic_demo.net)}

    def act_extras(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """The demo critic's value rides along as a per-step extra (its GAE needs it)."""
        return {"value_demo": self.frozen()["critic_demo"](x)[:, 0]}

    def value_demo(self, obs: np.ndarray) -> np.ndarray:
        return self.frozen()["critic_demo"](self.normalized(obs))[:, 0]

    # ---------------------------------------------------------------- learning
    def update(self, rollout: Rollout | None) -> dict[str, float]:
        if rollout is None:
            raise AlgorithmError("LOGO learns from rollouts")
        self.require_demos()
        c = self.config
        metrics = self.update_discriminator(rollout)
        obs = self.obs_normalizer(rollout.flat("obs"))
        actions = rollout.flat("actions")
        if self.discrete:
            actions = actions.reshape(-1).long()
        with torch.no_grad():
            demo_reward = gail_reward(self.disc(obs, rollout.flat("env_actions"))).reshape(rollout.rewards.shape)
            adv, ret = compute_gae(rollout.rewards, rollout.values, rollout.next_values, rollout.terminated,
                                   rollout.ended, c.gamma, c.gae_lambda)
            values_demo = rollout.extras["value_demo"]
            next_demo = rollout.next_values_of(values_demo, self.value_demo)
            adv_demo, ret_demo = compute_gae(demo_reward, values_demo, next_demo, rollout.terminated, rollout.ended,
                                             c.gamma, c.gae_lambda)
            adv, adv_demo = adv.reshape(-1), adv_demo.reshape(-1)
            if c.norm_adv:
                adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                adv_demo = (adv_demo - adv_demo.mean()) / (adv_demo.std() + 1e-8)
            old_log_probs = rollout.flat("log_probs")
            pi_k = self.actor(obs).detach()
        metrics["losses/value_loss"] = self.fit_critic(self.critic, obs, ret.reshape(-1))
        self.fit_critic(self.critic_demo, obs, ret_demo.reshape(-1))
        params = list(self.actor.parameters())

        def surrogate(advantages: torch.Tensor):
            return lambda: -(torch.exp(self.actor(obs).log_prob(actions) - old_log_probs) * advantages).mean()

        improve = trpo_step(params, surrogate(adv), lambda: pi_k.kl(self.actor(obs)).mean(), c.max_kl, c.damping,
                            c.cg_iters, c.backtracks, c.accept_ratio)
        guide_kl, guide_ok = 0.0, 0.0
        if self.delta > c.delta_off:
            with torch.no_grad():
                pi_half = self.actor(obs).detach()
            guide = trpo_step(params, surrogate(adv_demo), lambda: pi_half.kl(self.actor(obs)).mean(), self.delta,
                              c.damping, c.cg_iters, c.backtracks, c.accept_ratio)
            guide_kl, guide_ok = guide.kl, float(guide.accepted)
        train_return = self._episode_returns(rollout)
        self.delta = delta_update(self.delta, self.iteration, train_return, list(self.recent_returns), c)
        if np.isfinite(train_return):
            self.recent_returns.append(train_return)
        self.iteration += 1
        with torch.no_grad():
            entropy = float(self.actor(obs).entropy().mean())
        self.refresh_acting()
        metrics.update({
            "losses/entropy": entropy, "logo/improve_kl": improve.kl, "logo/guide_kl": guide_kl,
            "logo/delta": self.delta, "logo/improve_accepted": float(improve.accepted),
            "logo/guide_accepted": guide_ok, "logo/demo_reward_mean": float(demo_reward.mean()),
            "logo/train_return": train_return,
        })
        return metrics

    def update_discriminator(self, rollout: Rollout) -> dict[str, float]:
        agent_obs = self.obs_normalizer(rollout.flat("obs"))
        agent_actions = rollout.flat("env_actions")
        demo_obs = self.obs_normalizer(self.demo_obs)
        metrics: dict[str, float] = {}
        for _ in range(self.config.disc_steps):
            logits_d = self.disc(demo_obs, self.demo_actions)
            logits_a = self.disc(agent_obs, agent_actions)
            loss = discriminator_loss(logits_d, logits_a)
            metrics = discriminator_step(self.disc_optimizer, loss, logits_d, logits_a)
        return metrics

    def fit_critic(self, critic: Critic, obs: torch.Tensor, returns: torch.Tensor) -> float:
        """L-BFGS on the mean squared error plus an L2 penalty (LOGO's critic fit); returns the MSE."""
        optimizer = torch.optim.LBFGS(critic.parameters(), max_iter=self.config.critic_iters,
                                      line_search_fn="strong_wolfe")

        def closure() -> torch.Tensor:
            optimizer.zero_grad()
            loss = (critic(obs) - returns).pow(2).mean()
            loss = loss + self.config.critic_l2 * sum(p.pow(2).sum() for p in critic.parameters())
            loss.backward()
            return loss

        optimizer.step(closure)
        with torch.no_grad():
            return float((critic(obs) - returns).pow(2).mean())

    def _episode_returns(self, rollout: Rollout) -> float:
        """Mean sparse return of the episodes that ended in this rollout (NaN if none did)."""
        rewards, ended = rollout.rewards.numpy(), rollout.ended.numpy().astype(bool)
        if self.episode_acc is None:
            self.episode_acc = np.zeros(rewards.shape[1])
        finished = []
        for t in range(rewards.shape[0]):
            self.episode_acc += rewards[t]
            for i in np.nonzero(ended[t])[0]:
                finished.append(self.episode_acc[i])
                self.episode_acc[i] = 0.0
        return float(np.mean(finished)) if finished else float("nan")

    # ---------------------------------------------------------------- persistence
    def state_dict(self) -> dict[str, Any]:
        return {
            "actor": self.actor.state_dict(), "critic": self.critic.state_dict(),
            "critic_demo": self.critic_demo.state_dict(), "disc": self.disc.state_dict(),
            "disc_optimizer": self.disc_optimizer.state_dict(), "obs_normalizer": self.obs_normalizer.state_dict(),
            "delta": self.delta, "iteration": self.iteration, "recent_returns": list(self.recent_returns),
            "episode_acc": None if self.episode_acc is None else self.episode_acc.copy(),
            "act_rng": self.act_rng.bit_generator.state, "config": asdict(self.config),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for name in ("actor", "critic", "critic_demo", "disc", "obs_normalizer"):
            getattr(self, name).load_state_dict(state[name])
        self.disc_optimizer.load_state_dict(state["disc_optimizer"])
        self.delta, self.iteration = float(state["delta"]), int(state["iteration"])
        self.recent_returns = deque(state["recent_returns"], maxlen=self.config.delta_window)
        self.episode_acc = state["episode_acc"]
        self.act_rng.bit_generator.state = state["act_rng"]
        self.refresh_acting()

    @classmethod
    def load_policy(cls, exported: dict[str, Any], observation_space: gym.Space, action_space: gym.Space):
        from agents.ppo import PPO

        # LOGO's actor and normalizer are the PPO core's: it acts as a PPO with the same net settings.
        return PPO.load_policy(exported, observation_space, action_space)

