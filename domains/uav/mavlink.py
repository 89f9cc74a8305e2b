"""MAVLink for the UAV domain: the setpoint codec and a small in-process autopilot.

* :class:`SetpointCodec` (the policy's side) encodes a velocity setpoint as a MAVLink 2
  ``SET_POSITION_TARGET_LOCAL_NED`` frame with the velocity-only type mask
  (:data:`VELOCITY_TYPE_MASK` = 3527) in ``MAV_FRAME_LOCAL_NED``, with pymavlink.
* :class:`MiniAutopilot` (the vehicle's side) decodes frames with pymavlink and flies a dynamics
  backend: it takes velocity setpoints in GUIDED mode, answers ``COMMAND_LONG`` (arm/disarm,
  takeoff, land, set mode) with ``COMMAND_ACK``, takes ``SET_MODE``, and produces ``HEARTBEAT``,
  ``LOCAL_POSITION_NED`` and ``ATTITUDE`` telemetry. It follows ArduCopter's conventions
  (``MAV_AUTOPILOT_ARDUPILOTMEGA`` heartbeat, custom mode numbers) so that pymavlink's own
  helpers (``set_mode('GUIDED')``, ``arducopter_arm()``, ``motors_armed()``) work against it.

The env runs both ends in-process (bytes in memory, no sockets, deterministic); ``serve.py`` puts
the same autopilot on a UDP link.

Every field the vehicle reads is read as ArduCopter's GCS_MAVLink handlers read it (docs/reliability.md
has the table): enumerations and flags only at their exact values (arm on param1 = 1, disarm on 0, in
flight only with param2 = 21196; a mode as whole numbers with the custom-mode flag), numbers only when
finite and in range, each refusal answered with the MAV_RESULT ArduPilot gives. A message addressed to
another system, or of a type it does not handle, is ignored. No message raises: a handler failure is
logged (one line) and a command answered MAV_RESULT_FAILED.

Frames: MAVLink LOCAL_NED has x north, y east, z down; the course frame (``course.py``) is
(x north, y east, h up), so ``z = -h`` and ``vz = -vh``.
"""

from __future__ import annotations

import logging
import math
import os
import struct
from dataclasses import dataclass

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402
from pymavlink.generator import mavcrc  # noqa: E402

MAVLink = mavlink2.MAVLink

try:  # what pymavlink itself uses when available
    from fastcrc import crc16 as _fastcrc16

    def _crc16(data: bytes, extra: int) -> int:
        return _fastcrc16.mcrf4xx(bytes((extra,)), _fastcrc16.mcrf4xx(data, 0xFFFF))
except ImportError:  # pragma: no cover - pymavlink's pure-Python fallback
    def _crc16(data: bytes, extra: int) -> int:
        crc = mavcrc.x25crc(data)
        crc.accumulate(bytes((extra,)))
        return crc.crc

_SP = mavlink2.MAVLink_set_position_target_local_ned_message
_SP_ID = _SP.id
_SP_CRC_EXTRA = _SP.crc_extra
_SP_SIZE = _SP.unpacker.size
_SP_UNPACK = struct.Struct(_SP.unpacker.format).unpack

# type_mask bits that mark fields as ignored (pymavlink constants)
_IGNORE_POS = (mavlink2.POSITION_TARGET_TYPEMASK_X_IGNORE | mavlink2.POSITION_TARGET_TYPEMASK_Y_IGNORE
               | mavlink2.POSITION_TARGET_TYPEMASK_Z_IGNORE)
_IGNORE_VEL = (mavlink2.POSITION_TARGET_TYPEMASK_VX_IGNORE | mavlink2.POSITION_TARGET_TYPEMASK_VY_IGNORE
               | mavlink2.POSITION_TARGET_TYPEMASK_VZ_IGNORE)
_IGNORE_ACC = (mavlink2.POSITION_TARGET_TYPEMASK_AX_IGNORE | mavlink2.POSITION_TARGET_TYPEMASK_AY_IGNORE
               | mavlink2.POSITION_TARGET_TYPEMASK_AZ_IGNORE)
