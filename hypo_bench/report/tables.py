"""The baselines report's tables: the runs table (plain text or Markdown), and the report folder with its
CSVs, its Markdown page and its figures."""

from __future__ import annotations

import csv
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from hypo_bench.report.figures import plot, plot_profiles
from hypo_bench.report.runs import Groups, as_float, diverged_lines, partial_lines, provenance_lines, write_records
from hypo_bench.report.stats import IMPROVEMENT_COLUMNS, REFERENCES, aggregate_rows, improvement_rows, iqm_interval

HEADER = ["domain/task", "algo", "seeds", "steps", "last-10 mean per seed", "IQM [95% CI]",
          "passed demo + 25 (first step)", "final normalized (mean, min..max)", "final success", "demo", "steps/s"]
"""The columns of the runs table."""

COMPACT = ("algo", "seeds", "steps", "passed demo + 25 (first step)", "last-10 mean per seed", "IQM [95% CI]",
           "demo")
"""The columns of ``--compact`` (the per-task tables of docs/results.md)."""


def table(groups: Groups, markdown: bool = True, compact: bool = False) -> str:
    """The runs table: one row per (domain, task, algorithm), as Markdown or aligned plain text."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN groups (no references) print nan
        return _table(groups, markdown, compact)


def _row(domain: str, task: str, algo: str, runs: list[dict[str, Any]]) -> list[str]:
    """One group's cells, in :data:`HEADER`'s order."""
    final = np.array([as_float(r["summary"]["final_normalized_score"]) for r in runs])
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
    success = np.array([as_float(r["summary"]["final_success_rate"]) for r in runs])
    sps = np.array([as_float(r["summary"]["steps_per_second"]) for r in runs])
    steps = sorted({int(r["summary"]["total_steps"]) for r in runs})
    demo = [(r["summary"].get("references") or {}).get("demo_normalized") for r in runs]
    demo = [d for d in demo if d is not None]
    return [
        f"{domain}/{task}", algo, str(len(runs)), "/".join(f"{s:,}" for s in steps),
        ", ".join(f"{x:.1f}" for x in last), iqm, passed_text,
        f"{np.nanmean(final):.1f} ({np.nanmin(final):.1f}..{np.nanmax(final):.1f})", f"{np.nanmean(success):.2f}",
        f"{np.mean(demo):.1f}" if demo else "n/a", f"{np.nanmean(sps):,.0f}",
    ]


def _table(groups: Groups, markdown: bool, compact: bool = False) -> str:
    header = list(HEADER)
    lines = [_row(domain, task, algo, runs) for (domain, task, algo), runs in groups.items()]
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


def _markdown(rows: list[dict[str, Any]], columns: list[str]) -> str:
    """``rows`` as a Markdown table of ``columns`` (probabilities to 3 decimals, scores to 1)."""
    def cell(v: Any) -> str:
        return f"{v:.3f}" if isinstance(v, float) and abs(v) < 1.5 and not float(v).is_integer() else (
            f"{v:.1f}" if isinstance(v, float) else str(v))

    out = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    out += ["| " + " | ".join(cell(r[c]) for c in columns) + " |" for r in rows]
    return "\n".join(out)


def _write_csvs(groups: Groups, out: Path, aggregates: list[dict[str, Any]],
                improvements: list[dict[str, Any]]) -> None:
    """scores.csv (one row per run), aggregates.csv and improvement.csv."""
    with open(out / "scores.csv", "w", newline="") as fh:
        writer = csv.writer(fh)
        writer.writerow(["task", "algo", "seed", "last10_normalized", "final_normalized", "passed_step", "run"])
        for (d, t, algo), runs in groups.items():
            for r in runs:
                writer.writerow([f"{d}/{t}", algo, r["summary"].get("seed"), r["last"],
                                 r["summary"].get("final_normalized_score"), r["passed_step"], r["path"].name])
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


def _renormalized_lines(groups: Groups) -> list[str]:
    """One line per task and recorded scale that ``--renormalize`` read on the current references."""
    rescaled: dict[tuple[str, str, float, float], dict[str, Any]] = {}
    for (d, t, _), rs in groups.items():
        for r in rs:
            old, new = r["summary"].get("renormalized_from"), r["summary"]["references"]
            if old and (old["random"], old["expert"]) != (new["random"], new["expert"]):
                rescaled[(d, t, old["random"], old["expert"])] = new
    lines = []
    for (d, t, old_random, old_expert), new in sorted(rescaled.items()):
        lines += [f"Renormalized: {d}/{t} runs recorded random {old_random:,.1f} and expert {old_expert:,.1f}; "
                  f"read here against the current {new['random']:,.1f} and {new['expert']:,.1f}.", ""]
    return lines


def _statistics_lines(aggregates: list[dict[str, Any]], improvements: list[dict[str, Any]],
                      team_tasks: tuple[str, ...] = ()) -> list[str]:
    """table.md's rliable sections: the aggregates, and HYPO's probabilities of improvement if any (on
    ``team_tasks``, multi-agent HYPO's)."""
    lines = ["## IQM, median and mean (rliable, 95% stratified bootstrap)", ""]
    lines.append(_markdown([{**r, "IQM [CI]": f"{r['IQM']:.1f} [{r['IQM_low']:.1f}, {r['IQM_high']:.1f}]",
                             "median [CI]": f"{r['median']:.1f} [{r['median_low']:.1f}, {r['median_high']:.1f}]",
                             "mean [CI]": f"{r['mean']:.1f} [{r['mean_low']:.1f}, {r['mean_high']:.1f}]"}
                            for r in aggregates], ["task", "algo", "runs", "IQM [CI]", "median [CI]", "mean [CI]"])
                 if aggregates else "(no finite scores)")
    if improvements:
        cells = [{**r, "P(HYPO > algo) [CI]": f"{r['P(hypo > algo)']:.2f} [{r['low']:.2f}, {r['high']:.2f}]"}
                 for r in improvements]
        team = f"; on {', '.join(team_tasks)}, of `mahypo`" if team_tasks else ""
        lines += ["", f"## Probability of improvement of HYPO (rliable{team})", "",
                  _markdown(cells, ["task", "algo", "P(HYPO > algo) [CI]"])]
    return lines


def write_report(groups: Groups, out: Path, partial: list[Path], command: str,
                 diverged: list[tuple[Path, dict[str, Any]]] = ()) -> None:
    """The report folder: table.md (everything, ready to paste), scores.csv, aggregates.csv,
    improvement.csv, curves.png, profiles.png, and the runs' records (:func:`write_records`: the folder
    can be reported again, alone or pooled with others); ``diverged`` runs are listed, not averaged."""
    out.mkdir(parents=True, exist_ok=True)
    write_records([r["path"] for rs in groups.values() for r in rs] + [run for run, _ in diverged], out)
    aggregates = aggregate_rows(groups)
    improvements = improvement_rows(groups)
    _write_csvs(groups, out, aggregates, improvements)
    plot(groups, out / "curves.png")
    has_profiles = plot_profiles(groups, out / "profiles.png")
    lines = [f"Made by `{command}`.", ""] + provenance_lines([r["path"] for rs in groups.values() for r in rs])
    lines += _renormalized_lines(groups) + partial_lines(partial) + diverged_lines(list(diverged))
    lines += ["## Runs", "", table(groups, markdown=True), ""]
    team_tasks = tuple(sorted({f"{d}/{t}" for d, t, a in groups
                               if a == REFERENCES[1] and (d, t, REFERENCES[0]) not in groups}))
    lines += _statistics_lines(aggregates, improvements, team_tasks)
    lines += ["", "![learning curves](curves.png)"]
    if has_profiles:
        lines += ["", "![performance profiles](profiles.png)"]
    (out / "table.md").write_text("\n".join(lines) + "\n")
