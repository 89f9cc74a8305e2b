"""``python -m hypo_bench.report``: tables and learning curves from run folders.

    python -m hypo_bench.report runs/ [more folders] [--plot curves.png] [--markdown]

Reads every run folder below the given paths (a folder with ``summary.json`` and
``metrics.csv``), groups runs by (domain, task, algorithm), and prints per group: the number of
seeds; each seed's mean normalized score over its last 10 evaluations, and their interquartile
mean (IQM) with a 95% stratified-bootstrap interval (rliable); how many seeds passed Demo + 25
and at which step each first did; the final normalized score (mean, min..max); the final success
rate, the mean steps/s and the budget. Everything is computed from ``metrics.csv``. ``--plot``
draws the mean normalized-score curve of each group with its 95% stratified-bootstrap band
(rliable), plus the demo and expert lines, as in the paper's figures; ``--out`` writes a report
folder with rliable's aggregates, probabilities of improvement and performance profiles. Runs
normalized against other references than their group's (made before the task's data was remade) are
refused; ``--renormalize`` reads every run against its task's current shipped references.

    python -m hypo_bench.report runs/demo-study --demo-study [--out DIR]

``--demo-study`` reports a demo count/quality study (the sweep's ``demo-study`` preset; the paper's
Figure 5): runs of one task and algorithm that differ only in their demo dataset and episode count,
by (task, algorithm, demo quality, demo episodes); ``--out`` writes demo_study.md, .csv and .png.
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

from domains.base import ReferenceScores
from hypo_bench import registry as reg
from hypo_bench.config import TrainConfig, config_dict, from_dict
from hypo_bench.registry import HarnessError
from hypo_bench.rundir import LAST_EVALUATIONS


def save_png(fig: Any, path: Path) -> None:
    """Write ``fig`` to ``path`` as a PNG in one write (no half-written figure) and close it."""
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    plt.close(fig)
    path.write_bytes(buffer.getvalue())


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


def _load(run: Path, renormalize: bool = False) -> dict[str, Any]:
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
    if renormalize:
        scores = renormalize_run(run, summary, scores)
    demo = (summary.get("references") or {}).get("demo_normalized")
    passed = None
    if demo is not None:
        above = np.nonzero(scores >= float(demo) + DEMO_MARGIN)[0]
        passed = int(steps[above[0]]) if len(above) else None
    return {"summary": summary, "steps": steps, "scores": scores, "path": run,
            "last": float(np.mean(scores[-LAST_EVALUATIONS:])), "passed_step": passed}


def renormalize_run(run: Path, summary: dict[str, Any], scores: np.ndarray) -> np.ndarray:
    """``scores`` and the summary's normalized numbers re-expressed against the task's current shipped
    references instead of the ones the run recorded (a run made before its task's data was remade reads
    on today's scale). Normalizing is affine in the dense return, so the map is exact. The demo line of
    a run that learned from a dataset is that dataset's, rescaled; of one that learned from none, the
    current data's. The summary is updated in place and keeps the recorded references as
    ``renormalized_from``."""
    recorded = summary.get("references") or {}
    if recorded.get("random") is None or recorded.get("expert") is None:
        raise HarnessError(f"{run.name}: no references recorded in summary.json, so it cannot be renormalized")
    env_config = (_config_record(run).get("train") or {}).get("env_config") or {}
    domain = reg.get_domain(summary["domain"])
    task = reg.get_task(domain, summary["task"])
    current = reg.references(domain.name, task, env_config)
    if current is None:
        raise HarnessError(f"{run.name}: {summary['domain']}/{summary['task']} has no references to renormalize to")
    old = ReferenceScores(random=float(recorded["random"]), expert=float(recorded["expert"]))

    def rescale(normalized: Any) -> Any:
        if normalized is None:
            return None
        return current.normalize(old.random + float(normalized) / 100.0 * (old.expert - old.random))

    for key in ("final_normalized_score", "last_normalized_score"):
        if key in summary:
            summary[key] = rescale(summary[key])
    demos = summary.get("demos") or {}
    demo = rescale(recorded.get("demo_normalized"))
    if demos.get("path"):
        demos["normalized_score"] = rescale(demos.get("normalized_score"))
    else:
        # A run that learned from no dataset (PPO) drew the task's demo line: today's data's line, then.
        shipped_demo = reg.reference_info(domain.name, task, env_config).get("demo")
        if shipped_demo is not None:
            demo = current.normalize(float(shipped_demo))
        if "normalized_score" in demos:
            demos["normalized_score"] = demo
    summary["references"] = {**recorded, "random": current.random, "expert": current.expert,
                             "demo_normalized": demo}
    summary["renormalized_from"] = {"random": old.random, "expert": old.expert}
    return np.array([rescale(x) for x in scores])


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


# Loop settings that do not change what a run measures (they may differ inside one aggregate).
NEUTRAL_LOOP = {"seed", "progress", "tensorboard", "torch_threads", "render_final", "snapshot_policies"}


def _rebuilt(config_class: type, recorded: dict[str, Any] | None) -> dict[str, Any]:
    """A run's recorded config, rebuilt as a resume would (class defaults for fields it lacks); the record
    as it stands if a field it names no longer exists."""
    try:
        return config_dict(from_dict(config_class, recorded or {}, "recorded config"))
    except HarnessError:
        return dict(recorded or {})


def config_identity(run: Path) -> dict[str, Any]:
    """What must agree between the seeds of one aggregate: the algorithm's config, the loop's (but the
    seed and display settings), the environment's and the demos (path and episodes)."""
    try:
        record = json.loads((run / "config.json").read_text())
    except (OSError, json.JSONDecodeError):
        return {}
    demos = record.get("demos") or {}
    # Compared as a resume would rebuild them (from_dict): a setting added after a run was made is missing
    # from its record, and the run ran with that setting's default (which keeps the old behaviour).
    train = _rebuilt(TrainConfig, record.get("train"))
    algo_config = record.get("algo_config")
    try:
        algo_config = _rebuilt(reg.get_algorithm(record["algo"]).config_class, algo_config)
    except (KeyError, HarnessError):  # an algorithm no longer registered: its record as it stands
        pass
    return {"algo_config": algo_config,
            "train": {k: v for k, v in train.items() if k not in NEUTRAL_LOOP},
            "env": record.get("env"), "demos": [demos.get("path"), demos.get("episodes_used")]}


def _differences(a: Any, b: Any, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in sorted(set(a) | set(b)):
            out += _differences(a.get(key), b.get(key), f"{prefix}{key}.")
        return out
    return [] if a == b else [prefix.rstrip(".")]


def _scale(summary: dict[str, Any]) -> list[Any]:
    """The references a run's normalized scores are on: runs on two scales (e.g. before and after their
    task's data was remade) cannot share an aggregate."""
    refs = summary.get("references") or {}
    return [refs.get("random"), refs.get("expert")]


def group_runs(runs: list[Path], allow_mixed: bool = False,
               renormalize: bool = False) -> dict[tuple[str, str, str], list[dict[str, Any]]]:
    """Runs by (domain, task, algorithm); runs of one group with different configs or references are
    refused unless ``allow_mixed`` (an aggregate over them would mix two experiments or two scales).
    ``renormalize``: every run against its task's current shipped references (:func:`renormalize_run`)."""
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = defaultdict(list)
    for run in runs:
        data = _load(run, renormalize)
        data["identity"] = {**config_identity(run), "references": _scale(data["summary"])}
        s = data["summary"]
        algo = s["algo"] if s.get("reward") != "dense" else f"{s['algo']} (dense)"
        groups[(s["domain"], s["task"], algo)].append(data)
    if not allow_mixed:
        refuse_mixed(groups, "one aggregate")
    return dict(sorted(groups.items()))


def refuse_mixed(groups: dict[tuple[str, str, str], list[dict[str, Any]]], what: str, also: str = "") -> None:
    """One clear error if two runs of a group differ in their config identity (``what`` names the group)."""
    for key, members in sorted(groups.items()):
        first = members[0]
        for other in members[1:]:
            diff = _differences(first["identity"], other["identity"])
            if diff:
                raise HarnessError(
                    f"{'/'.join(key[:2])} {key[2]}: runs with different configs in {what} "
                    f"({first['path'].name} and {other['path'].name} differ in {', '.join(diff[:5])}{also}); "
                    f"report them apart, or pass --allow-mixed")


COMPACT = ("algo", "seeds", "steps", "passed demo + 25 (first step)", "last-10 mean per seed", "IQM [95% CI]",
           "demo")
"""The columns of ``--compact`` (the README's per-task tables)."""


def table(groups: dict[tuple[str, str, str], list[dict[str, Any]]], markdown: bool = True,
          compact: bool = False) -> str:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN groups (no references) print nan
        return _table(groups, markdown, compact)


def _table(groups: dict[tuple[str, str, str], list[dict[str, Any]]], markdown: bool, compact: bool = False) -> str:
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
    if compact:
        several = len({(d, t) for d, t, _ in groups}) > 1
        keep = [header.index(c) for c in (("domain/task",) if several else ()) + COMPACT]
        header = [header[i] for i in keep]
        lines = [[row[i] for i in keep] for row in lines]
    if markdown:
        out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        out += ["| " + " | ".join(row) + " |" for row in lines]
        return "\n".join(out)
    widths = [max(len(h), *(len(r[i]) for r in lines)) for i, h in enumerate(header)]
    out = ["  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True))]
    out += ["  ".join(c.ljust(w) for c, w in zip(row, widths, strict=True)) for row in lines]
    return "\n".join(out)


def curve_band(stack: np.ndarray, reps: int = 500) -> tuple[np.ndarray, np.ndarray] | None:
    """The 95% stratified-bootstrap interval (rliable) of the mean over runs at every evaluation
    (``stack``: runs x evaluations); None with fewer than 2 runs or missing evaluations."""
    if stack.shape[0] < 2 or not np.all(np.isfinite(stack)):
        return None
    from rliable import library as rly

    np.random.seed(0)
    _, interval = rly.get_interval_estimates({"c": stack}, lambda x: np.mean(x, axis=0), reps=reps)
    return interval["c"][0], interval["c"][1]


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
    fig.tight_layout()
    save_png(fig, path)


# ------------------------------------------------------------------------------------------ rliable statistics
def _aggregates():
    from rliable import metrics

    return {"IQM": metrics.aggregate_iqm, "median": metrics.aggregate_median, "mean": metrics.aggregate_mean}


def _last_scores(runs: list[dict[str, Any]]) -> np.ndarray:
    return np.array([r["last"] for r in runs], dtype=float)


def aggregate_rows(groups: dict[tuple[str, str, str], list[dict[str, Any]]], reps: int = 2000,
                   seed: int = 0) -> list[dict[str, Any]]:
    """Per task and algorithm, and across tasks (for algorithms with as many runs on every task): IQM,
    median and mean of the runs' last-10 means with rliable's 95% stratified-bootstrap intervals."""
    from rliable import library as rly

    names = list(_aggregates())

    def estimate(score_dict: dict[str, np.ndarray]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        np.random.seed(seed)  # rliable's bootstrap draws from numpy's global generator
        funcs = _aggregates()
        point, interval = rly.get_interval_estimates(
            score_dict, lambda x: np.array([funcs[n](x) for n in names]), reps=reps)
        return {k: (point[k], interval[k]) for k in score_dict}

    rows = []
    for (domain, task, algo), runs in groups.items():
        scores = _last_scores(runs)
        if not np.all(np.isfinite(scores)):
            continue
        point, interval = estimate({algo: scores[:, None]})[algo]
        rows.append({"task": f"{domain}/{task}", "algo": algo, "runs": len(runs),
                     **{n: point[i] for i, n in enumerate(names)},
                     **{f"{n}_low": interval[0, i] for i, n in enumerate(names)},
                     **{f"{n}_high": interval[1, i] for i, n in enumerate(names)}})
    for algo, matrix in cross_task_matrices(groups).items():
        point, interval = estimate({algo: matrix})[algo]
        rows.append({"task": f"all {matrix.shape[1]} tasks", "algo": algo, "runs": matrix.shape[0],
                     **{n: point[i] for i, n in enumerate(names)},
                     **{f"{n}_low": interval[0, i] for i, n in enumerate(names)},
                     **{f"{n}_high": interval[1, i] for i, n in enumerate(names)}})
    return rows


def cross_task_matrices(groups: dict[tuple[str, str, str], list[dict[str, Any]]]) -> dict[str, np.ndarray]:
    """``runs x tasks`` score matrices of the algorithms that have the same number of runs on every task
    of the report (and more than one task)."""
    tasks = sorted({(d, t) for d, t, _ in groups})
    if len(tasks) < 2:
        return {}
    out = {}
    for algo in sorted({a for _, _, a in groups}):
        columns = [groups.get((d, t, algo)) for d, t in tasks]
        if any(c is None for c in columns) or len({len(c) for c in columns}) != 1:
            continue
        matrix = np.stack([_last_scores(c) for c in columns], axis=1)
        if np.all(np.isfinite(matrix)):
            out[algo] = matrix
    return out


IMPROVEMENT_COLUMNS = ["task", "algo", "P(hypo > algo)", "low", "high"]
"""The columns of improvement.csv, one row per task and baseline."""


def improvement_rows(groups: dict[tuple[str, str, str], list[dict[str, Any]]], reference: str = "hypo",
                     reps: int = 2000, seed: int = 0) -> list[dict[str, Any]]:
    """The probability that ``reference`` improves on each other algorithm (rliable), per task and across
    tasks, with 95% stratified-bootstrap intervals."""
    from rliable import library as rly
    from rliable import metrics

    def estimate(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
        np.random.seed(seed)
        point, interval = rly.get_interval_estimates({"p": (x, y)}, metrics.probability_of_improvement, reps=reps)
        return float(point["p"]), float(np.ravel(interval["p"])[0]), float(np.ravel(interval["p"])[1])

    rows = []
    for domain, task in sorted({(d, t) for d, t, _ in groups}):
        ref = groups.get((domain, task, reference))
        if ref is None:
            continue
        for (d, t, algo), runs in groups.items():
            if (d, t) != (domain, task) or algo == reference:
                continue
            x, y = _last_scores(ref)[:, None], _last_scores(runs)[:, None]
            if np.all(np.isfinite(x)) and np.all(np.isfinite(y)):
                p, low, high = estimate(x, y)
                rows.append(dict(zip(IMPROVEMENT_COLUMNS, (f"{domain}/{task}", algo, p, low, high), strict=True)))
    matrices = cross_task_matrices(groups)
    if reference in matrices:
        for algo, matrix in matrices.items():
            if algo != reference:
                p, low, high = estimate(matrices[reference], matrix)
                rows.append(dict(zip(IMPROVEMENT_COLUMNS, (f"all {matrix.shape[1]} tasks", algo, p, low, high),
                                     strict=True)))
    return rows


def _markdown(rows: list[dict[str, Any]], columns: list[str]) -> str:
    def cell(v: Any) -> str:
        return f"{v:.3f}" if isinstance(v, float) and abs(v) < 1.5 and not float(v).is_integer() else (
            f"{v:.1f}" if isinstance(v, float) else str(v))

    out = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    out += ["| " + " | ".join(cell(r[c]) for c in columns) + " |" for r in rows]
    return "\n".join(out)


def plot_profiles(groups: dict[tuple[str, str, str], list[dict[str, Any]]], path: Path, reps: int = 500) -> bool:
    """Performance profiles (rliable): the share of runs above each normalized score, across tasks."""
    import matplotlib
    from rliable import library as rly
    from rliable import plot_utils

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    matrices = cross_task_matrices(groups)
    if not matrices:  # one task: the runs of each algorithm on it
        matrices = {algo: _last_scores(runs)[:, None] for (_, _, algo), runs in groups.items()
                    if np.all(np.isfinite(_last_scores(runs)))}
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


def unfinished_runs(paths: list[Path]) -> list[Path]:
    """Run folders below ``paths`` that have a config but no summary yet (running, or stopped)."""
    out = []
    for root in paths:
        for cfg in sorted(root.rglob("config.json")) if root.is_dir() else []:
            if not (cfg.parent / "summary.json").is_file() and (cfg.parent / "metrics.csv").is_file():
                out.append(cfg.parent)
    return out


def write_report(groups: dict[tuple[str, str, str], list[dict[str, Any]]], out: Path, partial: list[Path],
                 command: str) -> None:
    """The report folder: table.md (everything, ready to paste), scores.csv, aggregates.csv,
    improvement.csv, curves.png, profiles.png."""
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "scores.csv", "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["task", "algo", "seed", "last10_normalized", "final_normalized", "passed_step", "run"])
        for (d, t, algo), runs in groups.items():
            for r in runs:
                writer.writerow([f"{d}/{t}", algo, r["summary"].get("seed"), r["last"],
                                 r["summary"].get("final_normalized_score"), r["passed_step"], r["path"].name])
    aggregates = aggregate_rows(groups)
    improvements = improvement_rows(groups)
    # A report without HYPO runs has no improvement rows: its CSV still gets the header, so readers
    # (pandas, csv) see an empty table rather than an empty file.
    for name, rows, header in (("aggregates.csv", aggregates, []), ("improvement.csv", improvements,
                                                                    IMPROVEMENT_COLUMNS)):
        with open(out / name, "w", newline="") as fh:
            columns = list(rows[0]) if rows else header
            if columns:
                writer = csv.DictWriter(fh, columns)
                writer.writeheader()
                writer.writerows(rows)
    plot(groups, out / "curves.png")
    has_profiles = plot_profiles(groups, out / "profiles.png")
    lines = [f"Made by `{command}`.", ""] + provenance_lines([r["path"] for rs in groups.values() for r in rs])
    rescaled: dict[tuple[str, str, float, float], dict[str, Any]] = {}
    for (d, t, _), rs in groups.items():
        for r in rs:
            old, new = r["summary"].get("renormalized_from"), r["summary"]["references"]
            if old and (old["random"], old["expert"]) != (new["random"], new["expert"]):
                rescaled[(d, t, old["random"], old["expert"])] = new
    for (d, t, old_random, old_expert), new in sorted(rescaled.items()):
        lines += [f"Renormalized: {d}/{t} runs recorded random {old_random:,.1f} and expert {old_expert:,.1f}; "
                  f"read here against the current {new['random']:,.1f} and {new['expert']:,.1f}.", ""]
    if partial:
        lines += [f"**Partial**: {len(partial)} run(s) unfinished and left out: "
                  + ", ".join(p.name for p in partial[:10]) + ("..." if len(partial) > 10 else ""), ""]
    lines += ["## Runs", "", table(groups, markdown=True), "", "## IQM, median and mean (rliable, 95% stratified "
              "bootstrap)", ""]
    lines.append(_markdown([{**r, "IQM [CI]": f"{r['IQM']:.1f} [{r['IQM_low']:.1f}, {r['IQM_high']:.1f}]",
                             "median [CI]": f"{r['median']:.1f} [{r['median_low']:.1f}, {r['median_high']:.1f}]",
                             "mean [CI]": f"{r['mean']:.1f} [{r['mean_low']:.1f}, {r['mean_high']:.1f}]"}
                            for r in aggregates], ["task", "algo", "runs", "IQM [CI]", "median [CI]", "mean [CI]"])
                 if aggregates else "(no finite scores)")
    if improvements:
        cells = [{**r, "P(HYPO > algo) [CI]": f"{r['P(hypo > algo)']:.2f} [{r['low']:.2f}, {r['high']:.2f}]"}
                 for r in improvements]
        lines += ["", "## Probability of improvement of HYPO (rliable)", "",
                  _markdown(cells, ["task", "algo", "P(HYPO > algo) [CI]"])]
    lines += ["", "![learning curves](curves.png)"]
    if has_profiles:
        lines += ["", "![performance profiles](profiles.png)"]
    (out / "table.md").write_text("\n".join(lines) + "\n")


# ------------------------------------------------------------------------------------------ the demo study
STUDY_SEEDS_NOTE = ("the demo-study preset runs 1 seed per cell (n=1): a cell is one run, not an estimate of "
                    "its spread")


def _config_record(run: Path) -> dict[str, Any]:
    try:
        return json.loads((run / "config.json").read_text())
    except (OSError, json.JSONDecodeError):
        return {}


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
    :func:`group_runs`) unless ``allow_mixed``; every run must have learned from a demo dataset."""
    out = []
    for run in runs:
        data = _load(run)
        s = data["summary"]
        demos = _config_record(run).get("demos") or s.get("demos") or {}
        if not demos.get("path") or demos.get("episodes_used") is None:
            raise HarnessError(f"{run.name}: no demo dataset recorded (demos.path and demos.episodes_used in "
                               f"config.json); a demo study reports runs that learned from demos")
        identity = {**config_identity(run), "references": _scale(data["summary"])}
        identity.pop("demos", None)
        refs = s.get("references") or {}
        out.append({**data, "identity": identity, "domain": s["domain"], "task": s["task"],
                    "algo": s["algo"] if s.get("reward") != "dense" else f"{s['algo']} (dense)",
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
        full = [_num(r["used_demo_normalized"]) for r in rs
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
    target, level = q["target"], q["level"]
    return (target is None, target if target is not None else 0.0, level is None, level or 0.0, q["path"])


def _quality_label(q: dict[str, Any]) -> str:
    if q["target"] is not None:
        return f"{q['target']:g}"
    return f"demos {q['level']:.1f}" if q["level"] is not None else q["path"]


def study_cells(runs: list[dict[str, Any]]) -> dict[tuple[str, str, str, str, int], list[float]]:
    """The last-10 normalized means of the runs, by (domain, task, algo, dataset path, demo episodes)."""
    cells: dict[tuple[str, str, str, str, int], list[float]] = defaultdict(list)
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
    colors = {a: f"C{i % 10}" for i, a in enumerate(algos)}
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
            q = qualities[key]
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
            if col == 0:
                ax.set_ylabel(f"normalized score (last-{LAST_EVALUATIONS} mean)")
            ax.grid(alpha=0.3)
            ax.legend(loc="best", fontsize=8)
            panels.append(panel)
    fig.tight_layout()
    save_png(fig, path)
    return panels


STUDY_COLUMNS = ("task", "algo", "demo_quality", "dataset_demo_normalized", "demo_episodes", "seed",
                 "last10_normalized", "used_demos_normalized", "dataset", "run")
"""demo_study.csv: one row per run."""


def provenance_lines(run_dirs: list[Path]) -> list[str]:
    """What the runs ran on, from their own records: budgets (``summary.json``), library versions and
    project commits (``config.json``); a value that differs between runs is listed with its counts."""
    budgets: dict[int, int] = {}
    versions: dict[str, dict[str, int]] = {}
    resumed: dict[bool, list[str]] = {True: [], False: []}
    for run in run_dirs:
        try:
            summary = json.loads((run / "summary.json").read_text())
            config = json.loads((run / "config.json").read_text())
        except (OSError, json.JSONDecodeError):
            continue
        if summary.get("total_steps") is not None:
            budgets[int(summary["total_steps"])] = budgets.get(int(summary["total_steps"]), 0) + 1
        if summary.get("resumed_at"):
            # A summary from before env states were saved reseeded at every resume.
            reseeded = set(summary.get("reseeded_at", summary["resumed_at"]))
            for exact in (False, True):
                steps = [int(s) for s in summary["resumed_at"] if (s not in reseeded) == exact]
                if steps:
                    resumed[exact].append(f"{run.name} (at {', '.join(f'{s:,}' for s in steps)})")
        recorded = dict(config.get("versions") or {})
        dirty = recorded.pop("project_dirty", None)
        if recorded.get("project_commit"):
            # A run made from an edited tree did not run its commit's code: say so beside the commit.
            recorded["project_commit"] = recorded["project_commit"][:8] + (" with uncommitted changes" if dirty else "")
        for key, value in recorded.items():
            versions.setdefault(key, {})
            versions[key][str(value)] = versions[key].get(str(value), 0) + 1

    def listed(counts: dict, fmt=str) -> str:
        if len(counts) == 1:
            return fmt(next(iter(counts)))
        return ", ".join(f"{fmt(k)} ({n} runs)" for k, n in sorted(counts.items()))

    lines = [f"Runs: {len(run_dirs)}; env steps per run: {listed(budgets, lambda k: f'{k:,}')}."] if budgets else []
    if versions:
        commit = versions.pop("project_commit", None)
        lines.append("Versions (each run's config.json): "
                     + ", ".join(f"{k} {listed(v)}" for k, v in versions.items()) + "."
                     + (f" Project commit: {listed(commit)}." if commit else ""))
    if resumed[False]:
        # A resume that reseeded its training envs is, from that step on, not the run its command makes
        # uninterrupted: a reader reproducing it by the command should know.
        lines.append(f"Resumed after a stop with the training envs reseeded ({len(resumed[False])} run(s); their "
                     f"numbers from that step on are not an uninterrupted run's): " + ", ".join(resumed[False]) + ".")
    if resumed[True]:
        lines.append(f"Resumed after a stop with the simulator states restored ({len(resumed[True])} run(s); "
                     f"the numbers of an uninterrupted run): " + ", ".join(resumed[True]) + ".")
    return lines + [""] if lines else []


def write_study(runs: list[dict[str, Any]], out: Path, partial: list[Path], command: str) -> None:
    """The demo study's report folder: demo_study.md (the table and the figure), demo_study.csv (one row
    per run) and demo_study.png."""
    out.mkdir(parents=True, exist_ok=True)
    ordered = sorted(runs, key=lambda r: (r["domain"], r["task"], r["algo"], _quality_order(r["quality"]),
                                          r["episodes"], -1 if r["seed"] is None else r["seed"]))
    with open(out / "demo_study.csv", "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(STUDY_COLUMNS)
        for r in ordered:
            q = r["quality"]
            writer.writerow([f"{r['domain']}/{r['task']}", r["algo"], q["target"], q["level"], r["episodes"],
                             r["seed"], r["last"], r["used_demo_normalized"], r["dataset"], r["path"].name])
    plot_study(runs, out / "demo_study.png")
    lines = [f"Made by `{command}`.", ""] + provenance_lines([r["path"] for r in ordered])
    if partial:
        lines += [f"**Partial**: {len(partial)} run(s) unfinished and left out: "
                  + ", ".join(p.name for p in partial[:10]) + ("..." if len(partial) > 10 else ""), ""]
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


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m hypo_bench.report", description=__doc__.split("\n\n")[0])
    p.add_argument("paths", nargs="+", type=Path, help="run folders or folders holding them")
    p.add_argument("--plot", type=Path, help="write learning curves (PNG) here")
    p.add_argument("--markdown", action="store_true", help="print a Markdown table")
    p.add_argument("--compact", action="store_true", help="fewer columns: " + ", ".join(COMPACT).replace("%", "%%"))
    p.add_argument("--out", type=Path, help="write a report folder here (table.md, CSVs, curves, profiles)")
    p.add_argument("--allow-mixed", action="store_true",
                   help="aggregate runs of one task and algorithm even if their configs differ")
    p.add_argument("--renormalize", action="store_true",
                   help="normalize every run against its task's current shipped references, not the ones it "
                        "recorded (runs made before the task's data was remade)")
    p.add_argument("--demo-study", action="store_true",
                   help="a demo count/quality study: scores by (task, algo, demo quality, demo episodes); the runs "
                        "of one algorithm may differ only in their demos; --out writes demo_study.md/.csv/.png")
    args = p.parse_args(argv)
    if args.demo_study and (args.plot or args.compact):
        p.error("--plot and --compact are for the runs table; with --demo-study, --out writes the figure")
    try:
        runs = find_runs(args.paths)
        partial = unfinished_runs(args.paths)
        if not runs:
            raise HarnessError("no finished run folders found (folders with summary.json and metrics.csv)"
                               + (f"; {len(partial)} unfinished" if partial else ""))
        if partial:
            print(f"hypo_bench.report: note: partial results: {len(partial)} unfinished run(s) left out",
                  file=sys.stderr)
        if args.demo_study:
            study = study_runs(runs, allow_mixed=args.allow_mixed)
            print(study_table(study))
            if args.out:
                command = "python -m hypo_bench.report " + " ".join(sys.argv[1:] if argv is None else argv)
                write_study(study, args.out, partial, command)
                print(f"demo study: {args.out / 'demo_study.md'}")
            return 0
        if args.renormalize and args.demo_study:
            raise HarnessError("--renormalize is for the runs table, not --demo-study")
        groups = group_runs(runs, allow_mixed=args.allow_mixed, renormalize=args.renormalize)
        print(table(groups, markdown=args.markdown, compact=args.compact))
        if args.plot:
            plot(groups, args.plot)
            print(f"curves: {args.plot}")
        if args.out:
            command = "python -m hypo_bench.report " + " ".join(sys.argv[1:] if argv is None else argv)
            write_report(groups, args.out, partial, command)
            print(f"report: {args.out / 'table.md'}")
    except HarnessError as exc:
        print(f"hypo_bench.report: error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
