"""JSBSim's F450 quadrotor with a velocity -> attitude -> rate cascade (imports jsbsim).

The F450 that ships in the ``jsbsim`` wheel has only a rate loop (``fcs/ScasEngage``; roll,
pitch and yaw rate references ``0.75 * fcs/{aileron,elevator,rudder}-cmd-norm`` rad/s;
collective ``fcs/throttle-cmd-norm``). The velocity and attitude loops are added as a JSBSim
system (XML, below) so that the whole cascade runs inside JSBSim's C++ loop:

* velocity error (NED) -> desired horizontal acceleration (P, clipped) -> pitch/roll reference
  in the heading frame (small-angle, ``theta = -a_fwd/g``, ``phi = a_right/g``);
* attitude error -> rate command (P) -> the F450's own rate PIDs;
* vertical velocity error -> collective (PI around the hover throttle, tilt-compensated);
* heading held at ``ap/psi-cmd-rad`` (east, the corridor's forward axis).

Python only writes the three setpoint properties once per ``advance`` and calls ``run()``; the
hot loop reads three properties per position sample.

Ground: ``reset`` at h <= 0.05 puts the vehicle at rest on its gear (CG ``GEAR_HEIGHT`` above the
ground, motors stopped); altitude 0 is that rest. The wheel's gear contacts (3000 N/m, 100 N/(m/s)
each) are unstable at a 0.01 s step: the damping term alone is 2.1 x the explicit limit, and a
vehicle put on the ground with them bounces, flips and falls through the terrain within a second.
The model's copy uses 1000 N/m and 35 N/(m/s) (stable at dt 0.01 with 25, 35 and 45 N/(m/s),
not with 15; a 2 m drop with the motors stopped lands upright). The env's episodes start in the
air and end at the floor (0.3 m), so the gear can touch only within an episode's last step: the
shipped expert and partial expert re-evaluate to the same digits as with the wheel's gear.
``set_motors(False)`` stops the motors through the F450's external ESC inputs (-1 clips every ESC
to 0) and disengages its rate loop.

Files: the model is assembled at construction in a private temporary folder (a copy of the
wheel's F450 plus the cascade system), loaded, and the folder is deleted at once. JSBSim's
output is pointed at a folder that does not exist and disabled, so nothing is written into the
working directory; the "Failed to tie property" lines printed while loading are swallowed.
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import shutil
import sys
import tempfile

from domains.base import DomainError

FT = 0.3048
_WGS84_A = 6378137.0
_WGS84_E2 = 6.69437999014e-3
_LAT0_DEG = 44.725801  # the F450's own initGrnd.xml
_LON0_DEG = -93.075866
_ELEVATION_M = 285.2111

_CASCADE = """<?xml version="1.0"?>
<system name="hypo-bench velocity cascade">
  <property value="0.0">ap/vn-cmd-mps</property>
  <property value="0.0">ap/ve-cmd-mps</property>
  <property value="0.0">ap/vd-cmd-mps</property>
  <property value="1.5707963268">ap/psi-cmd-rad</property>
  <property value="{hover}">ap/hover-throttle</property>
  <property value="0">ap/an-cmd</property>
  <property value="0">ap/ae-cmd</property>
  <property value="0">ap/theta-cmd-rad</property>
  <property value="0">ap/phi-cmd-rad</property>
  <property value="0">ap/vd-err</property>
  <property value="0">ap/thr-pid</property>
  <channel name="velocity-attitude-rate">
    <fcs_function name="an_cmd">
      <function><product><value>{kv}</value><difference><property>ap/vn-cmd-mps</property>
        <product><property>velocities/v-north-fps</property><value>0.3048</value></product></difference></product></function>
      <clipto><min>-{amax}</min><max>{amax}</max></clipto>
      <output>ap/an-cmd</output>
    </fcs_function>
    <fcs_function name="ae_cmd">
      <function><product><value>{kv}</value><difference><property>ap/ve-cmd-mps</property>
        <product><property>velocities/v-east-fps</property><value>0.3048</value></product></difference></product></function>
      <clipto><min>-{amax}</min><max>{amax}</max></clipto>
      <output>ap/ae-cmd</output>
    </fcs_function>
    <fcs_function name="theta_cmd">
      <function><product><value>-0.101972</value><sum>
        <product><cos><property>attitude/psi-rad</property></cos><property>ap/an-cmd</property></product>
        <product><sin><property>attitude/psi-rad</property></sin><property>ap/ae-cmd</property></product>
      </sum></product></function>
      <output>ap/theta-cmd-rad</output>
    </fcs_function>
    <fcs_function name="phi_cmd">
      <function><product><value>0.101972</value><sum>
        <product><value>-1</value><sin><property>attitude/psi-rad</property></sin><property>ap/an-cmd</property></product>
        <product><cos><property>attitude/psi-rad</property></cos><property>ap/ae-cmd</property></product>
      </sum></product></function>
      <output>ap/phi-cmd-rad</output>
    </fcs_function>
    <fcs_function name="roll_rate_cmd">
      <function><product><value>{ka}</value><difference><property>ap/phi-cmd-rad</property>
        <property>attitude/phi-rad</property></difference></product></function>
      <clipto><min>-1</min><max>1</max></clipto>
      <output>fcs/aileron-cmd-norm</output>
    </fcs_function>
    <fcs_function name="pitch_rate_cmd">
      <function><product><value>{ka}</value><difference><property>ap/theta-cmd-rad</property>
        <property>attitude/theta-rad</property></difference></product></function>
      <clipto><min>-1</min><max>1</max></clipto>
      <output>fcs/elevator-cmd-norm</output>
    </fcs_function>
    <fcs_function name="yaw_rate_cmd">
      <function><product><value>{kpsi}</value><atan2>
        <sin><difference><property>ap/psi-cmd-rad</property><property>attitude/psi-rad</property></difference></sin>
        <cos><difference><property>ap/psi-cmd-rad</property><property>attitude/psi-rad</property></difference></cos>
      </atan2></product></function>
      <clipto><min>-1</min><max>1</max></clipto>
      <output>fcs/rudder-cmd-norm</output>
    </fcs_function>
    <fcs_function name="vd_err">
      <function><difference><product><property>velocities/v-down-fps</property><value>0.3048</value></product>
        <property>ap/vd-cmd-mps</property></difference></function>
      <output>ap/vd-err</output>
    </fcs_function>
    <pid name="thr_pid">
      <input>ap/vd-err</input>
      <kp>{kz}</kp><ki>{kzi}</ki><kd>0</kd>
      <clipto><min>-0.3</min><max>0.3</max></clipto>
      <output>ap/thr-pid</output>
    </pid>
    <fcs_function name="collective">
      <function><quotient><sum><property>ap/hover-throttle</property><property>ap/thr-pid</property></sum>
        <product><cos><property>attitude/phi-rad</property></cos><cos><property>attitude/theta-rad</property></cos></product>
      </quotient></function>
      <clipto><min>0</min><max>1</max></clipto>
      <output>fcs/throttle-cmd-norm</output>
    </fcs_function>
  </channel>
