"""The sweep's overhead: N short runs through ``local`` and ``ray`` against N times one run.

    python benchmarks/sweep_overhead.py --runs 4 --steps 20000

Each run is dense PPO on the kinematic UAV (no demos). "one run" is the wall time of one
``python -m hypo_bench.run`` process (median of ``--repeats``), so N x it is what N runs cost one
after another; the sweeps run the same N runs (other seeds) with ``--workers`` processes. On a
machine with W free cores an overhead-free sweep takes N x one / W.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

SETTINGS = ["--set", "env.backend=kinematic", "--set", "train.reward=dense", "--set", "train.tensorboard=false"]


def timed(cmd: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", type=int, default=4)
    p.add_argument("--steps", type=int, default=20_000)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    tmp = Path(tempfile.mkdtemp())
    one = statistics.median(
        timed([sys.executable, "-m", "hypo_bench.run", "--domain", "uav", "--algo", "ppo", "--steps", str(args.steps),
               "--seed", str(100 + k), "--no-progress", "--out", str(tmp / f"one{k}"), *SETTINGS])
        for k in range(args.repeats))
    results = {}
    for backend in ("local", "ray"):
        out = tmp / backend
        results[backend] = timed([sys.executable, "-m", "hypo_bench.sweep", "--tasks", "uav", "--algos", "ppo",
                                  "--seeds", str(args.runs), "--steps", str(args.steps), "--workers",
                                  str(args.workers), "--backend", backend, "--out", str(out), *SETTINGS])
    ideal = args.runs * one / args.workers
    print(f"one run: {one:.1f} s (median of {args.repeats}); {args.runs} runs one after another: "
          f"{args.runs * one:.1f} s; ideal with {args.workers} workers: {ideal:.1f} s")
    for backend, wall in results.items():
        print(f"sweep --backend {backend} --workers {args.workers}: {wall:.1f} s = {wall / ideal:.2f} x ideal, "
              f"{wall / (args.runs * one):.2f} x one after another")
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
