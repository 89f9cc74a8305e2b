"""The one training loop: vector envs, rollouts, evaluation, checkpoints, logging, resume.

Algorithms implement ``update(rollout) -> metrics`` and never touch files; everything with a side
effect lives here.

Gymnasium 1.x details:

* the vector env uses same-step autoreset: when an episode ends, the step returns the reset
  observation and ``info["final_obs"]`` holds the true last one;
* on truncation (and not termination) the loop bootstraps from ``V(final_obs)``; on termination
  the bootstrap is 0; the two flags are stored separately;
* observation statistics live in the algorithm (saved with it) and are updated between
  iterations, frozen during evaluation.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import random
import signal
import socket
import sys
import time
from collections import deque
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from agents.base import Algorithm, AlgorithmError
from agents.rollout import Demonstrations, Rollout
from domains.base import SIM_STATE_HOOKS, Domain, ReferenceScores, Task
from hypo_bench.evaluation import EvalResult, clip_actions, normalized, run_episodes
from hypo_bench.files import atomic_write_bytes, atomic_write_text, load_state, save_state
from hypo_bench.registry import HarnessError

CHECKPOINT_FORMAT = 2
"""2: plain data only (hypo_bench.files); 1 pickled objects and is refused."""


def evaluation_seed(seed: int) -> int:
    """The first start-state seed of a run's evaluations (episode i starts from it + i), apart from
    the training envs' seeds."""
    return 1_000_003 + 7919 * seed


LAST_EVALUATIONS = 10
"""summary.json's ``last_*`` figures average this many final evaluations."""

BASE_COLUMNS = (
    "step",
    "wall_time_s",
    "eval/sparse_return",
    "eval/dense_return",
    "eval/normalized_score",
    "eval/success_rate",
    "eval/episode_length",
    "charts/SPS",
    "charts/episodic_return",
    "charts/episodic_length",
)


@dataclass
class TrainConfig:
    """Settings of the loop itself (the algorithm's live in its own config)."""

    total_steps: int = 1_000_000
    """Env steps to train for, summed over the vector envs."""
    num_envs: int = 8
    """Environments stepped side by side (Gymnasium SyncVectorEnv, same-step autoreset)."""
    seed: int = 0
    """Seed of torch, numpy and the training envs; evaluation uses a separate seed derived from it."""
    reward: str = "sparse"
    """Reward the learner trains on: sparse (learners) or dense (the expert)."""
    recipe: str = "auto"
    """On-policy settings: learner (the core sparse learners share), expert (the algorithm's own), auto (by reward)."""
    eval_every: int = 0
    """Env steps between evaluations (0: budget / 50, at least one rollout)."""
    eval_episodes: int = 5
    """Deterministic dense-reward episodes per evaluation."""
    eval_every_early: int = 0
    """Env steps between evaluations before ``eval_early_until`` (0: same as eval_every)."""
    eval_early_until: int = 0
    """Until this step, evaluate every ``eval_every_early`` steps (learning curves jump early)."""
    snapshot_policies: bool = False
    """Keep a checkpoint of every evaluation under checkpoints/ (the demo pipeline uses them)."""
    torch_threads: int = 1
    """Torch intra-op threads (small MLPs are fastest on one)."""
    progress: bool = True
    """Show a progress bar with steps/s and the latest normalized score."""
    tensorboard: bool = True
    """Write TensorBoard event files into the run folder."""
    render_final: bool = False
    """Render one episode of the final policy into the run folder (if the domain can)."""
    env_config: dict[str, Any] = field(default_factory=dict)
    """Config passed to the task's environment (both training and evaluation)."""


RECIPES = ("auto", "learner", "expert")


def uses_learner_core(train: TrainConfig) -> bool:
    """Whether an online learner trains with the shared learner core (``agents.ppo.LEARNER_CORE`` with the
    domain's overrides): always for ``recipe=learner``, never for ``expert``, and for ``auto`` on the
    sparse reward only (``--reward dense`` alone trains the dense experts' recipe, as the demo pipeline does)."""
    return train.recipe == "learner" or (train.recipe == "auto" and train.reward == "sparse")


@dataclass
class RunContext:
    """Everything a run is about, beyond the loop's settings."""

    domain: Domain
    task: Task
    algo_name: str
    algo_class: type[Algorithm]
    algo_config: Any
    references: ReferenceScores | None
    demos: Demonstrations | None = None
    demo_info: dict[str, Any] = field(default_factory=dict)
    """What is known about the demos (source, episodes, normalized score)."""


