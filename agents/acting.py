"""Acting, written once: an algorithm whose policy is one actor on normalized observations.

PPO (and every algorithm on the PPO core), LOGO and BC act the same way: observations are normalized
by running statistics, the :class:`~agents.nets.Actor` samples an action, a critic (online learners
only) gives ``V(s)``. A rollout step evaluates the nets on a handful of observations, where torch's
per-operator overhead would dominate, so acting runs on frozen numpy copies of the nets
(``acting_copies``), rebuilt on first use after :meth:`ActorAlgorithm.refresh_acting`.

The same class turns the demonstrations into tensors once (``demo_obs``, ``demo_actions``).
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from agents.base import Algorithm, AlgorithmError, PolicyStep
from agents.nets import Actor, Critic, NumpyActor, NumpyMLP, NumpyNormalizer, ObsNormalizer, obs_dim_of
from agents.rollout import Demonstrations, Rollout


class ActorAlgorithm(Algorithm):
    """An :class:`~agents.base.Algorithm` that acts with ``actor`` (and, if ``online``, values with ``critic``).

    Its config needs the net settings ``hidden``, ``activation``, ``log_std_init``, ``tanh_mean`` and
    ``normalize_obs``. A subclass that stores more per step overrides :meth:`act_extras`; one that
    acts with more nets adds them to :meth:`acting_copies`.
    """

    def __init__(
        self,
        observation_space: gym.Space,
        action_space: gym.Space,
        config: Any,
        demos: Demonstrations | None = None,
        total_steps: int = 1,
        seed: int = 0,
    ) -> None:
        super().__init__(observation_space, action_space, config, demos, total_steps, seed)
        self.obs_dim = obs_dim_of(observation_space)
        self.discrete = isinstance(action_space, gym.spaces.Discrete)
        self.obs_normalizer = ObsNormalizer((self.obs_dim,), enabled=config.normalize_obs)
        self.actor = self.make_actor()
        # Offline learners are never asked for V(s): they have no critic.
        self.critic = self.make_critic() if self.online else None
        self.act_rng = np.random.default_rng(int(seed) % 2**63)
        self._frozen: dict[str, Any] | None = None
        self.demo_obs: torch.Tensor | None = None
        self.demo_actions: torch.Tensor | None = None
        if demos is not None:
            try:
                self.demo_obs, self.demo_actions = self.demo_tensors(demos)
            except ValueError as exc:
                raise AlgorithmError(f"{self.name}: {exc}") from exc

    @property
    def actor_input_dim(self) -> int:
        """Width of what the actor (and any net on the actor's input: a guider, a discriminator) reads."""
        return self.obs_dim

    def actor_view(self, normalized: Any) -> Any:
        """The actor's input from normalized observations ``[B, obs_dim]`` (numpy or torch): all of them here;
        a multi-agent algorithm's agent rows hold the state too (:class:`agents.mappo.TeamCore`)."""
        return normalized

    def demo_tensors(self, demos: Demonstrations) -> tuple[torch.Tensor, torch.Tensor]:
        """``(demo_obs, demo_actions)`` as the algorithm samples them (raw observations, float actions)."""
        return demos.tensors(self.obs_dim)

    def agent_transitions(self, rollout: Rollout) -> tuple[torch.Tensor, torch.Tensor, int]:
        """A rollout's transitions a discriminator or an agent buffer learns from (raw observations, executed
        actions), and the most one rollout can give."""
        return rollout.flat("obs"), rollout.flat("env_actions"), rollout.num_steps * rollout.num_envs

    def rollout_rows(self, rollout: Rollout) -> tuple[torch.Tensor, torch.Tensor, tuple[int, ...], torch.Tensor | None]:
        """Every rollout step as rows (raw observations, executed actions), the shape a per-row reward takes
        (``[T, N]``), and which rows could act (None: all)."""
        return rollout.flat("obs"), rollout.flat("env_actions"), tuple(rollout.rewards.shape), None

    def make_actor(self) -> Actor:
        """A fresh actor with the config's net settings."""
        c = self.config
        return Actor(self.actor_input_dim, self.action_space, c.hidden, c.activation, c.log_std_init, c.tanh_mean)

    def make_critic(self) -> Critic:
        """A fresh critic with the config's net settings."""
        return Critic(self.obs_dim, self.config.hidden, self.config.activation)

    def require_demos(self) -> tuple[torch.Tensor, torch.Tensor]:
        """``(demo_obs, demo_actions)``, or AlgorithmError if the algorithm was built without demos."""
        if self.demo_obs is None or self.demo_actions is None:
            raise AlgorithmError(f"{self.name} needs demonstrations (none were given)")
        return self.demo_obs, self.demo_actions

    # ---------------------------------------------------------------- acting copies
    def acting_copies(self) -> dict[str, Any]:
        """Numpy copies of the nets acting uses."""
        copies: dict[str, Any] = {"normalizer": NumpyNormalizer(self.obs_normalizer), "actor": NumpyActor(self.actor)}
        if self.critic is not None:
            copies["critic"] = NumpyMLP(self.critic.net)
        return copies

    def frozen(self) -> dict[str, Any]:
        """The acting copies, rebuilt on first use after :meth:`refresh_acting`."""
        if self._frozen is None:
            self._frozen = self.acting_copies()
        return self._frozen

    def refresh_acting(self) -> None:
        """Drop the acting copies: call after changing a net or the normalizer outside ``update``,
        ``load_state_dict`` and ``update_obs_normalizer`` (which call it themselves)."""
        self._frozen = None

    # ---------------------------------------------------------------- acting
    def normalized(self, obs: np.ndarray) -> np.ndarray:
        """Raw observations ``[N, *obs_shape]`` as the nets see them, ``[N, obs_dim]`` (numpy)."""
        return self.frozen()["normalizer"](np.asarray(obs, dtype=np.float32).reshape(-1, self.obs_dim))

    def act(self, obs: np.ndarray, deterministic: bool = False) -> PolicyStep:
        x = self.normalized(obs)
        frozen = self.frozen()
        action, log_prob = frozen["actor"].act(x, self.act_rng, deterministic)
        if deterministic:
            return PolicyStep(action, log_prob, None, {})
        value = None if self.critic is None else frozen["critic"](x)[:, 0]
        return PolicyStep(action, log_prob, value, self.act_extras(x))

    def act_extras(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Per-step arrays ``[N, ...]`` the rollout stores for ``update`` (``x``: the normalized
        observations). Called when acting to collect, not to evaluate. Default: none."""
        return {}

    def value(self, obs: np.ndarray) -> np.ndarray:
        if self.critic is None:
            raise AlgorithmError(f"{self.name} has no value function (it is offline)")
        return self.frozen()["critic"](self.normalized(obs))[:, 0]

    def update_obs_normalizer(self, obs: np.ndarray) -> None:
        self.obs_normalizer.update(obs)
        self.refresh_acting()

    def export_policy(self) -> dict[str, Any]:
        """The actor, the normalizer and the config (its net settings are what ``load_policy`` reads)."""
        return {"config": asdict(self.config), "actor": self.actor.state_dict(),
                "obs_normalizer": self.obs_normalizer.state_dict()}
