"""One run, resolved, then executed into a run folder: the API the CLI, the demo pipeline and sweeps call.

    from hypo_bench.plan import make_plan, train
    plan = make_plan("mujoco", "hopper", "hypo", settings={"train.seed": 3, "kl_min": 0.05})
    run_dir = train(plan, out="runs")

Settings come in layers, each applied as typed values by :func:`hypo_bench.config.apply_layer`: the
config classes' defaults, then the presets that match the run (:mod:`hypo_bench.presets`), then the
caller's ``settings`` (``train.X`` for the loop, ``env.X`` for the environment, anything else the
algorithm's field). A resumed run rebuilds both configs from its ``config.json`` with
:func:`hypo_bench.config.from_dict`. Every check runs before anything is written.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from domains.base import Domain, DomainError, Preset, ReferenceScores, Task
from hypo_bench import presets as preset_table
from hypo_bench import provenance
from hypo_bench import registry as reg
from hypo_bench.callbacks import Callback, CheckpointCallback, CSVLogger, EvalCallback, ProgressBar, TensorBoardLogger
from hypo_bench.config import (
    TrainConfig,
    apply_layer,
    check_train,
    command_words,
    config_dict,
    env_settings,
    from_dict,
    setting_changes,
    split_settings,
    trains_expert_recipe,
    uses_learner_core,
)
from hypo_bench.curve import plot_curve
from hypo_bench.datasets import load_demos_for_run
from hypo_bench.limits import check_fits
from hypo_bench.multiagent import make_task_env
from hypo_bench.ranges import check_constraints
from hypo_bench.registry import HarnessError
from hypo_bench.rundir import RunFolder, folder_name, load_checkpoint, run_id, summary_record
from hypo_bench.training import Diverged, RunContext, Trainer

DEFAULT_ALGO = "hypo"
NAMELESS_SETTINGS = ("train.seed", "train.progress")
"""Settings left out of a run folder's id: the seed is in the name, the progress bar changes nothing."""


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
    origins: dict[str, dict[str, str]] = dataclasses.field(default_factory=dict)
    """Where each non-default value came from: ``{"train"|"algo": {field: layer}}`` (for ``--show-config``)."""
    demos_given: str | None = None
    """The caller's ``--demos`` as given (None: the task's shipped demos, or none)."""
    demo_episodes: int | None = None
    """The caller's ``--demo-episodes``."""

    def folder_name(self) -> str:
        """``<domain>-<task>-<algo>-s<seed>-<id>``, the id a digest of the caller's settings and demos."""
        named = {k: v for k, v in self.settings.items() if k not in NAMELESS_SETTINGS}
        ctx = self.ctx
        return folder_name(ctx.domain.name, ctx.task.name, ctx.algo_name, self.train.seed,
                           run_id(named, self.demos_given, self.demo_episodes))


def cli_command(domain: str, task: str, algo: str, settings: Mapping[str, Any], demos: str | None = None,
                demo_episodes: int | None = None) -> list[str]:
    """The ``python -m hypo_bench.run`` command that makes the same plan (recorded when a run is
    planned from code, so every run folder says how to remake it)."""
    command = ["python", "-m", "hypo_bench.run", "--domain", domain, "--task", task, "--algo", algo]
    command += command_words(settings)
    if demos:
        command += ["--demos", demos]
    if demo_episodes is not None:
        command += ["--demo-episodes", str(demo_episodes)]
    return command


def _preset_layers(dom: Domain, task: str, algo_name: str, algo_class: type,
                   probe: TrainConfig) -> tuple[dict[str, Preset], dict[str, Preset]]:
    """The presets of one run: (loop, algorithm) settings by field."""
    learner_core = algo_class.online and uses_learner_core(probe)
    chosen = preset_table.matching(dom, task, algo_name, learner_core=learner_core,
                                   expert=trains_expert_recipe(probe))
    fields = [f.name for f in dataclasses.fields(algo_class.config_class)]
    return preset_table.layer(chosen, "train."), preset_table.layer(chosen, None, fields)