def load_checkpoint(path: Path | str) -> dict[str, Any]:
    """Load a checkpoint written by :class:`Trainer`, or raise HarnessError naming the problem."""
    state = load_state(path, "checkpoint")  # plain data only: never runs code from the file
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT or "algorithm" not in state:
        raise HarnessError(f"corrupt checkpoint {path}: not a hypo-bench checkpoint")
    return state


RUN_LOCK = "train.lock"
"""The file a training process holds in its run folder (its pid and host), removed when it ends."""


def acquire_run_lock(run_dir: Path) -> Path:
    """Take the run folder for this process: a second process training into it (a resume of a run
    still going, two sweeps over one folder) would interleave its rows with the first's. A lock left
    by a process that is gone (killed) is taken over; one held by a live process, or by another host
    (which cannot be checked from here), is one error."""
    path = Path(run_dir) / RUN_LOCK
    me = {"pid": os.getpid(), "host": socket.gethostname()}
    for _ in range(2):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            try:
                holder = json.loads(path.read_text())
                pid, host = int(holder["pid"]), str(holder["host"])
            except (OSError, ValueError, KeyError, TypeError):
                pid, host = None, me["host"]  # unreadable: a process killed while writing it
            if pid is not None and (host != me["host"] or _process_alive(pid)):
                raise HarnessError(
                    f"{run_dir} is being trained by process {pid} on {host}: wait for it or stop it "
                    f"(if no such process runs, delete {path})") from None
            path.unlink(missing_ok=True)
            continue
        with os.fdopen(fd, "w") as fh:
            json.dump(me, fh)
        return path
    raise HarnessError(f"could not take {path}: another process took it at the same moment")


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's process
    return True


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


