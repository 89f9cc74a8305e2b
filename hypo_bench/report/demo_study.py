"""The demo study report (the sweep's ``demo-study`` preset; the paper's Figure 5): runs of one task and
algorithm that differ only in their demo dataset and episode count, reported by (task, algorithm, demo
quality, demo episodes) as a table, a CSV and a figure."""

from __future__ import annotations

import csv
import json
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from hypo_bench.registry import HarnessError
from hypo_bench.report.figures import save_png
from hypo_bench.report.runs import (
    algo_label,
    as_float,
    config_identity,
    config_record,
    load_run,
    partial_lines,
    provenance_lines,
    reference_scale,
    refuse_mixed,
)
from hypo_bench.rundir import LAST_EVALUATIONS

STUDY_SEEDS_NOTE = ("the demo-study preset runs 1 seed per cell (n=1): a cell is one run, not an estimate of "
                    "its spread")

STUDY_COLUMNS = ("task", "algo", "demo_quality", "dataset_demo_normalized", "demo_episodes", "seed",
                 "last10_normalized", "used_demos_normalized", "dataset", "run")
"""demo_study.csv: one row per run."""

Cells = dict[tuple[str, str, str, str, int], list[float]]
"""Last-10 means by (domain, task, algo, dataset path, demo episodes)."""


def _quality_from_path(path: str) -> float | None:
    """``q`` of a ``quality=<q>`` folder on a dataset's path (``python -m hypo_bench.demos --qualities``)."""
    for part in reversed(Path(path).parts):
        if part.startswith("quality="):
            try:
                return float(part.removeprefix("quality="))
            except ValueError:
                return None
    return None


def _dataset_record(path: str) -> dict[str, Any]:
    """The ``references.json`` written next to a demo dataset by ``hypo_bench.demos`` ({} if absent)."""
    try:
        return json.loads((Path(path).parent / "references.json").read_text())
    except (OSError, json.JSONDecodeError):
        return {}


def study_runs(runs: list[Path], allow_mixed: bool = False) -> list[dict[str, Any]]:
    """The runs of a demo study, each with its dataset and episode count (from its config.json, else its
    summary.json). The runs of one task and algorithm must agree in everything but their demos (as in
    :func:`~hypo_bench.report.runs.group_runs`) unless ``allow_mixed``; every run must have learned from a
    demo dataset."""
    out = []
    for run in runs:
        data = load_run(run)
        s = data["summary"]
        demos = config_record(run).get("demos") or s.get("demos") or {}
        if not demos.get("path") or demos.get("episodes_used") is None:
            raise HarnessError(f"{run.name}: no demo dataset recorded (demos.path and demos.episodes_used in "
                               f"config.json); a demo study reports runs that learned from demos")
        identity = {**config_identity(run), "references": reference_scale(data["summary"])}
        identity.pop("demos", None)
        refs = s.get("references") or {}
        out.append({**data, "identity": identity, "domain": s["domain"], "task": s["task"], "algo": algo_label(s),
                    "seed": s.get("seed"), "dataset": str(demos["path"]), "episodes": int(demos["episodes_used"]),
                    "episodes_available": demos.get("episodes_available"),
                    "used_demo_normalized": refs.get("demo_normalized")})
    if not allow_mixed:
        by_algo: dict[tuple[str, str, str], list[dict[str, Any]]] = defaultdict(list)
        for r in out:
            by_algo[(r["domain"], r["task"], r["algo"])].append(r)
        refuse_mixed(by_algo, "one demo study", ", not only in their demos")
    datasets = study_datasets(out)
    for r in out:
        r["quality"] = datasets[(r["domain"], r["task"], r["dataset"])]
    return out


