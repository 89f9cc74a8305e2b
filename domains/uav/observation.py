"""The observation: what a real drone could sense, computed from its state and the course.

Layout (float32), ``n = len(azimuths) * len(elevations)``:

* ``[0, n)``: the range fan, range / max_range in [0, 1] (rows by elevation, azimuths within a row);
* ``n .. n+2``: velocity (north, east, up) / 2 m/s, clipped to [-3, 3];
* ``n+3``: lateral position x / (width / 2), clipped to [-1.5, 1.5];
* ``n+4``: altitude h / ceiling height, clipped to [-0.5, 1.5];
* ``n+5``: distance along y to the next gate / 10 m, clipped to [0, 2] (0 once all are passed);
* ``n+6``: progress y / last gate, clipped to [-0.5, 1.5].

The same function serves the env (state from its in-process autopilot's telemetry) and a client
on a real MAVLink link (state from LOCAL_POSITION_NED), so a policy sees the same numbers.
"""

from __future__ import annotations

import bisect

import numpy as np

from domains.uav.course import Course, RayCaster, ray_directions

EXTRA = 7
_V_SCALE = 2.0


def observation_bounds(n_rays: int) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of the observation Box."""
    low = np.concatenate([np.zeros(n_rays), [-3.0, -3.0, -3.0, -1.5, -0.5, 0.0, -0.5]]).astype(np.float32)
    high = np.concatenate([np.ones(n_rays), [3.0, 3.0, 3.0, 1.5, 1.5, 2.0, 1.5]]).astype(np.float32)
    return low, high


class ObservationBuilder:
    """Builds observations for one course and one range-fan layout."""

    def __init__(self, course: Course, azimuths_deg, elevations_deg, max_range: float) -> None:
        self.course = course
        self.directions = ray_directions(azimuths_deg, elevations_deg)
        self.caster: RayCaster = course.ray_caster(self.directions, max_range)
        self.n_rays = self.caster.n_rays
        self.size = self.n_rays + EXTRA
        self.low, self.high = observation_bounds(self.n_rays)
        self._inv_range = 1.0 / float(max_range)
        self._half_w = course.width / 2
        self._height = course.height
        self._gates = course.gates
        self._last_gate = course.gates[-1]

    def build(self, position, velocity) -> np.ndarray:
        """The observation for a drone at ``position`` (x, y, h) with ``velocity`` (vx, vy, vh)."""
        x, y, h = position
        n = self.n_rays
        out = np.empty(self.size, dtype=np.float32)
        # From inside a solid (the last position of a crash can overshoot a wall or the ceiling) the
        # slab method gives negative hits: a range sensor reads 0 there (low=0).
        self.caster.cast_into(position, out, 0.0, self._inv_range)
        k = bisect.bisect_right(self._gates, y)
        gate = min((self._gates[k] - y) * 0.1, 2.0) if k < len(self._gates) else 0.0
        out[n:] = (_clip(velocity[0] * 0.5, 3.0), _clip(velocity[1] * 0.5, 3.0), _clip(velocity[2] * 0.5, 3.0),
                   _clip(x / self._half_w, 1.5), min(max(h / self._height, -0.5), 1.5), max(gate, 0.0),
                   _clip(y / self._last_gate, 1.5) if y < 0 else min(y / self._last_gate, 1.5))
        return out


def _clip(v: float, bound: float) -> float:
    return -bound if v < -bound else (bound if v > bound else v)


def observation_from_telemetry(builder: ObservationBuilder, local_position_ned) -> np.ndarray:
    """The env's observation from a LOCAL_POSITION_NED message (or anything with x, y, z, vx, vy, vz
    in NED metres and m/s, e.g. a pymavlink message object)."""
    m = local_position_ned
    return builder.build((float(m.x), float(m.y), -float(m.z)), (float(m.vx), float(m.vy), -float(m.vz)))
