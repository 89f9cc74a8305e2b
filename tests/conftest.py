"""Shared fixtures (tiny-budget CLI runs as subprocesses) and the skip policy.

A skipped test checks nothing, and a run with skips still looks green. So a run with a skip whose
reason is not on ``tests/allowed_skips.txt`` (each entry explained by a comment) fails, in CI and
locally alike, and says which tests skipped and why. ``pip install -e ".[test]"`` installs every
optional package the tests use (tests/test_packaging.py checks that).
"""

from __future__ import annotations

import fnmatch
import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from forkserver import ForkServer
from hypothesis import HealthCheck, settings

import hypo_bench  # noqa: F401  (pins numpy's BLAS kernels before any test module loads numpy: hypo_bench/kernels.py)

ROOT = Path(__file__).resolve().parents[1]

# Property-based tests (Hypothesis): a bounded number of examples by default (CI), many more on demand with
# HYPOTHESIS_PROFILE=thorough. No deadline: an example's time depends on the simulator and the machine's load.
_SLOW_OK = [HealthCheck.too_slow, HealthCheck.data_too_large]
settings.register_profile("ci", max_examples=150, deadline=None, suppress_health_check=_SLOW_OK)
settings.register_profile("thorough", max_examples=5000, deadline=None, suppress_health_check=_SLOW_OK)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))
ALLOWED_SKIPS = Path(__file__).with_name("allowed_skips.txt")

# A tiny but complete run: 2 envs x 64 steps per iteration, 1 evaluation episode.
TINY = ["--num-envs", "2", "--set", "rollout_steps=64", "--set", "minibatch_size=64", "--set", "update_epochs=2",
        "--set", "train.eval_episodes=1", "--no-progress"]

# Per built-in domain, the settings that keep a smoke run to seconds (every built-in domain has an entry:
# tests/test_packaging.py checks, so a new domain joins every every-domain test or fails it).
SMOKE_DOMAIN_ARGS: dict[str, list[str]] = {
    "mujoco": [],
    "football": [],
    "uav": ["--set", "env.backend=kinematic"],  # untrained policies hover to the time limit; JSBSim is slow
    "driving": [],
}
SMOKE_DOMAIN_ENV: dict[str, dict] = {"uav": {"backend": "kinematic"}}
"""The same settings as ``make`` keyword arguments."""


