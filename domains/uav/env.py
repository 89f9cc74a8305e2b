"""The Gymnasium env: a quadrotor flies AirsimDRL's obstacle corridor on velocity setpoints.

One step: the action (Box [-1, 1]^3) becomes a velocity setpoint ``(v_north, v_east, v_down)``
(``v_east = v_forward_bias + v_forward_scale * a[1]``, the others ``max * a``), encoded with
pymavlink as a SET_POSITION_TARGET_LOCAL_NED frame (velocity-only mask, LOCAL_NED), decoded by
the in-process :class:`~domains.uav.mavlink.MiniAutopilot`, which flies the backend for
``agent_dt`` seconds; the env then reads the state back from the autopilot's LOCAL_POSITION_NED
and ATTITUDE telemetry. A NaN action component becomes 0 and out-of-range components are
clipped; each such step is counted in ``info["setpoint_clip_count"]`` (per episode; also under
``action_clip_count``, the key of every domain's env).

Rewards (AirsimDRL's constants):

* sparse: ``gate_reward * (1 + k/5)`` when gate k (1-based) is passed, ``crash_penalty`` (-2) on a
  crash (obstacle, wall, ceiling, floor) or on flying back past the start;
* dense: the sparse reward plus ``forward_coef * v_forward`` (the step's mean forward speed) per
  step, plus ``still_penalty`` when the step's mean speed is below ``still_speed``.

Episode: terminates on a crash, the floor, flying back past ``y = -0.5``, or passing the final gate
(57 m); truncates at ``max_steps``. The last step's info has ``is_success`` (final gate
passed) and ``end_reason``.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from domains.base import ACTION_CLIP_COUNT, DomainError, action_error, check_reward_setting
from domains.uav.backends import make_backend
from domains.uav.config import UAVConfig, make_config
from domains.uav.course import Course, random_course
from domains.uav.mavlink import MiniAutopilot, SetpointCodec
from domains.uav.observation import ObservationBuilder


class UAVCorridorEnv(gym.Env):
    """Quadrotor obstacle flight (see the module docstring). Build with :func:`make_env`."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 2}

    def __init__(self, reward: str = "sparse", render_mode: str | None = None,
                 config: UAVConfig | None = None, **config_fields: Any) -> None:
        check_reward_setting(reward)
        if config is None:
            config = make_config(**config_fields)
        elif config_fields:
            raise DomainError("pass either config= or config fields, not both")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise DomainError(f"unknown render_mode {render_mode!r} (valid: rgb_array)")
        self.reward_setting = reward
        self.render_mode = render_mode
        self.config = cfg = config
        backend_options = ({"tau": cfg.kinematic_tau} if cfg.backend == "kinematic" else {"dt": cfg.jsbsim_dt})
        self.backend = make_backend(cfg.backend, **backend_options)
        self.autopilot = MiniAutopilot(self.backend, limits=cfg.velocity_limits)
        self.codec = SetpointCodec()
        self.course: Course = self.config.fixed_course()
        self._obs = self._builder_for(self.course)
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)
        self.observation_space = gym.spaces.Box(self._obs.low, self._obs.high, dtype=np.float32)
        self._scale = (cfg.v_lateral_max, cfg.v_forward_scale, cfg.v_vertical_max)
        self._gate_rewards = [cfg.gate_reward * (1.0 + (k + 1) / 5.0) for k in range(len(self.course.gates))]
        self.flight_path: list[tuple[float, float, float]] = []
        self._steps = 0
        self._gates = 0
        self._clip_count = 0
        self._position = self.course.start
        self._done = True
        self.end_reason: str | None = None

    # ------------------------------------------------------------------ helpers
    def _builder_for(self, course: Course) -> ObservationBuilder:
        cfg = self.config
        return ObservationBuilder(course, cfg.ray_azimuths_deg, cfg.ray_elevations_deg, cfg.ray_max_range)

    def _action_to_setpoint(self, action) -> tuple[float, float, float]:
        if type(action) is np.ndarray and action.shape == (3,) and action.dtype.kind == "f":
            a0, a1, a2 = action.tolist()  # the common case, without the general path's conversions
        else:
            try:
                a0, a1, a2 = (float(v) for v in np.asarray(action, dtype=np.float64).reshape(3).tolist())
            except (ValueError, TypeError, OverflowError):  # OverflowError: a Python int beyond float range
                raise action_error(f"uav/{self.config.task}", action, self.action_space,
                                   "does not have 3 numeric components") from None
        clipped = False
        if not (-1.0 <= a0 <= 1.0 and -1.0 <= a1 <= 1.0 and -1.0 <= a2 <= 1.0):
            clipped = True
            a0 = 0.0 if math.isnan(a0) else min(max(a0, -1.0), 1.0)
            a1 = 0.0 if math.isnan(a1) else min(max(a1, -1.0), 1.0)
            a2 = 0.0 if math.isnan(a2) else min(max(a2, -1.0), 1.0)
        if clipped:
            self._clip_count += 1
        sx, sy, sz = self._scale
        return (sx * a0, self.config.v_forward_bias + sy * a1, sz * a2)

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        cfg = self.config
        if cfg.task == "corridor-random":
            self.course = random_course(self.np_random)
            self._obs = self._builder_for(self.course)
        sx, sy, sh = self.course.start
        j = cfg.start_jitter
        if j > 0:
            dx, dh = self.np_random.uniform(-j, j, size=2)
            start = (sx + float(dx), sy, sh + float(dh))
        else:
            start = (sx, sy, sh)
        self.backend.reset(start)
        self.autopilot.reset(armed=True, mode="GUIDED")
        self._steps = 0
        self._gates = 0
        self._clip_count = 0
        self._done = False
        self.end_reason = None
        tel = self.autopilot.telemetry()
        self._position = (tel.x, tel.y, tel.h)
        self.flight_path = [self._position]
        obs = self._obs.build(self._position, (tel.vx, tel.vy, tel.vh))
        return obs, {"gates_passed": 0, "setpoint_clip_count": 0, ACTION_CLIP_COUNT: 0}

    def step(self, action):
        cfg = self.config
        vn, ve, vd = self._action_to_setpoint(action)
        ap = self.autopilot
        if cfg.mavlink:
            ap.take_setpoint_frame(self.codec.encode_velocity(vn, ve, vd, int(ap.time * 1000)))
        else:
            ap.set_velocity(vn, ve, vd)
        points = ap.advance(cfg.agent_dt, cfg.collision_samples)
        course = self.course
        hit = course.collision(points, cfg.drone_radius)
        lp = ap.local_position() if cfg.mavlink else None
        previous = self._position
        if hit is not None:
            index, what = hit
            last_free = points[index - 1] if index > 0 else previous
            self.flight_path.extend(points[: index + 1])
        else:
            last_free = points[-1]
            self.flight_path.extend(points)
        if lp is not None:
            self._position = position = (lp.x, lp.y, -lp.z)
            velocity = (lp.vx, lp.vy, -lp.vz)
        else:
            self._position = position = self.backend.position
            velocity = self.backend.velocity
        self._steps += 1

        sparse = 0.0
        gates = course.gates
        while self._gates < len(gates) and last_free[1] >= gates[self._gates]:
            sparse += self._gate_rewards[self._gates]
            self._gates += 1
        terminated = False
        reason = None
        if hit is not None:
            terminated, reason = True, ("floor" if hit[1] == "floor" else f"crash:{hit[1]}")
        elif position[1] < course.back_limit:
            terminated, reason = True, "backward"
        if terminated:
            sparse += cfg.crash_penalty
        elif self._gates == len(gates):
            terminated, reason = True, "goal"
        # dense shaping from the step's mean velocity
        inv_dt = 1.0 / cfg.agent_dt
        v_fwd = (last_free[1] - previous[1]) * inv_dt
        speed = math.dist(last_free, previous) * inv_dt
        shaping = cfg.forward_coef * v_fwd
        if speed < cfg.still_speed:
            shaping += cfg.still_penalty
        dense = sparse + shaping
        truncated = not terminated and self._steps >= cfg.max_steps
        if truncated:
            reason = "time_limit"
        obs = self._obs.build(position, velocity)
        info = {
            "sparse_reward": sparse,
            "dense_reward": dense,
            "gates_passed": self._gates,
            "setpoint_clip_count": self._clip_count,
            ACTION_CLIP_COUNT: self._clip_count,  # the key every domain's env reports
        }
        if terminated or truncated:
            self._done = True
            self.end_reason = reason
            info["is_success"] = self._gates == len(gates)
            info["end_reason"] = reason
        return obs, (sparse if self.reward_setting == "sparse" else dense), terminated, truncated, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from domains.uav.render import render_flight

        return render_flight(self.course, self.flight_path)

    def close(self) -> None:
        self.backend.close()


def make_env(reward: str = "sparse", task: str = "corridor", backend: str = "jsbsim",
             render_mode: str | None = None, **config: Any) -> UAVCorridorEnv:
    """Entry point Gymnasium calls for ``hypo_bench/UAVCorridor-v0`` and ``UAVCorridorRandom-v0``."""
    return UAVCorridorEnv(reward=reward, render_mode=render_mode, task=task, backend=backend, **config)
