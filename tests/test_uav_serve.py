"""The served vehicle (``python -m domains.uav.serve``) as a plain pymavlink ground station sees it.

The client here is ``pymavlink.mavutil`` itself, not the project's link class: what a user's script
does. Bounds are in simulated seconds (LOCAL_POSITION_NED's ``time_boot_ms``); the server runs
``--speedup`` times faster than the wall clock to keep the tests short.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager

import pytest

pytest.importorskip("pymavlink")
os.environ.setdefault("MAVLINK20", "1")
from conftest import ROOT, free_port  # noqa: E402
from pymavlink import mavutil  # noqa: E402

M = mavutil.mavlink
SPEEDUP = 5.0
VELOCITY_MASK = 3527  # position, acceleration and yaw ignored
GUIDED = 4


@contextmanager
def served(backend: str, duration: float = 120.0) -> Iterator[tuple[subprocess.Popen, int]]:
    """The served vehicle on a free loopback port; killed (and checked for tracebacks) at the end."""
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "domains.uav.serve", "--listen", f"udpin:127.0.0.1:{port}", "--backend", backend,
         "--speedup", str(SPEEDUP), "--duration", str(duration)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        assert "serving" in proc.stdout.readline()
        yield proc, port
    finally:
        proc.kill()
        _, err = proc.communicate(timeout=20)
    assert "Traceback" not in err, err


class GroundStation:
    """A minimal pymavlink ground station: the latest telemetry, every STATUSTEXT, sim time."""

    def __init__(self, port: int) -> None:
        self.conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
        self.lp = None
        self.heartbeat = None
        self.landed_state = None
        self.status: list[str] = []
        self.non_finite: list[str] = []
        self.positions = 0

    def close(self) -> None:
        self.conn.close()

    def _handle(self, msg) -> None:
        kind = msg.get_type()
        if kind in ("LOCAL_POSITION_NED", "ATTITUDE"):
            values = [getattr(msg, f) for f in msg.get_fieldnames() if f != "time_boot_ms"]
            if not all(math.isfinite(v) for v in values):
                self.non_finite.append(str(msg))
            if kind == "LOCAL_POSITION_NED":
                self.lp = msg
                self.positions += 1
        elif kind == "HEARTBEAT" and msg.get_srcComponent() != 190:
            self.heartbeat = msg
        elif kind == "EXTENDED_SYS_STATE":
            self.landed_state = msg.landed_state
        elif kind == "STATUSTEXT":
            self.status.append(msg.text if isinstance(msg.text, str) else msg.text.decode())

    def pump(self, seconds: float) -> None:
        """Read messages for ``seconds`` wall seconds."""
        end = time.monotonic() + seconds
        while (remaining := end - time.monotonic()) > 0:
            msg = self.conn.recv_match(blocking=True, timeout=remaining)
            if msg is not None:
                self._handle(msg)

    def connect(self) -> None:
        deadline = time.monotonic() + 15
        while self.heartbeat is None or self.lp is None or self.landed_state is None:
            assert time.monotonic() < deadline, "no heartbeat/telemetry from the served vehicle"
            self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, M.MAV_STATE_ACTIVE)
            self.pump(0.3)

    def command(self, command: int, *params: float) -> int:
        """COMMAND_LONG with a rising confirmation until its COMMAND_ACK; the result."""
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        for confirmation in range(10):
            self.conn.mav.command_long_send(1, 1, command, confirmation, *p)
            end = time.monotonic() + 0.5
            while (remaining := end - time.monotonic()) > 0:
                msg = self.conn.recv_match(blocking=True, timeout=remaining)
                if msg is None:
                    continue
                self._handle(msg)
                if msg.get_type() == "COMMAND_ACK" and msg.command == command:
                    return msg.result
        raise AssertionError(f"no COMMAND_ACK for command {command}")

    @property
    def sim_time(self) -> float:
        return self.lp.time_boot_ms / 1000.0

    @property
    def armed(self) -> bool:
        return bool(self.heartbeat.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)

    def wait(self, sim_seconds: float, until=None, setpoint: tuple[float, float, float] | None = None,
             every=None) -> bool:
        """Run ``sim_seconds`` of simulated time (streaming ``setpoint`` at ~10 Hz sim); True if ``until()``
        became true first. ``every()`` is called on each new LOCAL_POSITION_NED."""
        start = self.sim_time
        wall_end = time.monotonic() + 3 * sim_seconds / SPEEDUP + 5  # a loaded machine's margin
        last = None
        while self.sim_time - start < sim_seconds:
            assert time.monotonic() < wall_end, "the served vehicle stopped sending telemetry"
            if setpoint is not None:
                self.conn.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, VELOCITY_MASK,
                                                                 0, 0, 0, *setpoint, 0, 0, 0, 0, 0)
            self.pump(0.1 / SPEEDUP)
            if self.lp is not last:
                last = self.lp
                if every is not None:
                    every()
                if until is not None and until():
                    return True
        return False

    def altitude(self) -> float:
        return -self.lp.z

    def take_off(self, altitude: float = 2.0) -> float:
        """GUIDED, arm, MAV_CMD_NAV_TAKEOFF; the simulated seconds to within 0.3 m of ``altitude``."""
        self.conn.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED)
        assert self.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED) == 0
        assert self.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
        t0 = self.sim_time
        assert self.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, altitude) == 0
        assert self.wait(15.0, until=lambda: abs(self.altitude() - altitude) < 0.3), (self.lp, self.status)
        return self.sim_time - t0


def assert_landed_and_disarmed(gcs: GroundStation) -> None:
    gcs.pump(1.2)  # a heartbeat (1 Hz wall) and telemetry since the last event
    assert not gcs.armed
    assert gcs.landed_state == M.MAV_LANDED_STATE_ON_GROUND
    assert abs(gcs.altitude()) < 0.05 and abs(gcs.lp.vz) < 0.05


@pytest.mark.parametrize("backend", ["jsbsim", "kinematic"])
def test_served_vehicle_takes_off_holds_follows_setpoints_crashes_and_resets(backend):
    if backend == "jsbsim":
        pytest.importorskip("jsbsim")
    with served(backend) as (proc, port):
        gcs = GroundStation(port)
        try:
            gcs.connect()
            # starts landed and disarmed, at the course start
            assert_landed_and_disarmed(gcs)
            x0, y0 = gcs.lp.x, gcs.lp.y
            assert abs(x0) < 0.05 and abs(y0) < 0.05

            # take-off to 2 m within 10 s, straight up
            drift: list[float] = []
            track = lambda: drift.append(math.hypot(gcs.lp.x - x0, gcs.lp.y - y0))  # noqa: E731
            gcs.conn.mav.set_mode_send(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, GUIDED)
            took = gcs.take_off(2.0)
            assert took <= 10.0, took
            assert gcs.armed
            # ... and holds it (+-0.3 m) with no sideways drift
            heights: list[float] = []
            count = gcs.positions
            gcs.wait(4.0, every=lambda: (heights.append(gcs.altitude()), track()))
            assert gcs.positions - count >= 0.75 * 20 * 4  # 20 Hz of simulated time, whatever the speedup
            assert max(abs(h - 2.0) for h in heights) < 0.3, (min(heights), max(heights))
            assert max(drift) < 0.25, max(drift)
            assert gcs.landed_state == M.MAV_LANDED_STATE_IN_AIR

            # 1 m/s north for 4 s: 3-5 m north, |east| < 0.5 m, altitude kept (first 3 m south, away from
            # the corridor's north wall 4 m from the start line)
            assert not gcs.wait(3.0, setpoint=(-1.0, 0.0, 0.0), until=lambda: gcs.lp.x < x0 - 3.0)
            assert gcs.lp.x < x0 - 2.0
            gcs.wait(1.0, setpoint=(0.0, 0.0, 0.0))
            start, t_start = gcs.lp, gcs.sim_time
            heights.clear()
            gcs.wait(4.0, setpoint=(1.0, 0.0, 0.0), every=lambda: heights.append(gcs.altitude()))
            north, east = gcs.lp.x - start.x, gcs.lp.y - start.y
            assert 3.9 <= gcs.sim_time - t_start <= 4.3
            assert 3.0 <= north <= 5.0 and abs(east) < 0.5, (north, east)
            assert max(abs(h - 2.0) for h in heights) < 0.3, (min(heights), max(heights))

            # a descent into the ground is a crash: reported, disarmed, back on the start pad, still served
            assert gcs.wait(6.0, setpoint=(0.0, 0.0, 1.5), until=lambda: "crashed: floor" in gcs.status), gcs.status
            assert_landed_and_disarmed(gcs)
            assert abs(gcs.lp.x - x0) < 0.05 and abs(gcs.lp.y - y0) < 0.05

            # reset: disarm, arm, take off again
            assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0) == 0
            assert gcs.take_off(2.0) <= 10.0

            # into the window wall ahead (east): a crash, reported the same way
            assert gcs.wait(8.0, setpoint=(0.0, 1.5, 0.0), until=lambda: "crashed: window" in gcs.status), gcs.status
            assert_landed_and_disarmed(gcs)
            assert gcs.take_off(2.0) <= 10.0  # and again

            assert not gcs.non_finite, gcs.non_finite[:3]
            assert proc.poll() is None  # still serving
        finally:
            gcs.close()


def _poison(backend) -> None:
    """Make the backend's state non-finite, as a diverged integration does."""
    if backend.name == "jsbsim":
        backend.fdm["position/h-agl-ft"] = float("nan")
    else:
        backend.h = backend.vh = float("nan")


