"""``python -m hypo_bench.fly``: a trained UAV policy flies the served vehicle over a real UDP link."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("pymavlink")

from conftest import ROOT, TINY, free_port, only_run_dir, run_cli  # noqa: E402

EXPERT = ROOT / "hypo_bench" / "data" / "uav" / "corridor" / "expert.pt"


@pytest.fixture(scope="module")
def tiny_uav_run(tmp_path_factory) -> Path:
    """A few hundred steps of dense PPO on the kinematic backend, trained through the CLI."""
    out = tmp_path_factory.mktemp("uav_fly_runs")
    proc = run_cli("--domain", "uav", "--algo", "ppo", "--reward", "dense", "--steps", "256",
                   "--set", "env.backend=kinematic", "--set", "env.max_steps=100", *TINY, "--out", str(out),
                   timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    run = only_run_dir(out)
    assert (run / "checkpoints" / "last.pt").is_file()
    return run


def test_fly_served_vehicle(tiny_uav_run):
    # Real time on both ends: the generous timeouts only matter on a loaded machine (~10 s otherwise).
    port = free_port()
    server = subprocess.Popen(
        [sys.executable, "-m", "domains.uav.serve", "--listen", f"udpin:127.0.0.1:{port}", "--backend", "kinematic",
         "--speedup", "5", "--duration", "90"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        assert "serving" in server.stdout.readline()
        start = time.monotonic()
        proc = run_cli("--run", str(tiny_uav_run), "--connect", f"udpout:127.0.0.1:{port}", "--speedup", "5",
                       "--timeout", "10", "--max-seconds", "3", module="hypo_bench.fly", timeout=90)
        assert proc.returncode == 0, proc.stderr
        lines = proc.stdout.strip().splitlines()
        assert lines[0].startswith("vehicle: system 1")
        assert any(line.startswith("airborne at") for line in lines)
        report = lines[-1]
        assert report.startswith("flight: ") and "gates passed" in report and "/5" in report, report
        reason = report.split()[1]
        assert reason in ("goal", "max_seconds", "time_limit", "floor", "backward") or reason.startswith("crash:")
        assert time.monotonic() - start < 80
        assert server.poll() is None  # the vehicle is still being served: fly ended on its own
    finally:
        server.kill()
        server.wait(timeout=10)


def test_fly_no_heartbeat_exits_2(tiny_uav_run):
    proc = run_cli("--run", str(tiny_uav_run), "--connect", f"udpout:127.0.0.1:{free_port()}", "--timeout", "1",
                   module="hypo_bench.fly", timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == ["hypo_bench.fly: error: no heartbeat from the vehicle within 1 s"]
    assert proc.stdout == ""


def test_fly_bad_run_folders_exit_2(tmp_path, capsys):
    from hypo_bench import fly

    assert fly.main(["--run", str(tmp_path / "missing")]) == 2
    assert "is not a run folder" in capsys.readouterr().err
    (tmp_path / "config.json").write_text(json.dumps({"domain": "mujoco", "task": "hopper"}))
    assert fly.main(["--run", str(tmp_path)]) == 2
    assert "not a uav run" in capsys.readouterr().err
    (tmp_path / "config.json").write_text(json.dumps({"domain": "uav", "task": "corridor-random", "train": {}}))
    assert fly.main(["--run", str(tmp_path)]) == 2
    assert "fixed course" in capsys.readouterr().err
    (tmp_path / "config.json").write_text(json.dumps({"domain": "uav", "task": "corridor", "train": {}}))
    assert fly.main(["--run", str(tmp_path), "--connect", "udpout:127.0.0.1:9"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no policy" in err[0]


def env_gates(policy_path: Path, seed: int = 0) -> int:
    """Gates the policy passes in one of the env's own (JSBSim) episodes."""
    from domains.uav.env import make_env
    from hypo_bench.policies import load_policy

    policy = load_policy(policy_path)
    env = make_env(reward="dense", backend="jsbsim")
    obs, _ = env.reset(seed=seed)
    while True:
        action = policy.act(obs[None], deterministic=True)[0]
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            env.close()
            return info["gates_passed"]


def test_fly_shipped_expert_through_the_served_jsbsim_course(tmp_path):
    """The shipped expert passes as many gates on the served JSBSim vehicle (taking off from the
    ground) as in the env's own JSBSim episodes (which start hovering): the whole course."""
    pytest.importorskip("jsbsim")
    assert env_gates(EXPERT) == 5
    (tmp_path / "config.json").write_text(json.dumps({"domain": "uav", "task": "corridor",
                                                      "train": {"env_config": {}}}))
    port = free_port()
    server = subprocess.Popen(
        [sys.executable, "-m", "domains.uav.serve", "--listen", f"udpin:127.0.0.1:{port}", "--speedup", "4",
         "--duration", "120"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        assert "serving the jsbsim vehicle" in server.stdout.readline()
        proc = run_cli("--run", str(tmp_path), "--checkpoint", str(EXPERT), "--connect", f"udpout:127.0.0.1:{port}",
                       "--speedup", "4", "--timeout", "10", module="hypo_bench.fly", timeout=110)
        assert proc.returncode == 0, proc.stderr
        report = proc.stdout.strip().splitlines()[-1]
        gates = re.fullmatch(r"flight: (\S+) after \d+ steps \(.*\); gates passed (\d)/5", report)
        assert gates is not None, report
        assert (gates.group(1), int(gates.group(2))) == ("goal", 5), proc.stdout
        assert server.poll() is None
    finally:
        server.kill()
        _, err = server.communicate(timeout=10)
    assert "Traceback" not in err, err
