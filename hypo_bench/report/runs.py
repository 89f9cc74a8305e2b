"""Run folders: finding them, reading their records, renormalizing their scores, and grouping the seeds of
one experiment (refusing runs whose recorded configs or reference scales differ)."""

from __future__ import annotations

import csv
import json
import shutil
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from domains.base import ReferenceScores
from hypo_bench import registry as reg
from hypo_bench.config import TrainConfig, config_dict, from_dict, neutral_fields
from hypo_bench.registry import HarnessError
from hypo_bench.rundir import LAST_EVALUATIONS

Groups = dict[tuple[str, str, str], list[dict[str, Any]]]
"""Loaded runs by (domain, task, algorithm label)."""

DEMO_MARGIN = 25.0
"""A run "passes the demos" at its first evaluation this many normalized points above them."""


def as_float(x: Any) -> float:
    """``x`` as a float, NaN for None."""
    return float("nan") if x is None else float(x)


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
    # One run reached twice (its folder and a report's records of it, or two reports' records) counts once.
    seen: dict[str, Path] = {}
    unique = []
    for run in runs:
        first = seen.setdefault(run.name, run)
        if first is run:
            unique.append(run)
        elif _summary_text(first) != _summary_text(run):
            raise HarnessError(f"two run folders named {run.name} with different summaries: {first} and {run}")
    return unique


def _summary_text(run: Path) -> Any:
    """A run's summary.json as a record (None if unreadable), to tell two copies of one run from two runs."""
    try:
        return _shipped_path(json.loads((run / "summary.json").read_text()))
    except (OSError, ValueError):
        return None


def split_diverged(runs: list[Path]) -> tuple[list[Path], list[tuple[Path, dict[str, Any]]]]:
    """``runs`` without the diverged ones (summary.json's ``"diverged"``: no score to average), and those apart
    with their record (``{"step", "what"}``)."""
    kept, diverged = [], []
    for run in runs:
        try:
            record = json.loads((run / "summary.json").read_text()).get("diverged")
        except (OSError, ValueError, AttributeError):  # ValueError: JSON and UTF-8 errors both
            record = None
        if record:
            record = record if isinstance(record, dict) else {"what": str(record)}
            diverged.append((run, record))
        else:
            kept.append(run)
    return kept, diverged


def diverged_lines(diverged: list[tuple[Path, dict[str, Any]]]) -> list[str]:
    """A report's list of the diverged runs it did not average (none: no lines)."""
    if not diverged:
        return []
    listed = ", ".join(f"{run.name} (step {record.get('step')}: {record.get('what')})" for run, record in diverged)
    return [f"**Diverged**: {len(diverged)} run(s), listed and not averaged: {listed}", ""]


def unfinished_runs(paths: list[Path]) -> list[Path]:
    """Run folders below ``paths`` that have a config but no summary yet (running, or stopped)."""
    out = []
    for root in paths:
        for cfg in sorted(root.rglob("config.json")) if root.is_dir() else []:
            if not (cfg.parent / "summary.json").is_file() and (cfg.parent / "metrics.csv").is_file():
                out.append(cfg.parent)
    return out


def config_record(run: Path) -> dict[str, Any]:
    """A run's ``config.json`` ({} if it is missing, unreadable or not a JSON object); its ``train``,
    ``demos`` and ``algo_config`` are tables or absent."""
    try:
        record = json.loads((run / "config.json").read_text())
    except (OSError, ValueError):  # ValueError: bad JSON, or bytes that are not UTF-8
        return {}
    if not isinstance(record, dict):
        return {}
    return {k: v for k, v in record.items() if k not in ("train", "demos", "algo_config") or isinstance(v, dict)}


NUMBER_OR_NONE = ("final_normalized_score", "final_success_rate", "steps_per_second", "final_dense_return",
                  "last_normalized_score", "last_dense_return", "last_success_rate")
"""summary.json's figures a report reads: each a number or null."""


