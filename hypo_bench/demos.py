"""``python -m hypo_bench.demos``: dense expert, references, partial expert, Minari demos.

For a task, in four named steps:

1. :func:`choose_from_run`: train a dense-reward PPO expert through :func:`hypo_bench.plan.train`,
   keeping a policy snapshot at every evaluation (dense early on, since learning curves jump), or
   reuse a finished run with ``--expert-run``; the expert is the best of the three best-logged
   snapshots re-evaluated on 20 episodes, the partial expert the snapshot whose re-evaluated
   normalized score is nearest ``--quality`` (default 25), or whose success rate is nearest
   ``--success-rate`` (demos that hold the task's success event, on a task where the dense score does not
   say how often it happens). Or :func:`choose_from_policies`: take
   both from ``--policies DIR`` (remaking data under other library versions);
2. :func:`measure_references`: ``random`` (uniform-random policy), ``expert`` and the partial
   expert's score, each on fresh episodes of a fixed count (``--reference-episodes``);
3. :func:`collect`: roll the partial expert out for ``--episodes`` episodes: deterministic action
   plus Gaussian noise of ``--noise`` times the half-range, clipped (epsilon-greedy for Discrete);
4. :func:`write_outputs`: a Minari dataset whose metadata holds ``ref_min_score``/``ref_max_score``,
   the source checkpoint, its normalized score, the noise and the versions; the expert and
   partial-expert policies and ``references.json`` next to it.

    python -m hypo_bench.demos --domain mujoco --task hopper --steps 1000000
    python -m hypo_bench.demos --domain mujoco --task hopper --expert-run runs/mujoco-hopper-ppo-s0-...
    python -m hypo_bench.demos --domain mujoco --task hopper --policies hypo_bench/data/mujoco/hopper
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import shlex
import shutil
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.base import ActingPolicy, AlgorithmError
from domains.base import Domain, DomainError, ReferenceScores, Task
from hypo_bench import presets, provenance
from hypo_bench import registry as reg
from hypo_bench.config import env_settings, split_overrides
from hypo_bench.datasets import write_dataset
from hypo_bench.evaluation import EvalResult, clip_actions, random_policy, run_episodes
from hypo_bench.files import atomic_write_text, load_state
from hypo_bench.multiagent import make_task_env
from hypo_bench.plan import create_folder, execute, make_plan
from hypo_bench.policies import export_policy, greedy, load_policy, noisy
from hypo_bench.registry import HarnessError
from hypo_bench.rundir import RunFolder, load_checkpoint
from hypo_bench.seeding import RunSeeds
from hypo_bench.training import Diverged


# ------------------------------------------------------------------------------------------
def evaluate_fixed(task: Task, policy_fn, seed: int, episodes: int, env_config: dict | None = None,
                   batch: int = 10) -> EvalResult:
    """``episodes`` dense-reward episodes (seeds ``seed .. seed + episodes - 1``), ``batch`` at a time.

    A fixed count, not "until the standard error is small": stopping on the data biases the mean.
    """
    envs = [make_task_env(task, reward="dense", **(env_config or {})) for _ in range(min(batch, episodes))]
    try:
        results: list[EvalResult] = []
        done = 0
        while done < episodes:
            n = min(len(envs), episodes - done)
            results.append(run_episodes(envs[:n], policy_fn, seed + done))
            done += n
        return EvalResult(
            sum((r.dense_returns for r in results), []), sum((r.sparse_returns for r in results), []),
            sum((r.successes for r in results), []), sum((r.lengths for r in results), []),
        )
    finally:
        for env in envs:
            env.close()


def select_nearest(scores: dict[str, float], quality: float) -> str:
    """The key whose score is nearest ``quality`` (ties: the earlier key)."""
    if not scores:
        raise HarnessError("no checkpoints to choose a partial expert from")
    return min(scores, key=lambda k: (abs(scores[k] - quality), list(scores).index(k)))


def _checkpoints(run_dir: Path) -> dict[int, Path]:
    ckpts = RunFolder(run_dir).snapshots()
    if not ckpts:
        raise HarnessError(f"{run_dir} has no policy snapshots (train with --set train.snapshot_policies=true)")
    return ckpts


def _portable(path: Path) -> str:
    """``path`` relative to the working directory when it lies under it: shipped provenance names no machine's
    folders."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def _run_command(run_dir: Path) -> str | None:
    """The command that trained a run (from its config.json), so the data says how to remake it."""
    try:
        command = json.loads((run_dir / "config.json").read_text()).get("command")
    except (OSError, ValueError):
        return None
    return shlex.join(command) if isinstance(command, list) else None


