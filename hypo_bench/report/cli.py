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
refused; ``--renormalize`` reads every run against its task's current shipped references. A run whose
summary.json marks it diverged has no score: it is listed (with the step and what went non-finite),
never averaged.

    python -m hypo_bench.report runs/demo-study --demo-study [--out DIR]

``--demo-study`` reports a demo count/quality study (the sweep's ``demo-study`` preset; the paper's
Figure 5): runs of one task and algorithm that differ only in their demo dataset and episode count,
by (task, algorithm, demo quality, demo episodes); ``--out`` writes demo_study.md, .csv and .png.

    python -m hypo_bench.report --headline REPORT [REPORT+REPORT ...] [--note TASK=TEXT] [--out FILE]

``--headline`` prints the README's headline table from report folders (made by ``--out``): per task,
each algorithm's IQM with its interval and seeds passing, and a link to each report
(:mod:`hypo_bench.report.headline`); ``A+B`` is one row group of two folders.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hypo_bench.registry import HarnessError
from hypo_bench.report.demo_study import study_runs, study_table, write_study
from hypo_bench.report.figures import plot
from hypo_bench.report.headline import headline_table
from hypo_bench.report.runs import diverged_lines, find_runs, group_runs, split_diverged, unfinished_runs
from hypo_bench.report.tables import COMPACT, table, write_report


def _parser() -> argparse.ArgumentParser:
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
    p.add_argument("--label-by", action="append", default=[], metavar="KEY",
                   help="report the runs that set KEY (an algorithm, train. or env. setting, as given to --set) "
                        "apart from their algorithm's other runs, labelled 'ALGO KEY=VALUE' (repeatable)")
    p.add_argument("--demo-study", action="store_true",
                   help="a demo count/quality study: scores by (task, algo, demo quality, demo episodes); the runs "
                        "of one algorithm may differ only in their demos; --out writes demo_study.md/.csv/.png")
    p.add_argument("--headline", action="store_true",
                   help="the headline table from report folders (PATHS made by --out; A+B: one row group of two): per "
                        "task, each algorithm's IQM [95%% CI] (seeds passed Demo + 25/seeds), the demo line, the "
                        "report; --out FILE writes it there too (links relative to FILE)")
    p.add_argument("--note", action="append", default=[], metavar="TASK=TEXT",
                   help="with --headline: text after a task's name, e.g. uav/corridor=JSBSim")
    return p


def _headline(p: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    """``--headline``: print the table (and write it to ``--out``)."""
    if args.plot or args.compact or args.demo_study or args.allow_mixed or args.renormalize or args.label_by:
        p.error("--headline reads report folders: --plot, --compact, --demo-study, --allow-mixed, --renormalize "
                "and --label-by are for run folders")
    notes = dict(n.split("=", 1) for n in args.note if "=" in n)
    if len(notes) != len(args.note):
        p.error("--note takes TASK=TEXT")
    groups = [[Path(part) for part in str(path).split("+")] for path in args.paths]
    text = headline_table(groups, notes, base=args.out.parent if args.out else Path("."))
    print(text)
    if args.out:
        try:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(text + "\n")
        except OSError as exc:
            raise HarnessError(f"cannot write {args.out}: {exc}") from exc
    return 0


def main(argv: list[str] | None = None) -> int:
    """The command line: print the table (or the demo study's), write the figure and report folder asked
    for; 0 on success, 2 with one error line on a harness error."""
    p = _parser()
    args = p.parse_args(argv)
    if args.demo_study and args.label_by:
        p.error("--label-by is for the runs table; a demo study groups by its demos")
    if args.demo_study and (args.plot or args.compact):
        p.error("--plot and --compact are for the runs table; with --demo-study, --out writes the figure")
    if args.note and not args.headline:
        p.error("--note is for --headline")
    command = "python -m hypo_bench.report " + " ".join(sys.argv[1:] if argv is None else argv)
    try:
        if args.headline:
            return _headline(p, args)
        runs, diverged = split_diverged(find_runs(args.paths))
        partial = unfinished_runs(args.paths)
        if diverged:  # a diverged run has no score: listed, never averaged
            print("\n".join(diverged_lines(diverged)).strip())
        if not runs and diverged:
            return 0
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
                write_study(study, args.out, partial, command)
                print(f"demo study: {args.out / 'demo_study.md'}")
            return 0
        groups = group_runs(runs, allow_mixed=args.allow_mixed, renormalize=args.renormalize,
                            label_by=tuple(args.label_by))
        print(table(groups, markdown=args.markdown, compact=args.compact))
        if args.plot:
            plot(groups, args.plot)
            print(f"curves: {args.plot}")
        if args.out:
            write_report(groups, args.out, partial, command, diverged)
            print(f"report: {args.out / 'table.md'}")
    except HarnessError as exc:
        print(f"hypo_bench.report: error: {exc}", file=sys.stderr)
        return 2
    return 0
