"""The headline table: per task and report, each algorithm's IQM with its 95% interval and its seeds
passing, from report folders made by ``python -m hypo_bench.report RUNS --out FOLDER``.

    python -m hypo_bench.report --headline results/baselines/mujoco-hopper results/mujoco-suite+results/mujoco-suite-ppo

Run folders are not kept, so the table is computed from what a report folder keeps: each seed's
last-10 mean and the step it passed Demo + 25 (``scores.csv``), and per algorithm its budget and
demo line (the runs table of ``table.md``: the runs' recorded ``demo_normalized``). The IQM and its
interval are :func:`~hypo_bench.report.stats.iqm_interval`'s, the numbers of the folder's own report.
``A+B`` makes one row group of several folders: a later folder's (task, algorithm) replaces an
earlier one's (e.g. a suite's HYPO runs beside its sparse PPO runs reported apart).
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass
from pathlib import Path

from hypo_bench.registry import HarnessError
from hypo_bench.report.figures import is_online
from hypo_bench.report.stats import iqm_interval
from hypo_bench.report.tables import HEADER

COLUMNS = {"hypo": "HYPO", "ppo": "PPO (sparse)", "bc": "BC", "gail": "GAIL", "pofd": "POfD", "logo": "LOGO",
           "mahypo": "MA-HYPO", "mappo": "MAPPO (sparse)", "magail": "MA-GAIL", "mabc": "BC (per agent)"}
"""The algorithms' columns, in order, with their headers; another algorithm gets a column of its own name."""


@dataclass
class Cell:
    """One algorithm's runs on one task, as one report folder keeps them."""

    folder: Path
    last: list[float]
    passed: int
    steps: str
    demo: str

    def interval(self) -> tuple[float, float, float]:
        """The IQM of the seeds' last-10 means and its 95% interval, as the folder's report computed them."""
        return iqm_interval(self.last)


def _runs_table(folder: Path) -> dict[tuple[str, str], dict[str, str]]:
    """The cells of ``table.md``'s runs table (the ``--markdown`` table of :data:`HEADER`) by (task, algo)."""
    try:
        lines = (folder / "table.md").read_text().splitlines()
    except OSError as exc:
        raise HarnessError(f"cannot read the report in {folder}: {exc}") from exc
    head = "| " + " | ".join(HEADER) + " |"
    if head not in lines:
        raise HarnessError(f"{folder / 'table.md'} has no runs table (a report made by --out)")
    rows = {}
    for line in lines[lines.index(head) + 2:]:
        if not line.startswith("|"):
            break
        cells = dict(zip(HEADER, (c.strip() for c in line.strip("|").split("|")), strict=True))
        rows[(cells["domain/task"], cells["algo"])] = cells
    return rows


def read_report(folder: Path) -> dict[tuple[str, str], Cell]:
    """A report folder's runs by (task, algo): each seed's last-10 mean and pass from ``scores.csv``, the
    budget and demo line from ``table.md``."""
    table = _runs_table(folder)
    try:
        with open(folder / "scores.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
    except OSError as exc:
        raise HarnessError(f"cannot read the report in {folder}: {exc}") from exc
    cells: dict[tuple[str, str], Cell] = {}
    for row in rows:
        key = (row["task"], row["algo"])
        if key not in table:
            raise HarnessError(f"{folder}: {key[0]} {key[1]} is in scores.csv but not in table.md")
        cell = cells.setdefault(key, Cell(folder, [], 0, table[key]["steps"], table[key]["demo"]))
        cell.last.append(float(row["last10_normalized"]))
        cell.passed += bool(row["passed_step"])
    return cells


def _task_order(task: str) -> tuple[int, int]:
    """A task's place within its domain (the domain's own order of tasks; unknown ones last)."""
    from hypo_bench import registry as reg

    domain, _, name = task.partition("/")
    try:
        names = list(reg.registry().domains[domain].tasks)
    except KeyError:
        return (1, 0)
    return (0, names.index(name)) if name in names else (1, 0)


def _budget(steps: set[str]) -> str:
    """Env-step budgets (the report's ``2,002,944``) to two significant figures: ``2M``, ``300k``."""
    out = []
    numbers = {int(n.replace(",", "")) for text in steps for n in text.split("/")}  # a group of several: "a/b"
    for step in sorted(numbers):
        n = float(f"{step:.2g}")
        out.append(f"{n / 1e6:g}M" if n >= 1e6 else f"{n / 1e3:g}k" if n >= 1e3 else f"{n:g}")
    return "/".join(dict.fromkeys(out))


def _score(cell: Cell) -> str:
    """``IQM [low, high] (passed/seeds)``; ``(seeds)`` alone if the demo line, and so a pass, is unknown."""
    point, low, high = cell.interval()
    seeds = f"{len(cell.last)}" if cell.demo == "n/a" else f"{cell.passed}/{len(cell.last)}"
    return f"{point:.1f} [{low:.1f}, {high:.1f}] ({seeds})"


def _link(folder: Path, root: Path, base: Path) -> str:
    """A Markdown link to ``folder``'s table.md, named relative to ``root``, addressed relative to ``base``."""
    name = Path(os.path.relpath(folder, root)).as_posix()
    return f"[{name}]({Path(os.path.relpath(folder / 'table.md', base)).as_posix()})"


def headline_table(groups: list[list[Path]], notes: dict[str, str] | None = None, base: Path = Path(".")) -> str:
    """The Markdown table: one row per task of each group of report folders; per algorithm
    ``IQM [low, high] (passed/seeds)``; the demo line; links to the folders the row came from (relative
    to ``base``, where the table is written). ``notes``: text after a task's name (its simulator, say)."""
    notes = notes or {}
    folders = [f for group in groups for f in group]
    root = Path(os.path.commonpath([f.resolve().parent for f in folders]))
    rows = []
    for group in groups:
        merged: dict[tuple[str, str], Cell] = {}
        for folder in group:
            merged.update(read_report(folder))
        tasks = sorted({t for t, _ in merged}, key=lambda t: (_task_order(t), t))
        rows += [(task, {a: c for (t, a), c in merged.items() if t == task}) for task in tasks]
    unknown = set(notes) - {t for t, _ in rows}
    if unknown:
        raise HarnessError(f"--note names tasks not in the reports: {', '.join(sorted(unknown))}")
    algos = [a for a in COLUMNS if any(a in cells for _, cells in rows)]
    algos += sorted({a for _, cells in rows for a in cells} - set(algos))
    out = ["| task (budget) | " + " | ".join(COLUMNS.get(a, a) for a in algos) + " | demos | report |",
           "|" + "---|" * (len(algos) + 3)]
    for task, cells in rows:
        online = {c.steps for a, c in cells.items() if is_online(a.split(" ")[0], {})}
        label = task + (f", {notes[task]}" if task in notes else "")
        label += f" ({_budget(online or {c.steps for c in cells.values()})})"
        scores = [_score(cells[a]) if a in cells else "" for a in algos]
        demo = "/".join(sorted({c.demo for c in cells.values()}))
        used = list(dict.fromkeys(c.folder for c in cells.values()))
        links = ", ".join(_link(f, root, base.resolve()) for f in sorted(used, key=folders.index))
        out.append("|" + "|".join(f" {c} " if c else " " for c in [label, *scores, demo, links]) + "|")
    return "\n".join(out)