def _apply(config: Any, layer: Mapping[str, Any], name: str, origins: dict[str, str]) -> Any:
    origins.update({key: name for key in layer})
    return apply_layer(config, layer, name)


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
    if "env_config" in train_layer:
        raise HarnessError("set environment settings as env.KEY=VALUE, not train.env_config")
    # The caller's reward and recipe decide which presets apply.
    probe = dataclasses.replace(TrainConfig(), **setting_changes(TrainConfig, train_layer, "train"))
    train_presets, algo_presets = _preset_layers(dom, tsk.name, algo_name, algo_class, probe)
    origins: dict[str, dict[str, str]] = {"train": {}, "algo": {}}
    train = TrainConfig()
    for key, preset in train_presets.items():
        train = _apply(train, {key: preset.value}, f"preset: {preset.reason}", origins["train"])
    train = _apply(train, train_layer, "train", origins["train"])
    train = dataclasses.replace(train, env_config=env_settings(tsk, env_layer))
    check_train(train)
    algo_config = algo_class.config_class()
    for key, preset in algo_presets.items():
        algo_config = _apply(algo_config, {key: preset.value}, f"preset: {preset.reason}", origins["algo"])
    algo_config = _apply(algo_config, algo_layer, algo_name, origins["algo"])
    ctx, demos_path = build_context(dom, tsk, algo_name, algo_class, algo_config, train, demos, demo_episodes)
    if command is None:
        command = cli_command(dom.name, tsk.name, algo_name, settings or {}, demos, demo_episodes)
    plan = Plan(ctx, train, demos_path, demos_shipped=demos_path is not None and demos is None,
                settings=dict(settings or {}), command=command, origins=origins, demos_given=demos,
                demo_episodes=demo_episodes)
    plan.version_mismatch = check_data_versions(dom, tsk, train.env_config, ctx.demo_info, plan.demos_shipped,
                                                plan.versions)
    return plan


def build_context(domain: Domain, task: Task, algo_name: str, algo_class: type, algo_config: Any,
                  train: TrainConfig, demos: str | None, demo_episodes: int | None) -> tuple[RunContext, str | None]:
    """The environment checked, the settings checked together and against the machine's memory, the
    references and (if the algorithm uses them) the demos loaded."""
    if algo_class.multi_agent != task.multi_agent:
        kinds = {True: "a multi-agent", False: "a single-agent"}
        fitting = sorted(name for name, cls in reg.registry().algorithms.items() if cls.multi_agent == task.multi_agent)
        raise HarnessError(f"{algo_name} is {kinds[algo_class.multi_agent]} algorithm and {domain.name}/{task.name} "
                           f"is {kinds[task.multi_agent]} task (algorithms for it: {', '.join(fitting) or 'none'})")
    try:  # building one env validates the environment settings (ranges, combinations) up front
        env = make_task_env(task, reward=train.reward, **train.env_config)
    except (TypeError, DomainError) as exc:
        raise HarnessError(f"bad environment setting for {domain.name}/{task.name}: {exc}") from exc
    spaces = env.observation_space, env.action_space
    env.close()
    check_constraints(algo_config, algo_name)
    check_fits(algo_config, train, *spaces, online=algo_class.online)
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


