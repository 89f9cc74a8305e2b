"""Evaluation episodes on the dense reward, and normalized scores.

Evaluation runs ``episodes`` environments side by side, one episode each, so the policy is queried once per
step for all of them: single envs, or a task's own vector env (the same episodes, bit for bit: the policy sees
the same batches, and the envs whose episode has ended step idle until the rest end). The training loop
evaluates every time on the same start states (seeds ``eval_seed .. eval_seed + episodes - 1``), so two
evaluations of a run differ by the policy only, and a resumed run evaluates as an uninterrupted one would.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import gymnasium as gym
import numpy as np

from domains.base import ReferenceScores

Policy = Callable[[np.ndarray], np.ndarray]


@dataclass
class EvalResult:
    """Outcome of a batch of evaluation episodes."""

    dense_returns: list[float]
    """Dense return of each episode (what scores are computed from)."""
    sparse_returns: list[float]
    """Sparse return of each episode."""
    successes: list[bool]
    """The task's success signal of each episode."""
    lengths: list[int]
    """Episode lengths in steps."""
    frames: list[np.ndarray] = field(default_factory=list, repr=False)
    """Rendered frames of the first episode, if requested."""

    @property
    def dense_return(self) -> float:
        return float(np.mean(self.dense_returns))

    @property
    def sparse_return(self) -> float:
        return float(np.mean(self.sparse_returns))

    @property
    def success_rate(self) -> float:
        return float(np.mean(self.successes))

    @property
    def length(self) -> float:
        return float(np.mean(self.lengths))

    def stderr(self) -> float:
        n = len(self.dense_returns)
        return float(np.std(self.dense_returns, ddof=1) / math.sqrt(n)) if n > 1 else float("nan")

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("frames")
        return d


def normalized(ref: ReferenceScores | None, dense_return: float) -> float:
    """Score on the 0 (random) .. 100 (expert) scale; NaN without references."""
    return ref.normalize(dense_return) if ref is not None else float("nan")


def clip_actions(actions: np.ndarray, space: gym.Space) -> np.ndarray:
    """Clip Box actions to their bounds (what the env executes); Discrete and MultiDiscrete actions as ints."""
    if isinstance(space, gym.spaces.Box):
        return np.clip(actions, space.low, space.high).astype(space.dtype, copy=False)
    if isinstance(space, gym.spaces.MultiDiscrete):  # a multi-agent task's joint action: [N, n_agents]
        return np.asarray(actions).astype(np.int64).reshape(-1, *space.shape)
    return np.asarray(actions).astype(np.int64).reshape(-1)


def run_episodes(
    envs: list[gym.Env] | gym.vector.VectorEnv,
    policy: Policy,
    seed: int,
    render_first: bool = False,
    max_steps: int = 100_000,
) -> EvalResult:
    """Run one episode in each env (seeds ``seed + i``) with a batched ``policy(obs) -> actions``."""
    if isinstance(envs, gym.vector.VectorEnv):
        return _run_vector_episodes(envs, policy, seed, max_steps)
    n = len(envs)
    obs = [env.reset(seed=seed + i)[0] for i, env in enumerate(envs)]
    for i, env in enumerate(envs):
        env.action_space.seed(seed + i)
    dense, sparse = np.zeros(n), np.zeros(n)
    lengths = np.zeros(n, dtype=int)
    successes = [False] * n
    active = list(range(n))
    frames: list[np.ndarray] = []
    if render_first:
        frames.append(envs[0].render())
    space = envs[0].action_space
    for _ in range(max_steps):
        if not active:
            break
        batch = np.stack([obs[i] for i in active])
        actions = clip_actions(policy(batch), space)
        still = []
        for j, i in enumerate(active):
            o, _, terminated, truncated, info = envs[i].step(actions[j])
            dense[i] += info["dense_reward"]
            sparse[i] += info["sparse_reward"]
            lengths[i] += 1
            obs[i] = o
            if render_first and i == 0:
                frames.append(envs[0].render())
            if terminated or truncated:
                successes[i] = bool(info.get("is_success", False))
            else:
                still.append(i)
        active = still
    return EvalResult(dense.tolist(), sparse.tolist(), successes, lengths.tolist(), frames)


def _run_vector_episodes(envs: gym.vector.VectorEnv, policy: Policy, seed: int, max_steps: int) -> EvalResult:
    """:func:`run_episodes` on a same-step-autoreset vector env: the first episode of each env. The policy sees
    the observations of the envs still in their first episode, in order (the batches the single envs give it);
    the others step with an idle action and their steps are not counted."""
    n, space = envs.num_envs, envs.single_action_space
    obs, _ = envs.reset(seed=seed)  # env i from seed + i, as the single envs
    if isinstance(space, gym.spaces.Box):
        idle = np.broadcast_to(np.clip(0, space.low, space.high).astype(space.dtype), (n, *space.shape)).copy()
    else:
        idle = np.full(n, int(getattr(space, "start", 0)), dtype=np.int64)
    dense, sparse = np.zeros(n), np.zeros(n)
    lengths = np.zeros(n, dtype=int)
    successes = [False] * n
    active = np.ones(n, dtype=bool)
    for _ in range(max_steps):
        if not active.any():
            break
        live = np.nonzero(active)[0]
        actions = idle.copy()
        actions[live] = clip_actions(policy(obs[live]), space)
        obs, _, terminated, truncated, infos = envs.step(actions)
        ended = terminated | truncated
        final = infos.get("final_info", {})
        for i in live:
            info = final if ended[i] else infos
            dense[i] += info["dense_reward"][i]
            sparse[i] += info["sparse_reward"][i]
            lengths[i] += 1
            if ended[i]:
                has_success = final.get("_is_success")
                successes[i] = bool(has_success is not None and has_success[i] and final["is_success"][i])
                active[i] = False
    return EvalResult(dense.tolist(), sparse.tolist(), successes, lengths.tolist(), [])


def random_policy(space: gym.Space, seed: int) -> Policy:
    """A uniform-random batched policy over ``space`` (for the ``random`` reference)."""
    rng = np.random.default_rng(seed)

    def act(obs: np.ndarray) -> np.ndarray:
        n = len(obs)
        if isinstance(space, gym.spaces.Box):
            return rng.uniform(space.low, space.high, size=(n, *space.shape)).astype(space.dtype)
        if isinstance(space, gym.spaces.MultiDiscrete):  # a multi-agent task: every agent uniform
            return space.start + rng.integers(0, space.nvec, size=(n, *space.shape))
        return rng.integers(0, space.n, size=n)

    return act
