"""N sparse locomotion envs as one Gymnasium vector env on one MuJoCo model.

The physics steps each ``MjData`` in turn (``mj_step`` with the frame skip); everything around it
(observations, rewards, terminations, the sparse reward, reset noise, the info) is computed in numpy for
all N at once. It is equal, step for step and bit for bit, to Gymnasium's ``SyncVectorEnv`` of
:class:`domains.mujoco.SparseLocomotionEnv` with same-step autoreset: the same seeds give the same
observations, rewards, flags and infos (``tests/test_mujoco_vector.py``), and its saved simulator states
are the single env's, so a checkpoint resumes on either.

Every setting is read from one instance of the v5 env, so the v5 keyword arguments (weights, ranges,
noise, ``include_cfrc_ext_in_observation``) mean what they mean there.
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium.envs.mujoco.ant_v5 import AntEnv
from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv
from gymnasium.envs.mujoco.hopper_v5 import HopperEnv
from gymnasium.envs.mujoco.walker2d_v5 import Walker2dEnv
from gymnasium.utils import seeding
from gymnasium.vector.utils import batch_space

from domains import base
from domains.base import DomainError
from domains.mujoco import make_sparse_env, physics_state, put_physics_state

_INFO_KEYS = ("x_progress", "sparse_reward", "dense_reward", "max_level", base.ACTION_CLIP_COUNT)
"""What the single env's step info holds (``full_info=False``), in its order; the last step adds is_success."""
_INFO_TYPES = {"x_progress": np.float64, "sparse_reward": np.float64, "dense_reward": np.float64,
               "max_level": np.int64, base.ACTION_CLIP_COUNT: np.int64, "is_success": np.bool_}
"""The arrays SyncVectorEnv makes of them (float -> float64, int -> int64, bool -> bool)."""


