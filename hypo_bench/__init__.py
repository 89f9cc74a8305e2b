"""hypo-bench: RL from few, imperfect demonstrations in sparse-reward control.

    import hypo_bench
    env = hypo_bench.make("mujoco", "hopper", reward="sparse")
    hypo_bench.domains()      # {"mujoco": Domain(...), ...}
    hypo_bench.algorithms()   # {"ppo": PPO, "hypo": HYPO, ...}
    plan = hypo_bench.make_plan("mujoco", "hopper", "hypo", settings={"train.seed": 1})
    run_dir = hypo_bench.train(plan, out="runs")   # what the CLI, the demo pipeline and sweeps call

Importing the package registers every domain's tasks with Gymnasium under ``hypo_bench/``.
"""

from __future__ import annotations

# Before anything loads numpy: the same BLAS kernels on every x86-64 CPU (hypo_bench/kernels.py).
from hypo_bench.kernels import pin_openblas_core

pin_openblas_core()

from typing import Any  # noqa: E402

import gymnasium as gym  # noqa: E402

__version__ = "0.1.0"
__all__ = ["make", "domains", "algorithms", "make_plan", "train", "__version__"]


def domains() -> dict[str, Any]:
    """Registered domains by name (built-in and third-party, through entry points)."""
    from hypo_bench.registry import registry

    return dict(registry().domains)


def algorithms() -> dict[str, type]:
    """Registered algorithm classes by name."""
    from hypo_bench.registry import registry

    return dict(registry().algorithms)


def make(domain: str, task: str | None = None, reward: str = "sparse", **config: Any) -> gym.Env:
    """Build a task's Gymnasium environment (``task=None``: the domain's default task)."""
    from hypo_bench.registry import get_domain, get_task

    d = get_domain(domain)
    return get_task(d, task).make(reward=reward, **config)


def make_plan(domain: str, task: str | None = None, algo: str | None = None, **kwargs: Any):
    """Resolve a run (:func:`hypo_bench.plan.make_plan`); nothing is written."""
    from hypo_bench.plan import make_plan as _make_plan

    return _make_plan(domain, task, algo, **kwargs)


def train(plan, out: str = "runs", **kwargs: Any):
    """Train a plan into a new run folder and return its path (:func:`hypo_bench.plan.train`)."""
    from hypo_bench.plan import train as _train

    return _train(plan, out, **kwargs)


def _register_all() -> None:
    import domains as _builtin  # noqa: F401  (registers the built-in tasks)
    from hypo_bench.registry import HarnessError, registry

    try:
        registry()  # third-party domains register their tasks too
    except HarnessError:
        pass  # not installed as a distribution: the built-ins are registered anyway


_register_all()
