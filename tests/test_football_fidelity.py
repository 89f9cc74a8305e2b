"""benchmarks/football_fidelity.py: its statistics by hand, and its measurements on the stand-in."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parent.parent / "benchmarks" / "football_fidelity.py"


@pytest.fixture(scope="module")
def fidelity():
    spec = importlib.util.spec_from_file_location("football_fidelity", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_wilson_interval_by_hand(fidelity):
    # 5 of 10, z 1.96: centre (0.5 + 1.96^2/20) / (1 + 1.96^2/10) = 0.5, half 1.96 sqrt(0.025 + 0.009604) / 1.38416
    assert fidelity.wilson(5, 10) == pytest.approx((0.236589, 0.763411), abs=1e-6)
    # 0 of 10: the interval starts at 0 and reaches 2 * 0.19208 / 1.38416
    assert fidelity.wilson(0, 10) == pytest.approx((0.0, 0.277540), abs=1e-6)
    assert fidelity.mean_interval([1.0, 3.0])["mean"] == 2.0


def test_the_stand_in_measurements_are_the_known_layout_and_repeat(fidelity):
    first = fidelity.measure("3v1", "standin", random_episodes=20, policy_episodes=3, probe_episodes=3,
                             data=SCRIPT.parent.parent / "hypo_bench" / "data" / "football" / "3v1")
    # GRF's academy_3_vs_1_with_keeper layout, as the stand-in places it
    assert first["layout"]["left"] == [[-1.0, 0.0], [0.6, 0.0], [0.7, 0.2], [0.7, -0.2]]
    assert first["layout"]["right"] == [[1.0, 0.0], [0.75, 0.0]]
    assert first["random"]["episodes"] == 20 and 0 <= first["random"]["goals"] <= 20
    assert sum(first["random"]["end_reasons"].values()) == 20
    # the stand-in passes on the step the button is pressed
    assert first["probes"]["short_pass"]["left_the_foot"] == 3
    second = fidelity.measure("3v1", "standin", random_episodes=20, policy_episodes=3, probe_episodes=3,
                              data=SCRIPT.parent.parent / "hypo_bench" / "data" / "football" / "3v1")
    for part in ("layout", "random", "expert", "partial_expert", "probes"):  # same seeds, same numbers
        a, b = dict(first[part]), dict(second[part])
        a.pop("steps_per_s", None), b.pop("steps_per_s", None)
        assert a == b, part


def test_only_policies_adds_them_and_keeps_what_the_file_held(tmp_path):
    # catches: --only-policies replacing the backend's measured results, or the policy not measured on it
    import json
    import subprocess
    import sys

    expert = SCRIPT.parent.parent / "hypo_bench" / "data" / "football" / "3v1" / "expert.pt"
    out = tmp_path / "3v1.json"
    out.write_text(json.dumps({"task": "3v1", "results": {"standin": {"kept": 1}}, "commands": {}, "versions": {}}))
    proc = subprocess.run([sys.executable, str(SCRIPT), "--task", "3v1", "--backends", "standin", "--only-policies",
                           "--policy", f"trained={expert}", "--policy-episodes", "3", "--out", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    record = json.loads(out.read_text())
    assert record["results"] == {"standin": {"kept": 1}}
    measured = record["policies"]["standin"]["trained"]
    assert measured["episodes"] == 3 and measured["path"] == str(expert)
    command = record["policy_commands"]["standin"]
    assert "--only-policies" in command and f"--policy trained={expert}" in command
    bad = subprocess.run([sys.executable, str(SCRIPT), "--only-policies"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "--policy" in bad.stderr


def test_dense_return_is_the_dense_rewards_sum_and_dynamics_reach_the_stand_in(fidelity):
    # catches: the dense return summed from the step's (sparse) reward, and --dynamics not reaching make_env
    import numpy as np

    from domains.football import make_env

    def act(obs, rng):
        return int(rng.integers(19))

    measured = fidelity.episodes("3v1", "standin", act, 5, seed_base=7)
    env = make_env(**fidelity.task_settings("3v1", "standin"), reward="dense")
    rng, returns = np.random.default_rng(7), []
    for i in range(5):
        env.reset(seed=7 + i)
        total, done = 0.0, False
        while not done:
            _, reward, terminated, truncated, _ = env.step(act(None, rng))
            total, done = total + reward, terminated or truncated
        returns.append(total)
    assert measured["dense_return"]["mean"] == pytest.approx(np.mean(returns))
    assert measured["dense_return"]["mean"] > 0  # checkpoints pay while the carrier holds the ball
    calibrated = fidelity.episodes("3v1", "standin", act, 5, seed_base=7, dynamics="calibrated")
    assert calibrated["length"]["mean"] != measured["length"]["mean"]
    assert fidelity.backend_key("standin", "calibrated") == "standin-calibrated"
    assert fidelity.backend_key("grf", "calibrated") == "grf"
    assert fidelity.task_settings("3v1", "grf", "calibrated").get("dynamics") is None
