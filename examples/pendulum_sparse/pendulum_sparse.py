"""Pendulum swing-up with a sparse reward: a hypo-bench domain in one module (an example package).

The env wraps Gymnasium's ``Pendulum-v1`` (another library: this package owns no simulator). The
sparse reward pays +1 on every step the pendulum is upright (``cos(theta) > upright_cos``); the
dense reward is Pendulum's own ``-(theta^2 + 0.1 thetadot^2 + 0.001 u^2)``. An episode is 200
steps (Pendulum's time limit; truncation only, never termination) and succeeds when the pendulum
ends upright. Both rewards are in every step's ``info``, as the domain contract asks.

References (the 0 and 100 of normalized scores): a uniform-random policy and the energy-pumping
swing-up controller ``swing_up_action`` below, both measured over 50 episodes by
``python pendulum_sparse.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from domains.base import Domain, DomainError, Preset, ReferenceScores, Task, check_reward_setting, sparse_setting


@dataclass
class PendulumSparseConfig:
    """Settings of the sparse pendulum (``--set env.KEY=VALUE``)."""

    upright_cos: float = sparse_setting(0.95)
    """The pendulum counts as upright while cos(theta) exceeds this (sparse reward and success)."""
    max_episode_steps: int = 200
    """Time limit in steps (Pendulum's)."""


class PendulumSparseEnv(gym.Env):
    """Gymnasium's Pendulum-v1 with a sparse upright reward (or its own dense one)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(self, reward: str = "sparse", upright_cos: float = 0.95, max_episode_steps: int = 200,
                 render_mode: str | None = None):
        check_reward_setting(reward)
        if not -1.0 < upright_cos < 1.0:
            raise DomainError(f"upright_cos must be in (-1, 1), got {upright_cos!r}")
        if max_episode_steps <= 0:
            raise DomainError(f"max_episode_steps must be positive, got {max_episode_steps!r}")
        self.reward_setting, self.upright_cos, self.max_episode_steps = reward, float(upright_cos), max_episode_steps
        self._base = gym.make("Pendulum-v1", render_mode=render_mode).unwrapped  # our own time limit below
        self.observation_space, self.action_space = self._base.observation_space, self._base.action_space
        self.render_mode = render_mode
        self._steps = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs, _ = self._base.reset(seed=seed, options=options)
        self._steps = 0
        return obs, {}

    def step(self, action):
        obs, dense, _, _, _ = self._base.step(action)
        self._steps += 1
        upright = bool(obs[0] > self.upright_cos)  # obs = (cos theta, sin theta, theta dot)
        sparse = 1.0 if upright else 0.0
        truncated = self._steps >= self.max_episode_steps
        info = {"sparse_reward": sparse, "dense_reward": float(dense)}
        if truncated:
            info["is_success"] = upright
        return obs, sparse if self.reward_setting == "sparse" else float(dense), False, truncated, info

    def render(self):
        return self._base.render()

    def close(self) -> None:
        self._base.close()


def swing_up_action(obs: np.ndarray) -> np.ndarray:
    """A hand-written expert for Pendulum-v1's dynamics (theta'' = 15 sin(theta) + 3 u, theta = 0 up):
    pump the energy E = theta'^2 / 2 + 15 cos(theta) toward its upright value 15 (dE/dt = 3 u theta'),
    then hold the top with a PD law."""
    cos_t, sin_t, theta_dot = float(obs[0]), float(obs[1]), float(obs[2])
    theta = math.atan2(sin_t, cos_t)
    if cos_t > 0.9:
        u = -10.0 * theta - 2.0 * theta_dot
    else:
        energy = 0.5 * theta_dot**2 + 15.0 * cos_t
        u = 2.0 * np.sign(theta_dot if theta_dot != 0 else 1.0) * np.sign(15.0 - energy)
    return np.array([np.clip(u, -2.0, 2.0)], dtype=np.float32)


DOMAIN = Domain(
    name="pendulum",
    description="Sparse pendulum swing-up (Gymnasium Pendulum-v1): +1 per upright step (an example plugin)",
    tasks={
        "swingup": Task(
            name="swingup",
            env_name="PendulumSparse",
            entry_point="pendulum_sparse:PendulumSparseEnv",
            description="Pendulum-v1, +1 per step with cos(theta) > 0.95",
            config_class=PendulumSparseConfig,
            # Measured by `python pendulum_sparse.py` (50 episodes each, seeds 0..49).
            references=ReferenceScores(random=-1227.8, expert=-139.7),
        ),
    },
    default_task="swingup",
    presets=(Preset("train.total_steps", 100_000, "the swing-up is learned well within 100k steps"),),
    simulator_packages=("gymnasium",),
)


def measure_references(episodes: int = 50) -> dict[str, Any]:
    """Mean dense return of a uniform-random policy and of ``swing_up_action`` (seeds 0 .. episodes-1)."""
    env = PendulumSparseEnv(reward="dense")
    rng = np.random.default_rng(0)
    out = {}
    for name, policy in (("random", lambda o: rng.uniform(-2, 2, size=1).astype(np.float32)),
                         ("expert", swing_up_action)):
        returns = []
        for seed in range(episodes):
            obs, _ = env.reset(seed=seed)
            total, done = 0.0, False
            while not done:
                obs, reward, terminated, truncated, _ = env.step(policy(obs))
                total += reward
                done = terminated or truncated
            returns.append(total)
        out[name] = round(float(np.mean(returns)), 1)
    return out


if __name__ == "__main__":
    print(measure_references())
