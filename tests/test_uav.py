"""UAV domain: geometry, rewards, end conditions, MAVLink, backends, served vehicle, conformance."""

from __future__ import annotations

import math
import os
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("pymavlink")

from conftest import free_port  # noqa: E402

from domains.base import DomainError  # noqa: E402
from domains.uav import DOMAIN  # noqa: E402
from domains.uav.config import UAVConfig, make_config  # noqa: E402
from domains.uav.course import (  # noqa: E402
    LAYOUTS,
    bar,
    column,
    curved_wall,
    fixed_course,
    random_course,
    ray_directions,
    window,
)
from domains.uav.env import UAVCorridorEnv  # noqa: E402
from domains.uav.mavlink import VELOCITY_TYPE_MASK, MiniAutopilot, SetpointCodec, mavlink2  # noqa: E402

HOVER = np.array([0.0, -UAVConfig().v_forward_bias / UAVConfig().v_forward_scale, 0.0], dtype=np.float32)  # v_east = 0
FORWARD = np.array([0.0, 1.0, 0.0], dtype=np.float32)
FORWARD_HALF = (0.5 - UAVConfig().v_forward_bias) / UAVConfig().v_forward_scale  # action for 0.5 m/s forward


def kin_env(reward: str = "sparse", **config) -> UAVCorridorEnv:
    config.setdefault("start_jitter", 0.0)
    return UAVCorridorEnv(reward=reward, backend="kinematic", **config)


def teleport(env: UAVCorridorEnv, x: float, y: float, h: float) -> None:
    env.backend.reset((x, y, h))
    env._position = (x, y, h)


# ---------------------------------------------------------------- geometry


def test_column_inside_outside():
    c = column(y=5.0, x=0.5, radius=0.8, height=5.0)
    p = c.parts[0]
    assert p.contains((0.5, 5.0, 2.0))
    assert p.contains((0.5 + 0.7, 5.0, 4.9))
    assert not p.contains((0.5 + 0.9, 5.0, 2.0))
    assert not p.contains((0.5, 5.0 + 0.9, 2.0))
    assert p.contains((0.5, 5.0 + 0.9, 2.0), margin=0.3)  # the drone's sphere reaches it


def test_bar_inside_outside():
    b = bar(y=12.0, h=1.5, radius=0.45, width=8.0, height=5.0).parts[0]
    assert b.contains((0.0, 12.0, 1.5)) and b.contains((3.9, 12.0, 1.5)) and b.contains((-3.9, 12.3, 1.6))
    assert not b.contains((0.0, 12.0, 2.1)) and not b.contains((0.0, 12.0, 0.9))
    assert not b.contains((0.0, 12.6, 1.5))


def test_window_hole_is_free_and_wall_is_solid():
    course = fixed_course(layout="original", curved_gap=1.7)
    w = window(y=22.5, hole_x=-1.8, hole_h=2.5, hole_w=2.6, hole_ht=2.0, width=8.0, height=5.0)
    assert w.kind == "window" and len(w.parts) == 4
    assert course.point_collides((-1.8, 22.5, 2.5), 0.3) is None  # centre of the hole
    assert course.point_collides((-1.8, 22.5, 2.5), 1.05) == "window"  # too big to pass
    for p in [(0.0, 22.5, 2.5), (-1.8, 22.5, 1.2), (-1.8, 22.5, 3.8), (-3.4, 22.5, 2.5), (2.0, 22.45, 1.0)]:
        assert course.point_collides(p) == "window", p
    assert course.point_collides((0.0, 22.5 + 0.2, 1.0)) is None  # just behind the 0.3 m wall


