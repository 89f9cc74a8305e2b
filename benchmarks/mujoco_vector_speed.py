"""The MuJoCo tasks' env steps per second: the MuJoCo vector env against Gymnasium's SyncVectorEnv of the same
single env, and raw ``mj_step`` with the frame skip (the ceiling), interleaved in one run, median of repeats.

    python benchmarks/mujoco_vector_speed.py --envs 8 --steps 400 --repeats 5
    python benchmarks/mujoco_vector_speed.py --task ant
"""

from __future__ import annotations

import argparse
import statistics
import time

import mujoco
import numpy as np

from domains.mujoco import DOMAIN


def vector_rate(task: str, num_envs: int, steps: int, native: bool) -> float:
    envs = DOMAIN.task(task).make_vector(num_envs, native=native, **DOMAIN.task(task).kwargs)
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    space = envs.single_action_space
    actions = rng.uniform(space.low, space.high, size=(steps, num_envs, *space.shape)).astype(space.dtype)
    start = time.perf_counter()
    for batch in actions:
        envs.step(batch)
    rate = steps * num_envs / (time.perf_counter() - start)
    envs.close()
    return rate


def physics_rate(task: str, steps: int) -> float:
    """``mj_step`` alone on one MjData, frame skip included, no resets."""
    single = DOMAIN.task(task).make().unwrapped._base
    model, data, skip = single.model, mujoco.MjData(single.model), single.frame_skip
    start = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(model, data, nstep=skip)
    return steps / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="hopper", choices=sorted(DOMAIN.tasks))
    parser.add_argument("--envs", type=int, default=8)
    parser.add_argument("--steps", type=int, default=400, help="vector steps per measurement")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    native, sync, raw = [], [], []
    for _ in range(args.repeats):  # interleaved, so drifts in machine load hit all three
        native.append(vector_rate(args.task, args.envs, args.steps, native=True))
        sync.append(vector_rate(args.task, args.envs, args.steps, native=False))
        raw.append(physics_rate(args.task, args.steps * args.envs))
    n, s, r = (statistics.median(x) for x in (native, sync, raw))
    print(f"{args.task}, {args.envs} envs, random actions, median of {args.repeats}: vector env {n:,.0f} steps/s, "
          f"SyncVectorEnv {s:,.0f} ({n / s:.2f}x), raw mj_step {r:,.0f} (vector env at {n / r:.0%} of it)")


if __name__ == "__main__":
    main()
