"""A third-party algorithm, installed as a package, registers through the ``hypo_bench.algorithms``
entry point and runs through the real CLI on every domain (README, "Adding an algorithm")."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import SMOKE_DOMAIN_ARGS

from hypo_bench import registry as reg
from hypo_bench import run as run_cli

PLUGIN = Path(__file__).parent / "plugins" / "toy_algo"
DOMAINS = SMOKE_DOMAIN_ARGS


@pytest.fixture(scope="module")
def installed_plugin(tmp_path_factory):
    target = tmp_path_factory.mktemp("site")
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
                    "--target", str(target), str(PLUGIN)], check=True)
    sys.path.insert(0, str(target))
    reg.registry.cache_clear()
    yield target
    sys.path.remove(str(target))
    sys.modules.pop("toy_algo", None)
    reg.registry.cache_clear()


def test_the_plugin_is_found_through_its_entry_point(installed_plugin):
    algorithms = reg.registry().algorithms
    assert "toy" in algorithms and algorithms["toy"].__module__ == "toy_algo"
    assert Path(sys.modules["toy_algo"].__file__).parent == installed_plugin


@pytest.mark.parametrize("domain", sorted(DOMAINS))
def test_the_plugin_trains_through_the_cli_on_every_domain(installed_plugin, domain, tmp_path):
    code = run_cli.main(["--domain", domain, "--algo", "toy", "--reward", "dense", "--steps", "256", "--num-envs", "2",
                         "--set", "train.eval_episodes=1", "--set", "train.tensorboard=false", "--no-progress",
                         *DOMAINS[domain], "--out", str(tmp_path)])
    assert code == 0
    (run_dir,) = tmp_path.iterdir()
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["algo"] == "toy" and summary["total_steps"] == 256
    header = (run_dir / "metrics.csv").read_text().splitlines()[0].split(",")
    assert "toy/mean_reward" in header and "toy/weight_norm" in header
    # Its policy export went into the checkpoint and loads back through the class's own load_policy.
    from hypo_bench.policies import load_policy

    policy = load_policy(run_dir / "checkpoints" / "last.pt")
    assert type(policy).__name__ == "Toy" and float(abs(policy.weights).sum()) > 0
    # A path given as a string (as a script would) loads the same checkpoint.
    assert (load_policy(str(run_dir / "checkpoints" / "last.pt")).weights == policy.weights).all()


def test_an_undeclared_metric_is_an_error_not_a_silent_drop(installed_plugin, tmp_path, capsys):
    code = run_cli.main(["--domain", "mujoco", "--algo", "toy", "--steps", "64", "--num-envs", "2",
                         "--set", "train.eval_episodes=1", "--set", "report_undeclared=true", "--no-progress",
                         "--out", str(tmp_path)])
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("hypo_bench.run: error:") and "toy/undeclared" in err[-1]
