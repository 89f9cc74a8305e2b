"""``python -m hypo_bench.demos``: dense expert, references, partial expert, Minari demos.

For a task (DESIGN section 3):

1. train a dense-reward PPO expert, keeping a checkpoint at every evaluation (dense early on,
   since learning curves jump) -- or reuse a finished run with ``--expert-run``;
2. measure the references: ``random`` (uniform-random policy) and ``expert`` (the best
   evaluated checkpoint, re-evaluated), each over enough episodes that the standard error is
   under 2% of their gap;
3. pick the partial expert: the checkpoint whose re-evaluated normalized score is nearest
   ``--quality`` (default 25);
4. roll it out for ``--episodes`` episodes: deterministic action plus Gaussian noise of
   ``--noise`` times the half-range, clipped (argmax with epsilon ``--noise`` for Discrete);
5. write a Minari dataset whose metadata holds ``ref_min_score``/``ref_max_score``, the source
   checkpoint, its normalized score and the noise; and the expert and partial-expert policies
   and ``references.json`` next to it.

    python -m hypo_bench.demos --domain mujoco --task hopper --steps 1000000
    python -m hypo_bench.demos --domain mujoco --task hopper --expert-run runs/mujoco-hopper-ppo-s0-...

Learners get observations and actions only: :func:`load_demos` returns no rewards.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import shlex
import shutil
import sys
import tempfile
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from agents.base import Algorithm, AlgorithmError
from agents.rollout import Demonstrations
from domains.base import Domain, DomainError, ReferenceScores, Task
from hypo_bench import provenance
from hypo_bench import registry as reg
from hypo_bench.evaluation import EvalResult, clip_actions, random_policy, run_episodes
from hypo_bench.registry import HarnessError
from hypo_bench.training import atomic_write_text, load_checkpoint

DATASET_NAMESPACE = "hypo_bench"
POLICY_FORMAT = 1


# ------------------------------------------------------------------------------------------
# Policies: small files holding what acting needs (weights, normalization, config, spaces).
def export_policy(checkpoint: dict[str, Any], path: Path, info: dict[str, Any]) -> None:
    """Write the acting part of a training checkpoint (no optimizer, no buffers)."""
    algo_state = checkpoint["algorithm"]
    state = {
        "format": POLICY_FORMAT,
        "algo_name": checkpoint["algo_name"],
        "config": algo_state["config"],
        "actor": algo_state["actor"],
        "obs_normalizer": algo_state["obs_normalizer"],
        "observation_space": checkpoint["observation_space"],
        "action_space": checkpoint["action_space"],
        "info": info,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    from hypo_bench.training import atomic_torch_save

    atomic_torch_save(state, path)


def _build_algorithm(algo_name: str, config: dict[str, Any], obs_space: gym.Space, act_space: gym.Space) -> Algorithm:
    cls = reg.get_algorithm(algo_name)
    fields = {f for f in cls.config_class.__dataclass_fields__}
    kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in config.items() if k in fields}
    if cls.uses_demos:  # acting needs no demos; build the plain PPO core with the same nets
        cls = reg.get_algorithm("ppo")
        fields = {f for f in cls.config_class.__dataclass_fields__}
        kwargs = {k: v for k, v in kwargs.items() if k in fields}
    return cls(obs_space, act_space, cls.config_class(**kwargs))


def load_policy(path: Path) -> Algorithm:
    """An algorithm that can ``act`` with a policy exported by :func:`export_policy`
    or taken from a training checkpoint."""
    try:
        state = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:
        raise HarnessError(f"corrupt policy file {path}: {type(exc).__name__}") from exc
    if isinstance(state, dict) and state.get("format") == POLICY_FORMAT and "actor" in state:
        algo = _build_algorithm(state["algo_name"], state["config"], state["observation_space"], state["action_space"])
        algo.actor.load_state_dict(state["actor"])
        algo.obs_normalizer.load_state_dict(state["obs_normalizer"])
        return algo
    ckpt = load_checkpoint(path)
    algo = _build_algorithm(ckpt["algo_name"], ckpt["algorithm"]["config"], ckpt["observation_space"],
                            ckpt["action_space"])
    algo.actor.load_state_dict(ckpt["algorithm"]["actor"])
    algo.obs_normalizer.load_state_dict(ckpt["algorithm"]["obs_normalizer"])
    return algo


def greedy(algo: Algorithm):
    return lambda obs: algo.act(obs, deterministic=True)[0]


def noisy(algo: Algorithm, space: gym.Space, noise: float, seed: int):
    """Deterministic action plus Gaussian noise (``noise`` x half-range), clipped; or
    epsilon-greedy with epsilon ``noise`` for Discrete."""
    rng = np.random.default_rng(seed)

    def act(obs: np.ndarray) -> np.ndarray:
        action = algo.act(obs, deterministic=True)[0]
        if isinstance(space, gym.spaces.Box):
            half = (space.high - space.low) / 2.0
            return np.clip(action + noise * half * rng.standard_normal(action.shape), space.low, space.high)
        random_actions = rng.integers(0, space.n, size=len(action))
        return np.where(rng.random(len(action)) < noise, random_actions, action)

    return act


# ------------------------------------------------------------------------------------------
def evaluate_fixed(task: Task, policy_fn, seed: int, episodes: int, env_config: dict | None = None,
                   batch: int = 10) -> EvalResult:
    """``episodes`` dense-reward episodes (seeds ``seed .. seed + episodes - 1``), ``batch`` at a time.

    A fixed count, not "until the standard error is small": stopping on the data biases the mean.
    """
    envs = [task.make(reward="dense", **(env_config or {})) for _ in range(min(batch, episodes))]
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
    ckpts = {}
    for path in sorted((run_dir / "checkpoints").glob("step_*.pt")):
        ckpts[int(path.stem.split("_")[1])] = path
    if not ckpts:
        raise HarnessError(f"{run_dir} has no policy snapshots (train with --set train.snapshot_policies=true)")
    return ckpts


def _run_command(run_dir: Path) -> str | None:
    """The command that trained a run (from its config.json), so the data says how to remake it."""
    try:
        command = json.loads((run_dir / "config.json").read_text()).get("command")
    except (OSError, ValueError):
        return None
    return shlex.join(command) if isinstance(command, list) else None


def _logged_returns(run_dir: Path) -> dict[int, float]:
    with open(run_dir / "metrics.csv", newline="") as fh:
        return {int(r["step"]): float(r["eval/dense_return"]) for r in csv.DictReader(fh)}


# ------------------------------------------------------------------------------------------
# Minari datasets
def write_dataset(
    dest: Path, dataset_name: str, episodes: list[dict[str, np.ndarray]], env: gym.Env,
    refs: ReferenceScores, extra_metadata: dict[str, Any],
) -> Path:
    """Write a Minari dataset (id ``hypo_bench/<dataset_name>``) into the folder ``dest``,
    replacing what was there only once the new one is complete."""
    import minari
    from minari.data_collector import EpisodeBuffer

    buffers = [
        EpisodeBuffer(
            id=i,
            observations=list(ep["observations"]),
            actions=list(ep["actions"]),
            rewards=list(ep["rewards"]),
            terminations=list(ep["terminations"]),
            truncations=list(ep["truncations"]),
            infos={},
        )
        for i, ep in enumerate(episodes)
    ]
    final = Path(dest)
    final.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=final.parent) as tmp:
        previous = os.environ.get("MINARI_DATASETS_PATH")
        os.environ["MINARI_DATASETS_PATH"] = tmp
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # Minari's nudges about authors and links
                dataset = minari.create_dataset_from_buffers(
                    dataset_id=f"{DATASET_NAMESPACE}/{dataset_name}",
                    buffer=buffers,
                    env=env,
                    algorithm_name="hypo_bench.demos (partial PPO expert)",
                    ref_min_score=refs.random,
                    ref_max_score=refs.expert,
                    description="Imperfect state-action demonstrations from a partly trained PPO checkpoint.",
                )
            dataset.storage.update_metadata({"hypo_bench": extra_metadata})
        finally:
            if previous is None:
                os.environ.pop("MINARI_DATASETS_PATH", None)
            else:
                os.environ["MINARI_DATASETS_PATH"] = previous
        built = Path(tmp) / DATASET_NAMESPACE / dataset_name
        staging = final.with_name(final.name + ".new")
        shutil.rmtree(staging, ignore_errors=True)
        shutil.move(str(built), staging)
        if final.exists():
            shutil.rmtree(final)
        os.replace(staging, final)
    return final


def _dataset_data_dir(path: Path) -> Path:
    for candidate in (path, path / "data"):
        if (candidate / "main_data.hdf5").is_file() and (candidate / "metadata.json").is_file():
            return candidate
    raise HarnessError(f"{path} is not a Minari dataset (data/main_data.hdf5 and metadata.json expected)")


def read_dataset(path: Path):
    """Open a Minari dataset folder (or its ``data/`` folder)."""
    from minari.dataset.minari_dataset import MinariDataset

    data_dir = _dataset_data_dir(path)
    try:
        return MinariDataset(data_dir)
    except Exception as exc:
        raise HarnessError(f"corrupt demo dataset {path}: {type(exc).__name__}: {exc}") from exc


def dataset_metadata(path: Path) -> dict[str, Any]:
    return json.loads((_dataset_data_dir(path) / "metadata.json").read_text())


def _spaces_match(a: gym.Space, b: gym.Space) -> bool:
    if isinstance(a, gym.spaces.Discrete) and isinstance(b, gym.spaces.Discrete):
        return a.n == b.n
    if isinstance(a, gym.spaces.Box) and isinstance(b, gym.spaces.Box):
        return a.shape == b.shape
    return False


def load_demos(
    path: Path, observation_space: gym.Space, action_space: gym.Space, episodes: int | None = None
) -> tuple[Demonstrations, dict[str, Any]]:
    """Observations and actions of the first ``episodes`` episodes (no rewards), plus facts for
    the run record (including the demos' mean dense return, computed here, not by a learner)."""
    dataset = read_dataset(path)
    total = dataset.total_episodes
    if total == 0:
        raise HarnessError(f"demo dataset {path} is empty")
    if not _spaces_match(dataset.observation_space, observation_space):
        raise HarnessError(
            f"demo dataset {path} has observation space {dataset.observation_space}, the task {observation_space}"
        )
    if not _spaces_match(dataset.action_space, action_space):
        raise HarnessError(f"demo dataset {path} has action space {dataset.action_space}, the task {action_space}")
    if episodes is not None and not 1 <= episodes <= total:
        raise HarnessError(f"--demo-episodes {episodes} is outside 1..{total} (episodes in {path})")
    n = total if episodes is None else episodes
    obs, acts, starts, returns = [], [], [], []
    try:
        for ep in dataset.iterate_episodes(list(range(n))):
            o = np.asarray(ep.observations, dtype=np.float32)[:-1]  # Minari keeps T+1 observations
            a = np.asarray(ep.actions)
            if len(o) != len(a) or len(a) == 0:
                raise HarnessError(f"demo dataset {path}: episode {ep.id} is malformed")
            obs.append(o)
            acts.append(a.astype(np.float32 if isinstance(action_space, gym.spaces.Box) else np.int64))
            s = np.zeros(len(a), dtype=bool)
            s[0] = True
            starts.append(s)
            returns.append(float(np.sum(ep.rewards)))
    except HarnessError:
        raise
    except Exception as exc:
        raise HarnessError(f"corrupt demo dataset {path}: {type(exc).__name__}: {exc}") from exc
    observations, actions = np.concatenate(obs), np.concatenate(acts)
    if not (np.all(np.isfinite(observations)) and np.all(np.isfinite(actions))):
        raise HarnessError(f"demo dataset {path} contains NaN or infinite values")
    meta = dataset_metadata(path)
    info = {
        "path": str(path),
        "episodes_used": n,
        "episodes_available": total,
        "transitions": int(len(observations)),
        "dense_return": float(np.mean(returns)),
        "ref_min_score": meta.get("ref_min_score"),
        "ref_max_score": meta.get("ref_max_score"),
        "source": (meta.get("hypo_bench") or {}).get("source_checkpoint"),
        "versions": (meta.get("hypo_bench") or {}).get("versions"),
    }
    return Demonstrations(observations, actions, np.concatenate(starts)), info


def default_dataset_path(domain: str, task: str, env_config: dict[str, Any] | None = None) -> Path:
    return reg.task_data_dir(domain, task, env_config) / "demos"


def load_demos_for_run(
    domain: Domain, task: Task, path: str | None, episodes: int | None, env_config: dict[str, Any] | None = None
) -> tuple[Demonstrations, dict[str, Any], str]:
    """The demos a run learns from: ``path`` or the task's shipped set, validated."""
    dataset_path = Path(path) if path else default_dataset_path(domain.name, task.name, env_config)
    if not path and not dataset_path.exists():
        variant = reg.variant_name(env_config)
        extra = "".join(f" --set env.{k}={v}" for k, v in sorted((env_config or {}).items()))
        raise HarnessError(
            f"no demos are shipped for {domain.name}/{task.name}{f' ({variant})' if variant else ''}; make them with "
            f"python -m hypo_bench.demos --domain {domain.name} --task {task.name}{extra}, or pass --demos PATH"
        )
    if not dataset_path.exists():
        raise HarnessError(f"demo dataset {dataset_path} does not exist")
    env = task.make(reward="sparse", **(env_config or {}))
    try:
        demos, info = load_demos(dataset_path, env.observation_space, env.action_space, episodes)
    finally:
        env.close()
    refs = reg.references(domain.name, task, env_config)
    info["normalized_score"] = refs.normalize(info["dense_return"]) if refs else None
    return demos, info, str(dataset_path)


# ------------------------------------------------------------------------------------------
def collect(task: Task, policy_fn, episodes: int, seed: int, env_config: dict | None = None) -> list[dict]:
    """Roll a batched policy out for ``episodes`` episodes, one env per episode; keep each
    episode apart (no mixing of one episode's end with the next's start)."""
    out = []
    env = task.make(reward="dense", **(env_config or {}))
    try:
        for k in range(episodes):
            obs, _ = env.reset(seed=seed + k)
            o, a, r, term, trunc = [obs], [], [], [], []
            while True:
                action = clip_actions(policy_fn(np.asarray(obs)[None]), env.action_space)[0]
                obs, _, terminated, truncated, info = env.step(action)
                o.append(obs)
                a.append(action)
                r.append(info["dense_reward"])
                term.append(bool(terminated))
                trunc.append(bool(truncated))
                if terminated or truncated:
                    break
            out.append({"observations": np.asarray(o), "actions": np.asarray(a), "rewards": np.asarray(r),
                        "terminations": np.asarray(term), "truncations": np.asarray(trunc)})
    finally:
        env.close()
    return out


def train_expert(domain: Domain, task: Task, steps: int, seed: int, out: Path, early_until: int,
                 early_every: int, every: int, env_config: dict) -> Path:
    """Dense PPO with a policy snapshot at every evaluation; returns the run folder."""
    from hypo_bench import run as run_cli

    argv = [
        "--domain", domain.name, "--task", task.name, "--algo", "ppo", "--reward", "dense",
        "--steps", str(steps), "--seed", str(seed), "--out", str(out),
        "--set", "train.snapshot_policies=true", "--set", f"train.eval_every={every}",
        "--set", f"train.eval_every_early={early_every}", "--set", f"train.eval_early_until={early_until}",
    ]
    for key, value in env_config.items():
        argv += ["--set", f"env.{key}={value!r}"]
    before = set(out.glob("*")) if out.exists() else set()
    code = run_cli.main(argv)
    if code != 0:
        raise HarnessError(f"expert training failed (exit code {code})")
    new = sorted(set(out.glob("*")) - before)
    return new[-1]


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
        "--steps", type=float, default=None, help="expert training budget (default: the domain's ppo budget)"
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--quality", type=float, default=25.0, help="normalized score of the partial expert (default 25)")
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


# Seeds of each evaluation round, offsets from 10_000 + 101 * seed: every round sees fresh start states,
# so no score is measured on the episodes that selected its policy.
SEED_OFFSETS = {"random": 0, "expert_selection": 1000, "expert": 5000, "partial_selection": 9000,
                "partial": 15_000, "noise": 20_000, "demos": 30_000}


def pipeline(args: argparse.Namespace) -> dict[str, Any]:
    from hypo_bench.config import split_overrides

    domain = reg.get_domain(args.domain)
    task = reg.get_task(domain, args.task)
    for flag in ("episodes", "reference_episodes", "candidate_episodes"):
        if getattr(args, flag) <= 0:
            raise HarnessError(f"--{flag.replace('_', '-')} must be positive, got {getattr(args, flag)}")
    if not 0 <= args.noise <= 1:
        raise HarnessError(f"--noise must be in [0, 1], got {args.noise}")
    _, _, env_config = split_overrides(["env." + pair.removeprefix("env.") for pair in args.env_overrides])
    data_root = Path(args.out) if args.out else reg.DATA_DIR
    task_dir = data_root / domain.name / task.name
    if reg.variant_name(env_config):
        task_dir = task_dir / reg.variant_name(env_config)
    env = task.make(reward="dense", **env_config)
    space = env.action_space
    seed0 = 10_000 + 101 * args.seed
    seeds = {k: seed0 + v for k, v in SEED_OFFSETS.items()}
    n_ref = args.reference_episodes
    command = "python -m hypo_bench.demos " + shlex.join(sys.argv[1:]) if sys.argv[1:] else None
    selection: dict[str, Any] = {}
    made_with = provenance.versions()
    # 1. the expert and the partial expert: chosen from a dense run's snapshots, or given
    if args.policies:
        pdir = Path(args.policies)
        expert_path, partial_path = pdir / "expert.pt", pdir / "partial_expert.pt"
        for path in (expert_path, partial_path):
            if not path.is_file():
                raise HarnessError(f"{path} does not exist (--policies needs expert.pt and partial_expert.pt)")
        expert_policy, partial_policy = load_policy(expert_path), load_policy(partial_path)
        previous_path = pdir / "references.json"
        previous = json.loads(previous_path.read_text()) if previous_path.is_file() else {}
        expert_checkpoint = torch.load(expert_path, map_location="cpu", weights_only=False)
        partial_checkpoint = torch.load(partial_path, map_location="cpu", weights_only=False)
        run_dir = previous.get("source_run")
        run_command = previous.get("source_run_command")
        # The command that chose these two policies from the expert run's snapshots.
        selection["chosen_by"] = previous.get("selection", {}).get("chosen_by") if previous.get("selection") else \
            previous.get("command")
        # Remaking data under other versions is what --policies is for: say which, and keep the old record.
        changed = provenance.mismatches(previous.get("versions"), made_with,
                                        provenance.simulators(domain.simulator_packages))
        if previous and changed:
            print(f"hypo_bench.demos: note: {provenance.mismatch_line(f'the data in {pdir}', changed)}; remade here",
                  file=sys.stderr)
        selection["remade_from_versions"] = previous.get("versions") if previous else None
        expert_step = (expert_checkpoint.get("info") or {}).get("step")
        partial_step = (partial_checkpoint.get("info") or {}).get("step")
        rand = evaluate_fixed(task, random_policy(space, seeds["random"]), seeds["random"], n_ref, env_config)
    else:
        if args.expert_run:
            run_dir = Path(args.expert_run)
            if not (run_dir / "metrics.csv").is_file():
                raise HarnessError(f"{run_dir} is not a run folder")
        else:
            steps = int(args.steps) if args.steps else domain.budget("ppo")
            if steps <= 0:
                raise HarnessError(f"the budget must be positive, got {steps}")
            run_dir = train_expert(domain, task, steps, args.seed, Path(args.runs), args.eval_early_until,
                                   args.eval_every_early, args.eval_every, env_config)
        run_command = _run_command(run_dir)
        ckpts = _checkpoints(run_dir)
        logged = _logged_returns(run_dir)
        print(f"expert run: {run_dir} ({len(ckpts)} snapshots)", file=sys.stderr)
        rand = evaluate_fixed(task, random_policy(space, seeds["random"]), seeds["random"], n_ref, env_config)
        # The best of the three best-logged snapshots on 20 episodes, then re-measured on fresh ones.
        top = sorted((s for s in ckpts if s in logged), key=lambda s: logged[s], reverse=True)[:3]
        expert_round = {
            step: evaluate_fixed(task, greedy(load_policy(ckpts[step])), seeds["expert_selection"], 20,
                                 env_config).dense_return
            for step in top
        }
        expert_step = max(expert_round, key=lambda s: expert_round[s])
        expert_policy = load_policy(ckpts[expert_step])
        selection["expert"] = {"episodes": 20, "seed": seeds["expert_selection"],
                               "dense_returns": {str(k): v for k, v in expert_round.items()}}
        # The partial expert: candidates logged nearest the quality, re-evaluated; normalized with a
        # provisional expert score from the selection round (the final one is measured below).
        provisional = ReferenceScores(rand.dense_return, expert_round[expert_step])
        logged_norm = {s: provisional.normalize(logged[s]) for s in ckpts if s in logged}
        near = sorted(logged_norm, key=lambda s: abs(logged_norm[s] - args.quality))[: args.candidates]
        candidate_returns: dict[str, float] = {}
        for step in sorted(near):
            res = evaluate_fixed(task, greedy(load_policy(ckpts[step])), seeds["partial_selection"],
                                 args.candidate_episodes, env_config)
            candidate_returns[str(step)] = res.dense_return
            print(f"  candidate step {step}: normalized {provisional.normalize(res.dense_return):.1f}",
                  file=sys.stderr)
        partial_step = int(select_nearest({k: provisional.normalize(v) for k, v in candidate_returns.items()},
                                          args.quality))
        partial_policy = load_policy(ckpts[partial_step])
        selection["partial_expert"] = {"episodes": args.candidate_episodes, "seed": seeds["partial_selection"],
                                       "dense_returns": candidate_returns}
        expert_checkpoint = load_checkpoint(ckpts[expert_step])
        partial_checkpoint = load_checkpoint(ckpts[partial_step])
    # 2. references and the partial expert's score, each on fresh episodes of a fixed count
    expert = evaluate_fixed(task, greedy(expert_policy), seeds["expert"], n_ref, env_config)
    refs = ReferenceScores(random=rand.dense_return, expert=expert.dense_return)
    partial = evaluate_fixed(task, greedy(partial_policy), seeds["partial"], n_ref, env_config)
    partial_norm = refs.normalize(partial.dense_return)
    print(f"references: random {refs.random:.1f}, expert {refs.expert:.1f} ({n_ref} episodes each, step "
          f"{expert_step}); partial expert {partial_norm:.1f} normalized", file=sys.stderr)
    # 3. demos
    episodes = collect(task, noisy(partial_policy, space, args.noise, seeds["noise"]), args.episodes,
                       seeds["demos"], env_config)
    demo_return = float(np.mean([ep["rewards"].sum() for ep in episodes]))
    demo_norm = refs.normalize(demo_return)
    # 4. write everything (the dataset atomically, then the small files)
    task_dir.mkdir(parents=True, exist_ok=True)
    meta = {
        "domain": domain.name, "task": task.name, "source_run": None if run_dir is None else str(run_dir),
        "source_checkpoint": None if partial_step is None else f"step_{int(partial_step):09d}.pt",
        "source_step": partial_step, "partial_expert_normalized_score": partial_norm,
        "demo_normalized_score": demo_norm, "demo_dense_return": demo_return, "collection_noise": args.noise,
        "episodes": args.episodes, "quality_requested": None if args.policies else args.quality,
        "env_config": env_config, "seeds": {"noise": seeds["noise"], "episodes": seeds["demos"]},
        "command": command, "versions": made_with,
    }
    write_dataset(task_dir / "demos", f"{domain.name}-{task.name}-demos-v0", episodes, env, refs, meta)
    if not args.policies:
        export_policy(expert_checkpoint, task_dir / "expert.pt", {"step": expert_step, "dense_return": refs.expert})
        export_policy(partial_checkpoint, task_dir / "partial_expert.pt",
                      {"step": partial_step, "normalized_score": partial_norm})
    elif Path(args.policies).resolve() != task_dir.resolve():
        for name in ("expert.pt", "partial_expert.pt"):
            shutil.copyfile(Path(args.policies) / name, task_dir / name)
    record = {
        "random": refs.random, "random_episodes": n_ref, "random_stderr": rand.stderr(), "random_seed": seeds["random"],
        "expert": refs.expert, "expert_episodes": n_ref, "expert_stderr": expert.stderr(),
        "expert_seed": seeds["expert"], "expert_step": expert_step, "expert_success_rate": expert.success_rate,
        "demo": demo_return, "demo_normalized": demo_norm, "demo_episodes": args.episodes,
        "partial_expert_step": partial_step, "partial_expert_normalized": partial_norm,
        "partial_expert_episodes": n_ref, "partial_expert_seed": seeds["partial"],
        "selection": selection or None,
        "env_config": env_config, "source_run": None if run_dir is None else str(run_dir),
        "source_run_command": run_command, "command": command, "versions": made_with,
    }
    atomic_write_text(task_dir / "references.json", json.dumps(record, indent=2) + "\n")
    env.close()
    print(f"partial expert: step {partial_step}, {partial_norm:.1f} normalized on fresh episodes, demos "
          f"{demo_norm:.1f} ({demo_return:.1f} dense); written to {task_dir}")
    return record


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        pipeline(args)
    except (HarnessError, DomainError, AlgorithmError) as exc:
        print(f"hypo_bench.demos: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("\nhypo_bench.demos: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
