"""Football traces and the fidelity statistics: a synthetic trace with a hand-computed answer, the file
format, the comparison rule, and the recorder on the stand-in."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from domains.base import DomainError
from domains.football import make_env, parallel_env
from domains.football.sim import OBS_ACTIVE, OBS_BALL_OWNER, OBS_GAME_MODE
from domains.football.traces import (
    Recorder,
    Trace,
    agreement,
    compare,
    interval,
    per_episode,
    record_single,
    record_team,
)

ROOT = Path(__file__).resolve().parent.parent
N_LEFT, N_RIGHT, CARRIER = 4, 2, 1


def _obs(left: list[tuple[float, float]], right: list[tuple[float, float]], ball: tuple[float, float, float],
         owner: int, active: int = CARRIER) -> np.ndarray:
    o = np.full(115, -1.0, dtype=np.float32)
    o[0:2 * len(left)] = np.ravel(left)
    o[44:44 + 2 * len(right)] = np.ravel(right)
    o[88:91] = ball
    o[94:] = 0.0
    o[OBS_BALL_OWNER + owner + 1] = 1.0
    o[OBS_ACTIVE + active] = 1.0
    o[OBS_GAME_MODE] = 1.0
    return o


def synthetic() -> Trace:
    """Episode A (11 steps): the carrier passes at step 2, the ball rolls 0.02 x units (1.088 m) a frame
    from frame 3, a teammate owns it from frame 7 (nobody at frame 8), the right team from frame 10.
    Episode B (2 steps): a goal, the carrier on the ball throughout."""
    rec = Recorder(N_LEFT, N_RIGHT)
    for t in range(12):
        mate = (0.7 + 0.001 * t, 0.2 - 0.002 * t)
        left = [(-1.0, 0.0), (0.6, 0.0), mate, (0.7 + 0.001 * t, -0.2)]
        right = [(1.0, 0.0), (0.75 - 0.003 * t, 0.0)]
        if t <= 2:
            ball, owner = (0.6, 0.0, 0.1), 0
        elif t <= 6:
            ball, owner = (0.6 + 0.02 * (t - 2), 0.0, 0.0), -1
        else:
            ball, owner = (*mate, 0.2), 0 if t < 10 else 1
            owner = -1 if t == 8 else owner
        rec.frame(_obs(left, right, ball, owner), CARRIER)
        if t < 11:
            rec.action(11 if t == 2 else 5)
    rec.end(seed=7, goal=False, reason="possession_change")
    for t in range(3):
        rec.frame(_obs([(-1.0, 0.0), (0.9, 0.0), (0.7, 0.2), (0.7, -0.2)], [(1.0, 0.0), (0.75, 0.0)],
                       (0.9, 0.0, 0.0), 0), CARRIER)
        if t < 2:
            rec.action(12)
    rec.end(seed=8, goal=True, reason="goal")
    return rec.trace({"task": "synthetic"})


def test_statistics_of_a_synthetic_trace_are_the_hand_computed_ones() -> None:
    v = per_episode(synthetic(), CARRIER)
    assert v["length"] == [11.0, 2.0]
    assert v["goal"] == [0.0, 1.0]
    assert v["first_loss"] == [10.0]  # episode B never loses the ball
    # pressed at step 2; the ball is 2.176 m from the kicker at frame 4, 1.088 m at frame 3
    assert v["pass_delay"] == [2.0] and v["pass_success"] == [1.0] and v["pass_released"] == [1.0]
    # A: near the ball at frames 0-2 (z 0.1) and 7-11 (z 0.2), nobody owns it at frame 8 of those 8
    assert v["ball_height_near"] == pytest.approx([(3 * 0.1 + 5 * 0.2) / 8, 0.0], abs=1e-6)
    assert v["nobody_owns_near"] == pytest.approx([1 / 8, 0.0])
    # A: owned at frames 0, 1, 2, 7, 9 (with a next frame); nobody's next after 2 (the pass) and 7; B: never
    assert v["owned_to_loose"] == pytest.approx([2 / 5, 0.0])
    # teammates 2 and 3 (not the carrier): x +0.01 each by step 10; |y| -0.02 and 0
    assert v["teammates_dx_10"] == pytest.approx([0.01], abs=1e-6)
    assert v["teammates_dabsy_10"] == pytest.approx([-0.01], abs=1e-6)
    assert v["defenders_dx_10"] == pytest.approx([-0.03], abs=1e-6)
    assert v["keeper_dx_10"] == [0.0]
    assert "teammates_dx_20" not in v  # no episode reaches step 20


def test_a_pass_that_never_leaves_the_foot() -> None:
    rec = Recorder(N_LEFT, N_RIGHT)
    for t in range(6):
        rec.frame(_obs([(-1.0, 0.0), (0.6, 0.0), (0.7, 0.2), (0.7, -0.2)], [(1.0, 0.0), (0.75, 0.0)],
                       (0.6 + 0.001 * t, 0.0, 0.0), 0), CARRIER)
        if t < 5:
            rec.action(11)
    rec.end(seed=0, goal=False, reason="script")
    v = per_episode(rec.trace({}), CARRIER)
    assert v["pass_released"] == [0.0] and "pass_delay" not in v


def test_intervals() -> None:
    r = interval([1.0, 2.0, 3.0])
    assert r["mean"] == 2.0 and r["n"] == 3
    assert r["high"] - 2.0 == pytest.approx(1.96 * 1.0 / np.sqrt(3))
    w = interval([1.0] * 5 + [0.0] * 15, binary=True)  # Wilson, 5 of 20
    assert (w["low"], w["high"]) == pytest.approx((0.1119, 0.4687), abs=1e-4)


def test_agreement_inside_the_interval_or_within_15_percent() -> None:
    real = {"mean": 1.0, "low": 0.99, "high": 1.01}
    assert agreement({"mean": 1.005}, real) == {"inside": True, "agrees": True, "near": True}
    assert agreement({"mean": 1.14}, real) == {"inside": False, "agrees": True, "near": True}
    assert agreement({"mean": 0.84}, real) == {"inside": False, "agrees": False, "near": False}
    assert agreement({"mean": 1.2}, {"mean": 1.0, "low": 0.5, "high": 1.5})["inside"]
    lone = interval([1.0])  # one episode: no interval, the 15% rule alone decides
    assert np.isnan(lone["low"]) and agreement({"mean": 1.1}, lone) == {"inside": False, "agrees": True, "near": True}


def test_near_counts_a_position_change_within_the_floor_and_nothing_else() -> None:
    # catches: the floor applied to every statistic (an episode length 0.004 off a tight interval is not near),
    # or to none
    tight = {"mean": 0.010, "low": 0.009, "high": 0.011}
    assert agreement({"mean": 0.014}, tight, "mates_dx_20") == {"inside": False, "agrees": False, "near": True}
    assert agreement({"mean": 0.014}, tight, "defenders_dabsy_10")["near"]
    assert not agreement({"mean": 0.016}, tight, "mates_dx_20")["near"]
    assert not agreement({"mean": 0.014}, tight, "ball_height")["near"]


def test_compare_a_trace_with_itself() -> None:
    rows = compare(synthetic(), synthetic(), CARRIER)
    assert {r["statistic"] for r in rows} >= {"length", "goal", "pass_delay", "teammates_dx_10"}
    assert all(r["agrees"] for r in rows)


def test_save_load_round_trip_and_refusals(tmp_path: Path) -> None:
    trace = synthetic()
    trace.save(tmp_path / "t.npz")
    back = Trace.load(tmp_path / "t.npz")
    for name in ("left", "right", "ball", "owner", "action", "frame_offsets", "end_reason"):
        np.testing.assert_array_equal(getattr(back, name), getattr(trace, name))
    assert back.meta == {"task": "synthetic"}
    arrays = dict(np.load(tmp_path / "t.npz"))
    np.savez(tmp_path / "short.npz", **{**arrays, "action": arrays["action"][:-1]})
    (tmp_path / "short.json").write_text("{}")
    with pytest.raises(DomainError, match="do not agree"):
        Trace.load(tmp_path / "short.npz")
    np.savez(tmp_path / "obj.npz", **{**arrays, "seed": np.array([object(), object()], dtype=object)})
    (tmp_path / "obj.json").write_text("{}")
    with pytest.raises(DomainError, match="not a football trace"):  # object arrays would need unpickling
        Trace.load(tmp_path / "obj.npz")


def test_head_is_the_first_episodes(tmp_path: Path) -> None:
    full = synthetic()
    first = full.head(1)
    assert first.episodes == 1 and per_episode(first, CARRIER)["length"] == [11.0]
    first.save(tmp_path / "h.npz")
    assert Trace.load(tmp_path / "h.npz").meta["sample_of"] == 2
    assert full.head(9).episodes == 2


def test_recorder_frames_are_the_env_observations() -> None:
    env = make_env(task="3v1")
    obs, _ = env.reset(seed=3)
    trace = record_single(env, lambda o, rng: 5, 1, 3, N_LEFT, N_RIGHT, {})
    np.testing.assert_array_equal(trace.left[0].ravel(), obs[0:8])
    np.testing.assert_array_equal(trace.right[0].ravel(), obs[44:48])
    np.testing.assert_array_equal(trace.ball[0], obs[88:91])
    assert trace.owner[0] == 0 and trace.driven[0] == CARRIER and set(trace.action.tolist()) == {5}
    assert len(trace.owner) == len(trace.action) + 1


def test_team_probe_drives_only_the_carrier() -> None:
    env = parallel_env(task="3v1")
    trace = record_team(env, "short_pass", CARRIER, 2, 0, N_LEFT, N_RIGHT, {})
    assert trace.action[:6].tolist() == [5, 5, 5, 11, 11, 11]
    builtin = record_team(env, "builtin", CARRIER, 1, 0, N_LEFT, N_RIGHT, {})
    assert set(builtin.action.tolist()) == {-1}
    with pytest.raises(DomainError, match="unknown team policy"):
        record_team(env, "dance", CARRIER, 1, 0, N_LEFT, N_RIGHT, {})


def test_cli_records_and_reports(tmp_path: Path) -> None:
    script = str(ROOT / "benchmarks" / "football_traces.py")
    subprocess.run([sys.executable, script, "record", "--task", "3v1", "--backend", "standin", "--policies",
                    "random,short_pass", "--episodes", "3", "--out", str(tmp_path)], check=True, cwd=ROOT)
    folder = tmp_path / "3v1"
    (folder / "grf").mkdir()
    for f in (folder / "standin").iterdir():  # the stand-in against itself: every statistic agrees
        (folder / "grf" / f.name).write_bytes(f.read_bytes())
    out = subprocess.run([sys.executable, script, "report", "--task", "3v1", "--traces", str(tmp_path)],
                         check=True, capture_output=True, text=True, cwd=ROOT).stdout
    assert "| short_pass | pass_delay |" in out and "**no**" not in out
    # a stand-in knob set for the recording: a defender that cannot move stays where it started
    subprocess.run([sys.executable, script, "record", "--task", "3v1", "--backend", "standin", "--policies", "random",
                    "--episodes", "1", "--set", "defender_speed=0", "--out", str(tmp_path / "frozen")], check=True,
                   cwd=ROOT)
    frozen = Trace.load(tmp_path / "frozen" / "3v1" / "standin" / "random.npz")
    assert frozen.meta["settings"]["defender_speed"] == 0 and "--set defender_speed=0" in frozen.meta["command"]
    assert np.all(frozen.right[:, 1] == frozen.right[0, 1])
    # catches: --policy split on its commas (a data variant's folder, e.g. dynamics=calibrated,randomize=0.3)
    variant = tmp_path / "dynamics=calibrated,randomize=0.3"
    variant.mkdir()
    (variant / "expert.pt").write_bytes((ROOT / "hypo_bench" / "data" / "football" / "3v1" / "expert.pt").read_bytes())
    subprocess.run([sys.executable, script, "record", "--task", "3v1", "--backend", "standin", "--policy",
                    f"mine={variant / 'expert.pt'}", "--episodes", "1", "--out", str(tmp_path / "variant")],
                   check=True, cwd=ROOT)
    mine = Trace.load(tmp_path / "variant" / "3v1" / "standin" / "mine.npz")
    assert mine.meta["policy_path"] == str(variant / "expert.pt")
    assert not (tmp_path / "variant" / "3v1" / "standin" / "random.npz").exists()  # only what was asked


SAMPLE = ROOT / "results" / "football-traces" / "sample"


@pytest.mark.parametrize("task", ["3v1", "breakthrough"])
def test_the_shipped_engine_sample_loads_and_reports_beside_the_stand_in(task: str) -> None:
    # the shipped real-engine episodes (5 per policy) against the stand-in on the same seeds, without gfootball
    paths = sorted((SAMPLE / task / "grf").glob("*.npz"))
    assert {p.stem for p in paths} == {"random", "builtin", "run_at_defender", "short_pass", "expert",
                                       "partial_expert"}
    for path in paths:
        real = Trace.load(path)
        assert real.episodes == 5 and real.meta["versions"]["gfootball"] == "2.10.2"
        assert real.meta["task"] == task and real.meta["backend"] == "grf"
    real = Trace.load(SAMPLE / task / "grf" / "short_pass.npz")
    env = parallel_env(task=task)
    n_left, n_right = env.sim.n_left, env.sim.n_right
    ours = record_team(env, "short_pass", real.meta["carrier"], 5, real.meta["seed_base"], n_left, n_right, {})
    rows = {r["statistic"]: r for r in compare(ours, real, real.meta["carrier"])}
    assert rows["length"]["agrees"] and not rows["pass_delay"]["agrees"]  # v1's pass leaves on the press
