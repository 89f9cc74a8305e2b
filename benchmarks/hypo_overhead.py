"""HYPO's training throughput relative to our PPO with the same PPO settings, in one run.

Same env (sparse Hopper), same rollout (8 envs x 512), minibatch 256, 10 epochs, gamma and lambda;
HYPO adds its discriminator (10 steps) and guider (20 steps) updates per iteration and one guider
forward per env step. Env steps per second including all updates, median of ``--repeats``.

    python benchmarks/hypo_overhead.py --repeats 3 --iterations 4
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time

import torch

from agents.hypo import HYPO, HYPOConfig
from agents.ppo import PPO, PPOConfig
from hypo_bench import presets
from hypo_bench.config import TrainConfig
from hypo_bench.datasets import load_demos_for_run
from hypo_bench.registry import get_domain
from hypo_bench.training import RunContext, Trainer


def measure(algo_cls, config, demos, iterations: int) -> float:
    domain = get_domain("mujoco")
    task = domain.task("hopper")
    total = config.rollout_steps * 8 * iterations
    train = TrainConfig(total_steps=total, num_envs=8, eval_every=10**12, eval_episodes=1, progress=False,
                        tensorboard=False)
    trainer = Trainer(RunContext(domain, task, algo_cls.name, algo_cls, config, None, demos), train)  # no callbacks
    t = time.perf_counter()
    trainer.train()
    return total / (time.perf_counter() - t)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--iterations", type=int, default=4)
    args = p.parse_args()
    torch.set_num_threads(1)
    domain = get_domain("mujoco")
    demos, _, _ = load_demos_for_run(domain, domain.task("hopper"), None, None)
    hypo_cfg = HYPOConfig(**presets.learner_core_values(HYPOConfig))  # as a sparse-reward run gets it
    ppo_fields = {f.name for f in dataclasses.fields(PPOConfig)}
    ppo_cfg = PPOConfig(**{k: v for k, v in dataclasses.asdict(hypo_cfg).items() if k in ppo_fields})
    hypo_cfg = dataclasses.replace(hypo_cfg, guider_pretrain_steps=0)  # one-off cost, not throughput
    a, b = [], []
    for _ in range(args.repeats):
        a.append(measure(PPO, ppo_cfg, None, args.iterations))
        b.append(measure(HYPO, hypo_cfg, demos, args.iterations))
    pa, hb = statistics.median(a), statistics.median(b)
    print(f"PPO (HYPO's settings) {pa:,.0f} steps/s, HYPO {hb:,.0f} steps/s: HYPO costs {100 * (1 - hb / pa):.0f}% "
          f"(median of {args.repeats}, {args.iterations} iterations of 4096 steps)")


if __name__ == "__main__":
    main()