def config_record(plan: Plan) -> dict[str, Any]:
    """What config.json holds: the resolved configs, the caller's settings, references, demos, provenance."""
    ctx = plan.ctx
    refs = ctx.references
    demos = None
    if plan.demos_path or ctx.demo_info:
        demos = {**ctx.demo_info, "path": plan.demos_path, "shipped": plan.demos_shipped}
    return {
        "domain": ctx.domain.name,
        "task": ctx.task.name,
        "gym_id": None if ctx.task.multi_agent else ctx.task.gym_id,  # a multi-agent task is no Gymnasium env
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


def create_folder(plan: Plan, out: str | Path = "runs", *, exact: bool = False) -> RunFolder:
    """A new run folder for ``plan`` under ``out``, holding its config.json."""
    return RunFolder.create(out, plan.folder_name(), config_record(plan), exact=exact)


def resume_plan(folder: RunFolder | Path | str, steps: int | None = None,
                progress: bool | None = None) -> tuple[Plan, dict[str, Any]]:
    """Rebuild a run from its ``config.json`` (both configs exactly, by :func:`from_dict`) and validate
    its checkpoint before touching anything. ``steps`` extends the budget."""
    folder = folder if isinstance(folder, RunFolder) else RunFolder.open(folder)
    record = folder.config()
    cfg_path = folder.path / "config.json"
    try:
        domain_name, task_name, algo_name = record["domain"], record["task"], record["algo"]
        saved_train, saved_algo = record["train"], record["algo_config"]
        demos = record.get("demos") or {}
        if not isinstance(demos, dict):
            raise TypeError(f"demos is a {type(demos).__name__}, not an object")
        for key, kinds in (("path", (str, type(None))), ("episodes_used", (int, type(None)))):
            if not isinstance(demos.get(key), kinds) or isinstance(demos.get(key), bool):
                raise TypeError(f"demos.{key} is {demos.get(key)!r}")
    except (KeyError, TypeError) as exc:
        raise HarnessError(f"{cfg_path} is not a valid run config ({type(exc).__name__}: {exc})") from exc
    state = load_checkpoint(folder.last_checkpoint)
    if state.get("algo_name") != algo_name:
        raise HarnessError(f"checkpoint in {folder.path} is of {state.get('algo_name')!r}, not {algo_name!r}")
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


def default_callbacks(plan: Plan, folder: RunFolder) -> list[Callback]:
    """What a run does around its loop: evaluation, metrics.csv, TensorBoard, checkpoints, the progress bar
    (in that order: a row is written before the checkpoint that counts it)."""
    cfg = plan.train
    callbacks: list[Callback] = [
        EvalCallback(cfg.eval_episodes, cfg.eval_every, cfg.eval_every_early, cfg.eval_early_until,
                     render_to=folder if cfg.render_final else None),
        CSVLogger(folder),
    ]
    if cfg.tensorboard:
        callbacks.append(TensorBoardLogger(folder))
    callbacks.append(CheckpointCallback(folder, snapshots=cfg.snapshot_policies))
    if cfg.progress:
        callbacks.append(ProgressBar())
    return callbacks


def execute(plan: Plan, folder: RunFolder, *, resume_state: dict[str, Any] | None = None,
            callbacks: Sequence[Callback] | None = None, add: Sequence[Callback] = ()) -> dict[str, Any]:
    """Train ``plan`` into ``folder`` (from ``resume_state``, a checkpoint of it, to continue a stopped run)
    and return its summary, also written as summary.json with curve.png. ``callbacks`` replaces the
    defaults (:func:`default_callbacks`); ``add`` runs after them."""
    chosen = list(default_callbacks(plan, folder) if callbacks is None else callbacks) + list(add)
    with folder.lock():
        trainer = Trainer(plan.ctx, plan.train, chosen)
        if resume_state is not None:
            # The checkpoint is put back before metrics.csv is cut to its rows: a checkpoint the algorithm
            # cannot load is refused with the run folder as it was.
            try:
                keep = int(resume_state["rows"])
                trainer.load_state_dict(resume_state, [])
            except (KeyError, IndexError, RuntimeError, TypeError, ValueError, DomainError) as exc:
                detail = " ".join(str(exc).split())
                raise HarnessError(f"corrupt checkpoint {folder.last_checkpoint}: {type(exc).__name__}: "
                                   f"{detail}") from None
            trainer.rows = folder.keep_metrics(trainer.columns, keep)
        try:
            result = trainer.train()
        except Diverged as exc:
            # The run is a result (these settings diverge), not a crash: summary.json says so, without scores.
            summary = summary_record(about(plan), trainer.rows, total_steps=trainer.global_step,
                                     rollout_size=trainer.update_size, wall_time_s=trainer.wall_time(),
                                     resumed_at=trainer.resumed_at, reseeded_at=trainer.reseeded_at)
            folder.write_summary(mark_diverged(summary, exc))
            raise
        summary = summary_record(about(plan), result.rows, total_steps=result.total_steps,
                                 rollout_size=result.update_size, wall_time_s=result.wall_time_s,
                                 resumed_at=result.resumed_at, reseeded_at=result.reseeded_at)
        folder.write_summary(summary)
        folder.write_file("curve.png", plot_curve(result.rows, summary))
    return summary


SCORE_KEYS = ("final_dense_return", "final_normalized_score", "final_success_rate", "last_dense_return",
              "last_normalized_score", "last_success_rate")


def mark_diverged(summary: dict[str, Any], exc: Diverged) -> dict[str, Any]:
    """A diverged run's summary: ``"diverged": {"step", "what"}`` and no scores (its evaluations before the
    divergence stay in metrics.csv)."""
    return {**summary, **dict.fromkeys(SCORE_KEYS), "diverged": {"step": exc.step, "what": exc.what}}


def about(plan: Plan) -> dict[str, Any]:
    """The run's description in summary.json."""
    ctx, refs = plan.ctx, plan.ctx.references
    return {
        "domain": ctx.domain.name, "task": ctx.task.name, "algo": ctx.algo_name, "seed": plan.train.seed,
        "reward": plan.train.reward, "online": ctx.algo_class.online, "budget": plan.train.total_steps,
        "references": {"random": refs.random if refs else None, "expert": refs.expert if refs else None,
                       "demo_normalized": ctx.demo_info.get("normalized_score")},
        "demos": ctx.demo_info or None,
    }


def train(plan: Plan, out: str | Path = "runs", *, callbacks: Sequence[Callback] | None = None,
          add: Sequence[Callback] = ()) -> Path:
    """Train ``plan`` into a new run folder under ``out``; returns the folder's path."""
    folder = create_folder(plan, out)
    execute(plan, folder, callbacks=callbacks, add=add)
    return folder.path