def free_port() -> int:
    """A UDP port on the loopback that was free a moment ago."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


_FORK_SERVER = ForkServer()


def run_cli(*args: str, module: str = "hypo_bench.run", timeout: float = 300, cwd: Path | None = None,
            env: dict | None = None, fresh: bool = False) -> subprocess.CompletedProcess:
    """Run ``python -m <module> args`` and return the completed process (text output).

    By default in a fork of a server that has imported the harness (tests/forkserver.py: the same run, without
    4 s of imports); ``fresh=True`` (or ``HYPO_TEST_FRESH_PROCESSES=1``) starts a new interpreter, as tests
    comparing two processes' numbers need (a fork shares the hash seed).
    """
    full_env = {**os.environ, "PYTHONWARNINGS": "ignore", **(env or {})}
    if fresh or env or os.environ.get("HYPO_TEST_FRESH_PROCESSES") == "1":
        return subprocess.run(
            [sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=timeout,
            cwd=str(cwd or ROOT), env=full_env,
        )
    return _FORK_SERVER.run(module, list(args), str(cwd or ROOT), full_env, timeout)


def only_run_dir(out: Path) -> Path:
    dirs = [p for p in out.iterdir() if p.is_dir()]
    assert len(dirs) == 1, dirs
    return dirs[0]


@pytest.fixture(scope="session")
def tiny_demos(tmp_path_factory) -> Path:
    """A demo dataset for hopper made by the real pipeline on a tiny budget."""
    root = tmp_path_factory.mktemp("demo_data")
    runs = tmp_path_factory.mktemp("demo_runs")
    proc = run_cli(
        "--domain", "mujoco", "--task", "hopper", "--steps", "2048", "--out", str(root), "--runs", str(runs),
        "--eval-every", "1024", "--eval-every-early", "512", "--eval-early-until", "1024", "--candidates", "2",
        "--candidate-episodes", "2", "--reference-episodes", "4", "--episodes", "3",
        module="hypo_bench.demos",
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return root / "mujoco" / "hopper"


@pytest.fixture(scope="session")
def smoke_demos(tmp_path_factory):
    """``smoke_demos(domain)``: the CLI arguments that give a smoke run demos and references: none where
    the domain's default task ships its data, else ``--demos`` with a tiny dataset the real pipeline
    makes (so a domain whose data is not made yet still runs every algorithm)."""
    from hypo_bench import registry as reg

    made: dict[str, list[str]] = {}

    def get(domain: str) -> list[str]:
        if domain not in made:
            task = reg.get_domain(domain).default_task
            if (reg.DATA_DIR / domain / task / "demos").is_dir():
                made[domain] = []
            else:
                root, runs = tmp_path_factory.mktemp(f"{domain}_data"), tmp_path_factory.mktemp(f"{domain}_runs")
                proc = run_cli("--domain", domain, "--steps", "1024", "--out", str(root), "--runs", str(runs),
                               "--eval-every", "512", "--eval-every-early", "256", "--eval-early-until", "512",
                               "--candidates", "2", "--candidate-episodes", "1", "--reference-episodes", "2",
                               "--episodes", "2", *SMOKE_DOMAIN_ARGS[domain], module="hypo_bench.demos")
                assert proc.returncode == 0, proc.stderr[-3000:]
                (demos,) = root.glob(f"{domain}/{task}/**/demos")
                made[domain] = ["--demos", str(demos)]
        return made[domain]

    return get


# ------------------------------------------------------------------------------------------ skip policy
def read_allowed_skips(path: Path = ALLOWED_SKIPS) -> list[str]:
    """The allow-list: one skip reason per line (``fnmatch`` wildcards allowed), each directly below
    a ``#`` comment saying why that skip is acceptable. Blank lines separate entries."""
    patterns, explained = [], False
    for number, raw in enumerate(path.read_text().splitlines(), 1):
        line = raw.strip()
        if not line:
            explained = False
        elif line.startswith("#"):
            explained = True
        elif not explained:
            raise pytest.UsageError(f"{path}:{number}: allow-listed skip without a comment saying why: {line}")
        else:
            patterns.append(line)
    return patterns


def skip_reason(report) -> tuple[str, str]:
    """``(where, reason)`` of a skipped test or collection report."""
    longrepr = report.longrepr
    if isinstance(longrepr, tuple) and len(longrepr) == 3:
        path, lineno, reason = longrepr
        return f"{report.nodeid or path} ({path}:{lineno})", str(reason).removeprefix("Skipped: ")
    return report.nodeid, str(longrepr)


_SKIPS: list[tuple[str, str]] = []


def _record_skip(report) -> None:
    if report.skipped and not hasattr(report, "wasxfail"):
        _SKIPS.append(skip_reason(report))


def pytest_runtest_logreport(report):
    _record_skip(report)


def pytest_collectreport(report):
    _record_skip(report)


def _unexpected_skips(config) -> list[tuple[str, str]]:
    allowed = read_allowed_skips()
    return [(where, reason) for where, reason in _SKIPS
            if not any(fnmatch.fnmatchcase(reason, pattern) for pattern in allowed)]


def pytest_sessionfinish(session, exitstatus):
    _FORK_SERVER.close()
    if _unexpected_skips(session.config) and exitstatus in (pytest.ExitCode.OK, pytest.ExitCode.NO_TESTS_COLLECTED):
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    unexpected = _unexpected_skips(config)
    if unexpected:
        terminalreporter.section(f"skips not allowed by {ALLOWED_SKIPS.relative_to(ROOT)}", red=True, bold=True)
        for where, reason in unexpected:
            terminalreporter.line(f"SKIPPED {where}: {reason}", red=True)
        terminalreporter.line(
            f"{len(unexpected)} unexplained skip(s): the run fails. Install what the tests need "
            '(pip install -e ".[test]"), fix the test, or add the reason with a comment to the allow-list.'
        )
