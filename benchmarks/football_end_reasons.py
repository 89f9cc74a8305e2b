"""How a football policy's episodes end, and how its last shots fare by distance.

    python benchmarks/football_end_reasons.py --policy hypo_bench/data/football/breakthrough/expert.pt \
        [--task breakthrough] [--episodes 300] [--set shot_clean_distance=0.0 ...]

Plays ``--episodes`` greedy episodes (seeds 10,000 + i) of an exported policy or a run checkpoint
on the task (its kwargs, then the ``--set`` overrides) and prints the share of each end: a goal,
the ball out of play, a change of possession to the keeper or a defender (each split by whether
the controlled player had shot), or the time limit; then the goal rate of the episode's last shot
by its distance to the goal. It diagnosed the breakthrough task's finishing (docs/football.md,
"Why these settings").
"""

from __future__ import annotations

import argparse
import collections
import math
from pathlib import Path

import numpy as np

from hypo_bench.config import env_settings, split_overrides


def end_reasons(policy: Path, task: str, episodes: int, **overrides) -> tuple[collections.Counter, list]:
    from domains.football import DOMAIN
    from domains.football.sim import HALF_LENGTH, SHOT
    from hypo_bench.policies import load_policy

    algo = load_policy(policy)
    config = {k: v for k, v in DOMAIN.tasks[task].kwargs.items() if k != "task"}
    env = DOMAIN.make(task, reward="dense", **{**config, **overrides}).unwrapped
    ends: collections.Counter = collections.Counter()
    shots = []  # (distance of the last shot in m, scored)
    for episode in range(episodes):
        obs, _ = env.reset(seed=10_000 + episode)
        shot_from = None
        while True:
            action = int(np.asarray(algo.act(obs[None].astype(np.float32), deterministic=True)[0]).item())
            owner = env.sim.owner
            if owner is not None and owner.team == 0 and action == SHOT:
                shot_from = math.hypot(HALF_LENGTH - owner.x, owner.y)
            obs, _, terminated, truncated, info = env.step(action)
            if terminated or truncated:
                break
        reason = info["end_reason"]
        if reason == "possession_change":
            reason += ":keeper" if env.sim.owner.index == 0 else ":defender"
        if reason != "goal" and shot_from is not None:
            reason += " (after a shot)"
        ends[reason] += 1
        if shot_from is not None:
            shots.append((shot_from, info["end_reason"] == "goal"))
    return ends, shots


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--policy", required=True, help="exported policy (expert.pt) or a run checkpoint")
    p.add_argument("--task", default="breakthrough")
    p.add_argument("--episodes", type=int, default=300)
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    args = p.parse_args()
    from domains.football import DOMAIN
    # the CLI's own parser, typed by the task's FootballConfig
    overrides = env_settings(DOMAIN.task(args.task), split_overrides(["env." + pair for pair in args.overrides])[2])
    ends, shots = end_reasons(Path(args.policy), args.task, args.episodes, **overrides)
    print(f"{args.task} {overrides or ''}: {args.episodes} episodes")
    for reason, count in ends.most_common():
        print(f"  {reason:42s} {count / args.episodes:6.1%}")
    if shots:
        d = np.array(shots, dtype=float)
        for lo, hi in ((0, 8), (8, 12), (12, 16), (16, 20), (20, 30), (30, 120)):
            m = (d[:, 0] >= lo) & (d[:, 0] < hi)
            if m.any():
                print(f"  last shot from {lo:>2}-{hi:<3} m: {int(m.sum()):4d} episodes, goal rate {d[m, 1].mean():.2f}")


if __name__ == "__main__":
    main()