def _logged(run_dir: Path, column: str = "eval/dense_return") -> dict[int, float]:
    """A run's logged evaluations of ``column`` by step (rows without one left out)."""
    with open(run_dir / "metrics.csv", newline="") as fh:
        return {int(r["step"]): float(r[column]) for r in csv.DictReader(fh) if r.get(column) not in (None, "")}


def nearest_candidates(logged: dict[int, float], target: float, count: int) -> list[int]:
    """The ``count`` steps whose logged value is nearest ``target`` (ties: the earlier step), in step order."""
    return sorted(sorted(logged, key=lambda step: (abs(logged[step] - target), step))[:count])


# ------------------------------------------------------------------------------------------
def collect(task: Task, policy_fn, episodes: int, seed: int, env_config: dict | None = None) -> list[dict]:
    """Roll a batched policy out for ``episodes`` episodes, one env per episode; keep each
    episode apart (no mixing of one episode's end with the next's start)."""
    out = []
    env = make_task_env(task, reward="dense", **(env_config or {}))
    try:
        for k in range(episodes):
            obs, _ = env.reset(seed=seed + k)
            o, a, r, term, trunc, could_act, success = [obs], [], [], [], [], [], False
            while True:
                action = clip_actions(policy_fn(np.asarray(obs)[None]), env.action_space)[0]
                obs, _, terminated, truncated, info = env.step(action)
                o.append(obs)
                a.append(action)
                r.append(info["dense_reward"])
                term.append(bool(terminated))
                trunc.append(bool(truncated))
                if task.multi_agent:
                    could_act.append(np.asarray(info["could_act"], dtype=bool))
                if terminated or truncated:
                    success = bool(info.get("is_success", False))
                    break
            episode = {"observations": np.asarray(o), "actions": np.asarray(a), "rewards": np.asarray(r),
                       "terminations": np.asarray(term), "truncations": np.asarray(trunc), "success": success}
            if task.multi_agent:
                episode["could_act"] = np.asarray(could_act)
            out.append(episode)
    finally:
        env.close()
    return out


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m hypo_bench.demos", description=__doc__.split("\n\n")[0])
    p.add_argument("--domain", required=True)
    p.add_argument("--task")
    source = p.add_mutually_exclusive_group()
    source.add_argument("--expert-run", help="reuse a finished dense PPO run (with policy snapshots)")
    source.add_argument("--policies", metavar="DIR",
                        help="remake the data from DIR/expert.pt and DIR/partial_expert.pt (e.g. the shipped ones, "
                             "under other library versions): references and demos re-measured, no selection")
    p.add_argument(
        "--steps", type=float, default=None, help="expert training budget (default: the domain's expert budget)"
    )
    p.add_argument("--seed", type=int, default=None,
                   help="the expert's training seed and the base of the evaluation seeds (default: the evaluation "
                        "seeds' base 0, and the task's expert seed preset for training, 0 unless the domain names one)")
    p.add_argument("--quality", type=float, default=25.0, help="normalized score of the partial expert (default 25)")
    p.add_argument("--success-rate", type=float, default=None, metavar="R",
                   help="choose the partial expert by its success rate nearest R (0-1) instead of by --quality: "
                        "demos that hold the task's success event")
    p.add_argument("--qualities", metavar="Q1,Q2,...",
                   help="a demo study: one dataset per quality, all from the same expert run, into "
                        "<task dir>/quality=<q>/ (e.g. 10,25,50; use --episodes for the largest count)")
    p.add_argument("--episodes", type=int, default=10, help="demo episodes (default 10)")
    p.add_argument("--noise", type=float, default=0.01, help="collection noise (default 0.01)")
    p.add_argument("--candidates", type=int, default=8, help="checkpoints re-evaluated around the quality (default 8)")
    p.add_argument("--candidate-episodes", type=int, default=10, help="episodes per candidate re-evaluation")
    p.add_argument("--reference-episodes", type=int, default=50,
                   help="episodes of the random, expert and partial-expert scores (fresh seeds; default 50)")
    p.add_argument("--out", default=None, help="data root (default: the package's hypo_bench/data)")
    p.add_argument("--runs", default="runs", help="where the expert run folder goes")
    p.add_argument("--eval-every", type=int, default=20480)
    p.add_argument("--eval-every-early", type=int, default=2048)
    p.add_argument("--eval-early-until", type=int, default=250_000)
    p.add_argument("--set", dest="env_overrides", action="append", default=[], metavar="env.KEY=VALUE")
    return p


