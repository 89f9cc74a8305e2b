"""A small algorithm on the contract of ``agents.base`` alone (no PPO core): a linear policy trained
with REINFORCE on the rollout's reward-to-go. It exists to show, and test, what an algorithm must
provide: a config dataclass, ``act`` with a per-step extra, declared metrics, state and policy export.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np

from agents.base import Algorithm, PolicyStep


@dataclass
class ToyConfig:
    """Settings of the toy algorithm."""

    rollout_steps: int = 16
    """Steps per env between updates."""
    step_size: float = 0.01
    """Gradient step of the linear policy's weights."""
    gamma: float = 0.99
    """Discount of the reward-to-go."""
    report_undeclared: bool = False
    """Return a metric that is not in metric_names (the harness must refuse it)."""


class Toy(Algorithm):
    """Linear-policy REINFORCE (a plugin example)."""

    name: ClassVar[str] = "toy"
    config_class: ClassVar[type] = ToyConfig
    metric_names: ClassVar[tuple[str, ...]] = ("toy/mean_reward", "toy/weight_norm")

    def __init__(self, observation_space: gym.Space, action_space: gym.Space, config: ToyConfig | None = None,
                 demos: Any = None, total_steps: int = 1, seed: int = 0) -> None:
        super().__init__(observation_space, action_space, config or ToyConfig(), demos, total_steps, seed)
        self.obs_dim = int(np.prod(observation_space.shape))
        self.discrete = isinstance(action_space, gym.spaces.Discrete)
        out = int(action_space.n) if self.discrete else int(np.prod(action_space.shape))
        self.weights = np.zeros((self.obs_dim, out))
        self.rng = np.random.default_rng(seed)

    def _scores(self, obs: np.ndarray) -> np.ndarray:
        return np.clip(np.asarray(obs, dtype=np.float64).reshape(-1, self.obs_dim), -10, 10) @ self.weights

    def act(self, obs: np.ndarray, deterministic: bool = False) -> PolicyStep:
        scores = self._scores(obs)
        n = scores.shape[0]
        if self.discrete:
            p = np.exp(scores - scores.max(1, keepdims=True))
            p /= p.sum(1, keepdims=True)
            actions = p.argmax(1) if deterministic else (p.cumsum(1) > self.rng.random((n, 1))).argmax(1)
            log_probs = np.log(p[np.arange(n), actions])
        else:
            noise = np.zeros_like(scores) if deterministic else self.rng.standard_normal(scores.shape)
            actions = scores + noise
            log_probs = -0.5 * (noise**2).sum(1)
        # A per-step extra: the loop stores it in the rollout, update reads it back by name.
        extras = {"scores": scores.astype(np.float32)}
        return PolicyStep(actions.astype(np.int64 if self.discrete else np.float32), log_probs.astype(np.float32),
                          np.zeros(n, np.float32), extras)

    def value(self, obs: np.ndarray) -> np.ndarray:
        return np.zeros(np.asarray(obs).reshape(-1, self.obs_dim).shape[0], np.float32)

    def update(self, rollout) -> dict[str, float]:
        rewards = rollout.rewards.numpy()
        ended = rollout.ended.numpy()
        to_go = np.zeros_like(rewards)
        running = np.zeros(rewards.shape[1])
        for t in range(rewards.shape[0] - 1, -1, -1):
            running = rewards[t] + self.config.gamma * running * (1.0 - ended[t])
            to_go[t] = running
        adv = (to_go - to_go.mean()).reshape(-1)
        obs = np.clip(rollout.flat("obs").numpy().reshape(-1, self.obs_dim), -10, 10)
        scores = rollout.flat("scores").numpy()
        actions = rollout.flat("actions").numpy()
        if self.discrete:
            p = np.exp(scores - scores.max(1, keepdims=True))
            p /= p.sum(1, keepdims=True)
            grad_scores = np.eye(p.shape[1])[actions.reshape(-1).astype(int)] - p
        else:
            grad_scores = actions.reshape(scores.shape) - scores
        self.weights += self.config.step_size * obs.T @ (grad_scores * adv[:, None]) / len(adv)
        metrics = {"toy/mean_reward": float(rewards.mean()), "toy/weight_norm": float(np.linalg.norm(self.weights))}
        if self.config.report_undeclared:
            metrics["toy/undeclared"] = 1.0
        return metrics

    def state_dict(self) -> dict[str, Any]:
        return {"weights": self.weights.copy(), "rng": self.rng.bit_generator.state, "config": asdict(self.config)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.weights = np.array(state["weights"])
        self.rng.bit_generator.state = state["rng"]

    def export_policy(self) -> dict[str, Any]:
        return {"weights": self.weights.copy(), "config": asdict(self.config)}

    @classmethod
    def load_policy(cls, exported: dict[str, Any], observation_space: gym.Space, action_space: gym.Space) -> Toy:
        policy = cls(observation_space, action_space, ToyConfig(**exported["config"]))
        policy.weights = np.array(exported["weights"])
        return policy
