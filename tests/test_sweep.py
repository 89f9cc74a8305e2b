"""Sweeps: the grid, its run names, the README's sweep command giving the same runs on the local and Ray
backends, restarting a killed sweep (nothing run twice, nothing lost), retries and failure reports, and bad input."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import ROOT, run_cli

from hypo_bench import sweep
from hypo_bench.registry import HarnessError
from hypo_bench.rundir import load_checkpoint

# Dense PPO on the kinematic UAV: no demos, seconds per run.
TINY = {"train.total_steps": 256, "train.num_envs": 2, "train.eval_episodes": 1, "train.tensorboard": False,
        "train.reward": "dense", "rollout_steps": 32, "minibatch_size": 64, "update_epochs": 1,
        "env.backend": "kinematic"}


def _grid(**extra):
    return {"tasks": ["uav/corridor"], "algos": ["ppo"], "seeds": 2, "settings": dict(TINY), **extra}


def _evals(run_dir: Path) -> list[tuple[str, ...]]:
    with open(run_dir / "metrics.csv", newline="") as fh:
        return [(r["step"], r["eval/dense_return"], r["losses/value_loss"]) for r in csv.DictReader(fh)]


def _rows(run_dir: Path) -> list[dict[str, str]]:
    with open(run_dir / "metrics.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def test_the_grid_expands_with_stable_names():
    specs = sweep.expand(_grid(vary={"learning_rate": [1e-3, 3e-4]}))
    assert len(specs) == 4 and len({s.name for s in specs}) == 4
    assert [s.seed for s in specs] == [0, 1, 0, 1]
    assert specs[0].name.startswith("uav-corridor-ppo-s0-")
    assert sweep.expand(_grid(vary={"learning_rate": [1e-3, 3e-4]}))[0].name == specs[0].name  # deterministic
    assert sweep.RunSpec.from_dict(specs[0].to_dict()) == specs[0]


def test_the_demo_study_names_every_dataset_and_count_apart():
    # Runs that differ only in their demos must not share a folder (the second would be "skipped" as done).
    specs = sweep.expand(sweep.PRESETS["demo-study"])
    assert len(specs) == 3 * 3 * 4 and len({s.name for s in specs}) == len(specs)
    assert len({(s.algo, s.demos, s.demo_episodes) for s in specs}) == len(specs)


@pytest.mark.parametrize("grid, words", [
    ({"tasks": ["uav"], "algo": ["ppo"]}, ["'algo'", "algos"]),
    ({"tasks": ["nowhere"]}, ["'nowhere'"]),
    ({"tasks": ["uav"], "seeds": "three"}, ["seeds"]),
    ({"tasks": ["uav"], "seeds": 0}, ["gives no seeds", "seeds = 1"]),   # what `--seeds 0` meant: no runs
    ({"tasks": ["uav"], "seeds": []}, ["gives no seeds"]),
])
def test_bad_grids_are_one_clear_error(grid, words):
    with pytest.raises(HarnessError) as err:
        sweep.expand(grid)
    for word in words:
        assert word in str(err.value)


def test_a_mistyped_setting_fails_before_anything_runs(tmp_path, capsys):
    grid = tmp_path / "grid.toml"
    grid.write_text('tasks = ["uav/corridor"]\nalgos = ["ppo"]\n[settings]\n"train.eval_episodes" = "many"\n')
    assert sweep.main(["--grid", str(grid), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "eval_episodes" in err[0] and "int" in err[0]
    assert not (tmp_path / "out").exists()


def test_local_sweep_runs_each_run_once_and_skips_finished_ones(tmp_path):
    status = sweep.run_sweep(sweep.expand(_grid()), tmp_path, workers=1, quiet=True)
    assert status["done"] == 2 and status["failed"] == 0
    runs = sorted(p for p in tmp_path.iterdir() if p.is_dir())
    stamps = [(r / "summary.json").stat().st_mtime_ns for r in runs]
    again = sweep.run_sweep(sweep.expand(_grid()), tmp_path, workers=1, quiet=True)
    assert again["done"] == 2 and all(v["skipped"] for v in again["runs"].values())
    assert [(r / "summary.json").stat().st_mtime_ns for r in runs] == stamps


# The README's Ray sweep as a user types it, at a tiny budget. Run by `python -m`, the sweep module is
# `__main__`; the backends must get its functions by reference to hypo_bench.sweep (Ray's cloudpickle
# copies a `__main__` function by value, with globals that cannot be pickled).
README_SWEEP = ["--tasks", "mujoco/hopper", "--algos", "ppo", "--seeds", "0,1", "--steps", "2048"]


def _numbers(run_dir: Path) -> list[dict[str, str]]:
    """metrics.csv's step, evaluation and loss columns (wall times and throughput differ run to run)."""
    return [{k: v for k, v in row.items() if k == "step" or k.startswith(("eval/", "losses/"))}
            for row in _rows(run_dir)]


