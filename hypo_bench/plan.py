"""One run, resolved and trained: the API the CLI, the demo pipeline and sweeps all call.

    from hypo_bench.plan import make_plan, train
    plan = make_plan("mujoco", "hopper", "hypo", settings={"train.seed": 3, "kl_min": 0.05})
    run_dir = train(plan, out="runs")

Settings come in layers, each applied as typed values by :func:`hypo_bench.config.apply_layer`:
the config classes' defaults, then the domain's preset (its budget, evaluation settings and
per-algorithm settings), then the caller's ``settings`` (``train.X`` for the loop, ``env.X`` for the
environment, anything else the algorithm's field). A resumed run rebuilds both configs from its
``config.json`` with :func:`hypo_bench.config.from_dict`. Every check runs before anything is written.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from agents.ppo import LEARNER_CORE
from domains.base import Domain, ReferenceScores, Task
from hypo_bench import provenance
from hypo_bench import registry as reg
from hypo_bench.config import apply_layer, env_settings, from_dict, split_settings
from hypo_bench.datasets import load_demos_for_run
from hypo_bench.files import atomic_write_text
from hypo_bench.registry import HarnessError
from hypo_bench.training import (
    RECIPES,
    RunContext,
    TrainConfig,
    Trainer,
    config_dict,
    load_checkpoint,
    uses_learner_core,
)

DEFAULT_ALGO = "hypo"


@dataclasses.dataclass
class Plan:
    """A fully resolved run: what ``config.json`` records."""

    ctx: RunContext
    train: TrainConfig
    demos_path: str | None
    demos_shipped: bool = False
    """The demos are the task's shipped set (their versions are checked against the installed ones)."""
    settings: dict[str, Any] = dataclasses.field(default_factory=dict)
    """The caller's layer of settings, as given (``train.seed``, ``env.level_size``, ``kl_min``, ...)."""
    command: list[str] | None = None
    """The command line that asked for the run, if any."""
    versions: dict[str, Any] = dataclasses.field(default_factory=provenance.versions)
    """What the run is made with (library versions, the project's commit), read once."""
    version_mismatch: dict[str, dict[str, list[str]]] = dataclasses.field(default_factory=dict)
    """Shipped data (``demos``, ``references``) made with other simulator versions than installed."""


CLI_FLAGS = {"train.total_steps": "--steps", "train.seed": "--seed", "train.num_envs": "--num-envs",
             "train.reward": "--reward"}
"""Loop settings with a command-line flag of their own."""


def _cli_text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return value
    return repr(value)


def cli_command(domain: str, task: str, algo: str, settings: Mapping[str, Any], demos: str | None = None,
                demo_episodes: int | None = None) -> list[str]:
    """The ``python -m hypo_bench.run`` command that makes the same plan (recorded when a run is
    planned from code, so every run folder says how to remake it)."""
    command = ["python", "-m", "hypo_bench.run", "--domain", domain, "--task", task, "--algo", algo]
    for key, value in settings.items():
        flag = CLI_FLAGS.get(key)
        command += [flag, _cli_text(value)] if flag else ["--set", f"{key}={_cli_text(value)}"]
    if demos:
        command += ["--demos", demos]
    if demo_episodes is not None:
        command += ["--demo-episodes", str(demo_episodes)]
    return command


def domain_train_layer(domain: Domain, algo_name: str, task: str | None = None) -> dict[str, Any]:
    """The domain's preset for the loop: its budget for the algorithm on the task, its evaluation settings."""
    return {"total_steps": domain.budget(algo_name, task=task), "eval_every": domain.eval_every or 0,
            **dict(domain.train_settings)}


def learner_core_layer(domain: Domain, algo_class: type, train: TrainConfig) -> dict[str, Any]:
    """The shared on-policy core (``agents.ppo.LEARNER_CORE`` with the domain's overrides), restricted
    to the fields the algorithm's config has; empty for offline learners and for the experts' recipe."""
    if not algo_class.online or not uses_learner_core(train):
        return {}
    names = {f.name for f in dataclasses.fields(algo_class.config_class)}
    core = {**LEARNER_CORE, **dict(domain.learner_settings)}
    return {k: v for k, v in core.items() if k in names}


def check_train(train: TrainConfig) -> None:
    if train.total_steps <= 0 or not math.isfinite(train.total_steps):
        raise HarnessError(f"the budget must be a positive whole number of steps, got {train.total_steps}")
    if train.num_envs <= 0:
        raise HarnessError(f"train.num_envs must be positive, got {train.num_envs}")
    if train.eval_episodes <= 0:
        raise HarnessError(f"train.eval_episodes must be positive, got {train.eval_episodes}")
    if train.recipe not in RECIPES:
        raise HarnessError(f"unknown train.recipe {train.recipe!r} (valid: {', '.join(RECIPES)})")


