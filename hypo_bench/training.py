"""The one training loop: collect a rollout, update, tell the callbacks.

Algorithms implement ``update(rollout) -> metrics`` and never touch files; evaluation, logging,
checkpoints and the progress bar are callbacks (:mod:`hypo_bench.callbacks`).

Gymnasium 1.x details:

* the vector env uses same-step autoreset: when an episode ends, the step returns the reset
  observation and ``info["final_obs"]`` holds the true last one;
* on truncation (and not termination) the loop bootstraps from ``V(final_obs)``; on termination
  the bootstrap is 0; the two flags are stored separately;
* observation statistics live in the algorithm (saved with it) and are updated between
  iterations, frozen during evaluation.
"""

from __future__ import annotations

import math
import random
import signal
import time
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from agents.base import Algorithm, AlgorithmError
from agents.rollout import Demonstrations, Rollout
from domains.base import SIM_STATE_HOOKS, VECTOR_SIM_STATE_HOOKS, Domain, ReferenceScores, Task
from hypo_bench.callbacks import Callback
from hypo_bench.config import TrainConfig, check_train
from hypo_bench.evaluation import clip_actions
from hypo_bench.multiagent import make_task_env
from hypo_bench.registry import HarnessError
from hypo_bench.rundir import BASE_COLUMNS
from hypo_bench.seeding import RunSeeds

DIVERGED_HINT = "lower learning_rate (or max_grad_norm), or check the reward's scale"


class Diverged(Exception):
    """The learner went non-finite (a metric of its update, its parameters or optimizer state after it, or the
    actions it chose): the run stops there, before any callback sees that update, so the last checkpoint
    holds finite state (:func:`hypo_bench.plan.execute` records the run as diverged)."""

    def __init__(self, step: int, what: str, hint: str = DIVERGED_HINT):
        super().__init__(f"the run diverged at step {step:,}: {what} is not finite; {hint}")
        self.step, self.what, self.hint = step, what, hint


def first_non_finite(state: Any, path: str = "") -> str | None:
    """The dotted key of the first floating tensor or array in ``state`` (nested dicts, lists) holding a NaN or
    an infinity, else None."""
    if isinstance(state, torch.Tensor):
        return path if state.is_floating_point() and not bool(torch.isfinite(state).all()) else None
    if isinstance(state, np.ndarray):
        return path if state.dtype.kind == "f" and not bool(np.isfinite(state).all()) else None
    if isinstance(state, float):
        return None if math.isfinite(state) else path
    if isinstance(state, dict):
        items = state.items()
    elif isinstance(state, list | tuple):
        items = enumerate(state)
    else:
        return None
    for key, value in items:
        found = first_non_finite(value, f"{path}.{key}" if path else str(key))
        if found is not None:
            return found
    return None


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


@dataclass
class LoopResult:
    """What a finished loop hands back: its evaluation rows and its counters."""

    rows: list[dict[str, Any]]
    total_steps: int
    update_size: int
    wall_time_s: float
    resumed_at: list[int]
    reseeded_at: list[int]


