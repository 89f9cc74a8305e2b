"""Fit the football stand-in's mechanics to traces of the real GRF engine (CMA-ES over the fidelity report).

    python benchmarks/football_traces.py record --task 3v1 --backend grf --out runs/traces   # the real traces
    python benchmarks/football_calibrate.py --traces runs/traces --out domains/football/calibrated.json

The stand-in records the same policies on the same seeds under each candidate's knobs (in process, no
files), and a candidate's loss is the sum over the fidelity report's rows of its squared distance to the
real value in units of the real interval's half-width (or 15% of the real value, or a floor, whichever is
largest), each row capped at ``CAP``: the same rows the report judges. The seeds are fixed, so a candidate's
loss is a deterministic function of its knobs.

Why CMA-ES (the ``cma`` package): about fifteen continuous and integer knobs, a loss that is cheap (seconds)
but has no gradient and is piecewise constant in places (integer delays, stochastic events on fixed seeds);
CMA-ES needs neither gradients nor a smooth surface, adapts the search's scale per knob and its
correlations (the tackle radius and probability trade off), and works with the population sizes a 2-core
machine affords. The fit uses the policies that need no network (``--fit-policies``); the report shows
the held-out shipped policies beside them.

Writes the knobs (``--out``, what ``dynamics=calibrated`` loads), the loss of v1 and of the fit, the
command, the versions and the search settings.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from domains.football.traces import Trace, agreement, random_action, record_policy, statistics
from hypo_bench import provenance

MEASURED = {"kick_delay": 4, "kick_hold": 5, "start_loose": 2, "mates_onside": True, "keeper_active_at_reset": True,
            "touch_prob": 0.25, "reset_x_scale": 1.011, "reset_y_scale": 1.0163}
"""Knobs read off the engine directly, not searched (docs/football.md, "Calibrating the stand-in"): a short pass
pressed on 1, 2, 3, 4, 5 and 7 consecutive steps leaves the foot (2 m away) 4.5, 5.5, 7, 8, 9.7 and 9.7 steps
after the first press; the ball is nobody's for the first two frames of an episode and the left team still;
GRF's AI teammates keep onside (on 3v1 they drop back as the last defender steps up); the reset's active player is
the keeper (every engine trace, both tasks), the carrier from the first step on; a turn on the ball loses it for a
frame at the rate that puts the random policy's ``owned_to_loose`` inside the engine's interval on both tasks
(touch_prob 0, 0.2, 0.25, 0.4, 0.6: 0.119, 0.147, 0.170, 0.207, 0.241 on 3v1 against the engine's 0.160 [0.147,
0.174]; 0.120, 0.165, 0.181, 0.223, 0.279 on breakthrough against 0.183 [0.158, 0.207]), straight runs and the
scripted carrier unchanged; the engine places every player at the scenario's position times 1.011 along x and
1.0163 across (the first frame of every engine trace, both tasks, identical in all episodes), the ball unscaled."""
KNOBS: tuple[tuple[str, float, float, bool], ...] = (
    ("ball_offset", 0.3, 1.0, False),
    ("ball_radius", 0.0, 0.2, False),
    ("control_height", 0.1, 1.8, False),
    ("tackle_knock_speed", 0.0, 6.0, False),
    ("tackle_knock_vz", 0.0, 4.0, False),
    ("tackle_radius", 0.5, 2.5, False),
    ("tackle_prob", 0.02, 0.5, False),
    ("press_distance", 0.0, 4.0, False),
    ("chase_radius", 0.0, 30.0, False),
    ("defender_speed", 2.0, 7.0, False),
    ("mate_ahead", -15.0, 10.0, False),
    ("onside_margin", 0.0, 5.0, False),
    ("line_depth", 0.0, 40.0, False),
    ("line_shift", 0.0, 1.0, False),
    ("keeper_depth", 0.0, 80.0, False),
    ("mate_width", 0.0, 1.0, False),
    ("keeper_line", 0.5, 4.0, False),
    ("carrier_speed_factor", 0.7, 1.3, False),
    ("accel_time", 0.1, 1.5, False),
    ("touch_push", 0.5, 2.0, False),
    ("touch_steps", 1, 4, True),
    ("defender_sprint_speed", 0.0, 9.0, False),
    ("mate_sprint_radius", 0.0, 12.0, False),
)
"""(knob, low, high, integer): the search space (FootballConfig fields)."""
FIT_POLICIES = ("random", "run_at_defender", "short_pass")
"""The policies the fit uses: the same driver on both backends. ``builtin`` is not one: its carrier is the
backend's own AI (GRF's against the stand-in's script), a difference of policy, not of dynamics."""
CAP = 25.0
"""A row's loss is at most this (5 half-widths squared): one wild statistic does not drown the rest."""
FLOORS = {"length": 1.0, "first_loss": 1.0, "pass_delay": 0.5}
"""The smallest scale of a row (steps); positions 0.005 GRF units, fractions and heights 0.02."""