def test_curved_wall_blocks_except_gap():
    cw = curved_wall(y=34.5, width=8.0, height=5.0, gap_side=-1.0)
    course = fixed_course(layout="original", curved_gap=1.7)
    gx = cw.passage[0]
    assert -4.0 < gx < -2.0
    ys = np.linspace(33.0, 40.0, 200)
    # straight down the middle hits it; along the gap it is free
    assert any(course.point_collides((0.0, y, 1.5), 0.3) == "curved_wall" for y in ys)
    assert all(course.point_collides((gx, y, 1.5), 0.3) is None for y in ys)
    mirrored = curved_wall(y=34.5, width=8.0, height=5.0, gap_side=1.0)
    assert mirrored.passage[0] == pytest.approx(-gx)


def test_bounds_and_course_kinds():
    course = fixed_course(layout="original", curved_gap=1.7)
    assert [o.kind for o in course.obstacles] == ["column", "bar", "window", "curved_wall"]
    assert course.gates == (7.0, 17.0, 27.5, 45.0, 57.0)
    assert course.point_collides((0.0, 1.0, 0.1), 0.3) == "floor"
    assert course.point_collides((0.0, 1.0, 4.9), 0.3) == "ceiling"
    assert course.point_collides((3.9, 1.0, 1.5), 0.3) == "wall_left"
    assert course.point_collides((-3.9, 1.0, 1.5), 0.3) == "wall_right"
    assert course.point_collides((0.0, 1.0, 1.5), 0.3) is None
    hit = course.collision([(0.0, 2.0, 1.5), (0.0, 3.0, 1.5), (0.0, 4.5, 1.5), (0.0, 6.0, 1.5)], 0.3)
    assert hit == (2, "column")


def test_random_courses_differ_and_have_all_kinds():
    rng = np.random.default_rng(0)
    orders = set()
    for _ in range(10):
        c = random_course(rng)
        kinds = [o.kind for o in c.obstacles]
        assert sorted(kinds) == ["bar", "column", "curved_wall", "window"]
        orders.add(tuple(kinds))
        for o in c.obstacles:  # the passage of every obstacle is free for the drone
            assert c.point_collides((o.passage[0], o.y_pass, o.passage[1]), 0.3) is None, o.kind
    assert len(orders) > 1


def test_ray_cast_matches_marching():
    course = fixed_course()
    dirs = ray_directions([-60, -20, 0, 30, 60], [-30, 0, 30])
    caster = course.ray_caster(dirs, 10.0)
    rng = np.random.default_rng(3)
    checked = 0
    while checked < 12:
        o = rng.uniform([-3.5, -1.0, 0.3], [3.5, 56.0, 4.7])
        if course.point_collides(o) is not None:
            continue
        ranges = caster.cast(o)
        for d, r in zip(dirs, ranges, strict=True):
            ts = np.arange(0.0, 10.0, 0.01)
            first = next((t for t in ts if course.point_collides(o + t * d) is not None), 10.0)
            assert abs(first - r) <= 0.011, (o, d, first, r)
        checked += 1
    # from the start the middle forward ray sees the window wall's face (y = 4.5 - 0.15)
    mid = caster.cast(np.array([0.0, 0.0, 1.5]))[list(map(tuple, dirs)).index(tuple(ray_directions([0], [0])[0]))]
    assert mid == pytest.approx(4.35, abs=1e-6)


def test_compiled_ray_cast_matches_the_numpy_reference():
    # every layout and a few random courses, from anywhere, inside solids too (negative hits)
    rng = np.random.default_rng(5)
    courses = [fixed_course(layout=name) for name in LAYOUTS] + [random_course(rng) for _ in range(3)]
    dirs = ray_directions([-60, -40, -20, 0, 20, 40, 60], [-30, 0, 30])
    worst = 0.0
    for course in courses:
        caster = course.ray_caster(dirs, 10.0)
        for _ in range(400):
            o = rng.uniform([-4.5, -12.0, -0.5], [4.5, 70.0, 5.5])
            worst = max(worst, float(np.max(np.abs(caster.cast(o) - caster.cast_reference(o)))))
    assert worst < 1e-9
    # the observation's form: clipped at 0, scaled, written into a float32 buffer in place
    caster = fixed_course().ray_caster(dirs, 10.0)
    above_ceiling = (0.0, 2.0, 5.3)  # where a crash can overshoot to: the interior's exit is behind
    raw = caster.cast_reference(above_ceiling)
    assert raw.min() < 0.0
    out = np.full(caster.n_rays + 2, 7.0, dtype=np.float32)
    caster.cast_into(above_ceiling, out, 0.0, 0.1)
    np.testing.assert_allclose(out[:-2], np.maximum(raw, 0.0) * 0.1, atol=1e-6)
    assert (out[-2:] == 7.0).all()


