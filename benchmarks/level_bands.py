"""Which normalized scores each sparse level count gives, from runs' evaluations.

    python benchmarks/level_bands.py runs/hopper/mujoco-hopper-* runs/densecore/mujoco-hopper-*

Every evaluation row of every run's metrics.csv whose episodes all reached the same number of levels
(an integer mean sparse return) and all ran to the time limit is grouped by that count; per count it
prints the evaluations and the least, median and greatest normalized score. A sparse reward that
pays whole levels leaves a policy nothing to gain between two level marks: this shows where those
marks fall on the normalized scale.
"""

from __future__ import annotations

import argparse
import csv
import math
from collections import defaultdict
from pathlib import Path


def level_bands(run_dirs: list[Path], episode_steps: int) -> dict[int, list[float]]:
    """Normalized scores of the full-length evaluations, by the level count all their episodes reached."""
    bands: dict[int, list[float]] = defaultdict(list)
    for run in run_dirs:
        with open(run / "metrics.csv", newline="") as fh:
            for row in csv.DictReader(fh):
                levels, score = float(row["eval/sparse_return"]), float(row["eval/normalized_score"])
                full_length = float(row["eval/episode_length"]) == episode_steps
                if math.isfinite(score) and levels == int(levels) and full_length:
                    bands[int(levels)].append(score)
    return dict(sorted(bands.items()))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("runs", nargs="+", type=Path, help="run folders (each with a metrics.csv)")
    parser.add_argument("--episode-steps", type=int, default=1000, help="the task's time limit")
    args = parser.parse_args()
    print(f"{'levels':>6}  {'evaluations':>11}  {'least':>6}  {'median':>6}  {'greatest':>8}")
    for levels, scores in level_bands(args.runs, args.episode_steps).items():
        scores.sort()
        print(f"{levels:6d}  {len(scores):11d}  {scores[0]:6.1f}  {scores[len(scores) // 2]:6.1f}  {scores[-1]:8.1f}")


if __name__ == "__main__":
    main()
