"""Hostile input to the UAV domain, as properties (Hypothesis): MAVLink messages of every common-dialect
type with any field values, raw garbage datagrams to the served vehicle, and any action to the env.

What must hold:

* no message, datagram or action raises (a handler failure is a ``MAV_RESULT_FAILED`` and one log line);
* telemetry and observations stay finite;
* the vehicle's armed state, mode and setpoint change only through valid commands, read as ArduPilot
  reads them (ArduCopter's GCS_MAVLink handlers): arm on param1 = 1, disarm on param1 = 0 (in flight only
  with param2 = 21196), a mode given as whole numbers with the custom-mode flag, a velocity setpoint in
  GUIDED with a velocity type mask, finite and under 1000 m/s (clamped to the vehicle's limits); any
  other setpoint in GUIDED stops the vehicle (ArduCopter's answer to a target it cannot follow).

The example count comes from the Hypothesis profile (tests/conftest.py: ``ci`` by default,
``HYPOTHESIS_PROFILE=thorough`` for a long run). The cases found by hand are explicit examples.
"""

from __future__ import annotations

import math
import os
import socket
from dataclasses import dataclass

import numpy as np
import pytest

pytest.importorskip("pymavlink")
from conftest import free_port  # noqa: E402
from hypothesis import example, given  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from domains.base import DomainError  # noqa: E402
from domains.uav import DOMAIN  # noqa: E402
from domains.uav.backends import KinematicBackend  # noqa: E402
from domains.uav.mavlink import COPTER_MODES, GUIDED, LAND, MODE_NAMES, MiniAutopilot, mavlink2  # noqa: E402

os.environ.setdefault("MAVLINK20", "1")
M = mavlink2
ARM_DISARM = M.MAV_CMD_COMPONENT_ARM_DISARM
DO_SET_MODE = M.MAV_CMD_DO_SET_MODE
TAKEOFF = M.MAV_CMD_NAV_TAKEOFF
NAV_LAND = M.MAV_CMD_NAV_LAND
HANDLED_COMMANDS = (ARM_DISARM, DO_SET_MODE, TAKEOFF, NAV_LAND, M.MAV_CMD_REQUEST_MESSAGE,
                    M.MAV_CMD_SET_MESSAGE_INTERVAL)
SP = "SET_POSITION_TARGET_LOCAL_NED"
HANDLED_TYPES = ("COMMAND_LONG", "SET_MODE", SP)
LOCAL_FRAMES = (M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_OFFSET_NED, M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED)
BODY_FRAMES = (M.MAV_FRAME_BODY_NED, M.MAV_FRAME_BODY_OFFSET_NED)
POS_BITS, VEL_BITS, ACC_BITS, FORCE_BIT = 0b111, 0b111 << 3, 0b111 << 6, 1 << 9
LIMITS = (1.5, -1.0, 2.0, 1.5)  # MiniAutopilot's default (vn_max, ve_min, ve_max, vd_max)
FLT_EPSILON = 2.0 ** -23  # ArduPilot's is_equal / is_zero tolerance on a float parameter
MAV_RESULTS = {v for k, v in vars(M).items() if k.startswith("MAV_RESULT_") and not k.endswith("ENUM_END")}
NAN, INF = float("nan"), float("inf")

# ------------------------------------------------------------------------------------------ messages
_INT_RANGES = {"int8_t": (-(2**7), 2**7 - 1), "uint8_t": (0, 2**8 - 1), "int16_t": (-(2**15), 2**15 - 1),
               "uint16_t": (0, 2**16 - 1), "int32_t": (-(2**31), 2**31 - 1), "uint32_t": (0, 2**32 - 1),
               "int64_t": (-(2**63), 2**63 - 1), "uint64_t": (0, 2**64 - 1)}
# Values a careless or hostile client sends: NaN, infinities, huge, negative, the magic numbers.
_SPECIAL_FLOATS = [NAN, INF, -INF, 0.0, -0.0, 1.0, -1.0, 0.5, 1.0 + 2**-23, 1.0 - 2**-24, 2989.0, 21196.0,
                   4.0, 9.0, 1000.0, 1000.5, -1000.5, 1e-30, 3.4e38, -3.4e38, 1e9]
