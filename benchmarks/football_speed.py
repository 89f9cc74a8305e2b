"""Football simulator throughput: single env, uniform-random actions, with Hopper-v5 for scale.

Rows: the bare simulator step, the Gymnasium view unwrapped (what vector envs step), the same
through ``gymnasium.make`` (checker and order-enforcing wrappers), the PettingZoo core (all
left players acting), and raw Gymnasium Hopper-v5. Actions are pre-drawn so that sampling is
not timed. Median of ``--repeats`` runs of ``--steps`` steps each.

    python benchmarks/football_speed.py --steps 50000 --repeats 3
    python benchmarks/football_speed.py --backend grf --steps 2000 --repeats 1   # the real GRF engine
    python benchmarks/football_speed.py --task breakthrough-ma                    # a multi-agent task

A multi-agent task's rows are its PettingZoo env (every agent acting) and the joint Gymnasium env the
harness trains on (``hypo_bench.multiagent.JointEnv``: one step is one joint step), beside Hopper-v5.

With ``--backend grf`` (gfootball installed: docker/install-grf.sh) the rows are the grf backend's
single-agent env and the stand-in's, unwrapped, on the same task in the same run.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import gymnasium as gym
import numpy as np

import domains  # noqa: F401  (registers hypo_bench/* with Gymnasium)
from domains.football import DOMAIN, make_env, parallel_env


def _rate(fn: Callable[[int], None], steps: int, repeats: int) -> float:
    rates = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn(steps)
        rates.append(steps / (time.perf_counter() - t))
    return statistics.median(rates)


def gym_rate(env: gym.Env, n_actions: int, steps: int, repeats: int, seed: int = 0) -> float:
    """Steps/s of ``env`` under uniform-random actions (resetting at episode ends)."""
    actions = np.random.default_rng(seed).integers(0, n_actions, size=steps).tolist()
    env.reset(seed=seed)

    def run(n: int) -> None:
        for i in range(n):
            _, _, term, trunc, _ = env.step(actions[i])
            if term or trunc:
                env.reset()

    return _rate(run, steps, repeats)


def sim_rate(task: str, steps: int, repeats: int, dynamics: str = "v1") -> float:
    """Steps/s of the bare simulator with the active player acting randomly, teammates scripted."""
    env = make_env(**DOMAIN.task(task).kwargs, dynamics=dynamics)  # the task as benchmarked (its difficulty kwargs)
    sim = env.sim
    acts: list[int | None] = [None] * sim.n_left
    actions = np.random.default_rng(0).integers(0, 19, size=steps).tolist()
    env.reset(seed=0)

    def run(n: int) -> None:
        for i in range(n):
            owner = sim.owner
            k = owner.index if owner is not None and owner.team == 0 else sim.nearest_left_to_ball()
            acts[k] = actions[i]
            sim.step(acts)
            acts[k] = None
            if sim.terminated or sim.truncated:
                sim.reset(i)

    return _rate(run, steps, repeats)


def parallel_rate(task: str, steps: int, repeats: int, dynamics: str = "v1") -> float:
    """Steps/s of the PettingZoo core, every left player acting randomly."""
    env = parallel_env(**DOMAIN.task(task).kwargs, dynamics=dynamics)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    agents = list(env.possible_agents)
    actions = rng.integers(0, 19, size=(steps, len(agents))).tolist()

    def run(n: int) -> None:
        for i in range(n):
            env.step(dict(zip(agents, actions[i], strict=True)))
            if not env.agents:
                env.reset()

    return _rate(run, steps, repeats)


def multi_agent_rows(task: str, steps: int, repeats: int) -> list[tuple[str, float]]:
    """The PettingZoo env of a multi-agent task and the harness's joint env over it, random joint actions."""
    from hypo_bench.multiagent import make_task_env

    spec = DOMAIN.task(task)
    env = spec.make_parallel()
    agents = list(env.possible_agents)
    actions = np.random.default_rng(0).integers(0, 19, size=(steps, len(agents)))
    env.reset(seed=0)

    def run(n: int) -> None:
        for i in range(n):
            env.step(dict(zip(agents, actions[i].tolist(), strict=True)))
            if not env.agents:
                env.reset()

    joint = make_task_env(spec, "sparse")
    joint.reset(seed=0)

    def run_joint(n: int) -> None:
        for i in range(n):
            _, _, term, trunc, _ = joint.step(actions[i])
            if term or trunc:
                joint.reset()

    return [(f"football {task}: PettingZoo env ({len(agents)} agents)", _rate(run, steps, repeats)),
            (f"football {task}: joint env (hypo_bench.multiagent, one joint step)", _rate(run_joint, steps, repeats))]


