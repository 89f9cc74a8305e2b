"""Smoke: ``python -m hypo_bench.run --domain football`` for every task and registered algorithm, tiny budget.

A failed run is a failure, whatever it printed (a corrupt shipped demo dataset included).
"""

from __future__ import annotations

import csv
import json
import math
from importlib import metadata

import pytest
from conftest import only_run_dir, run_cli

pytest.importorskip("pettingzoo")

# The single-agent ones (the multi-agent algorithms run on the multi-agent tasks: tests/test_multiagent.py).
ALGORITHMS = sorted(e.name for e in metadata.entry_points(group="hypo_bench.algorithms")
                    if not getattr(e.load(), "multi_agent", False))


@pytest.mark.parametrize("algo", ALGORITHMS)
@pytest.mark.parametrize("task", ["breakthrough", "3v1"])
def test_run_smoke(task, algo, tmp_path):
    proc = run_cli("--domain", "football", "--task", task, "--algo", algo,
                   "--reward", "dense" if algo == "ppo" else "sparse", "--steps", "256", "--num-envs", "2",
                   "--out", str(tmp_path), "--no-progress",
                   "--set", "steps_per_update=64" if algo == "bc" else "rollout_steps=64",  # BC is offline
                   "--set", "train.eval_episodes=1")
    assert proc.returncode == 0, proc.stderr[-2000:]
    run_dir = only_run_dir(tmp_path)
    assert run_dir.name.startswith(f"football-{task}-{algo}-s0-")
    with open(run_dir / "metrics.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["total_steps"] == 256 and int(rows[-1]["step"]) == 256
    assert all(math.isfinite(float(r["eval/normalized_score"])) for r in rows)
    assert summary["final_normalized_score"] == pytest.approx(float(rows[-1]["eval/normalized_score"]))
