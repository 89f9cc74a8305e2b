"""The football stand-in against the real GRF engine on one shared task: the fidelity table's numbers.

    python benchmarks/football_fidelity.py --task 3v1 --out results/football-fidelity/3v1.json
    python benchmarks/football_fidelity.py --task 3v1 --backends standin   # without gfootball

Needs the grf backend (docker/install-grf.sh) for ``--backends standin,grf`` (the default). For each
backend, the same seeds and the same measurements:

* ``layout``: every player's and the ball's position at reset (simple115v2), mean over resets;
* ``random``, ``expert``, ``partial_expert``: goal rate (Wilson 95% interval), episode length (mean and
  95% interval) and how episodes ended, for a uniform-random policy and the task's shipped policies
  (greedy), each over its own fresh seeds;
* ``policies`` (``--policy NAME=PATH``, repeatable): any other policy file or training checkpoint (a run's
  ``checkpoints/last.pt``: its final policy), measured as the shipped ones; ``--only-policies`` measures
  just those (the transfer of policies trained on one backend, evaluated on both);
* ``probes`` (the multi-agent view, only the ball carrier driven, every other left player left to the
  backend: the stand-in's scripted teammates, GRF's built-in AI): ``run_at_defender`` (the carrier runs
  right: the step the opponents take the ball), ``teammates`` (the same episodes: the other attackers'
  mean displacement after 10 steps) and ``short_pass`` (3 steps right, short pass pressed 3 times, then
  idle: the step the ball leaves the carrier).

Writes one JSON (``--out``) and prints a Markdown summary; docs/football.md's fidelity table is made
from these files.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from hypo_bench import provenance

LEFT, RIGHT, BALL, OWNER = slice(0, 22), slice(44, 66), slice(88, 91), slice(94, 97)
"""simple115v2: left players' (x, y), right players' (x, y), the ball (x, y, z), owner (none, left, right)."""
RIGHT_ACTION, SHORT_PASS, IDLE = 5, 11, 0
"""GRF's action numbers."""
SEED_BASES = {"layout": 0, "random": 100_000, "expert": 200_000, "partial_expert": 300_000, "probes": 400_000,
              "policies": 500_000}
"""First episode seed of each measurement (the same on both backends)."""


