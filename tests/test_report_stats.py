"""The report's statistics against hand-computed values."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from hypothesis import example, given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from hypo_bench import report
from hypo_bench.registry import HarnessError
from hypo_bench.report.stats import aggregate_iqm, probability_of_improvement

SCORES = hnp.arrays(np.float64, hnp.array_shapes(min_dims=1, max_dims=2, max_side=12),
                    elements=st.one_of(st.floats(-1e6, 1e6), st.sampled_from([0.0, 1.5, 100.0])))


@given(SCORES)
@example(np.array([[80, 70], [85, 72], [90, 74], [95, 76]], float))
@example(np.array([1.0, float("nan"), 3.0]))
@example(np.array([0.1, 0.2, 0.3, 0.7, 0.9]))
def test_our_iqm_is_rliables_to_the_bit(scores):
    # Ours replaces rliable's inside every bootstrap (the report's time): any difference would move a table's digits.
    from rliable import metrics

    expected, ours = metrics.aggregate_iqm(scores), aggregate_iqm(scores)
    assert (np.isnan(expected) and np.isnan(ours)) or ours == expected, (ours, expected)


RUNS_BY_TASKS = st.tuples(st.integers(1, 10), st.integers(1, 10), st.integers(1, 3)).flatmap(
    lambda n: st.tuples(*(hnp.arrays(np.float64, (runs, n[2]), elements=st.sampled_from([0.0, 1.0, 2.5, 90.0, 1e-3]))
                          for runs in n[:2])))


@given(RUNS_BY_TASKS)
@example((np.array([[80.0], [85], [90], [95]]), np.array([[0.0], [1], [2], [90]])))
@example((np.array([[1.0, 2.0]]), np.array([[1.0, 2.0]])))
def test_our_probability_of_improvement_is_rliables_to_the_bit(xy):
    # Ours replaces rliable's (scipy's mannwhitneyu) inside every bootstrap: ties, equal columns, unequal run counts.
    from rliable import metrics

    x, y = xy
    assert probability_of_improvement(x, y) == metrics.probability_of_improvement(x, y)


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
    data = report.load_run(_run(tmp_path, "a", scores))
    assert data["last"] == pytest.approx((9 * 80.0 + 30.0) / 10)
    assert data["passed_step"] == 6000  # 52.5 = 27.5 + 25 is the first pass, at the 7th evaluation
    assert report.load_run(_run(tmp_path, "b", [27.0] * 12))["passed_step"] is None


def test_table_counts_the_seeds_that_passed(tmp_path):
    _run(tmp_path, "a", [27.0, 60.0, 90.0])
    _run(tmp_path, "b", [27.0, 28.0, 29.0])
    text = report.table(report.group_runs(report.find_runs([tmp_path])))
    assert "1 of 2 (1k, -)" in text
    assert "59.0, 28.0" in text  # the last-10 means (fewer than 10 evaluations: all of them)


def test_offline_runs_are_told_apart_for_the_curves():
    # BC's curve is over gradient steps: the figure draws it as a level, not against env steps.
    from hypo_bench.report import is_online

    assert is_online("bc", {}) is False and is_online("hypo", {}) is True
    assert is_online("bc", {"online": True}) is True  # the run's own record wins


def _synthetic(tmp_path, task, algo, seed, level, config=None, *, name=None, scores=None, demos=None, demo=27.5,
               train=None, settings=None):
    """A finished run whose every evaluation scores ``level`` (so its last-10 mean is ``level``), or
    ``scores``; ``demos`` is the run's record of its demo dataset (config.json and summary.json)."""
    scores = [level] * 12 if scores is None else scores
    run = tmp_path / (name or f"{task}-{algo}-s{seed}")
    run.mkdir(parents=True)
    with open(run / "metrics.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, ["step", "eval/normalized_score"])
        writer.writeheader()
        for k, score in enumerate(scores):
            writer.writerow({"step": 1000 * k, "eval/normalized_score": score})
    summary = {"domain": "mujoco", "task": task, "algo": algo, "seed": seed, "reward": "sparse",
               "total_steps": 1000 * (len(scores) - 1), "final_normalized_score": scores[-1],
               "final_success_rate": 0.0, "steps_per_second": 1.0,
               "references": {"random": 10.0, "expert": 110.0, "demo_normalized": demo},
               "demos": demos or {"path": "x"}, "online": True}
    (run / "summary.json").write_text(json.dumps(summary))
    record = {"algo_config": config or {"lr": 1}, "train": {"seed": seed, **(train or {})},
              "settings": {"train.seed": str(seed), **(settings or {})}}
    if demos:
        record["demos"] = demos
    (run / "config.json").write_text(json.dumps(record))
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
    # Across tasks: the mean of the per-task probabilities (HYPO's walker runs all beat PPO's).
    across = improvement[("all 2 tasks", "ppo")]
    assert across["P(hypo > algo)"] == pytest.approx((expected + 1.0) / 2)
    assert 0.0 <= across["low"] <= across["P(hypo > algo)"] <= across["high"] <= 1.0
    # The report folder holds all of it.
    report.write_report(groups, tmp_path / "report", [], "python -m hypo_bench.report x")
    for name in ("table.md", "scores.csv", "aggregates.csv", "improvement.csv", "curves.png", "profiles.png"):
        assert (tmp_path / "report" / name).is_file(), name
    assert "Probability of improvement" in (tmp_path / "report" / "table.md").read_text()


def test_a_switch_is_reported_apart_with_label_by_and_multi_agent_hypo_is_the_reference(tmp_path):
    # The joint discriminator is mahypo with one setting changed: one report measures it against the default.
    for seed, level in enumerate([80, 85, 90]):
        _synthetic(tmp_path, "team", "mahypo", seed, float(level), {"disc_kind": "agent"})
        _synthetic(tmp_path, "team", "mahypo", seed, float(level) - 50, {"disc_kind": "joint"},
                   name=f"team-mahypo-joint-s{seed}", settings={"disc_kind": "joint"})
        _synthetic(tmp_path, "team", "mappo", seed, float(seed))
    runs = report.find_runs([tmp_path])
    with pytest.raises(HarnessError, match="different configs.*disc_kind"):
        report.group_runs(runs)  # without the label the two are one aggregate of two experiments
    groups = report.group_runs(runs, label_by=("disc_kind", "kl_min"))
    assert sorted(a for _, _, a in groups) == ["mahypo", "mahypo disc_kind=joint", "mappo"]
    assert [r["last"] for r in groups[("mujoco", "team", "mahypo disc_kind=joint")]] == [30.0, 35.0, 40.0]
    # No hypo runs on the task: multi-agent HYPO's improvement is measured, on each other group.
    improvement = {r["algo"]: r["P(hypo > algo)"] for r in report.improvement_rows(groups, reps=100)}
    assert improvement == {"mahypo disc_kind=joint": 1.0, "mappo": 1.0}
    report.write_report(groups, tmp_path / "report", [], "python -m hypo_bench.report x")
    assert "of `mahypo`" in (tmp_path / "report" / "table.md").read_text()
    assert report.main([str(tmp_path), "--label-by", "disc_kind", "--out", str(tmp_path / "cli")]) == 0
    with open(tmp_path / "cli" / "scores.csv", newline="") as fh:
        assert {row["algo"] for row in csv.DictReader(fh)} == {"mahypo", "mahypo disc_kind=joint", "mappo"}


def test_report_folders_keep_their_runs_records_and_pool_into_one_report(tmp_path):
    # Long runs finish in different sessions, their folders are not kept: each run's report folder is
    # reported again, pooled, and gives the aggregate the run folders would have given.
    demos = {"path": "/elsewhere/checkout/hypo_bench/data/mujoco/hopper/demos", "episodes_used": 10}
    levels = {0: 80.0, 1: 90.0, 2: 70.0}
    for seed, level in levels.items():
        _synthetic(tmp_path / "runs", "hopper", "hypo", seed, level, scores=[level - 5] * 3 + [level] * 10,
                   demos=demos)
        folder = tmp_path / "runs" / f"hopper-hypo-s{seed}"
        assert report.main([str(folder), "--out", str(tmp_path / f"seed{seed}")]) == 0
    assert report.main([str(tmp_path / "runs"), "--out", str(tmp_path / "direct")]) == 0
    kept = tmp_path / "seed1" / "records" / "hopper-hypo-s1"
    assert sorted(p.name for p in kept.iterdir()) == ["config.json", "metrics.csv", "summary.json"]
    assert json.loads((kept / "config.json").read_text())["demos"]["path"] == "hypo_bench/data/mujoco/hopper/demos"
    # Pooled: the same scores as from the run folders; seed 0 reached twice (its report and a pooled one) once.
    folders = [str(tmp_path / f"seed{seed}") for seed in levels]
    assert report.main([*folders, "--out", str(tmp_path / "pooled")]) == 0
    assert report.main([str(tmp_path / "pooled"), folders[0], "--out", str(tmp_path / "again")]) == 0

    def scores(name):
        with open(tmp_path / name / "scores.csv", newline="") as fh:
            return sorted((r["seed"], float(r["last10_normalized"]), r["passed_step"]) for r in csv.DictReader(fh))

    assert scores("pooled") == scores("direct") == scores("again") == [("0", 80.0, "0"), ("1", 90.0, "0"),
                                                                          ("2", 70.0, "0")]
    table = (tmp_path / "pooled" / "table.md").read_text()
    assert "| mujoco/hopper | hypo | 3 | 12,000 |" in table
    # A report remade from its own records keeps them.
    assert report.main([str(tmp_path / "pooled"), "--out", str(tmp_path / "pooled")]) == 0
    assert scores("pooled") == scores("direct")
    # Two different runs under one name are not pooled silently.
    other = tmp_path / "other" / "records"
    _synthetic(other, "hopper", "hypo", 0, 10.0)
    with pytest.raises(HarnessError, match="two run folders named hopper-hypo-s0"):
        report.find_runs([tmp_path / "seed0", tmp_path / "other"])


def test_a_report_without_hypo_writes_an_empty_improvement_table_not_an_empty_file(tmp_path):
    # A report of baselines only (the dense-core runs) has no probability of improvement to give: a
    # 0-byte improvement.csv made pandas.read_csv raise; the header alone reads as an empty table.
    for seed in range(3):
        _synthetic(tmp_path / "runs", "hopper", "ppo", seed, 50.0 + seed)
    groups = report.group_runs(report.find_runs([tmp_path / "runs"]))
    report.write_report(groups, tmp_path / "report", [], "python -m hypo_bench.report x")
    with open(tmp_path / "report" / "improvement.csv", newline="") as fh:
        assert list(csv.reader(fh)) == [report.IMPROVEMENT_COLUMNS]
    assert "Probability of improvement" not in (tmp_path / "report" / "table.md").read_text()


def test_a_setting_added_after_a_run_compares_as_its_default(tmp_path, capsys):
    # A run made before a setting existed has no record of it and ran with its default (a new setting's
    # default keeps the old behaviour): it aggregates with a run that records the default, and is told
    # apart from one that set another value.
    from agents.ppo import PPOConfig
    from hypo_bench.config import config_dict

    full = config_dict(PPOConfig())
    older = {k: v for k, v in full.items() if k != "anneal_lr"}
    for root, recipe, anneal in (("same", "auto", False), ("apart", "learner", False), ("algo", "auto", True)):
        old = _synthetic(tmp_path / root, "hopper", "ppo", 0, 80.0, older)
        new = _synthetic(tmp_path / root, "hopper", "ppo", 1, 85.0, {**full, "anneal_lr": anneal},
                         train={"recipe": recipe})
        for run in (old, new):
            record = json.loads((run / "config.json").read_text())
            (run / "config.json").write_text(json.dumps({**record, "algo": "ppo"}))
    assert report.main([str(tmp_path / "same")]) == 0
    capsys.readouterr()
    assert report.main([str(tmp_path / "apart")]) == 2
    assert "differ in train.recipe" in capsys.readouterr().err
    assert report.main([str(tmp_path / "algo")]) == 2
    assert "differ in algo_config.anneal_lr" in capsys.readouterr().err


# The loop settings that may differ between the seeds of one aggregate, with two values of each.
NEUTRAL_LOOP = {"seed": (0, 1), "progress": (True, False), "tensorboard": (True, False), "torch_threads": (1, 4),
                "render_final": (False, True), "snapshot_policies": (False, True), "vector_env": ("native", "sync"),
                "env_threads": (1, 2)}


def test_the_neutral_loop_settings_are_marked_on_train_config():
    # A lost mark splits the seeds of one experiment; a mark added by mistake merges two experiments.
    from hypo_bench.config import TrainConfig, neutral_fields

    assert neutral_fields(TrainConfig) == set(NEUTRAL_LOOP)


@pytest.mark.parametrize("name, values", NEUTRAL_LOOP.items())
def test_runs_differing_in_a_neutral_loop_setting_share_an_aggregate(tmp_path, name, values):
    for seed, value in enumerate(values):
        _synthetic(tmp_path, "hopper", "hypo", seed, 80.0 + seed, train={name: value})
    groups = report.group_runs(report.find_runs([tmp_path]))
    assert [len(runs) for runs in groups.values()] == [2]


def _changed(value):
    """Another value of ``value``'s type."""
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return value + 1
    if isinstance(value, str):
        return value + "-other"
    return {"other": 1}


def test_runs_differing_in_any_other_loop_setting_are_told_apart(tmp_path):
    from dataclasses import fields

    from hypo_bench.config import TrainConfig, config_dict
    from hypo_bench.registry import HarnessError

    defaults = config_dict(TrainConfig())
    others = [f.name for f in fields(TrainConfig) if f.name not in NEUTRAL_LOOP]
    assert "total_steps" in others and "env_config" in others
    for name in others:
        root = tmp_path / name
        _synthetic(root, "hopper", "hypo", 0, 80.0)
        _synthetic(root, "hopper", "hypo", 1, 85.0, train={name: _changed(defaults[name])})
        with pytest.raises(HarnessError, match=f"differ in train\\.{name}"):
            report.group_runs(report.find_runs([root]))


def test_mixed_configs_are_refused_unless_asked(tmp_path, capsys):
    _synthetic(tmp_path, "hopper", "hypo", 0, 80.0, {"lr": 1})
    _synthetic(tmp_path, "hopper", "hypo", 1, 85.0, {"lr": 2})
    assert report.main([str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "different configs" in err[0] and "algo_config.lr" in err[0]
    assert report.main([str(tmp_path), "--allow-mixed"]) == 0


def test_runs_on_two_scales_are_refused_and_renormalize_puts_them_on_the_current_one(tmp_path, capsys, monkeypatch):
    from domains.base import ReferenceScores
    from hypo_bench import registry as reg

    # Same config, but seed 1 was made after the task's data was remade: its references differ.
    _synthetic(tmp_path, "hopper", "hypo", 0, 50.0, scores=[50.0] * 11 + [60.0], demo=27.5)
    newer = _synthetic(tmp_path, "hopper", "hypo", 1, 20.0, demo=27.5)
    summary = json.loads((newer / "summary.json").read_text())
    summary["references"].update(random=0.0, expert=200.0)
    (newer / "summary.json").write_text(json.dumps(summary))
    assert report.main([str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "differ in references" in err[0]
    assert report.load_run(tmp_path / "hopper-hypo-s0")["passed_step"] == 11_000  # 60 >= 27.5 + 25
    # Against current references random 0, expert 200 (by hand): seed 0's x on random 10 / expert 110 is
    # a dense return of 10 + x, so (10 + x) / 2: its last-10 mean 51 reads 30.5, its final 60 reads 35;
    # its demo line 27.5 reads 18.75, and 35 < 18.75 + 25, so it no longer passes. Seed 1 stays at 20.
    # A PPO run learned from no dataset: its demo line becomes the current data's (demo 50 dense: 25).
    _synthetic(tmp_path, "hopper", "ppo", 0, 5.0, demos={"normalized_score": 27.5, "source": "shipped references"})
    monkeypatch.setattr(reg, "references", lambda *args, **kwargs: ReferenceScores(0.0, 200.0))
    monkeypatch.setattr(reg, "reference_info", lambda *args, **kwargs: {"random": 0.0, "expert": 200.0,
                                                                                "demo": 50.0})
    groups = report.group_runs(report.find_runs([tmp_path]), renormalize=True)
    (ppo,) = groups[("mujoco", "hopper", "ppo")]
    assert ppo["last"] == pytest.approx(7.5) and ppo["summary"]["references"]["demo_normalized"] == 25.0
    old, new = groups[("mujoco", "hopper", "hypo")]
    assert old["last"] == pytest.approx(30.5) and new["last"] == pytest.approx(20.0)
    assert old["summary"]["final_normalized_score"] == pytest.approx(35.0)
    assert old["summary"]["references"]["demo_normalized"] == pytest.approx(18.75)
    assert old["summary"]["renormalized_from"] == {"random": 10.0, "expert": 110.0}
    assert old["passed_step"] is None
    assert report.main([str(tmp_path), "--renormalize", "--markdown", "--out", str(tmp_path / "rep")]) == 0
    assert "Renormalized: mujoco/hopper runs recorded random 10.0 and expert 110.0" in \
        (tmp_path / "rep" / "table.md").read_text()
    # A run that recorded no references cannot be put on another scale: one error line, exit 2.
    bare = tmp_path / "bare"
    bare.mkdir()
    _run(bare, "a", [27.0, 60.0])
    capsys.readouterr()
    assert report.main([str(bare), "--renormalize"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no references recorded" in err[0]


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
    from rliable import library as rly

    stack = np.array([[0.0, 10.0], [10.0, 10.0], [20.0, 10.0]])
    low, high = report.curve_band(stack)
    assert 0.0 <= low[0] < 10.0 < high[0] <= 20.0  # spread at the first evaluation
    assert low[1] == high[1] == 10.0  # none at the second
    assert report.curve_band(stack[:1]) is None  # one run: no band
    # rliable's stratified-bootstrap interval of the mean (seed 0, 500 resamples), not mean +- sd or min..max
    # (with 6 runs the bootstrap rarely draws the same run six times: its interval is inside min..max).
    stack = np.array([[0.0, 5.0], [10.0, 5.0], [20.0, 5.0], [30.0, 6.0], [40.0, 6.0], [50.0, 6.0]])
    low, high = report.curve_band(stack)
    np.random.seed(0)
    _, interval = rly.get_interval_estimates({"c": stack}, lambda x: np.mean(x, axis=0), reps=500)
    assert np.allclose(low, interval["c"][0]) and np.allclose(high, interval["c"][1])
    assert np.all(stack.min(axis=0) < low) and np.all(high < stack.max(axis=0))
    sd = stack.std(axis=0)
    assert not np.allclose(low, stack.mean(axis=0) - sd)


def test_the_plotted_band_is_the_curve_band(tmp_path, monkeypatch):
    from matplotlib.axes import Axes

    for seed, level in enumerate([0.0, 10.0, 20.0]):
        _synthetic(tmp_path / "runs", "hopper", "hypo", seed, level)
    groups = report.group_runs(report.find_runs([tmp_path / "runs"]))
    drawn = []
    original = Axes.fill_between

    def spy(self, x, y1, y2=0, **kwargs):
        drawn.append((np.asarray(y1, float), np.asarray(y2, float)))
        return original(self, x, y1, y2, **kwargs)

    monkeypatch.setattr(Axes, "fill_between", spy)
    report.plot(groups, tmp_path / "curves.png")
    low, high = report.curve_band(np.repeat([[0.0], [10.0], [20.0]], 12, axis=1))
    assert len(drawn) == 1 and np.allclose(drawn[0][0], low) and np.allclose(drawn[0][1], high)


def test_the_help_prints():
    with pytest.raises(SystemExit) as done:
        report.main(["--help"])
    assert done.value.code == 0


# ------------------------------------------------------------------------------------------ the demo study
# Last-10 means by (algo, quality folder, demo episodes): one value per seed. GAIL has no 5-episode run at 50.
STUDY = {("hypo", 10, 1): [20.0], ("hypo", 10, 5): [40.0, 46.0], ("hypo", 10, 20): [61.2],
         ("hypo", 50, 1): [30.0], ("hypo", 50, 5): [55.0], ("hypo", 50, 20): [80.0],
         ("gail", 10, 1): [5.0], ("gail", 10, 5): [12.0], ("gail", 10, 20): [25.0],
         ("gail", 50, 1): [8.0], ("gail", 50, 20): [33.0]}
# What a run records as its demos' normalized score: that of the episodes it used (its first N of 20), so
# only the 20-episode runs record the dataset's own level (11.5 and 48.0).
USED_DEMO = {(10, 1): 7.0, (10, 5): 9.0, (10, 20): 11.5, (50, 1): 44.0, (50, 5): 47.0, (50, 20): 48.0}


def _study_run(tmp_path, algo, folder, episodes, seed, level, used_demo, config=None, train=None):
    """A run of a demo study: its last 10 evaluations average ``level``, but its final one and the mean of
    all of them do not (so a cell from the wrong column shows)."""
    demos = {"path": str(tmp_path / "data" / "mujoco" / "hopper" / folder / "demos"), "episodes_used": episodes,
             "episodes_available": 20}
    scores = [0.0] * 3 + [level - 1.0] * 9 + [level + 9.0]
    name = f"{algo}-{folder.replace('/', '-')}-n{episodes}-s{seed}"
    return _synthetic(tmp_path / "runs", "hopper", algo, seed, level, config, name=name, scores=scores, demos=demos,
                      demo=used_demo, train=train)


def _study(tmp_path):
    for (algo, quality, n), levels in STUDY.items():
        for seed, level in enumerate(levels):
            _study_run(tmp_path, algo, f"quality={quality}", n, seed, level, USED_DEMO[(quality, n)])
    return tmp_path / "runs"


def _markdown_rows(text):
    """{(algo, quality): {column: cell}} of the Markdown table in ``text``."""
    lines = [line for line in text.splitlines() if line.startswith("|")]
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    rows = [dict(zip(header, (c.strip() for c in line.strip("|").split("|")), strict=True)) for line in lines[2:]]
    return {(r["algo"], r["demo quality"]): r for r in rows}


def test_demo_study_cells_are_the_hand_computed_means(tmp_path, capsys):
    root = _study(tmp_path)
    assert report.main([str(root)]) == 2  # the plain report refuses them: they differ in their demos
    assert "different configs" in capsys.readouterr().err
    assert report.main([str(root), "--demo-study"]) == 0
    out = capsys.readouterr().out
    assert "1 seed per cell" in out
    rows = _markdown_rows(out)
    cells = {key: {c: r[c] for c in ("1 ep.", "5 ep.", "20 ep.")} for key, r in rows.items()}
    assert cells == {
        ("hypo", "10"): {"1 ep.": "20.0 (n=1)", "5 ep.": "43.0 (n=2)", "20 ep.": "61.2 (n=1)"},
        ("hypo", "50"): {"1 ep.": "30.0 (n=1)", "5 ep.": "55.0 (n=1)", "20 ep.": "80.0 (n=1)"},
        ("gail", "10"): {"1 ep.": "5.0 (n=1)", "5 ep.": "12.0 (n=1)", "20 ep.": "25.0 (n=1)"},
        ("gail", "50"): {"1 ep.": "8.0 (n=1)", "5 ep.": "-", "20 ep.": "33.0 (n=1)"},
    }
    # The dataset's own level: that recorded by the runs that used all 20 of its episodes.
    assert {k: r["dataset's demo level"] for k, r in rows.items()} == {
        ("hypo", "10"): "11.5", ("hypo", "50"): "48.0", ("gail", "10"): "11.5", ("gail", "50"): "48.0"}


@pytest.mark.parametrize("change, named", [({"config": {"lr": 2}}, "algo_config.lr"),
                                           ({"train": {"total_steps": 5}}, "train.total_steps")])
def test_demo_study_refuses_runs_differing_in_more_than_the_demos(tmp_path, capsys, change, named):
    root = _study(tmp_path)
    _study_run(tmp_path, "hypo", "quality=50", 5, 1, 57.0, USED_DEMO[(50, 5)], **change)
    assert report.main([str(root), "--demo-study"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "different configs" in err[0] and named in err[0] and "mujoco/hopper hypo" in err[0]
    assert report.main([str(root), "--demo-study", "--allow-mixed"]) == 0


def test_demo_study_writes_its_figure_and_csv(tmp_path, capsys):
    from matplotlib import image

    root = _study(tmp_path)
    assert report.main([str(root), "--demo-study", "--out", str(tmp_path / "study")]) == 0
    out = tmp_path / "study"
    text = (out / "demo_study.md").read_text()
    assert "![demo study](demo_study.png)" in text and "| hypo | 10 | 11.5 | 20.0 (n=1) | 43.0 (n=2) |" in text
    assert f"Runs: {sum(len(v) for v in STUDY.values())}; env steps per run: 12,000." in text
    with open(out / "demo_study.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == sum(len(v) for v in STUDY.values())
    values = ("last10_normalized", "dataset_demo_normalized", "used_demos_normalized")
    got = {(r["algo"], float(r["demo_quality"]), int(r["demo_episodes"]), int(r["seed"])):
           tuple(round(float(r[c]), 6) for c in values) for r in rows}
    assert got == {(a, q, n, seed): (level, USED_DEMO[(q, 20)], USED_DEMO[(q, n)])
                   for (a, q, n), levels in STUDY.items() for seed, level in enumerate(levels)}
    picture = image.imread(out / "demo_study.png")
    assert picture.shape[1] == 2 * 450  # one panel (4.5 inches at 100 dpi) per quality
    # What the panels draw: per quality, the demo level, and per algorithm the mean and the points per seed.
    panels = report.plot_study(report.study_runs(report.find_runs([root])), tmp_path / "again.png")
    assert [(p["quality"], p["demo"], p["counts"]) for p in panels] == [(10.0, 11.5, [1, 5, 20]),
                                                                        (50.0, 48.0, [1, 5, 20])]
    assert panels[0]["lines"]["hypo"] == {"episodes": [1, 5, 20], "mean": pytest.approx([20.0, 43.0, 61.2]),
                                          "points": [[20.0], pytest.approx([40.0, 46.0]), [pytest.approx(61.2)]]}
    assert panels[1]["lines"]["gail"]["episodes"] == [1, 20]


def test_demo_study_quality_and_level_come_from_what_was_recorded(tmp_path, capsys):
    # No run used every episode: the level is the dataset's own demo return (references.json, written by
    # hypo_bench.demos) normalized with the runs' references (10 and 110): 100 * (40 - 10) / 100 = 30.
    data = tmp_path / "data" / "mujoco" / "hopper"
    (data / "mid").mkdir(parents=True)
    (data / "mid" / "references.json").write_text(json.dumps({"selection": {"quality": 25}, "demo": 40.0,
                                                              "demo_normalized": 33.3}))
    # A moved dataset: its folder says 30, its record 50; the record wins.
    (data / "moved" / "quality=30").mkdir(parents=True)
    (data / "moved" / "quality=30" / "references.json").write_text(json.dumps({"selection": {"quality": 50}}))
    _study_run(tmp_path, "hypo", "mid", 1, 0, 20.0, 17.0)
    _study_run(tmp_path, "hypo", "mid", 5, 0, 30.0, 26.0)
    _study_run(tmp_path, "hypo", "moved/quality=30", 5, 0, 40.0, 45.0)
    assert report.main([str(tmp_path / "runs"), "--demo-study"]) == 0
    rows = _markdown_rows(capsys.readouterr().out)
    assert set(rows) == {("hypo", "25"), ("hypo", "50")}
    assert rows[("hypo", "25")]["dataset's demo level"] == "30.0"
    assert rows[("hypo", "50")]["dataset's demo level"] == "n/a"
    assert (rows[("hypo", "25")]["1 ep."], rows[("hypo", "25")]["5 ep."]) == ("20.0 (n=1)", "30.0 (n=1)")


def test_demo_study_needs_runs_with_demos(tmp_path, capsys):
    _synthetic(tmp_path, "hopper", "ppo", 0, 5.0)  # records no dataset (demos.path "x" but no episode count)
    assert report.main([str(tmp_path), "--demo-study"]) == 2
    assert "no demo dataset recorded" in capsys.readouterr().err


def test_reports_say_the_budget_versions_and_commit_the_runs_recorded(tmp_path, capsys):
    # A table must say what it was made with: the budget and versions come from the runs' own records,
    # and a value that differs between runs is listed with its counts, not hidden.
    for seed, torch_version in enumerate(("2.13.0+cpu", "2.13.0+cpu", "2.12.0")):
        run = _synthetic(tmp_path / "runs", "hopper", "hypo", seed, 50.0)
        record = json.loads((run / "config.json").read_text())
        record["versions"] = {"torch": torch_version, "mujoco": "4.1.0", "project_commit": "abcdef0123456789",
                              "project_dirty": False}
        (run / "config.json").write_text(json.dumps(record))
    assert report.main([str(tmp_path / "runs"), "--out", str(tmp_path / "out")]) == 0
    text = (tmp_path / "out" / "table.md").read_text()
    assert "Runs: 3; env steps per run: 11,000." in text
    assert "torch 2.12.0 (1 run), 2.13.0+cpu (2 runs), mujoco 4.1.0." in text
    assert "Project commit: abcdef01." in text and "dirty" not in text and "uncommitted" not in text


def test_a_run_made_from_an_edited_tree_is_reported_as_not_its_commit(tmp_path):
    # A run made from an edited tree did not run its commit's code: the commit alone would claim it did.
    for seed, dirty in enumerate((True, False, None)):
        run = _synthetic(tmp_path / "runs", "hopper", "hypo", seed, 50.0)
        record = json.loads((run / "config.json").read_text())
        record["versions"] = {"mujoco": "4.1.0", "project_commit": "abcdef0123456789", "project_dirty": dirty}
        (run / "config.json").write_text(json.dumps(record))
    assert report.main([str(tmp_path / "runs"), "--out", str(tmp_path / "out")]) == 0
    text = (tmp_path / "out" / "table.md").read_text()
    assert "Project commit: abcdef01 (2 runs), abcdef01 with uncommitted changes (1 run)." in text


def test_counted_values_say_run_or_runs():
    from hypo_bench.report.runs import _counted

    assert _counted({"b": 5, "a": 1}) == "a (1 run), b (5 runs)"
    assert _counted({"a": 3}) == "a"
