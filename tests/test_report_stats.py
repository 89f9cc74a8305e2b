"""The report's statistics against hand-computed values."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from hypo_bench import report


def test_iqm_is_the_mean_of_the_middle_half():
    # 8 runs: the IQM drops the lowest two and the highest two.
    point, low, high = report.iqm_interval(np.array([0.0, 10, 20, 30, 40, 50, 60, 1000]))
    assert point == pytest.approx((20 + 30 + 40 + 50) / 4)
    assert 0.0 <= low < point < high <= 1000.0
    # Identical runs: no spread, the interval collapses onto the point.
    assert report.iqm_interval(np.full(5, 7.0)) == pytest.approx((7.0, 7.0, 7.0))


def _run(tmp_path, name, scores, demo=27.5):
    run = tmp_path / name
    run.mkdir()
    with open(run / "metrics.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, ["step", "eval/normalized_score"])
        writer.writeheader()
        for k, score in enumerate(scores):
            writer.writerow({"step": 1000 * k, "eval/normalized_score": score})
    summary = {"domain": "mujoco", "task": "hopper", "algo": "hypo", "reward": "sparse", "total_steps": 1000 * k,
               "final_normalized_score": scores[-1], "final_success_rate": 0.0, "steps_per_second": 1.0,
               "references": {"demo_normalized": demo}, "demos": {"path": "x"}}
    (run / "summary.json").write_text(json.dumps(summary))
    return run


def test_last_ten_mean_and_the_step_past_demo_plus_25(tmp_path):
    scores = [27.0] * 5 + [52.4, 52.5, 90.0] + [80.0] * 9 + [30.0]
    data = report._load(_run(tmp_path, "a", scores))
    assert data["last"] == pytest.approx((9 * 80.0 + 30.0) / 10)
    assert data["passed_step"] == 6000  # 52.5 = 27.5 + 25 is the first pass, at the 7th evaluation
    assert report._load(_run(tmp_path, "b", [27.0] * 12))["passed_step"] is None


def test_table_counts_the_seeds_that_passed(tmp_path):
    _run(tmp_path, "a", [27.0, 60.0, 90.0])
    _run(tmp_path, "b", [27.0, 28.0, 29.0])
    text = report.table(report.group_runs(report.find_runs([tmp_path])))
    assert "1 of 2 (1k, -)" in text
    assert "59.0, 28.0" in text  # the last-10 means (fewer than 10 evaluations: all of them)


def test_offline_runs_are_told_apart_for_the_curves():
    # BC's curve is over gradient steps: the figure draws it as a level, not against env steps.
    from hypo_bench.report import _online

    assert _online("bc", {}) is False and _online("hypo", {}) is True
    assert _online("bc", {"online": True}) is True  # the run's own record wins
