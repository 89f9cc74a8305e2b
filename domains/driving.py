"""Driving: highway-env tasks with a sparse success reward.

Two tasks over highway-env 1.12.2 (pinned), each a :class:`DrivingEnv` with a typed config:

* ``parking`` (default): highway-env's ``parking-v0`` (continuous acceleration and steering) on its walled
  lot, 40 s at 3 decisions a second. Sparse:
  +1 on the step the car is parked (highway-env's success test; the episode ends), -1 on a crash (the
  episode ends), 0 otherwise. Dense: highway-env's own reward (minus the weighted goal distance per step,
  -5 on a crash), and a crash also costs the goal distance for every step left to the time limit (with
  highway-env's reward alone a dense PPO expert learned to crash early).
* ``highway``: highway-env's ``highway-fast-v0`` (5 discrete meta-actions) with an arrival: +1 once, on
  the step the car first gets 750 m past its start (a mean 25 m/s, its start speed, over the 30 s), -1
  on a crash (the episode ends); the arrival does not end the episode (the dense reward pays per step).
  Dense: highway-env's own, in [0, 1] per step (speed, right lane, collision).

Observations are flattened to one float32 vector (parking: ``observation, achieved_goal,
desired_goal``; highway: the 5 x 5 Kinematics table row by row); see :class:`DrivingEnv`.

Settings chosen by measurement (``benchmarks/driving_speed.py``): why ``highway`` and not merge or
roundabout (a random policy or one constant action solves those), the vehicle count and frequencies
kept, parking's walled lot, 40 s limit and 3 Hz, the speed, and the shipped data: docs/driving.md (its tables,
and "Why these settings").
"""

from __future__ import annotations

import math
import os
import types
from collections import OrderedDict
from dataclasses import dataclass, field, fields
from typing import Any

import gymnasium as gym
import numpy as np

from domains import base
from domains.base import Domain, DomainError, Task, check_reward_setting, setting, sparse_setting

# Order in which a Dict observation's parts are concatenated (highway-env's goal observations);
# any other Dict observation is concatenated in sorted key order.
GOAL_KEYS = ("observation", "achieved_goal", "desired_goal")

BACKENDS = ("highway-env", "envpool")
"""Simulators of ``parking`` (``env.backend``)."""

# The typed fields that are highway-env config keys; highway_config may not set them again.
_TYPED_KEYS = ("simulation_frequency", "policy_frequency", "duration", "vehicles_count", "add_walls")


@dataclass
class ParkingConfig:
    """Settings of ``parking`` (``--set env.KEY=VALUE``): highway-env's ``parking-v0`` (a goal-conditioned
    continuous-control task: steer and accelerate into a goal spot). The sparse-reward ones leave the
    dense return unchanged, so runs with any value of them share the task's shipped data."""

    simulation_frequency: int = setting(15, low=1, high=1000)
    """Simulation steps per second (highway-env's parking: 15); a multiple of ``policy_frequency``."""
    policy_frequency: int = setting(3, low=1, high=1000)
    """Agent decisions per second (highway-env's parking: 5); 3: fewer decisions an episode, which a demo-guided
    learner turns into parks where at 5 it does not (docs/driving.md)."""
    duration: float = setting(40.0, low=0, low_open=True)
    """Time limit in simulated seconds, a truncation (highway-env's parking: 100): 40 s are 120 steps at 3 Hz,
    time for a car that starts facing away to turn within the walls."""
    vehicles_count: int = setting(0, low=0, high=200)
    """Parked vehicles in random spots (highway-env's parking: 0; its parking-parked-v0: 10)."""
    add_walls: bool = True
    """Walls around the lot (highway-env's parking: on); a crash into one ends the episode."""
    success_reward: float = sparse_setting(1.0)
    """Sparse reward on the step the car is parked (highway-env's success test; the episode ends)."""
    crash_reward: float = sparse_setting(-1.0)
    """Sparse reward on the step the car hits a wall or a parked vehicle (the episode ends)."""
    crash_charges_time_left: bool = True
    """Dense reward: a crash also costs the steps left to the time limit at the crash step's per-step cost,
    so crashing never ends the episode cheaper than standing still (False: highway-env's reward as is)."""
    heading_weight: float = setting(0.0, low=0)
    """Dense reward: a further cost per step of this weight times the heading error (``|cos h - cos h_goal| +
    |sin h - sin h_goal|``, 0 to 2.8); highway-env's own weight on it is 0.02 under a square root, so a car
    standing in the spot reversed costs only 0.2 a step (docs/driving.md)."""
    success_bonus: float = setting(0.0, low=0)
    """Dense reward added on the step the car is parked (highway-env's success test)."""
    crash_penalty: float = setting(0.0, low=0)
    """Dense reward: a further cost on the step the car crashes (highway-env's own is 5; the time-left charge
    is small for a crash next to the spot)."""
    highway_config: dict[str, Any] = field(default_factory=dict)
    """Other keys of highway-env's ``ParkingEnv.default_config()``, passed to its ``configure()``."""
    backend: str = setting("highway-env", choices=BACKENDS, data_neutral=True)
    """The simulator: highway-env itself, or envpool's C++ port of it (the envpool extra; walls on, no parked
    cars: ``domains/driving_envpool.py``). The same dynamics and rewards, so the same data."""


