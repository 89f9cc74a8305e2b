"""Goal rate of a uniform-random policy on a football task (how sparse its scoring reward is).

    python benchmarks/football_random.py --task breakthrough --episodes 3000 [--set KEY=VALUE ...]

One env, seeds 0..episodes-1, actions uniform over GRF's 19 (on a multi-agent task, ``breakthrough-ma``
or ``3v1-ma``, one for each agent: the random joint policy); prints the goal rate, its binomial
standard error and the mean episode length. ``--set`` overrides a FootballConfig field
(e.g. ``--set attack_x=-0.1``) to compare difficulty settings.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from hypo_bench.config import env_settings, split_overrides


def goal_rate(task: str, episodes: int, **config) -> tuple[float, float]:
    from domains.football import DOMAIN
    from hypo_bench.multiagent import make_task_env

    env = make_task_env(DOMAIN.task(task), reward="sparse", **config)
    shape = env.action_space.shape  # () or (n_agents,)
    rng = np.random.default_rng(0)
    goals, steps = 0, 0
    for episode in range(episodes):
        env.reset(seed=episode)
        while True:
            action = rng.integers(19, size=shape) if shape else int(rng.integers(19))
            _, _, terminated, truncated, info = env.step(action)
            steps += 1
            if terminated or truncated:
                break
        goals += bool(info.get("is_success"))
    return goals / episodes, steps / episodes


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="breakthrough")
    p.add_argument("--episodes", type=int, default=3000)
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = p.parse_args()
    from domains.football import DOMAIN
    # the CLI's own parser, typed by the task's FootballConfig
    config = env_settings(DOMAIN.task(args.task), split_overrides(["env." + pair for pair in args.overrides])[2])
    rate, length = goal_rate(args.task, args.episodes, **config)
    se = math.sqrt(max(rate * (1 - rate), 1e-12) / args.episodes)
    print(f"{args.task} {config or ''}: goal rate {rate:.4%} (s.e. {se:.4%}) over {args.episodes} episodes, "
          f"mean length {length:.1f} steps")


if __name__ == "__main__":
    main()