def make_plan(domain: str, task: str | None = None, algo: str | None = None, *,
              settings: Mapping[str, Any] | None = None, demos: str | None = None,
              demo_episodes: int | None = None, command: list[str] | None = None) -> Plan:
    """Resolve a run: names looked up, settings layered and typed, the environment built once to
    validate its settings, references and demos loaded. Nothing is written."""
    dom = reg.get_domain(domain)
    tsk = reg.get_task(dom, task)
    algo_name = algo or DEFAULT_ALGO
    algo_class = reg.get_algorithm(algo_name)
    algo_layer, train_layer, env_layer = split_settings(settings or {})
    train = apply_layer(TrainConfig(), domain_train_layer(dom, algo_name, tsk.name), f"{dom.name} loop preset")
    train = apply_layer(train, train_layer, "train")
    if "total_steps" not in train_layer and train.reward == "dense" and not uses_learner_core(train):
        # The experts' recipe trains for the expert's budget; the learner core keeps the learners' budget.
        train = dataclasses.replace(train, total_steps=dom.budget(algo_name, train.reward, tsk.name))
    algo_config = apply_layer(algo_class.config_class(), learner_core_layer(dom, algo_class, train),
                              f"{dom.name} learner core")
    algo_config = apply_layer(algo_config, dom.algo_settings.get(algo_name, {}), f"{dom.name} preset for {algo_name}")
    algo_config = apply_layer(algo_config, algo_layer, algo_name)
    if "env_config" in train_layer:
        raise HarnessError("set environment settings as env.KEY=VALUE, not train.env_config")
    train = dataclasses.replace(train, env_config=env_settings(tsk, env_layer))
    check_train(train)
    ctx, demos_path = build_context(dom, tsk, algo_name, algo_class, algo_config, train, demos, demo_episodes)
    if command is None:
        command = cli_command(dom.name, tsk.name, algo_name, settings or {}, demos, demo_episodes)
    plan = Plan(ctx, train, demos_path, demos_shipped=demos_path is not None and demos is None,
                settings=dict(settings or {}), command=command)
    plan.version_mismatch = check_data_versions(dom, tsk, train.env_config, ctx.demo_info, plan.demos_shipped,
                                                plan.versions)
    return plan


def build_context(domain: Domain, task: Task, algo_name: str, algo_class: type, algo_config: Any,
                  train: TrainConfig, demos: str | None, demo_episodes: int | None) -> tuple[RunContext, str | None]:
    """The environment checked, the references and (if the algorithm uses them) the demos loaded."""
    try:  # building one env validates the environment settings (ranges, combinations) up front
        task.make(reward=train.reward, **train.env_config).close()
    except TypeError as exc:
        raise HarnessError(f"bad environment setting for {domain.name}/{task.name}: {exc}") from exc
    refs = reg.references(domain.name, task, train.env_config)
    loaded, demo_info, demos_path = None, {}, None
    if algo_class.uses_demos or demos:
        loaded, demo_info, demos_path = load_demos_for_run(domain, task, demos, demo_episodes, train.env_config)
    elif demo_episodes is not None:
        raise HarnessError(f"--demo-episodes given but {algo_name} uses no demonstrations")
    if refs is None and demo_info.get("ref_min_score") is not None and demo_info.get("ref_max_score") is not None:
        # No shipped references: the demo dataset's own (Minari's ref_min_score/ref_max_score).
        refs = ReferenceScores(float(demo_info["ref_min_score"]), float(demo_info["ref_max_score"]))
        demo_info["normalized_score"] = refs.normalize(demo_info["dense_return"])
    if not demo_info:
        shipped = reg.reference_info(domain.name, task, train.env_config)
        if "demo" in shipped and refs is not None:
            demo_info = {"normalized_score": refs.normalize(float(shipped["demo"])), "source": "shipped references"}
    ctx = RunContext(domain, task, algo_name, algo_class, algo_config, refs, loaded, demo_info)
    return ctx, demos_path


