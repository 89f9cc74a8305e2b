"""``python -m hypo_bench.report``: tables and learning curves from run folders.

    python -m hypo_bench.report runs/ [more folders] [--plot curves.png] [--markdown]

Reads every run folder below the given paths (a folder with ``summary.json`` and
``metrics.csv``), groups runs by (domain, task, algorithm), and prints per group: the number of
seeds; each seed's mean normalized score over its last 10 evaluations, and their interquartile
mean (IQM) with a 95% stratified-bootstrap interval (rliable); how many seeds passed Demo + 25
and at which step each first did; the final normalized score (mean, min..max); the final success
rate, the mean steps/s and the budget. Everything is computed from ``metrics.csv``. ``--plot``
draws the mean normalized-score curve of each group with a min..max band, plus the demo and
expert lines, as in the paper's figures.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import sys
import warnings
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from hypo_bench.registry import HarnessError
from hypo_bench.training import LAST_EVALUATIONS


def find_runs(paths: list[Path]) -> list[Path]:
    """Run folders (holding ``summary.json`` and ``metrics.csv``) below ``paths``."""
    runs = []
    for root in paths:
        if not root.exists():
            raise HarnessError(f"{root} does not exist")
        if (root / "summary.json").is_file():
            candidates = [root]
        else:
            candidates = sorted(p.parent for p in root.rglob("summary.json"))
        runs += [p for p in candidates if (p / "metrics.csv").is_file()]
    return runs


def _load(run: Path) -> dict[str, Any]:
    try:
        summary = json.loads((run / "summary.json").read_text())
        with open(run / "metrics.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
    except (OSError, json.JSONDecodeError) as exc:
        raise HarnessError(f"cannot read run folder {run}: {exc}") from exc
    steps = np.array([float(r["step"]) for r in rows])
    scores = np.array([float(r["eval/normalized_score"] or "nan") for r in rows])
    if len(rows) == 0:
        raise HarnessError(f"run folder {run} has no evaluations")
    demo = (summary.get("references") or {}).get("demo_normalized")
    passed = None
    if demo is not None:
        above = np.nonzero(scores >= float(demo) + DEMO_MARGIN)[0]
        passed = int(steps[above[0]]) if len(above) else None
    return {"summary": summary, "steps": steps, "scores": scores, "path": run,
            "last": float(np.mean(scores[-LAST_EVALUATIONS:])), "passed_step": passed}


DEMO_MARGIN = 25.0
"""A run "passes the demos" at its first evaluation this many normalized points above them."""


def iqm_interval(scores: np.ndarray, reps: int = 2000, seed: int = 0) -> tuple[float, float, float]:
    """IQM of ``scores`` (one per run) with rliable's 95% stratified-bootstrap interval."""
    from rliable import library as rly
    from rliable import metrics

    np.random.seed(seed)  # rliable's bootstrap draws from numpy's global generator
    point, interval = rly.get_interval_estimates({"x": np.asarray(scores, float)[:, None]},
                                                 lambda x: np.array([metrics.aggregate_iqm(x)]), reps=reps)
    return float(point["x"][0]), float(interval["x"][0, 0]), float(interval["x"][1, 0])


def _num(x: Any) -> float:
    return float("nan") if x is None else float(x)


def group_runs(runs: list[Path]) -> dict[tuple[str, str, str], list[dict[str, Any]]]:
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = defaultdict(list)
    for run in runs:
        data = _load(run)
        s = data["summary"]
        algo = s["algo"] if s.get("reward") != "dense" else f"{s['algo']} (dense)"
        groups[(s["domain"], s["task"], algo)].append(data)
    return dict(sorted(groups.items()))


def table(groups: dict[tuple[str, str, str], list[dict[str, Any]]], markdown: bool = True) -> str:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN groups (no references) print nan
        return _table(groups, markdown)


