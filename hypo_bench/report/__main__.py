"""``python -m hypo_bench.report``: see :mod:`hypo_bench.report.cli`."""

import sys

from hypo_bench.report.cli import main

sys.exit(main())