</system>
"""


def _soften_gear(text: str, spring: float, damping: float) -> str:
    """The F450's Gear.xml with every contact's spring (N/m) and damping (N/(m/s)) replaced."""
    text, n_spring = re.subn(r'(<spring_coeff unit="N/M">)[^<]*(</spring_coeff>)', rf"\g<1> {spring:g} \g<2>", text)
    text, n_damping = re.subn(r'(<damping_coeff unit="N/M/SEC">)[^<]*(</damping_coeff>)',
                              rf"\g<1> {damping:g} \g<2>", text)
    if n_spring != 3 or n_damping != 3:  # the wheel's Gear.xml has three contacts
        raise DomainError("JSBSim's F450 Gear.xml is not the expected one (three contacts)")
    return text


@contextlib.contextmanager
def _quiet_stdout():
    """Silence C-level stdout (JSBSim prints while loading)."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


class JSBSimBackend:
    """JSBSim's F450 quadrotor at ``dt`` physics steps with the velocity cascade (see module doc)."""

    name = "jsbsim"
    GEAR_HEIGHT = 0.1524
    """Height (m) of the CG above the ground when resting on the gear (the contacts of Gear.xml)."""
    GROUND_SETTLE = 0.5
    """Seconds simulated after a reset on the ground, motors stopped, so the gear finds its rest."""

    def __init__(self, dt: float = 0.01, hover_throttle: float = 0.412, kv: float = 2.0, amax: float = 3.5,
                 ka: float = 4.0, kpsi: float = 1.0, kz: float = 0.4, kzi: float = 0.4,
                 settle_time: float = 0.6, gear_spring: float = 1000.0, gear_damping: float = 35.0) -> None:
        try:
            import jsbsim
        except ImportError as exc:  # pragma: no cover - depends on the install
            raise DomainError("the jsbsim backend needs the 'jsbsim' package (pip install 'hypo-bench[uav]')") from exc
        if not (0 < dt <= 0.02):
            raise DomainError(f"jsbsim dt must be in (0, 0.02] s, got {dt!r}")
        self.dt = float(dt)
        self.settle_time = float(settle_time)
        root = jsbsim.get_default_root_dir()
        tmp = tempfile.mkdtemp(prefix="hypo_bench_f450_")
        try:
            aircraft = os.path.join(tmp, "aircraft", "F450hb")
            systems = os.path.join(tmp, "systems")
            os.makedirs(aircraft)
            os.makedirs(systems)
            src = os.path.join(root, "aircraft", "F450")
            for fname in os.listdir(src):
                if fname not in ("F450.xml", "Gear.xml"):
                    shutil.copy(os.path.join(src, fname), aircraft)
            with open(os.path.join(src, "Gear.xml")) as fh:
                gear = fh.read()
            with open(os.path.join(aircraft, "Gear.xml"), "w") as fh:
                fh.write(_soften_gear(gear, gear_spring, gear_damping))
            with open(os.path.join(src, "F450.xml")) as fh:
                text = fh.read()
            text = text.replace('name="F450"', 'name="F450hb"').replace(
                '<system file="Effectors.xml"/>', '<system file="hb_cascade"/>\n    <system file="Effectors.xml"/>')
            with open(os.path.join(aircraft, "F450hb.xml"), "w") as fh:
                fh.write(text)
            for fname in ("SensorImu.xml", "SensorBaro.xml", "SensorGps.xml"):
                shutil.copy(os.path.join(root, "systems", fname), systems)
            with open(os.path.join(systems, "hb_cascade.xml"), "w") as fh:
                fh.write(_CASCADE.format(hover=hover_throttle, kv=kv, amax=amax, ka=ka, kpsi=kpsi, kz=kz, kzi=kzi))
            with _quiet_stdout():
                fdm = jsbsim.FGFDMExec(root)
                fdm.set_debug_level(0)
                fdm.set_output_path(os.path.join(tmp, "no-output"))
                fdm.disable_output()
                ok = fdm.load_model_with_paths("F450hb", os.path.join(tmp, "aircraft"), os.path.join(root, "engine"),
                                               systems)
            if not ok:
                raise DomainError("JSBSim could not load its F450 model")
        finally:
            shutil.rmtree(tmp, ignore_errors=True)
        fdm.set_dt(self.dt)
        self.fdm = fdm
        lat0 = math.radians(_LAT0_DEG)
        sin2 = math.sin(lat0) ** 2
        self._m_per_rad_lat = _WGS84_A * (1 - _WGS84_E2) / (1 - _WGS84_E2 * sin2) ** 1.5
        self._m_per_rad_lon = _WGS84_A / math.sqrt(1 - _WGS84_E2 * sin2) * math.cos(lat0)
        self._lat0 = lat0
        self._lon0 = math.radians(_LON0_DEG)
        self._run = fdm.run
        self._get = fdm.__getitem__
        self._set = fdm.__setitem__
        self._offset = (0.0, 0.0, 0.0)
        self._engines_started = False
        self.motors = True
        self.reset((0.0, 0.0, 1.5))

    # ------------------------------------------------------------------ control
    def reset(self, position) -> None:
        """At rest at (x, y, h), armed and hovering (a short settle lets the rotors spin up)."""
        x, y, h = (float(v) for v in position)
        fdm = self.fdm
        if h <= 0.05:  # on the ground: the CG rests GEAR_HEIGHT above it, not at it
            h_ic = self.GEAR_HEIGHT
        else:
            h_ic = h
        # JSBSim converts between these as they are set, so the result can depend on the previous
        # values by rounding; setting them twice makes the initial state a function of (x, y, h) only.
        for _ in range(2):
            fdm["ic/terrain-elevation-ft"] = _ELEVATION_M / FT
            fdm["ic/lat-geod-rad"] = self._lat0
            fdm["ic/long-gc-rad"] = self._lon0
            fdm["ic/h-agl-ft"] = h_ic / FT
        fdm["ic/psi-true-deg"] = 90.0
        for prop in ("ic/u-fps", "ic/v-fps", "ic/w-fps", "ic/p-rad_sec", "ic/q-rad_sec", "ic/r-rad_sec"):
            fdm[prop] = 0.0
        with _quiet_stdout():
            fdm.reset_to_initial_conditions(0)
        if not self._engines_started:
            # Starting every engine costs ~2.5 ms (most of a reset); the motors keep running through
            # reset_to_initial_conditions, so once is enough (tested: same trajectories either way).
            fdm["propulsion/set-running"] = -1
            self._engines_started = True
        self.set_velocity(0.0, 0.0, 0.0)
        if h > 0.05:  # airborne: hovering, the rate loop on (the env's episodes start here)
            self.set_motors(True)
            if self.settle_time > 0:
                for _ in range(round(self.settle_time / self.dt)):
                    self._run()
        else:  # landed: motors stopped, resting on the gear
            self.set_motors(False)
            for _ in range(round(self.GROUND_SETTLE / self.dt)):
                self._run()
        # report positions relative to where the vehicle settled, offset to the requested point
        # (on the ground: altitude 0 at rest on the gear)
        nx, ny, nh = self._raw_position()
        self._offset = (x - nx, y - ny, h - nh if h > 0.05 else -nh)

    def set_motors(self, on: bool) -> None:
        """Run the motors (the cascade flies) or stop them (every ESC at 0, the rate loop off)."""
        on = bool(on)
        ext = 0.0 if on else -1.0  # the F450's external ESC inputs: -1 clips every motor to 0
        for esc in ("FR", "AL", "FL", "AR"):
            self._set(f"fcs/cmd{esc}_ext_nd", ext)
        self._set("fcs/ScasEngage", 1.0 if on else 0.0)
        self.motors = on

    def set_velocity(self, vn: float, ve: float, vd: float) -> None:
        self._set("ap/vn-cmd-mps", vn)
        self._set("ap/ve-cmd-mps", ve)
        self._set("ap/vd-cmd-mps", vd)

    def _raw_position(self) -> tuple[float, float, float]:
        get = self._get
        return ((get("position/lat-geod-rad") - self._lat0) * self._m_per_rad_lat,
                (get("position/long-gc-rad") - self._lon0) * self._m_per_rad_lon,
                get("position/h-agl-ft") * FT)

    def advance(self, duration: float, samples: int = 1) -> list[tuple[float, float, float]]:
        steps = max(1, round(duration / self.dt))
        run, get = self._run, self._get
        ox, oy, oh = self._offset
        lat0, lon0, mlat, mlon = self._lat0, self._lon0, self._m_per_rad_lat, self._m_per_rad_lon
        out = []
        done = 0
        for k in range(1, samples + 1):
            target = (steps * k) // samples
            for _ in range(target - done):
                run()
            done = target
            out.append(((get("position/lat-geod-rad") - lat0) * mlat + ox,
                        (get("position/long-gc-rad") - lon0) * mlon + oy,
                        get("position/h-agl-ft") * FT + oh))
        self._last = out[-1]
        return out

    # ------------------------------------------------------------------ state
    @property
    def position(self) -> tuple[float, float, float]:
        x, y, h = self._raw_position()
        return (x + self._offset[0], y + self._offset[1], h + self._offset[2])

    @property
    def velocity(self) -> tuple[float, float, float]:
        get = self._get
        return (get("velocities/v-north-fps") * FT, get("velocities/v-east-fps") * FT,
                -get("velocities/v-down-fps") * FT)

    @property
    def altitude(self) -> float:
        return self._get("position/h-agl-ft") * FT + self._offset[2]

    @property
    def yaw(self) -> float:
        return self._get("attitude/psi-rad")

    @property
    def attitude(self) -> tuple[float, float, float]:
        get = self._get
        return (get("attitude/phi-rad"), get("attitude/theta-rad"), get("attitude/psi-rad"))

    @property
    def rates(self) -> tuple[float, float, float]:
        get = self._get
        return (get("velocities/p-rad_sec"), get("velocities/q-rad_sec"), get("velocities/r-rad_sec"))

    def close(self) -> None:
        self.fdm = None