# ---------------------------------------------------------------- rewards and ends


def test_gate_reward_values_sparse_and_dense():
    for reward in ("sparse", "dense"):
        env = kin_env(reward)
        env.reset(seed=0)
        teleport(env, 2.5, 6.8, 1.5)
        _, r, terminated, _, info = env.step(FORWARD)  # ~0.4 m forward from rest: crosses gate 1 (7 m)
        assert info["gates_passed"] == 1 and not terminated
        assert info["sparse_reward"] == pytest.approx(2.4)
        v_fwd = (env._position[1] - 6.8) / 0.5
        assert info["dense_reward"] == pytest.approx(2.4 + 0.1 * v_fwd, abs=1e-6)
        assert r == info[f"{reward}_reward"]
    # each gate pays 2 (1 + k/5)
    assert [round(v, 6) for v in env._gate_rewards] == [2.4, 2.8, 3.2, 3.6, 4.0]


def test_dense_still_penalty_and_forward_shaping():
    env = kin_env("dense")
    env.reset(seed=0)
    _, r, *_ = env.step(HOVER)
    assert r == pytest.approx(-0.05, abs=1e-6)  # nearly still
    env.reset(seed=0)
    _, r, _, _, info = env.step(FORWARD)
    assert info["sparse_reward"] == 0.0
    assert r == pytest.approx(0.1 * env._position[1] / 0.5, abs=1e-6)


def run_until_end(env, action, limit=200):
    for _ in range(limit):
        obs, r, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return r, terminated, truncated, info
    raise AssertionError("episode did not end")


def test_end_crash_into_the_first_obstacle():
    for layout, first in (("window-column", "window"), ("original", "column")):
        env = kin_env(layout=layout)
        env.reset(seed=0)
        r, terminated, truncated, info = run_until_end(env, FORWARD)
        assert terminated and not truncated
        assert info["end_reason"] == f"crash:{first}" and info["is_success"] is False and r == -2.0


def test_end_floor_and_backward():
    env = kin_env()
    env.reset(seed=0)
    r, terminated, _, info = run_until_end(env, np.array([0.0, HOVER[1], 1.0], dtype=np.float32))
    assert terminated and info["end_reason"] == "floor" and r == -2.0
    env.reset(seed=0)
    r, terminated, _, info = run_until_end(env, np.array([0.0, -1.0, 0.0], dtype=np.float32))
    assert terminated and info["end_reason"] == "backward" and r == -2.0


def test_end_final_gate_is_success():
    env = kin_env()
    env.reset(seed=0)
    env._gates = 4
    teleport(env, 0.0, 55.0, 1.5)
    r, terminated, truncated, info = run_until_end(env, FORWARD)
    assert terminated and not truncated
    assert info["is_success"] is True and info["end_reason"] == "goal" and info["gates_passed"] == 5
    assert r == pytest.approx(4.0)


def test_end_time_limit_truncates():
    env = kin_env(max_steps=3)
    env.reset(seed=0)
    for _ in range(2):
        assert not any(env.step(HOVER)[2:4])
    _, _, terminated, truncated, info = env.step(HOVER)
    assert truncated and not terminated and info["end_reason"] == "time_limit" and info["is_success"] is False


