"""The loop's callbacks: a user's own sees every evaluation, the defaults can be removed, a callback can stop
a run, and the seed table (one seed makes one run; every derived stream moves with it)."""

from __future__ import annotations

import csv
import json

import pytest

from hypo_bench.callbacks import Callback, EvalCallback
from hypo_bench.plan import create_folder, default_callbacks, execute, make_plan
from hypo_bench.seeding import RunSeeds

TINY = {"train.total_steps": 1024, "train.num_envs": 2, "rollout_steps": 128, "train.eval_every": 256,
        "train.eval_episodes": 1, "train.progress": False, "train.tensorboard": False}


class Recorder(Callback):
    def __init__(self) -> None:
        self.points: list[str] = []
        self.rows: list[dict] = []

    def on_training_start(self) -> None:
        self.points.append("start")

    def on_evaluation(self, row: dict) -> None:
        self.rows.append(row)

    def on_update_end(self, metrics: dict) -> None:
        self.points.append("update")

    def on_training_end(self) -> None:
        self.points.append("end")


def metrics_rows(folder) -> list[dict]:
    with open(folder.path / "metrics.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def test_a_callback_added_from_python_sees_every_evaluation(tmp_path):
    plan = make_plan("mujoco", "hopper", "ppo", settings=TINY)
    folder = create_folder(plan, tmp_path)
    recorder = Recorder()
    summary = execute(plan, folder, add=[recorder])
    written = metrics_rows(folder)
    assert len(recorder.rows) == len(written) == summary["evaluations"] == 1024 // 256 + 1
    assert [r["step"] for r in recorder.rows] == [int(r["step"]) for r in written]
    assert [r["eval/dense_return"] for r in recorder.rows] == [float(r["eval/dense_return"]) for r in written]
    assert recorder.points[0] == "start" and recorder.points[-1] == "end"
    assert recorder.points.count("update") == 1024 // (128 * 2)


def test_without_the_evaluation_callback_a_run_has_no_evaluation_rows_and_no_error(tmp_path):
    plan = make_plan("mujoco", "hopper", "ppo", settings=TINY)
    folder = create_folder(plan, tmp_path)
    callbacks = [c for c in default_callbacks(plan, folder) if not isinstance(c, EvalCallback)]
    assert len(callbacks) == len(default_callbacks(plan, folder)) - 1
    summary = execute(plan, folder, callbacks=callbacks)
    assert metrics_rows(folder) == []
    assert summary["evaluations"] == 0 and summary["final_normalized_score"] is None
    assert summary["total_steps"] == 1024
    assert json.loads((folder.path / "summary.json").read_text())["evaluations"] == 0
    assert folder.last_checkpoint.is_file()  # the end of training is still checkpointed


def test_a_callback_can_stop_training_early(tmp_path):
    class StopAfterTwo(Callback):
        updates = 0

        def on_update_end(self, metrics):
            self.updates += 1
            return self.updates < 2

    plan = make_plan("mujoco", "hopper", "ppo", settings=TINY)
    summary = execute(plan, create_folder(plan, tmp_path), add=[StopAfterTwo()])
    assert summary["total_steps"] == 2 * 128 * 2


def test_every_derived_seed_moves_with_the_run_seed():
    a, b = RunSeeds(0), RunSeeds(1)
    assert a.algorithm != b.algorithm and a.evaluation != b.evaluation
    assert a.train_envs(0) != b.train_envs(0) and a.train_envs(4096) != a.train_envs(0)
    rounds_a, rounds_b = a.demo_rounds(), b.demo_rounds()
    assert all(rounds_a[k] != rounds_b[k] for k in rounds_a)
    assert len(set(rounds_a.values())) == len(rounds_a)  # every round its own start states
    # within a run, the training envs (8, seeded start + i) and the evaluation episodes never share a seed
    for seed in range(50):
        run = RunSeeds(seed)
        assert not {run.train_envs(0) + i for i in range(8)} & {run.evaluation + i for i in range(20)}


@pytest.mark.parametrize("algo", ["ppo", "gail"])
def test_one_seed_makes_one_run_and_another_seed_another(tmp_path, algo):
    def scores(seed: int, where: str) -> list[str]:
        plan = make_plan("mujoco", "hopper", algo, settings={**TINY, "train.seed": seed})
        folder = create_folder(plan, tmp_path / where)
        execute(plan, folder)
        return [(r["eval/dense_return"], r["losses/value_loss"]) for r in metrics_rows(folder)]

    first = scores(3, "a")
    assert scores(3, "b") == first
    assert scores(4, "c") != first
