"""Client side of a real MAVLink link: drive any MAVLink vehicle with the env's observations.

``MavlinkVehicleClient`` is what ``python -m hypo_bench.fly`` uses to fly a trained UAV policy
against our served vehicle (``python -m domains.uav.serve``) or a SITL::

    from domains.uav.link import MavlinkVehicleClient, LinkError

    with MavlinkVehicleClient("udpout:127.0.0.1:14560", task="corridor") as vehicle:
        vehicle.wait_heartbeat(timeout=10)      # LinkError if none arrives
        vehicle.set_mode("GUIDED")              # COMMAND_LONG DO_SET_MODE + SET_MODE; waits for the ACK
        vehicle.arm()                           # MAV_CMD_COMPONENT_ARM_DISARM; waits for the ACK
        vehicle.takeoff(1.5)                    # MAV_CMD_NAV_TAKEOFF, then waits until ~1.5 m up
        obs = vehicle.observation()             # same layout as the env's observation
        while not vehicle.done:
            action = policy(obs)                # Box [-1, 1]^3, as in the env
            vehicle.send_action(action)         # SET_POSITION_TARGET_LOCAL_NED, velocity mask
            obs = vehicle.step_wait(0.5)        # hold for agent_dt seconds, read telemetry
        print(vehicle.gates_passed, vehicle.end_reason)

API:

* ``MavlinkVehicleClient(connection, task="corridor", config=None, timeout=5.0, origin=None,
  speedup=1.0)``: ``connection`` is a pymavlink connection string (``udpout:127.0.0.1:PORT``
  sends a heartbeat first so that a ``udpin`` vehicle learns its peer). ``config`` is a
  :class:`~domains.uav.config.UAVConfig` (action scaling, range fan); ``origin`` is the vehicle's
  LOCAL_NED (x, y) that corresponds to the course start (None: its position at the first
  telemetry); ``speedup`` is the vehicle's sim-time factor (``step_wait`` waits
  ``agent_dt / speedup`` wall seconds).
* ``wait_heartbeat(timeout)``, ``set_mode(name)``, ``arm()``, ``disarm()``, ``takeoff(altitude)``,
  ``land()``: raise :class:`LinkError` (one clear line) on a timeout or a refused command.
* ``poll()`` reads all pending telemetry (LOCAL_POSITION_NED, ATTITUDE, HEARTBEAT, STATUSTEXT);
  ``position`` (x, y, h in the course frame), ``velocity``, ``attitude``, ``armed``, ``mode``.
* ``observation()`` = :func:`observation_from_telemetry` on the latest LOCAL_POSITION_NED.
* ``send_velocity(vn, ve, vd)`` / ``send_action(action)`` stream setpoints; ``step_wait(dt)``.
* ``done`` / ``end_reason`` (``goal``, ``crash:<what>`` from a crash STATUSTEXT or the course
  geometry, ``floor``, ``backward``, ``link_lost``) and ``gates_passed`` track the flight as the
  env would. ``close()`` closes the link.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np

from domains.uav.config import UAVConfig
from domains.uav.course import Course
from domains.uav.observation import ObservationBuilder, observation_from_telemetry

__all__ = ["LinkError", "MavlinkVehicleClient", "observation_from_telemetry"]


class LinkError(RuntimeError):
    """The link failed: no heartbeat, a refused or unanswered command, lost telemetry."""


class MavlinkVehicleClient:
    """Fly a MAVLink vehicle with env-style observations and actions (see the module docstring)."""

    def __init__(self, connection: str, task: str = "corridor", config: UAVConfig | None = None,
                 timeout: float = 5.0, origin: tuple[float, float] | None = None, speedup: float = 1.0,
                 course: Course | None = None) -> None:
        os.environ.setdefault("MAVLINK20", "1")
        from pymavlink import mavutil

        self.mavutil = mavutil
        self.config = config or UAVConfig(task=task)
        if course is None:
            if task != "corridor":
                raise LinkError(f"no fixed course for task {task!r}: pass course=")
            course = self.config.fixed_course()
        self.course = course
        self.builder = ObservationBuilder(course, self.config.ray_azimuths_deg, self.config.ray_elevations_deg,
                                          self.config.ray_max_range)
        self.timeout = float(timeout)
        self.speedup = float(speedup)
        self.origin = origin
        try:
            self.conn = mavutil.mavlink_connection(connection, source_system=255, source_component=190)
        except Exception as exc:
            raise LinkError(f"cannot open MAVLink connection {connection!r}: {exc}") from None
        self.target_system = 1
        self.target_component = 1
        self.local_position = None
        self.attitude_msg = None
        self.heartbeat = None
        self.last_telemetry = 0.0
        self.status: list[str] = []
        self.gates_passed = 0
        self.end_reason: str | None = None
        self._confirm = 0

    # ------------------------------------------------------------------ context
    def __enter__(self) -> MavlinkVehicleClient:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        try:
            self.conn.close()
        except Exception:
            pass

    # ------------------------------------------------------------------ receive
    def _handle(self, msg) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            if msg.get_srcComponent() != 190 and msg.type != self.mavutil.mavlink.MAV_TYPE_GCS:
                self.heartbeat = msg
                self.target_system = msg.get_srcSystem()
                self.target_component = msg.get_srcComponent()
        elif kind == "LOCAL_POSITION_NED":
            self.local_position = msg
            self.last_telemetry = time.monotonic()
            if self.origin is None:
                self.origin = (msg.x - self.course.start[0], msg.y - self.course.start[1])
            self._track()
        elif kind == "ATTITUDE":
            self.attitude_msg = msg
        elif kind == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
            self.status.append(text)
            if text.startswith("crashed") and self.end_reason is None:
                what = text.split(":", 1)[-1].strip()
                self.end_reason = "floor" if what == "floor" else "crash:" + what  # as the env names it

    def poll(self, wait: float = 0.0) -> None:
        """Read every pending message (waiting up to ``wait`` s for the first)."""
        deadline = time.monotonic() + wait
        while True:
            remaining = deadline - time.monotonic()
            msg = self.conn.recv_match(blocking=remaining > 0, timeout=max(remaining, 0.0) or None)
            if msg is None:
                break
            self._handle(msg)

    def wait_heartbeat(self, timeout: float | None = None) -> None:
        """Send our heartbeat until the vehicle's arrives (LinkError after ``timeout`` s)."""
        timeout = self.timeout if timeout is None else timeout
        deadline = time.monotonic() + timeout
        while self.heartbeat is None:
            self._send_gcs_heartbeat()
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise LinkError(f"no heartbeat from the vehicle within {timeout:g} s")
            self.poll(min(0.5, remaining))

    def _send_gcs_heartbeat(self) -> None:
        m = self.mavutil.mavlink
        self.conn.mav.heartbeat_send(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0, m.MAV_STATE_ACTIVE)

    # ------------------------------------------------------------------ commands
    def command(self, command: int, *params: float, timeout: float | None = None) -> None:
        """COMMAND_LONG, resent with a rising confirmation until its COMMAND_ACK (LinkError unless accepted)."""
        m = self.mavutil.mavlink
        timeout = self.timeout if timeout is None else timeout
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        deadline = time.monotonic() + timeout
        confirmation = 0
        while time.monotonic() < deadline:
            self.conn.mav.command_long_send(self.target_system, self.target_component, command, confirmation, *p)
            end = min(deadline, time.monotonic() + 0.5)
            while time.monotonic() < end:
                msg = self.conn.recv_match(blocking=True, timeout=max(end - time.monotonic(), 0.01))
                if msg is None:
                    continue
                self._handle(msg)
                if msg.get_type() == "COMMAND_ACK" and msg.command == command:
                    if msg.result == m.MAV_RESULT_ACCEPTED:
                        return
                    raise LinkError(f"vehicle refused command {command} (result {msg.result})")
            confirmation = min(confirmation + 1, 255)
        raise LinkError(f"no COMMAND_ACK for command {command} within {timeout:g} s")

    def set_mode(self, name: str = "GUIDED") -> None:
        from domains.uav.mavlink import COPTER_MODES

        if name not in COPTER_MODES:
            raise LinkError(f"unknown mode {name!r} (valid: {', '.join(COPTER_MODES)})")
        m = self.mavutil.mavlink
        self.conn.mav.set_mode_send(self.target_system, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, COPTER_MODES[name])
        self.command(m.MAV_CMD_DO_SET_MODE, m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, COPTER_MODES[name])

    def arm(self) -> None:
        self.command(self.mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)

    def disarm(self) -> None:
        self.command(self.mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)

    def land(self) -> None:
        self.command(self.mavutil.mavlink.MAV_CMD_NAV_LAND)

    def takeoff(self, altitude: float = 1.5, timeout: float | None = None) -> None:
        """Take off and wait (up to ``timeout`` wall s) until within 0.15 m of ``altitude``."""
        self.command(self.mavutil.mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, altitude)
        timeout = (self.timeout + 4 * altitude / self.speedup) if timeout is None else timeout
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.poll(0.05)
            if self.local_position is not None and abs(-self.local_position.z - altitude) < 0.15:
                self.gates_passed = 0
                self.end_reason = None
                return
        raise LinkError(f"the vehicle did not reach {altitude:g} m within {timeout:g} s")

    # ------------------------------------------------------------------ state
    @property
    def position(self) -> tuple[float, float, float]:
        lp = self._need_telemetry()
        ox, oy = self.origin
        return (lp.x - ox, lp.y - oy, -lp.z)

    @property
    def velocity(self) -> tuple[float, float, float]:
        lp = self._need_telemetry()
        return (lp.vx, lp.vy, -lp.vz)

    @property
    def attitude(self) -> tuple[float, float, float] | None:
        a = self.attitude_msg
        return None if a is None else (a.roll, a.pitch, a.yaw)

    @property
    def armed(self) -> bool:
        hb = self.heartbeat
        return bool(hb and hb.base_mode & self.mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)

    @property
    def mode(self) -> int | None:
        return None if self.heartbeat is None else self.heartbeat.custom_mode

    def _need_telemetry(self):
        if self.local_position is None:
            raise LinkError("no LOCAL_POSITION_NED telemetry received yet")
        return self.local_position

    def observation(self) -> np.ndarray:
        """The env's observation from the latest telemetry (course frame via ``origin``)."""
        lp = self._need_telemetry()
        ox, oy = self.origin

        class _Shifted:
            x, y, z, vx, vy, vz = lp.x - ox, lp.y - oy, lp.z, lp.vx, lp.vy, lp.vz

        return observation_from_telemetry(self.builder, _Shifted)

    def _track(self) -> None:
        """Gates and end conditions from the course geometry, as the env counts them."""
        if self.end_reason is not None or self.local_position is None:
            return
        x, y, h = self.position
        gates = self.course.gates
        while self.gates_passed < len(gates) and y >= gates[self.gates_passed]:
            self.gates_passed += 1
        if self.gates_passed == len(gates):
            self.end_reason = "goal"
            return
        if h < 0.3:  # only once airborne: the served vehicle starts on the ground
            return
        hit = self.course.collision([(x, y, h)], self.config.drone_radius)
        if hit is not None:
            self.end_reason = "floor" if hit[1] == "floor" else f"crash:{hit[1]}"
        elif y < self.course.back_limit:
            self.end_reason = "backward"

    @property
    def done(self) -> bool:
        return self.end_reason is not None

    # ------------------------------------------------------------------ commands out
    def send_velocity(self, vn: float, ve: float, vd: float) -> None:
        """One SET_POSITION_TARGET_LOCAL_NED (velocity-only mask, LOCAL_NED)."""
        from domains.uav.mavlink import VELOCITY_TYPE_MASK

        m = self.mavutil.mavlink
        self.conn.mav.set_position_target_local_ned_send(0, self.target_system, self.target_component,
                                                         m.MAV_FRAME_LOCAL_NED, VELOCITY_TYPE_MASK,
                                                         0, 0, 0, vn, ve, vd, 0, 0, 0, 0, 0)

    def send_action(self, action) -> tuple[float, float, float]:
        """Scale an env action (Box [-1, 1]^3; NaN -> 0, clipped) to a setpoint and send it."""
        cfg = self.config
        a = [0.0 if not math.isfinite(v) else min(max(float(v), -1.0), 1.0)
             for v in np.asarray(action, dtype=np.float64).reshape(3)]
        sp = (cfg.v_lateral_max * a[0], cfg.v_forward_bias + cfg.v_forward_scale * a[1], cfg.v_vertical_max * a[2])
        self.send_velocity(*sp)
        return sp

    def step_wait(self, agent_dt: float | None = None) -> np.ndarray:
        """Wait one agent step (``agent_dt / speedup`` wall s) reading telemetry; the new observation.

        Ends the flight with ``end_reason = "link_lost"`` if telemetry stops for ``timeout`` s.
        """
        agent_dt = self.config.agent_dt if agent_dt is None else agent_dt
        end = time.monotonic() + agent_dt / self.speedup
        while True:
            remaining = end - time.monotonic()
            self.poll(max(remaining, 0.0))
            if remaining <= 0:
                break
        if time.monotonic() - self.last_telemetry > self.timeout and self.end_reason is None:
            self.end_reason = "link_lost"
        return self.observation()
