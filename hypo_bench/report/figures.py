"""The report's figures: mean learning curves with their bootstrap bands, and performance profiles."""

from __future__ import annotations

import io
import math
from pathlib import Path
from typing import Any

import numpy as np

from hypo_bench.report.runs import Groups, as_float
from hypo_bench.report.stats import cross_task_matrices, curve_band, last_scores


def save_png(fig: Any, path: Path) -> None:
    """Write ``fig`` to ``path`` as a PNG in one write (no half-written figure) and close it."""
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    plt.close(fig)
    path.write_bytes(buffer.getvalue())


def is_online(algo: str, summary: dict[str, Any]) -> bool:
    """Whether a run's curve is over env steps (older summaries lack the flag: ask the registered class)."""
    if "online" in summary:
        return bool(summary["online"])
    from hypo_bench.registry import registry

    cls = registry().algorithms.get(algo)
    return True if cls is None else bool(cls.online)


def _draw_task(ax: Any, groups: Groups, domain: str, task: str) -> None:
    """One task's panel: each algorithm's mean curve and band (an offline one as a level), demo and expert."""
    demo_levels = []
    for (d, t, algo), runs in groups.items():
        if (d, t) != (domain, task):
            continue
        if not is_online(algo, runs[0]["summary"]):
            # An offline learner's curve is over gradient steps: drawn as its last-10 mean across seeds.
            level = float(np.mean([as_float(r["summary"].get("last_normalized_score")) for r in runs]))
            ax.axhline(level, color="tab:olive", linestyle="-.", linewidth=1.2,
                       label=f"{algo.upper()} ({len(runs)} seeds, offline: last-10 mean)")
            continue
        grid = runs[0]["steps"]
        curves = [np.interp(grid, r["steps"], r["scores"], right=np.nan) for r in runs]
        stack = np.vstack(curves)
        mean = np.nanmean(stack, 0)
        line = ax.plot(grid, mean, label=f"{algo.upper()} ({len(runs)} seeds)")[0]
        band = curve_band(stack)
        if band is not None:
            ax.fill_between(grid, band[0], band[1], alpha=0.2, color=line.get_color())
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
    ax.legend(loc="best", fontsize=8)


def plot(groups: Groups, path: Path) -> None:
    """Learning curves, one panel per task: the mean normalized score of each group over env steps with
    its 95% stratified-bootstrap band, and the demo and expert lines, as in the paper's figures."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tasks = sorted({(d, t) for d, t, _ in groups})
    fig, axes = plt.subplots(1, len(tasks), figsize=(6 * len(tasks), 4), dpi=100, squeeze=False)
    for ax, (domain, task) in zip(axes[0], tasks, strict=True):
        _draw_task(ax, groups, domain, task)
    fig.tight_layout()
    save_png(fig, path)


def plot_profiles(groups: Groups, path: Path, reps: int = 500) -> bool:
    """Performance profiles (rliable): the share of runs above each normalized score, across tasks."""
    import matplotlib
    from rliable import library as rly
    from rliable import plot_utils

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    matrices = cross_task_matrices(groups)
    if not matrices:  # one task: the runs of each algorithm on it
        matrices = {algo: last_scores(runs)[:, None] for (_, _, algo), runs in groups.items()
                    if np.all(np.isfinite(last_scores(runs)))}
    if not matrices:
        return False
    taus = np.linspace(-10, 110, 121)
    np.random.seed(0)
    profiles, cis = rly.create_performance_profile(matrices, taus, reps=reps)
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    plot_utils.plot_performance_profiles(profiles, taus, performance_profile_cis=cis, ax=ax,
                                         xlabel=r"normalized score $\tau$",
                                         ylabel=r"fraction of runs with score > $\tau$")
    ax.legend([a.upper() for a in profiles], loc="upper right")
    fig.tight_layout()
    save_png(fig, path)
    return True