_IGNORE_YAW = mavlink2.POSITION_TARGET_TYPEMASK_YAW_IGNORE | mavlink2.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
VELOCITY_TYPE_MASK = _IGNORE_POS | _IGNORE_ACC | _IGNORE_YAW
"""Velocity-only ``type_mask``: position, acceleration, yaw and yaw rate ignored (= 3527)."""

# ArduCopter custom modes (a subset) and the heartbeat identity
COPTER_MODES = {"STABILIZE": 0, "ALT_HOLD": 2, "GUIDED": 4, "LOITER": 5, "RTL": 6, "LAND": 9, "BRAKE": 17}
MODE_NAMES = {v: k for k, v in COPTER_MODES.items()}
GUIDED = COPTER_MODES["GUIDED"]
LAND = COPTER_MODES["LAND"]

GROUND_ALTITUDE = 0.05
"""Altitude (m) at or below which the vehicle is on the ground (touching it)."""
AIRBORNE_ALTITUDE = 0.3
"""Altitude (m) above which a vehicle that took off counts as flying (its next ground contact
ends the flight: a landing in LAND mode, else a crash into the floor)."""

_LOCAL_FRAMES = (mavlink2.MAV_FRAME_LOCAL_NED, mavlink2.MAV_FRAME_LOCAL_OFFSET_NED)
_BODY_FRAMES = (mavlink2.MAV_FRAME_BODY_NED, mavlink2.MAV_FRAME_BODY_OFFSET_NED)
_FORCE_SET = mavlink2.POSITION_TARGET_TYPEMASK_FORCE_SET
_HANDLED = frozenset({"SET_POSITION_TARGET_LOCAL_NED", "COMMAND_LONG", "SET_MODE"})
_SENT_MESSAGES = frozenset({mavlink2.MAVLINK_MSG_ID_HEARTBEAT, mavlink2.MAVLINK_MSG_ID_ATTITUDE,
                            mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE})
"""What the vehicle sends, hence what MAV_CMD_REQUEST_MESSAGE may ask for."""

FORCE_ARM_DISARM = 21196.0
"""ArduPilot's (and MAVLink's) force value of MAV_CMD_COMPONENT_ARM_DISARM's param2: disarm in flight."""
SANE_VELOCITY = 1000.0
"""m/s: a velocity setpoint component above this (or NaN) is refused, as ArduCopter refuses it."""
_FLT_EPSILON = 2.0**-23  # float32's epsilon: the tolerance of ArduPilot's is_equal / is_zero on a float parameter
_log = logging.getLogger(__name__)


def _is_equal(value: float, target: float) -> bool:
    """ArduPilot's ``is_equal`` on a float parameter (NaN equals nothing)."""
    return abs(value - target) < _FLT_EPSILON


def _whole(value: float, high: int, low: int = 0) -> int | None:
    """``value`` as an integer if it is a finite whole number in [low, high], else None: an enumeration
    or id sent in a float parameter is taken only at an exact value."""
    if not (math.isfinite(value) and value == int(value) and low <= value <= high):
        return None
    return int(value)


class _Sink:
    """A file-like that keeps the last frame written (pymavlink ``send`` target)."""

    __slots__ = ("data",)

    def __init__(self) -> None:
        self.data = b""

    def write(self, data: bytes) -> None:
        self.data = bytes(data)


