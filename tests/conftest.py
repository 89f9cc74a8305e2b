"""Shared fixtures: tiny-budget CLI runs as subprocesses."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# A tiny but complete run: 2 envs x 64 steps per iteration, 1 evaluation episode.
TINY = ["--num-envs", "2", "--set", "rollout_steps=64", "--set", "minibatch_size=64", "--set", "update_epochs=2",
        "--set", "train.eval_episodes=1", "--no-progress"]


def free_port() -> int:
    """A UDP port on the loopback that was free a moment ago."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def run_cli(*args: str, module: str = "hypo_bench.run", timeout: float = 300, cwd: Path | None = None,
            env: dict | None = None) -> subprocess.CompletedProcess:
    """Run ``python -m <module> args`` and return the completed process (text output)."""
    full_env = {**os.environ, "PYTHONWARNINGS": "ignore", **(env or {})}
    return subprocess.run(
        [sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=timeout,
        cwd=str(cwd or ROOT), env=full_env,
    )


def only_run_dir(out: Path) -> Path:
    dirs = [p for p in out.iterdir() if p.is_dir()]
    assert len(dirs) == 1, dirs
    return dirs[0]


@pytest.fixture(scope="session")
def tiny_demos(tmp_path_factory) -> Path:
    """A demo dataset for hopper made by the real pipeline on a tiny budget."""
    root = tmp_path_factory.mktemp("demo_data")
    runs = tmp_path_factory.mktemp("demo_runs")
    proc = run_cli(
        "--domain", "mujoco", "--task", "hopper", "--steps", "2048", "--out", str(root), "--runs", str(runs),
        "--eval-every", "1024", "--eval-every-early", "512", "--eval-early-until", "1024", "--candidates", "2",
        "--candidate-episodes", "2", "--reference-episodes", "4", "--episodes", "3",
        module="hypo_bench.demos",
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return root / "mujoco" / "hopper"
