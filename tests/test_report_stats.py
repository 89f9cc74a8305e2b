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


def _synthetic(tmp_path, task, algo, seed, level, config=None):
    """A finished run whose every evaluation scores ``level`` (so its last-10 mean is ``level``)."""
    run = tmp_path / f"{task}-{algo}-s{seed}"
    run.mkdir()
    with open(run / "metrics.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, ["step", "eval/normalized_score"])
        writer.writeheader()
        for k in range(12):
            writer.writerow({"step": 1000 * k, "eval/normalized_score": level})
    summary = {"domain": "mujoco", "task": task, "algo": algo, "seed": seed, "reward": "sparse", "total_steps": 11000,
               "final_normalized_score": level, "final_success_rate": 0.0, "steps_per_second": 1.0,
               "references": {"demo_normalized": 27.5}, "demos": {"path": "x"}, "online": True}
    (run / "summary.json").write_text(json.dumps(summary))
    (run / "config.json").write_text(json.dumps({"algo_config": config or {"lr": 1}, "train": {"seed": seed}}))
    return run


def test_aggregates_and_improvement_match_rliable_computed_directly(tmp_path):
    from rliable import library as rly
    from rliable import metrics

    scores = {("hopper", "hypo"): [80, 85, 90, 95], ("hopper", "ppo"): [0, 1, 2, 90],
              ("walker", "hypo"): [70, 72, 74, 76], ("walker", "ppo"): [5, 6, 7, 8]}
    for (task, algo), levels in scores.items():
        for seed, level in enumerate(levels):
            _synthetic(tmp_path, task, algo, seed, float(level))
    groups = report.group_runs(report.find_runs([tmp_path]))
    rows = {(r["task"], r["algo"]): r for r in report.aggregate_rows(groups, reps=300)}
    # Per task: the IQM of 4 runs is the mean of the middle two.
    assert rows[("mujoco/hopper", "ppo")]["IQM"] == pytest.approx(1.5)
    assert rows[("mujoco/hopper", "ppo")]["mean"] == pytest.approx(93 / 4)
    assert rows[("mujoco/walker", "hypo")]["median"] == pytest.approx(73.0)
    # Across tasks, with rliable itself on the same runs x tasks matrix and bootstrap seed.
    matrix = np.array([[80, 70], [85, 72], [90, 74], [95, 76]], float)
    np.random.seed(0)
    point, interval = rly.get_interval_estimates({"h": matrix}, lambda x: np.array([metrics.aggregate_iqm(x)]),
                                                 reps=300)
    across = rows[("all 2 tasks", "hypo")]
    assert across["IQM"] == pytest.approx(point["h"][0])
    assert (across["IQM_low"], across["IQM_high"]) == pytest.approx((interval["h"][0, 0], interval["h"][1, 0]))
    # Probability of improvement: hopper HYPO beats 3 of PPO's 4 runs outright and ties none, 95 > 90.
    improvement = {(r["task"], r["algo"]): r for r in report.improvement_rows(groups, reps=300)}
    expected = np.mean([[1.0 if x > y else 0.5 if x == y else 0.0 for y in [0, 1, 2, 90]] for x in [80, 85, 90, 95]])
    assert improvement[("mujoco/hopper", "ppo")]["P(hypo > algo)"] == pytest.approx(expected)
    assert improvement[("mujoco/walker", "ppo")]["P(hypo > algo)"] == pytest.approx(1.0)
    assert 0.0 <= improvement[("all 2 tasks", "ppo")]["low"] <= improvement[("all 2 tasks", "ppo")]["high"] <= 1.0
    # The report folder holds all of it.
    report.write_report(groups, tmp_path / "report", [], "python -m hypo_bench.report x")
    for name in ("table.md", "scores.csv", "aggregates.csv", "improvement.csv", "curves.png", "profiles.png"):
        assert (tmp_path / "report" / name).is_file(), name
    assert "Probability of improvement" in (tmp_path / "report" / "table.md").read_text()


def test_mixed_configs_are_refused_unless_asked(tmp_path, capsys):
    _synthetic(tmp_path, "hopper", "hypo", 0, 80.0, {"lr": 1})
    _synthetic(tmp_path, "hopper", "hypo", 1, 85.0, {"lr": 2})
    assert report.main([str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "different configs" in err[0] and "algo_config.lr" in err[0]
    assert report.main([str(tmp_path), "--allow-mixed"]) == 0


def test_partial_and_empty_results_roots(tmp_path, capsys):
    assert report.main([str(tmp_path)]) == 2
    assert "no finished run folders" in capsys.readouterr().err
    _synthetic(tmp_path, "hopper", "hypo", 0, 80.0)
    unfinished = tmp_path / "hopper-hypo-s1"
    unfinished.mkdir()
    (unfinished / "config.json").write_text("{}")
    (unfinished / "metrics.csv").write_text("step,eval/normalized_score\n0,1\n")
    assert report.main([str(tmp_path), "--out", str(tmp_path / "rep")]) == 0
    assert "partial results: 1 unfinished" in capsys.readouterr().err
    assert "**Partial**: 1 run(s) unfinished" in (tmp_path / "rep" / "table.md").read_text()


def test_the_curve_band_is_rliables_interval_of_the_mean():
    stack = np.array([[0.0, 10.0], [10.0, 10.0], [20.0, 10.0]])
    low, high = report.curve_band(stack)
    assert 0.0 <= low[0] < 10.0 < high[0] <= 20.0  # spread at the first evaluation
    assert low[1] == high[1] == 10.0  # none at the second
    assert report.curve_band(stack[:1]) is None  # one run: no band