class SetpointCodec:
    """The policy side of the command link: velocity setpoints in, MAVLink 2 frames out.

    ``fast=True`` (the default) frames the payload itself with pymavlink's generated layout
    (struct format, message id, CRC_EXTRA) and pymavlink's CRC: the bytes are identical to
    ``MAVLink_set_position_target_local_ned_message(...).pack(mav)`` (the tests check it), at a
    third of the cost. ``fast=False`` calls pymavlink's ``pack``. Sequence numbers count up as
    pymavlink's ``send`` does.
    """

    def __init__(self, target_system: int = 1, target_component: int = 1, source_system: int = 255,
                 source_component: int = 190, fast: bool = True) -> None:
        self.mav = MAVLink(None, srcSystem=source_system, srcComponent=source_component)
        self.target_system = target_system
        self.target_component = target_component
        self.fast = fast
        self._pack_payload = _SP.unpacker.pack
        self._head = struct.Struct("<BBBBBBBHB")

    def encode_velocity(self, vn: float, ve: float, vd: float, time_boot_ms: int = 0) -> bytes:
        """A ``SET_POSITION_TARGET_LOCAL_NED`` frame: velocity (m/s, NED), velocity-only mask."""
        mav = self.mav
        if not self.fast:
            msg = _SP(int(time_boot_ms) & 0xFFFFFFFF, self.target_system, self.target_component,
                      mavlink2.MAV_FRAME_LOCAL_NED, VELOCITY_TYPE_MASK, 0.0, 0.0, 0.0, vn, ve, vd,
                      0.0, 0.0, 0.0, 0.0, 0.0)
            frame = msg.pack(mav)
        else:
            payload = self._pack_payload(int(time_boot_ms) & 0xFFFFFFFF, 0.0, 0.0, 0.0, vn, ve, vd,
                                         0.0, 0.0, 0.0, 0.0, 0.0, VELOCITY_TYPE_MASK, self.target_system,
                                         self.target_component, mavlink2.MAV_FRAME_LOCAL_NED)
            plen = len(payload)
            while plen > 1 and payload[plen - 1] == 0:
                plen -= 1
            body = self._head.pack(253, plen, 0, 0, mav.seq, mav.srcSystem, mav.srcComponent,
                                   _SP_ID & 0xFFFF, _SP_ID >> 16)[1:] + payload[:plen]
            crc = _crc16(body, _SP_CRC_EXTRA)
            frame = b"\xfd" + body + bytes((crc & 0xFF, crc >> 8))
        mav.seq = (mav.seq + 1) % 256
        return frame

    def encode_command(self, command: int, *params: float, confirmation: int = 0) -> bytes:
        """A ``COMMAND_LONG`` frame (up to 7 params)."""
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        msg = mavlink2.MAVLink_command_long_message(self.target_system, self.target_component, command,
                                                    confirmation, *p)
        frame = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return frame


@dataclass
class Telemetry:
    """The vehicle state as telemetry reports it, in the course frame (x north, y east, h up)."""

    x: float
    """North (m)."""
    y: float
    """East (m), forward along the corridor."""
    h: float
    """Altitude above the floor (m)."""
    vx: float
    """North velocity (m/s)."""
    vy: float
    """East velocity (m/s)."""
    vh: float
    """Upward velocity (m/s)."""
    roll: float
    """Roll (rad)."""
    pitch: float
    """Pitch (rad)."""
    yaw: float
    """Yaw (rad, 0 north, pi/2 east)."""

    @classmethod
    def from_messages(cls, local_position, attitude) -> Telemetry:
        """Build from pymavlink LOCAL_POSITION_NED and ATTITUDE message objects."""
        return cls(local_position.x, local_position.y, -local_position.z, local_position.vx,
                   local_position.vy, -local_position.vz, attitude.roll, attitude.pitch, attitude.yaw)