def expert_algorithm(task: Task) -> str:
    """The dense expert's trainer: PPO, or MAPPO on a multi-agent task."""
    return "mappo" if task.multi_agent else "ppo"


def train_expert(domain: Domain, task: Task, steps: int | None, seed: int, out: Path, early_until: int,
                 early_every: int, every: int, env_config: dict) -> Path:
    """Dense PPO (MAPPO on a multi-agent task) with a policy snapshot at every evaluation (``steps`` None: the
    expert's preset budget); returns its run folder."""
    settings: dict[str, Any] = {
        "train.reward": "dense", "train.seed": seed,
        "train.snapshot_policies": True, "train.eval_every": every,
        "train.eval_every_early": early_every, "train.eval_early_until": early_until,
        **({"train.total_steps": steps} if steps is not None else {}),
        **{f"env.{k}": v for k, v in env_config.items()},
    }
    plan = make_plan(domain.name, task.name, expert_algorithm(task), settings=settings)
    folder = create_folder(plan, out)
    execute(plan, folder)
    return folder.path


@dataclass
class Setup:
    """What every step of the pipeline shares."""

    domain: Domain
    task: Task
    env_config: dict[str, Any]
    task_dir: Path
    space: gym.Space
    seeds: dict[str, int]
    command: str | None
    versions: dict[str, Any]


@dataclass
class Chosen:
    """The expert and the partial expert, and where they came from."""

    expert: ActingPolicy
    partial: ActingPolicy
    expert_step: int | None
    partial_step: int | None
    random: EvalResult
    run_dir: Path | str | None = None
    run_command: str | None = None
    checkpoints: dict[str, dict[str, Any]] | None = None
    """Training checkpoints to export as ``expert.pt`` / ``partial_expert.pt`` (None: the files are given)."""
    selection: dict[str, Any] = field(default_factory=dict)


def setup(args: argparse.Namespace) -> Setup:
    domain = reg.get_domain(args.domain)
    task = reg.get_task(domain, args.task)
    for flag in ("episodes", "reference_episodes", "candidate_episodes"):
        if getattr(args, flag) <= 0:
            raise HarnessError(f"--{flag.replace('_', '-')} must be positive, got {getattr(args, flag)}")
    if not 0 <= args.noise <= 1:
        raise HarnessError(f"--noise must be in [0, 1], got {args.noise}")
    rate = getattr(args, "success_rate", None)
    if rate is not None and not 0 <= rate <= 1:
        raise HarnessError(f"--success-rate must be in [0, 1], got {rate}")
    if rate is not None and (args.policies or getattr(args, "qualities", None)):
        raise HarnessError("--success-rate chooses one partial expert from a run: not with --policies or --qualities")
    env_text = split_overrides(["env." + pair.removeprefix("env.") for pair in args.env_overrides])[2]
    env_config = env_settings(task, env_text)
    data_root = Path(args.out) if args.out else reg.DATA_DIR
    env = make_task_env(task, reward="dense", **env_config)
    space = env.action_space
    env.close()
    command = "python -m hypo_bench.demos " + shlex.join(sys.argv[1:]) if sys.argv[1:] else None
    return Setup(domain, task, env_config, reg.task_data_dir(domain.name, task, env_config, root=data_root),
                 space, RunSeeds(args.seed or 0).demo_rounds(), command, provenance.versions())


def _random_reference(s: Setup, episodes: int) -> EvalResult:
    return evaluate_fixed(s.task, random_policy(s.space, s.seeds["random"]), s.seeds["random"], episodes,
                          s.env_config)


