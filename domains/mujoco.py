"""Sparse-reward MuJoCo locomotion over Gymnasium's v5 environments.

Two sparse modes:

* ``levels`` (HYPO's, the default): +1 the first time each new level of forward progress is
  reached in an episode, ``level = floor((x - x0) / level_size)`` with 2 m levels;
* ``indicator`` (LOGO's): +1 on every step while ``x - x0`` exceeds a threshold (2 m; 20 m for
  HalfCheetah).

The dense reward is the v5 env's own. ``x0`` is the x position right after reset.

HalfCheetah's levels are 20 m, not 2 m: it cannot fall, so shorter levels are within a random
policy's reach and sparse PPO learns them; 20 m is the smallest size measured that is sparse on most
seeds while the demos still reach three levels. Ant keeps 2 m levels. The measurements behind both
(level sizes, seeds, budgets): docs/mujoco.md, "Why these settings".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

from domains import base
from domains.base import Domain, DomainError, Task, check_reward_setting, setting, sparse_setting

SPARSE_MODES = ("levels", "indicator")

# name -> (v5 env id, indicator threshold in m, distance in m that counts as success)
_TASKS = {
    "hopper": ("Hopper-v5", 2.0, 10.0),
    "walker2d": ("Walker2d-v5", 2.0, 10.0),
    "halfcheetah": ("HalfCheetah-v5", 20.0, 40.0),
    "ant": ("Ant-v5", 2.0, 10.0),
}


@dataclass
class SparseLocomotionConfig:
    """The settings of a sparse locomotion env (``--set env.KEY=VALUE``). The sparse-reward ones leave
    the dense return unchanged, so runs with any value of them share the task's shipped data."""

    sparse_mode: str = sparse_setting("levels", choices=SPARSE_MODES)
    """``levels`` (HYPO's: +1 per newly reached level) or ``indicator`` (LOGO's: +1 per step past a threshold)."""
    level_size: float = sparse_setting(2.0, low=0, low_open=True)
    """Metres of forward progress per level (``levels`` mode)."""
    indicator_threshold: float = sparse_setting(2.0)
    """Metres past the start beyond which every step pays +1 (``indicator`` mode; HalfCheetah: 20)."""
    success_distance: float = sparse_setting(10.0, low=0)
    """Forward progress (m) an episode must reach to count as a success (HalfCheetah: 40)."""
    max_episode_steps: int = setting(1000, low=1, high=10**6)
    """Time limit (steps); the env truncates itself there."""
    full_info: bool = sparse_setting(False)
    """Pass the v5 env's own info keys on (they cost about 13% of 8-env training speed)."""
    v5_kwargs: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments of the underlying v5 env (``{'include_cfrc_ext_in_observation': True}``: Ant's forces)."""


class SparseLocomotionEnv(gym.Env):
    """A v5 MuJoCo env whose reward is sparse forward progress (or its own dense reward).

    The wrapped env is held unwrapped, so this class is what ``env.unwrapped`` returns and what
    Gymnasium's checker sees. It applies its own time limit (1000 steps), so the final step's
    ``info`` (with ``is_success``) is produced here. ``info`` holds ``x_progress``, ``sparse_reward``,
    ``dense_reward`` and ``max_level``; ``full_info=True`` adds the v5 env's own keys.
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 125}

    def __init__(
        self,
        base_env_id: str,
        reward: str = "sparse",
        sparse_mode: str = "levels",
        level_size: float = 2.0,
        indicator_threshold: float = 2.0,
        success_distance: float = 10.0,
        max_episode_steps: int = 1000,
        full_info: bool = False,
        render_mode: str | None = None,
        **base_kwargs: Any,
    ) -> None:
        check_reward_setting(reward)
        if sparse_mode not in SPARSE_MODES:
            raise DomainError(f"unknown sparse_mode {sparse_mode!r} (valid: {', '.join(SPARSE_MODES)})")
        if not (level_size > 0 and math.isfinite(level_size)):
            raise DomainError(f"level_size must be a positive number, got {level_size!r}")
        if not math.isfinite(indicator_threshold):
            raise DomainError(f"indicator_threshold must be finite, got {indicator_threshold!r}")
        self.reward_setting = reward
        self.sparse_mode = sparse_mode
        self.level_size = float(level_size)
        self.indicator_threshold = float(indicator_threshold)
        self.success_distance = float(success_distance)
        if max_episode_steps <= 0:
            raise DomainError(f"max_episode_steps must be positive, got {max_episode_steps!r}")
        self.max_episode_steps = int(max_episode_steps)
        # A vector env merges every info key of every sub-env on every step: the v5 env's six keys
        # (x_position, x_velocity, reward terms) cost about 13% of 8-env PPO training, so they are
        # passed on only when asked for.
        self.full_info = bool(full_info)
        self._elapsed = 0
        self.render_mode = render_mode
        # The unwrapped v5 class: no duplicate checker/time-limit wrappers inside ours.
        self._base = gym.make(base_env_id, render_mode=render_mode, **base_kwargs).unwrapped
        self.observation_space = self._base.observation_space
        self.action_space = self._base.action_space
        self.metadata = {**self.metadata, "render_fps": self._base.metadata.get("render_fps", 125)}
        self._x0 = 0.0
        self._max_level = 0
        self.task_name = base_env_id
        """What a refused action's DomainError names (``mujoco/<task>`` when built by :func:`make_sparse_env`)."""
        self._clip_count = 0

    def _x_position(self) -> float:
        # Ant's x is its torso's; the planar robots' is the root slide joint qpos[0].
        if hasattr(self._base, "_main_body"):
            return float(self._base.data.body(self._base._main_body).xpos[0])
        return float(self._base.data.qpos[0])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        obs, info = self._base.reset(seed=seed, options=options)
        self._x0 = self._x_position()
        self._max_level = 0
        self._elapsed = 0
        self._clip_count = 0
        info = dict(info) if self.full_info else {}
        info["x_progress"] = 0.0
        return obs, info

    def sparse_reward(self, progress: float) -> float:
        """The sparse reward for a step that ends at ``progress`` metres past the start."""
        if self.sparse_mode == "indicator":
            return 1.0 if progress > self.indicator_threshold else 0.0
        level = math.floor(progress / self.level_size)
        if level > self._max_level:
            # Each newly reached level pays once; skipping levels in one step pays for each.
            paid = level - self._max_level
            self._max_level = level
            return float(paid)
        return 0.0

    def step(self, action):
        # MuJoCo drops a non-finite control with a warning and the v5 reward's control cost becomes NaN:
        # non-finite and out-of-range components are clipped here, a malformed action is one DomainError.
        action, clipped = base.check_action(self.task_name, self.action_space, action)
        self._clip_count += clipped
        obs, dense, terminated, truncated, info = self._base.step(action)
        self._elapsed += 1
        # The time limit lives here (not in a TimeLimit wrapper) so the last step's info is ours.
        truncated = bool(truncated) or self._elapsed >= self.max_episode_steps
        progress = self._x_position() - self._x0
        sparse = self.sparse_reward(progress)
        info = dict(info) if self.full_info else {}
        info["x_progress"] = progress
        info["sparse_reward"] = sparse
        info["dense_reward"] = float(dense)
        info["max_level"] = self._max_level
        info[base.ACTION_CLIP_COUNT] = self._clip_count
        if terminated or truncated:
            info["is_success"] = bool(progress >= self.success_distance)
        reward = sparse if self.reward_setting == "sparse" else float(dense)
        return obs, reward, bool(terminated), bool(truncated), info

    def render(self):
        return self._base.render()

    def close(self) -> None:
        self._base.close()

    # The harness's optional exact-resume hook (domains.base.SIM_STATE_HOOKS): all that the next steps
    # and resets depend on, so a resumed training continues the same episodes bit for bit.
    def get_sim_state(self) -> dict[str, Any]:
        """The simulator's integration state (qpos, qvel, warm start, ...), both reset RNGs and the
        episode's progress counters."""
        return {**physics_state(self._base.model, self._base.data),
                "base_rng": self._base.np_random.bit_generator.state,
                "rng": self.np_random.bit_generator.state, "x0": self._x0, "max_level": self._max_level,
                "elapsed": self._elapsed, "clip_count": self._clip_count}

    def set_sim_state(self, state: dict[str, Any]) -> None:
        """Put back what :meth:`get_sim_state` returned."""
        put_physics_state(self._base.model, self._base.data, state)
        self._base.np_random.bit_generator.state = state["base_rng"]
        self.np_random.bit_generator.state = state["rng"]
        self._x0, self._max_level, self._elapsed = float(state["x0"]), int(state["max_level"]), int(state["elapsed"])
        self._clip_count = int(state.get("clip_count", 0))  # a checkpoint from before the count: 0

    # Convenience for tests and tools: put the robot somewhere.
    def set_state(self, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Set the MuJoCo state (as ``MujocoEnv.set_state``)."""
        self._base.set_state(qpos, qvel)

    @property
    def data(self):
        """The MuJoCo ``MjData`` of the simulated robot."""
        return self._base.data

    @property
    def init_qpos(self) -> np.ndarray:
        return self._base.init_qpos

    @property
    def init_qvel(self) -> np.ndarray:
        return self._base.init_qvel


def physics_state(model: mujoco.MjModel, data: mujoco.MjData) -> dict[str, np.ndarray]:
    """The physics part of a saved env state: MuJoCo's integration state and the body positions."""
    physics = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_INTEGRATION))
    mujoco.mj_getState(model, data, physics, mujoco.mjtState.mjSTATE_INTEGRATION)
    # Ant-v5 reads its torso's xpos (derived, from the last step's forward pass) before it steps.
    return {"physics": physics, "xpos": data.xpos.copy()}


