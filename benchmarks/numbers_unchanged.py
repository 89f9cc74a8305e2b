"""Fingerprint a fixed set of short runs, so a refactor can show it left every number where it was.

    python benchmarks/numbers_unchanged.py --out /tmp/before      # on the old code
    python benchmarks/numbers_unchanged.py --out /tmp/after       # on the new code
    python benchmarks/numbers_unchanged.py --compare /tmp/before /tmp/after

Each run goes through the real CLI (``python -m hypo_bench.run``): HYPO on every domain, PPO, BC, GAIL,
POfD and LOGO on Hopper, dense PPO on football, multi-agent HYPO and MAPPO on breakthrough-ma, and the demo
pipeline on Hopper. ``fingerprint.json`` holds every metrics.csv column except the timing ones (wall time,
steps/s), and the demo pipeline's references; ``--compare`` lists every value that differs and exits 1 if any does.
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
from pathlib import Path

TIMING = {"wall_time_s", "charts/SPS"}
PATHS = {"source_run", "versions"}
"""references.json entries that name where and with what the data was made, not what it measured."""
SHORT = ["--no-progress", "--set", "train.eval_every=2048", "--set", "train.eval_episodes=2",
         "--set", "train.tensorboard=false"]
RUNS: dict[str, list[str]] = {
    "mujoco-hypo": ["--domain", "mujoco", "--algo", "hypo", "--steps", "8192"],
    "mujoco-ppo": ["--domain", "mujoco", "--algo", "ppo", "--steps", "8192"],
    "mujoco-gail": ["--domain", "mujoco", "--algo", "gail", "--steps", "8192"],
    "mujoco-pofd": ["--domain", "mujoco", "--algo", "pofd", "--steps", "8192"],
    "mujoco-logo": ["--domain", "mujoco", "--algo", "logo", "--steps", "8192"],
    "mujoco-bc": ["--domain", "mujoco", "--algo", "bc", "--steps", "1000", "--set", "train.eval_every=500",
                  "--set", "train.eval_episodes=2"],
    "mujoco-ppo-dense": ["--domain", "mujoco", "--algo", "ppo", "--reward", "dense", "--steps", "8192"],
    "football-hypo": ["--domain", "football", "--algo", "hypo", "--steps", "8192"],
    "football-ppo-dense": ["--domain", "football", "--algo", "ppo", "--reward", "dense", "--steps", "8192"],
    "uav-hypo": ["--domain", "uav", "--algo", "hypo", "--steps", "4096"],
    "driving-hypo": ["--domain", "driving", "--algo", "hypo", "--steps", "4096"],
    "football-ma-mahypo": ["--domain", "football", "--task", "breakthrough-ma", "--algo", "mahypo", "--steps", "8192"],
    "football-ma-mappo": ["--domain", "football", "--task", "breakthrough-ma", "--algo", "mappo", "--steps", "8192"],
}
DEMOS = ["--domain", "mujoco", "--task", "hopper", "--steps", "4096", "--episodes", "2", "--reference-episodes",
         "2", "--candidate-episodes", "2", "--eval-every", "2048", "--eval-early-until", "0"]


def metrics(run_dir: Path) -> list[dict[str, str]]:
    with open(run_dir / "metrics.csv", newline="") as fh:
        return [{k: v for k, v in row.items() if k not in TIMING} for row in csv.DictReader(fh)]


def make(out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    prints: dict[str, object] = {}
    for name, args in RUNS.items():
        runs = out / "runs" / name
        proc = subprocess.run([sys.executable, "-m", "hypo_bench.run", *args, *SHORT, "--out", str(runs)],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            sys.exit(f"{name} failed: {proc.stderr[-2000:]}")
        (run_dir,) = [p for p in runs.iterdir() if p.is_dir()]
        prints[name] = metrics(run_dir)
        print(f"{name}: {len(prints[name])} rows", flush=True)
    data, runs = out / "demos", out / "demo-runs"
    proc = subprocess.run([sys.executable, "-m", "hypo_bench.demos", *DEMOS, "--out", str(data), "--runs",
                           str(runs)], capture_output=True, text=True)
    if proc.returncode != 0:
        sys.exit(f"demos failed: {proc.stderr[-2000:]}")
    (refs,) = list(data.rglob("references.json"))
    record = json.loads(refs.read_text())
    prints["demos"] = {k: v for k, v in record.items() if k not in PATHS and not k.endswith("command")}
    (out / "fingerprint.json").write_text(json.dumps(prints, indent=1, sort_keys=True) + "\n")
    print(f"wrote {out / 'fingerprint.json'}")


def compare(a: Path, b: Path) -> int:
    left = json.loads((a / "fingerprint.json").read_text())
    right = json.loads((b / "fingerprint.json").read_text())
    for prints in (left, right):
        for key in PATHS:
            prints.get("demos", {}).pop(key, None)
    differences = 0
    for name in sorted(set(left) | set(right)):
        if left.get(name) != right.get(name):
            differences += 1
            print(f"{name}: differs")
            if isinstance(left.get(name), list) and isinstance(right.get(name), list):
                for i, (x, y) in enumerate(zip(left[name], right[name], strict=False)):
                    for key in sorted(set(x) | set(y)):
                        if x.get(key) != y.get(key):
                            print(f"  row {i} {key}: {x.get(key)} vs {y.get(key)}")
    print(f"{len(left)} fingerprints, {differences} differ")
    return 1 if differences else 0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", type=Path, help="folder for the runs and fingerprint.json")
    p.add_argument("--compare", nargs=2, type=Path, metavar=("BEFORE", "AFTER"))
    args = p.parse_args()
    if args.compare:
        return compare(*args.compare)
    if args.out is None:
        p.error("--out or --compare is required")
    make(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
