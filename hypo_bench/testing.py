"""Conformance checks every domain adapter's tests call: ``check_domain(domain)``.

It runs Gymnasium's own ``check_env`` on each task in both reward settings, then checks the
hypo-bench contract: both rewards in every step's ``info``, the reward returned equals the one of
the chosen setting, ``is_success`` (a bool) on the last step of an episode, finite observations
inside the observation space, and the same seed giving the same trajectory.
An env with the optional simulator-state hooks also gets ``check_sim_state_hooks`` under random
actions (a domain's own tests can call it from states random actions do not reach), and a task with its own
vector env (``Task.vector_entry_point``) gets ``check_vector_env``: equal step for step to Gymnasium's
``SyncVectorEnv`` of the single env.
"""

from __future__ import annotations

import math
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env

from domains.base import REWARD_SETTINGS, SIM_STATE_HOOKS, VECTOR_SIM_STATE_HOOKS, Domain, Task
from hypo_bench.files import load_state, save_state
from hypo_bench.multiagent import make_task_env


def _rollout(env, seed: int, steps: int) -> tuple[list[np.ndarray], list[float], int]:
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    observations, rewards, episodes_ended = [np.asarray(obs)], [], 0
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        observations.append(np.asarray(obs))
        rewards.append(float(reward))
        _check_step(env, obs, reward, terminated, truncated, info)
        if terminated or truncated:
            episodes_ended += 1
            obs, _ = env.reset()
    return observations, rewards, episodes_ended


def _check_step(env, obs: Any, reward: float, terminated: bool, truncated: bool, info: dict) -> None:
    setting = env.unwrapped.reward_setting
    for key in ("sparse_reward", "dense_reward"):
        assert key in info, f"info lacks {key!r}"
        assert math.isfinite(info[key]), f"info[{key!r}] is not finite: {info[key]}"
    assert math.isclose(float(reward), float(info[f"{setting}_reward"]), rel_tol=1e-6, abs_tol=1e-9), (
        f"reward {reward} differs from info['{setting}_reward'] {info[f'{setting}_reward']}"
    )
    assert env.observation_space.contains(obs), "observation outside observation_space"
    assert np.all(np.isfinite(np.asarray(obs, dtype=np.float64))), "non-finite observation"
    if terminated or truncated:
        assert "is_success" in info, "the last step of an episode must carry info['is_success']"
        assert isinstance(info["is_success"], bool | np.bool_), "is_success must be a bool"


def check_parallel(task: Task, reward: str, steps: int = 300, **config: Any) -> None:
    """A multi-agent task's own ``ParallelEnv``: PettingZoo's ``parallel_api_test``, then the contract per agent
    (both rewards and ``could_act`` in every agent's ``info``, the reward of the chosen setting, every agent's
    episode ending on the same step)."""
    from pettingzoo.test import parallel_api_test

    parallel_api_test(task.make_parallel(reward=reward, **config), num_cycles=steps)
    env = task.make_parallel(reward=reward, **config)
    try:
        env.reset(seed=5)
        for agent in env.possible_agents:
            env.action_space(agent).seed(5)
        for _ in range(steps):
            if not env.agents:
                env.reset()
            _, rewards, terms, truncs, infos = env.step({a: env.action_space(a).sample() for a in env.agents})
            ends = {bool(terms[a] or truncs[a]) for a in rewards}
            assert len(ends) == 1, "the agents' episodes must end on the same step"
            for agent, info in infos.items():
                for key in ("sparse_reward", "dense_reward"):
                    assert math.isfinite(info[key]), f"{agent}: info[{key!r}] missing or not finite"
                assert math.isclose(float(rewards[agent]), float(info[f"{reward}_reward"]), abs_tol=1e-9)
                assert isinstance(info["could_act"], bool | np.bool_), f"{agent}: info['could_act'] must be a bool"
    finally:
        env.close()


def check_task(domain: Domain, task_name: str, steps: int = 300, **config: Any) -> None:
    """Check one task in both reward settings (raises AssertionError on a violation); a multi-agent task's
    ``ParallelEnv`` by :func:`check_parallel`, then its joint env as every task's env."""
    task = domain.task(task_name)
    for reward in REWARD_SETTINGS:
        if task.multi_agent:
            check_parallel(task, reward, steps, **config)
        env = make_task_env(task, reward=reward, **config)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # unbounded Box warnings are expected
                check_env(env.unwrapped, skip_render_check=True)
            first = _rollout(env, seed=123, steps=steps)
            second = _rollout(env, seed=123, steps=steps)
            assert len(first[0]) == len(second[0])
            for a, b in zip(first[0], second[0], strict=True):
                np.testing.assert_array_equal(a, b, err_msg="same seed gave a different trajectory")
            assert first[1] == second[1], "same seed gave different rewards"
        finally:
            env.close()
    _check_hooks_if_any(task, steps, **config)
    if task.vector_entry_point is not None:
        for reward in REWARD_SETTINGS:  # a hundred steps of three envs: several resets of every env
            check_vector_env(task, reward, steps=min(steps, 100), **config)