FLOAT32 = st.one_of(st.sampled_from(_SPECIAL_FLOATS), st.floats(width=32))
FLOAT64 = st.one_of(st.sampled_from(_SPECIAL_FLOATS), st.floats())
TARGET_SYSTEM = st.sampled_from([0, 1, 1, 1, 2, 255])


def _field(cls, name: str, ftype: str, length: int):
    if name == "target_system":
        return TARGET_SYSTEM
    if ftype == "char":
        return st.binary(max_size=max(length, 1))
    if ftype == "float":
        elem = FLOAT32
    elif ftype == "double":
        elem = FLOAT64
    else:
        low, high = _INT_RANGES[ftype]
        elem = st.one_of(st.sampled_from([low, high, 0, 1]), st.integers(low, high))
    return st.lists(elem, min_size=length, max_size=length) if length else elem


def message_of(cls, **fixed):
    """Any message of pymavlink class ``cls`` (every field any value of its wire type; ``fixed``: a
    strategy per field name)."""
    lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths, strict=True))  # in wire order
    parts = {name: fixed[name] if name in fixed else _field(cls, name, ftype, lengths[name])
             for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True)}
    return st.fixed_dictionaries(parts).map(lambda kw: cls(**kw))


_COMMAND = M.MAVLink_command_long_message
_SET_MODE = M.MAVLink_set_mode_message
_SETPOINT = M.MAVLink_set_position_target_local_ned_message
_MASKS = st.one_of(st.sampled_from([3527, 0b110111000000, 0b110111111000, 0b110000111111, 0b111111111111, 0,
                                    3527 | FORCE_BIT, 3527 & ~ACC_BITS | FORCE_BIT, 3527 & ~0b100]),
                   st.integers(0, 2**16 - 1))
HANDLED = st.one_of(
    message_of(_COMMAND, command=st.one_of(st.sampled_from(HANDLED_COMMANDS), st.integers(0, 2**16 - 1)),
               param1=st.one_of(st.sampled_from([0.0, 1.0, 128.0, 129.0, 245.0, 32.0]), FLOAT32),
               param2=st.one_of(st.sampled_from([0.0, 21196.0, 2989.0] + [float(m) for m in MODE_NAMES]), FLOAT32)),
    message_of(_SET_MODE, custom_mode=st.one_of(st.sampled_from(sorted(MODE_NAMES)), st.integers(0, 2**32 - 1)),
               base_mode=st.one_of(st.sampled_from([0, 1, 128, 129, 217]), st.integers(0, 255))),
    message_of(_SETPOINT, type_mask=_MASKS,
               coordinate_frame=st.one_of(st.sampled_from(LOCAL_FRAMES), st.integers(0, 255))),
)
OTHER = st.sampled_from(sorted((c for c in M.mavlink_map.values() if c.msgname not in HANDLED_TYPES),
                               key=lambda c: c.msgname)).flatmap(message_of)
ANY_MESSAGE = st.one_of(HANDLED, HANDLED, OTHER)
"""Handled types twice as often as the other ~200 common-dialect types."""

GCS = M.MAVLink(None, srcSystem=255, srcComponent=190)


def frame(msg) -> bytes:
    return msg.pack(GCS)


# ------------------------------------------------------------------------------------------ the vehicle
@dataclass(frozen=True)
class State:
    armed: bool
    mode: int
    setpoint: tuple[float, float, float]
    landed: bool
    takeoff: float | None


def state(ap: MiniAutopilot) -> State:
    return State(ap.armed, ap.custom_mode, ap.setpoint, ap.landed, ap.takeoff_altitude)


STARTS = {
    "landed": ((0.0, 0.0, 0.0), {"armed": False, "mode": "STABILIZE", "landed": True}),
    "landed-armed-guided": ((0.0, 0.0, 0.0), {"armed": True, "mode": "GUIDED", "landed": True}),
    "flying-guided": ((0.0, 0.0, 2.0), {"armed": True, "mode": "GUIDED", "landed": False}),
    "flying-loiter": ((0.0, 0.0, 2.0), {"armed": True, "mode": "LOITER", "landed": False}),
}


