"""HYPO: Hybrid Policy Optimization from Imperfect Demonstrations (Yang et al., NeurIPS 2023).

Four parts, on the shared PPO core (``agents.ppo``, through its hooks):

1. a discriminator ``d(s, a, log pi_b(a|s))`` with a positive-unlabeled loss, demos positive and a
   buffer of the agent's recent transitions unlabeled (:func:`pu_loss`; ``extra_updates``);
2. a guider ``pi_b``: behaviour cloning on both, weighted by ``F(d)`` on demos and ``G(d)`` on the
   agent's samples (:func:`guider_weights`; ``extra_updates``);
3. the agent: PPO on the sparse reward plus ``C(t) * KL(pi_agent || pi_b)`` (``extra_loss``; the KL
   target is stored per step by ``act_extras``);
4. two schedules: the class prior eta rises, the KL weight C falls (:func:`eta_schedule`,
   :func:`kl_coef_schedule`).

Where the paper and the authors' code differ, a config switch chooses (``weight_mode``,
``per_dim_ratio``, ``average_action_dims``, ``kl_target``, ``guider_pretrain_steps``, ``nnpu``, the
weight scales). Every default that departs from either, with the switch that restores it and why,
is listed in ``docs/hypo.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from agents.base import AlgorithmError, setting
from agents.nets import (
    DiagGaussian,
    Distribution,
    NumpyActor,
    action_feature_dim,
    action_features,
    discriminator_step,
    distribution_from_params,
    mlp,
)
from agents.optim import FlatAdam
from agents.ppo import PPO, PPOConfig
from agents.rollout import Demonstrations, Rollout

WEIGHT_MODES = ("batch_mean", "per_sample")
KL_TARGETS = ("collection", "fresh")
KL_STDS = ("guider", "agent")


@dataclass
class HYPOConfig(PPOConfig):
    """HYPO settings on PPO's. The PPO-core numbers every sparse-reward learner shares (the authors' gamma,
    lambda, rollout 4096 = 8 envs x 512, minibatch, entropy, clip) are set by the harness's learner-core
    presets, not here; the rest (learning rates, step counts, schedules, weights, nets' widths) are the
    authors'. The defaults that depart from their code
    (pre-training, agent log-std, observation normalization, no tanh mean, joint ratio, per-minibatch
    advantages, one optimizer, orthogonal init, ...) are listed in ``docs/hypo.md`` with their switches.
    """

    # --- discriminator
    disc_hidden: tuple[int, ...] = setting((64, 64), items={"low": 1})
    """Discriminator hidden widths."""
    disc_lr: float = setting(3e-4, low=0, low_open=True)
    """Discriminator Adam step size."""
    disc_steps: int = setting(10, low=0)
    """Discriminator gradient steps per iteration."""
    batch_size: int = setting(256, low=1)
    """Demo and agent samples per discriminator / guider step (each)."""
    nnpu: bool = False
    """Non-negative PU correction (Kiryo et al. 2017) of the discriminator loss (authors: off)."""
    eta_min: float = setting(0.2, low=0, high=1, high_open=True)
    """Class prior eta at the start."""
    eta_max: float = setting(0.8, low=0, high=1, high_open=True)
    """Class prior eta at the end of its schedule."""
    eta_steps: int = setting(500_000, low=1)
    """eta = clip(eta_max * step / eta_steps, eta_min, eta_max)."""
    agent_buffer_rollouts: int = setting(20, low=1)
    """Rollouts the unlabeled agent buffer B keeps."""
    # --- guider
    guider_lr: float = setting(1e-3, low=0, low_open=True)
    """Guider Adam step size."""
    guider_steps: int = setting(20, low=0)
    """Guider gradient steps per iteration."""
    alpha: float = setting(6.0, low=0)
    """alpha in F(d) = alpha - eta / (d (1 - d))."""
    weight_mode: str = setting("batch_mean", choices=WEIGHT_MODES)
    """batch_mean: F, G of the batch-mean d (authors' code); per_sample: per transition (paper)."""
    demo_weight_scale: float = setting(10.0, low=0, low_open=True)
    """F is divided by this and clamped at 0 (authors: 10)."""
    agent_weight_scale: float = setting(3.0, low=0, low_open=True)
    """G is divided by this (authors: 3)."""
    d_clip_low: float = setting(0.1, low=0, high=1, low_open=True, high_open=True)
    """Lower clip of d where it weights the guider."""
    d_clip_high: float = setting(0.9, low=0, high=1, low_open=True, high_open=True)
    """Upper clip of d where it weights the guider."""
    guider_pretrain_steps: int = setting(2000, low=0)
    """BC steps on the demos before training (authors: 0); the agent then starts from the guider."""
    pretrain_fits_std: bool = False
    """Pre-training also fits the guider's log-std (it shrinks to the demo noise, and the KL term then
    collapses the agent's exploration); False fits the mean only and keeps the initial log-std."""
    agent_from_guider: bool = True
    """Start the agent's actor from the guider's weights (authors: yes)."""
    agent_log_std: float | None = setting(-0.5, low=-20, high=20)
    """Log-std the agent starts with after copying the guider (None: the guider's own)."""
    # --- agent
    kl_coef: float = setting(1.0, low=0)
    """C at step 0 of C(t) = max(kl_coef * (1 - t / kl_steps), kl_min)."""
    kl_min: float = setting(0.02, low=0)
    """Floor of C."""
    kl_steps: int = setting(500_000, low=1)
    """Steps over which C decays to its floor."""
    kl_target: str = setting("collection", choices=KL_TARGETS)
    """Guider the KL pulls toward: as at collection (authors) or fresh after this iteration's update."""
    kl_std: str = setting("guider", choices=KL_STDS)
    """Std of the KL target: the guider's (paper, authors) or the agent's own (the KL moves the mean only)."""

    setting_constraints: ClassVar[tuple[tuple[str, str, str], ...]] = (
        ("d_clip_low", "<", "d_clip_high"), ("eta_min", "<=", "eta_max"))
    """Pairs of settings checked together before a run starts (``hypo_bench.ranges``), besides each one's range."""


# ------------------------------------------------------------------------------------------
# The pieces of math, as functions (unit-tested against hand-computed values).
def pu_loss(logits_demo: torch.Tensor, logits_agent: torch.Tensor, eta: float, nnpu: bool = False) -> torch.Tensor:
    """Positive-unlabeled logistic loss ``eta E_D[-log d] + E_B[-log(1-d)] - eta E_D[-log(1-d)]``.

    ``d = sigmoid(logit)``. With ``nnpu``, a negative unlabeled-risk part is not minimized but
    pushed back toward 0 (the non-negative PU estimator's gradient step).
    """
    positive = F.softplus(-logits_demo).mean()  # E_D[-log d]
    unlabeled = F.softplus(logits_agent).mean() - eta * F.softplus(logits_demo).mean()
    if nnpu and unlabeled.item() < 0:
        return -unlabeled
    return eta * positive + unlabeled


def demo_weight(d: torch.Tensor, eta: float, alpha: float) -> torch.Tensor:
    """``F(d) = alpha - eta / (d (1 - d))``."""
    return alpha - eta / (d * (1.0 - d))


def agent_weight(d: torch.Tensor) -> torch.Tensor:
    """``G(d) = 1 / (1 - d)``."""
    return 1.0 / (1.0 - d)


def guider_weights(
    d_demo: torch.Tensor, d_agent: torch.Tensor, eta: float, config: HYPOConfig
) -> tuple[torch.Tensor, torch.Tensor]:
    """Weights of the guider's BC terms on demo and agent samples.

    d is clipped to [d_clip_low, d_clip_high]; F is divided by ``demo_weight_scale`` and clamped
    at 0, G divided by ``agent_weight_scale``. ``batch_mean`` gives one scalar per set (from the
    batch-mean d, as the authors' code), ``per_sample`` one weight per transition (the paper).
    """
    lo, hi = config.d_clip_low, config.d_clip_high
    d_demo, d_agent = d_demo.clamp(lo, hi), d_agent.clamp(lo, hi)
    if config.weight_mode == "batch_mean":
        d_demo, d_agent = d_demo.mean(), d_agent.mean()
    w_demo = torch.clamp(demo_weight(d_demo, eta, config.alpha) / config.demo_weight_scale, min=0.0)
    w_agent = agent_weight(d_agent) / config.agent_weight_scale
    return w_demo, w_agent


def eta_schedule(step: int, config: HYPOConfig) -> float:
    """``eta = clip(eta_max * step / eta_steps, eta_min, eta_max)``."""
    return float(np.clip(config.eta_max * step / max(1, config.eta_steps), config.eta_min, config.eta_max))


def kl_coef_schedule(step: int, config: HYPOConfig) -> float:
    """``C(t) = max(kl_coef * (1 - t / kl_steps), kl_min)``."""
    return float(max(config.kl_coef * (1.0 - step / max(1, config.kl_steps)), config.kl_min))


def log_prob_features(dist: Distribution, actions: torch.Tensor) -> torch.Tensor:
    """``log pi_b(a|s)`` per action dimension (``[B, act_dim]``; ``[B, 1]`` for categorical).

    Clamped below at -20 so that actions far outside the guider's support do not produce
    unbounded inputs.
    """
    return dist.log_prob_per_dim(actions).clamp(min=-20.0)


class Discriminator(nn.Module):
    """``d(s, a, log pi_b(a|s))`` as a logit."""

    def __init__(self, obs_dim: int, action_space: gym.Space, hidden: tuple[int, ...]):
        super().__init__()
        act_dim = action_feature_dim(action_space)
        lp_dim = 1 if isinstance(action_space, gym.spaces.Discrete) else act_dim
        self.action_space = action_space
        self.net = mlp(obs_dim + act_dim + lp_dim, hidden, 1, "tanh", out_gain=1.0)

    def forward(self, obs: torch.Tensor, actions: torch.Tensor, log_pb: torch.Tensor) -> torch.Tensor:
        x = torch.cat([obs, action_features(actions, self.action_space), log_pb], -1)
        return self.net(x).squeeze(-1)


# ------------------------------------------------------------------------------------------
class HYPO(PPO):
    """HYPO: PPO guided by a PU-discriminator-weighted BC guider, from imperfect demos."""

    name: ClassVar[str] = "hypo"
    config_class: ClassVar[type] = HYPOConfig
    uses_demos: ClassVar[bool] = True
    metric_names: ClassVar[tuple[str, ...]] = PPO.metric_names + (
        "hypo/eta",
        "hypo/kl_coef",
        "hypo/kl",
        "disc/loss",
        "disc/acc_demo",
        "disc/acc_agent",
        "guider/weight_demo",
        "guider/weight_agent",
        "guider/bc_loss",
    )

    def __init__(
        self,
        observation_space: gym.Space,
        action_space: gym.Space,
        config: HYPOConfig | None = None,
        demos: Demonstrations | None = None,
        total_steps: int = 1,
        seed: int = 0,
    ) -> None:
        config = config or HYPOConfig()
        _validate(config)
        super().__init__(observation_space, action_space, config, demos, total_steps, seed)
        self.require_demos()
        c = config
        self.guider = self.make_actor()
        self.disc = Discriminator(self.actor_input_dim, self.action_space, c.disc_hidden)
        self.disc_optimizer = FlatAdam(list(self.disc.parameters()), c.disc_lr)
        self.eta = eta_schedule(0, c)
        self.kl_coef_now = kl_coef_schedule(0, c)
        self.global_step = 0
        # Unlabeled agent buffer B (raw observations, executed actions), a ring of recent rollouts.
        self.buffer_obs: torch.Tensor | None = None
        self.buffer_actions: torch.Tensor | None = None
        self.buffer_size = 0
        self.buffer_pos = 0
        if c.guider_pretrain_steps > 0:
            # The demos are the only data there is yet: they set the first normalization statistics.
            self.obs_normalizer.update(self.demo_obs)
            self.pretrain_loss = self.pretrain_guider(c.guider_pretrain_steps)
        # Built after pre-training, so every guider parameter starts online with fresh Adam moments and
        # step count (a log-std skipped by pre-training would otherwise take 3-6x guider_lr steps).
        self.guider_optimizer = FlatAdam(list(self.guider.parameters()), c.guider_lr)
        if c.agent_from_guider:
            # In place: the actor's parameters stay views of the PPO core's optimizer buffer, which
            # has taken no step yet, so that optimizer already starts from the guider's weights.
            self.actor.load_state_dict(self.guider.state_dict())
            if c.agent_log_std is not None and not self.discrete:
                with torch.no_grad():
                    self.actor.log_std.fill_(c.agent_log_std)
        self.refresh_acting()

    # ---------------------------------------------------------------- data
    def _demo_batch(self, n: int) -> tuple[torch.Tensor, torch.Tensor]:
        idx = torch.randint(0, len(self.demo_obs), (n,))
        return self.actor_view(self.obs_normalizer(self.demo_obs[idx])), self.demo_actions[idx]

    def _agent_batch(self, n: int) -> tuple[torch.Tensor, torch.Tensor]:
        idx = torch.randint(0, self.buffer_size, (n,))
        return self.actor_view(self.obs_normalizer(self.buffer_obs[idx])), self.buffer_actions[idx]

    def _store(self, rollout: Rollout) -> None:
        obs, actions, per_rollout = self.agent_transitions(rollout)
        n = obs.shape[0]
        capacity = per_rollout * self.config.agent_buffer_rollouts
        if self.buffer_obs is None:
            self.buffer_obs = torch.zeros((capacity, *obs.shape[1:]))
            self.buffer_actions = torch.zeros((capacity, *actions.shape[1:]))
        if self.buffer_pos + n <= capacity:
            self.buffer_obs[self.buffer_pos : self.buffer_pos + n] = obs
            self.buffer_actions[self.buffer_pos : self.buffer_pos + n] = actions
        else:  # fewer rows than a full rollout's (a multi-agent rollout's could-act rows) wrap around the ring
            idx = (self.buffer_pos + torch.arange(n)) % capacity
            self.buffer_obs[idx] = obs
            self.buffer_actions[idx] = actions
        self.buffer_pos = (self.buffer_pos + n) % capacity
        self.buffer_size = min(capacity, self.buffer_size + n)

    def _actions_for_dist(self, actions: torch.Tensor) -> torch.Tensor:
        return actions.reshape(-1).long() if self.discrete else actions

    def _guider_nll(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """``-log pi_b(a|s)`` of each sample of a batch (what the guider's BC terms weight)."""
        return -self.guider(obs).log_prob(self._actions_for_dist(actions))

    # ---------------------------------------------------------------- guider pre-training
    def pretrain_guider(self, steps: int) -> float:
        """Plain BC (maximum likelihood) of the guider on the demos; returns the last loss.

        It has its own optimizer over the parameters it fits (the mean's, and the log-std's only
        with ``pretrain_fits_std``); the online optimizer is built afterwards.
        """
        fitted = [p for name, p in self.guider.named_parameters()
                  if name != "log_std" or self.config.pretrain_fits_std]
        optimizer = FlatAdam(fitted, self.config.guider_lr)
        loss = torch.zeros(())
        for _ in range(steps):
            obs, actions = self._demo_batch(self.config.batch_size)
            loss = self._guider_nll(obs, actions).mean()
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
        return float(loss.detach())

    # ---------------------------------------------------------------- acting
    def acting_copies(self) -> dict[str, Any]:
        return {**super().acting_copies(), "guider": NumpyActor(self.guider)}

    def act_extras(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """The KL target is the guider as it was when the state was visited: a per-step extra the
        rollout stores and extra_loss reads back from the minibatch."""
        if self.config.kl_target != "collection":
            return {}
        params = self.frozen()["guider"].params(self.actor_view(x))
        return {f"guider_{key}": np.ascontiguousarray(value, dtype=np.float32) for key, value in params.items()}

    # ---------------------------------------------------------------- the PPO core's hooks
    def extra_updates(self, rollout: Rollout) -> dict[str, float]:
        c = self.config
        self.global_step = rollout.global_step
        self.eta = eta_schedule(self.global_step, c)
        self.kl_coef_now = kl_coef_schedule(self.global_step, c)
        self._store(rollout)
        metrics: dict[str, float] = {"hypo/eta": self.eta, "hypo/kl_coef": self.kl_coef_now}
        metrics.update(self.update_discriminator())
        metrics.update(self.update_guider())
        return metrics

    def _disc_logits(self, obs: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        with torch.no_grad():
            log_pb = log_prob_features(self.guider(obs), self._actions_for_dist(actions))
        return self.disc(obs, actions, log_pb)

    def update_discriminator(self) -> dict[str, float]:
        c = self.config
        metrics: dict[str, float] = {}
        for _ in range(c.disc_steps):
            demo_obs, demo_act = self._demo_batch(c.batch_size)
            agent_obs, agent_act = self._agent_batch(c.batch_size)
            logits_d = self._disc_logits(demo_obs, demo_act)
            logits_a = self._disc_logits(agent_obs, agent_act)
            metrics = discriminator_step(self.disc_optimizer, pu_loss(logits_d, logits_a, self.eta, c.nnpu),
                                         logits_d, logits_a)
        return metrics

    def update_guider(self) -> dict[str, float]:
        c = self.config
        sums = {"guider/weight_demo": 0.0, "guider/weight_agent": 0.0, "guider/bc_loss": 0.0}
        for _ in range(c.guider_steps):
            demo_obs, demo_act = self._demo_batch(c.batch_size)
            agent_obs, agent_act = self._agent_batch(c.batch_size)
            with torch.no_grad():
                d_demo = torch.sigmoid(self._disc_logits(demo_obs, demo_act))
                d_agent = torch.sigmoid(self._disc_logits(agent_obs, agent_act))
                w_demo, w_agent = guider_weights(d_demo, d_agent, self.eta, c)
            nll_demo = self._guider_nll(demo_obs, demo_act)
            nll_agent = self._guider_nll(agent_obs, agent_act)
            loss = (w_demo * nll_demo).mean() + (w_agent * nll_agent).mean()
            self.guider_optimizer.zero_grad()
            loss.backward()
            self.guider_optimizer.step()
            sums["guider/weight_demo"] += float(w_demo.mean())
            sums["guider/weight_agent"] += float(w_agent.mean())
            sums["guider/bc_loss"] += float(loss.detach())
        return {k: v / max(1, c.guider_steps) for k, v in sums.items()}

    def extra_loss(self, batch: dict[str, torch.Tensor], dist: Distribution) -> tuple[torch.Tensor, dict]:
        """``C(t) * KL(pi_agent || pi_b)``; the gradient reaches the agent only."""
        if self.config.kl_target == "collection":
            params = {key[len("guider_") :]: value for key, value in batch.items() if key.startswith("guider_")}
            if self.discrete:
                params = {"logits": params["logits"]}
            target = distribution_from_params(params)
        else:
            with torch.no_grad():
                target = self.guider(batch["obs"])
        target = target.detach()
        if self.config.kl_std == "agent" and not self.discrete:
            # The agent's own std (no gradient): KL = sum (mu - mu_b)^2 / (2 sigma^2), and its gradient
            # on the agent's std is 0, so the guider says where to act, not how widely to explore.
            target = DiagGaussian(target.mean, dist.log_std.detach())
        kl = dist.kl(target).mean() / self.action_dims
        return self.kl_coef_now * kl, {"hypo/kl": float(kl.detach())}

    # ---------------------------------------------------------------- persistence
    def state_dict(self) -> dict[str, Any]:
        state = super().state_dict()
        state.update(
            guider=self.guider.state_dict(),
            guider_optimizer=self.guider_optimizer.state_dict(),
            disc=self.disc.state_dict(),
            disc_optimizer=self.disc_optimizer.state_dict(),
            buffer={
                "obs": None if self.buffer_obs is None else self.buffer_obs.clone(),
                "actions": None if self.buffer_actions is None else self.buffer_actions.clone(),
                "size": self.buffer_size,
                "pos": self.buffer_pos,
            },
            global_step=self.global_step,
        )
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self.guider.load_state_dict(state["guider"])
        self.guider_optimizer.load_state_dict(state["guider_optimizer"])
        self.disc.load_state_dict(state["disc"])
        self.disc_optimizer.load_state_dict(state["disc_optimizer"])
        buf = state["buffer"]
        self.buffer_obs, self.buffer_actions = buf["obs"], buf["actions"]
        self.buffer_size, self.buffer_pos = int(buf["size"]), int(buf["pos"])
        self.global_step = int(state.get("global_step", 0))
        self.eta = eta_schedule(self.global_step, self.config)
        self.kl_coef_now = kl_coef_schedule(self.global_step, self.config)


def _validate(c: HYPOConfig) -> None:
    if c.weight_mode not in WEIGHT_MODES:
        raise AlgorithmError(f"unknown weight_mode {c.weight_mode!r} (valid: {', '.join(WEIGHT_MODES)})")
    if c.kl_std not in KL_STDS:
        raise AlgorithmError(f"unknown kl_std {c.kl_std!r} (valid: {', '.join(KL_STDS)})")
    if c.kl_target not in KL_TARGETS:
        raise AlgorithmError(f"unknown kl_target {c.kl_target!r} (valid: {', '.join(KL_TARGETS)})")
    if not 0.0 < c.d_clip_low < c.d_clip_high < 1.0:
        raise AlgorithmError("need 0 < d_clip_low < d_clip_high < 1")
    if not 0.0 <= c.eta_min <= c.eta_max < 1.0:
        raise AlgorithmError("need 0 <= eta_min <= eta_max < 1")
    if c.agent_buffer_rollouts < 1 or c.batch_size < 1:
        raise AlgorithmError("agent_buffer_rollouts and batch_size must be positive")


