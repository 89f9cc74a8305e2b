"""Serve the simulated vehicle on a MAVLink UDP link.

    python -m domains.uav.serve --listen udpin:127.0.0.1:14560 [--speedup K] [--backend jsbsim|kinematic]
                                [--duration S] [--task corridor|none]

The vehicle (a :class:`~domains.uav.mavlink.MiniAutopilot` over a backend) starts landed and
disarmed on its start pad (the course start, on the ground; the JSBSim F450 rests on its gear,
motors stopped). It sends HEARTBEAT at 1 Hz (and at once when the armed state changes), and
LOCAL_POSITION_NED, ATTITUDE and EXTENDED_SYS_STATE (``landed_state``) at ``--telemetry-hz`` (20 Hz
by default) of simulated time (so ``--speedup`` times that on the wall clock, at most 400 Hz: a
sped-up vehicle's telemetry is as fresh in sim seconds as at real time), answers COMMAND_LONG
(arm/disarm, takeoff, land, set mode, message requests) and SET_MODE with COMMAND_ACK, and in
GUIDED mode takes off (MAV_CMD_NAV_TAKEOFF, or a climbing setpoint) and follows
SET_POSITION_TARGET_LOCAL_NED velocity setpoints (it holds still ``--setpoint-timeout`` seconds of
sim time after the last one). Every field is read as ArduCopter reads it, each refusal answered with
ArduPilot's MAV_RESULT (``domains/uav/mavlink.py``; the table in docs/reliability.md): a disarm in
flight needs param2 = 21196, a bad setpoint in GUIDED stops the vehicle. No datagram ends the
server: a handler that fails answers MAV_RESULT_FAILED and logs one line on stderr.
Simulated time runs ``--speedup`` times faster than the wall clock.

Crashes: touching an obstacle, a wall or the ceiling (with a course, ``--task``), flying or
falling into the ground (a touchdown in LAND mode is a landing), tilting past 70 degrees under
power (``flipped``), a non-finite or absurd state (``diverged``) or a simulator exception. Each is
reported in a STATUSTEXT (``crashed: <what>``); the vehicle is then put back on its start pad,
landed and disarmed (HEARTBEAT without the armed flag, ``landed_state`` ON_GROUND), and the server
keeps serving: arm and take off again to fly another flight. Telemetry is always finite.

The ``udpin`` endpoint learns its peer from the first datagram holding a valid MAVLink message
and then replies to the latest such sender, as pymavlink's ``udpin`` does. Malformed and foreign
datagrams are ignored (each datagram is parsed on its own, so garbage cannot swallow the next
message). Only loopback addresses are served. A port already taken, or bad arguments, give one
line on stderr and exit code 2. ``--duration`` stops the server after that many wall seconds.
"""

from __future__ import annotations

import argparse
import errno
import ipaddress
import math
import select
import socket
import struct
import sys
import time

TICK = 0.02  # simulated seconds per autopilot tick
MAX_DISTANCE = 1e4  # m from the origin: beyond, the state has diverged
MAX_SPEED = 50.0  # m/s: beyond, the state has diverged
MAX_TILT_COS = math.cos(math.radians(70.0))  # tilted further under power: flipped
MAX_TELEMETRY_WALL_HZ = 400.0  # telemetry sets per wall second at the most, whatever the speedup


class ServeError(Exception):
    """Bad arguments or an unusable port: one line for the user, exit code 2."""


def parse_endpoint(text: str) -> tuple[str, int]:
    """``udpin:HOST:PORT`` (or ``udp:``) -> (host, port); only loopback hosts are accepted."""
    parts = text.split(":")
    if len(parts) != 3 or parts[0] not in ("udpin", "udp"):
        raise ServeError(f"--listen must look like udpin:127.0.0.1:PORT, got {text!r}")
    host, port_text = parts[1], parts[2]
    try:
        port = int(port_text)
    except ValueError:
        raise ServeError(f"bad port {port_text!r} in {text!r}") from None
    if not 0 < port < 65536:
        raise ServeError(f"port must be in 1..65535, got {port}")
    if host == "localhost":
        host = "127.0.0.1"
    try:
        if not ipaddress.ip_address(host).is_loopback:
            raise ServeError(f"only loopback addresses are served, got {host!r}")
    except ValueError:
        raise ServeError(f"bad address {host!r} (use 127.0.0.1)") from None
    return host, port


