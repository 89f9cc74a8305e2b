"""The timing loop the simulator-speed benchmarks share: random actions, resets included, and raw
Gymnasium Hopper-v5 timed the same way for scale (this machine's speed drifts with its load)."""

from __future__ import annotations

import time

import gymnasium as gym


def random_action_rate(env: gym.Env, seconds: float, warmup: int = 50, render: bool = False,
                       check_every: int = 100) -> tuple[float, float]:
    """(steps/s, mean episode length) of ``env`` under 1,024 pre-drawn uniform-random actions, resets
    included, for about ``seconds``; the clock is read every ``check_every`` steps (a fast env's step
    is not much longer than a clock read). The env is closed afterwards."""
    env.reset(seed=0)
    env.action_space.seed(0)
    actions = [env.action_space.sample() for _ in range(1024)]
    for i in range(warmup):
        if any(env.step(actions[i % 1024])[2:4]):
            env.reset()
    n = episodes = 0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds:
        for i in range(check_every):
            _, _, terminated, truncated, _ = env.step(actions[(n + i) % 1024])
            if render:
                env.render()
            if terminated or truncated:
                env.reset()
                episodes += 1
        n += check_every
    elapsed = time.perf_counter() - start
    env.close()
    return n / elapsed, n / max(episodes, 1)


def hopper_rate(seconds: float) -> float:
    """Raw Gymnasium Hopper-v5 steps/s with random actions (resets included), for scale."""
    return random_action_rate(gym.make("Hopper-v5"), seconds)[0]
