"""MAPPO: PPO for a team, with one actor shared by the agents and a centralized critic.

The multi-agent PPO of Yu et al. (2022) with parameter sharing, on the single-agent PPO core
(:mod:`agents.ppo`) and its settings (``PPOConfig``), so that the fair-control rule of the single-agent
learners holds here too. :class:`TeamCore` is the part any algorithm on the PPO core takes to a team
(multi-agent HYPO is ``TeamCore`` + HYPO):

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

from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch

from agents.base import AgentLayout, AlgorithmError, PolicyStep
from agents.nets import Critic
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


class TeamCore:
    """An algorithm on the PPO core made multi-agent: put it first among the bases (``class X(TeamCore, HYPO)``).

    Its nets see one agent's row: the actor (and a guider or discriminator on the actor's input) the agent's
    observation and id, the critic the id and the state. Every agent's transition is one row of the update; the
    rows that could not act are left out of the update, of the demos and of an agent buffer."""

    multi_agent: ClassVar[bool] = True
    layout: AgentLayout

    def __init__(
        self,
        observation_space: gym.Space,
        action_space: gym.Space,
        config: Any = None,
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

    @property
    def actor_input_dim(self) -> int:
        return self.layout.obs_dim + self.layout.n_agents

    def actor_view(self, normalized: Any) -> Any:
        return normalized[..., self.layout.actor_columns]

    def make_critic(self) -> Critic:
        return Critic(self.layout.n_agents + self.layout.state_dim, self.config.hidden, self.config.activation)

    def demo_tensors(self, demos: Demonstrations) -> tuple[torch.Tensor, torch.Tensor]:
        """Every agent's demo transitions that could act, as rows (the joint steps flattened)."""
        k, width = self.layout.n_agents, self.layout.row_width
        if demos.observations.shape[1:] != (k, width) or demos.actions.shape[1:] != (k,):
            raise ValueError(f"multi-agent demos must hold [N, {k}, {width}] observations and [N, {k}] actions, got "
                             f"{list(demos.observations.shape)} and {list(demos.actions.shape)}")
        if demos.could_act is None:
            raise ValueError("multi-agent demos must say which agents could act (could_act)")
        keep = np.asarray(demos.could_act, dtype=bool).reshape(-1)
        if not keep.any():
            raise ValueError("no agent could act in any demo step")
        obs = torch.as_tensor(demos.observations, dtype=torch.float32).reshape(-1, width)[keep]
        return obs, torch.as_tensor(demos.actions, dtype=torch.float32).reshape(-1)[keep]

    def rollout_rows(self, rollout: Rollout) -> tuple[torch.Tensor, torch.Tensor, tuple[int, ...], torch.Tensor]:
        """Every agent's row of every step, a per-row reward's shape ``[T, N, n_agents]``, the could-act flags."""
        t, n, k = rollout.num_steps, rollout.num_envs, self.layout.n_agents
        return (rollout.obs.reshape(-1, self.layout.row_width), rollout.env_actions.reshape(-1), (t, n, k),
                rollout.extras[COULD_ACT].reshape(-1))

    def agent_transitions(self, rollout: Rollout) -> tuple[torch.Tensor, torch.Tensor, int]:
        """Every agent's transitions that could act, as rows; a rollout gives at most ``T * N * n_agents``."""
        width, k = self.layout.row_width, self.layout.n_agents
        keep = rollout.extras[COULD_ACT].reshape(-1) > 0.5
        rows = rollout.obs.reshape(-1, width)[keep]
        return rows, rollout.env_actions.reshape(-1)[keep], rollout.num_steps * rollout.num_envs * k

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
        action, log_prob = frozen["actor"].act(self.actor_view(x), self.act_rng, deterministic)
        actions = np.asarray(action).reshape(n, k)
        if deterministic:
            return PolicyStep(actions, None, None, {})
        log_probs = np.asarray(log_prob, dtype=np.float32).reshape(n, k)
        values = frozen["critic"](x[:, self.layout.critic_columns])[:, 0].reshape(n, k)
        # The loop's scalars: the joint log-prob and the team's value; the update uses the per-agent extras.
        # An algorithm's own extras are per row ([N * n_agents, ...]), as the rows are.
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
        if rollout is None:  # an offline learner (behaviour cloning): no rollout, nothing of the team's to add
            return super().update(rollout)
        share = float(rollout.extras[COULD_ACT].mean())
        if share == 0.0:  # no agent could act in this rollout: nothing to learn from
            metrics = {m: 0.0 for m in self.metric_names}
            metrics.update({"losses/explained_variance": float("nan"), "charts/could_act": 0.0,
                            "charts/learning_rate": self.learning_rate_now(rollout.global_step)})
            return metrics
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

            # the team's reward [T, N] (every agent's), or each agent's own [T, N, n_agents] (MA-GAIL's)
            agent_rewards = rewards.reshape(t, n * k) if rewards.dim() == 3 else per_agent(rewards)
            advantages, returns = compute_gae(
                agent_rewards, values.reshape(t, n * k), next_values.reshape(t, n * k),
                per_agent(rollout.terminated), per_agent(rollout.ended), c.gamma, c.gae_lambda,
            )
            rows = self.obs_normalizer(rollout.obs.reshape(t * n * k, lay.row_width))
        keep = rollout.extras[COULD_ACT].reshape(-1) > 0.5
        batch = {
            "obs": self.actor_view(rows),
            "critic_obs": rows[:, lay.critic_columns],
            "actions": rollout.actions.reshape(-1),
            "env_actions": rollout.env_actions.reshape(-1),
            "old_log_probs": rollout.extras["agent_log_probs"].reshape(-1),
            "old_values": values.reshape(-1),
            "advantages": advantages.reshape(-1),
            "returns": returns.reshape(-1),
            # an algorithm's own act extras, stored per row: [T, N * n_agents, ...]
            **{key: value.reshape(t * n * k, *value.shape[2:])
               for key, value in rollout.extras.items() if key not in TEAM_EXTRAS},
        }
        return {key: value[keep] for key, value in batch.items()}

    # ---------------------------------------------------------------- persistence
    def export_policy(self) -> dict[str, Any]:
        return {**super().export_policy(), "layout": list(self.layout)}

    # Before BC's in MABC's MRO: every team algorithm loads as PPO does, into the MAPPO built below.
    load_policy = PPO.__dict__["load_policy"]

    @classmethod
    def _acting_policy(cls, exported: dict[str, Any], observation_space: gym.Space, action_space: gym.Space,
                       config: PPOConfig) -> MAPPO:
        # Every team algorithm acts as a MAPPO of its net settings and agent layout.
        return MAPPO(observation_space, action_space, config,
                     layout=AgentLayout(*(int(v) for v in exported["layout"])))


TEAM_EXTRAS = ("agent_log_probs", "agent_values", COULD_ACT)
"""The rollout extras :class:`TeamCore` itself writes and reads."""


class MAPPO(TeamCore, PPO):
    """Multi-agent PPO: a shared decentralized actor, a centralized critic, the team's reward."""

    name: ClassVar[str] = "mappo"
    config_class: ClassVar[type] = PPOConfig
    metric_names: ClassVar[tuple[str, ...]] = (*PPO.metric_names, "charts/could_act")