def study_datasets(runs: list[dict[str, Any]]) -> dict[tuple[str, str, str], dict[str, Any]]:
    """Per (domain, task, dataset path): the quality the dataset was made for and its own demo level.

    ``target``: the quality asked of ``hypo_bench.demos`` (``selection.quality`` in the dataset's
    references.json, else the ``quality=<q>`` folder name). ``level``: the normalized score of all the
    dataset's episodes, normalized as the runs normalize (with the task's references): recorded by the
    runs that used every episode of it, else the dataset's references.json ``demo`` return normalized with
    the runs' references. A run's own ``demo_normalized`` is that of the episodes it used (its first N), so
    it is not the dataset's level unless N is all of them."""
    members: dict[tuple[str, str, str], list[dict[str, Any]]] = defaultdict(list)
    for r in runs:
        members[(r["domain"], r["task"], r["dataset"])].append(r)
    out = {}
    for key, rs in members.items():
        record = _dataset_record(key[2])
        target = (record.get("selection") or {}).get("quality")
        target_from = "references.json" if target is not None else "path"
        if target is None:
            target = _quality_from_path(key[2])
        full = [as_float(r["used_demo_normalized"]) for r in rs
                if r["used_demo_normalized"] is not None and r["episodes"] == r["episodes_available"]]
        level, level_from = (float(np.mean(full)), "runs with every episode") if full else (None, None)
        if level is None and record.get("demo") is not None:
            refs = rs[0]["summary"].get("references") or {}
            if refs.get("random") is not None and refs.get("expert") is not None:
                gap = float(refs["expert"]) - float(refs["random"])
                if gap:
                    level = 100.0 * (float(record["demo"]) - float(refs["random"])) / gap
                    level_from = "references.json"
        out[key] = {"path": key[2], "target": None if target is None else float(target), "target_from": target_from,
                    "level": level, "level_from": level_from}
    return out


def _quality_order(q: dict[str, Any]) -> tuple[Any, ...]:
    """Datasets by their target quality, then their demo level, then their path."""
    target, level = q["target"], q["level"]
    return (target is None, target if target is not None else 0.0, level is None, level or 0.0, q["path"])


def _quality_label(q: dict[str, Any]) -> str:
    if q["target"] is not None:
        return f"{q['target']:g}"
    return f"demos {q['level']:.1f}" if q["level"] is not None else q["path"]


def study_cells(runs: list[dict[str, Any]]) -> Cells:
    """The last-10 normalized means of the runs, by (domain, task, algo, dataset path, demo episodes)."""
    cells: Cells = defaultdict(list)
    for r in runs:
        cells[(r["domain"], r["task"], r["algo"], r["dataset"], r["episodes"])].append(r["last"])
    return dict(cells)


def _cell(values: list[float] | None) -> str:
    if not values:
        return "-"
    mean = float(np.mean(values))
    return f"{mean:.1f} (n={len(values)})" if math.isfinite(mean) else f"n/a (n={len(values)})"