def test_nan_and_out_of_range_actions_are_clipped_and_counted():
    env = kin_env()
    obs, _ = env.reset(seed=0)
    obs, _, _, _, info = env.step(np.array([np.nan, 0.0, 0.0], dtype=np.float32))
    assert info["setpoint_clip_count"] == 1 and np.all(np.isfinite(obs))
    obs, _, _, _, info = env.step(np.array([5.0, -7.0, np.inf], dtype=np.float32))
    assert info["setpoint_clip_count"] == 2 and np.all(np.isfinite(obs))
    assert np.all(np.isfinite(env.backend.position))
    obs, _, _, _, info = env.step(HOVER)
    assert info["setpoint_clip_count"] == 2
    with pytest.raises(DomainError):
        env.step(np.zeros(2))


# ---------------------------------------------------------------- bad config


@pytest.mark.parametrize("config", [{"backend": "airsim"}, {"agent_dt": 0.0},
                                    {"max_steps": 0}, {"no_such_field": 1}, {"jsbsim_dt": 0.05},
                                    {"agent_dt": float("nan")}])
def test_bad_config_is_one_line_domain_error(config):
    config = {"backend": "kinematic", **config}
    with pytest.raises(DomainError) as err:
        DOMAIN.make("corridor", reward="sparse", **config)
    assert "\n" not in str(err.value)
    with pytest.raises(DomainError):
        DOMAIN.make("no-such-task")
    from domains.uav.env import make_env

    with pytest.raises(DomainError, match="unknown uav task"):
        make_env(task="maze", backend="kinematic")


# ---------------------------------------------------------------- MAVLink


