"""UAV configuration: one typed dataclass, validated at construction (one-line DomainError)."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

from domains.base import DomainError, setting
from domains.uav.course import (
    CORRIDOR_WIDTH,
    CURVED_WALL_GAP,
    CURVED_WALL_RADIUS,
    DEFAULT_LAYOUT,
    LAYOUTS,
    Course,
    fixed_course,
)

TASKS = ("corridor", "corridor-random")
BACKENDS = ("jsbsim", "kinematic")


@dataclass(frozen=True)
class UAVConfig:
    """Everything that defines a UAV corridor env (AirsimDRL's values where it has one)."""

    task: str = setting("corridor", choices=TASKS)
    """``corridor`` (the fixed course) or ``corridor-random`` (obstacles drawn per episode)."""
    backend: str = setting("jsbsim", choices=BACKENDS)
    """Dynamics: ``jsbsim`` (the F450 with a velocity cascade) or ``kinematic`` (point mass)."""
    layout: str = setting(DEFAULT_LAYOUT, choices=LAYOUTS)
    """``corridor`` obstacle order: ``window-column`` (window, column, bar, curved wall: the benchmark's),
    ``original`` (AirsimDRL's: column, bar, window, curved wall) or ``window-first`` (AirsimDRL's
    variant order: window, bar, curved wall, column)."""
    curved_wall_gap: float = setting(CURVED_WALL_GAP, low=0, high=CORRIDOR_WIDTH - 1.0, low_open=True, high_open=True)
    """``corridor``: width (m) of the gap the curved wall leaves between its open end and the side wall."""
    curved_wall_radius: float = setting(CURVED_WALL_RADIUS, low=0, low_open=True)
    """``corridor``: radius (m) of the curved wall's arc (how deep the cup it forms is)."""
    agent_dt: float = setting(0.5, low=0, low_open=True)
    """Seconds each velocity setpoint is held (AirsimDRL: 0.5 s)."""
    max_steps: int = setting(200, low=1, high=10**6)
    """Time limit in agent steps; the env truncates itself there (AirsimDRL: 600; here 100 s, about
    twice what the course takes at full speed, so that hovering after a gate or two is not a
    600-step still penalty in the dense score)."""
    v_lateral_max: float = setting(1.5, low=0, low_open=True)
    """North (lateral) speed at action +-1 (m/s)."""
    v_forward_bias: float = 0.0
    """East (forward) speed at action 0 (m/s). AirsimDRL adds +0.5; here 0, so that a policy that
    merely avoids crashing (which the -2 crash penalty teaches on the sparse reward) hovers in
    place instead of drifting through the first gates for free (with +0.5, sparse PPO learned to
    pass two gates and hover: about 35 normalized)."""
    v_forward_scale: float = setting(1.5, low=0, low_open=True)
    """East speed change per unit action (m/s): forward speed spans bias +- scale."""
    v_vertical_max: float = setting(1.5, low=0, low_open=True)
    """Down speed at action +1 (m/s; NED, so -1 climbs)."""
    drone_radius: float = setting(0.3, low=0, low_open=True)
    """Radius (m) of the collision sphere around the drone."""
    collision_samples: int = setting(5, low=1, high=1000)
    """Positions checked for collision per agent step (evenly spaced in time)."""
    ray_azimuths_deg: tuple[float, ...] = setting((-60.0, -40.0, -20.0, 0.0, 20.0, 40.0, 60.0),
                                                  items={"low": -180, "high": 180})
    """Range-fan azimuths (deg; 0 forward, + toward +x, the drone's left)."""
    ray_elevations_deg: tuple[float, ...] = setting((-30.0, 0.0, 30.0), items={"low": -90, "high": 90})
    """Range-fan elevations (deg; + up); one row of azimuths per elevation."""
    ray_max_range: float = setting(10.0, low=0, low_open=True)
    """Range sensor limit (m); ranges are reported divided by it."""
    start_jitter: float = setting(0.2, low=0, high=1)
    """Start position noise (m, uniform +-) on the lateral and vertical axes."""
    gate_reward: float = 2.0
    """Gate k (1-based) pays gate_reward * (1 + k / 5) (AirsimDRL: 2.4 ... 4.0)."""
    crash_penalty: float = -2.0
    """Reward on a crash, the floor, or flying back past the start (AirsimDRL: -2)."""
    forward_coef: float = 0.1
    """Dense only: reward per step per m/s of forward speed (AirsimDRL: 0.1)."""
    still_penalty: float = -0.05
    """Dense only: reward per step while slower than ``still_speed`` (AirsimDRL: -0.05)."""
    still_speed: float = 0.2
    """Speed (m/s) below which the drone counts as nearly still."""
    mavlink: bool = True
    """Route every setpoint through pymavlink (encode + decode); False calls the autopilot directly."""
    kinematic_tau: float = setting(0.45, low=0, low_open=True)
    """Kinematic backend: velocity time constant (s)."""
    jsbsim_dt: float = setting(0.01, low=0, high=0.02, low_open=True)
    """JSBSim backend: physics step (s); the F450's rate loop wants <= 0.01."""

    def fixed_course(self) -> Course:
        """The ``corridor`` course these settings describe (layout and curved wall)."""
        return fixed_course(layout=self.layout, curved_gap=self.curved_wall_gap, curved_radius=self.curved_wall_radius)

    @property
    def velocity_limits(self) -> tuple[float, float, float, float]:
        """(vn_max, ve_min, ve_max, vd_max) in m/s, what the autopilot clamps to."""
        return (self.v_lateral_max, self.v_forward_bias - self.v_forward_scale,
                self.v_forward_bias + self.v_forward_scale, self.v_vertical_max)


def make_config(**config: Any) -> UAVConfig:
    """Build a :class:`UAVConfig`; unknown fields or bad values raise one clear DomainError."""
    known = {f.name for f in fields(UAVConfig)}
    unknown = sorted(set(config) - known)
    if unknown:
        raise DomainError(f"unknown uav config field(s): {', '.join(unknown)} (valid: {', '.join(sorted(known))})")
    for key in ("ray_azimuths_deg", "ray_elevations_deg"):
        if key in config:
            try:
                config[key] = tuple(float(v) for v in config[key])
            except (TypeError, ValueError):
                raise DomainError(f"uav {key} must be a sequence of numbers, got {config[key]!r}") from None
    cfg = UAVConfig(**config)
    if cfg.task not in TASKS:
        raise DomainError(f"unknown uav task {cfg.task!r} (valid: {', '.join(TASKS)})")
    if cfg.layout not in LAYOUTS:
        raise DomainError(f"unknown uav layout {cfg.layout!r} (valid: {', '.join(LAYOUTS)})")
    if cfg.backend not in BACKENDS:
        raise DomainError(f"unknown uav backend {cfg.backend!r} (valid: {', '.join(BACKENDS)})")
    positive = ("agent_dt", "v_lateral_max", "v_forward_scale", "v_vertical_max", "drone_radius",
                "ray_max_range", "kinematic_tau", "jsbsim_dt", "curved_wall_gap", "curved_wall_radius")
    for key in positive:
        value = getattr(cfg, key)
        if isinstance(value, bool) or not isinstance(value, int | float) or not (math.isfinite(value) and value > 0):
            raise DomainError(f"uav {key} must be a positive number, got {value!r}")
    for key in ("v_forward_bias", "start_jitter", "gate_reward", "crash_penalty", "forward_coef",
                "still_penalty", "still_speed"):
        value = getattr(cfg, key)
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise DomainError(f"uav {key} must be a finite number, got {value!r}")
    for key in ("max_steps", "collision_samples"):
        value = getattr(cfg, key)
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise DomainError(f"uav {key} must be a positive integer, got {value!r}")
    if not cfg.ray_azimuths_deg or not cfg.ray_elevations_deg:
        raise DomainError("uav ray_azimuths_deg and ray_elevations_deg must not be empty")
    if cfg.start_jitter < 0 or cfg.start_jitter > 1.0:
        raise DomainError(f"uav start_jitter must be in [0, 1] m, got {cfg.start_jitter!r}")
    if cfg.curved_wall_gap >= CORRIDOR_WIDTH - 1.0:
        raise DomainError(f"uav curved_wall_gap must be below {CORRIDOR_WIDTH - 1.0} m (the corridor is "
                          f"{CORRIDOR_WIDTH} m wide), got {cfg.curved_wall_gap!r}")
    if cfg.jsbsim_dt > 0.02:
        raise DomainError(f"uav jsbsim_dt must be <= 0.02 s, got {cfg.jsbsim_dt!r}")
    return cfg