def vehicle(start: str) -> MiniAutopilot:
    position, flags = STARTS[start]
    backend = KinematicBackend()
    backend.reset(position)
    ap = MiniAutopilot(backend, limits=LIMITS, setpoint_timeout=1.0)
    ap.reset(**flags)
    if not flags["landed"]:
        ap.setpoint = (0.3, 0.4, -0.2)  # flying somewhere
    return ap


def _is(value: float, target: float) -> bool:
    return abs(value - target) < FLT_EPSILON


def _whole(value: float, high: int) -> int | None:
    return int(value) if math.isfinite(value) and value == int(value) and 0 <= value <= high else None


def _velocity_target(msg, yaw: float) -> tuple[float, float, float] | None:
    """The setpoint a valid velocity target gives (clamped to the limits), or None if ArduCopter's
    GUIDED would not fly it as a velocity target."""
    mask = msg.type_mask
    if msg.coordinate_frame not in LOCAL_FRAMES or (mask & FORCE_BIT and not mask & ACC_BITS):
        return None
    if not mask & POS_BITS or mask & VEL_BITS:  # position, acceleration or no target
        return None
    v = (msg.vx, msg.vy, msg.vz)
    if not all(math.isfinite(c) and abs(c) <= 1000 for c in v):
        return None
    vn, ve, vd = v
    if msg.coordinate_frame in BODY_FRAMES:
        c, s = math.cos(yaw), math.sin(yaw)
        vn, ve = c * vn - s * ve, s * vn + c * ve
    vn_max, ve_min, ve_max, vd_max = LIMITS
    return (min(max(vn, -vn_max), vn_max), min(max(ve, ve_min), ve_max), min(max(vd, -vd_max), vd_max))


def check_transition(before: State, msg, after: State, yaw: float) -> None:
    """The armed state, mode and setpoint changed only as a valid command changes them."""
    kind = msg.get_type()
    mine = getattr(msg, "target_system", 0) in (0, 1)
    command = msg.command if kind == "COMMAND_LONG" else None
    if after.armed != before.armed:
        assert mine and kind == "COMMAND_LONG", msg
        if after.armed:
            assert command == ARM_DISARM and _is(msg.param1, 1.0), msg
        else:
            disarm = command == ARM_DISARM and abs(msg.param1) < FLT_EPSILON and (before.landed or msg.param2 == 21196)
            assert disarm or (command == NAV_LAND and before.landed), msg
    if after.mode != before.mode:
        assert mine, msg
        if kind == "SET_MODE":
            assert msg.base_mode & 1 and msg.custom_mode == after.mode in MODE_NAMES, msg
        elif command == DO_SET_MODE:
            base, custom = _whole(msg.param1, 255), _whole(msg.param2, 2**32 - 1)
            assert base is not None and base & 1 and custom == after.mode in MODE_NAMES, msg
        else:
            assert command == NAV_LAND and after.mode == LAND, msg
    assert all(math.isfinite(v) for v in after.setpoint)
    vn, ve, vd = after.setpoint
    assert abs(vn) <= LIMITS[0] and LIMITS[1] <= ve <= LIMITS[2] and abs(vd) <= LIMITS[3]
    if kind == SP and mine and before.mode == GUIDED:
        expected = _velocity_target(msg, yaw)
        if expected is None:  # refused: the vehicle stops and holds
            assert after.setpoint == (0.0, 0.0, 0.0), msg
        else:
            assert after.setpoint == pytest.approx(expected, abs=1e-9), msg
    elif after.setpoint != before.setpoint:  # a disarm, or entering GUIDED: the vehicle holds
        assert mine and after.setpoint == (0.0, 0.0, 0.0), msg
        assert (not after.armed and before.armed) or (after.mode == GUIDED != before.mode), msg


