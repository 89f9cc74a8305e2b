"""The report's statistics, all by rliable with a fixed bootstrap seed: interquartile means with 95%
stratified-bootstrap intervals, the band of a mean learning curve, and probabilities of improvement."""

from __future__ import annotations

from typing import Any

import numpy as np

from hypo_bench.report.runs import Groups

IMPROVEMENT_COLUMNS = ["task", "algo", "P(hypo > algo)", "low", "high"]
"""The columns of improvement.csv, one row per task and baseline."""


def aggregate_iqm(scores: np.ndarray) -> float:
    """rliable's IQM (``metrics.aggregate_iqm``: scipy's 25% ``trim_mean`` of all scores) by the same numpy
    operations, so the same bits, without scipy's per-call argument handling, which is most of a
    bootstrap's time (thousands of calls per interval)."""
    flat = np.ravel(np.asarray(scores, dtype=float))
    if flat.size == 0 or np.isnan(flat).any():
        return float("nan")
    low = int(0.25 * flat.size)
    high = flat.size - low
    return np.mean(np.partition(flat, (low, high - 1))[low:high])


def probability_of_improvement(scores_x: np.ndarray, scores_y: np.ndarray) -> float:
    """rliable's ``metrics.probability_of_improvement`` (per task the Mann-Whitney U of x over y divided by the
    pairs, averaged over tasks) with U counted directly (x wins a pair, half a tie): the same bits as scipy's
    rank sums for any realistic number of runs, without ``mannwhitneyu``'s per-call cost."""
    per_task = []
    for task in range(scores_x.shape[1]):
        x, y = scores_x[:, task], scores_y[:, task]
        if np.array_equal(x, y):
            per_task.append(0.5)
            continue
        diff = x[:, None] - y[None, :]
        wins = np.count_nonzero(diff > 0) + 0.5 * np.count_nonzero(diff == 0)
        per_task.append(wins / (x.size * y.size) if not np.isnan(diff).any() else float("nan"))
    return np.mean(per_task)


def iqm_interval(scores: np.ndarray, reps: int = 2000, seed: int = 0) -> tuple[float, float, float]:
    """IQM of ``scores`` (one per run) with rliable's 95% stratified-bootstrap interval."""
    from rliable import library as rly

    np.random.seed(seed)  # rliable's bootstrap draws from numpy's global generator
    point, interval = rly.get_interval_estimates({"x": np.asarray(scores, float)[:, None]},
                                                 lambda x: np.array([aggregate_iqm(x)]), reps=reps)
    return float(point["x"][0]), float(interval["x"][0, 0]), float(interval["x"][1, 0])


def curve_band(stack: np.ndarray, reps: int = 500) -> tuple[np.ndarray, np.ndarray] | None:
    """The 95% stratified-bootstrap interval (rliable) of the mean over runs at every evaluation
    (``stack``: runs x evaluations); None with fewer than 2 runs or missing evaluations."""
    if stack.shape[0] < 2 or not np.all(np.isfinite(stack)):
        return None
    from rliable import library as rly

    np.random.seed(0)
    _, interval = rly.get_interval_estimates({"c": stack}, lambda x: np.mean(x, axis=0), reps=reps)
    return interval["c"][0], interval["c"][1]


def _aggregates() -> dict[str, Any]:
    from rliable import metrics

    return {"IQM": aggregate_iqm, "median": metrics.aggregate_median, "mean": metrics.aggregate_mean}


def last_scores(runs: list[dict[str, Any]]) -> np.ndarray:
    """The runs' last-evaluations means, one per run."""
    return np.array([r["last"] for r in runs], dtype=float)


def cross_task_matrices(groups: Groups) -> dict[str, np.ndarray]:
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
        matrix = np.stack([last_scores(c) for c in columns], axis=1)
        if np.all(np.isfinite(matrix)):
            out[algo] = matrix
    return out


def aggregate_rows(groups: Groups, reps: int = 2000, seed: int = 0) -> list[dict[str, Any]]:
    """Per task and algorithm, and across tasks (for algorithms with as many runs on every task): IQM,
    median and mean of the runs' last-10 means with rliable's 95% stratified-bootstrap intervals."""
    from rliable import library as rly

    names = list(_aggregates())

    def row(task: str, algo: str, matrix: np.ndarray) -> dict[str, Any]:
        np.random.seed(seed)  # rliable's bootstrap draws from numpy's global generator
        funcs = _aggregates()
        points, intervals = rly.get_interval_estimates(
            {algo: matrix}, lambda x: np.array([funcs[n](x) for n in names]), reps=reps)
        point, interval = points[algo], intervals[algo]
        return {"task": task, "algo": algo, "runs": matrix.shape[0],
                **{n: point[i] for i, n in enumerate(names)},
                **{f"{n}_low": interval[0, i] for i, n in enumerate(names)},
                **{f"{n}_high": interval[1, i] for i, n in enumerate(names)}}

    rows = []
    for (domain, task, algo), runs in groups.items():
        scores = last_scores(runs)
        if np.all(np.isfinite(scores)):
            rows.append(row(f"{domain}/{task}", algo, scores[:, None]))
    for algo, matrix in cross_task_matrices(groups).items():
        rows.append(row(f"all {matrix.shape[1]} tasks", algo, matrix))
    return rows


REFERENCES = ("hypo", "mahypo")
"""The algorithms whose improvement a report measures, the first a task has: HYPO, or HYPO for a team."""


def improvement_rows(groups: Groups, references: tuple[str, ...] = REFERENCES, reps: int = 2000,
                     seed: int = 0) -> list[dict[str, Any]]:
    """The probability that the task's reference (the first of ``references`` it has runs of) improves on each
    other algorithm (rliable), per task and across tasks, with 95% stratified-bootstrap intervals."""
    from rliable import library as rly

    def row(task: str, algo: str, x: np.ndarray, y: np.ndarray) -> dict[str, Any]:
        np.random.seed(seed)
        point, interval = rly.get_interval_estimates({"p": (x, y)}, probability_of_improvement, reps=reps)
        values = (task, algo, float(point["p"]), float(np.ravel(interval["p"])[0]), float(np.ravel(interval["p"])[1]))
        return dict(zip(IMPROVEMENT_COLUMNS, values, strict=True))

    rows = []
    for domain, task in sorted({(d, t) for d, t, _ in groups}):
        reference = next((a for a in references if (domain, task, a) in groups), None)
        if reference is None:
            continue
        ref = groups[(domain, task, reference)]
        for (d, t, algo), runs in groups.items():
            if (d, t) != (domain, task) or algo == reference:
                continue
            x, y = last_scores(ref)[:, None], last_scores(runs)[:, None]
            if np.all(np.isfinite(x)) and np.all(np.isfinite(y)):
                rows.append(row(f"{domain}/{task}", algo, x, y))
    matrices = cross_task_matrices(groups)
    reference = next((a for a in references if a in matrices), None)
    if reference is not None:
        for algo, matrix in matrices.items():
            if algo != reference:
                rows.append(row(f"all {matrix.shape[1]} tasks", algo, matrices[reference], matrix))
    return rows