def test_the_readme_sweep_command_gives_the_same_runs_on_local_and_ray(tmp_path):
    for backend in ("local", "ray"):
        proc = run_cli(*README_SWEEP, "--backend", backend, "--out", str(tmp_path / backend),
                       module="hypo_bench.sweep", timeout=600)
        assert proc.returncode == 0, f"--backend {backend}:\n{proc.stderr[-3000:]}"
    specs = sweep.expand(sweep.grid_from_args(sweep.build_parser().parse_args(README_SWEEP)))
    names = sorted(s.name for s in specs)
    assert len(names) == 2
    for backend in ("local", "ray"):
        assert sorted(p.name for p in (tmp_path / backend).iterdir() if p.is_dir()) == names, backend
    for name in names:
        local, ray = _numbers(tmp_path / "local" / name), _numbers(tmp_path / "ray" / name)
        assert len(local) >= 2 and local == ray, name


def test_a_failed_run_is_retried_then_reported(tmp_path, monkeypatch, capsys):
    calls = []

    def flaky(spec_data, root):
        calls.append(spec_data["seed"])
        if spec_data["seed"] == 1 or calls.count(0) == 1:
            return {"name": sweep.RunSpec.from_dict(spec_data).name, "status": "failed", "error": "boom",
                    "seconds": 0.0}
        return {"name": sweep.RunSpec.from_dict(spec_data).name, "status": "done", "seconds": 0.1}

    monkeypatch.setattr(sweep, "run_one", flaky)
    status = sweep.run_sweep(sweep.expand(_grid()), tmp_path, workers=1, retries=2)
    runs = {v["spec"]["seed"]: v for v in status["runs"].values()}
    assert runs[0]["status"] == "done" and runs[0]["attempts"] == 2  # failed once, then succeeded
    assert runs[1]["status"] == "failed" and runs[1]["attempts"] == 3 and runs[1]["error"] == "boom"
    assert calls == [0, 0, 1, 1, 1]
    assert json.loads((tmp_path / "sweep.json").read_text())["failed"] == 1
    assert "failed (boom)" in capsys.readouterr().err


def test_the_command_retries_once_by_default_and_exits_1_naming_the_failed_runs(tmp_path, monkeypatch, capsys):
    calls = []

    def flaky(spec_data, root):
        calls.append(spec_data["seed"])
        name = sweep.RunSpec.from_dict(spec_data).name
        if spec_data["seed"] == 1 or calls.count(0) == 1:
            return {"name": name, "status": "failed", "error": "boom", "seconds": 0.0}
        return {"name": name, "status": "done", "seconds": 0.1}

    monkeypatch.setattr(sweep, "run_one", flaky)
    argv = ["--tasks", "uav/corridor", "--algos", "ppo", "--seeds", "2", "--set", "env.backend=kinematic",
            "--workers", "1", "--out", str(tmp_path)]
    assert sweep.main(argv) == 1
    assert calls == [0, 0, 1, 1]  # one retry each
    specs = sweep.expand(sweep.grid_from_args(sweep.build_parser().parse_args(argv)))
    out = capsys.readouterr().out.strip().splitlines()
    assert out[-1] == f"sweep: 1 of 2 runs done in {tmp_path}; failed: {specs[1].name}"


@pytest.mark.parametrize("backend", ["local", "ray"])
def test_a_run_failing_in_a_worker_is_retried_then_reported(tmp_path, backend):
    # A file where seed 1's run folder should be: that run fails in its worker, every time.
    specs = sweep.expand(_grid())
    (tmp_path / specs[1].name).write_text("in the way")
    status = sweep.run_sweep(specs, tmp_path, backend=backend, workers=2, retries=1, quiet=True)
    runs = {v["spec"]["seed"]: v for v in status["runs"].values()}
    assert runs[0]["status"] == "done" and runs[0]["attempts"] == 1
    assert runs[1]["status"] == "failed" and runs[1]["attempts"] == 2 and runs[1]["error"]
    assert (status["done"], status["failed"]) == (1, 1)


