"""How sparse each MuJoCo task's reward is for a random policy, per sparse setting.

    python benchmarks/mujoco_sparseness.py [--tasks hopper,walker2d,halfcheetah,ant] [--episodes 20]

For each task and setting (levels of 1, 2, 5 and 10 m; the indicator at the task's threshold): the mean
sparse return of uniform random actions, the fraction of episodes with any sparse reward, the mean
and furthest forward progress, and the mean dense return. Reset seeds 1000, 1001, ...; actions from
``action_space.seed(0)``.
"""

from __future__ import annotations

import argparse

import numpy as np

from domains.mujoco import DOMAIN

SETTINGS = {"levels 1 m": {"level_size": 1.0}, "levels 2 m": {"level_size": 2.0}, "levels 5 m": {"level_size": 5.0},
            "levels 10 m": {"level_size": 10.0}, "indicator": {"sparse_mode": "indicator"}}


def measure(task: str, settings: dict, episodes: int) -> dict[str, float]:
    """Random-policy figures of ``task`` under ``settings`` over ``episodes`` episodes."""
    env = DOMAIN.tasks[task].make(**settings)
    env.action_space.seed(0)
    sparse, progress, dense = [], [], []
    for episode in range(episodes):
        env.reset(seed=1000 + episode)
        total = total_dense = 0.0
        while True:
            _, reward, terminated, truncated, info = env.step(env.action_space.sample())
            total += reward
            total_dense += info["dense_reward"]
            if terminated or truncated:
                break
        sparse.append(total)
        progress.append(info["x_progress"])
        dense.append(total_dense)
    env.close()
    return {"sparse": float(np.mean(sparse)), "any": float(np.mean(np.array(sparse) > 0)),
            "progress": float(np.mean(progress)), "furthest": float(np.max(progress)), "dense": float(np.mean(dense))}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--tasks", default="hopper,walker2d,halfcheetah,ant")
    p.add_argument("--episodes", type=int, default=20)
    args = p.parse_args()
    print("| task | setting | sparse return | episodes with reward | progress (m) | furthest (m) | dense return |")
    print("|---|---|---|---|---|---|---|")
    for task in args.tasks.split(","):
        for name, settings in SETTINGS.items():
            m = measure(task, settings, args.episodes)
            print(f"| {task} | {name} | {m['sparse']:.2f} | {100 * m['any']:.0f}% | {m['progress']:.2f} | "
                  f"{m['furthest']:.2f} | {m['dense']:.1f} |", flush=True)


if __name__ == "__main__":
    main()
