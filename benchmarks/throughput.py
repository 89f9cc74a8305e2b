"""PPO training throughput: hypo-bench's PPO vs Stable-Baselines3's PPO, in one run.

Same env (a MuJoCo v5 task, dense), same rollout length per env, epochs, minibatch size and number of
envs; both on one torch thread; env steps per second including updates, median of ``--repeats``. Ours
twice: on the MuJoCo vector env (``train.vector_env=native``, the default) and on Gymnasium's
SyncVectorEnv (``sync``), the same numbers either way. Also the raw simulator rate with random actions.

    python benchmarks/throughput.py --repeats 3 --iterations 4
    python benchmarks/throughput.py --task ant --envs 8
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import numpy as np
import torch


def raw_rate(env_id: str, steps: int = 20_000) -> float:
    env = gym.make(env_id)
    env.reset(seed=0)
    env.action_space.seed(0)
    t = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t)


V5_IDS = {"hopper": "Hopper-v5", "walker2d": "Walker2d-v5", "halfcheetah": "HalfCheetah-v5", "ant": "Ant-v5"}


def ours(num_envs: int, rollout: int, iterations: int, minibatch: int, epochs: int, task_name: str = "hopper",
         vector_env: str = "native") -> float:
    from agents.ppo import PPO, PPOConfig
    from hypo_bench.config import TrainConfig
    from hypo_bench.registry import get_domain
    from hypo_bench.training import RunContext, Trainer

    domain = get_domain("mujoco")
    task = domain.task(task_name)
    cfg = PPOConfig(rollout_steps=rollout, minibatch_size=minibatch, update_epochs=epochs, normalize_obs=False)
    total = rollout * num_envs * iterations
    train = TrainConfig(total_steps=total, num_envs=num_envs, reward="dense", eval_every=10**12,
                        eval_episodes=1, progress=False, tensorboard=False, vector_env=vector_env)
    trainer = Trainer(RunContext(domain, task, "ppo", PPO, cfg, None), train)  # no callbacks: the loop alone
    t = time.perf_counter()
    trainer.train()
    return total / (time.perf_counter() - t)


def sb3(num_envs: int, rollout: int, iterations: int, minibatch: int, epochs: int, task_name: str = "hopper") -> float:
    from stable_baselines3 import PPO as SB3PPO
    from stable_baselines3.common.env_util import make_vec_env

    env = make_vec_env(V5_IDS[task_name], n_envs=num_envs, seed=0)
    model = SB3PPO("MlpPolicy", env, n_steps=rollout, batch_size=minibatch, n_epochs=epochs, device="cpu",
                   seed=0, verbose=0)
    total = rollout * num_envs * iterations
    t = time.perf_counter()
    model.learn(total_timesteps=total)
    return total / (time.perf_counter() - t)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--iterations", type=int, default=4, help="PPO iterations per measurement")
    p.add_argument("--minibatch", type=int, default=64)
    p.add_argument("--epochs", type=int, default=10)
    p.add_argument("--envs", type=int, nargs="+", default=[1, 8])
    p.add_argument("--task", choices=sorted(V5_IDS), default="hopper", help="the MuJoCo task (default hopper)")
    args = p.parse_args()
    torch.set_num_threads(1)
    print(f"raw {V5_IDS[args.task]} random-action steps/s: {raw_rate(V5_IDS[args.task]):,.0f}")
    print(f"settings: batch 2048 per iteration, minibatch {args.minibatch}, {args.epochs} epochs, "
          f"{args.iterations} iterations, median of {args.repeats}")
    print(f"{'envs':>4} {'ours SPS':>10} {'ours sync':>10} {'SB3 SPS':>10} {'ratio':>7} {'sync ratio':>10}")
    for n in args.envs:
        rollout = 2048 // n
        a, s, b = [], [], []
        for _ in range(args.repeats):  # interleaved, so drifts in machine load hit all three
            a.append(ours(n, rollout, args.iterations, args.minibatch, args.epochs, args.task))
            s.append(ours(n, rollout, args.iterations, args.minibatch, args.epochs, args.task, vector_env="sync"))
            b.append(sb3(n, rollout, args.iterations, args.minibatch, args.epochs, args.task))
        ma, ms, mb = statistics.median(a), statistics.median(s), statistics.median(b)
        print(f"{n:>4} {ma:>10,.0f} {ms:>10,.0f} {mb:>10,.0f} {ma / mb:>7.2f} {ms / mb:>10.2f}")


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
