"""Acting policies as small files: what evaluation, demo collection and ``fly`` need, nothing more.

A policy file holds what the algorithm's ``export_policy()`` returned, its name, the spaces and an
``info`` dict; :func:`load_policy` hands it back to the algorithm class's ``load_policy``. The harness
never reads an algorithm's own keys. Training checkpoints carry the same export (``"policy"``), so a
checkpoint loads as a policy too. Both are plain-data files (:mod:`hypo_bench.files`): loading one never
runs code from it, so a policy file from anyone can be evaluated or flown.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from agents.base import ActingPolicy
from hypo_bench import registry as reg
from hypo_bench.files import load_state, save_state
from hypo_bench.registry import HarnessError
from hypo_bench.rundir import load_checkpoint

POLICY_FORMAT = 3
"""3: the algorithm's own export under ``policy``, plain data with the spaces as specs. (Earlier formats
pickled objects and are refused; ``benchmarks/convert_policies.py`` converts format 2.)"""


def export_policy(checkpoint: dict[str, Any], path: Path, info: dict[str, Any]) -> None:
    """Write the acting part of a training checkpoint (no optimizer, no buffers) as a policy file."""
    if "policy" not in checkpoint:
        raise HarnessError("the checkpoint holds no policy export (made before the algorithm contract)")
    state = {
        "format": POLICY_FORMAT,
        "algo_name": checkpoint["algo_name"],
        "policy": checkpoint["policy"],
        "observation_space": checkpoint["observation_space"],
        "action_space": checkpoint["action_space"],
        "info": info,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    save_state(state, path)


def load_policy(path: Path | str) -> ActingPolicy:
    """A policy that can ``act``, from a file written by :func:`export_policy` or a training checkpoint."""
    path = Path(path)
    state = load_state(path, "policy file")  # plain data only: never runs code from the file
    if not (isinstance(state, dict) and state.get("format") == POLICY_FORMAT and "policy" in state):
        state = load_checkpoint(path)
        if "policy" not in state:
            raise HarnessError(f"{path} holds no policy export (a checkpoint made before the algorithm contract)")
    # Plain data of the right shape is not yet a policy: the fields read below, checked first.
    if not isinstance(state.get("algo_name"), str) or not isinstance(state.get("policy"), dict) or not all(
            isinstance(state.get(k), gym.Space) for k in ("observation_space", "action_space")):
        raise HarnessError(f"corrupt policy file {path}: not a hypo-bench policy (algorithm name, export and spaces "
                           "expected)")
    cls = reg.get_algorithm(state["algo_name"])
    try:
        return cls.load_policy(state["policy"], state["observation_space"], state["action_space"])
    except (KeyError, RuntimeError, TypeError, ValueError) as exc:
        # One line: torch's state-dict errors span several.
        raise HarnessError(f"corrupt policy file {path}: {type(exc).__name__}: {' '.join(str(exc).split())}") from exc


def greedy(policy: ActingPolicy):
    """The deterministic action of ``policy`` as a batched policy function."""
    return lambda obs: policy.act(obs, deterministic=True).actions


def noisy(policy: ActingPolicy, space: gym.Space, noise: float, seed: int):
    """Deterministic action plus Gaussian noise (``noise`` x half-range), clipped; or
    epsilon-greedy with epsilon ``noise`` for Discrete (per agent for MultiDiscrete)."""
    rng = np.random.default_rng(seed)

    def act(obs: np.ndarray) -> np.ndarray:
        action = policy.act(obs, deterministic=True).actions
        if isinstance(space, gym.spaces.Box):
            half = (space.high - space.low) / 2.0
            return np.clip(action + noise * half * rng.standard_normal(action.shape), space.low, space.high)
        if isinstance(space, gym.spaces.MultiDiscrete):  # each agent's action epsilon-greedy on its own
            random_actions = space.start + rng.integers(0, space.nvec, size=action.shape)
            return np.where(rng.random(action.shape) < noise, random_actions, action)
        random_actions = rng.integers(0, space.n, size=len(action))
        return np.where(rng.random(len(action)) < noise, random_actions, action)

    return act
