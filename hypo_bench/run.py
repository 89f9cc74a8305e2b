"""``python -m hypo_bench.run``: train one algorithm on one task into a run folder.

    python -m hypo_bench.run --domain uav                      # HYPO, default task and budget
    python -m hypo_bench.run --domain mujoco --task hopper --algo ppo --reward dense --steps 1e6
    python -m hypo_bench.run --domain mujoco --set learning_rate=1e-4 --set train.eval_episodes=10
    python -m hypo_bench.run --resume runs/mujoco-hopper-hypo-s0-20261213-101500
    python -m hypo_bench.run --list

Bad input (unknown names, a non-positive budget, an unwritable folder, a run folder or
checkpoint that is not one) gets one error line and exit code 2; nothing already written is
touched.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

from agents.base import AlgorithmError
from domains.base import DomainError
from hypo_bench import provenance
from hypo_bench import registry as reg
from hypo_bench.config import apply_overrides, describe, split_overrides
from hypo_bench.registry import HarnessError
from hypo_bench.training import (
    RunContext,
    TrainConfig,
    Trainer,
    atomic_write_text,
    config_dict,
    load_checkpoint,
)

DEFAULT_ALGO = "hypo"
EXIT_BAD_INPUT = 2


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m hypo_bench.run",
        description="Train one algorithm on one hypo-bench task (HYPO by default).",
    )
    p.add_argument("--domain", help="domain name (see --list)")
    p.add_argument("--task", help="task of the domain (default: the domain's default task)")
    p.add_argument("--algo", help=f"algorithm (default: {DEFAULT_ALGO})")
    p.add_argument("--reward", choices=("sparse", "dense"), default=None,
                   help="reward trained on (default: sparse; dense trains an expert)")
    p.add_argument("--steps", type=float, help="env-step budget (default: the domain's for this algorithm)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--num-envs", type=int, default=None, help="parallel environments (default 8)")
    p.add_argument("--out", default="runs", help="folder that receives the run folder (default runs/)")
    p.add_argument("--resume", metavar="RUN_DIR", help="continue a run from its last checkpoint")
    p.add_argument("--demos", metavar="PATH",
                   help="Minari dataset folder to learn from (default: the task's shipped demos)")
    p.add_argument("--demo-episodes", type=int, default=None, help="use only the first N demo episodes")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config field: algorithm fields by name, train.X, env.X (repeatable)")
    p.add_argument("--show-config", action="store_true", help="print the algorithm's and the loop's settings and exit")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--render", action="store_true", help="save an animation of the final policy into the run folder")
    p.add_argument("--list", action="store_true", help="list domains, tasks and algorithms, then exit")
    return p


def list_registered() -> str:
    r = reg.registry()
    lines = ["domains:"]
    for name, domain in sorted(r.domains.items()):
        lines.append(f"  {name:<10} {domain.description}")
        for task_name, task in domain.tasks.items():
            mark = "*" if task_name == domain.default_task else " "
            lines.append(f"    {mark} {task_name:<16} {task.gym_id:<34} {task.description}")
        budgets = ", ".join(f"{a}={domain.budget(a):,}" for a in sorted(r.algorithms))
        lines.append(f"      default budgets: {budgets}")
    lines.append("algorithms:")
    for name, cls in sorted(r.algorithms.items()):
        doc = (cls.__doc__ or "").strip().splitlines()[0] if cls.__doc__ else ""
        lines.append(f"  {name:<10} {doc}{'  [uses demos]' if cls.uses_demos else ''}")
    if r.unavailable:
        lines.append("unavailable:")
        lines += [f"  {k}: {v}" for k, v in sorted(r.unavailable.items())]
    lines.append("(* = default task)")
    return "\n".join(lines)


def _budget(value: float | None, default: int) -> int:
    if value is None:
        return default
    if not math.isfinite(value) or value <= 0 or not float(value).is_integer():
        raise HarnessError(f"the budget must be a positive whole number of steps, got {value:g}")
    return int(value)


def _writable_out(out: str) -> Path:
    path = Path(out)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".write-test-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise HarnessError(f"output folder {out!r} is not writable ({exc.strerror or exc})") from exc
    return path


def _new_run_dir(out: Path, domain: str, task: str, algo: str, seed: int) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S")
    base = f"{domain}-{task}-{algo}-s{seed}-{stamp}"
    for k in range(1000):
        candidate = out / (base if k == 0 else f"{base}-{k}")
        try:
            candidate.mkdir()  # never reuse a folder: nothing already written is overwritten
            return candidate
        except FileExistsError:
            continue
        except OSError as exc:
            raise HarnessError(f"cannot create a run folder in {out}: {exc.strerror or exc}") from exc
    raise HarnessError(f"cannot find a free run folder name in {out}")


@dataclasses.dataclass
class Plan:
    """A fully resolved run: what ``config.json`` records."""

    ctx: RunContext
    train: TrainConfig
    demos_path: str | None
    versions: dict[str, Any] = dataclasses.field(default_factory=provenance.versions)
    """What the run is made with (library versions, the project's commit), read once."""
    version_mismatch: dict[str, dict[str, list[str]]] = dataclasses.field(default_factory=dict)
    """Shipped data (``demos``, ``references``) made with other simulator versions than installed."""


def check_data_versions(domain, task, env_config: dict[str, Any], demo_info: dict[str, Any],
                        demos_shipped: bool, installed: dict[str, Any]) -> dict[str, dict[str, list[str]]]:
    """Compare the simulator versions the shipped references and demos were made with to the
    ``installed`` ones; print one line if any differ, and return what differs (for config.json)."""
    packages = provenance.simulators(domain.simulator_packages)
    found: dict[str, dict[str, list[str]]] = {}
    shipped = reg.reference_info(domain.name, task, env_config)
    if shipped:
        diff = provenance.mismatches(shipped.get("versions"), installed, packages)
        if diff:
            found["references"] = {k: list(v) for k, v in diff.items()}
    if demos_shipped and demo_info:
        diff = provenance.mismatches(demo_info.get("versions"), installed, packages)
        if diff:
            found["demos"] = {k: list(v) for k, v in diff.items()}
    if found:
        merged = {k: tuple(v) for part in found.values() for k, v in part.items()}
        what = f"the shipped {domain.name}/{task.name} data ({' and '.join(found)})"
        print(f"hypo_bench.run: note: {provenance.mismatch_line(what, merged)}", file=sys.stderr)
    return found


def resolve(args: argparse.Namespace) -> Plan:
    """Turn arguments into a resolved run, validating everything before anything is written."""
    if not args.domain:
        raise HarnessError("--domain is required (see --list)")
    domain = reg.get_domain(args.domain)
    task = reg.get_task(domain, args.task)
    algo_name = args.algo or DEFAULT_ALGO
    algo_class = reg.get_algorithm(algo_name)
    algo_over, train_over, env_over = split_overrides(args.overrides)
    preset = {k: str(v) if not isinstance(v, tuple) else ",".join(map(str, v))
              for k, v in domain.algo_settings.get(algo_name, {}).items()}
    algo_config = apply_overrides(algo_class.config_class(), preset, f"{domain.name} preset for {algo_name}")
    algo_config = apply_overrides(algo_config, algo_over, f"{algo_name}")
    train = TrainConfig(
        total_steps=_budget(args.steps, domain.budget(algo_name)),
        seed=args.seed,
        reward=args.reward or "sparse",
        progress=not args.no_progress,
        render_final=args.render,
        eval_every=domain.eval_every or 0,
    )
    train = dataclasses.replace(train, **dict(domain.train_settings))
    if args.num_envs is not None:
        train.num_envs = args.num_envs
    train = apply_overrides(train, train_over, "train")
    train.env_config = {**train.env_config, **env_over}
    if train.num_envs <= 0:
        raise HarnessError(f"--num-envs must be positive, got {train.num_envs}")
    if train.eval_episodes <= 0:
        raise HarnessError(f"train.eval_episodes must be positive, got {train.eval_episodes}")
    # Building one env validates the env config (unknown backend, bad values) up front.
    try:
        task.make(reward=train.reward, **train.env_config).close()
    except TypeError as exc:
        raise HarnessError(f"bad environment setting for {domain.name}/{task.name}: {exc}") from exc
    refs = reg.references(domain.name, task, train.env_config)
    demos, demo_info, demos_path = None, {}, None
    if algo_class.uses_demos or args.demos:
        from hypo_bench.demos import load_demos_for_run

        demos, demo_info, demos_path = load_demos_for_run(
            domain, task, args.demos, args.demo_episodes, train.env_config
        )
    elif args.demo_episodes is not None:
        raise HarnessError(f"--demo-episodes given but {algo_name} uses no demonstrations")
    if refs is None and demo_info.get("ref_min_score") is not None and demo_info.get("ref_max_score") is not None:
        # No shipped references: the demo dataset's own (Minari's ref_min_score/ref_max_score).
        from domains.base import ReferenceScores

        refs = ReferenceScores(float(demo_info["ref_min_score"]), float(demo_info["ref_max_score"]))
        demo_info["normalized_score"] = refs.normalize(demo_info["dense_return"])
    if not demo_info:
        shipped = reg.reference_info(domain.name, task, train.env_config)
        if "demo" in shipped and refs is not None:
            demo_info = {"normalized_score": refs.normalize(float(shipped["demo"])), "source": "shipped references"}
    versions = provenance.versions()
    mismatch = check_data_versions(domain, task, train.env_config, demo_info,
                                   demos_shipped=demos is not None and not args.demos, installed=versions)
    ctx = RunContext(domain, task, algo_name, algo_class, algo_config, refs, demos, demo_info)
    return Plan(ctx, train, demos_path, versions, mismatch)


def write_config(run_dir: Path, plan: Plan, argv: list[str]) -> None:
    ctx = plan.ctx
    refs = ctx.references
    record = {
        "domain": ctx.domain.name,
        "task": ctx.task.name,
        "gym_id": ctx.task.gym_id,
        "algo": ctx.algo_name,
        "train": config_dict(plan.train),
        "algo_config": config_dict(ctx.algo_config),
        "references": {"random": refs.random, "expert": refs.expert} if refs else None,
        "demos": {**ctx.demo_info, "path": plan.demos_path} if plan.demos_path or ctx.demo_info else None,
        "command": ["python", "-m", "hypo_bench.run", *argv],
        "versions": plan.versions,
        "version_mismatch": plan.version_mismatch,
    }
    atomic_write_text(run_dir / "config.json", json.dumps(record, indent=2) + "\n")


def resume_plan(run_dir: Path, args: argparse.Namespace) -> tuple[Plan, dict[str, Any]]:
    """Rebuild a run from its config.json; validate its checkpoint before touching anything."""
    cfg_path = run_dir / "config.json"
    if not run_dir.is_dir() or not cfg_path.is_file() or not (run_dir / "metrics.csv").is_file():
        raise HarnessError(f"{run_dir} is not a run folder (config.json and metrics.csv expected)")
    try:
        record = json.loads(cfg_path.read_text())
        train_fields = {f.name for f in dataclasses.fields(TrainConfig)}
        train = TrainConfig(**{k: v for k, v in record["train"].items() if k in train_fields})
        ns = argparse.Namespace(
            domain=record["domain"], task=record["task"], algo=record["algo"], reward=train.reward,
            steps=args.steps if args.steps is not None else train.total_steps, seed=train.seed,
            num_envs=train.num_envs, overrides=[], no_progress=args.no_progress, render=train.render_final,
            demos=(record.get("demos") or {}).get("path"),
            demo_episodes=(record.get("demos") or {}).get("episodes_used"),
        )
    except (KeyError, TypeError, json.JSONDecodeError) as exc:
        raise HarnessError(f"{cfg_path} is not a valid run config ({type(exc).__name__}: {exc})") from exc
    state = load_checkpoint(run_dir / "checkpoints" / "last.pt")
    plan = resolve(ns)
    algo_fields = {f.name for f in dataclasses.fields(plan.ctx.algo_class.config_class)}
    saved_algo = {k: v for k, v in record.get("algo_config", {}).items() if k in algo_fields}
    for key, value in saved_algo.items():
        if isinstance(value, list):
            saved_algo[key] = tuple(value)
    plan.ctx.algo_config = dataclasses.replace(plan.ctx.algo_config, **saved_algo)
    for key in ("eval_every", "eval_episodes", "snapshot_policies", "env_config", "torch_threads", "tensorboard"):
        setattr(plan.train, key, getattr(train, key))
    if state.get("algo_name") != plan.ctx.algo_name:
        raise HarnessError(f"checkpoint in {run_dir} is of {state.get('algo_name')!r}, not {plan.ctx.algo_name!r}")
    return plan, state


def print_result(summary: dict[str, Any], run_dir: Path) -> None:
    def f(x):
        return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.1f}"

    refs = summary["references"]
    print(f"run folder: {run_dir}")
    print(
        f"{summary['algo']} on {summary['domain']}/{summary['task']}: "
        f"normalized score {f(summary['final_normalized_score'])} (mean of the last {summary['last_evaluations']} "
        f"evaluations {f(summary['last_normalized_score'])}); "
        f"demo {f(refs.get('demo_normalized'))}, expert 100.0, random 0.0; "
        f"dense return {f(summary['final_dense_return'])}; success rate {summary['final_success_rate']:.2f}; "
        f"{summary['total_steps']:,} steps in {summary['wall_time_s']:.0f} s "
        f"({summary['steps_per_second']:,.0f} steps/s)"
    )


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(argv)
    run_dir: Path | None = None
    try:
        if args.list:
            print(list_registered())
            return 0
        if args.resume:
            run_dir = Path(args.resume)
            plan, state = resume_plan(run_dir, args)
        else:
            plan, state = resolve(args), None
            if args.show_config:
                print(f"{plan.ctx.algo_name} settings on {plan.ctx.domain.name} (--set KEY=VALUE):")
                print(describe(plan.ctx.algo_config))
                print("loop settings (--set train.KEY=VALUE):")
                print(describe(plan.train))
                return 0
            out = _writable_out(args.out)
            run_dir = _new_run_dir(out, plan.ctx.domain.name, plan.ctx.task.name, plan.ctx.algo_name, args.seed)
            write_config(run_dir, plan, argv)
        trainer = Trainer(plan.ctx, plan.train, run_dir, resume_state=state)
        summary = trainer.train()
    except (HarnessError, DomainError, AlgorithmError) as exc:
        print(f"hypo_bench.run: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        where = f"; resume with: python -m hypo_bench.run --resume {run_dir}" if run_dir else ""
        print(f"\nhypo_bench.run: interrupted{where}", file=sys.stderr)
        return 130
    print_result(summary, run_dir)
    return 0


if __name__ == "__main__":
    sys.exit(main())