@dataclass
class HighwayConfig:
    """Settings of ``highway`` (``--set env.KEY=VALUE``): highway-env's ``highway-fast-v0`` (5 discrete
    meta-actions: lane left, idle, lane right, faster, slower) with an arrival reward. The sparse-reward
    ones leave the dense return unchanged, so runs with any value of them share the task's shipped data."""

    simulation_frequency: int = setting(5, low=1, high=1000)
    """Simulation steps per second (highway-fast: 5; highway-v0: 15); a multiple of ``policy_frequency``."""
    policy_frequency: int = setting(1, low=1, high=1000)
    """Agent decisions per second (highway-fast: 1)."""
    duration: float = setting(30.0, low=0, low_open=True)
    """Time limit in simulated seconds, a truncation (highway-fast: 30): 30 steps at 1 Hz."""
    vehicles_count: int = setting(20, low=0, high=200)
    """Other vehicles on the road (highway-fast: 20; highway-v0: 50)."""
    arrival_distance: float = sparse_setting(750.0, low=0, low_open=True)
    """Metres along the road from the start that count as arrival (the sparse +1, paid once; success)."""
    success_reward: float = sparse_setting(1.0)
    """Sparse reward on the step the car first gets ``arrival_distance`` past its start."""
    crash_reward: float = sparse_setting(-1.0)
    """Sparse reward on the step the car collides (the episode ends; an arrival before it is then no success)."""
    highway_config: dict[str, Any] = field(default_factory=dict)
    """Other keys of highway-env's ``HighwayEnvFast.default_config()``, passed to its ``configure()``."""


# task -> (highway-env class, config dataclass, Gymnasium env_name, description)
_TASKS: dict[str, tuple[str, type, str, str]] = {
    "parking": ("highway_env.envs.parking_env:ParkingEnv", ParkingConfig, "DrivingParking",
                "highway-env parking-v0 (continuous): +1 parked, -1 crash; dense: highway-env's reward"),
    "highway": ("highway_env.envs.highway_env:HighwayEnvFast", HighwayConfig, "DrivingHighway",
                "highway-env highway-fast-v0 (5 discrete actions): +1 on 750 m within 30 s, -1 crash"),
}
TASKS = tuple(_TASKS)


def _check_number(name: str, value: Any, *, positive: bool = False, integer: bool = False) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise DomainError(f"{name} must be a finite number, got {value!r}")
    if integer and not float(value).is_integer():
        raise DomainError(f"{name} must be a whole number, got {value!r}")
    if positive and value <= 0:
        raise DomainError(f"{name} must be positive, got {value!r}")


