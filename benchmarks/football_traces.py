"""Record football traces on a backend, and compare the stand-in's against the real engine's.

    python benchmarks/football_traces.py record --task 3v1 --backend grf --out runs/traces
    python benchmarks/football_traces.py record --task 3v1 --backend standin --out runs/traces
    python benchmarks/football_traces.py report --task 3v1 --traces runs/traces --out results/football-traces/3v1.json

``record`` needs the grf backend (docker/install-grf.sh) for ``--backend grf``. It writes
``OUT/TASK/BACKEND/POLICY.npz`` (and ``.json``) for each ``--policies`` entry: ``random`` (uniform),
``builtin`` (nobody driven: GRF's built-in AI, the stand-in's scripted players), the probes
``run_at_defender`` and ``short_pass`` (only the carrier driven), the task's shipped ``expert`` and
``partial_expert`` (greedy), and ``NAME=PATH`` for any other policy file or checkpoint (``--policy NAME=PATH``
for a path with commas). Each policy's
episodes use the same seeds on both backends. ``report`` computes every statistic of
:mod:`domains.football.traces` on both and prints the table: the stand-in's value, the real engine's
mean and 95% interval, and whether the stand-in agrees (inside the interval or within 15%).
"""

from __future__ import annotations

import argparse
import json
import shlex
from pathlib import Path
from typing import Any

from football_fidelity import backend_key, policy_actor, task_settings  # the sibling script, on sys.path

from domains.football.config import make_config
from domains.football.traces import POSITION_FLOOR, TEAM_POLICIES, Trace, compare, random_action, record_policy
from hypo_bench import provenance
from hypo_bench.config import env_settings, parse_pairs
from hypo_bench.registry import HarnessError

DEFAULT_POLICIES = ("random", "builtin", "run_at_defender", "short_pass", "expert", "partial_expert")
SEED_BASES = {"random": 100_000, "builtin": 600_000, "run_at_defender": 400_000, "short_pass": 420_000,
              "expert": 200_000, "partial_expert": 300_000}
"""First episode seed of each policy (the same on both backends); other policies start at 500,000."""
ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "hypo_bench" / "data" / "football"


def record(task: str, backend: str, name: str, path: Path | None, episodes: int, command: str,
           dynamics: str = "v1", knobs: dict[str, Any] | None = None) -> Trace:
    """One policy's trace on one backend (``knobs``: stand-in settings over the dynamics preset's)."""
    settings = {**task_settings(task, backend, dynamics), **(knobs or {})}
    seed_base = SEED_BASES.get(name, 500_000)
    shown = None if path is None else str(path.relative_to(ROOT) if path.is_relative_to(ROOT) else path)
    meta = {"task": task, "backend": backend, "policy": name, "policy_path": shown,
            "episodes": episodes, "seed_base": seed_base, "settings": settings,
            "carrier": make_config(task=task).layout().carrier, "command": command, "versions": provenance.versions()}
    act = random_action if path is None else policy_actor(path)
    return record_policy(settings, name, episodes, seed_base, meta, act)


def policies_of(task: str, items: list[str]) -> dict[str, Path | None]:
    out: dict[str, Path | None] = {}
    for item in items:
        name, sep, path = item.partition("=")
        if sep:
            out[name] = Path(path)
        elif name in ("expert", "partial_expert"):
            out[name] = DATA / task / f"{name}.pt"
        elif name == "random" or name in TEAM_POLICIES:
            out[name] = None
        else:
            raise SystemExit(f"football_traces: unknown policy {item!r} (a built-in name or NAME=PATH)")
    return out


