"""MAPPO: PPO for a team, with one actor shared by the agents and a centralized critic.

The multi-agent PPO of Yu et al. (2022) with parameter sharing, on the single-agent PPO core
(:mod:`agents.ppo`) and its settings (``PPOConfig``), so that the fair-control rule of the single-agent
learners holds here too:

* the actor reads each agent's own observation and its one-hot id (decentralized execution);
* the critic reads the agent's id and the global state (``AgentLayout.critic_columns``);
* every agent's transition is one row of the update: its own probability ratio, its own advantage from
  GAE on the team's reward (the joint env's reward, the same for every agent) with its own values;
* the rows of steps an agent could not act (``could_act`` False: its player moved regardless of its
  action) are left out of the update: their actions had no effect, so their gradient is noise.

The joint observation, action and ``could_act`` layout is :class:`agents.base.AgentLayout`'s. The exported
policy acts on joint observations and keeps its layout.
"""

from __future__ import annotations

from dataclasses import asdict
from dataclasses import fields as dataclass_fields
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch

from agents.base import AgentLayout, AlgorithmError, PolicyStep
from agents.nets import Actor, Critic
from agents.ppo import PPO, PPOConfig
from agents.rollout import Demonstrations, Rollout, compute_gae

COULD_ACT = "could_act"
"""The rollout extra (``[T, N, n_agents]``, set by the harness's loop) of each agent's flag."""


def check_layout(observation_space: gym.Space, action_space: gym.Space, layout: AgentLayout, name: str) -> None:
    """Raise :class:`AlgorithmError` unless the spaces are a joint observation and action of ``layout``."""
    k, width = layout.n_agents, layout.row_width
    if not isinstance(observation_space, gym.spaces.Box) or observation_space.shape != (k, width):
        raise AlgorithmError(f"{name}: the joint observation space must be a Box of shape ({k}, {width}) for "
                             f"{layout}, got {observation_space}")
    if (not isinstance(action_space, gym.spaces.MultiDiscrete) or action_space.shape != (k,)
            or len(set(action_space.nvec.tolist())) != 1):
        raise AlgorithmError(f"{name}: the joint action space must be MultiDiscrete with {k} equal parts, "
                             f"got {action_space}")


