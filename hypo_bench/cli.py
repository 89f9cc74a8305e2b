"""The ``hypo-bench`` console script: ``hypo-bench run ...``, ``hypo-bench demos ...``, ..."""

from __future__ import annotations

import importlib
import sys

COMMANDS = {
    "run": "hypo_bench.run",
    "demos": "hypo_bench.demos",
    "report": "hypo_bench.report",
    "fly": "hypo_bench.fly",
}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help") or argv[0] not in COMMANDS:
        print(f"usage: hypo-bench {{{','.join(COMMANDS)}}} [options]   (hypo-bench COMMAND --help)")
        return 0 if argv and argv[0] in ("-h", "--help") else 2
    module = importlib.import_module(COMMANDS[argv[0]])
    return int(module.main(argv[1:]) or 0)


if __name__ == "__main__":
    sys.exit(main())