def _validate(task: str, cfg: Any, defaults: dict[str, Any]) -> None:
    """One clear DomainError for a bad setting of ``cfg`` (a task's config dataclass)."""
    _check_number("simulation_frequency", cfg.simulation_frequency, positive=True, integer=True)
    _check_number("policy_frequency", cfg.policy_frequency, positive=True, integer=True)
    if cfg.simulation_frequency % cfg.policy_frequency:
        raise DomainError(f"simulation_frequency ({cfg.simulation_frequency}) must be a multiple of "
                          f"policy_frequency ({cfg.policy_frequency})")
    _check_number("duration", cfg.duration, positive=True)
    steps = cfg.duration * cfg.policy_frequency
    if abs(steps - round(steps)) > 1e-9:
        raise DomainError(f"duration * policy_frequency must be a whole number of steps, got {steps!r}")
    _check_number("vehicles_count", cfg.vehicles_count, integer=True)
    if cfg.vehicles_count < 0:
        raise DomainError(f"vehicles_count must not be negative, got {cfg.vehicles_count!r}")
    for name in ("success_reward", "crash_reward"):
        _check_number(name, getattr(cfg, name))
    if hasattr(cfg, "arrival_distance"):
        _check_number("arrival_distance", cfg.arrival_distance, positive=True)
    extra = cfg.highway_config
    if not isinstance(extra, dict):
        raise DomainError(f"highway_config must be a dict of highway-env config keys, got {extra!r}")
    typed = sorted(set(extra) & set(_TYPED_KEYS))
    if typed:
        raise DomainError(f"highway_config sets {', '.join(typed)}: set it as env.{typed[0]} instead")
    unknown = sorted(set(extra) - set(defaults))
    if unknown:
        raise DomainError(f"unknown highway-env config key(s) for {task}: {', '.join(map(str, unknown))} "
                          f"(valid: {', '.join(sorted(k for k in defaults if k not in _TYPED_KEYS))})")
    if extra.get("controlled_vehicles", 1) != 1:
        raise DomainError("highway_config controlled_vehicles must be 1 (one agent per env)")
    if extra.get("manual_control", False):
        raise DomainError("highway_config manual_control is not supported (the agent drives)")


def _highway_class(task: str) -> type:
    """The highway-env env class of ``task`` (imported here: importing this module stays cheap)."""
    module, _, name = _TASKS[task][0].partition(":")
    try:
        import importlib

        return getattr(importlib.import_module(module), name)
    except ImportError as exc:
        raise DomainError("the driving domain needs highway-env (pip install 'hypo-bench[driving]')") from exc


def _goal_observe(self: Any) -> OrderedDict:
    """highway-env's ``KinematicsGoalObservation.observe`` without pandas, value for value (bound to an
    instance by :func:`_install_fast_goal_observation`). highway-env builds two one-row DataFrames per call
    and parking calls it four times a step (observation, reward, termination, success), most of a parking
    step's time; this gives the same numbers several times faster (docs/driving.md, "Speed")."""
    if not self.observer_vehicle:
        return OrderedDict((key, np.zeros((len(self.features),))) for key in GOAL_KEYS)
    ego, goal = self.observer_vehicle.to_dict(), self.observer_vehicle.goal.to_dict()
    obs = np.array([ego[name] for name in self.features], dtype=np.float64) / self.scales
    spot = np.array([goal[name] for name in self.features], dtype=np.float64) / self.scales
    return OrderedDict([("observation", obs), ("achieved_goal", obs.copy()), ("desired_goal", spot)])


def _install_fast_goal_observation(base: Any) -> None:
    """Bind :func:`_goal_observe` to ``base``'s goal observations (highway-env makes new ones in every
    ``reset``, so this runs after each). Only highway-env's own class is replaced: a subclass keeps its code."""
    from highway_env.envs.common.observation import KinematicsGoalObservation

    for name in ("observation_type", "observation_type_parking"):
        obs_type = getattr(base, name, None)
        if type(obs_type) is KinematicsGoalObservation:
            obs_type.observe = types.MethodType(_goal_observe, obs_type)


def _box_bounds(obs_type: Any, space: gym.spaces.Box) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of one observation part, flattened: highway-env's Kinematics boxes are unbounded, so the
    features it clips (normalized ones with ``clip``) or that are bounded by construction (presence,
    cosines and sines) get their bounds; everything else keeps the space's own."""
    low = np.broadcast_to(np.asarray(space.low, np.float64), space.shape).astype(np.float64)
    high = np.broadcast_to(np.asarray(space.high, np.float64), space.shape).astype(np.float64)
    features = getattr(obs_type, "features", None)
    if features is not None and space.shape and space.shape[-1] == len(features):
        scales = np.asarray(getattr(obs_type, "scales", np.ones(len(features))), np.float64)
        is_goal = hasattr(obs_type, "scales")  # goal observations: raw values / scales, never normalized
        clipped: set[str] = set()
        if not is_goal and getattr(obs_type, "normalize", False) and getattr(obs_type, "clip", False):
            ranges = getattr(obs_type, "features_range", None)
            clipped = set(ranges) if ranges else {"x", "y", "vx", "vy"}
        for i, name in enumerate(features):
            if name in clipped:
                bound = 1.0
            elif name in ("cos_h", "sin_h", "cos_d", "sin_d"):
                bound = 1.0 / abs(scales[i]) if is_goal else 1.0
            elif name == "presence":
                low[..., i], high[..., i] = 0.0, (1.0 / abs(scales[i]) if is_goal else 1.0)
                continue
            else:
                continue
            low[..., i], high[..., i] = -bound, bound
    return low.ravel(), high.ravel()