def check_data_versions(domain: Domain, task: Task, env_config: dict[str, Any], demo_info: dict[str, Any],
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


# ------------------------------------------------------------------------------------------ run folders
def writable_out(out: str | Path) -> Path:
    path = Path(out)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".write-test-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise HarnessError(f"output folder {str(out)!r} is not writable ({exc.strerror or exc})") from exc
    return path


def run_folder_name(plan: Plan) -> str:
    """``<domain>-<task>-<algo>-s<seed>``, from the resolved config (so the seed is the one trained with)."""
    ctx = plan.ctx
    return f"{ctx.domain.name}-{ctx.task.name}-{ctx.algo_name}-s{plan.train.seed}"


def create_run_dir(plan: Plan, out: str | Path = "runs") -> Path:
    """A new run folder under ``out`` (never an existing one) holding the plan's ``config.json``."""
    out = writable_out(out)
    base = f"{run_folder_name(plan)}-{time.strftime('%Y%m%d-%H%M%S')}"
    for k in range(1000):
        candidate = out / (base if k == 0 else f"{base}-{k}")
        try:
            candidate.mkdir()  # never reuse a folder: nothing already written is overwritten
        except FileExistsError:
            continue
        except OSError as exc:
            raise HarnessError(f"cannot create a run folder in {out}: {exc.strerror or exc}") from exc
        write_config(candidate, plan)
        return candidate
    raise HarnessError(f"cannot find a free run folder name in {out}")


def write_config(run_dir: Path, plan: Plan) -> None:
    ctx = plan.ctx
    refs = ctx.references
    demos = None
    if plan.demos_path or ctx.demo_info:
        demos = {**ctx.demo_info, "path": plan.demos_path, "shipped": plan.demos_shipped}
    record = {
        "domain": ctx.domain.name,
        "task": ctx.task.name,
        "gym_id": ctx.task.gym_id,
        "algo": ctx.algo_name,
        "train": config_dict(plan.train),
        "algo_config": config_dict(ctx.algo_config),
        "env": config_dict(ctx.task.config(**plan.train.env_config)) if ctx.task.config_class else None,
        "settings": plan.settings,
        "references": {"random": refs.random, "expert": refs.expert} if refs else None,
        "demos": demos,
        "command": plan.command,
        "versions": plan.versions,
        "version_mismatch": plan.version_mismatch,
    }
    atomic_write_text(run_dir / "config.json", json.dumps(record, indent=2, default=str) + "\n")


def resume_plan(run_dir: Path, steps: int | None = None, progress: bool | None = None) -> tuple[Plan, dict[str, Any]]:
    """Rebuild a run from its ``config.json`` (both configs exactly, by :func:`from_dict`) and validate
    its checkpoint before touching anything. ``steps`` extends the budget."""
    cfg_path = run_dir / "config.json"
    if not run_dir.is_dir() or not cfg_path.is_file() or not (run_dir / "metrics.csv").is_file():
        raise HarnessError(f"{run_dir} is not a run folder (config.json and metrics.csv expected)")
    try:
        record = json.loads(cfg_path.read_text())
        domain_name, task_name, algo_name = record["domain"], record["task"], record["algo"]
        saved_train, saved_algo = record["train"], record["algo_config"]
        demos = record.get("demos") or {}
    except (KeyError, TypeError, json.JSONDecodeError) as exc:
        raise HarnessError(f"{cfg_path} is not a valid run config ({type(exc).__name__}: {exc})") from exc
    state = load_checkpoint(run_dir / "checkpoints" / "last.pt")
    if state.get("algo_name") != algo_name:
        raise HarnessError(f"checkpoint in {run_dir} is of {state.get('algo_name')!r}, not {algo_name!r}")
    domain = reg.get_domain(domain_name)
    task = reg.get_task(domain, task_name)
    algo_class = reg.get_algorithm(algo_name)
    train = from_dict(TrainConfig, saved_train, f"saved loop ({cfg_path})")
    changes: dict[str, Any] = {}
    if steps is not None:
        changes["total_steps"] = steps
    if progress is not None:
        changes["progress"] = progress
    train = apply_layer(train, changes, "resume")
    check_train(train)
    algo_config = from_dict(algo_class.config_class, saved_algo, f"saved {algo_name} ({cfg_path})")
    shipped = bool(demos.get("shipped"))
    ctx, demos_path = build_context(domain, task, algo_name, algo_class, algo_config, train,
                                    None if shipped else demos.get("path"), demos.get("episodes_used"))
    plan = Plan(ctx, train, demos_path, demos_shipped=shipped, settings=record.get("settings") or {},
                command=record.get("command"))
    plan.version_mismatch = check_data_versions(domain, task, train.env_config, ctx.demo_info, shipped,
                                                plan.versions)
    return plan, state


def train(plan: Plan, out: str | Path = "runs", *, run_dir: Path | None = None,
          resume_state: dict[str, Any] | None = None) -> Path:
    """Train ``plan`` into a new run folder under ``out`` (or into ``run_dir``, e.g. one made with
    :func:`create_run_dir`, or a resumed one with its checkpoint state); returns the run folder."""
    if run_dir is None:
        run_dir = create_run_dir(plan, out)
    Trainer(plan.ctx, plan.train, run_dir, resume_state=resume_state).train()
    return Path(run_dir)


def summary(run_dir: Path) -> dict[str, Any]:
    """A finished run's ``summary.json``."""
    return json.loads((Path(run_dir) / "summary.json").read_text())