def choose_from_policies(s: Setup, args: argparse.Namespace) -> Chosen:
    """Step 1, given policies: ``DIR/expert.pt`` and ``DIR/partial_expert.pt``, no selection."""
    pdir = Path(args.policies)
    expert_path, partial_path = pdir / "expert.pt", pdir / "partial_expert.pt"
    for path in (expert_path, partial_path):
        if not path.is_file():
            raise HarnessError(f"{path} does not exist (--policies needs expert.pt and partial_expert.pt)")
    expert, partial = load_policy(expert_path), load_policy(partial_path)
    previous_path = pdir / "references.json"
    previous = json.loads(previous_path.read_text()) if previous_path.is_file() else {}
    selection: dict[str, Any] = {}
    # The command that chose these two policies from the expert run's snapshots.
    selection["chosen_by"] = previous.get("selection", {}).get("chosen_by") if previous.get("selection") else \
        previous.get("command")
    # Remaking data under other versions is what --policies is for: say which, and keep the old record.
    changed = provenance.mismatches(previous.get("versions"), s.versions,
                                    provenance.simulators(s.domain.simulator_packages))
    if previous and changed:
        print(f"hypo_bench.demos: note: {provenance.mismatch_line(f'the data in {pdir}', changed)}; remade here",
              file=sys.stderr)
    selection["remade_from_versions"] = previous.get("versions") if previous else None

    def step_of(path: Path) -> int | None:
        return (load_state(path, "policy file").get("info") or {}).get("step")

    return Chosen(expert, partial, step_of(expert_path), step_of(partial_path),
                  _random_reference(s, args.reference_episodes), previous.get("source_run"),
                  previous.get("source_run_command"), None, selection)


def choose_from_run(s: Setup, args: argparse.Namespace, qualities: list[float] | None = None) -> list[Chosen]:
    """Step 1 from a dense run's snapshots (trained here unless ``--expert-run`` names one): the expert
    once, and a partial expert for each requested quality (``--quality``, or ``--qualities`` for a
    demo study: all from the same run)."""
    if args.expert_run:
        run_dir = Path(args.expert_run)
        if not (run_dir / "metrics.csv").is_file():
            raise HarnessError(f"{run_dir} is not a run folder")
    else:
        steps = int(args.steps) if args.steps else None
        if steps is not None and steps <= 0:
            raise HarnessError(f"the budget must be positive, got {steps}")
        seed = presets.value(s.domain, s.task.name, "demos.expert_seed", 0) if args.seed is None else args.seed
        run_dir = train_expert(s.domain, s.task, steps, seed, Path(args.runs), args.eval_early_until,
                               args.eval_every_early, args.eval_every, s.env_config)
    ckpts = _checkpoints(run_dir)
    logged = _logged(run_dir)
    print(f"expert run: {run_dir} ({len(ckpts)} snapshots)", file=sys.stderr)
    rand = _random_reference(s, args.reference_episodes)
    # The best of the three best-logged snapshots on 20 episodes, then re-measured on fresh ones (step 2).
    top = sorted((step for step in ckpts if step in logged), key=lambda step: logged[step], reverse=True)[:3]
    expert_round = {
        step: evaluate_fixed(s.task, greedy(load_policy(ckpts[step])), s.seeds["expert_selection"], 20,
                             s.env_config).dense_return
        for step in top
    }
    expert_step = max(expert_round, key=lambda step: expert_round[step])
    expert_selection = {"episodes": 20, "seed": s.seeds["expert_selection"],
                        "dense_returns": {str(k): v for k, v in expert_round.items()}}
    # The partial expert: candidates logged nearest the quality, re-evaluated; normalized with a
    # provisional expert score from the selection round (the final one is measured in step 2).
    provisional = ReferenceScores(rand.dense_return, expert_round[expert_step])
    logged_norm = {step: provisional.normalize(logged[step]) for step in ckpts if step in logged}
    chosen = []

    def pick(partial_step: int, selection: dict[str, Any]) -> Chosen:
        checkpoints = {"expert": load_checkpoint(ckpts[expert_step]), "partial": load_checkpoint(ckpts[partial_step])}
        return Chosen(load_policy(ckpts[expert_step]), load_policy(ckpts[partial_step]), expert_step, partial_step,
                      rand, run_dir, _run_command(run_dir), checkpoints, selection)

    rate = getattr(args, "success_rate", None)
    if rate is not None:  # by the success rate: the logged evaluations' rates nearest it, re-evaluated
        candidates = nearest_candidates(_logged(run_dir, "eval/success_rate"), rate, args.candidates)
        results = {step: evaluate_fixed(s.task, greedy(load_policy(ckpts[step])), s.seeds["partial_selection"],
                                        args.candidate_episodes, s.env_config) for step in candidates}
        for step, res in results.items():
            print(f"  success rate {rate:g}: candidate step {step}: {res.success_rate:.2f}", file=sys.stderr)
        partial_step = int(select_nearest({str(k): r.success_rate for k, r in results.items()}, rate))
        selection = {"expert": expert_selection, "success_rate": rate,
                     "partial_expert": {"episodes": args.candidate_episodes, "seed": s.seeds["partial_selection"],
                                        "dense_returns": {str(k): r.dense_return for k, r in results.items()},
                                        "success_rates": {str(k): r.success_rate for k, r in results.items()}}}
        return [pick(partial_step, selection)]
    for quality in qualities or [args.quality]:
        near = sorted(logged_norm, key=lambda step: abs(logged_norm[step] - quality))[: args.candidates]
        candidate_returns: dict[str, float] = {}
        for step in sorted(near):
            res = evaluate_fixed(s.task, greedy(load_policy(ckpts[step])), s.seeds["partial_selection"],
                                 args.candidate_episodes, s.env_config)
            candidate_returns[str(step)] = res.dense_return
            print(f"  quality {quality:g}: candidate step {step}: normalized "
                  f"{provisional.normalize(res.dense_return):.1f}", file=sys.stderr)
        partial_step = int(select_nearest({k: provisional.normalize(v) for k, v in candidate_returns.items()},
                                          quality))
        selection = {"expert": expert_selection, "quality": quality,
                     "partial_expert": {"episodes": args.candidate_episodes, "seed": s.seeds["partial_selection"],
                                        "dense_returns": candidate_returns}}
        chosen.append(pick(partial_step, selection))
    return chosen


