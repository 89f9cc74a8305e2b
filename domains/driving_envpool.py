"""envpool's C++ port of highway-env's parking as a backend of the ``parking`` task (``env.backend=envpool``).

envpool 1.2.5 (the ``envpool`` extra) steps ``Parking-v0`` in C++, with highway-env 1.12.2's kinematics,
observation, reward and success test, at about 280 times highway-env's rate. What it cannot do decides what
it serves: its lot always has walls (``env.add_walls=false`` is refused), it has no parked cars, no other
highway-env config keys and no rendering; and it draws its resets from its own generator, so a seed gives
other episodes than highway-env's (equal dynamics, other start states: ``tests/test_driving_envpool.py``
copies envpool's start into highway-env and compares the two step for step).

:class:`EnvpoolParkingEnv` is one env (a pool of one) behind the same contract as
:class:`domains.driving.DrivingEnv`: the same spaces, the flattened observation, the sparse and dense
rewards (:func:`domains.driving.parking_rewards`) and ``info``. :class:`EnvpoolParkingVectorEnv` is N of
them in one pool, with same-step autoreset, equal step for step to Gymnasium's ``SyncVectorEnv`` of the
single env: in a pool seeded ``s`` env ``i`` is the single env seeded ``s + i``, as Gymnasium seeds a vector
env, and an ended env is reset at once (envpool would otherwise reset it on its next step, dropping that
step's action).
"""

from __future__ import annotations

import inspect
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector.utils import batch_space

from domains import base
from domains.base import DomainError
from domains.driving import GOAL_KEYS, DrivingEnv, ParkingConfig, heading_error, parking_rewards

ENVPOOL_TASK = "Parking-v0"
"""envpool's id of highway-env's ``parking-v0``."""

_INFO_TYPES = {"goal_distance": np.float64, "sparse_reward": np.float64, "dense_reward": np.float64,
               "crashed": np.bool_, "speed": np.float64, base.ACTION_CLIP_COUNT: np.int64, "is_success": np.bool_}
"""The dtypes of ``info``'s values as Gymnasium's SyncVectorEnv merges the single env's."""


def check_envpool_config(cfg: Any) -> None:
    """One :class:`DomainError` line for a ``ParkingConfig`` envpool's parking cannot serve."""
    problems = []
    if not cfg.add_walls:
        problems.append("its lot always has walls: env.add_walls=false is not served")
    if cfg.vehicles_count:
        problems.append("it has no parked cars: leave env.vehicles_count at 0")
    if not float(cfg.duration).is_integer():
        problems.append(f"its time limit is whole seconds, not env.duration={cfg.duration}")
    if cfg.highway_config:
        problems.append(f"it takes no other highway-env keys ({', '.join(sorted(cfg.highway_config))})")
    if problems:
        raise DomainError("env.backend=envpool cannot serve this parking config: " + "; ".join(problems))


def _envpool() -> Any:
    try:
        import envpool
    except ImportError:
        raise DomainError("env.backend=envpool needs envpool: pip install 'hypo-bench[envpool]'") from None
    return envpool


