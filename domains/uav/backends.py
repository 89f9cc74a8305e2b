"""Dynamics backends: the same small interface over a point mass and JSBSim's F450.

A backend flies a velocity setpoint (NED, m/s) and reports its state in the course frame
(x north, y east, h up; see ``course.py``):

* ``reset(position)``: put the vehicle at rest at (x, y, h): hovering if h > 0.05, else landed
  with the motors stopped (``motors`` says which);
* ``set_velocity(vn, ve, vd)``: the setpoint to track from now on;
* ``set_motors(on)``: run or stop the motors (stopped: the vehicle falls, the setpoint is ignored);
* ``advance(duration, samples)``: fly ``duration`` seconds, return ``samples`` positions evenly
  spaced in time (the last one at the end), for swept collision checks;
* ``position``, ``velocity`` (vx, vy, vh), ``attitude`` (roll, pitch, yaw), ``rates``,
  ``altitude``, ``yaw``; ``close()``.

``make_backend(name, ...)`` builds one; ``jsbsim`` is imported only when that backend is built.
"""

from __future__ import annotations

import math

from domains.base import DomainError

BACKENDS = ("jsbsim", "kinematic")
G = 9.80665


class KinematicBackend:
    """A point mass whose velocity follows the setpoint with a first-order lag ``tau`` (exact
    exponential solution, so any step length is exact). Attitude is what a quadrotor would tilt
    to for the current acceleration; yaw is held at ``yaw`` (east). The floor (h = 0) stops it."""

    name = "kinematic"

    def __init__(self, tau: float = 0.45, yaw: float = math.pi / 2) -> None:
        if not (tau > 0 and math.isfinite(tau)):
            raise DomainError(f"kinematic tau must be a positive number, got {tau!r}")
        self.tau = float(tau)
        self.yaw = float(yaw)
        self._cache: dict[tuple[float, int], tuple[list[float], list[float], float]] = {}
        self.reset((0.0, 0.0, 0.0))

    def reset(self, position) -> None:
        self.x, self.y, self.h = (float(v) for v in position)
        self.vx = self.vy = self.vh = 0.0
        self.cx = self.cy = self.ch = 0.0
        self.ax = self.ay = self.ah = 0.0
        self.motors = self.h > 0.05  # airborne: hovering; on the ground: motors stopped

    def set_velocity(self, vn: float, ve: float, vd: float) -> None:
        if self.motors:
            self.cx, self.cy, self.ch = float(vn), float(ve), -float(vd)
        else:  # motors stopped: no horizontal drive; it drops (g at first, then the lag's limit)
            self.cx, self.cy, self.ch = 0.0, 0.0, -G * self.tau

    def set_motors(self, on: bool) -> None:
        """Run the motors (track the setpoint) or stop them (fall; the setpoint is ignored)."""
        self.motors = bool(on)
        if not self.motors:
            self.set_velocity(0.0, 0.0, 0.0)

    def _coeffs(self, duration: float, samples: int):
        key = (duration, samples)
        got = self._cache.get(key)
        if got is None:
            times = [duration * (k + 1) / samples for k in range(samples)]
            decay = [math.exp(-t / self.tau) for t in times]
            got = (times, [self.tau * (1.0 - e) for e in decay], decay[-1])
            self._cache[key] = got
        return got

    def advance(self, duration: float, samples: int = 1) -> list[tuple[float, float, float]]:
        times, lags, e_end = self._coeffs(duration, samples)
        x, y, h = self.x, self.y, self.h
        cx, cy, ch = self.cx, self.cy, self.ch
        dx, dy, dh = self.vx - cx, self.vy - cy, self.vh - ch
        out = [(x + cx * t + dx * lag, y + cy * t + dy * lag, h + ch * t + dh * lag)
               for t, lag in zip(times, lags, strict=True)]
        self.x, self.y, self.h = out[-1]
        self.vx, self.vy, self.vh = cx + dx * e_end, cy + dy * e_end, ch + dh * e_end
        inv_tau = 1.0 / self.tau
        self.ax, self.ay, self.ah = -dx * e_end * inv_tau, -dy * e_end * inv_tau, -dh * e_end * inv_tau
        if self.h < 0.0:  # the ground
            self.h = 0.0
            self.vh = max(self.vh, 0.0)
        return out

    @property
    def position(self) -> tuple[float, float, float]:
        return (self.x, self.y, self.h)

    @property
    def velocity(self) -> tuple[float, float, float]:
        return (self.vx, self.vy, self.vh)

    @property
    def altitude(self) -> float:
        return self.h

    @property
    def attitude(self) -> tuple[float, float, float]:
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        a_fwd = c * self.ax + s * self.ay
        a_right = -s * self.ax + c * self.ay  # body y (right) in the north-east plane
        return (math.atan2(a_right, G + self.ah), -math.atan2(a_fwd, G + self.ah), self.yaw)

    @property
    def rates(self) -> tuple[float, float, float]:
        return (0.0, 0.0, 0.0)

    def close(self) -> None:
        pass


def make_backend(name: str, **options):
    """Build a backend by name (``jsbsim`` or ``kinematic``)."""
    if name == "kinematic":
        return KinematicBackend(**options)
    if name == "jsbsim":
        from domains.uav.jsbsim_backend import JSBSimBackend

        return JSBSimBackend(**options)
    raise DomainError(f"unknown uav backend {name!r} (valid: {', '.join(BACKENDS)})")