def _start_sweep(tmp_path: Path, settings: dict, workers: int,
                 seeds: int = 2) -> tuple[subprocess.Popen, list[Path], list[str]]:
    """A sweep of ``seeds`` runs of ``settings`` started as its own process group: (the process, its run
    folders, the command)."""
    grid = tmp_path / "grid.toml"
    lines = [f'"{k}" = {json.dumps(v)}' for k, v in settings.items()]
    grid.write_text(f'tasks = ["uav/corridor"]\nalgos = ["ppo"]\nseeds = {seeds}\n[settings]\n'
                    + "\n".join(lines) + "\n")
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "hypo_bench.sweep", "--grid", str(grid), "--out", str(out), "--workers", str(workers)]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    return proc, [out / spec.name for spec in sweep.expand(tomllib_load(grid))], cmd


def test_a_killed_sweep_restarts_without_running_anything_twice(tmp_path):
    settings = {**TINY, "train.total_steps": 2048, "train.eval_every": 256}
    proc, (first, second), cmd = _start_sweep(tmp_path, settings, workers=1)
    deadline = time.time() + 120
    while time.time() < deadline and not ((first / "summary.json").is_file()
                                          and (second / "checkpoints" / "last.pt").is_file()):
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert (first / "summary.json").is_file() and not (second / "summary.json").is_file(), "killed too late"
    stamp = (first / "summary.json").stat().st_mtime_ns
    kept = int(load_checkpoint(second / "checkpoints" / "last.pt")["rows"])
    before = _rows(second)[:kept]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert (first / "summary.json").stat().st_mtime_ns == stamp  # not run again
    steps = [int(s) for s, *_ in _evals(second)]
    assert steps == sorted(set(steps)) and steps[0] == 0 and steps[-1] == 2048  # no row twice, none missing
    assert len(steps) == 2048 // 256 + 1
    # Resumed from its checkpoint, not started over: the rows it had logged (wall times and all) are kept.
    assert kept >= 1 and _rows(second)[:kept] == before


def _children(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_the_workers_of_a_killed_sweep_stop_and_keep_a_checkpoint(tmp_path):
    # Without the workers' parent watch they train on, unseen, after the sweep is killed.
    settings = {**TINY, "train.total_steps": 10_000_000, "train.eval_every": 1_000_000}
    # Three runs on two workers: the third is already queued to a worker when the sweep is killed, and
    # must not start (a worker that took it would train on, unseen).
    proc, all_runs, _ = _start_sweep(tmp_path, settings, workers=2, seeds=3)
    runs, queued = all_runs[:2], all_runs[2]
    workers: list[int] = []
    try:
        deadline = time.time() + 120
        while time.time() < deadline and not all((r / "metrics.csv").is_file() for r in runs):
            time.sleep(0.1)
        assert all((r / "metrics.csv").is_file() for r in runs), "the runs did not start"
        workers = [pid for pid in _children(proc.pid)
                   if "spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace")]
        assert len(workers) == 2
        proc.kill()  # the sweep alone, as `kill PID` or an out-of-memory kill does
        proc.wait()
        deadline = time.time() + 30
        while time.time() < deadline and any(_alive(pid) for pid in workers):
            time.sleep(0.1)
        assert not any(_alive(pid) for pid in workers), "the workers outlived their sweep"
        assert all((r / "checkpoints" / "last.pt").is_file() for r in runs)
        assert not any((r / "summary.json").is_file() for r in runs)
        assert not queued.exists()
    finally:  # nothing left running if the test fails
        for pid in [*workers, *_children(proc.pid)]:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()


def tomllib_load(path: Path) -> dict:
    import tomllib

    return tomllib.loads(path.read_text())


def test_a_ray_address_that_does_not_answer(tmp_path, capsys):
    code = sweep.main(["--tasks", "uav", "--algos", "ppo", "--set", "env.backend=kinematic", "--backend", "ray",
                       "--address", "127.0.0.1:1", "--out", str(tmp_path / "x")])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "does not answer" in err[0]


