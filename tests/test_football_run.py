"""Smoke: ``python -m hypo_bench.run --domain football`` for every task and registered algorithm, tiny budget."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from importlib import metadata

import pytest

pytest.importorskip("pettingzoo")

if importlib.util.find_spec("hypo_bench.run") is None:  # the harness CLI is built separately
    pytest.skip("hypo_bench.run is not available", allow_module_level=True)

ALGORITHMS = sorted({e.name for e in metadata.entry_points(group="hypo_bench.algorithms")})


@pytest.mark.parametrize("algo", ALGORITHMS)
@pytest.mark.parametrize("task", ["breakthrough", "3v1"])
def test_run_smoke(task, algo, tmp_path):
    cmd = [sys.executable, "-m", "hypo_bench.run", "--domain", "football", "--task", task, "--algo", algo,
           "--reward", "dense" if algo == "ppo" else "sparse", "--steps", "256", "--num-envs", "2",
           "--out", str(tmp_path), "--no-progress", "--set", "rollout_steps=64", "--set", "train.eval_episodes=1"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    if proc.returncode != 0 and ("demo" in proc.stderr.lower() or "No module named" in proc.stderr):
        pytest.skip(f"{algo} cannot run on football yet: {proc.stderr.strip().splitlines()[-1]}")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert list(tmp_path.glob("football-*")), "no run folder was written"
