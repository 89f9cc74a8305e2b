"""The training loop in-process: NaN observations, truncation bootstrapping, frozen normalization."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

from agents.ppo import PPO, PPOConfig
from domains.base import Domain, Task
from hypo_bench.config import TrainConfig
from hypo_bench.registry import HarnessError
from hypo_bench.rundir import RUN_LOCK, acquire_run_lock
from hypo_bench.training import RunContext, Trainer


class CountdownEnv(gym.Env):
    """Observation = steps left + 1 (the final one is not 0, so V(final) is not V(0) = 0 of a fresh
    critic); truncates after 5 steps; optionally emits NaN at step 3."""

    observation_space = gym.spaces.Box(-10, 10, (1,), np.float32)
    action_space = gym.spaces.Box(-1, 1, (1,), np.float32)

    def __init__(self, reward: str = "sparse", nan: bool = False):
        self.reward_setting, self.nan, self.t = reward, nan, 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.array([6.0], np.float32), {}

    def step(self, action):
        self.t += 1
        obs = np.array([6.0 - self.t], np.float32)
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
                                                  tensorboard=False))
    with pytest.raises(HarnessError, match="non-finite observation"):
        trainer.train()


def test_loop_bootstraps_truncations_from_the_final_observation(tmp_path, monkeypatch):
    """At a truncation the bootstrap is V(final obs), as the critic saw it at collection, and it
    reaches GAE: the truncated step's return is r + gamma * V(final obs)."""
    import agents.ppo

    seen: list[dict] = []
    trainer = Trainer(_ctx(nan=False), TrainConfig(total_steps=40, num_envs=2, eval_episodes=1, progress=False,
                                                   tensorboard=False))
    algo = trainer.algo
    original_update, original_gae = algo.update, agents.ppo.compute_gae

    def spy_gae(*args, **kwargs):
        advantages, returns = original_gae(*args, **kwargs)
        seen[-1]["returns"] = returns.clone()
        return advantages, returns

    def spy(rollout):
        # Before the update: the critic and the normalizer are as they were during collection.
        seen.append({
            "truncated": rollout.truncated.clone(), "terminated": rollout.terminated.clone(),
            "next_values": rollout.next_values.clone(), "values": rollout.values.clone(),
            "rewards": rollout.rewards.clone(), "obs": rollout.obs.clone(),
            "v_final": float(algo.value(np.array([[1.0]], np.float32))[0]),  # 0 steps left
            "v_reset": float(algo.value(np.array([[6.0]], np.float32))[0]),
        })
        return original_update(rollout)

    monkeypatch.setattr(agents.ppo, "compute_gae", spy_gae)
    algo.update = spy  # type: ignore[method-assign]
    before = algo.obs_normalizer.count.item()
    trainer.train()
    assert len(seen) == 2  # two iterations of 2 envs x 10 steps
    gamma = algo.config.gamma
    for it in seen:
        trunc = it["truncated"][:, 0].bool()
        assert trunc.nonzero().flatten().tolist() == [4, 9]  # every 5th step truncates
        assert (it["truncated"][:, 0] == it["truncated"][:, 1]).all()
        assert not it["terminated"].any()
        assert it["obs"][5, 0].item() == 6.0  # the step after a truncation starts from the reset obs
        # V(final obs: 0 steps left), not V(reset obs) and not 0: the three must differ for this to mean much.
        assert abs(it["v_final"] - it["v_reset"]) > 1e-4 and abs(it["v_final"]) > 1e-4
        for t in (4, 9):
            assert it["next_values"][t].tolist() == pytest.approx([it["v_final"]] * 2, abs=1e-6)
            # the trace is cut at the truncation: advantage = delta, so return = r + gamma * V(final obs)
            expected = it["rewards"][t] + gamma * it["v_final"]
            assert it["returns"][t].tolist() == pytest.approx(expected.tolist(), abs=1e-5)
        # elsewhere the bootstrap is the next step's value
        assert it["next_values"][3].tolist() == pytest.approx(it["values"][4].tolist(), abs=1e-6)
    assert seen[0]["v_final"] != seen[1]["v_final"]  # the critic (and normalizer) moved between iterations
    assert algo.obs_normalizer.count.item() > before  # statistics advanced between iterations


def test_non_positive_budget_is_rejected(tmp_path):
    with pytest.raises(HarnessError, match="budget"):
        Trainer(_ctx(nan=False), TrainConfig(total_steps=0))


def test_one_training_process_per_run_folder(tmp_path):
    """The lock a training holds: a live holder (here, this process) or one on another host refuses a
    second trainer; a dead holder's lock (a killed run) or an unreadable one is taken over."""
    lock = tmp_path / RUN_LOCK
    assert acquire_run_lock(tmp_path) == lock
    assert json.loads(lock.read_text()) == {"pid": os.getpid(), "host": socket.gethostname()}
    with pytest.raises(HarnessError, match=f"being trained by process {os.getpid()}"):
        acquire_run_lock(tmp_path)
    gone = subprocess.Popen([sys.executable, "-c", "pass"])
    gone.wait()
    # No pid on this machine says whether another host's process still runs.
    lock.write_text(json.dumps({"pid": gone.pid, "host": "another-machine"}))
    with pytest.raises(HarnessError, match="on another-machine"):
        acquire_run_lock(tmp_path)
    for stale in (json.dumps({"pid": gone.pid, "host": socket.gethostname()}), "{trunc"):
        lock.write_text(stale)
        acquire_run_lock(tmp_path)
        assert json.loads(lock.read_text())["pid"] == os.getpid()
        lock.unlink()
