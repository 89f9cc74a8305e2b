"""The run CLI as a user runs it: smoke runs, the run folder, determinism, resume, bad input."""

from __future__ import annotations

import csv
import hashlib
import json
import shutil
import signal
import subprocess
import sys
import sysconfig
import time

import pytest
from conftest import ROOT, TINY, only_run_dir, run_cli

from domains.mujoco import DOMAIN as MUJOCO

RUN_FILES = ("config.json", "metrics.csv", "summary.json", "curve.png", "checkpoints/last.pt")
SUMMARY_KEYS = ("domain", "task", "algo", "seed", "total_steps", "wall_time_s", "steps_per_second",
                "final_normalized_score", "last_normalized_score", "final_success_rate")


def _rows(run_dir):
    with open(run_dir / "metrics.csv", newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.parametrize("task", sorted(MUJOCO.tasks))
def test_smoke_every_mujoco_task(tmp_path, task):
    proc = run_cli("--domain", "mujoco", "--task", task, "--algo", "ppo", "--steps", "256", "--out", str(tmp_path),
                   *TINY)
    assert proc.returncode == 0, proc.stderr[-2000:]
    run_dir = only_run_dir(tmp_path)
    assert run_dir.name.startswith(f"mujoco-{task}-ppo-s0-")
    for name in RUN_FILES:
        assert (run_dir / name).is_file(), name
    assert list(run_dir.glob("events.out.tfevents.*")), "no TensorBoard events"
    summary = json.loads((run_dir / "summary.json").read_text())
    for key in SUMMARY_KEYS:
        assert key in summary
    assert summary["total_steps"] == 256 and summary["task"] == task
    config = json.loads((run_dir / "config.json").read_text())
    assert config["train"]["total_steps"] == 256 and config["algo_config"]["rollout_steps"] == 64
    rows = _rows(run_dir)
    assert [int(r["step"]) for r in rows][0] == 0 and int(rows[-1]["step"]) == 256
    assert "normalized score" in proc.stdout


def test_same_seed_same_numbers(tmp_path):
    outs = []
    for k in range(2):
        out = tmp_path / f"r{k}"
        proc = run_cli("--domain", "mujoco", "--algo", "ppo", "--steps", "512", "--seed", "3", "--out", str(out),
                       *TINY, fresh=True)  # two interpreters: a fork would share the hash seed
        assert proc.returncode == 0, proc.stderr[-2000:]
        outs.append(_rows(only_run_dir(out)))
    strip = [_untimed(rows) for rows in outs]
    assert strip[0] == strip[1]
    assert len(strip[0]) >= 3


def test_kill_and_resume_gives_the_uninterrupted_row_count(tmp_path):
    args = ["--domain", "mujoco", "--algo", "ppo", "--steps", "6144", "--num-envs", "2",
            "--set", "rollout_steps=128", "--set", "train.eval_every=512", "--set", "train.eval_episodes=1",
            "--no-progress"]
    full = tmp_path / "full"
    assert run_cli(*args, "--out", str(full)).returncode == 0
    expected = len(_rows(only_run_dir(full)))

    part = tmp_path / "part"
    proc = subprocess.Popen([sys.executable, "-m", "hypo_bench.run", *args, "--out", str(part)], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    run_dir = None
    while time.time() < deadline:
        dirs = [p for p in part.glob("*") if p.is_dir()] if part.exists() else []
        if dirs and (dirs[0] / "metrics.csv").exists() and len(_rows(dirs[0])) >= 3:
            run_dir = dirs[0]
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert run_dir is not None, "the run never wrote its first evaluations"
    assert not (run_dir / "summary.json").exists(), "the run finished before it was killed"
    from hypo_bench.files import load_state

    stopped_at = int(load_state(run_dir / "checkpoints" / "last.pt", "checkpoint")["global_step"])
    resumed = run_cli("--resume", str(run_dir), "--no-progress")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    rows = _rows(run_dir)
    steps = [int(r["step"]) for r in rows]
    assert len(rows) == expected
    assert steps == sorted(set(steps)), "duplicated or out-of-order rows"
    assert steps == [int(r["step"]) for r in _rows(only_run_dir(full))]
    # MuJoCo's simulator states are in the checkpoint: the killed and resumed run is the uninterrupted one.
    assert _untimed(rows) == _untimed(_rows(only_run_dir(full)))
    # It says where it was resumed, and that nothing was reseeded; the report says so too.
    summary = json.loads((run_dir / "summary.json").read_text())
    assert (summary["resumed_at"], summary["reseeded_at"]) == ([stopped_at], [])
    assert json.loads((only_run_dir(full) / "summary.json").read_text())["resumed_at"] == []
    from hypo_bench.report import provenance_lines

    assert any(f"{run_dir.name} (at {stopped_at:,})" in line and "simulator states restored" in line
               for line in provenance_lines([run_dir]))
    assert not any("Resumed" in line for line in provenance_lines([only_run_dir(full)]))


def _ctrl_c_stops_it() -> None:
    """In the child: SIGINT as a terminal's Ctrl-C, whatever this process inherited (a shell starts background
    jobs with SIGINT ignored, and Python then leaves it ignored: the SIGINT below would not stop the run)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_a_run_still_training_is_not_resumed_beside_itself(tmp_path):
    """A second process on a run folder that is still training (a resume given too early, two sweeps
    over one folder) is refused with one error line before it touches anything; the lock goes with
    the run."""
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "hypo_bench.run", "--domain", "mujoco", "--algo", "ppo",
                             "--steps", "400000", *TINY, "--set", "train.eval_every=512", "--out", str(out)],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            preexec_fn=_ctrl_c_stops_it)
    try:
        deadline = time.time() + 120
        while time.time() < deadline and not (out.exists() and any(out.glob("*/checkpoints/last.pt"))):
            time.sleep(0.05)
        run_dir = only_run_dir(out)
        assert (run_dir / "train.lock").is_file()
        second = run_cli("--resume", str(run_dir), "--no-progress")
        _one_error_line(second, "is being trained by process", str(proc.pid))
        assert proc.poll() is None, "the run ended before the second process tried"
        rows = _rows(run_dir)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=60)
    steps = [int(r["step"]) for r in _rows(run_dir)]
    assert steps == sorted(set(steps)) and len(steps) >= len(rows), "the refused process touched the rows"
    assert not (run_dir / "train.lock").exists(), "the stopped run left its lock"


def _untimed(rows):
    return [{k: v for k, v in row.items() if k not in ("wall_time_s", "charts/SPS")} for row in rows]


# The dense reward makes the episode-return column depend on the restored partial returns.
@pytest.mark.parametrize("domain,algo,reward", [("mujoco", "ppo", "dense"), ("mujoco", "hypo", "sparse"),
                                                ("football", "ppo", "dense"), ("football/3v1-ma", "mappo", "dense")])
def test_a_resume_continues_the_same_episodes_and_says_when_it_cannot(tmp_path, domain, algo, reward):
    """A run resumed from a mid-run checkpoint gives the uninterrupted run's rows; one whose checkpoint
    holds no simulator states (a domain without the hooks, an older checkpoint) reseeds, and says so."""
    from hypo_bench.files import load_state, save_state
    from hypo_bench.report import provenance_lines

    # 512-step iterations (2 envs x 256) keep 2,048 an iteration's end and HYPO's per-iteration updates few.
    domain, _, task = domain.partition("/")
    args = ["--domain", domain, *(["--task", task] if task else []), "--algo", algo, "--reward", reward,
            "--steps", "4096", "--seed", "1", *TINY,
            "--set", "rollout_steps=256", "--set", "train.eval_every=512", "--set", "train.snapshot_policies=true",
            *(["--set", "guider_pretrain_steps=200"] if algo == "hypo" else [])]
    full = tmp_path / "full"
    assert run_cli(*args, "--out", str(full)).returncode == 0
    full_dir = only_run_dir(full)
    expected = _untimed(_rows(full_dir))
    middle = 2048

    def resumed_copy(name, drop_states, vector_env=None):
        run_dir = tmp_path / name / full_dir.name
        shutil.copytree(full_dir, run_dir)
        (run_dir / "summary.json").unlink()
        if vector_env is not None:  # the same run on the other vector env: a neutral setting
            record = json.loads((run_dir / "config.json").read_text())
            record["train"]["vector_env"] = vector_env
            (run_dir / "config.json").write_text(json.dumps(record))
        state = load_state(run_dir / "checkpoints" / f"step_{middle:09d}.pt", "checkpoint")
        assert state["global_step"] == middle and len(state["sim_states"]) == 2
        if drop_states:
            state["sim_states"] = None
        save_state(state, run_dir / "checkpoints" / "last.pt")
        proc = run_cli("--resume", str(run_dir), "--no-progress", fresh=not drop_states)  # exact: a new interpreter
        assert proc.returncode == 0, proc.stderr[-2000:]
        return run_dir, _untimed(_rows(run_dir)), json.loads((run_dir / "summary.json").read_text())

    run_dir, rows, summary = resumed_copy("exact", drop_states=False)
    assert rows == expected
    assert (summary["resumed_at"], summary["reseeded_at"]) == ([middle], [])
    if domain == "mujoco":  # trained on the MuJoCo vector env, resumed on Gymnasium's SyncVectorEnv
        _, rows, summary = resumed_copy("on-sync", drop_states=False, vector_env="sync")
        assert rows == expected and summary["reseeded_at"] == []

    run_dir, rows, summary = resumed_copy("reseeded", drop_states=True)
    assert [r["step"] for r in rows] == [r["step"] for r in expected]
    before = [r for r in expected if int(r["step"]) <= middle]
    assert rows[:len(before)] == before and rows != expected, "reseeded envs cannot give the same episodes"
    assert (summary["resumed_at"], summary["reseeded_at"]) == ([middle], [middle])
    assert any(f"{run_dir.name} (at {middle:,})" in line and "reseeded" in line
               for line in provenance_lines([run_dir]))


def _one_error_line(proc, *needles):
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]


def test_bad_names_and_budgets(tmp_path):
    out = str(tmp_path)
    _one_error_line(run_cli("--domain", "chess", "--out", out), "unknown domain 'chess'", "mujoco")
    _one_error_line(run_cli("--domain", "mujoco", "--task", "humanoid", "--out", out), "unknown task", "hopper")
    _one_error_line(run_cli("--domain", "mujoco", "--algo", "dqn", "--out", out), "unknown algorithm", "ppo")
    _one_error_line(run_cli("--domain", "mujoco", "--algo", "ppo", "--steps", "0", "--out", out), "budget")
    _one_error_line(run_cli("--domain", "mujoco", "--algo", "ppo", "--steps", "-5", "--out", out), "budget")
    _one_error_line(run_cli("--domain", "mujoco", "--algo", "ppo", "--set", "nonsense=1", "--out", out),
                    "unknown ppo setting")
    assert not any(tmp_path.iterdir()), "bad input must not create run folders"


def test_unwritable_output_folder(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("keep me")
    _one_error_line(run_cli("--domain", "mujoco", "--algo", "ppo", "--out", str(blocker / "runs")), "not writable")
    assert blocker.read_text() == "keep me"


def _digest(folder):
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def test_resume_of_a_non_run_and_of_a_corrupt_checkpoint(tmp_path):
    _one_error_line(run_cli("--resume", str(tmp_path)), "not a run folder")
    proc = run_cli("--domain", "mujoco", "--algo", "ppo", "--steps", "256", "--out", str(tmp_path / "r"), *TINY)
    assert proc.returncode == 0
    run_dir = only_run_dir(tmp_path / "r")
    broken = tmp_path / "broken"
    shutil.copytree(run_dir, broken)
    (broken / "checkpoints" / "last.pt").write_bytes(b"\x00garbage" * 10)
    before = _digest(broken)
    _one_error_line(run_cli("--resume", str(broken)), "corrupt checkpoint")
    assert _digest(broken) == before, "a failed resume must leave the folder untouched"


def test_list_and_console_script():
    proc = run_cli("--list")
    assert proc.returncode == 0 and "mujoco" in proc.stdout and "hopper" in proc.stdout and "ppo" in proc.stdout
    # The console script lands next to this interpreter's other scripts when the project is installed
    # (which the entry points the harness finds its domains through require anyway).
    scripts = sysconfig.get_path("scripts")
    exe = shutil.which("hypo-bench", path=scripts) or shutil.which("hypo-bench")
    assert exe is not None, f"no hypo-bench console script in {scripts} or on PATH: is the project installed?"
    script = subprocess.run([exe, "run", "--list"], capture_output=True, text=True, timeout=120)
    assert script.returncode == 0 and "mujoco" in script.stdout