def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion."""
    if n == 0:
        return math.nan, math.nan
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def mean_interval(values: list[float], z: float = 1.96) -> dict[str, float]:
    """Mean and its normal-approximation 95% interval."""
    a = np.asarray(values, dtype=float)
    half = z * a.std(ddof=1) / math.sqrt(len(a)) if len(a) > 1 else math.nan
    return {"mean": float(a.mean()), "low": float(a.mean() - half), "high": float(a.mean() + half)}


def counts(task: str) -> tuple[int, int, int]:
    """Left players, right players and the carrier's index of the task's layout (the stand-in's)."""
    from domains.football.config import make_config
    from domains.football.sim import FootballSim

    layout = FootballSim(make_config(task=task)).layout
    return len(layout.left), len(layout.right), layout.carrier


def task_settings(task: str, backend: str, dynamics: str = "v1") -> dict[str, Any]:
    """The task's own settings (its difficulty knobs, as ``hypo_bench.run`` builds it), the backend and the
    stand-in's dynamics (``v1`` is the default's; the engine has its own)."""
    from domains.football import DOMAIN

    settings = {**DOMAIN.task(task).kwargs, "backend": backend}
    return settings if backend == "grf" else {**settings, "dynamics": dynamics}


def backend_key(backend: str, dynamics: str) -> str:
    """A backend's name in a record or a traces folder: ``standin`` (v1), ``standin-calibrated`` or ``grf``."""
    return backend if backend == "grf" or dynamics == "v1" else f"{backend}-{dynamics}"


def layout(task: str, backend: str, resets: int) -> dict[str, Any]:
    """Mean reset positions of every player and the ball."""
    from domains.football import make_env

    n_left, n_right, _ = counts(task)
    env = make_env(**task_settings(task, backend))
    rows = []
    for i in range(resets):
        obs, _ = env.reset(seed=SEED_BASES["layout"] + i)
        rows.append(np.concatenate([obs[LEFT][: 2 * n_left], obs[RIGHT][: 2 * n_right], obs[BALL]]))
    env.close()
    rows = np.asarray(rows, dtype=np.float64)
    mean, spread = rows.mean(axis=0).round(4), np.ptp(rows, axis=0)
    return {"left": mean[: 2 * n_left].reshape(-1, 2).tolist(),
            "right": mean[2 * n_left: 2 * (n_left + n_right)].reshape(-1, 2).tolist(),
            "ball": mean[-3:].tolist(), "resets": resets, "max_spread": float(spread.max())}


def episodes(task: str, backend: str, act: Callable[[np.ndarray, np.random.Generator], int], n: int,
             seed_base: int, dynamics: str = "v1") -> dict[str, Any]:
    """Goal rate, length, dense return (GRF's ``scoring,checkpoints``) and end reasons of ``n`` episodes
    of ``act`` (seeds ``seed_base``..)."""
    from domains.football import make_env

    env = make_env(**task_settings(task, backend, dynamics))
    rng = np.random.default_rng(seed_base)
    goals, lengths, dense_returns, ends = 0, [], [], Counter()
    start = time.perf_counter()
    for i in range(n):
        obs, _ = env.reset(seed=seed_base + i)
        length, dense = 0, 0.0
        while True:
            obs, _, terminated, truncated, info = env.step(act(obs, rng))
            length += 1
            dense += float(info["dense_reward"])
            if terminated or truncated:
                break
        goals += bool(info.get("is_success"))
        lengths.append(length)
        dense_returns.append(dense)
        ends[str(info.get("end_reason", "truncated" if truncated else "?"))] += 1
    elapsed = time.perf_counter() - start
    env.close()
    low, high = wilson(goals, n)
    return {"episodes": n, "goals": goals, "goal_rate": goals / n, "goal_rate_low": low, "goal_rate_high": high,
            "length": mean_interval(lengths), "dense_return": mean_interval(dense_returns),
            "end_reasons": dict(sorted(ends.items())),
            "steps_per_s": sum(lengths) / elapsed}


def policy_actor(path: Path) -> Callable[[np.ndarray, np.random.Generator], int]:
    """The greedy action of a shipped policy file."""
    from hypo_bench.policies import load_policy

    policy = load_policy(path)
    return lambda obs, rng: int(np.asarray(policy.act(obs[None], deterministic=True).actions).reshape(-1)[0])


def probes(task: str, backend: str, n: int) -> dict[str, Any]:
    """The scripted probes through the multi-agent view: only the carrier is driven."""
    from domains.football import parallel_env

    _, _, carrier = counts(task)
    env = parallel_env(**task_settings(task, backend))
    me = f"player_{carrier}"
    others = [i for i in range(1, len(env.possible_agents)) if i != carrier]  # the other outfield players
    taken, moved, passed, outcomes = [], [], [], Counter()
    for i in range(n):
        # run_at_defender and teammates: the carrier runs right until the opponents take the ball (40 steps at most)
        obs, _ = env.reset(seed=SEED_BASES["probes"] + i)
        start = obs[me][LEFT].reshape(-1, 2)[others].copy()
        step_taken, outcome = None, "still on the ball at 40"
        for step in range(1, 41):
            obs, _, terms, truncs, infos = env.step({me: RIGHT_ACTION})
            if step == 10 and obs:
                now = obs[me][LEFT].reshape(-1, 2)[others]
                moved.append([float(np.mean(now[:, 0] - start[:, 0])),
                              float(np.mean(np.abs(now[:, 1]) - np.abs(start[:, 1])))])
            if terms.get(me) or truncs.get(me):
                step_taken, outcome = step, str(infos[me].get("end_reason", "ended"))
                break
            if obs[me][OWNER][2] == 1.0:
                step_taken, outcome = step, "opponents have the ball"
                break
        outcomes[outcome] += 1
        taken.append(step_taken)
        # short_pass: 3 steps right, short pass pressed 3 times, then idle; the step the ball is nobody's
        env.reset(seed=SEED_BASES["probes"] + n + i)
        script = [RIGHT_ACTION] * 3 + [SHORT_PASS] * 3 + [IDLE] * 14
        had_ball, left_foot = False, None
        for step, action in enumerate(script, start=1):
            obs, _, terms, truncs, _ = env.step({me: action})
            if not obs:
                break
            owner = int(np.argmax(obs[me][OWNER]))
            had_ball |= owner == 1
            if step > 3 and had_ball and owner != 1:
                left_foot = step - 3  # steps after the first press
                break
        passed.append(left_foot)
    env.close()
    done = [s for s in taken if s is not None]
    released = [s for s in passed if s is not None]
    shift = np.mean(moved, axis=0) if moved else np.array([math.nan, math.nan])  # (dx, d|y|)
    return {"episodes": n,
            "run_at_defender": {"ended_by_40": len(done), "step": mean_interval(done) if len(done) > 1 else done,
                                "outcomes": dict(sorted(outcomes.items()))},
            "teammates_shift_after_10": {"dx": float(shift[0]), "d_abs_y": float(shift[1]), "episodes": len(moved)},
            "short_pass": {"left_the_foot": len(released),
                           "steps_after_press": mean_interval(released) if len(released) > 1 else released}}


def measure_policies(task: str, backend: str, policies: dict[str, Path], n: int,
                     dynamics: str = "v1") -> dict[str, Any]:
    """``policies`` by name, each over the same ``n`` fresh seeds."""
    return {name: {**episodes(task, backend, policy_actor(path), n, SEED_BASES["policies"], dynamics),
                   "path": str(path)}
            for name, path in policies.items()}


def measure(task: str, backend: str, random_episodes: int, policy_episodes: int, probe_episodes: int,
            data: Path) -> dict[str, Any]:
    """Every measurement of one backend."""
    out: dict[str, Any] = {"layout": layout(task, backend, resets=20)}
    out["random"] = episodes(task, backend, lambda obs, rng: int(rng.integers(19)), random_episodes,
                             SEED_BASES["random"])
    for name in ("expert", "partial_expert"):
        out[name] = episodes(task, backend, policy_actor(data / f"{name}.pt"), policy_episodes, SEED_BASES[name])
    out["probes"] = probes(task, backend, probe_episodes)
    return out


def markdown(task: str, results: dict[str, dict[str, Any]]) -> str:
    """The summary table (one column per backend)."""
    backends = sorted(results, key=lambda b: b != "standin")  # the stand-in first
    lines = [f"| {task} | " + " | ".join(backends) + " |", "|---|" + "---|" * len(backends)]

    def row(label: str, cell: Callable[[dict[str, Any]], str]) -> None:
        lines.append(f"| {label} | " + " | ".join(cell(results[b]) for b in backends) + " |")

    for name in ("random", "expert", "partial_expert"):
        row(f"{name}: goals", lambda r, n=name: f"{r[n]['goals']}/{r[n]['episodes']} ({100 * r[n]['goal_rate']:.1f}%, "
            f"{100 * r[n]['goal_rate_low']:.1f}-{100 * r[n]['goal_rate_high']:.1f})")
        row(f"{name}: length", lambda r, n=name: f"{r[n]['length']['mean']:.1f} "
            f"[{r[n]['length']['low']:.1f}, {r[n]['length']['high']:.1f}]")
    row("run at defender (40 steps): how it ended", lambda r: ", ".join(
        f"{k} {v}" for k, v in r["probes"]["run_at_defender"]["outcomes"].items())
        + (f" (step {r['probes']['run_at_defender']['step']['mean']:.1f})"
           if isinstance(r["probes"]["run_at_defender"]["step"], dict) else ""))
    row("teammates after 10 steps: mean dx, d|y|", lambda r: f"{r['probes']['teammates_shift_after_10']['dx']:+.3f}, "
        f"{r['probes']['teammates_shift_after_10']['d_abs_y']:+.3f}")
    def short_pass(r: dict[str, Any]) -> str:
        sp = r["probes"]["short_pass"]
        after = f" ({sp['steps_after_press']['mean']:.1f})" if isinstance(sp["steps_after_press"], dict) else ""
        return f"{sp['left_the_foot']}/{r['probes']['episodes']}{after}"

    row("short pass: ball left the foot (steps after the press)", short_pass)
    row("reset: ball", lambda r: ", ".join(f"{v:.3f}" for v in r["layout"]["ball"]))
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--task", default="3v1", choices=("3v1", "breakthrough"))
    p.add_argument("--backends", default="standin,grf")
    p.add_argument("--random-episodes", type=int, default=1000)
    p.add_argument("--policy-episodes", type=int, default=200)
    p.add_argument("--probe-episodes", type=int, default=20)
    p.add_argument("--policy", action="append", default=[], metavar="NAME=PATH",
                   help="another policy file or checkpoint to measure on each backend (repeatable)")
    p.add_argument("--only-policies", action="store_true", help="measure only the --policy ones")
    p.add_argument("--dynamics", default="v1", choices=("v1", "calibrated"),
                   help="the stand-in's dynamics for --only-policies (recorded as backend standin-calibrated)")
    p.add_argument("--out", type=Path)
    args = p.parse_args()
    policies = {}
    for item in args.policy:
        name, sep, path = item.partition("=")
        if not sep or not name or not Path(path).is_file():
            p.error(f"--policy {item!r}: NAME=PATH of an existing file expected")
        policies[name] = Path(path)
    if args.only_policies and not policies:
        p.error("--only-policies needs at least one --policy")
    if args.dynamics != "v1" and not args.only_policies:
        p.error("--dynamics is for --only-policies (the fidelity table is of the v1 stand-in)")
    data = Path(__file__).resolve().parent.parent / "hypo_bench" / "data" / "football" / args.task
    command = "python benchmarks/football_fidelity.py " + " ".join(
        f"--{k.replace('_', '-')} {v}" for k, v in vars(args).items()
        if v not in (None, False, [], "v1") and k != "policy") + "".join(f" --policy {item}" for item in args.policy)
    # An existing file of the same task keeps the other backends' results (each with its own command).
    record = json.loads(args.out.read_text()) if args.out and args.out.exists() else {}
    if record.get("task") != args.task:
        record = {"task": args.task, "results": {}, "commands": {}, "versions": {}}
    for backend in args.backends.split(","):
        versions = provenance.versions()  # before measuring: the commit that runs, not the one at the end
        key = backend_key(backend, args.dynamics)
        if args.only_policies:
            measured = measure_policies(args.task, backend, policies, args.policy_episodes, args.dynamics)
            record.setdefault("policies", {}).setdefault(key, {}).update(measured)
            record.setdefault("policy_commands", {})[key] = command
        else:
            record["results"][backend] = measure(args.task, backend, args.random_episodes, args.policy_episodes,
                                                 args.probe_episodes, data)
            if policies:
                record.setdefault("policies", {}).setdefault(backend, {}).update(
                    measure_policies(args.task, backend, policies, args.policy_episodes))
            record["commands"][backend] = command
        record["versions"][key] = versions
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(record, indent=1) + "\n")
    if record["results"] and not args.only_policies:
        print(markdown(args.task, record["results"]))
    for backend, measured in record.get("policies", {}).items():
        for name, r in measured.items():
            dense = f", dense return {r['dense_return']['mean']:.3f}" if "dense_return" in r else ""
            print(f"{backend} {name}: {r['goals']}/{r['episodes']} goals ({100 * r['goal_rate']:.1f}%, "
                  f"{100 * r['goal_rate_low']:.1f}-{100 * r['goal_rate_high']:.1f}), length {r['length']['mean']:.1f}"
                  f"{dense}")


if __name__ == "__main__":
    main()