class VehicleServer:
    """The served vehicle: a socket, an autopilot, a clock. ``run(duration)`` serves until done."""

    def __init__(self, host: str, port: int, backend: str = "kinematic", speedup: float = 1.0,
                 task: str | None = "corridor", telemetry_hz: float = 20.0, setpoint_timeout: float = 1.0,
                 system_id: int = 1, layout: str | None = None) -> None:
        from domains.base import DomainError
        from domains.uav.backends import make_backend
        from domains.uav.config import make_config
        from domains.uav.mavlink import GROUND_ALTITUDE, MODE_NAMES, MiniAutopilot, mavlink2

        if not (speedup > 0):
            raise ServeError(f"--speedup must be positive, got {speedup}")
        if not (telemetry_hz >= 10):
            raise ServeError(f"--telemetry-hz must be >= 10, got {telemetry_hz}")
        self.mavlink2 = mavlink2
        self.ground_altitude = GROUND_ALTITUDE
        self.mode_names = MODE_NAMES
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((host, port))
        except OSError as exc:
            self.sock.close()
            if exc.errno == errno.EADDRINUSE:
                raise ServeError(f"port {host}:{port} is already in use") from None
            raise ServeError(f"cannot listen on {host}:{port}: {exc.strerror}") from None
        self.sock.setblocking(False)
        try:
            cfg = make_config(**({"layout": layout} if layout else {}))
        except DomainError as exc:
            self.sock.close()
            raise ServeError(str(exc)) from None
        self.course = cfg.fixed_course() if task == "corridor" else None
        self.radius = cfg.drone_radius
        options = {"dt": cfg.jsbsim_dt} if backend == "jsbsim" else {}
        self._new_backend = lambda: make_backend(backend, **options)
        self.backend = self._new_backend()
        start = self.course.start if self.course is not None else (0.0, 0.0, 0.0)
        self.pad = (start[0], start[1], 0.0)
        self.backend.reset(self.pad)
        self.autopilot = MiniAutopilot(self.backend, limits=cfg.velocity_limits, system_id=system_id,
                                       setpoint_timeout=setpoint_timeout)
        self.autopilot.reset(armed=False, mode="STABILIZE", landed=True)
        self.speedup = float(speedup)
        # telemetry at telemetry_hz of simulated time, so that a sped-up vehicle's state is as fresh
        # (in sim seconds) as at real time; at most MAX_TELEMETRY_WALL_HZ on the wall clock
        self.telemetry_period = 1.0 / min(telemetry_hz * self.speedup, MAX_TELEMETRY_WALL_HZ)
        self.peer: tuple[str, int] | None = None
        self.crashed: str | None = None
        self.datagrams = 0
        self.ignored = 0
        self.crashes = 0
        self.failures = 0

    def _send(self, msg) -> None:
        if self.peer is None:
            return
        try:
            data = self.autopilot.pack(msg)
        except (OverflowError, struct.error, ValueError) as exc:  # never expected: the state is checked
            print(f"serve: could not pack {msg.get_type()}: {exc}", file=sys.stderr, flush=True)
            return
        try:
            self.sock.sendto(data, self.peer)
        except OSError:
            pass  # the peer went away; keep serving

    def _status(self, severity: int, text: str) -> None:
        self._send(self.mavlink2.MAVLink_statustext_message(severity, text.encode()[:50]))

    def _flush_events(self) -> None:
        events = self.autopilot.events
        while events:
            self._status(*events.pop(0))

    def _receive(self) -> None:
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:  # e.g. ICMP port unreachable from a vanished peer
                return
            self.datagrams += 1
            try:
                self._take(data, addr)
            except Exception as exc:  # never expected (the autopilot's handlers catch their own): keep serving
                self.failures += 1
                text = f"{type(exc).__name__}: {exc}".replace("\n", " ")
                print(f"serve: a datagram from {addr[0]}:{addr[1]} failed ({text}); still serving",
                      file=sys.stderr, flush=True)

    def _take(self, data: bytes, addr: tuple[str, int]) -> None:
        """Handle one datagram: the autopilot's replies, its events, a heartbeat if the armed state changed."""
        before = self.autopilot.received
        armed_before = self.autopilot.armed
        replies = self.autopilot.receive_bytes(data, datagram=True)
        if replies or self.autopilot.received != before or self._looks_like_mavlink(data):
            self.peer = addr
        else:
            self.ignored += 1
        if self.crashed and self.autopilot.armed and not armed_before:
            self.crashed = None  # re-armed after a crash: fly again (from the start pad)
        for reply in replies:
            self._send(reply)
        self._flush_events()
        if self.autopilot.armed != armed_before:
            self._send(self.autopilot.heartbeat())  # the new armed state at once, not within 1 s

    def _looks_like_mavlink(self, data: bytes) -> bool:
        mav = self.mavlink2.MAVLink(None)
        mav.robust_parsing = True
        try:
            msgs = mav.parse_buffer(data) or []
        except Exception:
            return False
        return any(m.get_type() != "BAD_DATA" for m in msgs)

    def _tick(self) -> None:
        ap = self.autopilot
        if ap.landed:  # at rest on the ground, motors stopped: nothing moves
            ap.time += TICK
            return
        try:
            points = ap.advance(TICK, 1)
        except Exception as exc:  # the simulator failed: report it, recover, keep serving
            print(f"serve: the {self.backend.name} backend failed: {exc!r}", file=sys.stderr, flush=True)
            self._crash("simulator error")
            return
        self._flush_events()
        problem = self._state_problem()
        if problem is not None:
            self._crash(problem)
            return
        if self.course is not None:
            hit = self.course.collision(points, self.radius)
            if hit is not None and hit[1] != "floor":
                self._crash(hit[1])
                return
        if ap.airborne and not ap.landed and self.backend.altitude <= self.ground_altitude:
            self._crash("floor")  # flew (or fell) into the ground; a LAND touchdown is a landing

    def _state_problem(self) -> str | None:
        """``diverged`` (non-finite or absurd state), ``flipped`` (tilted past 70 deg under power), or None."""
        b = self.backend
        values = (*b.position, *b.velocity, *b.attitude)
        if not all(math.isfinite(v) for v in values):
            return "diverged"
        x, y, h = values[:3]
        if max(abs(x), abs(y), abs(h)) > MAX_DISTANCE or math.hypot(*values[3:6]) > MAX_SPEED:
            return "diverged"
        if b.motors and math.cos(values[6]) * math.cos(values[7]) < MAX_TILT_COS:
            return "flipped"
        return None

    def _crash(self, what: str) -> None:
        """Report a crash (STATUSTEXT), then put the vehicle back on its start pad: landed, disarmed."""
        ap = self.autopilot
        self.crashed = what
        self.crashes += 1
        self._status(self.mavlink2.MAV_SEVERITY_CRITICAL, f"crashed: {what}")
        try:
            self.backend.reset(self.pad)
            broken = self._state_problem() is not None
        except Exception:
            broken = True
        if broken:  # a JSBSim state gone NaN survives its own reset: build a fresh simulator
            self.backend.close()
            self.backend = self._new_backend()
            self.backend.reset(self.pad)
            ap.backend = self.backend
        mode = ap.mode_name if ap.custom_mode in self.mode_names else "GUIDED"
        time_now = ap.time
        ap.reset(armed=False, mode=mode, landed=True)
        ap.time = time_now
        self._status(self.mavlink2.MAV_SEVERITY_INFO, "reset to the start pad: landed, disarmed")
        self._send(ap.heartbeat())
        self._send(ap.extended_sys_state())

    def run(self, duration: float | None = None) -> None:
        start = time.monotonic()
        sim_anchor = start
        next_hb = start
        next_tel = start
        sim_ticks = 0
        while True:
            now = time.monotonic()
            if duration is not None and now - start >= duration:
                return
            # simulated time due by now
            due = int((now - sim_anchor) * self.speedup / TICK)
            for _ in range(min(due - sim_ticks, 500)):
                self._tick()
                sim_ticks += 1
            if due - sim_ticks > 500:  # fell behind: drop the backlog rather than spiral
                sim_ticks = due
            if now >= next_hb:
                self._send(self.autopilot.heartbeat())
                next_hb += 1.0
            if now >= next_tel:
                lp, att = self.autopilot.telemetry_messages()
                self._send(lp)
                self._send(att)
                self._send(self.autopilot.extended_sys_state())
                next_tel += self.telemetry_period
                if next_tel < now:
                    next_tel = now + self.telemetry_period
            wait = min(next_hb, next_tel, sim_anchor + (sim_ticks + 1) * TICK / self.speedup) - time.monotonic()
            if duration is not None:
                wait = min(wait, start + duration - time.monotonic())
            if wait > 0:
                select.select([self.sock], [], [], wait)
            self._receive()

    def close(self) -> None:
        self.sock.close()
        self.backend.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m domains.uav.serve", description=__doc__.split("\n\n")[0])
    parser.add_argument("--listen", default="udpin:127.0.0.1:14560", help="udpin:127.0.0.1:PORT (loopback only)")
    parser.add_argument("--speedup", type=float, default=1.0, help="simulated seconds per wall second")
    parser.add_argument("--backend", default="jsbsim", help="jsbsim (default) or kinematic")
    parser.add_argument("--duration", type=float, default=None, help="stop after this many wall seconds")
    parser.add_argument("--task", default="corridor", help="course for crash detection: corridor or none")
    parser.add_argument("--layout", default=None,
                        help="corridor obstacle order: window-column, original or window-first (default: the env's)")
    parser.add_argument("--telemetry-hz", type=float, default=20.0, help="telemetry rate per simulated second (>= 10)")
    parser.add_argument("--setpoint-timeout", type=float, default=1.0, help="sim seconds a setpoint is held")
    parser.add_argument("--system-id", type=int, default=1, help="MAVLink system id of the vehicle")
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0) and 2
    try:
        if args.backend not in ("jsbsim", "kinematic"):
            raise ServeError(f"unknown backend {args.backend!r} (valid: jsbsim, kinematic)")
        if args.task not in ("corridor", "none"):
            raise ServeError(f"unknown task {args.task!r} (valid: corridor, none)")
        if args.duration is not None and not args.duration > 0:
            raise ServeError(f"--duration must be positive, got {args.duration}")
        host, port = parse_endpoint(args.listen)
        server = VehicleServer(host, port, backend=args.backend, speedup=args.speedup,
                               task=None if args.task == "none" else args.task, telemetry_hz=args.telemetry_hz,
                               setpoint_timeout=args.setpoint_timeout, system_id=args.system_id,
                               layout=args.layout)
    except ServeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"serving the {args.backend} vehicle on udpin:{host}:{port} (speedup {args.speedup:g})", flush=True)
    try:
        server.run(args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