def test_the_progress_line_tells_running_from_queued_runs(tmp_path, monkeypatch, capsys):
    specs = sweep.expand(_grid(seeds=3))
    seen = {}

    def fake_train(plan, folder, resume_state=None):  # stands in for training: what the sweep sees meanwhile
        seen["markers"] = sorted(p.name for p in tmp_path.glob(".*.running"))
        progress = sweep.Progress(tmp_path, specs, workers=1)
        for spec in specs:
            progress.mark(spec.name, status="queued")
        progress.line()
        (folder.path / "summary.json").write_text("{}")

    import hypo_bench.plan

    monkeypatch.setattr(hypo_bench.plan, "execute", fake_train)
    outcome = sweep.run_one(specs[1].to_dict(), str(tmp_path))
    assert outcome["status"] == "done" and seen["markers"] == [f".{specs[1].name}.running"]
    assert "0/3 done, 1 running, 2 queued, 0 failed" in capsys.readouterr().err
    assert not list(tmp_path.glob(".*.running"))  # the marker goes when the run ends
    # A run that fails also leaves no marker.
    monkeypatch.setattr(hypo_bench.plan, "execute", lambda *a, **k: 1 / 0)
    assert sweep.run_one(specs[2].to_dict(), str(tmp_path))["status"] == "failed"
    assert not list(tmp_path.glob(".*.running"))


def test_the_dense_core_preset_trains_the_sparse_learners_core_on_the_dense_reward():
    # The README's dense-core table reads as "HYPO's learner, told the dense reward": its runs must
    # resolve every core field to what the sparse learners get on that task, and only the reward apart.
    # A core value changed in hypo_bench.presets.LEARNER_CORE (or a domain's learner settings) without the
    # preset would make that table another learner's.
    from hypo_bench.plan import make_plan

    specs = sweep.expand(sweep.PRESETS["dense-core"])
    assert {(s.task, s.seed) for s in specs} == {(t, k) for t in ("hopper", "halfcheetah", "ant") for k in (0, 1, 2)}
    for spec in specs:
        dense = spec.plan()
        sparse = make_plan(spec.domain, spec.task, "ppo", settings={"train.seed": spec.seed})
        assert dense.train.reward == "dense" and sparse.train.reward == "sparse"
        assert dense.train.total_steps == sparse.train.total_steps == 2_000_000
        assert dense.ctx.algo_config == sparse.ctx.algo_config, spec.name


@pytest.mark.parametrize("preset", ["mujoco-suite", "baselines"])
def test_the_readme_presets_run_what_the_readme_commands_run(preset):
    # The README's tables name a bare command per run (python -m hypo_bench.run --domain D --task T
    # --algo A --seed S) and a preset that makes them all: a preset that set a budget or any other
    # setting would make runs that differ from the commands the tables cite.
    from hypo_bench import run
    from hypo_bench.plan import make_plan

    specs = sweep.expand(sweep.PRESETS[preset])
    assert {s.seed for s in specs} == {0, 1, 2}
    for spec in {(s.domain, s.task, s.algo): s for s in specs if s.seed == 1}.values():
        args = run.build_parser().parse_args(["--domain", spec.domain, "--task", spec.task, "--algo", spec.algo,
                                              "--seed", "1", "--no-progress"])
        bare = make_plan(args.domain, args.task, args.algo, settings=run.cli_settings(args))
        swept = spec.plan()
        assert (swept.train, swept.ctx.algo_config) == (bare.train, bare.ctx.algo_config), spec.name


def test_the_paper_budgets_preset_is_the_suite_at_the_papers_budgets():
    # Figure 4's budgets per task, HYPO's schedules at the authors' 500k; otherwise the bare command with
    # --steps (a setting the preset added would make these runs another configuration than the suite's).
    from hypo_bench import run
    from hypo_bench.plan import make_plan

    budgets = {"hopper": 6_000_000, "ant": 6_000_000, "walker2d": 10_000_000, "halfcheetah": 10_000_000}
    specs = sweep.expand(sweep.PRESETS["paper-budgets"])
    assert {(s.task, s.algo, s.seed) for s in specs} == {(t, a, k) for t in budgets for a in ("hypo", "ppo")
                                                         for k in (0, 1, 2)}
    for spec in (s for s in specs if s.seed == 0):
        swept = spec.plan()
        assert swept.train.total_steps == budgets[spec.task], spec.name
        if spec.algo == "hypo":
            assert swept.ctx.algo_config.eta_steps == swept.ctx.algo_config.kl_steps == 500_000
        args = run.build_parser().parse_args(["--domain", "mujoco", "--task", spec.task, "--algo", spec.algo,
                                              "--steps", str(budgets[spec.task]), "--no-progress"])
        bare = make_plan(args.domain, args.task, args.algo, settings=run.cli_settings(args))
        assert (swept.train, swept.ctx.algo_config) == (bare.train, bare.ctx.algo_config), spec.name