def assert_finite_telemetry(ap: MiniAutopilot) -> None:
    lp, att = ap.telemetry_messages()
    values = [getattr(m, f) for m in (lp, att) for f in m.get_fieldnames() if f != "time_boot_ms"]
    assert all(math.isfinite(v) for v in values), (lp, att)
    for msg in (lp, att, ap.heartbeat(), ap.extended_sys_state()):
        ap.pack(msg)


def check_replies(msg, replies) -> None:
    kind = msg.get_type()
    acks = [r for r in replies if r.get_type() == "COMMAND_ACK"]
    mine = getattr(msg, "target_system", 0) in (0, 1)
    if kind == "COMMAND_LONG" and mine:
        assert [a.command for a in acks] == [msg.command], replies  # every command answered, once
    elif kind == "SET_MODE" and mine:
        assert [a.command for a in acks] == [M.MAVLINK_MSG_ID_SET_MODE], replies  # as ArduPilot answers it
    else:
        assert not acks, replies
    assert all(a.result in MAV_RESULTS for a in acks), replies


# ------------------------------------------------------------------------------------------ MAVLink properties
@given(start=st.sampled_from(sorted(STARTS)), messages=st.lists(ANY_MESSAGE, min_size=1, max_size=6))
@example(start="landed", messages=[_COMMAND(1, 1, DO_SET_MODE, 0, 1.0, INF, 0, 0, 0, 0, 0)])  # OverflowError
@example(start="landed", messages=[_COMMAND(1, 1, DO_SET_MODE, 0, 1.0, NAN, 0, 0, 0, 0, 0)])  # ValueError
@example(start="flying-guided", messages=[_COMMAND(1, 1, ARM_DISARM, 0, NAN, 0, 0, 0, 0, 0, 0)])  # fell
def test_any_message_keeps_the_vehicle_sane_and_changes_it_only_through_valid_commands(start, messages):
    ap = vehicle(start)
    for sent in messages:
        data = frame(sent)
        msg = M.MAVLink(None).decode(bytearray(data))  # what the vehicle reads (float32, as on the wire)
        before = state(ap)
        replies = ap.receive_bytes(data, datagram=True)
        check_replies(msg, replies)
        check_transition(before, msg, state(ap), ap.backend.yaw)
        for _ in range(5):  # 0.1 s of flight
            ap.advance(0.02, 1)
        assert_finite_telemetry(ap)
    assert ap.failures == 0  # none of these made a handler fail


def test_a_handler_failure_is_a_failed_ack_and_one_log_line(caplog):
    ap = vehicle("flying-guided")

    class Broken(KinematicBackend):
        @property
        def altitude(self) -> float:
            raise RuntimeError("altimeter\nunplugged")

    ap.backend = Broken()
    ap.backend.reset((0.0, 0.0, 2.0))
    with caplog.at_level("WARNING"):
        replies = ap.receive_bytes(frame(_COMMAND(1, 1, ARM_DISARM, 0, 0.0, 21196.0, 0, 0, 0, 0, 0)))
    assert [(r.command, r.result) for r in replies] == [(ARM_DISARM, M.MAV_RESULT_FAILED)]
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 1 and "\n" not in lines[0] and "COMMAND_LONG" in lines[0] and "altimeter" in lines[0]
    assert ap.failures == 1
    # and it keeps answering
    ap.backend = KinematicBackend()
    replies = ap.receive_bytes(frame(_COMMAND(1, 1, DO_SET_MODE, 0, 1.0, 9.0, 0, 0, 0, 0, 0)))
    assert [r.result for r in replies] == [M.MAV_RESULT_ACCEPTED] and ap.custom_mode == LAND


