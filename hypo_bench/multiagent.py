"""A multi-agent task as the one training loop sees it: its PettingZoo ``ParallelEnv`` as one Gymnasium env.

:class:`JointEnv` steps all agents at once. Its observation is ``[n_agents, obs_dim + n_agents + state_dim]``,
row ``i`` being agent ``i``'s observation, its one-hot id and the global ``state()`` (the layout
:class:`agents.base.AgentLayout` names, so a shared actor reads ``o_i`` and the id and a centralized critic the
id and the state); its action is ``MultiDiscrete`` (one action per agent, in ``possible_agents`` order); its
reward is the mean of the agents' rewards (the team's sparse reward is every agent's), and so are ``info``'s
``sparse_reward`` and ``dense_reward``; ``info["could_act"]`` holds each agent's flag. Evaluation, the vector
env, checkpoints and exact resume (through the parallel env's simulator-state hooks) are then the single-agent
ones. This module imports nothing from a domain: the contract is :class:`domains.base.Task`'s ``multi_agent``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from agents.base import AgentLayout
from domains.base import SIM_STATE_HOOKS, DomainError, Task, shown


def _box_1d(space: Any, what: str) -> gym.spaces.Box:
    if not isinstance(space, gym.spaces.Box) or len(space.shape) != 1:
        raise DomainError(f"a multi-agent task needs a flat Box {what}, got {space}")
    return space


class JointEnv(gym.Env):
    """All agents of a ``ParallelEnv`` as one env (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, parallel: Any, task_name: str, reward_setting: str = "sparse") -> None:
        self.parallel = parallel
        self.task_name = task_name
        self.reward_setting = reward_setting
        self.agents = list(parallel.possible_agents)
        if not self.agents:
            raise DomainError(f"{task_name}: the multi-agent task has no agents")
        obs_space = _box_1d(parallel.observation_space(self.agents[0]), "observation space")
        act_space = parallel.action_space(self.agents[0])
        if not isinstance(act_space, gym.spaces.Discrete):
            raise DomainError(f"{task_name}: multi-agent tasks have Discrete actions here, got {act_space}")
        for agent in self.agents[1:]:
            if parallel.observation_space(agent) != obs_space or parallel.action_space(agent) != act_space:
                raise DomainError(f"{task_name}: agent {agent} has other spaces than {self.agents[0]}")
        state_space = _box_1d(getattr(parallel, "state_space", None), "state_space")
        k = len(self.agents)
        self.layout = AgentLayout(n_agents=k, obs_dim=obs_space.shape[0], state_dim=state_space.shape[0])
        row_low = np.concatenate([obs_space.low, np.zeros(k), state_space.low]).astype(np.float32)
        row_high = np.concatenate([obs_space.high, np.ones(k), state_space.high]).astype(np.float32)
        self.observation_space = gym.spaces.Box(np.tile(row_low, (k, 1)), np.tile(row_high, (k, 1)), dtype=np.float32)
        self.action_space = gym.spaces.MultiDiscrete([int(act_space.n)] * k, start=[int(act_space.start)] * k)
        self.render_mode = getattr(parallel, "render_mode", None)
        self._ids = np.eye(k, dtype=np.float32)
        self._nvec, self._start = self.action_space.nvec, self.action_space.start
        self._row = (obs_space.shape[0], k)

    def _joint(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        n_obs, k = self._row
        joint = np.empty(self.observation_space.shape, dtype=np.float32)
        for i, a in enumerate(self.agents):
            joint[i, :n_obs] = obs[a]
        joint[:, n_obs:n_obs + k] = self._ids
        joint[:, n_obs + k:] = self.parallel.state()
        return joint

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs, _ = self.parallel.reset(seed=seed, options=options)
        return self._joint(obs), {}

    def step(self, action: Any):
        try:
            array = np.asarray(action)
        except (ValueError, TypeError, OverflowError):  # ragged or unconvertible
            array = np.asarray(None)
        if (array.dtype.kind not in "iu" or array.shape != self._nvec.shape
                or not (np.all(array >= self._start) and np.all(array - self._start < self._nvec))):
            raise DomainError(f"{self.task_name}: joint action {shown(action)} is not one action per agent in "
                              f"{self.action_space}")
        obs, rewards, terms, truncs, infos = self.parallel.step(
            {a: int(array[k]) for k, a in enumerate(self.agents)})
        ended = {a for a in self.agents if terms[a] or truncs[a]}
        if ended and len(ended) != len(self.agents):
            raise DomainError(f"{self.task_name}: agents {sorted(ended)} ended before the others (a joint episode "
                              "ends for every agent at once)")
        terminated = any(terms[a] for a in self.agents)
        truncated = not terminated and any(truncs[a] for a in self.agents)
        k = len(self.agents)
        info: dict[str, Any] = {
            "sparse_reward": sum(float(infos[a]["sparse_reward"]) for a in self.agents) / k,
            "dense_reward": sum(float(infos[a]["dense_reward"]) for a in self.agents) / k,
            "could_act": np.array([bool(infos[a].get("could_act", True)) for a in self.agents]),
        }
        if terminated or truncated:
            info["is_success"] = any(bool(infos[a].get("is_success", False)) for a in self.agents)
        reward = sum(float(rewards[a]) for a in self.agents) / k  # as np.mean: ((r0 + r1) + r2) / k
        return self._joint(obs), reward, terminated, truncated, info

    def render(self) -> Any:
        return self.parallel.render()

    def close(self) -> None:
        self.parallel.close()


class ResumableJointEnv(JointEnv):
    """A :class:`JointEnv` whose parallel env has the simulator-state hooks: exact resume."""

    def get_sim_state(self) -> Any:
        return self.parallel.get_sim_state()

    def set_sim_state(self, state: Any) -> None:
        self.parallel.set_sim_state(state)


def make_task_env(task: Task, reward: str = "sparse", **config: Any) -> gym.Env:
    """The env the harness runs for ``task``: its Gymnasium env, or a multi-agent task's :class:`JointEnv`."""
    if not task.multi_agent:
        return task.make(reward=reward, **config)
    parallel = task.make_parallel(reward=reward, **config)
    resumable = all(callable(getattr(parallel, hook, None)) for hook in SIM_STATE_HOOKS)
    return (ResumableJointEnv if resumable else JointEnv)(parallel, task.name, reward)