class _Parking:
    """What both envs share: the checked config, the spaces and goal weights of highway-env's parking (one
    highway-env env built with the same settings), and building a pool."""

    def __init__(self, reward: str, config: Any) -> None:
        base.check_reward_setting(reward)
        check_envpool_config(config)
        self.envpool = _envpool()
        reference = DrivingEnv("parking", reward, config=config)  # the spaces and constants, from highway-env
        self.observation_space = reference.observation_space
        self.action_space = reference.action_space
        highway = reference.highway_env.config
        self.weights = np.asarray(highway["reward_weights"], dtype=np.float64)
        self.power = float(inspect.signature(type(reference.highway_env).compute_reward).parameters["p"].default)
        reference.close()
        self.cfg = config
        self.reward_setting = reward
        self.max_episode_steps = int(round(config.duration * config.policy_frequency))

    def pool(self, num_envs: int, seed: int, threads: int = 1) -> Any:
        """envpool's parking with ``num_envs`` envs, env ``i`` seeded ``seed + i``; its own time limit one step
        past ours, so that ours (``duration * policy_frequency`` steps, as DrivingEnv's) decides."""
        c = self.cfg
        return self.envpool.make(ENVPOOL_TASK, env_type="gymnasium", num_envs=num_envs, seed=int(seed),
                                 num_threads=int(threads), duration=int(c.duration),
                                 simulation_frequency=int(c.simulation_frequency),
                                 policy_frequency=int(c.policy_frequency),
                                 max_episode_steps=self.max_episode_steps + 1)

    def flatten(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """Rows of envpool's Dict observation as DrivingEnv's flat float32 vectors, ``[N, 18]``."""
        return np.concatenate([np.asarray(obs[k], dtype=np.float32) for k in GOAL_KEYS], axis=1)

    def goal_distance(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """highway-env's weighted goal distance (minus its ``compute_reward``) per row, by its own operations
        (``np.dot`` of one row: a matrix product may sum in another order, and a row's bits would depend on N)."""
        diff = np.abs(np.asarray(obs["achieved_goal"], np.float64) - np.asarray(obs["desired_goal"], np.float64))
        return np.array([np.power(np.dot(row, self.weights), self.power) for row in diff])


def _first_seed(rng: np.random.Generator) -> int:
    """A pool's seed drawn from the env's own generator (a reset without a seed before any seeded one)."""
    return int(rng.integers(0, 2**31 - 1))


class EnvpoolParkingEnv(gym.Env):
    """One ``parking`` env on envpool (see the module doc); ``reset(seed=s)`` rebuilds its pool seeded ``s``,
    ``reset()`` continues the pool's generator. No rendering and no simulator-state hooks (a resumed run
    reseeds its envs)."""

    metadata = {"render_modes": []}

    def __init__(self, reward: str = "sparse", render_mode: str | None = None, config: Any = None) -> None:
        if render_mode is not None:
            raise DomainError("env.backend=envpool does not render: use the highway-env backend to draw")
        self._parking = _Parking(reward, config if config is not None else ParkingConfig())
        self.cfg = self._parking.cfg
        self.task = "parking"
        self.reward_setting = reward
        self.render_mode = None
        self.observation_space = self._parking.observation_space
        self.action_space = self._parking.action_space
        self.max_episode_steps = self._parking.max_episode_steps
        self._pool: Any = None
        self._elapsed = 0
        self._clip_count = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None or self._pool is None:
            self._pool = self._parking.pool(1, seed if seed is not None else _first_seed(self.np_random))
        obs, _ = self._pool.reset()
        self._elapsed = 0
        self._clip_count = 0
        return self._parking.flatten(obs)[0], {"goal_distance": float(self._parking.goal_distance(obs)[0])}

    def step(self, action):
        if self._pool is None:
            raise gym.error.ResetNeeded("Cannot call env.step() before calling env.reset()")
        action, clipped = base.check_action("driving/parking", self.action_space, action)
        self._clip_count += clipped
        obs, dense, terminated, truncated, pool_info = self._pool.step(np.asarray(action, np.float32)[None])
        self._elapsed += 1
        goal_distance = float(self._parking.goal_distance(obs)[0])
        crashed = bool(pool_info["crashed"][0])
        flat = self._parking.flatten(obs)[0]
        sparse, dense_value, success = parking_rewards(
            self.cfg, float(dense[0]), crashed, bool(pool_info["is_success"][0]), goal_distance,
            self.max_episode_steps - self._elapsed, heading_error(flat))
        terminated = bool(terminated[0])
        truncated = (bool(truncated[0]) or self._elapsed >= self.max_episode_steps) and not terminated
        info = {"goal_distance": goal_distance, "sparse_reward": sparse, "dense_reward": dense_value,
                "crashed": crashed, "speed": float(pool_info["speed"][0]), base.ACTION_CLIP_COUNT: self._clip_count}
        if terminated or truncated:
            info["is_success"] = success
        reward = sparse if self.reward_setting == "sparse" else dense_value
        return flat, reward, terminated, truncated, info

    def close(self) -> None:
        self._pool = None


class EnvpoolParkingVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` :class:`EnvpoolParkingEnv` in one pool, with same-step autoreset (see the module doc).
    ``threads``: envpool's worker threads (the numbers are the same with any count)."""

    def __init__(self, num_envs: int, reward: str = "sparse", config: Any = None, threads: int = 1) -> None:
        if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
            raise DomainError(f"num_envs must be a positive whole number, got {num_envs!r}")
        self._parking = _Parking(reward, config if config is not None else ParkingConfig())
        self.cfg = self._parking.cfg
        self.reward_setting = reward
        self.num_envs = num_envs
        self.threads = int(threads)
        self.single_observation_space = self._parking.observation_space
        self.single_action_space = self._parking.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.metadata = {"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}
        self.render_mode = None
        self.max_episode_steps = self._parking.max_episode_steps
        self._pool: Any = None
        self._rng = np.random.default_rng()
        self._elapsed = np.zeros(num_envs, dtype=np.int64)
        self._clip_count = np.zeros(num_envs, dtype=np.int64)

    def _check_actions(self, actions: Any) -> np.ndarray:
        """The actions each env steps with (``domains.base.check_action`` per row), clip counts updated."""
        checked = base.check_action_batch("driving/parking", self.single_action_space, self.action_space, actions,
                                          self._clip_count)
        return checked.astype(np.float32)

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        if seed is not None and not isinstance(seed, int):
            seeds = list(seed)
            if all(s is None for s in seeds):
                seed = None
            elif seeds and isinstance(seeds[0], int) and seeds == [seeds[0] + i for i in range(self.num_envs)]:
                seed = seeds[0]
            else:
                raise DomainError("env.backend=envpool seeds its envs as one pool: give one seed (env i gets "
                                  f"seed + i) or consecutive seeds, not {seeds!r}")
        if seed is not None or self._pool is None:
            self._pool = self._parking.pool(self.num_envs, seed if seed is not None else _first_seed(self._rng),
                                            self.threads)
        obs, _ = self._pool.reset()
        self._elapsed[:] = 0
        self._clip_count[:] = 0
        n = self.num_envs
        info = {"goal_distance": self._parking.goal_distance(obs), "_goal_distance": np.ones(n, dtype=bool)}
        return self._parking.flatten(obs), info

    def step(self, actions: Any):
        if self._pool is None:
            raise gym.error.ResetNeeded("Cannot call env.step() before calling env.reset()")
        actions = self._check_actions(actions)
        obs, dense, terminated, truncated, pool_info = self._pool.step(actions)
        self._elapsed += 1
        n = self.num_envs
        goal_distance = self._parking.goal_distance(obs)
        crashed = np.asarray(pool_info["crashed"], dtype=bool)
        parked = np.asarray(pool_info["is_success"], dtype=bool)
        sparse, dense_values, success = np.zeros(n), np.zeros(n), np.zeros(n, dtype=bool)
        flat = self._parking.flatten(obs)
        for i in range(n):
            sparse[i], dense_values[i], success[i] = parking_rewards(
                self.cfg, float(dense[i]), bool(crashed[i]), bool(parked[i]), float(goal_distance[i]),
                self.max_episode_steps - int(self._elapsed[i]), heading_error(flat[i]))
        terminated = np.asarray(terminated, dtype=bool).copy()
        truncated = (np.asarray(truncated, dtype=bool) | (self._elapsed >= self.max_episode_steps)) & ~terminated
        step_info = {"goal_distance": goal_distance, "sparse_reward": sparse, "dense_reward": dense_values,
                     "crashed": crashed, "speed": np.asarray(pool_info["speed"], np.float64),
                     base.ACTION_CLIP_COUNT: self._clip_count.copy()}
        ended = terminated | truncated
        infos: dict[str, Any] = {}
        if ended.any():
            done = np.nonzero(ended)[0]
            final_obs = np.full(n, None, dtype=object)
            for i in done:
                final_obs[i] = flat[i].copy()
            infos = {"final_obs": final_obs, "_final_obs": ended.copy(),
                     "final_info": _masked({**step_info, "is_success": success}, ended), "_final_info": ended.copy()}
            reset_obs, _ = self._pool.reset(done.astype(np.int32))
            flat[done] = self._parking.flatten(reset_obs)
            goal_distance = goal_distance.copy()
            goal_distance[done] = self._parking.goal_distance(reset_obs)
            self._elapsed[done] = 0
            self._clip_count[done] = 0
        live = ~ended
        if live.any():
            infos.update(_masked({k: v for k, v in step_info.items() if k != "goal_distance"}, live))
        infos.update({"goal_distance": goal_distance, "_goal_distance": np.ones(n, dtype=bool)})
        rewards = sparse if self.reward_setting == "sparse" else dense_values
        return flat, rewards.astype(np.float64), terminated, truncated, infos

    def close(self, **kwargs: Any) -> None:
        self._pool = None


def _masked(values: dict[str, np.ndarray], mask: np.ndarray) -> dict[str, np.ndarray]:
    return base.merged_info(values, mask, _INFO_TYPES)
