"""``python -m hypo_bench.run``: train one algorithm on one task into a run folder.

    python -m hypo_bench.run --domain uav                      # HYPO, default task and budget
    python -m hypo_bench.run --domain mujoco --task hopper --algo ppo --reward dense --steps 1e6
    python -m hypo_bench.run --domain mujoco --set learning_rate=1e-4 --set train.eval_episodes=10
    python -m hypo_bench.run --resume runs/mujoco-hopper-hypo-s0-b4848660
    python -m hypo_bench.run --list

Exit codes: 0 a finished run; 2 bad input (unknown names, a setting out of its range, a run that
cannot fit in memory, an unwritable folder, a run folder or checkpoint that is not one: one error
line, nothing already written is touched); 3 a run that diverged (a non-finite loss, parameter or
action: one line with the step and what went non-finite; the run folder keeps its last finite
checkpoint and summary.json says ``"diverged"``); 130 interrupted (resume it with ``--resume``).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from agents.base import AlgorithmError
from domains.base import DomainError
from hypo_bench import presets
from hypo_bench import registry as reg
from hypo_bench.config import FLAGS, TrainConfig, describe, flag_dest, flag_settings, parse_pairs, parse_value
from hypo_bench.plan import DEFAULT_ALGO, Plan, create_folder, execute, make_plan, resume_plan
from hypo_bench.registry import HarnessError
from hypo_bench.rundir import RunFolder
from hypo_bench.training import Diverged

EXIT_BAD_INPUT = 2
EXIT_DIVERGED = 3
EXIT_INTERRUPTED = 130


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m hypo_bench.run",
        description="Train one algorithm on one hypo-bench task (HYPO by default).",
    )
    p.add_argument("--domain", help="domain name (see --list)")
    p.add_argument("--task", help="task of the domain (default: the domain's default task)")
    p.add_argument("--algo", help=f"algorithm (default: {DEFAULT_ALGO})")
    for flag in FLAGS:
        if flag.constant is not None:
            p.add_argument(flag.flag, dest=flag_dest(flag), action="store_true", help=f"{flag.help} ({flag.key})")
        else:
            p.add_argument(flag.flag, dest=flag_dest(flag), choices=flag.choices, help=f"{flag.help} ({flag.key})")
    p.add_argument("--out", default="runs", help="folder that receives the run folder (default runs/)")
    p.add_argument("--resume", metavar="RUN_DIR", help="continue a run from its last checkpoint")
    p.add_argument("--demos", metavar="PATH",
                   help="Minari dataset folder to learn from (default: the task's shipped demos)")
    p.add_argument("--demo-episodes", type=int, default=None, help="use only the first N demo episodes")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config field: algorithm fields by name, train.X, env.X (repeatable)")
    p.add_argument("--show-config", action="store_true",
                   help="print the algorithm's, the loop's and the environment's settings and exit")
    p.add_argument("--list", action="store_true", help="list domains, tasks and algorithms, then exit")
    return p


def list_registered() -> str:
    r = reg.registry()
    lines = ["domains:"]
    for name, domain in sorted(r.domains.items()):
        origin = r.origins.get(f"domain {name}", reg.PROJECT)
        lines.append(f"  {name:<10} {domain.description}" + ("" if origin == reg.PROJECT else f"  [from {origin}]"))
        for task_name, task in domain.tasks.items():
            mark = "*" if task_name == domain.default_task else " "
            where = "PettingZoo: make_parallel" if task.multi_agent else task.gym_id
            lines.append(f"    {mark} {task_name:<16} {where:<34} {task.description}")
        default_ma = domain.task().multi_agent
        budgets = ", ".join(f"{a}={_budget(domain, a, expert=False):,}" for a, cls in sorted(r.algorithms.items())
                            if cls.multi_agent == default_ma)
        budgets += f"; dense expert={_budget(domain, 'ppo', expert=True):,}"
        for task in domain.tasks:
            learner = _budget(domain, "ppo", expert=False, task=task)
            expert = _budget(domain, "ppo", expert=True, task=task)
            if (learner, expert) != (_budget(domain, "ppo", expert=False), _budget(domain, "ppo", expert=True)):
                budgets += f"; on {task}: {learner:,} (dense expert {expert:,})"
        lines.append(f"      default budgets on {domain.default_task}: {budgets}")
    lines.append("algorithms:")
    for name, cls in sorted(r.algorithms.items()):
        doc = (cls.__doc__ or "").strip().splitlines()[0] if cls.__doc__ else ""
        marks = ("  [uses demos]" if cls.uses_demos else "") + ("  [multi-agent tasks]" if cls.multi_agent else "")
        lines.append(f"  {name:<10} {doc}{marks}")
    if r.unavailable:
        lines.append("unavailable (broken or missing an extra):")
        for key, reason in sorted(r.unavailable.items()):
            kind, name = key.split(" ", 1)
            lines.append(f"  {key} [from {r.origins.get(key, '?')}]: {reason}{reg.advice(kind, name)}")
    lines.append("(* = default task)")
    return "\n".join(lines)


def _budget(domain, algo: str, *, expert: bool, task: str | None = None) -> int:
    algo_class = reg.registry().algorithms[algo]
    found = presets.budget(domain, task or domain.default_task, algo, learner_core=algo_class.online and not expert,
                           expert=expert)
    return found if found is not None else TrainConfig.total_steps


def cli_settings(args: argparse.Namespace) -> dict[str, Any]:
    """The command line's layer of settings: ``--set`` pairs, and the flags as the settings they stand for."""
    return flag_settings(vars(args), parse_pairs(args.overrides))


