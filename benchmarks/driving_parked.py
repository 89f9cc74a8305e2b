"""Parked rate of a policy on a parking config: greedy (or uniform-random) over fresh episodes.

    python benchmarks/driving_parked.py --policy PATH.pt --episodes 200 --seed 100000 [--set KEY=VALUE ...]
    python benchmarks/driving_parked.py --policy random --episodes 200 --seed 200000 --set backend=envpool ...

Episodes are seeded ``seed .. seed + episodes - 1`` (the demo pipeline's ``evaluate_fixed``, as its
references are); parked is highway-env's ``_is_success`` at the episode's end (``info["is_success"]``),
on whichever backend ``--set backend=`` names (highway-env by default). ``--set`` takes the task's
``ParkingConfig`` fields, as ``--set env.KEY=VALUE`` does for ``hypo_bench.run``.
"""

from __future__ import annotations

import argparse

import numpy as np

from hypo_bench.config import env_settings, split_overrides


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", default="random", help="a policy file (.pt), or 'random'")
    p.add_argument("--task", default="parking")
    p.add_argument("--episodes", type=int, default=200)
    p.add_argument("--seed", type=int, default=100_000, help="the first episode's seed")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = p.parse_args()
    from hypo_bench.demos import evaluate_fixed
    from hypo_bench.evaluation import random_policy
    from hypo_bench.multiagent import make_task_env
    from hypo_bench.policies import greedy, load_policy
    from hypo_bench.registry import get_domain

    task = get_domain("driving").task(args.task)
    config = env_settings(task, split_overrides(["env." + pair for pair in args.overrides])[2])
    if args.policy == "random":
        env = make_task_env(task, reward="dense", **config)
        policy_fn = random_policy(env.action_space, args.seed)
        env.close()
    else:
        policy_fn = greedy(load_policy(args.policy))
    result = evaluate_fixed(task, policy_fn, args.seed, args.episodes, config)
    parked = int(sum(result.successes))
    print(f"{args.policy} on driving/{args.task} {config or ''}: parked {parked} of {len(result.successes)} "
          f"({parked / len(result.successes):.1%}), mean length {np.mean(result.lengths):.1f} steps, "
          f"seeds {args.seed}-{args.seed + args.episodes - 1}")


if __name__ == "__main__":
    main()