@pytest.mark.parametrize("backend", ["jsbsim", "kinematic"])
def test_divergence_and_simulator_errors_are_reported_and_recovered(backend, monkeypatch):
    """In-process: a non-finite state or a failing simulator gives a STATUSTEXT, the vehicle is back on
    its start pad (landed, disarmed, finite telemetry) and flies again; nothing raises."""
    if backend == "jsbsim":
        pytest.importorskip("jsbsim")
    import socket

    from domains.uav.mavlink import SetpointCodec, mavlink2
    from domains.uav.serve import VehicleServer

    server = VehicleServer("127.0.0.1", free_port(), backend=backend)
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.bind(("127.0.0.1", 0))
    client.settimeout(1.0)
    server.peer = client.getsockname()
    codec = SetpointCodec()
    ap = server.autopilot

    def take_off() -> None:
        for frame in (codec.encode_command(M.MAV_CMD_DO_SET_MODE, 1, GUIDED),
                      codec.encode_command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1),
                      codec.encode_command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 2.0)):
            assert [r.result for r in ap.receive_bytes(frame)] == [0]
        crashes = server.crashes
        for _ in range(150):  # 3 s
            server._tick()
        assert server.crashes == crashes and 1.7 < server.backend.altitude < 2.3

    def statustexts() -> list[str]:
        mav, texts = mavlink2.MAVLink(None), []
        client.settimeout(0.2)
        try:
            while True:
                for msg in mav.parse_buffer(client.recv(65535)) or []:
                    if msg.get_type() == "STATUSTEXT":
                        texts.append(msg.text)
        except TimeoutError:
            return texts

    def assert_on_pad() -> None:
        assert ap.landed and not ap.armed and ap.landed_state == M.MAV_LANDED_STATE_ON_GROUND
        lp, att = ap.telemetry_messages()
        values = [lp.x, lp.y, lp.z, lp.vx, lp.vy, lp.vz, att.roll, att.pitch, att.yaw]
        assert all(math.isfinite(v) for v in values)
        assert abs(lp.x) < 0.05 and abs(lp.y) < 0.05 and abs(lp.z) < 0.05
        server._send(lp)  # packs
        assert not ap.heartbeat().base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED

    try:
        take_off()
        _poison(server.backend)
        server._tick()
        assert server.crashed == "diverged"
        assert "crashed: diverged" in statustexts()
        assert_on_pad()
        take_off()  # flies again

        def broken(duration, samples=1):
            raise RuntimeError("simulator failure")

        monkeypatch.setattr(server.backend, "advance", broken)
        server._tick()
        monkeypatch.undo()
        assert server.crashed == "simulator error" and "crashed: simulator error" in statustexts()
        assert_on_pad()
        take_off()
    finally:
        client.close()
        server.close()