def summary_problem(summary: Any) -> str | None:
    """What is wrong with the shape of a summary.json record (None if nothing): the values a report reads."""
    if not isinstance(summary, dict):
        return f"a JSON {type(summary).__name__}, not an object"
    for key in ("domain", "task", "algo"):
        if not isinstance(summary.get(key), str):
            return f"{key!r} is not a string"
    if not _is_number(summary.get("total_steps"), whole=True) or summary["total_steps"] < 0:
        return "'total_steps' is not a non-negative whole number"
    for key in NUMBER_OR_NONE:
        if key in ("final_normalized_score", "final_success_rate", "steps_per_second") and key not in summary:
            return f"no {key!r}"
        if summary.get(key) is not None and not _is_number(summary[key]):
            return f"{key!r} is not a number"
    for key in ("references", "demos", "renormalized_from"):
        if not isinstance(summary.get(key), dict | None):
            return f"{key!r} is not an object"
    for key in ("random", "expert", "demo_normalized"):
        value = (summary.get("references") or {}).get(key)
        if value is not None and not _is_number(value):
            return f"'references.{key}' is not a number"
    for key in ("resumed_at", "reseeded_at"):
        value = summary.get(key, [])
        if not (isinstance(value, list) and all(_is_number(s, whole=True) for s in value)):
            return f"{key!r} is not a list of steps"
    return None


def _is_number(x: Any, whole: bool = False) -> bool:
    return (isinstance(x, int) and not isinstance(x, bool)) or (not whole and isinstance(x, float))