@pytest.mark.parametrize("command, params, start, result, changed", [
    # arm on exactly 1 (within float32 epsilon, ArduPilot's is_equal), disarm on exactly 0
    (ARM_DISARM, (1.0,), "landed", M.MAV_RESULT_ACCEPTED, {"armed": True}),
    (ARM_DISARM, (0.5,), "landed", M.MAV_RESULT_UNSUPPORTED, {}),
    (ARM_DISARM, (NAN,), "landed", M.MAV_RESULT_UNSUPPORTED, {}),
    (ARM_DISARM, (-1.0,), "flying-guided", M.MAV_RESULT_UNSUPPORTED, {}),
    (ARM_DISARM, (1.0 + 2**-23,), "landed", M.MAV_RESULT_UNSUPPORTED, {}),
    (ARM_DISARM, (0.0,), "landed-armed-guided", M.MAV_RESULT_ACCEPTED, {"armed": False}),
    (ARM_DISARM, (0.0,), "flying-guided", M.MAV_RESULT_FAILED, {}),  # no GCS disarm in flight ...
    (ARM_DISARM, (0.0, 21196.0), "flying-guided", M.MAV_RESULT_ACCEPTED, {"armed": False}),  # ... unless forced
    (ARM_DISARM, (0.0, 21196.5), "flying-guided", M.MAV_RESULT_FAILED, {}),
    # modes: whole numbers, the custom-mode flag, a mode the vehicle has
    (DO_SET_MODE, (1.0, 4.0), "landed", M.MAV_RESULT_ACCEPTED, {"mode": GUIDED}),
    (DO_SET_MODE, (1.0, 3.0), "landed", M.MAV_RESULT_FAILED, {}),
    (DO_SET_MODE, (0.0, 4.0), "landed", M.MAV_RESULT_DENIED, {}),
    (DO_SET_MODE, (1.0, INF), "landed", M.MAV_RESULT_DENIED, {}),
    (DO_SET_MODE, (1.0, NAN), "landed", M.MAV_RESULT_DENIED, {}),
    (DO_SET_MODE, (1.0, 4.5), "landed", M.MAV_RESULT_DENIED, {}),
    (DO_SET_MODE, (NAN, 4.0), "landed", M.MAV_RESULT_DENIED, {}),
    # take-off: armed, landed, GUIDED, a finite altitude above the vehicle
    (TAKEOFF, (0, 0, 0, 0, 0, 0, 2.0), "landed-armed-guided", M.MAV_RESULT_ACCEPTED, {"takeoff": 2.0, "landed": False}),
    (TAKEOFF, (0, 0, 0, 0, 0, 0, 2.0), "landed", M.MAV_RESULT_FAILED, {}),
    (TAKEOFF, (0, 0, 0, 0, 0, 0, 2.0), "flying-guided", M.MAV_RESULT_FAILED, {}),
    (TAKEOFF, (0, 0, 0, 0, 0, 0, -1.0), "landed-armed-guided", M.MAV_RESULT_FAILED, {}),
    (TAKEOFF, (0, 0, 0, 0, 0, 0, NAN), "landed-armed-guided", M.MAV_RESULT_DENIED, {}),
    (TAKEOFF, (0, 0, 0, 0, 0, 0, INF), "landed-armed-guided", M.MAV_RESULT_DENIED, {}),
    (NAV_LAND, (), "flying-guided", M.MAV_RESULT_ACCEPTED, {"mode": LAND}),
    # requests: a message this vehicle sends, given as a whole number
    (M.MAV_CMD_REQUEST_MESSAGE, (32.0,), "landed", M.MAV_RESULT_ACCEPTED, {}),
    (M.MAV_CMD_REQUEST_MESSAGE, (24.0,), "landed", M.MAV_RESULT_FAILED, {}),
    (M.MAV_CMD_REQUEST_MESSAGE, (NAN,), "landed", M.MAV_RESULT_DENIED, {}),
    (M.MAV_CMD_SET_MESSAGE_INTERVAL, (32.0, 0.0), "landed", M.MAV_RESULT_ACCEPTED, {}),
    (M.MAV_CMD_SET_MESSAGE_INTERVAL, (32.0, 1e5), "landed", M.MAV_RESULT_FAILED, {}),
    (M.MAV_CMD_SET_MESSAGE_INTERVAL, (32.0, INF), "landed", M.MAV_RESULT_DENIED, {}),
    (31999, (), "landed", M.MAV_RESULT_UNSUPPORTED, {}),
])
def test_each_command_is_read_as_ardupilot_reads_it(command, params, start, result, changed):
    ap = vehicle(start)
    before = state(ap)
    p = [float(v) for v in params] + [0.0] * (7 - len(params))
    replies = ap.receive_bytes(frame(_COMMAND(1, 1, command, 0, *p)), datagram=True)
    assert [(r.command, r.result) for r in replies if r.get_type() == "COMMAND_ACK"] == [(command, result)]
    after = state(ap)
    moved = {k: getattr(after, k) for k in ("armed", "mode", "landed", "takeoff")
             if getattr(after, k) != getattr(before, k)}
    assert moved == changed
    if command == M.MAV_CMD_REQUEST_MESSAGE and result == M.MAV_RESULT_ACCEPTED:
        assert [r.get_type() for r in replies] == ["COMMAND_ACK", "LOCAL_POSITION_NED"]


