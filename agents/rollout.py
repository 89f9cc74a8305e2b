"""Rollout storage, GAE, and the demonstration container the algorithms see.

Gymnasium 1.x semantics are kept apart: ``terminated`` (the MDP ended: no bootstrap) and
``truncated`` (a time limit or similar: bootstrap from the value of the true final observation).
Either one ends the episode, so the GAE trace is cut at both; only termination zeroes the
bootstrap value.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


def compute_gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    next_values: torch.Tensor,
    terminated: torch.Tensor,
    ended: torch.Tensor,
    gamma: float,
    gae_lambda: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalized advantage estimation over a ``[T, N]`` rollout.

    Args:
        rewards: reward of each step.
        values: ``V(s_t)``.
        next_values: ``V(s_{t+1})`` of the step's true next state; at a truncation that is the
            final observation's value, not the reset observation's.
        terminated: 1 where the step terminated the MDP (bootstrap value is 0).
        ended: 1 where the episode ended for any reason (the trace is cut).

    Returns:
        ``(advantages, returns)`` with ``returns = advantages + values``.
    """
    # The backward recursion runs in numpy: per time step it is two tiny vector operations, where
    # torch's per-operator overhead would cost more than the arithmetic.
    r, v, nv = (x.detach().cpu().numpy() for x in (rewards, values, next_values))
    not_terminated = 1.0 - terminated.detach().cpu().numpy()
    decay = gamma * gae_lambda * (1.0 - ended.detach().cpu().numpy())
    deltas = (r + gamma * nv * not_terminated - v).astype(np.float32)
    decay = decay.astype(np.float32)
    advantages = np.zeros_like(deltas)
    running = np.zeros_like(deltas[0])
    for t in range(deltas.shape[0] - 1, -1, -1):
        running = deltas[t] + decay[t] * running
        advantages[t] = running
    adv = torch.from_numpy(advantages).to(rewards.dtype)
    return adv, adv + values


class Rollout:
    """A ``[T, N]`` on-policy batch, filled step by step by the training loop.

    Standard fields: ``obs`` (raw observations), ``actions`` (as sampled: what the log-prob is
    of), ``env_actions`` (as executed, clipped to the action bounds: what imitation losses see),
    ``log_probs``, ``values``, ``rewards`` (the training env's reward), ``terminated``,
    ``truncated``, ``next_values``. Algorithms may add per-step extras (e.g. the guider's action
    distribution at collection time) through ``extras``.
    """

    def __init__(self, num_steps: int, num_envs: int, obs_shape: tuple[int, ...], action_shape: tuple[int, ...]):
        self.num_steps, self.num_envs = num_steps, num_envs
        t, n = num_steps, num_envs
        # Filled through numpy (cheap per-step writes); the torch tensors share the memory.
        self._arrays: dict[str, np.ndarray] = {
            "obs": np.zeros((t, n, *obs_shape), np.float32),
            "actions": np.zeros((t, n, *action_shape), np.float32),
            "env_actions": np.zeros((t, n, *action_shape), np.float32),
            "log_probs": np.zeros((t, n), np.float32),
            "values": np.zeros((t, n), np.float32),
            "rewards": np.zeros((t, n), np.float32),
            "terminated": np.zeros((t, n), np.float32),
            "truncated": np.zeros((t, n), np.float32),
            "next_values": np.zeros((t, n), np.float32),
            # The true final observation of steps that were truncated (zeros elsewhere), and the
            # observation after the last step: what a second critic needs to bootstrap (LOGO).
            "final_obs": np.zeros((t, n, *obs_shape), np.float32),
            "last_obs": np.zeros((n, *obs_shape), np.float32),
        }
        for name, array in self._arrays.items():
            setattr(self, name, torch.from_numpy(array))
        self._extra_arrays: dict[str, np.ndarray] = {}
        self.extras: dict[str, torch.Tensor] = {}
        self.pos = 0
        self.global_step = 0  # env steps taken before this rollout started (all envs)

    obs: torch.Tensor
    actions: torch.Tensor
    env_actions: torch.Tensor
    log_probs: torch.Tensor
    values: torch.Tensor
    rewards: torch.Tensor
    terminated: torch.Tensor
    truncated: torch.Tensor
    next_values: torch.Tensor
    final_obs: torch.Tensor
    last_obs: torch.Tensor

    @property
    def ended(self) -> torch.Tensor:
        return torch.clamp(self.terminated + self.truncated, max=1.0)

    @property
    def full(self) -> bool:
        return self.pos >= self.num_steps

    def add(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        env_actions: np.ndarray,
        log_probs: np.ndarray,
        values: np.ndarray,
        rewards: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
        final_values: np.ndarray,
        extras: dict[str, np.ndarray] | None = None,
    ) -> None:
        """Store one vector step. ``final_values`` is ``V(final obs)`` where truncated, else 0."""
        t, a = self.pos, self._arrays
        a["obs"][t] = obs
        a["actions"][t] = np.reshape(actions, a["actions"][t].shape)
        a["env_actions"][t] = np.reshape(env_actions, a["actions"][t].shape)
        a["log_probs"][t] = log_probs
        a["values"][t] = values
        a["rewards"][t] = rewards
        a["terminated"][t] = terminated
        a["truncated"][t] = truncated
        a["next_values"][t] = final_values
        for key, value in (extras or {}).items():
            if key not in self._extra_arrays:
                self._extra_arrays[key] = np.zeros((self.num_steps, *np.shape(value)), np.float32)
                self.extras[key] = torch.from_numpy(self._extra_arrays[key])
            self._extra_arrays[key][t] = value
        self.pos += 1

    def set_final_obs(self, env_indices: np.ndarray, final_obs: np.ndarray) -> None:
        """Store the true final observations of the envs truncated at the current step (call before ``add``)."""
        self._arrays["final_obs"][self.pos, env_indices] = final_obs

    def finish(self, last_values: np.ndarray, last_obs: np.ndarray | None = None) -> None:
        """Fill ``next_values`` of steps that did not end: the next step's value (or the last)."""
        if last_obs is not None:
            self._arrays["last_obs"][:] = last_obs
        ended = self.ended.bool()
        following = torch.cat([self.values[1:], torch.as_tensor(last_values, dtype=torch.float32)[None]], 0)
        self.next_values.copy_(torch.where(ended, self.next_values, following))

    def reset(self) -> None:
        self.pos = 0
        self._arrays["final_obs"].fill(0.0)

    def next_values_of(self, values: torch.Tensor, value_fn) -> torch.Tensor:
        """``V(s_{t+1})`` ``[T, N, ...]`` for another critic, given its values ``[T, N, ...]`` at the stored
        observations and ``value_fn`` (raw observations ``[B, *obs]`` -> ``[B, ...]``; the trailing axes are, e.g.,
        a multi-agent task's agents): the next step's value, ``V(final_obs)`` where truncated, ``V(last_obs)``
        after the last step (0 where terminated)."""
        following = torch.cat([values[1:], torch.as_tensor(value_fn(self.last_obs), dtype=torch.float32)[None]], 0)
        ended = self.ended.bool().reshape(*self.ended.shape, *([1] * (values.dim() - 2)))
        result = torch.where(ended, torch.zeros_like(values), following)
        trunc = (self.truncated.bool() & ~self.terminated.bool())
        if trunc.any():
            result[trunc] = torch.as_tensor(value_fn(self.final_obs[trunc]), dtype=torch.float32)
        return result

    def flat(self, name: str) -> torch.Tensor:
        """A field with the time and env axes merged: ``[T * N, ...]``."""
        value = getattr(self, name) if hasattr(self, name) else self.extras[name]
        return value.reshape(self.num_steps * self.num_envs, *value.shape[2:])


