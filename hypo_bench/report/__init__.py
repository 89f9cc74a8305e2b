"""Reports from run folders: the baselines table and report folder, and the demo study.

The command line is ``python -m hypo_bench.report`` (:mod:`hypo_bench.report.cli`). The modules:

* :mod:`~hypo_bench.report.runs`: finding and reading run folders, renormalizing them, grouping the seeds
  of one experiment (refusing runs whose recorded configs differ), and the provenance of a set of runs;
* :mod:`~hypo_bench.report.stats`: IQM, bootstrap intervals and probabilities of improvement (rliable);
* :mod:`~hypo_bench.report.tables`: the runs table and the report folder (CSVs and table.md);
* :mod:`~hypo_bench.report.figures`: learning curves and performance profiles;
* :mod:`~hypo_bench.report.demo_study`: the demo count/quality study's table, CSV and figure;
* :mod:`~hypo_bench.report.headline`: the README's headline table, from report folders (``--headline``).
"""

from hypo_bench.report.cli import main
from hypo_bench.report.demo_study import (
    STUDY_COLUMNS,
    STUDY_SEEDS_NOTE,
    plot_study,
    study_cells,
    study_datasets,
    study_runs,
    study_table,
    write_study,
)
from hypo_bench.report.figures import is_online, plot, plot_profiles, save_png
from hypo_bench.report.headline import headline_table, read_report
from hypo_bench.report.runs import (
    DEMO_MARGIN,
    config_identity,
    find_runs,
    group_runs,
    load_run,
    provenance_lines,
    refuse_mixed,
    renormalize_run,
    unfinished_runs,
)
from hypo_bench.report.stats import (
    IMPROVEMENT_COLUMNS,
    aggregate_rows,
    cross_task_matrices,
    curve_band,
    improvement_rows,
    iqm_interval,
)
from hypo_bench.report.tables import COMPACT, table, write_report

__all__ = [
    "COMPACT", "DEMO_MARGIN", "IMPROVEMENT_COLUMNS", "STUDY_COLUMNS", "STUDY_SEEDS_NOTE", "aggregate_rows",
    "config_identity", "cross_task_matrices", "curve_band", "find_runs", "group_runs", "headline_table",
    "improvement_rows", "iqm_interval", "is_online", "load_run", "main", "plot", "plot_profiles", "plot_study",
    "provenance_lines", "read_report", "refuse_mixed", "renormalize_run", "save_png", "study_cells", "study_datasets",
    "study_runs", "study_table", "table", "unfinished_runs", "write_report", "write_study",
]
