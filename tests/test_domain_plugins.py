"""Third-party domains: the example package end to end (check_domain, run, demos, a run on its demos),
the skeleton that new_domain writes, and broken plugins reported with their reason."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT

from hypo_bench import registry as reg
from hypo_bench import run as run_cli
from hypo_bench.testing import check_domain

EXAMPLE = ROOT / "examples" / "pendulum_sparse"


def _pip_target(package: Path, target: Path) -> None:
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
                    "--target", str(target), str(package)], check=True)


@pytest.fixture
def on_path(monkeypatch):
    """Put folders on sys.path (as an installed package would be) with a fresh registry."""
    def add(folder: Path) -> None:
        monkeypatch.syspath_prepend(str(folder))
        reg.registry.cache_clear()

    yield add
    reg.registry.cache_clear()


def test_the_example_package_end_to_end(tmp_path, on_path):
    site = tmp_path / "site"
    _pip_target(EXAMPLE, site)
    on_path(site)
    domain = reg.get_domain("pendulum")
    assert reg.registry().origins["domain pendulum"] == "hypo-bench-pendulum-sparse"
    check_domain(domain)
    assert "[from hypo-bench-pendulum-sparse]" in run_cli.list_registered()
    tiny = ["--num-envs", "2", "--set", "rollout_steps=64", "--set", "minibatch_size=64", "--set", "update_epochs=1",
            "--set", "train.eval_episodes=1", "--set", "train.eval_every=128", "--no-progress"]
    runs = tmp_path / "runs"
    assert run_cli.main(["--domain", "pendulum", "--algo", "ppo", "--reward", "dense", "--steps", "512",
                         "--set", "train.snapshot_policies=true", *tiny, "--out", str(runs)]) == 0
    (expert_run,) = runs.iterdir()
    from hypo_bench import demos

    data = tmp_path / "data"
    assert demos.main(["--domain", "pendulum", "--expert-run", str(expert_run), "--out", str(data), "--episodes", "2",
                       "--reference-episodes", "3", "--candidates", "2", "--candidate-episodes", "2"]) == 0
    refs = json.loads((data / "pendulum" / "swingup" / "references.json").read_text())
    assert refs["demo_episodes"] == 2 and refs["versions"]["gymnasium"]
    out = tmp_path / "hypo"
    assert run_cli.main(["--domain", "pendulum", "--algo", "hypo", "--steps", "256", *tiny,
                         "--set", "guider_pretrain_steps=5", "--demos", str(data / "pendulum" / "swingup" / "demos"),
                         "--out", str(out)]) == 0
    summary = json.loads(next(out.iterdir()).joinpath("summary.json").read_text())
    assert summary["demos"]["episodes_used"] == 2


def test_the_skeleton_passes_check_domain_as_written(tmp_path, on_path, capsys):
    from hypo_bench import new_domain

    assert new_domain.main(["mytask", "--dir", str(tmp_path / "src")]) == 0
    package = tmp_path / "src" / "mytask"
    assert (package / "pyproject.toml").is_file() and (package / "tests" / "test_mytask_domain.py").is_file()
    site = tmp_path / "site"
    _pip_target(package, site)
    on_path(site)
    check_domain(reg.get_domain("mytask"))
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(package / "tests")],
                          capture_output=True, text=True, cwd=tmp_path, timeout=300,
                          env={**__import__("os").environ, "PYTHONPATH": str(site)})
    assert proc.returncode == 0, proc.stdout[-2000:]
    assert new_domain.main(["mytask", "--dir", str(tmp_path / "src")]) == 2  # never overwrites
    assert new_domain.main(["My-Task"]) == 2
    assert capsys.readouterr().err.count("error:") == 2


BROKEN_MODULE = '''
from domains.base import Domain, Task

def _task(name):
    return Task(name=name, env_name="SameId", entry_point="gymnasium.envs.classic_control:CartPoleEnv")

DUPLICATE = Domain(name="twins", tasks={"a": _task("a"), "b": _task("b")}, default_task="a")
NOT_A_DOMAIN = 42
'''


def test_broken_plugins_are_listed_with_their_reason_and_the_rest_works(tmp_path, on_path, capsys):
    (tmp_path / "broken_plugin.py").write_text(BROKEN_MODULE)
    dist = tmp_path / "broken_plugin-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: broken-plugin\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text(
        "[hypo_bench.domains]\nmissing = no_such_module_anywhere:DOMAIN\nnumber = broken_plugin:NOT_A_DOMAIN\n"
        "twins = broken_plugin:DUPLICATE\n")
    on_path(tmp_path)
    unavailable = reg.registry().unavailable
    assert "ModuleNotFoundError" in unavailable["domain missing"]
    assert "not a Domain" in unavailable["domain number"]
    assert "used twice" in unavailable["domain twins"]
    listing = run_cli.list_registered()
    assert "domain missing [from broken-plugin]" in listing and "is broken" in listing
    assert "mujoco" in reg.registry().domains  # the others keep working
    for name in ("missing", "number", "twins"):
        assert run_cli.main(["--domain", name, "--out", str(tmp_path / "x")]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "the package 'broken-plugin' that registers it is broken" in err[0], err
    # A built-in domain that fails to load is a missing extra, and the advice says which.
    reg.registry().origins["domain missing"] = reg.PROJECT
    assert "install its extra: pip install -e \".[missing]\"" in reg.advice("domain", "missing")