def markdown(task: str, report: dict[str, list[dict[str, Any]]]) -> str:
    lines = [f"| {task}: policy | statistic | stand-in | real GRF [95%] | agrees |", "|---|---|---|---|---|"]
    for policy, rows in report.items():
        for r in rows:
            s, g = r["standin"], r["real"]
            verdict = "yes" if r["agrees"] else "near" if r["near"] else "**no**"
            lines.append(f"| {policy} | {r['statistic']} | {s['mean']:.3f} (n {s['n']}) | {g['mean']:.3f} "
                         f"[{g['low']:.3f}, {g['high']:.3f}] (n {g['n']}) | {verdict} |")
    rows = [r for policy_rows in report.values() for r in policy_rows]
    lines.append(f"\n{sum(r['agrees'] for r in rows)} of {len(rows)} rows agree; {sum(r['near'] for r in rows)} "
                 f"with position changes within {POSITION_FLOOR} units counted as near.")
    return "\n".join(lines)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("record", help="record traces of the policies on one backend")
    rec.add_argument("--task", default="3v1", choices=("3v1", "breakthrough"))
    rec.add_argument("--backend", default="grf", choices=("standin", "grf"))
    rec.add_argument("--policies", default=None,
                     help=f"comma-separated built-in names or NAME=PATH (default: {','.join(DEFAULT_POLICIES)})")
    rec.add_argument("--policy", action="append", default=[], metavar="NAME=PATH",
                     help="one policy file, its path taken whole (a data variant's folder has commas); repeatable")
    rec.add_argument("--episodes", type=int, default=100)
    rec.add_argument("--dynamics", default="v1", choices=("v1", "calibrated"), help="the stand-in's (standin only)")
    rec.add_argument("--set", action="append", default=[], metavar="KNOB=VALUE",
                     help="a stand-in knob over the preset's (standin only; repeatable)")
    rec.add_argument("--out", type=Path, required=True)
    rep = sub.add_parser("report", help="the stand-in's traces against the real engine's")
    rep.add_argument("--task", default="3v1", choices=("3v1", "breakthrough"))
    rep.add_argument("--traces", type=Path, required=True, help="the folder record wrote (TASK/BACKEND/POLICY.npz)")
    rep.add_argument("--standin", default="standin", help="the stand-in's folder: standin (v1) or standin-calibrated")
    rep.add_argument("--out", type=Path)
    sam = sub.add_parser("sample", help="the first episodes of every trace (what the repository ships)")
    sam.add_argument("--traces", type=Path, required=True)
    sam.add_argument("--episodes", type=int, default=5)
    sam.add_argument("--out", type=Path, required=True)
    args = p.parse_args()
    if args.command == "sample":
        for path in sorted(args.traces.glob("*/*/*.npz")):
            sample = Trace.load(path).head(args.episodes)
            shown = sample.meta.get("policy_path")
            if shown and "hypo_bench/" in shown:  # a checkout's absolute path: the repository-relative one
                sample.meta["policy_path"] = shown[shown.index("hypo_bench/"):]
            words = sample.meta.get("command", "").split()
            if "--out" in words and Path(words[words.index("--out") + 1]).is_absolute():  # a machine's folder
                words[words.index("--out") + 1] = "runs/" + Path(words[words.index("--out") + 1]).name
                sample.meta["command"] = " ".join(words)
            sample.save(args.out / path.relative_to(args.traces))
        return
    if args.command == "record":
        if args.backend == "grf" and (args.dynamics != "v1" or args.set):
            p.error("--dynamics and --set are the stand-in's")
        from domains.football import DOMAIN

        try:  # typed and checked as the harness's own --set env.KNOB=VALUE is
            knobs = env_settings(DOMAIN.task(args.task), parse_pairs(args.set), "--set")
        except HarnessError as exc:
            p.error(str(exc))
        if any("=" not in item for item in args.policy):
            p.error("--policy takes NAME=PATH")
        if args.policies is None and not args.policy:
            args.policies = ",".join(DEFAULT_POLICIES)
        items = (args.policies.split(",") if args.policies else []) + args.policy
        command = (f"python benchmarks/football_traces.py record --task {args.task} --backend {args.backend} "
                   f"--dynamics {args.dynamics}" + (f" --policies {args.policies}" if args.policies else "")
                   + "".join(f" --policy {shlex.quote(item)}" for item in args.policy) + f" --episodes {args.episodes}"
                   + "".join(f" --set {item}" for item in args.set) + f" --out {args.out}")
        for name, path in policies_of(args.task, items).items():
            trace = record(args.task, args.backend, name, path, args.episodes, command, args.dynamics, knobs)
            trace.save(args.out / args.task / backend_key(args.backend, args.dynamics) / f"{name}.npz")
            print(f"{args.backend} {name}: {trace.episodes} episodes, {len(trace.action)} steps, "
                  f"{int(trace.goal.sum())} goals")
        return
    folder = args.traces / args.task
    report = {}
    for real_path in sorted((folder / "grf").glob("*.npz")):
        standin_path = folder / args.standin / real_path.name
        if standin_path.exists():
            real = Trace.load(real_path)
            report[real_path.stem] = compare(Trace.load(standin_path), real, int(real.meta["carrier"]))
    if not report:
        raise SystemExit(f"football_traces: no policy traced on both backends under {folder}")
    print(markdown(args.task, report))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps({"task": args.task, "standin": args.standin, "report": report}, indent=1) + "\n")


if __name__ == "__main__":
    main()