class MAPPO(PPO):
    """Multi-agent PPO: a shared decentralized actor, a centralized critic, the team's reward."""

    name: ClassVar[str] = "mappo"
    config_class: ClassVar[type] = PPOConfig
    multi_agent: ClassVar[bool] = True
    metric_names: ClassVar[tuple[str, ...]] = (*PPO.metric_names, "charts/could_act")

    def __init__(
        self,
        observation_space: gym.Space,
        action_space: gym.Space,
        config: PPOConfig | None = None,
        demos: Demonstrations | None = None,
        total_steps: int = 1,
        seed: int = 0,
        *,
        layout: AgentLayout,
    ) -> None:
        self.layout = AgentLayout(*layout)
        check_layout(observation_space, action_space, self.layout, self.name)
        self.joint_observation_space, self.joint_action_space = observation_space, action_space
        # The shared nets see one agent's row and choose one agent's action.
        row = gym.spaces.Box(observation_space.low[0], observation_space.high[0], dtype=np.float32)
        agent_actions = gym.spaces.Discrete(int(action_space.nvec[0]), start=int(action_space.start[0]))
        super().__init__(row, agent_actions, config, demos, total_steps, seed)

    def make_actor(self) -> Actor:
        c, width = self.config, self.layout.obs_dim + self.layout.n_agents
        return Actor(width, self.action_space, c.hidden, c.activation, c.log_std_init, c.tanh_mean)

    def make_critic(self) -> Critic:
        return Critic(self.layout.n_agents + self.layout.state_dim, self.config.hidden, self.config.activation)

    # ---------------------------------------------------------------- acting
    def _rows(self, obs: np.ndarray) -> tuple[np.ndarray, int]:
        obs = np.asarray(obs, dtype=np.float32)
        if obs.ndim != 3 or obs.shape[1:] != (self.layout.n_agents, self.layout.row_width):
            raise AlgorithmError(f"{self.name}: joint observations must be [N, {self.layout.n_agents}, "
                                 f"{self.layout.row_width}], got {list(obs.shape)}")
        return self.normalized(obs), obs.shape[0]

    def act(self, obs: np.ndarray, deterministic: bool = False) -> PolicyStep:
        x, n = self._rows(obs)
        k, frozen = self.layout.n_agents, self.frozen()
        action, log_prob = frozen["actor"].act(x[:, self.layout.actor_columns], self.act_rng, deterministic)
        actions = np.asarray(action).reshape(n, k)
        if deterministic:
            return PolicyStep(actions, None, None, {})
        log_probs = np.asarray(log_prob, dtype=np.float32).reshape(n, k)
        values = frozen["critic"](x[:, self.layout.critic_columns])[:, 0].reshape(n, k)
        # The loop's scalars: the joint log-prob and the team's value; the update uses the per-agent extras.
        extras = {"agent_log_probs": log_probs, "agent_values": values, **self.act_extras(x)}
        return PolicyStep(actions, log_probs.sum(1), values.mean(1), extras)

    def agent_values(self, obs: np.ndarray) -> np.ndarray:
        """Each agent's ``V(state, id)`` for joint observations ``[B, n_agents, row]``: ``[B, n_agents]``."""
        x, n = self._rows(obs)
        return self.frozen()["critic"](x[:, self.layout.critic_columns])[:, 0].reshape(n, self.layout.n_agents)

    def value(self, obs: np.ndarray) -> np.ndarray:
        return self.agent_values(obs).mean(1)

    def update_obs_normalizer(self, obs: np.ndarray) -> None:
        super().update_obs_normalizer(np.asarray(obs).reshape(-1, self.layout.row_width))

    # ---------------------------------------------------------------- learning
    def update(self, rollout: Rollout | None) -> dict[str, float]:
        assert rollout is not None, "MAPPO learns from rollouts"
        could_act = rollout.extras[COULD_ACT]
        share = float(could_act.mean())
        if share == 0.0:  # no agent could act in this rollout: nothing to learn from
            return {**{m: 0.0 for m in PPO.metric_names}, "losses/explained_variance": float("nan"),
                    "charts/learning_rate": self.learning_rate_now(rollout.global_step), "charts/could_act": 0.0}
        return {**super().update(rollout), "charts/could_act": share}

    def prepare_batch(self, rollout: Rollout, rewards: torch.Tensor) -> dict[str, torch.Tensor]:
        """One row per agent and step (the rows that could act): per-agent GAE on the team reward."""
        c, lay = self.config, self.layout
        t, n, k = rollout.num_steps, rollout.num_envs, lay.n_agents
        with torch.no_grad():
            values = rollout.extras["agent_values"]
            next_values = rollout.next_values_of(values, self.agent_values)

            def per_agent(x: torch.Tensor) -> torch.Tensor:
                return x[..., None].expand(t, n, k).reshape(t, n * k)

            advantages, returns = compute_gae(
                per_agent(rewards), values.reshape(t, n * k), next_values.reshape(t, n * k),
                per_agent(rollout.terminated), per_agent(rollout.ended), c.gamma, c.gae_lambda,
            )
            rows = self.obs_normalizer(rollout.obs.reshape(t * n * k, lay.row_width))
        keep = rollout.extras[COULD_ACT].reshape(-1) > 0.5
        batch = {
            "obs": rows[:, lay.actor_columns],
            "critic_obs": rows[:, lay.critic_columns],
            "actions": rollout.actions.reshape(-1),
            "env_actions": rollout.env_actions.reshape(-1),
            "old_log_probs": rollout.extras["agent_log_probs"].reshape(-1),
            "old_values": values.reshape(-1),
            "advantages": advantages.reshape(-1),
            "returns": returns.reshape(-1),
        }
        return {key: value[keep] for key, value in batch.items()}

    # ---------------------------------------------------------------- persistence
    def export_policy(self) -> dict[str, Any]:
        return {**super().export_policy(), "layout": list(self.layout)}

    @classmethod
    def load_policy(cls, exported: dict[str, Any], observation_space: gym.Space, action_space: gym.Space) -> MAPPO:
        names = {f.name for f in dataclass_fields(PPOConfig)}
        settings = {k: v for k, v in exported["config"].items() if k in names}
        policy = cls(observation_space, action_space, PPOConfig(**settings),
                     layout=AgentLayout(*(int(v) for v in exported["layout"])))
        policy.actor.load_state_dict(exported["actor"])
        policy.obs_normalizer.load_state_dict(exported["obs_normalizer"])
        policy.refresh_acting()
        return policy

    def state_dict(self) -> dict[str, Any]:
        return {**super().state_dict(), "layout": list(self.layout), "config": asdict(self.config)}