def study_table(runs: list[dict[str, Any]]) -> str:
    """The demo study as a Markdown table: rows algorithm x demo quality, columns the demo episode counts,
    cells the mean over seeds of each run's last-10 normalized score (with the number of seeds)."""
    cells = study_cells(runs)
    counts = sorted({r["episodes"] for r in runs})
    qualities = {(r["domain"], r["task"], r["dataset"]): r["quality"] for r in runs}
    rows = sorted({(r["domain"], r["task"], r["algo"], r["dataset"]) for r in runs},
                  key=lambda k: (k[0], k[1], k[2], _quality_order(qualities[(k[0], k[1], k[3])])))
    header = ["task", "algo", "demo quality", "dataset's demo level"] + [f"{n} ep." for n in counts]
    lines = [f"Demo study: normalized score (mean of each run's last {LAST_EVALUATIONS} evaluations), mean over "
             f"seeds (n = seeds in the cell) by demo quality (rows) and demo episodes (columns); "
             f"{STUDY_SEEDS_NOTE}.", "",
             "| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for domain, task, algo, dataset in rows:
        q = qualities[(domain, task, dataset)]
        level = "n/a" if q["level"] is None else f"{q['level']:.1f}"
        lines.append("| " + " | ".join([f"{domain}/{task}", algo, _quality_label(q), level]
                                       + [_cell(cells.get((domain, task, algo, dataset, n))) for n in counts]) + " |")
    return "\n".join(lines)


def _draw_quality(ax: Any, cells: Cells, task_key: tuple[str, str], key: tuple[str, str, str], q: dict[str, Any],
                  algos: list[str], first_column: bool) -> dict[str, Any]:
    """One panel of the study figure (one dataset of one task); returns what it shows."""
    colors = {a: f"C{i % 10}" for i, a in enumerate(algos)}
    counts = sorted({n for (d, t, _, p, n) in cells if (d, t, p) == key})
    panel = {"task": "/".join(task_key), "dataset": key[2], "quality": q["target"], "demo": q["level"],
             "counts": counts, "lines": {}}
    for algo in algos:
        xs = [n for n in counts if (*task_key, algo, key[2], n) in cells]
        if not xs:
            continue
        values = [cells[(*task_key, algo, key[2], n)] for n in xs]
        means = [float(np.mean(v)) for v in values]
        ax.plot(xs, means, marker="o", color=colors[algo], label=algo.upper())
        ax.scatter([n for n, v in zip(xs, values, strict=True) for _ in v], [x for v in values for x in v],
                   color=colors[algo], alpha=0.45, s=14, zorder=3)
        panel["lines"][algo] = {"episodes": xs, "mean": means, "points": values}
    if q["level"] is not None and math.isfinite(q["level"]):
        ax.axhline(q["level"], color="tab:gray", linestyle="--", linewidth=1.5, label="Demo")
    ax.axhline(100, color="black", linestyle="--", linewidth=1, label="Expert")
    ax.set_xscale("log")
    ax.set_xticks(counts, labels=[str(n) for n in counts])
    ax.minorticks_off()
    title = f"{task_key[1]}: demo quality {_quality_label(q)}"
    ax.set_title(title + (f" (demos {q['level']:.1f})" if q["target"] is not None and q["level"] is not None
                          else ""), fontsize=10)
    ax.set_xlabel("demo episodes")
    if first_column:
        ax.set_ylabel(f"normalized score (last-{LAST_EVALUATIONS} mean)")
    ax.grid(alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    return panel


def plot_study(runs: list[dict[str, Any]], path: Path) -> list[dict[str, Any]]:
    """Figure 5 of the paper: one panel per demo quality (per task), the number of demo episodes on a log
    axis, the normalized score (last-10 mean) of every run as a point and the mean over seeds as a line per
    algorithm, the dataset's own demo level (dashed) and the expert (100). Returns what each panel shows."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cells = study_cells(runs)
    qualities = {(r["domain"], r["task"], r["dataset"]): r["quality"] for r in runs}
    tasks = sorted({(r["domain"], r["task"]) for r in runs})
    per_task = {t: sorted((k for k in qualities if k[:2] == t), key=lambda k: _quality_order(qualities[k]))
                for t in tasks}
    algos = sorted({r["algo"] for r in runs})
    width = max(len(v) for v in per_task.values())
    fig, axes = plt.subplots(len(tasks), width, figsize=(4.5 * width, 3.8 * len(tasks)), dpi=100, squeeze=False,
                             sharey=True)
    panels = []
    for row, task_key in enumerate(tasks):
        for col in range(width):
            ax = axes[row][col]
            if col >= len(per_task[task_key]):
                ax.set_visible(False)
                continue
            key = per_task[task_key][col]
            panels.append(_draw_quality(ax, cells, task_key, key, qualities[key], algos, col == 0))
    fig.tight_layout()
    save_png(fig, path)
    return panels


def _write_csv(ordered: list[dict[str, Any]], path: Path) -> None:
    with open(path, "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(STUDY_COLUMNS)
        for r in ordered:
            q = r["quality"]
            writer.writerow([f"{r['domain']}/{r['task']}", r["algo"], q["target"], q["level"], r["episodes"],
                             r["seed"], r["last"], r["used_demo_normalized"], r["dataset"], r["path"].name])


def write_study(runs: list[dict[str, Any]], out: Path, partial: list[Path], command: str) -> None:
    """The demo study's report folder: demo_study.md (the table and the figure), demo_study.csv (one row
    per run) and demo_study.png."""
    out.mkdir(parents=True, exist_ok=True)
    ordered = sorted(runs, key=lambda r: (r["domain"], r["task"], r["algo"], _quality_order(r["quality"]),
                                          r["episodes"], -1 if r["seed"] is None else r["seed"]))
    _write_csv(ordered, out / "demo_study.csv")
    plot_study(runs, out / "demo_study.png")
    lines = [f"Made by `{command}`.", ""] + provenance_lines([r["path"] for r in ordered]) + partial_lines(partial)
    lines += [study_table(runs), "", "Datasets (the demo level is that of all the dataset's episodes, normalized "
              "with the task's references, as the runs' scores are):", ""]
    seen = {}
    for r in ordered:
        seen.setdefault((r["domain"], r["task"], r["dataset"]), r["quality"])
    for (domain, task, dataset), q in seen.items():
        level = "unknown" if q["level"] is None else f"{q['level']:.1f} (from the {q['level_from']})"
        quality = "" if q["target"] is None else f"quality {q['target']:g} (from the {q['target_from']}), "
        lines.append(f"- {domain}/{task}: `{dataset}`: {quality}demo level {level}")
    lines += ["", "![demo study](demo_study.png)"]
    (out / "demo_study.md").write_text("\n".join(lines) + "\n")