def hopper_row(steps: int, repeats: int) -> tuple[str, float]:
    """Raw Gymnasium Hopper-v5 under pre-drawn random actions, for scale."""
    hopper = gym.make("Hopper-v5")
    hopper.reset(seed=0)
    hopper.action_space.seed(0)
    h_actions = [hopper.action_space.sample() for _ in range(steps)]

    def hop(n: int) -> None:
        for i in range(n):
            _, _, term, trunc, _ = hopper.step(h_actions[i])
            if term or trunc:
                hopper.reset()

    return "Hopper-v5 raw (gymnasium.make, random actions)", _rate(hop, steps, repeats)


def _print(rows: list[tuple[str, float]]) -> None:
    width = max(len(name) for name, _ in rows)
    print(f"{'env':<{width}}  {'steps/s':>10}")
    print(f"{'-' * width}  {'-' * 10}")
    for name, rate in rows:
        print(f"{name:<{width}}  {rate:>10,.0f}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=50_000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--task", default="breakthrough")
    parser.add_argument("--backend", choices=("standin", "grf"), default="standin")
    parser.add_argument("--dynamics", choices=("v1", "calibrated"), default="v1", help="the stand-in's mechanics")
    args = parser.parse_args(argv)
    if args.backend == "grf":
        kwargs = DOMAIN.task(args.task).kwargs
        rows = [(f"football {args.task}: grf backend (unwrapped)",
                 gym_rate(make_env(**kwargs, backend="grf"), 19, args.steps, args.repeats)),
                (f"football {args.task}: stand-in FootballEnv (unwrapped)",
                 gym_rate(make_env(**kwargs), 19, args.steps, args.repeats))]
        _print(rows)
        print(f"\nstand-in / grf: {rows[1][1] / rows[0][1]:,.0f}x")
        return
    if DOMAIN.task(args.task).multi_agent:
        rows = [*multi_agent_rows(args.task, args.steps, args.repeats), hopper_row(args.steps, args.repeats)]
        _print(rows)
        print(f"\njoint env / Hopper-v5: {rows[1][1] / rows[2][1]:.2f}x")
        return
    dyn, tag = args.dynamics, "" if args.dynamics == "v1" else f" ({args.dynamics})"
    rows = [
        (f"football {args.task}{tag}: simulator step only", sim_rate(args.task, args.steps, args.repeats, dyn)),
        (f"football {args.task}{tag}: FootballEnv (unwrapped)",
         gym_rate(make_env(**DOMAIN.task(args.task).kwargs, dynamics=dyn), 19, args.steps, args.repeats)),
        (f"football {args.task}{tag}: gymnasium.make (checker wrappers)",
         gym_rate(gym.make(f"hypo_bench/Football{'Breakthrough' if args.task == 'breakthrough' else '3v1'}-v0",
                           dynamics=dyn), 19, args.steps, args.repeats)),
        (f"football {args.task}{tag}: PettingZoo core (4 agents)",
         parallel_rate(args.task, args.steps, args.repeats, dyn)),
    ]
    rows.append(hopper_row(args.steps, args.repeats))
    _print(rows)
    target = rows[1][1]
    print(f"\ntarget >= 20,000 steps/s (FootballEnv): {'met' if target >= 20_000 else 'NOT met'}")


if __name__ == "__main__":
    main()