def test_codec_round_trip_and_velocity_type_mask():
    assert VELOCITY_TYPE_MASK == 3527 == 0b110111000111
    fast, ref = SetpointCodec(), SetpointCodec(fast=False)
    for v in [(1.0, 2.0, 0.5), (0.0, 0.0, 0.0), (-1.5, -1.0, 1.5), (0.1234, -0.5, 1e-3)]:
        a, b = fast.encode_velocity(*v, time_boot_ms=1234), ref.encode_velocity(*v, time_boot_ms=1234)
        assert a == b  # byte-identical to pymavlink's own pack (sequence numbers too)
        msg = mavlink2.MAVLink(None).decode(bytearray(a))
        assert msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED"
        assert msg.type_mask == VELOCITY_TYPE_MASK and msg.coordinate_frame == mavlink2.MAV_FRAME_LOCAL_NED
        assert (msg.vx, msg.vy, msg.vz) == pytest.approx(v, abs=1e-6)
        assert msg.time_boot_ms == 1234
    assert fast.mav.seq == 4

    from domains.uav.backends import KinematicBackend

    ap = MiniAutopilot(KinematicBackend())
    ap.reset()  # armed, flying in GUIDED: setpoints are taken in GUIDED only
    assert ap.take_setpoint_frame(fast.encode_velocity(1.0, 1.5, -0.5)) and ap.setpoint == pytest.approx((1, 1.5, -0.5))
    bad = bytearray(fast.encode_velocity(0.3, 0.3, 0.3))
    bad[-1] ^= 0xFF
    assert not ap.take_setpoint_frame(bytes(bad)) and ap.setpoint == pytest.approx((1, 1.5, -0.5))
    assert ap.take_setpoint_frame(fast.encode_velocity(9.0, 9.0, -9.0)) and ap.clamped == 1
    assert ap.setpoint == pytest.approx((1.5, 2.0, -1.5))
    # a position-only mask is not a velocity command: refused, and the vehicle stops
    pos_only = mavlink2.MAVLink_set_position_target_local_ned_message(
        0, 1, 1, mavlink2.MAV_FRAME_LOCAL_NED, 0b110111111000, 1, 2, 3, 0, 0, 0, 0, 0, 0, 0, 0).pack(fast.mav)
    assert not ap.take_setpoint_frame(pos_only) and ap.rejected == 2 and ap.setpoint == (0.0, 0.0, 0.0)
    # the parser skips garbage and resyncs; a datagram is parsed on its own (a disarm in flight is forced)
    disarm = fast.encode_command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)
    replies = ap.receive_bytes(b"\x00\x01garbage" + disarm)
    assert [r.get_type() for r in replies] == ["COMMAND_ACK"] and not ap.armed
    assert ap.receive_bytes(b"\xfd\x07truncated", datagram=True) == []
    arm = fast.encode_command(mavlink2.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    replies = ap.receive_bytes(arm, datagram=True)
    assert [r.result for r in replies] == [mavlink2.MAV_RESULT_ACCEPTED] and ap.armed


def test_observation_from_telemetry_matches_env():
    from domains.uav.observation import observation_from_telemetry

    env = kin_env()
    env.reset(seed=0)
    obs, *_ = env.step(FORWARD)
    lp = env.autopilot.local_position()
    np.testing.assert_allclose(observation_from_telemetry(env._obs, lp), obs, atol=1e-6)


# ---------------------------------------------------------------- backends


@pytest.mark.parametrize("backend", ["kinematic", "jsbsim"])
def test_backend_tracks_constant_velocity(backend):
    pytest.importorskip("jsbsim") if backend == "jsbsim" else None
    from domains.uav.backends import make_backend

    b = make_backend(backend)
    b.reset((0.0, 0.0, 1.5))
    b.set_velocity(1.0, 1.5, -0.3)  # NED: climbing 0.3 m/s
    b.advance(3.0, 6)
    p0 = b.position
    b.advance(2.0, 4)
    p1 = b.position
    mean_v = [(p1[i] - p0[i]) / 2.0 for i in range(3)]
    assert mean_v == pytest.approx([1.0, 1.5, 0.3], abs=0.08)
    assert b.velocity == pytest.approx((1.0, 1.5, 0.3), abs=0.1)
    roll, pitch, yaw = b.attitude
    assert abs(roll) < 0.1 and abs(pitch) < 0.1 and yaw == pytest.approx(math.pi / 2, abs=0.05)


def test_jsbsim_reset_reproduces_a_fresh_backend():
    """A reset after a flight (engines started once, at construction) flies exactly as a new backend."""
    pytest.importorskip("jsbsim")
    from domains.uav.backends import make_backend

    def flight(b):
        b.reset((0.5, 0.0, 1.8))
        b.set_velocity(0.8, 1.2, -0.4)
        return b.advance(2.0, 4) + [b.velocity]

    used = make_backend("jsbsim")
    used.reset((0.0, 0.0, 1.5))
    used.set_velocity(-1.0, 1.5, 0.5)
    used.advance(3.0, 1)  # a different flight first
    assert flight(used) == flight(make_backend("jsbsim"))


def test_jsbsim_writes_nothing_into_cwd(tmp_path, monkeypatch):
    pytest.importorskip("jsbsim")
    monkeypatch.chdir(tmp_path)
    env = DOMAIN.make("corridor", reward="dense", backend="jsbsim")
    env.reset(seed=0)
    for _ in range(20):
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            env.reset()
    env.close()
    assert os.listdir(tmp_path) == []


def test_import_is_cheap():
    code = "import sys, domains.uav; print('jsbsim' in sys.modules, 'pymavlink' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


# ---------------------------------------------------------------- conformance


@pytest.mark.parametrize("backend", ["kinematic", "jsbsim"])
def test_check_domain(backend):
    if backend == "jsbsim":
        pytest.importorskip("jsbsim")
    from hypo_bench.testing import check_domain

    check_domain(DOMAIN, steps=200, backend=backend)


def test_scripted_pilot_completes_both_backends():
    from domains.uav.pilot import fly

    for backend in ("kinematic", "jsbsim"):
        env = DOMAIN.make("corridor", reward="dense", backend=backend)
        results = fly(env, "scripted", episodes=1)
        assert results[0]["success"] and results[0]["gates"] == 5, (backend, results)


# ---------------------------------------------------------------- rendering


def test_render_and_save_picture(tmp_path):
    from domains.uav.render import save_flight_picture

    env = DOMAIN.make("corridor", reward="dense", backend="kinematic", render_mode="rgb_array")
    from PIL import Image

    red = np.array([220, 30, 30], dtype=np.uint8)  # the path's colour
    env.reset(seed=0)
    frames = []
    for _ in range(5):
        env.step(FORWARD)
        frames.append(env.render())
    frame = frames[-1]
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert frame.shape[0] >= 100 and frame.shape[1] > 2 * frame.shape[0]
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) >= 4  # background, obstacles, path, marks
    path_pixels = [int((f == red).all(axis=2).sum()) for f in frames]
    assert path_pixels[-1] > 0  # the path is drawn
    assert path_pixels == sorted(path_pixels) and path_pixels[-1] > path_pixels[0]  # and grows as the drone flies
    assert not np.array_equal(frames[0], frames[-1])
    out = save_flight_picture(env, str(tmp_path / "flight.png"))

    def reddish(img):  # the path, after the figure's resampling
        img = img.astype(int)
        return int(((img[..., 0] > 170) & (img[..., 1] < 90) & (img[..., 2] < 90)).sum())

    picture = np.asarray(Image.open(out).convert("RGB"))
    assert picture.shape[0] >= 100 and picture.shape[1] >= 100
    assert reddish(picture) > 0  # the flown path is in the picture
    out2 = save_flight_picture({"course": fixed_course(), "path": [(0, 0, 1.5), (1, 5, 2.0)]}, str(tmp_path / "b.png"))
    other = np.asarray(Image.open(out2).convert("RGB"))
    assert reddish(other) > 0
    assert other.shape != picture.shape or not np.array_equal(other, picture)  # a different flight, a different picture