def _floor(stat: str) -> float:
    if stat in FLOORS:
        return FLOORS[stat]
    return 0.005 if "_dx_" in stat or "_dabsy_" in stat else 0.02


def real_statistics(traces: Path, task: str, policies: tuple[str, ...]) -> tuple[dict[str, Any], dict[str, Any]]:
    """The real engine's statistics per policy, and each trace's metadata (seeds, episodes)."""
    stats, metas = {}, {}
    for name in policies:
        trace = Trace.load(traces / task / "grf" / f"{name}.npz")
        carrier = int(trace.meta["carrier"])
        stats[name] = statistics(trace, carrier)
        metas[name] = trace.meta
    return stats, metas


def standin_statistics(task: str, knobs: dict[str, Any], metas: dict[str, Any], episodes: int | None
                       ) -> dict[str, dict[str, dict[str, float]]]:
    """The stand-in's statistics under ``knobs``, each policy on its real trace's seeds."""
    from domains.football import DOMAIN

    settings = {**DOMAIN.task(task).kwargs, **knobs}
    return {name: statistics(record_policy(settings, name, min(episodes or meta["episodes"], meta["episodes"]),
                                           meta["seed_base"], {}, _actor(meta)), int(meta["carrier"]))
            for name, meta in metas.items()}


@functools.cache
def _actor_of(path: str) -> Any:
    from football_fidelity import policy_actor  # the sibling script (benchmarks/ is on sys.path when run)

    return policy_actor(Path(path))


def _actor(meta: dict[str, Any]) -> Any:
    """The trace's driver replayed on the stand-in: its greedy policy file if it names one (a fit on a
    trained policy's own states), else the random policy (the probes and ``builtin`` are team policies)."""
    return _actor_of(meta["policy_path"]) if meta.get("policy_path") else random_action


def loss(ours: dict[str, dict[str, dict[str, float]]], real: dict[str, dict[str, dict[str, float]]]
         ) -> tuple[float, int, int]:
    """(the summed capped squared distance, rows that agree, rows) over every real statistic."""
    total, agree, rows = 0.0, 0, 0
    for policy, stats in real.items():
        for stat, r in stats.items():
            rows += 1
            s = ours.get(policy, {}).get(stat)
            if s is None:
                total += CAP
                continue
            half = 0.5 * (r["high"] - r["low"]) if math.isfinite(r["high"] - r["low"]) else 0.0
            scale = max(half, 0.15 * abs(r["mean"]), _floor(stat))
            total += min(((s["mean"] - r["mean"]) / scale) ** 2, CAP)
            agree += agreement(s, r)["agrees"]
    return total, agree, rows


def sum_parts(parts: list[tuple[float, int, int]]) -> tuple[float, int, int]:
    return sum(q[0] for q in parts), sum(q[1] for q in parts), sum(q[2] for q in parts)


def decode(x: np.ndarray) -> dict[str, Any]:
    """Knob values from a point of the unit cube (integers rounded)."""
    knobs: dict[str, Any] = {}
    for (name, low, high, integer), u in zip(KNOBS, np.clip(x, 0.0, 1.0), strict=True):
        value = low + float(u) * (high - low)
        knobs[name] = int(round(value)) if integer else round(value, 4)
    return knobs