def test_setpoints_outside_guided_are_ignored_and_bad_ones_in_guided_stop_the_vehicle():
    ap = vehicle("flying-loiter")
    ok = _SETPOINT(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 3527, 0, 0, 0, 1.0, 0.5, -0.5, 0, 0, 0, 0, 0)
    ap.receive_bytes(frame(ok))
    assert ap.setpoint == (0.3, 0.4, -0.2)  # LOITER: not taken
    ap.receive_bytes(frame(_COMMAND(1, 1, DO_SET_MODE, 0, 1.0, 4.0, 0, 0, 0, 0, 0)))
    assert ap.custom_mode == GUIDED and ap.setpoint == (0.0, 0.0, 0.0)  # entering GUIDED: hold
    ap.receive_bytes(frame(ok))
    assert ap.setpoint == pytest.approx((1.0, 0.5, -0.5))
    for bad in (_SETPOINT(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 3527, 0, 0, 0, NAN, 0, 0, 0, 0, 0, 0, 0),
                _SETPOINT(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 3527, 0, 0, 0, 1001.0, 0, 0, 0, 0, 0, 0, 0),
                _SETPOINT(0, 1, 1, M.MAV_FRAME_GLOBAL, 3527, 0, 0, 0, 1.0, 0, 0, 0, 0, 0, 0, 0),
                _SETPOINT(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111000, 1, 2, 3, 0, 0, 0, 0, 0, 0, 0, 0)):
        ap.receive_bytes(frame(ok))
        ap.receive_bytes(frame(bad))
        assert ap.setpoint == (0.0, 0.0, 0.0), bad
    ap.receive_bytes(frame(_SETPOINT(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 3527, 0, 0, 0, 900.0, -900.0, 0, 0, 0, 0, 0, 0)))
    assert ap.setpoint == (1.5, -1.0, 0.0)  # sane but past the limits: clamped


# ------------------------------------------------------------------------------------------ the served vehicle
def _truncated(data: bytes, cut: int) -> bytes:
    return data[: max(1, min(cut, len(data) - 1))]


DATAGRAM = st.one_of(
    st.binary(max_size=300),  # raw garbage
    ANY_MESSAGE.map(frame),  # one well-framed message
    st.tuples(st.binary(max_size=20), ANY_MESSAGE.map(frame), st.binary(max_size=20)).map(b"".join),
    st.lists(ANY_MESSAGE.map(frame), min_size=2, max_size=4).map(b"".join),  # several in one datagram
    st.tuples(ANY_MESSAGE.map(frame), st.integers(1, 60)).map(lambda t: _truncated(*t)),
    st.tuples(ANY_MESSAGE.map(frame), st.integers(0, 400), st.integers(1, 255)).map(  # one byte flipped
        lambda t: t[0][: t[1] % len(t[0])] + bytes([t[0][t[1] % len(t[0])] ^ t[2]]) + t[0][t[1] % len(t[0]) + 1:]),
)

_SERVERS: dict[str, object] = {}