class MiniAutopilot:
    """A small GUIDED-mode autopilot over a dynamics backend (see the module docstring).

    ``limits`` are ``(vn_max, ve_min, ve_max, vd_max)``: setpoints outside are clamped (counted in
    ``clamped``); a MAVLink setpoint the vehicle does not fly stops it (counted in ``rejected``; see
    :meth:`apply_setpoint_message`). ``setpoint_timeout`` (s) makes the vehicle hold still when
    setpoints stop arriving (None: keep the last one). ``failures`` counts handler failures.

    Ground states (the served vehicle starts landed; the env starts flying): ``landed`` (on the
    ground, motors stopped, setpoints ignored) ends with MAV_CMD_NAV_TAKEOFF or a climbing
    setpoint while armed in GUIDED; ``airborne`` becomes true once above
    :data:`AIRBORNE_ALTITUDE`. A touchdown in LAND mode, or a disarmed vehicle that reaches the
    ground, is ``landed`` again (LAND also disarms). Disarming stops the motors; in the air only a
    forced disarm does, and the vehicle falls. ``events`` collects STATUSTEXT lines
    ``(severity, text)`` for a real link.
    """

    def __init__(self, backend, limits: tuple[float, float, float, float] = (1.5, -1.0, 2.0, 1.5),
                 system_id: int = 1, component_id: int = 1, setpoint_timeout: float | None = None,
                 takeoff_speed: float = 1.0) -> None:
        self.backend = backend
        self.limits = limits
        self.system_id = system_id
        self.component_id = component_id
        self.setpoint_timeout = setpoint_timeout
        self.takeoff_speed = takeoff_speed
        self.mav = MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.mav.robust_parsing = True
        self._lp = mavlink2.MAVLink_local_position_ned_message
        self._att = mavlink2.MAVLink_attitude_message
        self.armed = False
        self.custom_mode = COPTER_MODES["STABILIZE"]
        self.setpoint = (0.0, 0.0, 0.0)
        self.setpoint_time = 0.0
        self.takeoff_altitude: float | None = None
        self.clamped = 0
        self.rejected = 0
        self.received = 0
        self.failures = 0
        self._requested: list = []
        self.time = 0.0
        self.landed = False
        self.airborne = True
        self.events: list[tuple[int, str]] = []

    # ------------------------------------------------------------------ state
    def reset(self, armed: bool = True, mode: str = "GUIDED", landed: bool = False) -> None:
        """Clear setpoints and counters; ``armed`` in ``mode``, flying (the env) or ``landed``."""
        self.armed = armed
        self.custom_mode = COPTER_MODES[mode]
        self.setpoint = (0.0, 0.0, 0.0)
        self.setpoint_time = 0.0
        self.takeoff_altitude = None
        self.clamped = self.rejected = self.received = 0
        self.time = 0.0
        self.landed = landed
        self.airborne = not landed
        self.events = []

    def _lift_off(self) -> None:
        """Leave the landed state (a take-off begins); airborne once above AIRBORNE_ALTITUDE."""
        if self.landed:
            self.landed = False
            self.airborne = False

    @property
    def mode_name(self) -> str:
        return MODE_NAMES.get(self.custom_mode, str(self.custom_mode))

    # ------------------------------------------------------------------ input
    def decode_frame(self, frame: bytes):
        """Decode one complete frame with pymavlink (raises on a bad CRC or length)."""
        return self.mav.decode(bytearray(frame))

    def take_setpoint_frame(self, frame: bytes) -> bool:
        """Fast path of the in-process link: one complete MAVLink 2 SET_POSITION_TARGET_LOCAL_NED
        frame, checked (length, message id, CRC with its CRC_EXTRA) and unpacked with the layout
        pymavlink generated. Only the common case (addressed here, the velocity-only mask in
        LOCAL_NED, GUIDED) is taken here; anything else goes through :meth:`handle`. True if taken."""
        n = len(frame)
        if n < 12 or frame[0] != 0xFD or frame[2] != 0 or n != 12 + frame[1] or \
                (frame[7] | frame[8] << 8 | frame[9] << 16) != _SP_ID:
            msg = self.decode_frame(frame)
            if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                return self._for_me(msg) and self.apply_setpoint_message(msg)
            self.handle(msg)
            return False
        end = 10 + frame[1]
        if _crc16(frame[1:end], _SP_CRC_EXTRA) != (frame[end] | frame[end + 1] << 8):
            self.rejected += 1
            return False
        payload = frame[10:end]
        if len(payload) < _SP_SIZE:  # MAVLink 2 trims trailing zero bytes
            payload = payload + bytes(_SP_SIZE - len(payload))
        f = _SP_UNPACK(payload)
        # wire order: time, x, y, z, vx, vy, vz, afx, afy, afz, yaw, yaw_rate, mask, sys, comp, frame
        if f[12] != VELOCITY_TYPE_MASK or f[15] != mavlink2.MAV_FRAME_LOCAL_NED or self.custom_mode != GUIDED:
            msg = self.decode_frame(frame)
            return self._for_me(msg) and self.apply_setpoint_message(msg)
        if f[13] not in (0, self.system_id):
            return False
        vn, ve, vd = f[4], f[5], f[6]
        if not (abs(vn) <= SANE_VELOCITY and abs(ve) <= SANE_VELOCITY and abs(vd) <= SANE_VELOCITY):
            return self._hold()  # NaN fails the comparison too
        return self.set_velocity(vn, ve, vd)

    def receive_bytes(self, data: bytes, datagram: bool = False) -> list:
        """Feed raw bytes; handle every message; return the replies to send.

        Garbage and foreign messages are skipped: the parser resyncs on the next start byte.
        ``datagram=True`` treats ``data`` as one UDP datagram: the parser's buffer is cleared
        first, so a truncated or garbage datagram cannot swallow the next real message.
        """
        replies = []
        if datagram:
            self._reset_parser()
        try:
            messages = self.mav.parse_buffer(data) or []
        except Exception:  # pymavlink raises on some corrupt frames even when robust
            self._reset_parser()
            messages = []
        for msg in messages:
            if msg.get_type() == "BAD_DATA":
                continue
            reply = self.handle(msg)
            if reply is not None:
                replies.append(reply)
            replies += self._requested
            self._requested = []
        return replies

    def _reset_parser(self) -> None:
        mav = self.mav
        mav.buf = bytearray()
        mav.buf_index = 0
        mav.expected_length = mavlink2.HEADER_LEN_V1 + 2
        mav.have_prefix_error = False

    def _for_me(self, msg) -> bool:
        """Addressed to this vehicle or to every system (ArduPilot's routing: the target component is
        not checked when no other component is known)."""
        target = getattr(msg, "target_system", 0)
        return target in (0, self.system_id)

    def handle(self, msg):
        """Act on one decoded message; return a reply (COMMAND_ACK) or None.

        Never raises: a handler that fails is logged (one line), counted in ``failures``, and a
        command is answered MAV_RESULT_FAILED.
        """
        kind = msg.get_type()
        try:
            if kind not in _HANDLED or not self._for_me(msg):
                return None
            if kind == "SET_POSITION_TARGET_LOCAL_NED":
                self.apply_setpoint_message(msg)
                return None
            if kind == "COMMAND_LONG":
                return self._ack(msg, msg.command, self._command(msg))
            # SET_MODE: ArduPilot answers it with a COMMAND_ACK whose command is the message id (11)
            return self._ack(msg, mavlink2.MAVLINK_MSG_ID_SET_MODE, self._set_mode(msg.base_mode, msg.custom_mode))
        except Exception as exc:
            self.failures += 1
            text = f"{type(exc).__name__}: {exc}".replace("\n", " ")
            _log.error("uav vehicle: the %s handler failed (%s); answered MAV_RESULT_FAILED, still serving", kind, text)
            if kind == "COMMAND_LONG":
                return self._ack(msg, msg.command, mavlink2.MAV_RESULT_FAILED)
            if kind == "SET_MODE":
                return self._ack(msg, mavlink2.MAVLINK_MSG_ID_SET_MODE, mavlink2.MAV_RESULT_FAILED)
            return None

    @staticmethod
    def _ack(msg, command: int, result: int):
        return mavlink2.MAVLink_command_ack_message(command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())

    def apply_setpoint_message(self, msg) -> bool:
        """Take a SET_POSITION_TARGET_LOCAL_NED as ArduCopter's GUIDED does; True if it flies it.

        Outside GUIDED it is ignored. In GUIDED, a velocity target (any position-ignore bit set, no
        velocity-ignore bit) in a local or body frame, each component finite and at most
        :data:`SANE_VELOCITY`, is flown (clamped to the limits); anything else stops the vehicle
        (ArduCopter's answer to an invalid target: a frame it does not take, force with an
        acceleration, a non-finite or absurd velocity). Position and acceleration targets, which
        ArduCopter flies, stop this velocity-only vehicle too. Yaw fields are not read.
        """
        if self.custom_mode != GUIDED:
            return False
        mask, frame = msg.type_mask, msg.coordinate_frame
        if frame not in _LOCAL_FRAMES + _BODY_FRAMES or (mask & _FORCE_SET and not mask & _IGNORE_ACC):
            return self._hold()
        if not mask & _IGNORE_POS or mask & _IGNORE_VEL:  # a position, acceleration or empty target
            return self._hold()
        vn, ve, vd = msg.vx, msg.vy, msg.vz
        if not (abs(vn) <= SANE_VELOCITY and abs(ve) <= SANE_VELOCITY and abs(vd) <= SANE_VELOCITY):
            return self._hold()  # NaN fails the comparison too
        if frame in _BODY_FRAMES:  # body axes: rotate by yaw
            yaw = self.backend.yaw
            c, s = math.cos(yaw), math.sin(yaw)
            vn, ve = c * vn - s * ve, s * vn + c * ve
        return self.set_velocity(vn, ve, vd)

    def _hold(self) -> bool:
        """Refuse a setpoint and stop: hold with zero velocity (counted in ``rejected``)."""
        self.rejected += 1
        self.setpoint = (0.0, 0.0, 0.0)
        self.setpoint_time = self.time
        self.takeoff_altitude = None
        return False

    def set_velocity(self, vn: float, ve: float, vd: float) -> bool:
        """Take a velocity setpoint (m/s, NED), clamped to the limits; NaN is rejected."""
        if not (math.isfinite(vn) and math.isfinite(ve) and math.isfinite(vd)):
            self.rejected += 1
            return False
        vn_max, ve_min, ve_max, vd_max = self.limits
        c_vn = min(max(vn, -vn_max), vn_max)
        c_ve = min(max(ve, ve_min), ve_max)
        c_vd = min(max(vd, -vd_max), vd_max)
        if c_vn != vn or c_ve != ve or c_vd != vd:
            self.clamped += 1
        self.setpoint = (c_vn, c_ve, c_vd)
        self.setpoint_time = self.time
        self.received += 1
        self.takeoff_altitude = None
        if self.landed and c_vd < 0 and self.armed and self.custom_mode == GUIDED:
            self._lift_off()  # a climbing setpoint takes off, as ArduCopter's GUIDED does
        return True

    def _command(self, msg) -> int:
        """A COMMAND_LONG's MAV_RESULT, each parameter read as ArduPilot reads it (see the module docstring)."""
        cmd = msg.command
        if cmd == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm_disarm(msg.param1, msg.param2)
        if cmd == mavlink2.MAV_CMD_NAV_TAKEOFF:
            return self._takeoff(msg.param7)
        if cmd == mavlink2.MAV_CMD_NAV_LAND:
            self._set_custom_mode(LAND)
            if self.landed:
                self.armed = False  # already down: LAND disarms at once
            return mavlink2.MAV_RESULT_ACCEPTED
        if cmd == mavlink2.MAV_CMD_DO_SET_MODE:
            base, custom = _whole(msg.param1, 0xFF), _whole(msg.param2, 0xFFFFFFFF)
            if base is None or custom is None:
                return mavlink2.MAV_RESULT_DENIED
            return self._set_mode(base, custom)
        if cmd == mavlink2.MAV_CMD_REQUEST_MESSAGE:
            message_id = _whole(msg.param1, 0xFFFFFFFF)
            if message_id is None:
                return mavlink2.MAV_RESULT_DENIED
            if message_id not in _SENT_MESSAGES:
                return mavlink2.MAV_RESULT_FAILED
            self._requested.append(self._message(message_id))
            return mavlink2.MAV_RESULT_ACCEPTED
        if cmd == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL:
            message_id, interval = _whole(msg.param1, 0xFFFFFFFF), _whole(msg.param2, 2**31 - 1, -(2**31))
            if message_id is None or interval is None:
                return mavlink2.MAV_RESULT_DENIED
            # the rates are fixed (--telemetry-hz): only "the default rate" (0) of a sent message holds
            ok = message_id in _SENT_MESSAGES and interval == 0
            return mavlink2.MAV_RESULT_ACCEPTED if ok else mavlink2.MAV_RESULT_FAILED
        return mavlink2.MAV_RESULT_UNSUPPORTED

    def _arm_disarm(self, param1: float, param2: float) -> int:
        """Arm on param1 = 1, disarm on param1 = 0 (ArduPilot's is_equal / is_zero); a disarm in flight
        only with param2 = :data:`FORCE_ARM_DISARM`; any other param1 is MAV_RESULT_UNSUPPORTED. No
        pre-arm checks are modelled, so param2's force values change nothing when arming."""
        if _is_equal(param1, 1.0):
            self.armed = True
            return mavlink2.MAV_RESULT_ACCEPTED
        if not _is_equal(param1, 0.0):
            return mavlink2.MAV_RESULT_UNSUPPORTED
        if not self.armed:
            return mavlink2.MAV_RESULT_ACCEPTED
        if not self.landed and not _is_equal(param2, FORCE_ARM_DISARM):
            return mavlink2.MAV_RESULT_FAILED  # ArduCopter refuses a GCS disarm while flying
        if self.backend.altitude > GROUND_ALTITUDE:
            self.events.append((mavlink2.MAV_SEVERITY_WARNING, "disarmed in flight: motors stopped"))
        self.armed = False
        self.setpoint = (0.0, 0.0, 0.0)
        self.takeoff_altitude = None
        if self.backend.altitude <= GROUND_ALTITUDE:
            self.landed = True
        return mavlink2.MAV_RESULT_ACCEPTED

    def _takeoff(self, altitude: float) -> int:
        """MAV_CMD_NAV_TAKEOFF to ``altitude`` m (param7): armed, on the ground, in GUIDED, above the
        vehicle (else MAV_RESULT_FAILED, as ArduCopter's user take-off); a non-finite altitude is
        MAV_RESULT_DENIED."""
        if not math.isfinite(altitude):
            return mavlink2.MAV_RESULT_DENIED
        if not self.armed or not self.landed or self.custom_mode != GUIDED or altitude <= self.backend.altitude:
            return mavlink2.MAV_RESULT_FAILED
        self.takeoff_altitude = float(altitude)
        self._lift_off()
        return mavlink2.MAV_RESULT_ACCEPTED

    def _set_mode(self, base_mode: int, custom_mode: int) -> int:
        """DO_SET_MODE and SET_MODE (ArduPilot's common handling): with the custom-mode flag in
        ``base_mode``, a mode this vehicle has (else MAV_RESULT_FAILED); the safety-switch form
        (base mode 128: custom 0 is safety off, accepted; 1 would turn on a switch this vehicle does
        not have, failed); anything else MAV_RESULT_DENIED."""
        if base_mode & mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            if custom_mode not in MODE_NAMES:
                return mavlink2.MAV_RESULT_FAILED
            self._set_custom_mode(custom_mode)
            return mavlink2.MAV_RESULT_ACCEPTED
        if base_mode == mavlink2.MAV_MODE_FLAG_DECODE_POSITION_SAFETY:
            return {0: mavlink2.MAV_RESULT_ACCEPTED, 1: mavlink2.MAV_RESULT_FAILED}.get(
                custom_mode, mavlink2.MAV_RESULT_DENIED)
        return mavlink2.MAV_RESULT_DENIED

    def _set_custom_mode(self, mode: int) -> None:
        if mode == GUIDED and self.custom_mode != GUIDED:  # entering GUIDED: hold until a setpoint comes
            self.setpoint = (0.0, 0.0, 0.0)
            self.setpoint_time = self.time
            self.takeoff_altitude = None
        self.custom_mode = mode

    def _message(self, message_id: int):
        """The message ``message_id`` (one of :data:`_SENT_MESSAGES`) for the current state."""
        if message_id == mavlink2.MAVLINK_MSG_ID_HEARTBEAT:
            return self.heartbeat()
        if message_id == mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return self.extended_sys_state()
        lp, att = self.telemetry_messages()
        return lp if message_id == mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED else att

    # ------------------------------------------------------------------ flight
    def command_velocity(self) -> tuple[float, float, float]:
        """The NED velocity the backend is told to fly now (mode logic applied)."""
        if not self.armed or self.landed:
            return (0.0, 0.0, 0.0)
        if self.custom_mode == LAND:
            return (0.0, 0.0, 0.5)
        if self.custom_mode != GUIDED:
            return (0.0, 0.0, 0.0)
        if self.takeoff_altitude is not None:
            err = self.takeoff_altitude - self.backend.altitude
            vd = -max(-self.takeoff_speed, min(self.takeoff_speed, 1.5 * err))
            return (0.0, 0.0, vd)
        if self.setpoint_timeout is not None and self.time - self.setpoint_time > self.setpoint_timeout:
            return (0.0, 0.0, 0.0)
        return self.setpoint

    def advance(self, duration: float, samples: int = 1):
        """Fly ``duration`` seconds; return ``samples`` positions (x, y, h) evenly spaced in time."""
        backend = self.backend
        motors = self.armed and not self.landed
        if backend.motors != motors:
            backend.set_motors(motors)
        vn, ve, vd = self.command_velocity()
        backend.set_velocity(vn, ve, vd)
        out = backend.advance(duration, samples)
        self.time += duration
        if not self.landed:
            h = backend.altitude
            if h > AIRBORNE_ALTITUDE:
                self.airborne = True
            elif h <= GROUND_ALTITUDE:
                if self.custom_mode == LAND and (self.armed or self.airborne):
                    if self.armed:
                        self.events.append((mavlink2.MAV_SEVERITY_INFO, "landed"))
                    self.armed = False
                    self.landed = True
                elif not self.armed and not self.airborne:
                    self.landed = True  # disarmed at the ground
        return out

    @property
    def landed_state(self) -> int:
        """MAV_LANDED_STATE: on the ground, taking off, landing, or in the air."""
        if self.landed:
            return mavlink2.MAV_LANDED_STATE_ON_GROUND
        if self.custom_mode == LAND and self.armed:
            return mavlink2.MAV_LANDED_STATE_LANDING
        if not self.airborne:
            return mavlink2.MAV_LANDED_STATE_TAKEOFF
        return mavlink2.MAV_LANDED_STATE_IN_AIR

    def extended_sys_state(self):
        """The EXTENDED_SYS_STATE message object (its ``landed_state``)."""
        return mavlink2.MAVLink_extended_sys_state_message(mavlink2.MAV_VTOL_STATE_MC, self.landed_state)

    # ------------------------------------------------------------------ telemetry
    def heartbeat(self):
        base = mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink2.MAV_MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            base |= mavlink2.MAV_MODE_FLAG_SAFETY_ARMED
        state = mavlink2.MAV_STATE_ACTIVE if self.armed else mavlink2.MAV_STATE_STANDBY
        return mavlink2.MAVLink_heartbeat_message(mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                  base, self.custom_mode, state, 3)

    def telemetry_messages(self):
        """(LOCAL_POSITION_NED, ATTITUDE) message objects for the current state."""
        b = self.backend
        ms = int(self.time * 1000) & 0xFFFFFFFF
        x, y, h = b.position
        vx, vy, vh = b.velocity
        roll, pitch, yaw = b.attitude
        p, q, r = b.rates
        return (self._lp(ms, x, y, -h, vx, vy, -vh), self._att(ms, roll, pitch, yaw, p, q, r))

    def local_position(self):
        """The LOCAL_POSITION_NED message object for the current state."""
        x, y, h = self.backend.position
        vx, vy, vh = self.backend.velocity
        return self._lp(int(self.time * 1000) & 0xFFFFFFFF, x, y, -h, vx, vy, -vh)

    def telemetry(self) -> Telemetry:
        """The state as telemetry reports it (course frame)."""
        return Telemetry.from_messages(*self.telemetry_messages())

    def pack(self, msg) -> bytes:
        """Encode a message from this vehicle (for a real link)."""
        return msg.pack(self.mav)
