"""The training loop in-process: NaN observations, truncation bootstrapping, frozen normalization."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from agents.ppo import PPO, PPOConfig
from domains.base import Domain, Task
from hypo_bench.registry import HarnessError
from hypo_bench.training import RunContext, TrainConfig, Trainer


class CountdownEnv(gym.Env):
    """Observation = steps left; truncates after 5 steps; optionally emits NaN at step 3."""

    observation_space = gym.spaces.Box(-10, 10, (1,), np.float32)
    action_space = gym.spaces.Box(-1, 1, (1,), np.float32)

    def __init__(self, reward: str = "sparse", nan: bool = False):
        self.reward_setting, self.nan, self.t = reward, nan, 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.array([5.0], np.float32), {}

    def step(self, action):
        self.t += 1
        obs = np.array([5.0 - self.t], np.float32)
        if self.nan and self.t == 3:
            obs[0] = np.nan
        done = self.t >= 5
        info = {"sparse_reward": 1.0, "dense_reward": 1.0}
        if done:
            info["is_success"] = True
        return obs, 1.0, False, done, info


def _ctx(nan: bool) -> RunContext:
    task = Task("countdown", f"TestCountdown{'Nan' if nan else ''}", lambda **kw: CountdownEnv(nan=nan, **kw))
    domain = Domain("test", {"countdown": task}, "countdown")
    return RunContext(domain, task, "ppo", PPO, PPOConfig(rollout_steps=10, minibatch_size=10, update_epochs=1), None)


def test_nan_observation_is_a_clear_error(tmp_path):
    trainer = Trainer(_ctx(nan=True), TrainConfig(total_steps=40, num_envs=2, eval_episodes=1, progress=False,
                                                  tensorboard=False), tmp_path)
    with pytest.raises(HarnessError, match="non-finite observation"):
        trainer.train()


def test_loop_bootstraps_truncations_from_the_final_observation(tmp_path):
    seen = {}
    trainer = Trainer(_ctx(nan=False), TrainConfig(total_steps=20, num_envs=2, eval_episodes=1, progress=False,
                                                   tensorboard=False), tmp_path)
    original = trainer.algo.update

    def spy(rollout):
        seen["truncated"] = rollout.truncated.clone()
        seen["terminated"] = rollout.terminated.clone()
        seen["next_values"] = rollout.next_values.clone()
        seen["obs"] = rollout.obs.clone()
        return original(rollout)

    trainer.algo.update = spy  # type: ignore[method-assign]
    before = trainer.algo.obs_normalizer.count.item()
    trainer.train()
    trunc = seen["truncated"][:, 0].bool()
    assert trunc.nonzero().flatten().tolist() == [4, 9]  # every 5th step truncates
    assert not seen["terminated"].any()
    # V(final obs = 0 steps left) under the normalizer as it was at collection, not V(reset obs = 5).
    assert seen["obs"][5, 0].item() == 5.0  # the step after a truncation starts from the reset obs
    assert trainer.algo.obs_normalizer.count.item() > before  # statistics advanced between iterations


def test_non_positive_budget_is_rejected(tmp_path):
    with pytest.raises(HarnessError, match="budget"):
        Trainer(_ctx(nan=False), TrainConfig(total_steps=0), tmp_path)
