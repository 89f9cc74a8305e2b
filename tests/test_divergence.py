"""A run that diverges says so: it stops at the update that went non-finite with one line and exit code 3, its
folder keeps the last finite checkpoint and a summary.json marked ``diverged`` without scores; the report lists
it apart and a sweep records it as diverged (not done, not retried)."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from conftest import TINY, only_run_dir, run_cli

from hypo_bench import sweep
from hypo_bench.plan import SCORE_KEYS, resume_plan
from hypo_bench.report.cli import main as report_main
from hypo_bench.run import EXIT_DIVERGED
from hypo_bench.rundir import RunFolder, load_checkpoint
from hypo_bench.training import Diverged, Trainer, first_non_finite

# learning_rate=1e8 is in range (> 0, finite): PPO's first update on Hopper goes non-finite.
DIVERGING = ["--domain", "mujoco", "--task", "hopper", "--steps", "512", "--set", "learning_rate=1e8", *TINY]


@pytest.mark.parametrize("algo, extra", [("ppo", []), ("hypo", ["--set", "guider_pretrain_steps=0"])])
def test_a_diverging_run_stops_with_one_line_exit_3_and_its_last_finite_checkpoint(tmp_path, algo, extra):
    proc = run_cli(*DIVERGING, "--algo", algo, *extra, "--out", str(tmp_path))
    err = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == EXIT_DIVERGED == 3, proc.stderr[-2000:]
    assert len(err) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert "diverged at step" in err[0] and "is not finite" in err[0] and "lower learning_rate" in err[0], err[0]
    run_dir = only_run_dir(tmp_path)
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["diverged"]["step"] > 0 and summary["diverged"]["what"] in err[0]
    assert all(summary[key] is None for key in SCORE_KEYS)
    state = load_checkpoint(run_dir / "checkpoints" / "last.pt")
    assert first_non_finite(state["algorithm"]) is None and first_non_finite(state["policy"]) is None
    assert state["global_step"] < summary["diverged"]["step"]  # saved before the update that diverged
    plan, _ = resume_plan(RunFolder.open(run_dir))  # the kept checkpoint loads as a resume would
    assert plan.ctx.algo_name == algo


def _stub(metrics_state: dict, undefined: tuple[str, ...] = ()) -> SimpleNamespace:
    algo_class = SimpleNamespace(undefined_metrics=undefined)
    return SimpleNamespace(ctx=SimpleNamespace(algo_class=algo_class), global_step=4096,
                           algo=SimpleNamespace(state_dict=lambda: metrics_state))


def test_an_undefined_metric_may_be_nan_but_nothing_else_may_be_non_finite():
    finite = {"actor": {"w": torch.ones(3)}, "obs_rms": {"mean": np.zeros(2)}, "rng": torch.ByteTensor([1])}
    Trainer.check_finite(_stub(finite, ("losses/explained_variance",)), {"losses/explained_variance": math.nan})
    for metrics, state, what in [
        ({"losses/explained_variance": math.inf}, finite, "losses/explained_variance (inf)"),
        ({"losses/policy_loss": math.nan}, finite, "losses/policy_loss (nan)"),
        ({}, {"actor": {"w": torch.tensor([1.0, math.nan])}}, "the algorithm's state actor.w"),
        ({}, {"opt": [{"exp_avg": np.array([math.inf])}]}, "the algorithm's state opt.0.exp_avg"),
    ]:
        with pytest.raises(Diverged) as caught:
            Trainer.check_finite(_stub(state, ("losses/explained_variance",)), metrics)
        assert caught.value.what == what and caught.value.step == 4096
        assert "\n" not in str(caught.value) and "lower learning_rate" in str(caught.value)


def test_report_lists_a_diverged_run_and_averages_only_the_others(tmp_path, capsys):
    ok = run_cli("--domain", "mujoco", "--task", "hopper", "--algo", "ppo", "--steps", "256", *TINY,
                 "--out", str(tmp_path / "ok"))
    assert ok.returncode == 0, ok.stderr[-2000:]
    bad = run_cli(*DIVERGING, "--algo", "ppo", "--out", str(tmp_path / "bad"))
    assert bad.returncode == EXIT_DIVERGED
    diverged = only_run_dir(tmp_path / "bad")
    assert report_main([str(tmp_path), "--out", str(tmp_path / "report")]) == 0
    out = capsys.readouterr().out
    assert f"**Diverged**: 1 run(s), listed and not averaged: {diverged.name} (step" in out
    assert "**Diverged**" in (tmp_path / "report" / "table.md").read_text()
    scores = (tmp_path / "report" / "scores.csv").read_text()
    assert diverged.name not in scores and only_run_dir(tmp_path / "ok").name in scores
    # Only diverged runs: listed, nothing to average, not an error.
    assert report_main([str(tmp_path / "bad")]) == 0
    assert diverged.name in capsys.readouterr().out


def test_a_sweep_records_a_diverged_run_and_does_not_retry_it(tmp_path, capsys):
    grid = {"tasks": ["mujoco/hopper"], "algos": ["ppo"], "seeds": 1,
            "settings": {"train.total_steps": 512, "train.num_envs": 2, "train.eval_episodes": 1,
                         "train.tensorboard": False, "rollout_steps": 64, "minibatch_size": 64, "update_epochs": 1,
                         "learning_rate": 1e8}}
    status = sweep.run_sweep(sweep.expand(grid), tmp_path, workers=1, retries=2, quiet=True)
    (run,) = status["runs"].values()
    assert run["status"] == "diverged" and run["attempts"] == 1 and "diverged at step" in run["error"]
    assert (status["diverged"], status["done"], status["failed"]) == (1, 0, 0)
    again = sweep.run_sweep(sweep.expand(grid), tmp_path, workers=1, quiet=True)  # kept, not run again
    (run,) = again["runs"].values()
    assert run["status"] == "diverged" and run["skipped"]
    args = ["--tasks", "mujoco/hopper", "--algos", "ppo", "--seeds", "1", "--out", str(tmp_path)]
    for key, value in grid["settings"].items():
        args += ["--set", f"{key}={value}"]
    assert sweep.main(args) == 3
    assert "diverged: " in capsys.readouterr().out