def show_config(plan: Plan) -> str:
    """Each setting's value, doc line and the layer it came from (a preset with its reason, --set)."""
    ctx = plan.ctx
    lines = [f"{ctx.algo_name} settings on {ctx.domain.name} (--set KEY=VALUE):",
             describe(ctx.algo_config, plan.origins.get("algo", {})),
             "loop settings (--set train.KEY=VALUE):", describe(plan.train, plan.origins.get("train", {}))]
    env = ctx.task.config(**plan.train.env_config)
    if env is not None:
        origins = {key: "env" for key in plan.train.env_config}
        lines += [f"environment settings of {ctx.domain.name}/{ctx.task.name} (--set env.KEY=VALUE):",
                  describe(env, origins)]
    return "\n".join(lines)


def print_result(summary: dict[str, Any], run_dir: Path) -> None:
    budget = summary.get("budget", summary["total_steps"])
    rounded = (f" (the budget {budget:,} rounded up to whole rollouts of {summary['rollout_size']:,})"
               if summary["total_steps"] != budget else "")

    def f(x):
        return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.1f}"

    def f2(x):
        return "n/a" if x is None else f"{x:.2f}"

    refs = summary["references"]
    known = refs.get("expert") is not None
    print(f"run folder: {run_dir}")
    print(
        f"{summary['algo']} on {summary['domain']}/{summary['task']}: "
        f"normalized score {f(summary['final_normalized_score'])} (mean of the last {summary['last_evaluations']} "
        f"evaluations {f(summary['last_normalized_score'])}); "
        f"demo {f(refs.get('demo_normalized'))}, "
        f"{'expert 100.0, random 0.0' if known else 'no references (dense returns only)'}; "
        f"dense return {f(summary['final_dense_return'])}; success rate {f2(summary['final_success_rate'])}; "
        f"{summary['total_steps']:,} steps{rounded} in {summary['wall_time_s']:.0f} s "
        f"({summary['steps_per_second']:,.0f} steps/s)"
    )


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    folder: RunFolder | None = None
    try:
        if args.list:
            print(list_registered())
            return 0
        if args.resume:
            folder = RunFolder.open(args.resume)
            steps = make_steps(args.steps) if args.steps is not None else None
            plan, state = resume_plan(folder, steps=steps, progress=False if args.no_progress else None)
        else:
            if not args.domain:
                raise HarnessError("--domain is required (see --list)")
            plan = make_plan(args.domain, args.task, args.algo, settings=cli_settings(args), demos=args.demos,
                             demo_episodes=args.demo_episodes, command=["python", "-m", "hypo_bench.run", *argv])
            state = None
            if args.show_config:
                print(show_config(plan))
                return 0
            folder = create_folder(plan, args.out)
        summary = execute(plan, folder, resume_state=state)
    except (HarnessError, DomainError, AlgorithmError) as exc:
        print(f"hypo_bench.run: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Diverged as exc:
        print(f"hypo_bench.run: {exc} (run folder {folder.path if folder else '?'}, its last finite "
              f"checkpoint kept)", file=sys.stderr)
        return EXIT_DIVERGED
    except KeyboardInterrupt:
        where = f"; resume with: python -m hypo_bench.run --resume {folder.path}" if folder else ""
        print(f"\nhypo_bench.run: interrupted{where}", file=sys.stderr)
        return EXIT_INTERRUPTED
    print_result(summary, folder.path)
    return 0


def make_steps(text: str) -> int:
    """``--steps`` of a resume, parsed as the setting it is (checked with the rest by the resume)."""
    try:
        return parse_value(text, int)
    except ValueError as exc:
        raise HarnessError(f"bad value for --steps: {exc}") from exc


if __name__ == "__main__":
    sys.exit(main())