class Trainer:
    """Trains one algorithm on one task into one run folder."""

    def __init__(self, ctx: RunContext, config: TrainConfig, run_dir: Path, resume_state: dict | None = None):
        self.ctx, self.config, self.run_dir = ctx, config, Path(run_dir)
        self.resume_state = resume_state
        if config.total_steps <= 0:
            raise HarnessError(f"the budget must be positive, got {config.total_steps}")
        if config.num_envs <= 0:
            raise HarnessError(f"num_envs must be positive, got {config.num_envs}")
        torch.set_num_threads(max(1, config.torch_threads))
        seed_everything(config.seed)
        self.envs = self._make_vector_env()
        self.algo = ctx.algo_class(
            self.envs.single_observation_space,
            self.envs.single_action_space,
            ctx.algo_config,
            demos=ctx.demos,
            total_steps=config.total_steps,
            seed=config.seed,
        )
        # One update's worth of steps: a rollout of all envs online, ``rollout_steps`` gradient steps offline.
        rollout_total = self.algo.rollout_steps * (config.num_envs if ctx.algo_class.online else 1)
        self.eval_every = config.eval_every or max(rollout_total, config.total_steps // 50)
        self.eval_seed = evaluation_seed(config.seed)
        self.eval_envs: list[gym.Env] | None = None
        self.columns = list(BASE_COLUMNS) + [m for m in ctx.algo_class.metric_names if m not in BASE_COLUMNS]
        self.declared_metrics = set(ctx.algo_class.metric_names)
        self.rows: list[dict[str, Any]] = []
        self.global_step = 0
        self.elapsed_before = 0.0
        self.resumed_at: list[int] = []
        """Steps at which this run was resumed after a stop."""
        self.reseeded_at: list[int] = []
        """The resumes among them that reseeded the training envs (a domain without the simulator-state
        hooks): from there on the numbers are not the uninterrupted run's."""
        self.latest_metrics: dict[str, float] = {}
        self.episode_returns: deque[float] = deque(maxlen=100)
        self.episode_lengths: deque[int] = deque(maxlen=100)
        self.writer = None
        self._stop_signal: int | None = None

    # ------------------------------------------------------------------ env plumbing
    def _make_vector_env(self) -> gym.vector.VectorEnv:
        task, cfg = self.ctx.task, self.config

        def make() -> gym.Env:
            return task.make(reward=cfg.reward, **cfg.env_config)

        return gym.vector.SyncVectorEnv(
            [make for _ in range(cfg.num_envs)], autoreset_mode=gym.vector.AutoresetMode.SAME_STEP
        )

    def _eval_envs(self) -> list[gym.Env]:
        if self.eval_envs is None:
            render = {"render_mode": "rgb_array"} if self.config.render_final else {}
            self.eval_envs = [
                self.ctx.task.make(reward="dense", **self.config.env_config, **(render if i == 0 else {}))
                for i in range(self.config.eval_episodes)
            ]
        return self.eval_envs

    @staticmethod
    def _check_obs(obs: np.ndarray, where: str) -> None:
        if not np.all(np.isfinite(obs)):
            raise HarnessError(f"the environment returned a non-finite observation ({where})")

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, render: bool = False) -> EvalResult:
        """Deterministic dense-reward episodes of the current policy (normalization frozen)."""

        def policy(obs: np.ndarray) -> np.ndarray:
            return self.algo.act(obs, deterministic=True).actions

        # The same start states at every evaluation: scores of one run differ by the policy only.
        return run_episodes(self._eval_envs(), policy, self.eval_seed, render_first=render)

    def _record_eval(self, result: EvalResult, sps: float) -> dict[str, Any]:
        wall = self.elapsed_before + (time.perf_counter() - self.start_time)
        row: dict[str, Any] = {
            "step": self.global_step,
            "wall_time_s": round(wall, 3),
            "eval/sparse_return": result.sparse_return,
            "eval/dense_return": result.dense_return,
            "eval/normalized_score": normalized(self.ctx.references, result.dense_return),
            "eval/success_rate": result.success_rate,
            "eval/episode_length": result.length,
            "charts/SPS": sps,
            "charts/episodic_return": float(np.mean(self.episode_returns)) if self.episode_returns else math.nan,
            "charts/episodic_length": float(np.mean(self.episode_lengths)) if self.episode_lengths else math.nan,
        }
        for key in self.columns:
            if key not in row:
                row[key] = self.latest_metrics.get(key, math.nan)
        self.rows.append(row)
        with open(self.run_dir / "metrics.csv", "a", newline="") as fh:
            csv.DictWriter(fh, self.columns, extrasaction="ignore").writerow(row)
        if self.writer is not None:
            for key in BASE_COLUMNS[2:7]:
                self.writer.add_scalar(key, row[key], self.global_step)
        return row

    # ------------------------------------------------------------------ checkpoints
    def _checkpoint_state(self) -> dict[str, Any]:
        return {
            "format": CHECKPOINT_FORMAT,
            "algorithm": self.algo.state_dict(),
            "policy": self.algo.export_policy(),
            "algo_name": self.ctx.algo_name,
            "global_step": self.global_step,
            "rows": len(self.rows),
            "elapsed": self.elapsed_before + (time.perf_counter() - self.start_time),
            "episode_returns": list(self.episode_returns),
            "episode_lengths": list(self.episode_lengths),
            "resumed_at": list(self.resumed_at),
            "reseeded_at": list(self.reseeded_at),
            # The training envs where they stand (None: the domain cannot save them; a resume reseeds).
            "sim_states": self._sim_states(),
            "obs": self.obs,
            "ep_return": self.ep_return,
            "ep_length": self.ep_length,
            "torch_rng": torch.get_rng_state(),
            "numpy_rng": np.random.get_state(),
            "python_rng": random.getstate(),
            "observation_space": self.envs.single_observation_space,
            "action_space": self.envs.single_action_space,
        }

    def _sim_states(self) -> list[Any] | None:
        envs = [env.unwrapped for env in self.envs.envs]
        if not all(callable(getattr(env, hook, None)) for env in envs for hook in SIM_STATE_HOOKS):
            return None
        return [env.get_sim_state() for env in envs]

    def save_checkpoint(self) -> None:
        ckpt_dir = self.run_dir / "checkpoints"
        ckpt_dir.mkdir(exist_ok=True)
        state = self._checkpoint_state()
        save_state(state, ckpt_dir / "last.pt")
        if self.config.snapshot_policies:
            save_state(state, ckpt_dir / f"step_{self.global_step:09d}.pt")

    def _restore(self, state: dict[str, Any]) -> None:
        self.algo.load_state_dict(state["algorithm"])
        self.global_step = int(state["global_step"])
        self.elapsed_before = float(state["elapsed"])
        self.resumed_at = [*state.get("resumed_at", []), self.global_step]
        # A checkpoint from before the env states were saved reseeded at each of its resumes.
        self.reseeded_at = list(state.get("reseeded_at", state.get("resumed_at", [])))
        self.episode_returns.extend(state.get("episode_returns", []))
        self.episode_lengths.extend(state.get("episode_lengths", []))
        torch.set_rng_state(state["torch_rng"])
        np.random.set_state(state["numpy_rng"])
        random.setstate(state["python_rng"])
        # Keep exactly the rows the checkpoint had seen: no duplicates, none missing.
        path = self.run_dir / "metrics.csv"
        keep = int(state["rows"])
        with open(path, newline="") as fh:
            rows = list(csv.DictReader(fh))
        if len(rows) < keep:
            raise HarnessError(f"{path} has {len(rows)} rows but the checkpoint expects {keep}")
        rows = rows[:keep]
        out = io.StringIO()
        writer = csv.DictWriter(out, self.columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
        atomic_write_text(path, out.getvalue())
        self.rows = [{k: _to_number(v) for k, v in row.items()} for row in rows]

    def _restore_envs(self, state: dict[str, Any]) -> None:
        """Put the training envs back where the checkpoint left them; without saved states (a domain
        without the hooks, an older checkpoint) they keep the reseeded episodes, and the run says so."""
        sim_states = state.get("sim_states")
        if sim_states is None:
            self.reseeded_at.append(self.global_step)
            return
        envs = [env.unwrapped for env in self.envs.envs]
        if len(sim_states) != len(envs):
            raise HarnessError(f"the checkpoint holds {len(sim_states)} env states for {len(envs)} envs")
        for env, sim_state in zip(envs, sim_states, strict=True):
            env.set_sim_state(sim_state)
        self.obs = np.asarray(state["obs"])
        self.ep_return = np.asarray(state["ep_return"], dtype=np.float64).copy()
        self.ep_length = np.asarray(state["ep_length"], dtype=int).copy()

    # ------------------------------------------------------------------ main loop
    def _on_signal(self, signum, frame) -> None:
        self._stop_signal = signum

    def train(self) -> dict[str, Any]:
        cfg = self.config
        lock = acquire_run_lock(self.run_dir)
        try:
            return self._train(cfg)
        finally:
            lock.unlink(missing_ok=True)

    def _train(self, cfg: TrainConfig) -> dict[str, Any]:
        self.start_time = time.perf_counter()
        if self.resume_state is not None:
            self._restore(self.resume_state)
        else:
            with open(self.run_dir / "metrics.csv", "w", newline="") as fh:
                csv.DictWriter(fh, self.columns).writeheader()
        if cfg.tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(str(self.run_dir))
            if self.resume_state is None:
                self.writer.add_text("config", "```json\n" + (self.run_dir / "config.json").read_text() + "\n```")
        previous = signal.signal(signal.SIGTERM, self._on_signal)
        try:
            return self._train_loop()
        finally:
            signal.signal(signal.SIGTERM, previous)
            self.close()

    def _train_loop(self) -> dict[str, Any]:
        cfg = self.config
        # The reset also arms the wrappers (order enforcing) before any saved simulator state is put back.
        self.obs, _ = self.envs.reset(seed=cfg.seed * 1_000_003 + self.global_step)
        self._check_obs(self.obs, "reset")
        self.ep_return, self.ep_length = np.zeros(cfg.num_envs), np.zeros(cfg.num_envs, dtype=int)
        if self.resume_state is not None:
            self._restore_envs(self.resume_state)
        rollout = self._new_rollout()
        bar = self._progress_bar()
        if self.resume_state is None:
            self._record_eval(self.evaluate(), math.nan)
            self.save_checkpoint()
        next_eval = self._next_eval()
        self.sps_window: deque[tuple[float, int]] = deque(maxlen=20)
        self.sps_window.append((time.perf_counter(), self.global_step))
        while self.global_step < cfg.total_steps:
            if self._stop_signal is not None:
                raise KeyboardInterrupt
            if rollout is not None:
                self.collect_rollout(rollout)
            else:
                self.global_step += self.algo.rollout_steps  # offline: the budget counts gradient steps
            sps = self.learn(rollout)
            if self.global_step >= next_eval or self.global_step >= cfg.total_steps:
                row = self._record_eval(self.evaluate(), sps)
                self.save_checkpoint()
                next_eval = self._next_eval()
                if bar is not None:
                    bar.set_postfix(sps=f"{sps:,.0f}", score=_fmt(row["eval/normalized_score"]),
                                    ret=f"{row['eval/dense_return']:.1f}")
            if bar is not None:
                bar.update(min(self.global_step, cfg.total_steps) - bar.n)
        if bar is not None:
            bar.close()
        return self.finish()

    def _new_rollout(self) -> Rollout | None:
        if not self.ctx.algo_class.online:
            return None
        space = self.envs.single_action_space
        act_shape = space.shape if isinstance(space, gym.spaces.Box) else ()
        return Rollout(self.algo.rollout_steps, self.config.num_envs, self.envs.single_observation_space.shape,
                       act_shape)

    def collect_rollout(self, rollout: Rollout) -> None:
        """Step the vector env ``rollout_steps`` times with the algorithm's ``act``: same-step
        autoreset, bootstrap from ``V(final_obs)`` on truncation only, episode statistics."""
        algo, n = self.algo, self.config.num_envs
        space = self.envs.single_action_space
        rollout.reset()
        rollout.global_step = self.global_step
        obs = self.obs
        for _ in range(algo.rollout_steps):
            actions, log_probs, values, extras = algo.act(obs)
            env_actions = clip_actions(actions, space)
            next_obs, rewards, terminated, truncated, infos = self.envs.step(env_actions)
            self._check_obs(next_obs, f"step {self.global_step}")
            final_values = np.zeros(n, dtype=np.float32)
            ended = terminated | truncated
            if ended.any():
                final_obs = infos["final_obs"]
                trunc_only = truncated & ~terminated
                if trunc_only.any():
                    idx = np.nonzero(trunc_only)[0]
                    last = np.stack([final_obs[i] for i in idx])
                    self._check_obs(last, f"final observation, step {self.global_step}")
                    final_values[idx] = algo.value(last)
                    rollout.set_final_obs(idx, last)
            rollout.add(obs, actions, env_actions, log_probs, values, rewards, terminated, truncated,
                        final_values, extras)
            self.ep_return += rewards
            self.ep_length += 1
            for i in np.nonzero(ended)[0]:
                self.episode_returns.append(float(self.ep_return[i]))
                self.episode_lengths.append(int(self.ep_length[i]))
                self.ep_return[i], self.ep_length[i] = 0.0, 0
            obs = next_obs
            self.global_step += n
        self.obs = obs
        rollout.finish(algo.value(obs), obs)

    def learn(self, rollout: Rollout | None) -> float:
        """One update, the normalizer's statistics after it, the metrics logged; returns steps/s."""
        metrics = self.algo.update(rollout)
        undeclared = sorted(set(metrics) - self.declared_metrics)
        if undeclared:
            raise AlgorithmError(
                f"{self.ctx.algo_name}.update returned metrics not in its metric_names: {', '.join(undeclared)}"
            )
        if rollout is not None:
            self.algo.update_obs_normalizer(rollout.flat("obs").numpy())
        self.latest_metrics = metrics
        now = time.perf_counter()
        self.sps_window.append((now, self.global_step))
        t0, s0 = self.sps_window[0]
        sps = (self.global_step - s0) / (now - t0) if now > t0 else math.nan
        if self.writer is not None:
            for key, value in metrics.items():
                self.writer.add_scalar(key, value, self.global_step)
            self.writer.add_scalar("charts/SPS", sps, self.global_step)
            if self.episode_returns:
                self.writer.add_scalar("charts/episodic_return", self.episode_returns[-1], self.global_step)
        return sps

    def _next_eval(self) -> int:
        """The first evaluation step after the current one."""
        every = self.eval_every
        if self.config.eval_every_early and self.global_step < self.config.eval_early_until:
            every = self.config.eval_every_early
        return (self.global_step // every + 1) * every

    def _progress_bar(self):
        if not self.config.progress:
            return None
        from tqdm import tqdm

        return tqdm(
            total=self.config.total_steps,
            initial=min(self.global_step, self.config.total_steps),
            unit="step",
            unit_scale=True,
            desc=f"{self.ctx.domain.name}/{self.ctx.task.name} {self.ctx.algo_name}",
            file=sys.stderr,
            dynamic_ncols=True,
        )

    # ------------------------------------------------------------------ end of run
    def finish(self) -> dict[str, Any]:
        wall = self.elapsed_before + (time.perf_counter() - self.start_time)
        last = self.rows[-1]
        # The mean of the last evaluations, not the maximum: a maximum over ~50 noisy evaluations is
        # biased upward, and a single final evaluation swings (85.0 then 39.1 was seen on Hopper).
        tail = self.rows[-LAST_EVALUATIONS:]
        refs = self.ctx.references
        summary = {
            "domain": self.ctx.domain.name,
            "task": self.ctx.task.name,
            "algo": self.ctx.algo_name,
            "seed": self.config.seed,
            "reward": self.config.reward,
            "online": self.ctx.algo_class.online,
            "budget": self.config.total_steps,
            # Online runs stop after the rollout that reaches the budget: whole rollouts only.
            "total_steps": self.global_step,
            "rollout_size": self.algo.rollout_steps * (self.config.num_envs if self.ctx.algo_class.online else 1),
            "wall_time_s": round(wall, 2),
            "steps_per_second": round(self.global_step / wall, 1) if wall > 0 else math.nan,
            "final_dense_return": last["eval/dense_return"],
            "final_normalized_score": last["eval/normalized_score"],
            "final_success_rate": last["eval/success_rate"],
            "last_evaluations": len(tail),
            "last_dense_return": float(np.mean([r["eval/dense_return"] for r in tail])),
            "last_normalized_score": float(np.mean([r["eval/normalized_score"] for r in tail])),
            "last_success_rate": float(np.mean([r["eval/success_rate"] for r in tail])),
            "references": {
                "random": refs.random if refs else None,
                "expert": refs.expert if refs else None,
                "demo_normalized": self.ctx.demo_info.get("normalized_score"),
            },
            "demos": self.ctx.demo_info or None,
            "evaluations": len(self.rows),
            "resumed_at": self.resumed_at,
            "reseeded_at": self.reseeded_at,
        }
        atomic_write_text(self.run_dir / "summary.json", json.dumps(_jsonable(summary), indent=2) + "\n")
        plot_curve(self.rows, self.run_dir / "curve.png", summary)
        if self.config.render_final:
            self._render_final()
        return summary

    def _render_final(self) -> None:
        try:
            result = self.evaluate(render=True)
        except Exception as exc:  # rendering is a nicety; never lose a finished run over it
            print(f"note: could not render the final policy: {exc}", file=sys.stderr)
            return
        frames = [f for f in result.frames if f is not None]
        if frames:
            save_frames(frames, self.run_dir / "final_episode.gif")

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()
            self.writer = None
        self.envs.close()
        for env in self.eval_envs or []:
            env.close()


def _fmt(x: float) -> str:
    return "n/a" if not math.isfinite(x) else f"{x:.1f}"


def _to_number(value: str) -> float | int | str:
    try:
        f = float(value)
    except (TypeError, ValueError):
        return value
    return int(f) if f.is_integer() and "." not in value and "e" not in value.lower() else f


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, np.generic):
        return _jsonable(obj.item())
    return obj


def config_dict(obj: Any) -> Any:
    """A dataclass config as JSON-ready data."""
    return _jsonable(asdict(obj))


def plot_curve(rows: list[dict[str, Any]], path: Path, summary: dict[str, Any]) -> None:
    """The learning curve (normalized score, or dense return without references) with the
    demo and expert lines, as in the paper's figures."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [r["step"] for r in rows]
    scores = [r["eval/normalized_score"] for r in rows]
    use_norm = any(isinstance(s, float) and math.isfinite(s) for s in scores)
    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    if use_norm:
        ax.plot(steps, scores, label=summary["algo"].upper(), color="tab:red")
        ax.axhline(100.0, color="black", linestyle="--", linewidth=1, label="Expert")
        demo = summary["references"].get("demo_normalized")
        if demo is not None:
            ax.axhline(demo, color="tab:gray", linestyle=":", linewidth=1.5, label="Demo")
        ax.set_ylabel("normalized score (random 0, expert 100)")
    else:
        ax.plot(steps, [r["eval/dense_return"] for r in rows], label=summary["algo"].upper(), color="tab:red")
        ax.set_ylabel("dense return")
    ax.set_xlabel("env steps")
    ax.set_title(f"{summary['domain']}/{summary['task']} ({summary['reward']} reward, seed {summary['seed']})")
    ax.legend(loc="best")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    plt.close(fig)
    atomic_write_bytes(path, buffer.getvalue())


def save_frames(frames: list[np.ndarray], path: Path, fps: int = 10) -> Path:
    """Save rendered frames as an animated GIF (matplotlib's Pillow writer)."""
    from PIL import Image

    images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames[::2]]
    buffer = io.BytesIO()
    images[0].save(buffer, format="GIF", save_all=True, append_images=images[1:], duration=1000 // fps, loop=0)
    atomic_write_bytes(path, buffer.getvalue())
    return path
