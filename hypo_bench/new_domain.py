"""``python -m hypo_bench.new_domain NAME [--dir DIR]``: write a skeleton domain package.

The skeleton is a complete, installable package that passes ``hypo_bench.testing.check_domain`` as
written: a one-dimensional "reach the goal" task with a sparse reward (+1 on arrival) and a dense
one (progress toward the goal), its settings dataclass, a ``Domain`` with one task, the entry point
in ``pyproject.toml`` and a test. Replace the env with your own (docs/adding-a-domain.md), then
``pip install -e DIR/NAME`` and ``python -m hypo_bench.run --domain NAME``.
"""

from __future__ import annotations

import argparse
import keyword
import re
import sys
from pathlib import Path

from hypo_bench.registry import HarnessError

PYPROJECT = '''[build-system]
requires = ["setuptools>=61"]
build-backend = "setuptools.build_meta"

[project]
name = "hypo-bench-{name}"
version = "0.1.0"
description = "The {name} domain for hypo-bench"
requires-python = ">=3.11"
dependencies = ["gymnasium>=1.0", "numpy"]

[tool.setuptools]
py-modules = ["{module}"]

[project.entry-points."hypo_bench.domains"]
{name} = "{module}:DOMAIN"
'''

MODULE = '''"""The {name} domain for hypo-bench (made by ``python -m hypo_bench.new_domain {name}``).

One task, ``reach``: a point on a line, actions move it, the goal is at ``goal``. Sparse reward: +1 on
the step it arrives (the episode then terminates, ``is_success`` True); dense reward: the distance
gained toward the goal that step, plus the same +1 on arrival. Replace ``ReachEnv`` with your own
environment; keep what the contract asks (docs/adding-a-domain.md): ``reward="sparse"|"dense"``, both
rewards in every step's ``info``, ``is_success`` on the last step, seeding through ``reset(seed=...)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from domains.base import Domain, DomainError, Preset, Task, check_reward_setting, sparse_setting


@dataclass
class ReachConfig:
    """Settings of the reach task (``--set env.KEY=VALUE``)."""

    goal: float = 1.0
    """Position of the goal (the start is drawn in [-0.1, 0.1])."""
    tolerance: float = sparse_setting(0.05)
    """Distance at which the point counts as arrived."""
    max_episode_steps: int = 100
    """Time limit in steps (truncation)."""


class ReachEnv(gym.Env):
    """A point on a line moved by actions in [-1, 1] (0.05 per step at full action)."""

    metadata = {{"render_modes": []}}

    def __init__(self, reward: str = "sparse", goal: float = 1.0, tolerance: float = 0.05,
                 max_episode_steps: int = 100):
        check_reward_setting(reward)
        if tolerance <= 0 or max_episode_steps <= 0:
            raise DomainError("tolerance and max_episode_steps must be positive")
        self.reward_setting, self.goal, self.tolerance = reward, float(goal), float(tolerance)
        self.max_episode_steps = int(max_episode_steps)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (2,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self._x, self._steps = 0.0, 0

    def _obs(self) -> np.ndarray:
        return np.array([self._x, self.goal - self._x], dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._x, self._steps = float(self.np_random.uniform(-0.1, 0.1)), 0
        return self._obs(), {{}}

    def step(self, action):
        before = abs(self.goal - self._x)
        self._x += 0.05 * float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0))
        self._steps += 1
        arrived = abs(self.goal - self._x) <= self.tolerance
        sparse = 1.0 if arrived else 0.0
        dense = (before - abs(self.goal - self._x)) + sparse
        truncated = not arrived and self._steps >= self.max_episode_steps
        info = {{"sparse_reward": sparse, "dense_reward": float(dense)}}
        if arrived or truncated:
            info["is_success"] = bool(arrived)
        return self._obs(), sparse if self.reward_setting == "sparse" else float(dense), arrived, truncated, info


DOMAIN = Domain(
    name="{name}",
    description="{name}: reach a goal on a line (sparse +1 on arrival) -- a hypo-bench domain skeleton",
    tasks={{
        "reach": Task(name="reach", env_name="{env_name}Reach", entry_point="{module}:ReachEnv",
                      description="a point reaches a goal; +1 on arrival", config_class=ReachConfig),
    }},
    default_task="reach",
    presets=(Preset("train.total_steps", 50_000, "a point on a line is learned in 50k steps"),),
    simulator_packages=("gymnasium",),
)
'''

TEST = '''"""The {name} domain meets the hypo-bench contract (Gymnasium's checker, both rewards, seeding)."""

from {module} import DOMAIN

from hypo_bench.testing import check_domain


def test_the_domain_meets_the_contract():
    check_domain(DOMAIN)
'''


def write_skeleton(name: str, directory: Path) -> Path:
    """Write the skeleton package ``directory/name``; returns its folder."""
    if not re.fullmatch(r"[a-z][a-z0-9_]*", name) or keyword.iskeyword(name):
        raise HarnessError(f"domain name {name!r}: use lower-case letters, digits and _ (a Python identifier)")
    root = directory / name
    if root.exists():
        raise HarnessError(f"{root} already exists (nothing was written)")
    module = f"{name}_domain"
    env_name = "".join(part.capitalize() for part in name.split("_"))
    root.mkdir(parents=True)
    (root / "pyproject.toml").write_text(PYPROJECT.format(name=name, module=module))
    (root / f"{module}.py").write_text(MODULE.format(name=name, module=module, env_name=env_name))
    (root / "tests").mkdir()
    (root / "tests" / f"test_{module}.py").write_text(TEST.format(name=name, module=module))
    return root


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m hypo_bench.new_domain", description=__doc__.split("\n\n")[0])
    p.add_argument("name", help="the domain's name (--domain NAME), a Python identifier")
    p.add_argument("--dir", type=Path, default=Path("."), help="where the package folder goes (default: here)")
    args = p.parse_args(argv)
    try:
        root = write_skeleton(args.name, args.dir)
    except (HarnessError, OSError) as exc:
        print(f"hypo_bench.new_domain: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {root}: pip install -e {root}, then python -m hypo_bench.run --list shows {args.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