# ---------------------------------------------------------------- served vehicle


def serve(port: int, *args: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "domains.uav.serve", "--listen", f"udpin:127.0.0.1:{port}", *args]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_loopback_pymavlink_client_flies_served_vehicle():
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    port = free_port()
    proc = serve(port, "--backend", "kinematic", "--speedup", "4", "--duration", "9")
    try:
        conn = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255)
        conn.port.sendto(b"\xfd\x09garbage not mavlink", ("127.0.0.1", port))  # ignored, never fatal
        deadline = time.monotonic() + 10
        hb = None
        while hb is None and time.monotonic() < deadline:
            conn.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        assert hb is not None and hb.type == mavutil.mavlink.MAV_TYPE_QUADROTOR

        def command(cmd, *params):
            p = list(params) + [0.0] * (7 - len(params))
            for _ in range(10):
                conn.mav.command_long_send(1, 1, cmd, 0, *p)
                ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
                if ack is not None and ack.command == cmd:
                    return ack.result
            raise AssertionError(f"no ack for {cmd}")

        assert command(mavutil.mavlink.MAV_CMD_DO_SET_MODE, 1, 4) == mavutil.mavlink.MAV_RESULT_ACCEPTED  # GUIDED
        assert command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavutil.mavlink.MAV_RESULT_ACCEPTED
        assert command(31999) == mavutil.mavlink.MAV_RESULT_UNSUPPORTED

        def position():
            msg = conn.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=2)
            while True:  # the newest one: drain what queued up
                newer = conn.recv_match(type="LOCAL_POSITION_NED", blocking=False)
                if newer is None:
                    break
                msg = newer
            assert msg is not None
            return msg

        # telemetry rate: >= 10 Hz (wall clock)
        t0, n = time.monotonic(), 0
        while time.monotonic() - t0 < 1.0:
            if conn.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.2) is not None:
                n += 1
        assert n >= 10
        start = position()
        t0 = time.monotonic()
        # climb and go north-east: 5 sim seconds at speedup 4 (8 s reached the 5 m ceiling: a crash, which
        # puts the vehicle back on its start pad)
        while time.monotonic() - t0 < 1.25:
            conn.mav.set_position_target_local_ned_send(0, 1, 1, mavutil.mavlink.MAV_FRAME_LOCAL_NED,
                                                        VELOCITY_TYPE_MASK, 0, 0, 0, 0.3, 0.3, -0.8, 0, 0, 0, 0, 0)
            time.sleep(0.05)
        end = position()
        assert end.z < start.z - 2.0  # climbed (NED z down)
        assert end.x > start.x + 1.0 and end.y > start.y + 1.0
        conn.close()
    finally:
        proc.wait(timeout=40)
    assert proc.returncode == 0, proc.stderr