def _table(groups: dict[tuple[str, str, str], list[dict[str, Any]]], markdown: bool) -> str:
    header = ["domain/task", "algo", "seeds", "steps", "last-10 mean per seed", "IQM [95% CI]",
              "passed demo + 25 (first step)", "final normalized (mean, min..max)", "final success", "demo",
              "steps/s"]
    lines = []
    for (domain, task, algo), runs in groups.items():
        final = np.array([_num(r["summary"]["final_normalized_score"]) for r in runs])
        last = np.array([r["last"] for r in runs])
        if np.all(np.isfinite(last)):
            point, low, high = iqm_interval(last)
            iqm = f"{point:.1f} [{low:.1f}, {high:.1f}]"
        else:
            iqm = "n/a"
        passed = [r["passed_step"] for r in runs]
        known = [(r["summary"].get("references") or {}).get("demo_normalized") is not None for r in runs]
        passed_text = "n/a" if not all(known) else (
            f"{sum(p is not None for p in passed)} of {len(runs)} ("
            + ", ".join("-" if p is None else f"{p / 1000:,.0f}k" for p in passed) + ")")
        success = np.array([_num(r["summary"]["final_success_rate"]) for r in runs])
        sps = np.array([_num(r["summary"]["steps_per_second"]) for r in runs])
        steps = sorted({int(r["summary"]["total_steps"]) for r in runs})
        demo = [(r["summary"].get("references") or {}).get("demo_normalized") for r in runs]
        demo = [d for d in demo if d is not None]
        lines.append([
            f"{domain}/{task}", algo, str(len(runs)), "/".join(f"{s:,}" for s in steps),
            ", ".join(f"{x:.1f}" for x in last), iqm, passed_text,
            f"{np.nanmean(final):.1f} ({np.nanmin(final):.1f}..{np.nanmax(final):.1f})", f"{np.nanmean(success):.2f}",
            f"{np.mean(demo):.1f}" if demo else "n/a", f"{np.nanmean(sps):,.0f}",
        ])
    if markdown:
        out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        out += ["| " + " | ".join(row) + " |" for row in lines]
        return "\n".join(out)
    widths = [max(len(h), *(len(r[i]) for r in lines)) for i, h in enumerate(header)]
    out = ["  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True))]
    out += ["  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) for row in lines]
    return "\n".join(out)


def _online(algo: str, summary: dict[str, Any]) -> bool:
    """Whether a run's curve is over env steps (older summaries lack the flag: ask the registered class)."""
    if "online" in summary:
        return bool(summary["online"])
    from hypo_bench.registry import registry

    cls = registry().algorithms.get(algo)
    return True if cls is None else bool(cls.online)


def plot(groups: dict[tuple[str, str, str], list[dict[str, Any]]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = sorted({(d, t) for d, t, _ in groups})
    fig, axes = plt.subplots(1, len(tasks), figsize=(6 * len(tasks), 4), dpi=100, squeeze=False)
    for ax, (domain, task) in zip(axes[0], tasks, strict=True):
        demo_levels = []
        for (d, t, algo), runs in groups.items():
            if (d, t) != (domain, task):
                continue
            if not _online(algo, runs[0]["summary"]):
                # An offline learner's curve is over gradient steps: drawn as its last-10 mean across seeds.
                level = float(np.mean([_num(r["summary"].get("last_normalized_score")) for r in runs]))
                ax.axhline(level, color="tab:purple", linestyle="-.", linewidth=1.2,
                           label=f"{algo.upper()} ({len(runs)} seeds, offline: last-10 mean)")
                continue
            grid = runs[0]["steps"]
            curves = [np.interp(grid, r["steps"], r["scores"], right=np.nan) for r in runs]
            stack = np.vstack(curves)
            mean = np.nanmean(stack, 0)
            ax.plot(grid, mean, label=f"{algo.upper()} ({len(runs)} seeds)")
            ax.fill_between(grid, np.nanmin(stack, 0), np.nanmax(stack, 0), alpha=0.2)
            # The demo line is that of the runs that learned from demos.
            demo_levels += [(r["summary"].get("references") or {}).get("demo_normalized") for r in runs
                            if r["summary"].get("demos")]
        ax.axhline(100, color="black", linestyle="--", linewidth=1, label="Expert")
        demo_levels = [x for x in demo_levels if x is not None and math.isfinite(x)]
        if demo_levels:
            ax.axhline(float(np.mean(demo_levels)), color="tab:gray", linestyle=":", linewidth=1.5, label="Demo")
        ax.set_title(f"{domain}/{task}")
        ax.set_xlabel("env steps")
        ax.set_ylabel("normalized score")
        ax.grid(alpha=0.3)
        ax.legend(loc="best")
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    plt.close(fig)
    path.write_bytes(buffer.getvalue())


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m hypo_bench.report", description=__doc__.split("\n\n")[0])
    p.add_argument("paths", nargs="+", type=Path, help="run folders or folders holding them")
    p.add_argument("--plot", type=Path, help="write learning curves (PNG) here")
    p.add_argument("--markdown", action="store_true", help="print a Markdown table")
    args = p.parse_args(argv)
    try:
        runs = find_runs(args.paths)
        if not runs:
            raise HarnessError("no run folders found (folders with summary.json and metrics.csv)")
        groups = group_runs(runs)
        print(table(groups, markdown=args.markdown))
        if args.plot:
            plot(groups, args.plot)
            print(f"curves: {args.plot}")
    except HarnessError as exc:
        print(f"hypo_bench.report: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