class DrivingEnv(gym.Env):
    """A highway-env task behind the hypo-bench contract.

    The highway-env env is held unwrapped (no checker or time-limit wrappers inside), so this class is
    what ``env.unwrapped`` returns. Its observation is flattened to one float32 vector: a Box is
    raveled (row by row: vehicle after vehicle, features in the configured order); a Dict is the
    concatenation of its parts in :data:`GOAL_KEYS` order (parking: ``observation``, ``achieved_goal``,
    ``desired_goal``, each ``x, y, vx, vy, cos_h, sin_h`` scaled by ``100, 100, 5, 5, 1, 1``). The env
    truncates itself at ``duration * policy_frequency`` steps; a crash or (parking) a parked car is
    a termination. ``info`` holds ``sparse_reward``, ``dense_reward``, ``crashed``, ``speed`` and the
    task's progress (parking: ``goal_distance``, highway-env's weighted goal distance; highway:
    ``distance``, metres past the start), and ``is_success`` on the last step.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 5}

    def __init__(self, task: str = "parking", reward: str = "sparse", render_mode: str | None = None,
                 config: Any = None) -> None:
        check_reward_setting(reward)
        if task not in _TASKS:
            raise DomainError(f"unknown driving task {task!r} (valid: {', '.join(TASKS)})")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            valid = ", ".join(self.metadata["render_modes"])
            raise DomainError(f"unknown render_mode {render_mode!r} (valid: {valid})")
        cls = _highway_class(task)
        cfg = config if config is not None else _TASKS[task][1]()
        _validate(task, cfg, cls.default_config())
        self.task = task
        self.cfg = cfg
        self.reward_setting = reward
        self.render_mode = render_mode
        self.max_episode_steps = int(round(cfg.duration * cfg.policy_frequency))
        if render_mode == "rgb_array" and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            # Offscreen drawing without a display; SDL's default driver search prints an error line here.
            os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")
        base_config = {"simulation_frequency": int(cfg.simulation_frequency),
                       "policy_frequency": int(cfg.policy_frequency), "duration": float(cfg.duration),
                       "vehicles_count": int(cfg.vehicles_count)}
        if task == "parking":
            base_config["add_walls"] = bool(cfg.add_walls)
        base_config.update(cfg.highway_config)
        try:
            self._base = cls(config=base_config, render_mode=render_mode)
        except (ValueError, KeyError, TypeError, AssertionError, AttributeError) as exc:
            raise DomainError(f"highway-env rejected the {task} config: {type(exc).__name__}: {exc}") from exc
        self.metadata = {**self.metadata, "render_fps": int(cfg.policy_frequency)}
        base_obs = self._base.observation_space
        obs_type = self._base.observation_type
        if isinstance(base_obs, gym.spaces.Dict):
            keys = GOAL_KEYS if set(base_obs.spaces) == set(GOAL_KEYS) else tuple(sorted(base_obs.spaces))
            parts = [base_obs[k] for k in keys]
        elif isinstance(base_obs, gym.spaces.Box):
            keys, parts = None, [base_obs]
        else:
            raise DomainError(f"highway-env observation space {base_obs} is not a Box or a Dict of Boxes")
        if not all(isinstance(p, gym.spaces.Box) for p in parts):
            raise DomainError(f"highway-env observation space {base_obs} is not a Box or a Dict of Boxes")
        bounds = [_box_bounds(obs_type, p) for p in parts]
        self._keys = keys
        self.observation_space = gym.spaces.Box(
            low=np.concatenate([b[0] for b in bounds]).astype(np.float32),
            high=np.concatenate([b[1] for b in bounds]).astype(np.float32), dtype=np.float32)
        if not isinstance(self._base.action_space, gym.spaces.Box | gym.spaces.Discrete):
            raise DomainError(f"highway-env action space {self._base.action_space} is not a Box or Discrete")
        self.action_space = self._base.action_space
        self._elapsed = 0
        self._x0 = 0.0
        self._arrived = False
        self._clip_count = 0

    # ---------------------------------------------------------------------------------- the contract
    def flatten(self, obs: Any) -> np.ndarray:
        """highway-env's observation as this env's flat float32 vector (see the class doc for the order)."""
        if self._keys is None:
            return np.asarray(obs, dtype=np.float32).ravel()
        return np.concatenate([np.asarray(obs[k], dtype=np.float32).ravel() for k in self._keys])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Reset; ``seed`` seeds highway-env's generator (road, goal, other vehicles and their behaviour).
        highway-env's ``options={"config": ...}`` is not honoured: settings are fixed at construction."""
        super().reset(seed=seed)
        obs, _ = self._base.reset(seed=seed)
        _install_fast_goal_observation(self._base)
        self._elapsed = 0
        self._arrived = False
        self._clip_count = 0
        self._x0 = float(self._base.vehicle.position[0])
        return self.flatten(obs), self._progress(obs)

    def _progress(self, obs: Any) -> dict:
        """The task's progress key of ``info``, from highway-env's raw observation ``obs``."""
        if self.task == "parking":
            if not (isinstance(obs, dict) and "achieved_goal" in obs):  # another observation type
                obs = self._base.observation_type_parking.observe()
            return {"goal_distance": float(-self._base.compute_reward(obs["achieved_goal"], obs["desired_goal"], {}))}
        return {"distance": float(self._base.vehicle.position[0]) - self._x0}

    def step(self, action):
        # highway-env raises ValueError on a NaN, KeyError on a meta-action out of range: checked here instead
        action, clipped = base.check_action(f"driving/{self.task}", self.action_space, action)
        self._clip_count += clipped
        obs, dense, terminated, truncated, base_info = self._base.step(action)
        self._elapsed += 1
        crashed = bool(base_info["crashed"])
        info = self._progress(obs)
        if self.task == "parking":
            sparse, dense, success = parking_rewards(self.cfg, float(dense), crashed, bool(base_info["is_success"]),
                                                     info["goal_distance"], self.max_episode_steps - self._elapsed,
                                                     heading_error(self.flatten(obs)))
        else:
            sparse = 0.0
            if crashed:
                sparse = self.cfg.crash_reward
            elif not self._arrived and info["distance"] >= self.cfg.arrival_distance:
                self._arrived = True
                sparse = self.cfg.success_reward
            success = self._arrived and not crashed
        terminated = bool(terminated)
        # The time limit lives here (highway-env sums 1/policy_frequency in floats, which can overshoot by a step).
        truncated = (bool(truncated) or self._elapsed >= self.max_episode_steps) and not terminated
        info.update(sparse_reward=float(sparse), dense_reward=float(dense), crashed=crashed,
                    speed=float(base_info["speed"]), **{base.ACTION_CLIP_COUNT: self._clip_count})
        if terminated or truncated:
            info["is_success"] = bool(success)
        reward = info["sparse_reward"] if self.reward_setting == "sparse" else info["dense_reward"]
        return self.flatten(obs), reward, terminated, truncated, info

    def render(self):
        if self.render_mode is None:
            return None
        return self._base.render()

    def close(self) -> None:
        self._base.close()

    @property
    def highway_env(self) -> Any:
        """The underlying highway-env env (its ``config``, ``road``, ``vehicle``)."""
        return self._base