def put_physics_state(model: mujoco.MjModel, data: mujoco.MjData, state: dict[str, Any]) -> None:
    """Put back what :func:`physics_state` saved (one DomainError if it is of another model's size)."""
    physics = np.asarray(state["physics"], dtype=np.float64)
    if physics.shape != (mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_INTEGRATION),):
        raise DomainError(f"a simulator state of {physics.size} numbers does not fit this model")
    mujoco.mj_setState(model, data, physics, mujoco.mjtState.mjSTATE_INTEGRATION)
    # The next step recomputes every other derived quantity from the state (no mj_forward here: it
    # would give xpos of the restored qpos, not the lagging one the original env held).
    data.xpos[:] = state["xpos"]


def make_sparse_env(task: str, reward: str = "sparse", **config: Any) -> SparseLocomotionEnv:
    """Entry point Gymnasium calls for ``hypo_bench/<Task>-v0``."""
    if task not in _TASKS:
        raise DomainError(f"unknown mujoco task {task!r} (valid: {', '.join(_TASKS)})")
    base_id, threshold, success = _TASKS[task]
    config.setdefault("indicator_threshold", threshold)
    config.setdefault("success_distance", success)
    base_kwargs = dict(config.pop("v5_kwargs", None) or {})
    env = SparseLocomotionEnv(base_id, reward=reward, **config, **base_kwargs)
    env.task_name = f"mujoco/{task}"
    return env