def assert_same_output(a: Any, b: Any, where: str = "output") -> None:
    """Two envs' outputs (tuples, info dicts, arrays, object arrays of arrays) equal in structure, dtype and
    value, bit for bit (NaN only where both have NaN); AssertionError names the first difference's path."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and set(a) == set(b), f"{where}: keys {sorted(a)} != {sorted(b)}"
        for key in a:
            assert_same_output(a[key], b[key], f"{where}.{key}")
        return
    if isinstance(a, tuple | list):
        assert isinstance(b, tuple | list) and len(a) == len(b), f"{where}: {len(a)} items, not {len(b)}"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same_output(x, y, f"{where}[{i}]")
        return
    a, b = np.asarray(a), np.asarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape, f"{where}: {a.dtype}{a.shape} != {b.dtype}{b.shape}"
    if a.dtype == object and a.ndim == 0:
        assert a.item() == b.item(), f"{where}: {a} != {b}"
    elif a.dtype == object:
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert (x is None) == (y is None), f"{where}[{i}]: {x!r} != {y!r}"
            if x is not None:
                assert_same_output(x, y, f"{where}[{i}]")
    else:
        assert np.array_equal(a, b, equal_nan=a.dtype.kind in "fc"), f"{where}: {a} != {b}"


def check_vector_env(task: Task, reward: str = "sparse", steps: int = 300, num_envs: int = 3, **config: Any) -> None:
    """The task's own vector env against Gymnasium's ``SyncVectorEnv`` of its single env (same-step autoreset),
    under the same seeded random actions: the same reset, every step's output (info included) and, with the
    hooks, the same simulator states at the end."""
    native = task.make_vector(num_envs, reward=reward, **config)
    sync = task.make_vector(num_envs, reward=reward, native=False, **config)
    try:
        assert native.metadata.get("autoreset_mode") == gym.vector.AutoresetMode.SAME_STEP, \
            "a task's vector env autoresets on the same step"
        assert_same_output(sync.reset(seed=5), native.reset(seed=5), "reset")
        sync.action_space.seed(5)
        for step in range(steps):
            actions = sync.action_space.sample()
            assert_same_output(sync.step(actions.copy()), native.step(actions.copy()), f"step {step}")
        if all(callable(getattr(native, hook, None)) for hook in VECTOR_SIM_STATE_HOOKS):
            singles = [env.unwrapped.get_sim_state() for env in sync.envs]
            assert_same_output(singles, native.get_sim_states(), "simulator states")
    finally:
        native.close()
        sync.close()


def _check_hooks_if_any(task: Any, steps: int, **config: Any) -> None:
    original, fresh = make_task_env(task, **config), make_task_env(task, **config)
    try:
        present = [callable(getattr(original.unwrapped, hook, None)) for hook in SIM_STATE_HOOKS]
        assert all(present) or not any(present), f"an env has both of {SIM_STATE_HOOKS} or neither"
        if not any(present):
            return
        original.reset(seed=7)
        fresh.reset(seed=8)
        original.action_space.seed(7)
        for _ in range(steps // 3):  # mid-episode (or a later one), not at a reset
            _, _, terminated, truncated, _ = original.step(original.action_space.sample())
            if terminated or truncated:
                original.reset()
        check_sim_state_hooks(original, fresh, lambda env: env.action_space.sample(), steps=steps)
    finally:
        original.close()
        fresh.close()


def check_domain(domain: Domain, steps: int = 300, **config: Any) -> None:
    """Check every task of ``domain``."""
    assert domain.default_task in domain.tasks
    for name in domain.tasks:
        check_task(domain, name, steps=steps, **config)


def check_sim_state_hooks(original: gym.Env, fresh: gym.Env, choose_action: Callable[[gym.Env], Any],
                          steps: int = 1500, info_keys: tuple[str, ...] = ("sparse_reward", "dense_reward")) -> int:
    """Put ``original``'s ``get_sim_state()``, through a checkpoint file's safe save and load (plain data
    only), into ``fresh`` (another env of the task, reset from another seed), then step both with the
    same actions, ``choose_action(original)`` each step, resetting each when its episode ends: asserts the
    same observations, rewards, flags, ``info_keys`` values (None where absent) and next episodes' first
    observations.
    Returns how many episodes ended (so a test can ask that the reset RNG was exercised)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "sim_state.pt"
        save_state(original.unwrapped.get_sim_state(), path)
        fresh.unwrapped.set_sim_state(load_state(path, "simulator state"))
    traces: tuple[list, list] = ([], [])
    for _ in range(steps):
        action = choose_action(original)
        for env, trace in zip((original, fresh), traces, strict=True):
            obs, reward, terminated, truncated, info = env.step(action)
            trace.append((np.asarray(obs).tobytes(), float(reward), terminated, truncated,
                          *(info.get(key) for key in info_keys)))
            if terminated or truncated:
                trace.append(np.asarray(env.reset()[0]).tobytes())
    for step, (a, b) in enumerate(zip(*traces, strict=True)):
        assert a == b, f"the restored env differs from the original at entry {step} of the trace"
    return sum(isinstance(entry, bytes) for entry in traces[0])