def encode(knobs: dict[str, Any]) -> np.ndarray:
    return np.array([(knobs[name] - low) / (high - low) for name, low, high, _ in KNOBS], dtype=np.float64)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--traces", type=Path, required=True, help="record's folder (TASK/grf/POLICY.npz)")
    p.add_argument("--tasks", default="3v1")
    p.add_argument("--fit-policies", default=",".join(FIT_POLICIES))
    p.add_argument("--episodes", type=int, default=None, help="stand-in episodes per policy (default: the real's)")
    p.add_argument("--generations", type=int, default=30)
    p.add_argument("--popsize", type=int, default=12)
    p.add_argument("--sigma", type=float, default=0.25, help="CMA-ES's initial step in the unit cube")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--start", type=Path, help="a previous fit's file: start from its knobs (default: v1's)")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args()
    try:  # before the search, not after it: a folder that cannot take the result fails in a second
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.touch()
    except OSError as exc:
        p.error(f"cannot write --out {args.out}: {exc.strerror}")
    import cma  # the calibrate extra

    from domains.football.config import FootballConfig

    tasks, policies = args.tasks.split(","), tuple(args.fit_policies.split(","))
    real = {t: real_statistics(args.traces, t, policies) for t in tasks}
    versions = provenance.versions()

    def evaluate(knobs: dict[str, Any]) -> tuple[float, int, int]:
        knobs = {**MEASURED, **knobs}
        return sum_parts([loss(standin_statistics(t, knobs, real[t][1], args.episodes), real[t][0]) for t in tasks])

    v1 = {name: getattr(FootballConfig(), name) for name, *_ in KNOBS}
    start = time.perf_counter()
    loss_of_v1 = v1_loss = sum_parts([loss(standin_statistics(t, {}, real[t][1], args.episodes), real[t][0])
                                      for t in tasks])
    print(f"v1: loss {v1_loss[0]:.1f}, {v1_loss[1]}/{v1_loss[2]} rows agree ({time.perf_counter() - start:.1f} s)")
    first = {**v1, **json.loads(args.start.read_text())["knobs"]} if args.start else v1
    first = {k: v for k, v in first.items() if k not in MEASURED}
    best = (evaluate(first), first)
    start_loss = best[0][0]
    print(f"start: loss {best[0][0]:.1f}, {best[0][1]}/{best[0][2]} rows agree")
    es = cma.CMAEvolutionStrategy(encode(first), args.sigma, {"bounds": [0.0, 1.0], "seed": args.seed,
                                                             "popsize": args.popsize, "verbose": -9})
    history = []
    for generation in range(args.generations):
        points = es.ask()
        results = [evaluate(decode(x)) for x in points]
        es.tell(points, [r[0] for r in results])
        i = int(np.argmin([r[0] for r in results]))
        if results[i][0] < best[0][0]:
            best = (results[i], decode(points[i]))
        history.append({"generation": generation, "best": results[i][0], "agree": results[i][1]})
        print(f"generation {generation}: best {results[i][0]:.1f} ({results[i][1]}/{results[i][2]} agree), "
              f"so far {best[0][0]:.1f} ({time.perf_counter() - start:.0f} s)", flush=True)
    command = "python benchmarks/football_calibrate.py " + " ".join(
        f"--{k.replace('_', '-')} {v}" for k, v in vars(args).items() if v is not None)
    record = {"knobs": {**MEASURED, **best[1]}, "measured": MEASURED, "loss": best[0][0], "rows_agree": best[0][1],
              "rows": best[0][2], "start_loss": start_loss, "v1_loss": loss_of_v1[0], "v1_rows_agree": loss_of_v1[1],
              "tasks": tasks, "fit_policies": list(policies),
              "search": {"optimizer": f"cma {cma.__version__}", "generations": args.generations,
                         "popsize": args.popsize, "sigma": args.sigma, "seed": args.seed,
                         "space": [list(k) for k in KNOBS]},
              "history": history, "seconds": round(time.perf_counter() - start, 1), "command": command,
              "real_traces": {t: {name: {"seed_base": m["seed_base"], "episodes": m["episodes"],
                                         "versions": m.get("versions", {})} for name, m in real[t][1].items()}
                              for t in tasks},
              "versions": versions}
    args.out.write_text(json.dumps(record, indent=1) + "\n")
    print(json.dumps(record["knobs"]))


if __name__ == "__main__":
    main()