class Trainer:
    """Trains one algorithm on one task, calling ``callbacks`` at the loop's named points."""

    def __init__(self, ctx: RunContext, config: TrainConfig, callbacks: Sequence[Callback] = ()):
        self.ctx, self.config = ctx, config
        check_train(config)
        torch.set_num_threads(max(1, config.torch_threads))
        self.seeds = RunSeeds(config.seed)
        self.seeds.seed_globals()
        self.envs = self._make_vector_env()
        layout = {"layout": self.envs.envs[0].unwrapped.layout} if ctx.task.multi_agent else {}
        self.algo = ctx.algo_class(
            self.envs.single_observation_space,
            self.envs.single_action_space,
            ctx.algo_config,
            demos=ctx.demos,
            total_steps=config.total_steps,
            seed=self.seeds.algorithm,
            **layout,
        )
        self.update_size = self.algo.rollout_steps * (config.num_envs if ctx.algo_class.online else 1)
        """Steps one update counts: a rollout of all envs online, ``rollout_steps`` gradient steps offline."""
        self.columns = list(BASE_COLUMNS) + [m for m in ctx.algo_class.metric_names if m not in BASE_COLUMNS]
        self.declared_metrics = set(ctx.algo_class.metric_names)
        self.rows: list[dict[str, Any]] = []
        self.global_step = 0
        self.elapsed_before = 0.0
        self.resumed = False
        self.resumed_at: list[int] = []
        """Steps at which this run was resumed after a stop."""
        self.reseeded_at: list[int] = []
        """The resumes among them that reseeded the training envs (a domain without the simulator-state
        hooks): from there on the numbers are not the uninterrupted run's."""
        self.latest_metrics: dict[str, float] = {}
        self.sps = math.nan
        self.episode_returns: deque[float] = deque(maxlen=100)
        self.episode_lengths: deque[int] = deque(maxlen=100)
        self.callbacks = list(callbacks)
        for callback in self.callbacks:
            callback.init(self)
        self._resume_state: dict[str, Any] | None = None
        self._envs_started = False
        self._stop_signal: int | None = None
        self.start_time = time.perf_counter()

    def _make_vector_env(self) -> gym.vector.VectorEnv:
        task, cfg = self.ctx.task, self.config
        if not task.multi_agent:
            return task.make_vector(cfg.num_envs, reward=cfg.reward, native=cfg.vector_env == "native",
                                    threads=cfg.env_threads, **cfg.env_config)

        def make() -> gym.Env:
            return make_task_env(task, reward=cfg.reward, **cfg.env_config)

        return gym.vector.SyncVectorEnv(
            [make for _ in range(cfg.num_envs)], autoreset_mode=gym.vector.AutoresetMode.SAME_STEP
        )

    @staticmethod
    def _check_obs(obs: np.ndarray, where: str) -> None:
        if not np.all(np.isfinite(obs)):
            raise HarnessError(f"the environment returned a non-finite observation ({where})")

    def wall_time(self) -> float:
        """Seconds trained, summed over this run's resumes."""
        return self.elapsed_before + (time.perf_counter() - self.start_time)

    def record_evaluation(self, row: dict[str, Any]) -> None:
        """Keep an evaluation row and show it to every callback, in order."""
        self.rows.append(row)
        for callback in self.callbacks:
            callback.on_evaluation(row)

    # ------------------------------------------------------------------ checkpoint state
    def state_dict(self) -> dict[str, Any]:
        """Everything a resume needs to continue this run as if never stopped."""
        return {
            "algorithm": self.algo.state_dict(),
            "policy": self.algo.export_policy(),
            "algo_name": self.ctx.algo_name,
            "global_step": self.global_step,
            "rows": len(self.rows),
            "elapsed": self.wall_time(),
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
        if all(callable(getattr(self.envs, hook, None)) for hook in VECTOR_SIM_STATE_HOOKS):
            return self.envs.get_sim_states()
        if not hasattr(self.envs, "envs"):  # a task's own vector env without the hooks
            return None
        envs = [env.unwrapped for env in self.envs.envs]
        if not all(callable(getattr(env, hook, None)) for env in envs for hook in SIM_STATE_HOOKS):
            return None
        return [env.get_sim_state() for env in envs]

    def load_state_dict(self, state: dict[str, Any], rows: list[dict[str, Any]]) -> None:
        """Continue from a checkpoint's ``state``, with the evaluation ``rows`` it had seen."""
        self.algo.load_state_dict(state["algorithm"])
        self.global_step = int(state["global_step"])
        self.elapsed_before = float(state["elapsed"])
        self.resumed = True
        self.resumed_at = [*state.get("resumed_at", []), self.global_step]
        # A checkpoint from before the env states were saved reseeded at each of its resumes.
        self.reseeded_at = list(state.get("reseeded_at", state.get("resumed_at", [])))
        self.episode_returns.extend(state.get("episode_returns", []))
        self.episode_lengths.extend(state.get("episode_lengths", []))
        torch.set_rng_state(state["torch_rng"])
        np.random.set_state(state["numpy_rng"])
        random.setstate(state["python_rng"])
        self.rows = list(rows)
        self._resume_state = state
        # Now, not when the loop starts: a checkpoint whose env states cannot be put back is refused before the
        # caller has changed anything (plan.execute cuts metrics.csv only after this returns).
        self._start_envs()

    def _restore_envs(self, state: dict[str, Any]) -> None:
        """Put the training envs back where the checkpoint left them; without saved states (a domain
        without the hooks, an older checkpoint) they keep the reseeded episodes, and the run says so."""
        sim_states = state.get("sim_states")
        if sim_states is None:
            self.reseeded_at.append(self.global_step)
            return
        if len(sim_states) != self.config.num_envs:
            raise HarnessError(f"the checkpoint holds {len(sim_states)} env states for {self.config.num_envs} envs")
        if all(callable(getattr(self.envs, hook, None)) for hook in VECTOR_SIM_STATE_HOOKS):
            self.envs.set_sim_states(sim_states)
        elif not hasattr(self.envs, "envs"):
            raise HarnessError("the checkpoint holds env states and this task's vector env cannot take them "
                               "(resume with the settings it was made with)")
        else:
            for env, sim_state in zip((env.unwrapped for env in self.envs.envs), sim_states, strict=True):
                env.set_sim_state(sim_state)
        self.obs = np.asarray(state["obs"])
        self.ep_return = np.asarray(state["ep_return"], dtype=np.float64).copy()
        self.ep_length = np.asarray(state["ep_length"], dtype=int).copy()

    def _start_envs(self) -> None:
        """The first reset (the step's seeds), then a checkpoint's simulator states if resuming."""
        # The reset also arms the wrappers (order enforcing) before any saved simulator state is put back.
        self.obs, _ = self.envs.reset(seed=self.seeds.train_envs(self.global_step))
        self._check_obs(self.obs, "reset")
        self.ep_return, self.ep_length = np.zeros(self.config.num_envs), np.zeros(self.config.num_envs, dtype=int)
        if self._resume_state is not None:
            self._restore_envs(self._resume_state)
        self._envs_started = True

    # ------------------------------------------------------------------ the loop
    def _on_signal(self, signum, frame) -> None:
        self._stop_signal = signum

    def train(self) -> LoopResult:
        """Train to the budget (or until a callback stops it). SIGTERM stops it like Ctrl-C, between
        updates; an interrupted run keeps its last checkpoint and resumes from it."""
        self.start_time = time.perf_counter()
        previous = signal.signal(signal.SIGTERM, self._on_signal)
        try:
            self._loop()
            for callback in self.callbacks:
                callback.on_training_end()
        finally:
            signal.signal(signal.SIGTERM, previous)
            for callback in self.callbacks:
                callback.close()
            self.envs.close()
        return LoopResult(self.rows, self.global_step, self.update_size, self.wall_time(), self.resumed_at,
                          self.reseeded_at)

    def _loop(self) -> None:
        cfg = self.config
        if not self._envs_started:
            self._start_envs()
        rollout = self._new_rollout()
        for callback in self.callbacks:
            callback.on_training_start()
        self._sps_window: deque[tuple[float, int]] = deque(maxlen=20)
        self._sps_window.append((time.perf_counter(), self.global_step))
        while self.global_step < cfg.total_steps:
            if self._stop_signal is not None:
                raise KeyboardInterrupt
            for callback in self.callbacks:
                callback.on_rollout_start()
            if rollout is not None:
                self.collect_rollout(rollout)
            else:
                self.global_step += self.algo.rollout_steps  # offline: the budget counts gradient steps
            metrics = self.learn(rollout)
            answers = [callback.on_update_end(metrics) for callback in self.callbacks]
            if any(answer is False for answer in answers):
                break

    def _new_rollout(self) -> Rollout | None:
        if not self.ctx.algo_class.online:
            return None
        space = self.envs.single_action_space
        act_shape = space.shape if isinstance(space, gym.spaces.Box | gym.spaces.MultiDiscrete) else ()
        return Rollout(self.algo.rollout_steps, self.config.num_envs, self.envs.single_observation_space.shape,
                       act_shape)

    def collect_rollout(self, rollout: Rollout) -> None:
        """Step the vector env ``rollout_steps`` times with the algorithm's ``act``: same-step
        autoreset, bootstrap from ``V(final_obs)`` on truncation only, episode statistics."""
        algo, n = self.algo, self.config.num_envs
        space = self.envs.single_action_space
        rollout.reset()
        rollout.global_step = self.global_step
        multi_agent = self.ctx.task.multi_agent
        obs = self.obs
        for _ in range(algo.rollout_steps):
            actions, log_probs, values, extras = algo.act(obs)
            if not np.all(np.isfinite(actions)):
                raise Diverged(self.global_step, "the policy's actions")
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
            if multi_agent:
                extras = {**extras, "could_act": self._could_act(infos, ended)}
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

    @staticmethod
    def _could_act(infos: dict[str, Any], ended: np.ndarray) -> np.ndarray:
        """Each agent's ``could_act`` flag of the step, ``[N, n_agents]`` (of the final step where an episode
        ended: the vector env's same-step autoreset moves the step's info to ``final_info``)."""
        return np.stack([np.asarray((infos["final_info"] if ended[i] else infos)["could_act"][i], dtype=bool)
                         for i in range(len(ended))])

    def check_finite(self, metrics: dict[str, float]) -> None:
        """Raise :class:`Diverged` if an update's metric (but an undefined one's NaN) or the algorithm's state
        after it is not finite (non-finite gradients show there: the step writes them into the weights)."""
        undefined = set(self.ctx.algo_class.undefined_metrics)
        for key, value in metrics.items():
            number = float(value)
            if math.isinf(number) or (math.isnan(number) and key not in undefined):
                raise Diverged(self.global_step, f"{key} ({number})")
        found = first_non_finite(self.algo.state_dict())
        if found is not None:
            raise Diverged(self.global_step, f"the algorithm's state {found}")

    def learn(self, rollout: Rollout | None) -> dict[str, float]:
        """One update and the normalizer's statistics after it; returns the update's metrics."""
        metrics = self.algo.update(rollout)
        undeclared = sorted(set(metrics) - self.declared_metrics)
        if undeclared:
            raise AlgorithmError(
                f"{self.ctx.algo_name}.update returned metrics not in its metric_names: {', '.join(undeclared)}"
            )
        self.check_finite(metrics)
        if rollout is not None:
            self.algo.update_obs_normalizer(rollout.flat("obs").numpy())
        self.latest_metrics = metrics
        now = time.perf_counter()
        self._sps_window.append((now, self.global_step))
        t0, s0 = self._sps_window[0]
        self.sps = (self.global_step - s0) / (now - t0) if now > t0 else math.nan
        return metrics