def _server(backend: str):
    """One long-lived served vehicle per backend (as a real one receives datagram after datagram), and
    its ground station's socket."""
    if backend not in _SERVERS:
        from domains.uav.serve import VehicleServer

        server = VehicleServer("127.0.0.1", free_port(), backend=backend)
        client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        client.bind(("127.0.0.1", 0))
        client.settimeout(0.5)
        _SERVERS[backend] = (server, client)
    return _SERVERS[backend]


@pytest.fixture(scope="module", autouse=True)
def _close_servers():
    yield
    for server, client in _SERVERS.values():
        client.close()
        server.close()
    _SERVERS.clear()


def _acks(client: socket.socket, command: int) -> list[int]:
    mav, results = M.MAVLink(None), []
    client.settimeout(0.05)
    try:
        while True:
            for msg in mav.parse_buffer(client.recv(65535)) or []:
                if msg.get_type() == "COMMAND_ACK" and msg.command == command:
                    results.append(msg.result)
    except (TimeoutError, BlockingIOError):
        return results


def take_off(server, client: socket.socket) -> None:
    """Have the vehicle flying (armed, off the ground): if it is landed, GUIDED, arm, take off to 2 m
    and climb there (2.5 s), through the server's socket."""
    ap = server.autopilot
    for _ in range(1000):  # a vehicle an earlier example left falling comes down first (a crash resets it)
        if ap.landed or ap.armed:
            break
        server._tick()
    if not ap.landed:
        return
    for command, params in ((DO_SET_MODE, (1.0, float(GUIDED))), (ARM_DISARM, (1.0,)),
                            (TAKEOFF, (0, 0, 0, 0, 0, 0, 2.0))):
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        client.sendto(frame(_COMMAND(1, 1, command, 0, *p)), server.sock.getsockname())
        server._receive()
    for _ in range(125):
        server._tick()


@pytest.mark.parametrize("backend", ["kinematic", "jsbsim"])
@given(flying=st.booleans(), datagrams=st.lists(DATAGRAM, min_size=1, max_size=8))
@example(flying=False, datagrams=[frame(_COMMAND(1, 1, DO_SET_MODE, 0, 1.0, INF, 0, 0, 0, 0, 0))])
@example(flying=True, datagrams=[b"\xfd\x09garbage" + frame(_COMMAND(1, 1, DO_SET_MODE, 0, 1.0, NAN, 0, 0, 0, 0, 0))])
@example(flying=True, datagrams=[frame(_COMMAND(1, 1, ARM_DISARM, 0, NAN, 0, 0, 0, 0, 0, 0))])
def test_the_served_vehicle_survives_any_datagram_and_keeps_serving(backend, flying, datagrams):
    if backend == "jsbsim":
        pytest.importorskip("jsbsim")
    server, client = _server(backend)
    address = server.sock.getsockname()
    if flying:  # bad commands and setpoints while flying, too
        take_off(server, client)
        assert server.autopilot.armed and not server.autopilot.landed, server.crashed
    armed = server.autopilot.armed
    for data in datagrams:
        client.sendto(data, address)
        server._receive()  # what the serve loop calls: it must not raise
        for _ in range(3):
            server._tick()
        assert_finite_telemetry(server.autopilot)
    if datagrams == [frame(_COMMAND(1, 1, ARM_DISARM, 0, NAN, 0, 0, 0, 0, 0, 0))]:
        assert server.autopilot.armed == armed  # a NaN is no disarm
    # still serving: a command is answered
    _acks(client, DO_SET_MODE)
    client.sendto(frame(_COMMAND(1, 1, DO_SET_MODE, 0, 1.0, float(COPTER_MODES["GUIDED"]), 0, 0, 0, 0, 0)), address)
    server._receive()
    assert _acks(client, DO_SET_MODE) == [M.MAV_RESULT_ACCEPTED] and server.autopilot.custom_mode == GUIDED
    assert server.autopilot.failures == 0 and server.failures == 0