def _task(name: str, env_name: str, description: str, **defaults: Any) -> Task:
    return Task(
        name=name,
        env_name=env_name,
        entry_point="domains.mujoco:make_sparse_env",
        vector_entry_point="domains.mujoco_vector:make_sparse_vector_env",
        description=description,
        kwargs={"task": name, "indicator_threshold": _TASKS[name][1], "success_distance": _TASKS[name][2],
                **defaults},
        config_class=SparseLocomotionConfig,
    )


DOMAIN = Domain(
    name="mujoco",
    description="Sparse-reward MuJoCo locomotion (Gymnasium v5): +1 per new 2 m level (or LOGO's indicator)",
    tasks={
        "hopper": _task("hopper", "Hopper", "Hopper-v5, sparse forward-progress reward"),
        "walker2d": _task("walker2d", "Walker2d", "Walker2d-v5, sparse forward-progress reward"),
        # HalfCheetah cannot fall, so short levels are not sparse there: sparse PPO learned 2, 5, 10 and 15 m
        # levels on some seeds, 20 m levels on none (module docstring).
        "halfcheetah": _task("halfcheetah", "HalfCheetah",
                             "HalfCheetah-v5, sparse forward-progress reward (20 m levels)", level_size=20.0),
        # Ant-v5 without its 78 contact-force entries (27 observations, not 105): the paper's Ant was gym's
        # v2 class, whose contact forces are all zeros under mujoco-py >= 2.0, so leaving them out most
        # likely keeps the information its agents had, and shrinks the nets' input and the demos fourfold.
        "ant": _task("ant", "Ant", "Ant-v5 (no contact forces in the observation), sparse forward-progress reward",
                     v5_kwargs={"include_cfrc_ext_in_observation": False}),
    },
    default_task="hopper",
    simulator_packages=("mujoco", "gymnasium"),
)