@dataclass(frozen=True)
class _Robot:
    """What one v5 env computes around its physics, read from an instance of it."""

    kind: str
    """``hopper``, ``walker2d``, ``halfcheetah`` or ``ant`` (the v5 class)."""
    frame_skip: int
    dt: float
    init_qpos: np.ndarray
    init_qvel: np.ndarray
    noise: float
    """Reset noise scale: qpos uniform in +-noise; qvel the same (planar walkers) or noise x normal."""
    qpos_skip: int
    """Leading qpos entries left out of the observation."""
    forward_weight: float
    ctrl_weight: float
    healthy_reward: float
    terminate_when_unhealthy: bool
    healthy_z: tuple[float, float]
    healthy_angle: tuple[float, float]
    healthy_state: tuple[float, float]
    contact_weight: float
    contact_range: tuple[float, float]
    cfrc_in_obs: bool
    main_body: int
    """Ant: the body whose x is the robot's (its xpos lags the state by one substep, as in the v5 env)."""

    @classmethod
    def of(cls, env: gym.Env) -> _Robot:
        kinds = {HopperEnv: "hopper", Walker2dEnv: "walker2d", HalfCheetahEnv: "halfcheetah", AntEnv: "ant"}
        kind = kinds.get(type(env))
        if kind is None:
            raise DomainError(f"no vector env for {type(env).__name__}")
        nan2 = (math.nan, math.nan)
        skip = (2 if kind == "ant" else 1) if env._exclude_current_positions_from_observation else 0
        return cls(
            kind=kind, frame_skip=int(env.frame_skip), dt=env.dt, init_qpos=env.init_qpos.copy(),
            init_qvel=env.init_qvel.copy(), noise=env._reset_noise_scale, qpos_skip=skip,
            forward_weight=env._forward_reward_weight, ctrl_weight=env._ctrl_cost_weight,
            healthy_reward=getattr(env, "_healthy_reward", 0.0),
            terminate_when_unhealthy=bool(getattr(env, "_terminate_when_unhealthy", False)),
            healthy_z=getattr(env, "_healthy_z_range", nan2), healthy_angle=getattr(env, "_healthy_angle_range", nan2),
            healthy_state=getattr(env, "_healthy_state_range", nan2),
            contact_weight=getattr(env, "_contact_cost_weight", 0.0),
            contact_range=getattr(env, "_contact_force_range", nan2),
            cfrc_in_obs=bool(getattr(env, "_include_cfrc_ext_in_observation", False)),
            main_body=env.model.body(env._main_body).id if kind == "ant" else -1,
        )

    def healthy(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """The v5 ``is_healthy`` of each row (HalfCheetah has none: all True, never used)."""
        if self.kind == "hopper":
            state = np.concatenate((qpos, qvel), axis=1)[:, 2:]
            low, high = self.healthy_state
            ok = np.all(np.logical_and(low < state, state < high), axis=1)
            return ok & self._in(qpos[:, 1], self.healthy_z) & self._in(qpos[:, 2], self.healthy_angle)
        if self.kind == "walker2d":
            return self._in(qpos[:, 1], self.healthy_z) & self._in(qpos[:, 2], self.healthy_angle)
        if self.kind == "ant":
            z_low, z_high = self.healthy_z
            finite = np.isfinite(qpos).all(axis=1) & np.isfinite(qvel).all(axis=1)
            return finite & (z_low <= qpos[:, 2]) & (qpos[:, 2] <= z_high)
        return np.ones(len(qpos), dtype=bool)

    @staticmethod
    def _in(values: np.ndarray, bounds: tuple[float, float]) -> np.ndarray:
        return (bounds[0] < values) & (values < bounds[1])

    def observe(self, qpos: np.ndarray, qvel: np.ndarray, cfrc: np.ndarray | None) -> np.ndarray:
        """The v5 ``_get_obs`` of each row."""
        velocity = np.clip(qvel, -10, 10) if self.kind in ("hopper", "walker2d") else qvel
        parts = [qpos[:, self.qpos_skip:], velocity]
        if self.cfrc_in_obs:
            forces = np.clip(cfrc, *self.contact_range)[:, 1:]
            parts.append(forces.reshape(len(forces), -1))
        return np.concatenate(parts, axis=1)

    def reward(self, x_velocity: np.ndarray, healthy: np.ndarray, actions: np.ndarray,
               cfrc: np.ndarray | None) -> np.ndarray:
        """The v5 reward of each row, with the v5 env's operations in its order (the same floating-point result)."""
        ctrl_cost = self.ctrl_weight * np.sum(np.square(actions), axis=1)
        if self.kind == "halfcheetah":
            return self.forward_weight * x_velocity - ctrl_cost
        if self.kind == "ant":
            forces = np.clip(cfrc, *self.contact_range)
            contact_cost = self.contact_weight * np.sum(np.square(forces.reshape(len(forces), -1)), axis=1)
            return (x_velocity * self.forward_weight + healthy * self.healthy_reward) - (ctrl_cost + contact_cost)
        return (self.forward_weight * x_velocity + healthy * self.healthy_reward) - ctrl_cost


class SparseLocomotionVectorEnv(gym.vector.VectorEnv):
    """``num_envs`` copies of a sparse locomotion env (:func:`domains.mujoco.make_sparse_env`'s), stepped as
    one, with same-step autoreset. The simulator-state hooks are per env: :meth:`get_sim_states`,
    :meth:`set_sim_states`. ``threads`` > 1 steps the envs' physics on that many threads (MuJoCo releases the
    GIL in ``mj_step``; each env's numbers are the same with any count)."""

    def __init__(self, num_envs: int, task: str, reward: str = "sparse", threads: int = 1, **config: Any) -> None:
        if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
            raise DomainError(f"num_envs must be a positive whole number, got {num_envs!r}")
        if not isinstance(threads, int) or isinstance(threads, bool) or threads < 1:
            raise DomainError(f"threads must be a positive whole number, got {threads!r}")
        if config.get("full_info") or config.get("render_mode") is not None:
            raise DomainError("the MuJoCo vector env has neither the v5 env's own info keys nor rendering: "
                              "use Gymnasium's SyncVectorEnv (--set train.vector_env=sync)")
        # One single env, built and checked as make_sparse_env builds it: its settings and its model are used.
        self._single = make_sparse_env(task, reward=reward, **config)
        single = self._single
        self.task_name = single.task_name
        self.reward_setting, self.sparse_mode = single.reward_setting, single.sparse_mode
        self.level_size, self.indicator_threshold = single.level_size, single.indicator_threshold
        self.success_distance, self.max_episode_steps = single.success_distance, single.max_episode_steps
        self.robot = _Robot.of(single._base)
        self.model = single._base.model
        self.datas = [mujoco.MjData(self.model) for _ in range(num_envs)]
        self.num_envs = num_envs
        self.single_observation_space = single.observation_space
        self.single_action_space = single.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.metadata = {"autoreset_mode": gym.vector.AutoresetMode.SAME_STEP}
        self.render_mode = None
        # Both reset RNGs of each single env: the v5 env's (draws the reset noise) and the wrapper's (seeded
        # beside it, drawn from by nothing; kept so the saved states are the single env's).
        self._base_rngs: list[np.random.Generator | None] = [None] * num_envs
        self._outer_rngs: list[np.random.Generator | None] = [None] * num_envs
        self._x0 = np.zeros(num_envs)
        self._max_level = np.zeros(num_envs, dtype=np.int64)
        self._elapsed = np.zeros(num_envs, dtype=np.int64)
        self._clip_count = np.zeros(num_envs, dtype=np.int64)
        self._needs_forces = self.robot.kind == "ant"
        self._was_reset = False
        threads = min(threads, num_envs)
        self._pool = ThreadPoolExecutor(threads, thread_name_prefix="mujoco") if threads > 1 else None
        self._chunks = [list(chunk) for chunk in np.array_split(np.arange(num_envs), threads)]
        nq, nv = self.model.nq, self.model.nv
        self._qpos, self._qvel = np.zeros((num_envs, nq)), np.zeros((num_envs, nv))
        self._cfrc = np.zeros((num_envs, self.model.nbody, 6)) if self._needs_forces else None

    # ------------------------------------------------------------------ the per-env pieces
    def _x_positions(self) -> np.ndarray:
        if self.robot.kind == "ant":
            return np.array([d.xpos[self.robot.main_body, 0] for d in self.datas])
        return self._qpos[:, 0].copy()

    def _gather(self, indices: range | np.ndarray) -> None:
        for i in indices:
            d = self.datas[i]
            self._qpos[i] = d.qpos
            self._qvel[i] = d.qvel
            if self._cfrc is not None:
                self._cfrc[i] = d.cfrc_ext

    def _reset_one(self, i: int, seed: int | None) -> None:
        if seed is not None:
            self._base_rngs[i], _ = seeding.np_random(seed)
            self._outer_rngs[i], _ = seeding.np_random(seed)
        if self._base_rngs[i] is None:
            self._base_rngs[i], _ = seeding.np_random()
        rng, robot, d = self._base_rngs[i], self.robot, self.datas[i]
        mujoco.mj_resetData(self.model, d)
        qpos = robot.init_qpos + rng.uniform(low=-robot.noise, high=robot.noise, size=self.model.nq)
        if robot.kind in ("hopper", "walker2d"):
            qvel = robot.init_qvel + rng.uniform(low=-robot.noise, high=robot.noise, size=self.model.nv)
        else:
            qvel = robot.init_qvel + robot.noise * rng.standard_normal(self.model.nv)
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        mujoco.mj_forward(self.model, d)
        self._max_level[i] = self._elapsed[i] = self._clip_count[i] = 0

    def _observe(self, rows: np.ndarray | slice) -> np.ndarray:
        cfrc = None if self._cfrc is None else self._cfrc[rows]
        return self.robot.observe(self._qpos[rows], self._qvel[rows], cfrc)

    def _check_actions(self, actions: Any) -> np.ndarray:
        """The actions each env steps with (``domains.base.check_action`` per row), clip counts updated."""
        space, n = self.single_action_space, self.num_envs
        if type(actions) is np.ndarray and actions.shape == (n, *space.shape) and actions.dtype.kind == "f":
            if np.all(actions >= space.low) and np.all(actions <= space.high):  # the common case, as it is
                return actions
        return base.check_action_batch(self.task_name, space, self.action_space, actions, self._clip_count)

    def _physics(self, indices: Any, actions: np.ndarray) -> None:
        model, skip = self.model, self.robot.frame_skip
        for i in indices:
            d = self.datas[i]
            d.ctrl[:] = actions[i]
            mujoco.mj_step(model, d, nstep=skip)
            if self._needs_forces:  # Ant's contact cost reads cfrc_ext, which only this computes
                mujoco.mj_rnePostConstraint(model, d)

    # ------------------------------------------------------------------ the vector env API
    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
            if len(seeds) != self.num_envs:
                raise DomainError(f"{len(seeds)} seeds for {self.num_envs} envs")
        for i, s in enumerate(seeds):
            self._reset_one(i, s)
        self._was_reset = True
        self._gather(range(self.num_envs))
        self._x0 = self._x_positions()
        info = {"x_progress": np.zeros(self.num_envs), "_x_progress": np.ones(self.num_envs, dtype=bool)}
        return self._observe(slice(None)), info

    def step(self, actions: Any):
        if not self._was_reset:  # as Gymnasium's OrderEnforcing wrapper around each single env
            raise gym.error.ResetNeeded("Cannot call env.step() before calling env.reset()")
        actions = self._check_actions(actions)
        robot, n = self.robot, self.num_envs
        before = self._x_positions() if robot.kind == "ant" else None
        x_before = self._qpos[:, 0].copy()
        if self._pool is None:
            self._physics(range(n), actions)
        else:
            for done in [self._pool.submit(self._physics, chunk, actions) for chunk in self._chunks]:
                done.result()
        self._gather(range(n))
        self._elapsed += 1
        x_after = self._x_positions()
        x_velocity = (x_after - before if before is not None else self._qpos[:, 0] - x_before) / robot.dt
        healthy = robot.healthy(self._qpos, self._qvel)
        dense = robot.reward(x_velocity, healthy, actions, self._cfrc)
        terminated = ~healthy & robot.terminate_when_unhealthy
        truncated = self._elapsed >= self.max_episode_steps
        obs = self._observe(slice(None))
        progress = x_after - self._x0
        sparse = self._sparse(progress)
        rewards = sparse if self.reward_setting == "sparse" else dense.astype(np.float64)
        step_info = {"x_progress": progress, "sparse_reward": sparse, "dense_reward": dense.astype(np.float64),
                     "max_level": self._max_level.copy(), base.ACTION_CLIP_COUNT: self._clip_count.copy()}
        ended = terminated | truncated
        infos: dict[str, Any] = {}
        if ended.any():
            done = np.nonzero(ended)[0]
            final_obs = np.full(n, None, dtype=object)
            for i in done:
                final_obs[i] = obs[i].copy()
            final_info = self._masked({**step_info, "is_success": progress >= self.success_distance}, ended)
            infos = {"final_obs": final_obs, "_final_obs": ended.copy(), "final_info": final_info,
                     "_final_info": ended.copy()}
            for i in done:
                self._reset_one(int(i), None)
            self._gather(done)
            obs[done] = self._observe(done)
            x0 = self._x_positions()
            self._x0[done] = x0[done]
        # Where every env ended, the step's keys are only in final_info (the reset's info has x_progress alone).
        live = ~ended
        if live.any():
            infos.update(self._masked({k: v for k, v in step_info.items() if k != "x_progress"}, live))
        progress_now = np.where(ended, 0.0, progress)
        infos.update({"x_progress": progress_now, "_x_progress": np.ones(n, dtype=bool)})
        return obs, rewards.astype(np.float64), terminated, truncated, infos

    @staticmethod
    def _masked(values: dict[str, np.ndarray], mask: np.ndarray) -> dict[str, np.ndarray]:
        return base.merged_info(values, mask, _INFO_TYPES)

    def _sparse(self, progress: np.ndarray) -> np.ndarray:
        if self.sparse_mode == "indicator":
            return np.where(progress > self.indicator_threshold, 1.0, 0.0)
        level = np.floor(progress / self.level_size).astype(np.int64)
        paid = np.maximum(level - self._max_level, 0)
        self._max_level = np.maximum(self._max_level, level)
        return paid.astype(np.float64)

    def close(self, **kwargs: Any) -> None:
        if self._pool is not None:
            self._pool.shutdown()
        self._single.close()

    # ------------------------------------------------------------------ exact resume, per env
    def get_sim_states(self) -> list[dict[str, Any]]:
        """Each env's state in :meth:`domains.mujoco.SparseLocomotionEnv.get_sim_state`'s format."""
        states = []
        for i, d in enumerate(self.datas):
            for rngs in (self._base_rngs, self._outer_rngs):
                if rngs[i] is None:  # never seeded: drawn from entropy on first use, as Gymnasium's np_random
                    rngs[i], _ = seeding.np_random()
            states.append({**physics_state(self.model, d),
                           "base_rng": self._base_rngs[i].bit_generator.state,
                           "rng": self._outer_rngs[i].bit_generator.state, "x0": float(self._x0[i]),
                           "max_level": int(self._max_level[i]), "elapsed": int(self._elapsed[i]),
                           "clip_count": int(self._clip_count[i])})
        return states

    def set_sim_states(self, states: list[dict[str, Any]]) -> None:
        """Put back what :meth:`get_sim_states` (or the single envs' ``get_sim_state``) returned."""
        if len(states) != self.num_envs:
            raise DomainError(f"{len(states)} simulator states for {self.num_envs} envs")
        for i, (d, state) in enumerate(zip(self.datas, states, strict=True)):
            put_physics_state(self.model, d, state)
            for rngs, key in ((self._base_rngs, "base_rng"), (self._outer_rngs, "rng")):
                rng = np.random.Generator(np.random.PCG64())
                rng.bit_generator.state = state[key]
                rngs[i] = rng
            self._x0[i], self._max_level[i] = float(state["x0"]), int(state["max_level"])
            self._elapsed[i], self._clip_count[i] = int(state["elapsed"]), int(state.get("clip_count", 0))
        self._gather(range(self.num_envs))


def make_sparse_vector_env(
    num_envs: int, task: str, reward: str = "sparse", **config: Any
) -> SparseLocomotionVectorEnv:
    """Gymnasium's ``vector_entry_point`` for ``hypo_bench/<Task>-v0``
    (``gymnasium.make_vec(id, n, vectorization_mode="vector_entry_point")``)."""
    return SparseLocomotionVectorEnv(num_envs, task, reward=reward, **config)