def heading_error(obs: np.ndarray) -> float:
    """``|cos h - cos h_goal| + |sin h - sin h_goal|`` of a flat parking observation (the car's cosine and sine
    at 4 and 5, the goal's at 16 and 17)."""
    car, goal = np.asarray(obs[4:6], np.float64), np.asarray(obs[16:18], np.float64)
    return float(abs(car[0] - goal[0]) + abs(car[1] - goal[1]))


def parking_rewards(cfg: ParkingConfig, dense: float, crashed: bool, parked: bool, goal_distance: float,
                    steps_left: int, heading: float = 0.0) -> tuple[float, float, bool]:
    """One parking step's sparse reward, dense reward and success, from highway-env's reward (``dense``), its
    crash and success flags, its weighted goal distance and the :func:`heading_error`; ``steps_left`` to the
    time limit."""
    success = parked and not crashed
    sparse = cfg.crash_reward if crashed else (cfg.success_reward if success else 0.0)
    heading_cost = cfg.heading_weight * heading
    dense -= heading_cost
    if crashed and cfg.crash_charges_time_left:
        # highway-env's reward is negative every step, so without this a crash (-5 once) ends the
        # episode cheaper than driving on: a dense PPO expert learned to hit a wall in 15 steps.
        dense -= (goal_distance + heading_cost) * max(steps_left, 0)
    if crashed:
        dense -= cfg.crash_penalty
    if success:
        dense += cfg.success_bonus
    return float(sparse), float(dense), success