def measure_references(s: Setup, chosen: Chosen, episodes: int) -> tuple[ReferenceScores, EvalResult, EvalResult]:
    """Step 2: the expert's and the partial expert's scores on fresh episodes of a fixed count."""
    expert = evaluate_fixed(s.task, greedy(chosen.expert), s.seeds["expert"], episodes, s.env_config)
    refs = ReferenceScores(random=chosen.random.dense_return, expert=expert.dense_return)
    partial = evaluate_fixed(s.task, greedy(chosen.partial), s.seeds["partial"], episodes, s.env_config)
    print(f"references: random {refs.random:.1f}, expert {refs.expert:.1f} ({episodes} episodes each, step "
          f"{chosen.expert_step}); partial expert {refs.normalize(partial.dense_return):.1f} normalized",
          file=sys.stderr)
    return refs, expert, partial


def write_outputs(s: Setup, args: argparse.Namespace, chosen: Chosen, refs: ReferenceScores, expert: EvalResult,
                  partial: EvalResult, episodes: list[dict]) -> dict[str, Any]:
    """Step 4: the dataset (atomically), the two policies and ``references.json``."""
    partial_norm = refs.normalize(partial.dense_return)
    demo_return = float(np.mean([ep["rewards"].sum() for ep in episodes]))
    demo_norm = refs.normalize(demo_return)
    demo_successes = int(sum(bool(ep.get("success", False)) for ep in episodes))
    run_dir = None if chosen.run_dir is None else _portable(Path(chosen.run_dir))
    s.task_dir.mkdir(parents=True, exist_ok=True)
    meta = {
        "domain": s.domain.name, "task": s.task.name, "source_run": run_dir,
        "source_checkpoint": None if chosen.partial_step is None else f"step_{int(chosen.partial_step):09d}.pt",
        "source_step": chosen.partial_step, "partial_expert_normalized_score": partial_norm,
        "demo_normalized_score": demo_norm, "demo_dense_return": demo_return, "demo_successes": demo_successes,
        "partial_expert_success_rate": partial.success_rate, "collection_noise": args.noise,
        "episodes": args.episodes,
        "quality_requested": None if args.policies or "success_rate" in (chosen.selection or {}) else
        (chosen.selection or {}).get("quality", args.quality),
        "success_rate_requested": (chosen.selection or {}).get("success_rate"),
        "env_config": s.env_config, "seeds": {"noise": s.seeds["noise"], "episodes": s.seeds["demos"]},
        "command": s.command, "versions": s.versions,
    }
    env = make_task_env(s.task, reward="dense", **s.env_config)
    try:
        write_dataset(s.task_dir / "demos", f"{s.domain.name}-{s.task.name}-demos-v0", episodes, env, refs, meta)
    finally:
        env.close()
    if chosen.checkpoints is not None:
        export_policy(chosen.checkpoints["expert"], s.task_dir / "expert.pt",
                      {"step": chosen.expert_step, "dense_return": refs.expert})
        export_policy(chosen.checkpoints["partial"], s.task_dir / "partial_expert.pt",
                      {"step": chosen.partial_step, "normalized_score": partial_norm})
    elif Path(args.policies).resolve() != s.task_dir.resolve():
        for name in ("expert.pt", "partial_expert.pt"):
            shutil.copyfile(Path(args.policies) / name, s.task_dir / name)
    n_ref = args.reference_episodes
    record = {
        "random": refs.random, "random_episodes": n_ref, "random_stderr": chosen.random.stderr(),
        "random_seed": s.seeds["random"],
        "expert": refs.expert, "expert_episodes": n_ref, "expert_stderr": expert.stderr(),
        "expert_seed": s.seeds["expert"], "expert_step": chosen.expert_step, "expert_success_rate": expert.success_rate,
        "demo": demo_return, "demo_normalized": demo_norm, "demo_episodes": args.episodes,
        "demo_successes": demo_successes,
        "partial_expert_step": chosen.partial_step, "partial_expert_normalized": partial_norm,
        "partial_expert_success_rate": partial.success_rate,
        "partial_expert_episodes": n_ref, "partial_expert_seed": s.seeds["partial"],
        "selection": chosen.selection or None,
        "env_config": s.env_config, "source_run": run_dir,
        "source_run_command": chosen.run_command, "command": s.command, "versions": s.versions,
    }
    atomic_write_text(s.task_dir / "references.json", json.dumps(record, indent=2) + "\n")
    print(f"partial expert: step {chosen.partial_step}, {partial_norm:.1f} normalized (success rate "
          f"{partial.success_rate:.2f}) on fresh episodes, demos {demo_norm:.1f} ({demo_return:.1f} dense, "
          f"{demo_successes} of {len(episodes)} succeeded); written to {s.task_dir}")
    return record


