"""Count what hostile ``--set`` values do at planning time (docs/reliability.md, "Settings and flags").

    python benchmarks/hostile_settings.py --draw inputs.json            # draw the inputs once
    python benchmarks/hostile_settings.py --plan inputs.json            # plan each on this tree; count

Draws, with the strategies of ``tests/test_ranges.py`` (derandomized: the same inputs every time), ``--examples``
values per config (each algorithm's on mujoco/hopper, the loop's, MuJoCo's and football's environment), then
plans each one with ``make_plan`` and counts: accepted, refused with one HarnessError line, refused by a domain or
an algorithm error (one line on the command line too), and anything else (a traceback). Run ``--plan`` with
another tree first on ``PYTHONPATH`` to count the code before a change on the same inputs.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import io
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def draw(examples: int) -> list[list]:
    sys.path.insert(0, str(ROOT / "tests"))
    import test_ranges as tr
    from hypothesis import given, settings

    from hypo_bench import registry as reg
    from hypo_bench.config import TrainConfig

    cases = [("mujoco", "hopper", a, reg.get_algorithm(a).config_class, "", ()) for a in tr.ALGOS]
    cases.append(("mujoco", "hopper", "ppo", TrainConfig, "train.", ("env_config",)))
    for domain, task in tr.ENV_TASKS:
        config_class = reg.get_task(reg.get_domain(domain), task).config_class
        cases.append((domain, task, "ppo", config_class, "env.", ("v5_kwargs",)))
    out: list[list] = []
    def collector(domain: str, task: str, algo: str, strategy):
        @settings(max_examples=examples, database=None, derandomize=True)
        @given(pair=strategy)
        def collect(pair):
            out.append([domain, task, algo, pair[0], pair[1]])

        return collect

    for domain, task, algo, cls, prefix, skip in cases:
        collector(domain, task, algo, tr.generated(cls, prefix, skip))()
    return out


def plan_all(inputs: list[list]) -> tuple[collections.Counter, collections.Counter]:
    from hypo_bench.plan import make_plan
    from hypo_bench.registry import HarnessError

    counts: collections.Counter = collections.Counter()
    crashes: collections.Counter = collections.Counter()
    for domain, task, algo, key, value in inputs:
        try:
            with contextlib.redirect_stderr(io.StringIO()):
                make_plan(domain, task, algo, settings={key: value})
            outcome = "accepted"
        except HarnessError as exc:
            outcome = "refused (one line)" if "\n" not in str(exc) else "refused (several lines)"
        except Exception as exc:  # counted, not raised: the point is how many
            if type(exc).__name__ in ("DomainError", "AlgorithmError"):
                outcome = f"refused ({type(exc).__name__})"
            else:
                outcome = "traceback"
                crashes[f"{type(exc).__name__}: {str(exc)[:80]}"] += 1
        counts[outcome] += 1
    return counts, crashes


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--draw", type=Path, help="write the drawn inputs here")
    p.add_argument("--plan", type=Path, help="plan the inputs of this file and print the counts")
    p.add_argument("--examples", type=int, default=150, help="values per config (default: the ci profile's 150)")
    args = p.parse_args()
    if args.draw:
        inputs = draw(args.examples)
        args.draw.write_text(json.dumps(inputs))
        print(f"{len(inputs)} inputs -> {args.draw}")
    if args.plan:
        counts, crashes = plan_all(json.loads(args.plan.read_text()))
        print(dict(counts))
        for what, n in crashes.most_common(10):
            print(f"  {n} x {what}")


if __name__ == "__main__":
    main()