def load_run(run: Path, renormalize: bool = False) -> dict[str, Any]:
    """A finished run: its summary, evaluation steps and normalized scores, the mean of its last
    evaluations (``last``) and the step at which it first passed the demos by :data:`DEMO_MARGIN`."""
    try:
        summary = json.loads((run / "summary.json").read_text())
        with open(run / "metrics.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
    except (OSError, ValueError, csv.Error) as exc:  # ValueError: bad JSON, or bytes that are not UTF-8
        detail = " ".join(str(exc).split())
        raise HarnessError(f"cannot read run folder {run}: {type(exc).__name__}: {detail}") from None
    problem = summary_problem(summary)
    if problem:
        raise HarnessError(f"{run / 'summary.json'} is not a run summary ({problem})")
    try:
        steps = np.array([float(r["step"]) for r in rows])
        scores = np.array([float(r["eval/normalized_score"] or "nan") for r in rows])
    except (KeyError, TypeError, ValueError) as exc:
        raise HarnessError(f"{run / 'metrics.csv'} is malformed ({type(exc).__name__}: {exc})") from None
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
    env_config = (config_record(run).get("train") or {}).get("env_config") or {}
    if not isinstance(env_config, dict):
        raise HarnessError(f"{run.name}: config.json's train.env_config is not an object, so it cannot be renormalized")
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


def _rebuilt(config_class: type, recorded: dict[str, Any] | None) -> dict[str, Any]:
    """A run's recorded config, rebuilt as a resume would (class defaults for fields it lacks); if a field it
    names no longer exists or a value is outside today's ranges, the record over the class defaults."""
    try:
        return config_dict(from_dict(config_class, recorded or {}, "recorded config"))
    except HarnessError:
        return {**config_dict(config_class()), **(recorded or {})}


def config_identity(run: Path) -> dict[str, Any]:
    """What must agree between the seeds of one aggregate: the algorithm's config, the loop's (but its
    neutral settings: the seed and display settings), the environment's and the demos (path and episodes)."""
    record = config_record(run)
    if not record:
        return {}
    demos = record.get("demos") or {}
    # Compared as a resume would rebuild them (from_dict): a setting added after a run was made is missing
    # from its record, and the run ran with that setting's default (which keeps the old behaviour).
    train = _rebuilt(TrainConfig, record.get("train"))
    algo_config = record.get("algo_config")
    try:
        algo_config = _rebuilt(reg.get_algorithm(str(record["algo"])).config_class, algo_config)
    except (KeyError, HarnessError):  # an algorithm no longer registered: its record as it stands
        pass
    neutral = neutral_fields(TrainConfig)
    # Local paths as a report's records keep them: the same shipped demos from two checkouts are one dataset.
    return _shipped_path({"algo_config": algo_config,
                          "train": {k: v for k, v in train.items() if k not in neutral},
                          "env": record.get("env"), "demos": [demos.get("path"), demos.get("episodes_used")]})


def _differences(a: Any, b: Any, prefix: str = "") -> list[str]:
    """The dotted keys at which two nested records differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for key in sorted(set(a) | set(b)):
            out += _differences(a.get(key), b.get(key), f"{prefix}{key}.")
        return out
    return [] if a == b else [prefix.rstrip(".")]


def reference_scale(summary: dict[str, Any]) -> list[Any]:
    """The references a run's normalized scores are on: runs on two scales (e.g. before and after their
    task's data was remade) cannot share an aggregate."""
    refs = summary.get("references") or {}
    return [refs.get("random"), refs.get("expert")]


def algo_label(summary: dict[str, Any]) -> str:
    """The algorithm a run is reported under: a dense-reward run apart from the sparse ones."""
    return summary["algo"] if summary.get("reward") != "dense" else f"{summary['algo']} (dense)"


def set_label(run: Path, label_by: tuple[str, ...]) -> str:
    """`` KEY=VALUE`` for each of ``label_by`` the run's own settings layer set (its command's ``--set``, or
    its sweep's), in the order given; "" if it set none of them."""
    settings = config_record(run).get("settings")
    settings = settings if isinstance(settings, dict) else {}
    return "".join(f" {key}={settings[key]}" for key in label_by if key in settings)


def group_runs(runs: list[Path], allow_mixed: bool = False, renormalize: bool = False,
               label_by: tuple[str, ...] = ()) -> Groups:
    """Runs by (domain, task, algorithm); runs of one group with different configs or references are
    refused unless ``allow_mixed`` (an aggregate over them would mix two experiments or two scales).
    ``renormalize``: every run against its task's current shipped references (:func:`renormalize_run`).
    ``label_by``: settings whose runs are grouped apart, as ``algo KEY=VALUE`` (:func:`set_label`): a
    switch measured against its algorithm's default in one report."""
    groups: Groups = defaultdict(list)
    for run in runs:
        data = load_run(run, renormalize)
        data["identity"] = {**config_identity(run), "references": reference_scale(data["summary"])}
        s = data["summary"]
        groups[(s["domain"], s["task"], algo_label(s) + set_label(run, label_by))].append(data)
    if not allow_mixed:
        refuse_mixed(groups, "one aggregate")
    return dict(sorted(groups.items()))


def refuse_mixed(groups: Groups, what: str, also: str = "") -> None:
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


def _counted(counts: dict[Any, int], fmt: Any = str) -> str:
    """One value as itself; several, each with its number of runs."""
    if len(counts) == 1:
        return fmt(next(iter(counts)))
    return ", ".join(f"{fmt(k)} ({n} run{'s' if n != 1 else ''})" for k, n in sorted(counts.items()))


def provenance_lines(run_dirs: list[Path]) -> list[str]:
    """What the runs ran on, from their own records: budgets (``summary.json``), library versions and
    project commits (``config.json``); a value that differs between runs is listed with its counts."""
    budgets: dict[int, int] = {}
    versions: dict[str, dict[str, int]] = {}
    resumed: dict[bool, list[str]] = {True: [], False: []}
    for run in run_dirs:
        try:
            summary = json.loads((run / "summary.json").read_text())
        except (OSError, ValueError):
            continue
        config = config_record(run)
        if summary_problem(summary):
            continue
        if summary.get("total_steps") is not None:
            budgets[int(summary["total_steps"])] = budgets.get(int(summary["total_steps"]), 0) + 1
        if summary.get("resumed_at"):
            # A summary without ``reseeded_at`` is from before env states were saved: it reseeded at every resume.
            reseeded = set(summary.get("reseeded_at", summary["resumed_at"]))
            for exact in (False, True):
                steps = [int(s) for s in summary["resumed_at"] if (s not in reseeded) == exact]
                if steps:
                    resumed[exact].append(f"{run.name} (at {', '.join(f'{s:,}' for s in steps)})")
        recorded = dict(config["versions"]) if isinstance(config.get("versions"), dict) else {}
        dirty = recorded.pop("project_dirty", None)
        if recorded.get("project_commit"):
            # A run made from an edited tree did not run its commit's code: say so beside the commit.
            recorded["project_commit"] = recorded["project_commit"][:8] + (" with uncommitted changes" if dirty else "")
        for key, value in recorded.items():
            versions.setdefault(key, {})
            versions[key][str(value)] = versions[key].get(str(value), 0) + 1

    lines = [f"Runs: {len(run_dirs)}; env steps per run: {_counted(budgets, lambda k: f'{k:,}')}."] if budgets else []
    if versions:
        commit = versions.pop("project_commit", None)
        lines.append("Versions (each run's config.json): "
                     + ", ".join(f"{k} {_counted(v)}" for k, v in versions.items()) + "."
                     + (f" Project commit: {_counted(commit)}." if commit else ""))
    if resumed[False]:
        # A resume that reseeded its training envs is, from that step on, not the run its command makes
        # uninterrupted: a reader reproducing it by the command should know.
        lines.append(f"Resumed after a stop with the training envs reseeded ({len(resumed[False])} run(s); their "
                     f"numbers from that step on are not an uninterrupted run's): " + ", ".join(resumed[False]) + ".")
    if resumed[True]:
        lines.append(f"Resumed after a stop with the simulator states restored ({len(resumed[True])} run(s); "
                     f"the numbers of an uninterrupted run): " + ", ".join(resumed[True]) + ".")
    return lines + [""] if lines else []


RECORDS = "records"
"""A report folder's copy of its runs' records (below it: one folder per run), so that it can be reported
again, pooled with others, once the run folders are gone."""


def _shipped_path(value: Any) -> Any:
    """A local absolute path in a record as it can be shipped: a path into the project's data from
    ``hypo_bench/data/`` on, any other by its last part; other values as they are."""
    if isinstance(value, dict):
        return {k: _shipped_path(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_shipped_path(v) for v in value]
    if isinstance(value, str) and value.startswith("/"):
        head, mark, tail = value.partition("/hypo_bench/data/")
        return f"hypo_bench/data/{tail}" if mark else Path(value).name
    return value


def write_records(runs: list[Path], folder: Path) -> None:
    """Copy each run's ``summary.json``, ``config.json`` and the evaluation rows and columns of its
    ``metrics.csv`` (all a report reads) to ``folder/records/<run>/``, replacing what was there; local
    paths as :func:`_shipped_path` gives them (the same shipped demos read from two checkouts compare equal)."""
    copies = {}
    for run in runs:
        try:
            with open(run / "metrics.csv", newline="") as fh:
                rows = list(csv.DictReader(fh))
            files = {name: json.loads((run / name).read_text()) for name in ("summary.json", "config.json")
                     if (run / name).is_file()}
        except (OSError, ValueError, csv.Error) as exc:
            raise HarnessError(f"cannot copy the records of {run}: {exc}") from None
        columns = [c for c in (rows[0] if rows else {}) if c in ("step", "wall_time_s") or c.startswith("eval/")]
        kept = [{c: r[c] for c in columns} for r in rows if r.get("eval/normalized_score") not in (None, "")]
        copies[run.name] = (files, columns, kept)
    fresh = folder / (RECORDS + ".new")
    shutil.rmtree(fresh, ignore_errors=True)
    for name, (files, columns, kept) in copies.items():
        (fresh / name).mkdir(parents=True)
        for file, record in files.items():
            (fresh / name / file).write_text(json.dumps(_shipped_path(record), indent=1) + "\n")
        with open(fresh / name / "metrics.csv", "w", newline="") as fh:
            writer = csv.DictWriter(fh, columns)
            writer.writeheader()
            writer.writerows(kept)
    # Swapped in whole, after every source was read: a report made from this folder's own records rewrites them.
    old = folder / (RECORDS + ".old")
    shutil.rmtree(old, ignore_errors=True)
    if (folder / RECORDS).exists():
        (folder / RECORDS).rename(old)
    fresh.rename(folder / RECORDS)
    shutil.rmtree(old, ignore_errors=True)


def partial_lines(partial: list[Path]) -> list[str]:
    """A report's note on the unfinished runs it left out (none: no lines)."""
    if not partial:
        return []
    return [f"**Partial**: {len(partial)} run(s) unfinished and left out: "
            + ", ".join(p.name for p in partial[:10]) + ("..." if len(partial) > 10 else ""), ""]