def test_a_datagram_the_server_cannot_handle_is_one_line_and_the_server_keeps_serving(monkeypatch, capsys):
    server, client = _server("kinematic")
    address = server.sock.getsockname()

    def broken(data, datagram=False):
        raise RuntimeError("parser\nexploded")

    monkeypatch.setattr(server.autopilot, "receive_bytes", broken)
    client.sendto(frame(_COMMAND(1, 1, DO_SET_MODE, 0, 1.0, 4.0, 0, 0, 0, 0, 0)), address)
    server._receive()  # what the serve loop calls: it must not raise
    monkeypatch.undo()
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "parser exploded" in err[0] and "still serving" in err[0]
    assert server.failures == 1
    server.failures = 0
    _acks(client, DO_SET_MODE)
    client.sendto(frame(_COMMAND(1, 1, DO_SET_MODE, 0, 1.0, 5.0, 0, 0, 0, 0, 0)), address)
    server._receive()
    assert _acks(client, DO_SET_MODE) == [M.MAV_RESULT_ACCEPTED] and server.autopilot.custom_mode == 5


# ------------------------------------------------------------------------------------------ env actions
def _action_arrays(dtype) -> st.SearchStrategy:
    info = np.finfo(dtype)
    special = [np.nan, np.inf, -np.inf, float(info.max), float(-info.max), 0.0, 1.0, -1.0, 1e30]
    elem = st.one_of(st.sampled_from(special), st.floats(width=info.bits, allow_subnormal=False))
    return st.lists(elem, min_size=3, max_size=3).map(lambda v: _array(v, dtype))


def _array(values: list[float], dtype) -> np.ndarray:
    with np.errstate(over="ignore"):  # a float64 past float16's range becomes inf: one more hostile value
        return np.array(values, dtype=dtype)


ACTIONS = st.one_of(
    _action_arrays(np.float32), _action_arrays(np.float64), _action_arrays(np.float16),
    st.lists(st.one_of(st.floats(), st.integers(-(10**400), 10**400)), min_size=3, max_size=3),  # Python numbers
    st.lists(st.integers(-(2**63), 2**63 - 1), min_size=3, max_size=3).map(lambda v: np.array(v, dtype=np.int64)),
    st.lists(st.floats(), min_size=0, max_size=6).filter(lambda v: len(v) != 3),  # wrong length
    st.sampled_from([None, "abc", [[1.0, 2.0]], {"a": 1}, [None, None, None], ["x", 1, 2]]),
)
_ENVS: dict[tuple[str, str], object] = {}


@pytest.mark.parametrize("task, backend", [("corridor", "kinematic"), ("corridor-random", "kinematic"),
                                           ("corridor", "jsbsim")])
@given(actions=st.lists(ACTIONS, min_size=1, max_size=8))
@example(actions=[[10**400, 0, 0]])  # OverflowError in the env's conversion
@example(actions=[np.array([np.nan, np.inf, -np.inf], dtype=np.float32)])
def test_any_action_steps_to_a_finite_observation_or_is_one_domain_error(task, backend, actions):
    """Out-of-range and non-finite components are clipped into [-1, 1] (NaN to 0) and counted in
    ``info["setpoint_clip_count"]``; something that is not three numbers is one-line DomainError."""
    if backend == "jsbsim":
        pytest.importorskip("jsbsim")
    key = (task, backend)
    if key not in _ENVS:
        _ENVS[key] = DOMAIN.make(task, reward="dense", backend=backend)
    env = _ENVS[key]
    obs, _ = env.reset(seed=0)
    clips = 0
    for action in actions:
        try:
            obs, reward, terminated, truncated, info = env.step(action)
        except DomainError as exc:
            assert "\n" not in str(exc) and "3 numeric components" in str(exc)
            continue
        assert np.all(np.isfinite(obs)) and math.isfinite(reward)
        values = _as_numbers(action)
        if values is not None and not all(-1.0 <= v <= 1.0 for v in values):
            clips += 1
        assert info["setpoint_clip_count"] == clips
        if terminated or truncated:
            obs, _ = env.reset(seed=0)
            clips = 0


def _as_numbers(action) -> list[float] | None:
    try:
        return [float(v) for v in np.asarray(action, dtype=np.float64).reshape(3)]
    except (TypeError, ValueError, OverflowError):
        return None
