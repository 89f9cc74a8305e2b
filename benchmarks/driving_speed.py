"""Driving domain: random-action speed per setting, random-policy references, and the task choice.

    python benchmarks/driving_speed.py [--seconds 10] [--repeats 3] [--episodes 50] [--parts speed,random,candidates]
    python benchmarks/driving_speed.py --parts vector      # the envpool backend against highway-env, 8 envs

Four parts, printed as tables:

* ``speed``: env steps/s with uniform-random actions (resets included, one process) for each driving
  task under a few settings (simulation and policy frequency, vehicle count, rendering: an
  ``rgb_array`` frame drawn after every step, or highway-env's rendered ``GrayscaleObservation``
  instead of its ``Kinematics`` one, which needs no drawing), and the raw highway-env envs through
  ``gymnasium.make`` (no adapter) for the adapter's cost. Raw Gymnasium Hopper-v5 is measured for 3 s
  right before every row of every repeat (the load of a shared machine drifts within minutes); each
  rate is the median over the repeats, with its median ratio to the Hopper rate measured beside it.
  Agent steps/s and simulated seconds per wall second differ by the policy frequency.
* ``random``: per task (and a few settings), over ``--episodes`` seeded episodes of a uniform-random
  policy: mean sparse return, the fraction of episodes with any positive sparse reward, success and
  crash rates, mean dense return (the task's ``random`` reference) and mean length. Also trivial
  policies (each constant action; parking: full throttle straight ahead) and, on ``highway``, a
  scripted driver (keeps a gap, overtakes when the next lane is free) to show arrival is reachable.
* ``candidates``: three discrete highway-env tasks (merge-v0, highway-fast-v0,
  roundabout-v0) under their own success notions (merge: past the ramp, x > 370 m, no crash;
  highway-fast: its 30 s without a crash; roundabout: onto its exit road within its 11 s, no crash),
  for a random policy and each constant action: why ``highway`` asks for an arrival distance.
* ``vector`` (not in the default ``--parts``): ``parking`` with walls on 8 envs, envpool's pool
  (``env.backend=envpool``) against the highway-env adapter's SyncVectorEnv, each through the harness's
  vector env.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from _speed import hopper_rate, random_action_rate

# (label, task, settings, draw a frame after every step)
SPEED_SETTINGS: list[tuple[str, str, dict[str, Any], bool]] = [
    ("default (sim 15 Hz, policy 5 Hz, 0 parked)", "parking", {}, False),
    ("simulation_frequency=5", "parking", {"simulation_frequency": 5}, False),
    ("simulation_frequency=30", "parking", {"simulation_frequency": 30}, False),
    ("policy_frequency=1", "parking", {"policy_frequency": 1}, False),
    ("vehicles_count=10 (parking-parked)", "parking", {"vehicles_count": 10}, False),
    ("render rgb_array every step", "parking", {}, True),
    ("default (sim 5 Hz, policy 1 Hz, 20 vehicles)", "highway", {}, False),
    ("simulation_frequency=15 (highway-v0's)", "highway", {"simulation_frequency": 15}, False),
    ("simulation_frequency=10, policy_frequency=2", "highway", {"simulation_frequency": 10, "policy_frequency": 2},
     False),
    ("vehicles_count=10", "highway", {"vehicles_count": 10}, False),
    ("vehicles_count=50 (highway-v0's)", "highway", {"vehicles_count": 50}, False),
    ("observation GrayscaleObservation (rendered)", "highway",
     {"highway_config": {"observation": {"type": "GrayscaleObservation", "observation_shape": (128, 64),
                                         "stack_size": 4, "weights": [0.2989, 0.5870, 0.1140]}}}, False),
    ("render rgb_array every step", "highway", {}, True),
]
RAW_IDS = ("parking-v0", "highway-fast-v0", "merge-v0", "roundabout-v0")
HOPPER_SECONDS = 3.0
"""Seconds of raw Hopper-v5 measured right before each row (its ratio is to that rate)."""

# (task, label, settings) for the random-policy references; trivial and scripted policies run on each too
RANDOM_SETTINGS: list[tuple[str, str, dict[str, Any]]] = [
    ("parking", "default: duration 20 s, no walls", {}),
    ("parking", "add_walls=True (highway-env's)", {"add_walls": True}),
    ("parking", "duration=100 (highway-env's)", {"duration": 100.0}),
    ("parking", "vehicles_count=10", {"vehicles_count": 10}),
    ("highway", "default: 20 vehicles, sim 5 Hz", {}),
    ("highway", "vehicles_count=10", {"vehicles_count": 10}),
    ("highway", "simulation_frequency=15", {"simulation_frequency": 15}),
]
ARRIVAL_ALTERNATIVES = (700.0, 800.0)
"""Other arrival distances (m) whose success rate the highway rows report (arrival_distance is a sparse setting)."""


def _quiet_highway_env() -> None:
    import warnings

    import highway_env  # noqa: F401  (registers its Gymnasium ids)

    os.environ.setdefault("SDL_VIDEODRIVER", "offscreen")  # frames without a display, and no SDL error line
    warnings.filterwarnings("ignore", message=".*out of date.*")  # merge-v0 and roundabout-v0 have a v1


def driving_env(task: str, render: bool = False, **settings: Any) -> gym.Env:
    from domains.driving import DOMAIN

    return DOMAIN.make(task, reward="dense", render_mode="rgb_array" if render else None, **settings)


def measure_speed(seconds: float, repeats: int, tasks: tuple[str, ...] = ("parking", "highway")) -> None:
    _quiet_highway_env()
    rows = [(f"{task}: {label}", lambda t=task, s=settings, r=render: driving_env(t, r, **s), render)
            for label, task, settings, render in SPEED_SETTINGS if task in tasks]
    # the raw envs (the adapter's overhead; the discrete candidates go with highway)
    raw = [i for i in RAW_IDS if ("parking" if i == "parking-v0" else "highway") in tasks]
    rows += [(f"raw highway-env {i} (gymnasium.make)", lambda i=i: gym.make(i), False) for i in raw]
    rates: dict[str, list[float]] = {name: [] for name, _, _ in rows}
    ratios: dict[str, list[float]] = {name: [] for name, _, _ in rows}
    hopper: list[float] = []
    for _ in range(repeats):  # interleaved, and Hopper right before each row: the machine's load drifts
        for name, make, render in rows:
            hopper.append(hopper_rate(min(seconds, HOPPER_SECONDS)))
            rate = random_action_rate(make(), seconds, warmup=5, render=render, check_every=1)[0]
            rates[name].append(rate)
            ratios[name].append(rate / hopper[-1])
    print(f"\nHopper-v5 raw: {statistics.median(hopper):,.0f} steps/s (median of {len(hopper)}, one before each "
          f"row of each repeat; {min(hopper):,.0f}-{max(hopper):,.0f})")
    print(f"{'setting':<62} {'steps/s':>8} {'range':>11} {'x Hopper':>9}")
    for name, _, _ in rows:
        r = rates[name]
        print(f"{name:<62} {statistics.median(r):>8.1f} {min(r):>5.0f}-{max(r):<5.0f} "
              f"{statistics.median(ratios[name]):>9.4f}", flush=True)


VECTOR_ENVS = 8
"""Envs of the ``vector`` part's vector envs (the training loop's default)."""


def vector_rate(envs: gym.vector.VectorEnv, seconds: float) -> float:
    """Env steps/s (all envs) of a vector env under pre-drawn uniform-random actions, autoresets included."""
    envs.reset(seed=0)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (256, envs.num_envs, 2)).astype(np.float32)
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        for k in range(32):
            envs.step(actions[(n + k) % 256])
        n += 32
    elapsed = time.perf_counter() - start
    envs.close()
    return n * envs.num_envs / elapsed


def measure_vector(seconds: float, repeats: int) -> None:
    """``parking`` with walls (what envpool serves), 8 envs: the envpool backend's pool against Gymnasium's
    SyncVectorEnv of the highway-env adapter, interleaved, with Hopper-v5 before each row."""
    from domains.driving import DOMAIN

    _quiet_highway_env()
    task = DOMAIN.task("parking")
    rows = {"highway-env (SyncVectorEnv of the adapter)": lambda: task.make_vector(VECTOR_ENVS, add_walls=True),
            "envpool (env.backend=envpool)": lambda: task.make_vector(VECTOR_ENVS, backend="envpool", add_walls=True)}
    rates: dict[str, list[float]] = {name: [] for name in rows}
    hopper = []
    for _ in range(repeats):
        for name, make in rows.items():
            hopper.append(hopper_rate(min(seconds, HOPPER_SECONDS)))
            rates[name].append(vector_rate(make(), seconds))
    base = statistics.median(rates[next(iter(rows))])
    print(f"\nparking, add_walls=true, {VECTOR_ENVS} envs, random actions (Hopper-v5 raw: "
          f"{statistics.median(hopper):,.0f} steps/s, median of {len(hopper)})")
    print(f"{'vector env':<48} {'steps/s':>9} {'range':>15} {'x highway-env':>14}")
    for name, r in rates.items():
        print(f"{name:<48} {statistics.median(r):>9,.0f} {min(r):>7,.0f}-{max(r):<7,.0f} "
              f"{statistics.median(r) / base:>14.1f}", flush=True)


# ----------------------------------------------------------------------------------------- policies
Policy = Callable[[gym.Env, np.random.Generator], Any]


def random_policy(env: gym.Env, rng: np.random.Generator) -> Any:
    space = env.action_space
    if isinstance(space, gym.spaces.Discrete):
        return int(rng.integers(space.n))
    return rng.uniform(space.low, space.high).astype(space.dtype)


def constant(action: Any) -> Policy:
    return lambda env, rng: action


def scripted_driver(env: gym.Env, rng: np.random.Generator) -> int:
    """A simple highway driver: faster while the gap ahead is long, else overtake into a freer lane, else slow."""
    base = env.unwrapped.highway_env
    ego, road = base.vehicle, base.road
    lane = ego.lane_index

    def gaps(index):
        front, rear = road.neighbour_vehicles(ego, index)
        ahead = ego.lane_distance_to(front) if front else np.inf
        behind = -ego.lane_distance_to(rear) if rear else np.inf
        return ahead, behind, (front.speed if front else np.inf)

    ahead, _, front_speed = gaps(lane)
    if ahead > 20 + 3 * max(ego.speed - front_speed, 0):
        return 3  # FASTER
    best = None
    for action, side in ((2, 1), (0, -1)):  # right first
        index = (lane[0], lane[1], lane[2] + side)
        if 0 <= index[2] < len(road.network.graph[lane[0]][lane[1]]):
            a2, b2, _ = gaps(index)
            if a2 > ahead + 10 and a2 > 20 and b2 > 12 and (best is None or a2 > best[1]):
                best = (action, a2)
    if best:
        return best[0]
    return 4 if ahead < 20 else 1  # SLOWER, else IDLE


def episode_stats(env: gym.Env, policy: Policy, episodes: int, seed: int = 0) -> dict[str, float]:
    """Per-episode means over seeds ``seed .. seed+episodes-1`` (the env's own sparse/dense/success/crash)."""
    rng = np.random.default_rng(seed)
    keys = ("sparse", "positive", "success", "crash", "dense", "length", *(f"at{d:.0f}" for d in ARRIVAL_ALTERNATIVES))
    rows: dict[str, list[float]] = {k: [] for k in keys}
    for episode in range(episodes):
        env.reset(seed=seed + episode)
        sparse = dense = 0.0
        positive = False
        steps = 0
        farthest = 0.0
        while True:
            _, _, terminated, truncated, info = env.step(policy(env, rng))
            steps += 1
            sparse += info["sparse_reward"]
            dense += info["dense_reward"]
            positive = positive or info["sparse_reward"] > 0
            farthest = max(farthest, info.get("distance", 0.0))
            if terminated or truncated:
                break
        for key, value in (("sparse", sparse), ("positive", positive), ("success", info["is_success"]),
                           ("crash", info["crashed"]), ("dense", dense), ("length", steps)):
            rows[key].append(float(value))
        for d in ARRIVAL_ALTERNATIVES:
            rows[f"at{d:.0f}"].append(float(farthest >= d and not info["crashed"]))
    env.close()
    out = {k: float(np.mean(v)) for k, v in rows.items()}
    out["dense_se"] = float(np.std(rows["dense"]) / np.sqrt(episodes))
    return out


def _row(label: str, episodes: int, st: dict[str, float], arrival: bool) -> str:
    alt = " ".join(f"{st[f'at{d:.0f}']:>7.2f}" for d in ARRIVAL_ALTERNATIVES) if arrival else ""
    return (f"{label:<56} {episodes:>4} {st['sparse']:>7.3f} {st['positive']:>6.2f} {st['success']:>6.2f} "
            f"{st['crash']:>6.2f} {st['dense']:>9.2f} +-{st['dense_se']:<6.2f} {st['length']:>6.1f} {alt}")


HEADER = (f"{'task: policy (setting)':<56} {'eps':>4} {'sparse':>7} {'any>0':>6} {'succ':>6} {'crash':>6} "
          f"{'dense':>9} {'(s.e.)':<8} {'length':>6} "
          + " ".join(f"{f'succ@{d:.0f}':>7}" for d in ARRIVAL_ALTERNATIVES) + " (highway)")
ACTION_NAMES = ("LANE_LEFT", "IDLE", "LANE_RIGHT", "FASTER", "SLOWER")


def measure_random(episodes: int, tasks: tuple[str, ...] = ("parking", "highway")) -> None:
    _quiet_highway_env()
    print(f"\n{HEADER}")
    few = max(episodes // 2, 1)
    for task, label, settings in RANDOM_SETTINGS:
        if task not in tasks:
            continue
        policies: list[tuple[str, Policy, int]] = [("random", random_policy, episodes)]
        if task == "parking":
            policies.append(("full throttle straight", constant(np.array([1.0, 0.0], np.float32)), few))
            policies.append(("standing still", constant(np.zeros(2, np.float32)), few))
        else:
            policies += [(f"always {name}", constant(a), few) for a, name in enumerate(ACTION_NAMES)]
            policies.append(("scripted driver", scripted_driver, few))
        for name, policy, n in policies:
            st = episode_stats(driving_env(task, **settings), policy, n)
            print(_row(f"{task}: {name} ({label})", n, st, task == "highway"), flush=True)


# --------------------------------------------------------------------------------------- candidates
def _candidate_success(env_id: str, base: Any, terminated: bool, truncated: bool) -> bool:
    if base.vehicle.crashed:
        return False
    if env_id == "merge-v0":
        return bool(base.vehicle.position[0] > 370)
    if env_id == "roundabout-v0":  # the ego's route leads to the north exit: nx -> nxs -> nxr
        return base.vehicle.lane_index[0] in ("nx", "nxs")
    return bool(truncated)  # highway-fast-v0: survived its duration


def candidate_stats(env_id: str, policy: Policy, episodes: int) -> tuple[float, float, float]:
    """(success rate, crash rate, mean length) of a raw highway-env task under ``policy``."""
    env = gym.make(env_id)
    rng = np.random.default_rng(0)
    success = crash = steps = 0
    for episode in range(episodes):
        env.reset(seed=episode)
        while True:
            _, _, terminated, truncated, _ = env.step(policy(env, rng))
            steps += 1
            if terminated or truncated:
                break
        base = env.unwrapped
        success += _candidate_success(env_id, base, terminated, truncated)
        crash += bool(base.vehicle.crashed)
    env.close()
    return success / episodes, crash / episodes, steps / episodes


def measure_candidates(episodes: int) -> None:
    _quiet_highway_env()
    few = max(episodes // 2, 1)
    print(f"\n{'candidate: policy':<40} {'eps':>4} {'success':>8} {'crash':>6} {'length':>7}")
    for env_id in ("merge-v0", "highway-fast-v0", "roundabout-v0"):
        rows = [("random", random_policy, episodes)]
        rows += [(f"always {a}", constant(a), few) for a in range(5)]
        for label, policy, n in rows:
            s, c, length = candidate_stats(env_id, policy, n)
            print(f"{env_id + ': ' + label:<40} {n:>4} {s:>8.2f} {c:>6.2f} {length:>7.1f}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="measuring time per setting and repeat")
    parser.add_argument("--repeats", type=int, default=3, help="rounds of the speed table (each measures every row)")
    parser.add_argument("--episodes", type=int, default=50, help="random-policy episodes per row (others: half)")
    parser.add_argument("--parts", default="speed,random,candidates")
    parser.add_argument("--tasks", default="parking,highway", help="tasks of the speed and random parts")
    args = parser.parse_args()
    from importlib import metadata

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"load average (1 min) at start: {load:.2f} on {os.cpu_count()} CPUs; highway-env "
          f"{metadata.version('highway-env')}, gymnasium {gym.__version__}, numpy {np.__version__}")
    parts = args.parts.split(",")
    if "speed" in parts:
        measure_speed(args.seconds, args.repeats, tuple(args.tasks.split(",")))
    if "random" in parts:
        measure_random(args.episodes, tuple(args.tasks.split(",")))
    if "candidates" in parts:
        measure_candidates(args.episodes)
    if "vector" in parts:
        measure_vector(args.seconds, args.repeats)


if __name__ == "__main__":
    main()