def pipeline(args: argparse.Namespace) -> dict[str, Any]:
    """The four steps; nothing is written before the last one. With ``--qualities``, steps 2-4 run once
    per quality into ``<task dir>/quality=<q>/`` (a demo study: every dataset from the same expert run)."""
    s = setup(args)
    qualities = _qualities(args)
    if args.policies:
        if qualities:
            raise HarnessError("--qualities chooses partial experts from a run: not with --policies")
        chosen_all = [choose_from_policies(s, args)]
    else:
        chosen_all = choose_from_run(s, args, qualities)
    record: dict[str, Any] = {}
    for chosen in chosen_all:
        target = s if not qualities else dataclasses.replace(
            s, task_dir=s.task_dir / f"quality={chosen.selection['quality']:g}")
        refs, expert, partial = measure_references(target, chosen, args.reference_episodes)
        episodes = collect(target.task, noisy(chosen.partial, target.space, args.noise, target.seeds["noise"]),
                           args.episodes, target.seeds["demos"], target.env_config)
        record = write_outputs(target, args, chosen, refs, expert, partial, episodes)
    return record


def _qualities(args: argparse.Namespace) -> list[float]:
    if not getattr(args, "qualities", None):
        return []
    try:
        return [float(q) for q in args.qualities.split(",") if q.strip()]
    except ValueError as exc:
        raise HarnessError(f"--qualities: comma-separated normalized scores, got {args.qualities!r}") from exc


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        pipeline(args)
    except (HarnessError, DomainError, AlgorithmError) as exc:
        print(f"hypo_bench.demos: error: {exc}", file=sys.stderr)
        return 2
    except Diverged as exc:  # the expert's training went non-finite: its folder says so (summary.json)
        print(f"hypo_bench.demos: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print("\nhypo_bench.demos: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
