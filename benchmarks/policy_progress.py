"""How far a MuJoCo policy gets: dense return, forward progress (m), sparse levels and episode length.

    python benchmarks/policy_progress.py --task walker2d hypo_bench/data/mujoco/walker2d/expert.pt \
        runs/x/mujoco-walker2d-hypo-s0-*/checkpoints/last.pt

Each policy file (a policy export or a training checkpoint) acts deterministically for ``--episodes``
episodes (start seeds 500, 501, ...) on the task's default sparse setting; the means are printed. It
tells a policy that scores below the expert because it is slower (fewer metres, fewer levels) from
one that is as fast but pays more for its gait (the dense reward's costs).
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np

from hypo_bench.policies import load_policy


def progress(task: str, path: str, episodes: int) -> dict[str, float]:
    """Mean dense return, x progress, sparse return and length over ``episodes`` deterministic episodes."""
    from domains.mujoco import DOMAIN

    policy = load_policy(path)
    env = DOMAIN.tasks[task].make(reward="dense")
    rows = []
    for episode in range(episodes):
        obs, _ = env.reset(seed=500 + episode)
        dense = sparse = 0.0
        length = 0
        while True:
            action = policy.act(np.asarray(obs, np.float32)[None], deterministic=True).actions[0]
            obs, reward, terminated, truncated, info = env.step(np.clip(action, -1.0, 1.0))
            dense += reward
            sparse += info["sparse_reward"]
            length += 1
            if terminated or truncated:
                break
        rows.append((dense, info["x_progress"], sparse, length))
    env.close()
    dense, x, sparse, length = np.mean(rows, axis=0)
    return {"dense": dense, "x_progress": x, "sparse": sparse, "length": length}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--task", required=True, help="hopper, walker2d, halfcheetah or ant")
    p.add_argument("--episodes", type=int, default=5)
    p.add_argument("policies", nargs="+", help="policy files or checkpoints")
    args = p.parse_args()
    warnings.filterwarnings("ignore")  # HalfCheetah-v5's settotalmass deprecation, once per env
    print(f"{'policy':<70} {'dense':>8} {'x (m)':>7} {'levels':>7} {'length':>7}")
    for path in args.policies:
        r = progress(args.task, path, args.episodes)
        print(f"{path[-70:]:<70} {r['dense']:>8.0f} {r['x_progress']:>7.1f} {r['sparse']:>7.1f} {r['length']:>7.0f}")


if __name__ == "__main__":
    main()