@dataclass
class Demonstrations:
    """State-action demonstrations as the algorithms receive them. There are no rewards here.

    Transitions are stored flat, episode after episode; ``episode_starts`` marks each episode's
    first transition.
    """

    observations: np.ndarray
    """``[N, *obs_shape]`` float32 observations ``s_t``."""
    actions: np.ndarray
    """``[N, *action_shape]`` actions ``a_t`` (float32 for Box, int64 for Discrete)."""
    episode_starts: np.ndarray
    """``[N]`` bool, True at the first transition of each episode."""
    could_act: np.ndarray | None = None
    """A multi-agent task's ``[N, n_agents]`` bool flags: False where the agent's player moved regardless of
    its action (imitation should not learn that action); None for a single-agent task."""

    def __post_init__(self) -> None:
        if len(self.observations) != len(self.actions) or len(self.actions) != len(self.episode_starts):
            raise ValueError("demonstration arrays differ in length")
        if self.could_act is not None and np.shape(self.could_act) != np.shape(self.actions):
            raise ValueError("could_act must have one flag per agent and transition")

    def __len__(self) -> int:
        return len(self.observations)

    @property
    def num_episodes(self) -> int:
        return int(np.sum(self.episode_starts))

    def tensors(self, obs_dim: int) -> tuple[torch.Tensor, torch.Tensor]:
        """The form every learner samples from: observations ``[N, obs_dim]`` and actions
        ``[N, *action_shape]``, both float32 tensors (Discrete actions as whole numbers).

        Raises ValueError if the set is empty or its observations are not ``obs_dim`` wide.
        """
        if len(self) == 0:
            raise ValueError("the set of demonstrations is empty")
        obs = torch.as_tensor(self.observations, dtype=torch.float32).reshape(len(self), -1)
        if obs.shape[1] != obs_dim:
            raise ValueError(f"demo observations have {obs.shape[1]} dims, the env {obs_dim}")
        return obs, torch.as_tensor(self.actions, dtype=torch.float32)