def make_config(task: str, **config: Any) -> Any:
    """The task's config dataclass from keyword settings; an unknown key is one :class:`DomainError`."""
    if task not in _TASKS:
        raise DomainError(f"unknown driving task {task!r} (valid: {', '.join(TASKS)})")
    cls = _TASKS[task][1]
    known = [f.name for f in fields(cls)]
    unknown = sorted(set(config) - set(known))
    if unknown:
        raise DomainError(f"unknown {task} setting(s): {', '.join(unknown)} (valid: {', '.join(known)})")
    extra = config.get("highway_config")
    if extra is None and "highway_config" in config:
        config["highway_config"] = {}
    elif isinstance(extra, dict):
        config["highway_config"] = dict(extra)  # a copy: the env keeps what it was built with
    return cls(**config)


def make_env(reward: str = "sparse", task: str = "parking", render_mode: str | None = None,
             **config: Any) -> gym.Env:
    """Entry point Gymnasium calls for ``hypo_bench/Driving<Task>-v0``: a :class:`DrivingEnv`, or on
    ``backend="envpool"`` a :class:`domains.driving_envpool.EnvpoolParkingEnv`."""
    cfg = make_config(task, **config)
    if getattr(cfg, "backend", "highway-env") == "envpool":
        from domains.driving_envpool import EnvpoolParkingEnv

        return EnvpoolParkingEnv(reward=reward, render_mode=render_mode, config=cfg)
    return DrivingEnv(task=task, reward=reward, render_mode=render_mode, config=cfg)


def make_vector_env(num_envs: int, reward: str = "sparse", task: str = "parking", threads: int = 1,
                    **config: Any) -> gym.vector.VectorEnv:
    """Gymnasium's ``vector_entry_point`` for ``hypo_bench/DrivingParking-v0``: on ``backend="envpool"`` one
    envpool pool of ``num_envs`` (:class:`domains.driving_envpool.EnvpoolParkingVectorEnv`), else Gymnasium's
    ``SyncVectorEnv`` of :func:`make_env` with same-step autoreset."""
    cfg = make_config(task, **config)
    if getattr(cfg, "backend", "highway-env") == "envpool":
        from domains.driving_envpool import EnvpoolParkingVectorEnv

        return EnvpoolParkingVectorEnv(num_envs, reward=reward, config=cfg, threads=threads)
    return gym.vector.SyncVectorEnv([lambda: make_env(reward, task, **config) for _ in range(num_envs)],
                                    autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)


def _task(name: str) -> Task:
    _, config_class, env_name, description = _TASKS[name]
    return Task(
        name=name,
        env_name=env_name,
        entry_point="domains.driving:make_env",
        description=description,
        max_episode_steps=None,  # the env truncates itself at duration * policy_frequency steps
        kwargs={"task": name},
        references=None,  # measured references ship with the harness's data
        config_class=config_class,
        vector_entry_point="domains.driving:make_vector_env" if name == "parking" else None,
    )


DOMAIN = Domain(
    name="driving",
    description="highway-env driving: parking (continuous) and highway arrival (discrete); +1 success, -1 crash",
    tasks={name: _task(name) for name in TASKS},
    default_task="parking",
    simulator_packages=("highway-env", "gymnasium", "numpy"),
)