def test_link_client_against_served_vehicle_and_no_heartbeat():
    from domains.uav.link import LinkError, MavlinkVehicleClient

    port = free_port()
    proc = serve(port, "--backend", "kinematic", "--speedup", "4", "--duration", "8")
    try:
        with MavlinkVehicleClient(f"udpout:127.0.0.1:{port}", speedup=4.0, timeout=5.0) as v:
            v.wait_heartbeat(10)
            v.set_mode("GUIDED")
            v.arm()
            v.takeoff(1.5)
            obs0 = v.observation()
            for _ in range(4):
                v.send_action([1.0, FORWARD_HALF, 0.0])  # north at 1.5 m/s, 0.5 m/s forward
                obs = v.step_wait(0.5)
            assert obs.shape == obs0.shape and v.position[0] > 1.0 and v.position[1] > 0.5
            assert not v.done
    finally:
        proc.wait(timeout=30)
    assert proc.returncode == 0, proc.stderr
    silent = free_port()
    with MavlinkVehicleClient(f"udpout:127.0.0.1:{silent}", timeout=1.0) as v:
        t0 = time.monotonic()
        with pytest.raises(LinkError, match="no heartbeat"):
            v.wait_heartbeat(1.0)
        assert time.monotonic() - t0 < 3.0


def test_serve_port_taken_and_bad_address_exit_2():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    try:
        proc = serve(port, "--backend", "kinematic", "--duration", "2")
        _, err = proc.communicate(timeout=20)
        assert proc.returncode == 2 and "already in use" in err and len(err.strip().splitlines()) == 1
    finally:
        s.close()
    proc = subprocess.run([sys.executable, "-m", "domains.uav.serve", "--listen", "udpin:8.8.8.8:14550",
                           "--duration", "1"], capture_output=True, text=True, timeout=20)
    assert proc.returncode == 2 and "loopback" in proc.stderr
    proc = subprocess.run([sys.executable, "-m", "domains.uav.serve", "--backend", "airsim", "--duration", "1"],
                          capture_output=True, text=True, timeout=20)
    assert proc.returncode == 2 and "unknown backend" in proc.stderr


def test_layouts_and_their_validation():
    from domains.uav.config import LAYOUTS as CONFIG_LAYOUTS

    assert CONFIG_LAYOUTS == LAYOUTS
    course = fixed_course(layout="window-first")
    assert [o.kind for o in course.obstacles] == ["window", "bar", "curved_wall", "column"]
    assert [o.kind for o in fixed_course().obstacles] == ["window", "column", "bar", "curved_wall"]
    assert make_config().layout == "window-column" and make_config().curved_wall_gap == 2.4
    assert course.point_collides((0.0, 4.5, 1.5), 0.3) == "window"  # straight ahead of the start is the wall
    assert course.point_collides((-1.8, 4.5, 2.5), 0.3) is None  # the hole
    with pytest.raises(DomainError, match="layout"):
        make_config(layout="zigzag")
    with pytest.raises(DomainError, match="curved_wall_gap"):
        make_config(curved_wall_gap=7.5)
    # the gap knob widens the curved wall's opening: a point in the cup's lip is free only at 2.4 m
    lip = (-2.0, 34.5 + 3.5 * math.sin(math.acos((-2.0 - 0.5) / 3.5)), 1.5)
    assert fixed_course(curved_gap=1.7).point_collides(lip, 0.1) == "curved_wall"
    assert fixed_course(curved_gap=2.4).point_collides(lip, 0.1) is None
