"""Slow learning tests (run on demand: ``python -m pytest -m slow``).

They assert a statistically clear improvement, by an exact one-sided permutation test over
seeds, rather than a fixed score: HYPO, given the shipped partial-expert demos of sparse Hopper,
beats sparse-reward PPO on a short budget. The robustness check trains HYPO on Hopper at its full
default budget for several seeds (two at a time, about 25 minutes on a 2-core machine) and counts
the seeds that outgrow the demos.
"""

from __future__ import annotations

import csv
import itertools
import json
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, only_run_dir, run_cli

SEEDS = (0, 1, 2, 3)
BUDGET = "60000"


def permutation_p_value(a: list[float], b: list[float]) -> float:
    """Exact one-sided p-value of mean(a) - mean(b) under random relabelling."""
    pooled = np.array(a + b)
    observed = np.mean(a) - np.mean(b)
    count = total = 0
    for idx in itertools.combinations(range(len(pooled)), len(a)):
        mask = np.zeros(len(pooled), bool)
        mask[list(idx)] = True
        count += np.mean(pooled[mask]) - np.mean(pooled[~mask]) >= observed - 1e-12
        total += 1
    return count / total


def test_permutation_p_value_by_hand():
    # 2 vs 2: of the 6 relabellings only the observed one has a difference >= 2; every one has >= -2.
    assert permutation_p_value([3.0, 4.0], [1.0, 2.0]) == pytest.approx(1 / 6)
    assert permutation_p_value([1.0, 2.0], [3.0, 4.0]) == 1.0
    # Ties count: {1,4}, {2,3}, {2,4}, {3,4} of the 6 pairs have a difference >= the observed 0.
    assert permutation_p_value([1.0, 4.0], [2.0, 3.0]) == pytest.approx(4 / 6)
    assert permutation_p_value([1.0, 1.0], [1.0, 1.0]) == 1.0
    # Unequal sizes: a = {3} of {1, 2, 3}; only the observed split reaches a difference of 1.5.
    assert permutation_p_value([3.0], [1.0, 2.0]) == pytest.approx(1 / 3)
    # 4 vs 4 over 1..8: the difference grows with the sum of a. 4-subsets of 1..8 by sum 10..16 number
    # 1, 1, 2, 3, 5, 5, 7 (24 subsets), and by symmetry 24 have a sum >= 20 = 5 + 6 + 7 + 2.
    assert permutation_p_value([5.0, 6.0, 7.0, 2.0], [1.0, 8.0, 3.0, 4.0]) == pytest.approx(24 / 70)
    # The slow test's threshold 1/70: met only when every run of a is above every run of b (one swap:
    # sums 25 and 26 reach 25, so 2/70).
    assert permutation_p_value([5.0, 6.0, 7.0, 8.0], [1.0, 2.0, 3.0, 4.0]) == pytest.approx(1 / 70)
    assert permutation_p_value([4.0, 6.0, 7.0, 8.0], [1.0, 2.0, 3.0, 5.0]) == pytest.approx(2 / 70)


def _final_scores(tmp_path, algo: str) -> list[float]:
    scores = []
    for seed in SEEDS:
        out = tmp_path / f"{algo}-{seed}"
        proc = run_cli("--domain", "mujoco", "--task", "hopper", "--algo", algo, "--steps", BUDGET, "--seed",
                       str(seed), "--out", str(out), "--no-progress", "--set", "train.eval_episodes=5",
                       timeout=1800)
        assert proc.returncode == 0, proc.stderr[-2000:]
        summary = json.loads((only_run_dir(out) / "summary.json").read_text())
        scores.append(summary["final_normalized_score"])
    return scores


@pytest.mark.slow
def test_hypo_beats_sparse_ppo_on_hopper(tmp_path):
    hypo = _final_scores(tmp_path, "hypo")
    ppo = _final_scores(tmp_path, "ppo")
    p = permutation_p_value(hypo, ppo)
    assert p <= 1 / 70 + 1e-9, (hypo, ppo, p)  # 4 vs 4 seeds: every HYPO run above every PPO run


ROBUSTNESS_SEEDS = (0, 1, 2)


@pytest.mark.slow
def test_hypo_outgrows_the_demos_on_hopper_in_every_seed(tmp_path):
    """The README's Hopper command, several seeds: every one passes Demo + 25 (the issue's target)
    and its last 10 evaluations average at least Demo + 25."""
    procs = {}
    pending = list(ROBUSTNESS_SEEDS)
    results = {}
    while pending or procs:
        while pending and len(procs) < 2:
            seed = pending.pop(0)
            out = tmp_path / f"hypo-{seed}"
            procs[seed] = (out, subprocess.Popen(
                [sys.executable, "-m", "hypo_bench.run", "--domain", "mujoco", "--task", "hopper", "--algo", "hypo",
                 "--seed", str(seed), "--out", str(out), "--no-progress"],
                cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True))
        seed, (out, proc) = next(iter(procs.items()))
        _, err = proc.communicate(timeout=3600)
        del procs[seed]
        assert proc.returncode == 0, err[-2000:]
        run = only_run_dir(out)
        with open(run / "metrics.csv", newline="") as fh:
            scores = [float(r["eval/normalized_score"]) for r in csv.DictReader(fh)]
        demo = json.loads((run / "summary.json").read_text())["references"]["demo_normalized"]
        results[seed] = (max(scores) >= demo + 25, float(np.mean(scores[-10:])), demo)
    passed = [seed for seed, (ok, last, demo) in results.items() if ok and last >= demo + 25]
    assert passed == list(ROBUSTNESS_SEEDS), results


MA_SEEDS = (0, 1, 2, 3)


@pytest.mark.slow
def test_mappo_learns_the_multi_agent_dense_reward(tmp_path):
    """The multi-agent path end to end (joint env, shared actor, centralized critic, per-agent GAE, the
    could-act mask): MAPPO on 3v1-ma's dense reward, 60k joint steps, improves every seed's evaluated dense
    return over its own untrained policy's (the step-0 evaluation, the same 20 episode seeds): an exact
    permutation test over the 4 seeds, every final above every start."""
    starts, finals = [], []
    for seed in MA_SEEDS:
        out = tmp_path / f"mappo-{seed}"
        proc = run_cli("--domain", "football", "--task", "3v1-ma", "--algo", "mappo", "--reward", "dense",
                       "--steps", "60000", "--seed", str(seed), "--set", "train.eval_every=30000", "--out", str(out),
                       "--no-progress", timeout=3600)
        assert proc.returncode == 0, proc.stderr[-2000:]
        with open(only_run_dir(out) / "metrics.csv", newline="") as fh:
            rows = [r for r in csv.DictReader(fh) if r["eval/dense_return"]]
        assert int(rows[0]["step"]) == 0
        starts.append(float(rows[0]["eval/dense_return"]))
        finals.append(float(rows[-1]["eval/dense_return"]))
    assert permutation_p_value(finals, starts) <= 1 / 70 + 1e-9, (starts, finals)
