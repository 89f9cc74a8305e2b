"""The headline table (``report --headline``): the README's is the command's output on results/, and its
numbers are the reports' own."""

from __future__ import annotations

import csv
import json
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from hypo_bench import report
from hypo_bench.report.headline import read_report

ROOT = Path(__file__).resolve().parents[1]

# The README's command (a bash block just above the table) and the table itself.
README_TABLE = re.compile(r"```bash\n(python -m hypo_bench\.report --headline [^\n]*)\n```\n\n((?:\|[^\n]*\n)+)")


def _readme_headline() -> tuple[str, str]:
    match = README_TABLE.search((ROOT / "README.md").read_text())
    assert match, "README.md has no headline command followed by its table"
    return match.group(1), match.group(2)


def _readme_folders() -> list[Path]:
    command, _ = _readme_headline()
    args = shlex.split(command)[4:]
    paths = [a for i, a in enumerate(args) if not a.startswith("--") and args[i - 1] != "--note"]
    return [ROOT / part for path in paths for part in path.split("+")]


def test_the_readme_table_is_the_commands_output():
    # Run as written, from the repository's root: the README's table is its output byte for byte, so a
    # number edited by hand (or a report remade without the README) fails here.
    command, table = _readme_headline()
    argv = shlex.split(command)
    assert argv[0] == "python"
    done = subprocess.run([sys.executable, *argv[1:]], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert done.stdout == table


def test_the_headline_intervals_are_each_reports_aggregates():
    # Every (task, algorithm) of every folder the README reads: the IQM and interval equal the folder's
    # aggregates.csv to the last digit (same rliable bootstrap, reps and seed), and the seeds run and
    # passed are those of its table.md.
    for folder in _readme_folders():
        cells = read_report(folder)
        with open(folder / "aggregates.csv", newline="") as fh:
            rows = [r for r in csv.DictReader(fh) if not r["task"].startswith("all ")]
        assert {(r["task"], r["algo"]) for r in rows} == set(cells), folder
        table = (folder / "table.md").read_text()
        for r in rows:
            cell = cells[(r["task"], r["algo"])]
            assert cell.interval() == (float(r["IQM"]), float(r["IQM_low"]), float(r["IQM_high"])), (folder, r)
            assert len(cell.last) == int(r["runs"])
            assert f"| {r['task']} | {r['algo']} | {r['runs']} |" in table
            assert f"| {cell.passed} of {r['runs']} (" in table.split(f"| {r['task']} | {r['algo']} |")[1]


def test_the_demo_column_is_the_shipped_demo_line():
    # The demos column is the runs' recorded demo line (table.md); it is the shipped references' too, those of
    # the data the row's runs used (a data variant's for a run with data-changing env settings).
    from hypo_bench import registry

    _, table = _readme_headline()
    for line in table.splitlines()[2:]:
        cells = [c.strip() for c in line.strip("|").split("|")]
        domain, task = cells[0].split(" ")[0].rstrip(",").split("/")
        folder = ROOT / re.search(r"\((results/[^)]+)/table\.md\)", cells[-1]).group(1)
        dom = registry.get_domain(domain)
        tsk = registry.get_task(dom, task)
        configs = [json.loads(p.read_text()) for p in sorted((folder / "records").glob("*/config.json"))]
        # a report without records predates them: its runs were the bare commands (its NOTE), the default data
        env_configs = [c["train"]["env_config"] for c in configs if (c["domain"], c["task"]) == (domain, task)] or [{}]
        data_dirs = {registry.task_data_dir(domain, tsk, env_config) for env_config in env_configs}
        assert len(data_dirs) == 1, (line, data_dirs)  # one row, one dataset
        data = data_dirs.pop()
        refs = json.loads((data / "references.json").read_text())
        assert cells[-2] == f"{refs['demo_normalized']:.1f}", line


def _runs(root: Path, task: str, algo: str, levels: list[float], demo: float = 27.5) -> None:
    """Finished runs of one task and algorithm, each evaluating at one level (so that is its last-10 mean)."""
    for seed, level in enumerate(levels):
        run = root / f"{task}-{algo}-s{seed}"
        run.mkdir(parents=True)
        with open(run / "metrics.csv", "w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(["step", "eval/normalized_score"])
            writer.writerows([[1000 * k, level] for k in range(12)])
        summary = {"domain": "mujoco", "task": task, "algo": algo, "seed": seed, "reward": "sparse",
                   "total_steps": 2_002_944 if algo != "bc" else 50_000, "final_normalized_score": level,
                   "final_success_rate": 0.0, "steps_per_second": 1.0,
                   "references": {"random": 0.0, "expert": 1.0, "demo_normalized": demo}}
        (run / "summary.json").write_text(json.dumps(summary))
        (run / "config.json").write_text(json.dumps({"algo_config": {}, "train": {"seed": seed}}))


def _report(runs: Path, out: Path) -> None:
    assert report.main([str(runs), "--out", str(out)]) == 0


def test_a_row_group_merges_its_folders_and_links_the_ones_it_used(tmp_path, capsys):
    _runs(tmp_path / "a", "hopper", "hypo", [60.0, 90.0, 80.0])
    _runs(tmp_path / "a", "hopper", "ppo", [1.0, 2.0])
    _runs(tmp_path / "a", "walker2d", "hypo", [10.0, 20.0, 30.0])
    _runs(tmp_path / "b", "hopper", "ppo", [3.0, 4.0, 5.0])
    _runs(tmp_path / "b", "hopper", "bc", [40.0, 50.0, 60.0])
    _report(tmp_path / "a", tmp_path / "results" / "a")
    _report(tmp_path / "b", tmp_path / "results" / "b")
    out = tmp_path / "docs" / "headline.md"
    capsys.readouterr()
    group = f"{tmp_path / 'results' / 'a'}+{tmp_path / 'results' / 'b'}"
    assert report.main(["--headline", group, "--note", "mujoco/hopper=MuJoCo 3", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    lines = printed.splitlines()
    assert lines[0] == "| task (budget) | HYPO | PPO (sparse) | BC | demos | report |"
    # Hopper before Walker2d (the domain's order); b's PPO replaces a's; BC's gradient steps are not the budget;
    # 52.5 = Demo + 25: the seeds at 60, 90 and 80 passed, as did BC's at 60 (its evaluations are its own).
    def cell(levels, passed):
        point, low, high = report.iqm_interval(levels)
        return f"{point:.1f} [{low:.1f}, {high:.1f}] ({passed}/{len(levels)})"

    a, b = "[a](../results/a/table.md)", "[b](../results/b/table.md)"
    assert lines[2] == (f"| mujoco/hopper, MuJoCo 3 (2M) | {cell([60.0, 90.0, 80.0], 3)} | "
                        f"{cell([3.0, 4.0, 5.0], 0)} | {cell([40.0, 50.0, 60.0], 1)} | 27.5 | {a}, {b} |")
    assert lines[3] == f"| mujoco/walker2d (2M) | {cell([10.0, 20.0, 30.0], 0)} | | | 27.5 | {a} |"
    assert cell([3.0, 4.0, 5.0], 0).startswith("4.0 [")  # the IQM of 3 runs is their mean
    assert out.read_text() == printed


def test_headline_refuses_run_folders_and_run_options(tmp_path, capsys):
    _runs(tmp_path / "runs", "hopper", "hypo", [1.0])
    assert report.main(["--headline", str(tmp_path / "runs")]) == 2
    assert "cannot read the report" in capsys.readouterr().err
    _report(tmp_path / "runs", tmp_path / "report")
    assert report.main(["--headline", str(tmp_path / "report"), "--note", "mujoco/hoper=x"]) == 2
    assert "--note names tasks not in the reports: mujoco/hoper" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        report.main(["--headline", str(tmp_path / "runs"), "--compact"])
    with pytest.raises(SystemExit):
        report.main([str(tmp_path / "runs"), "--note", "mujoco/hopper=x"])
