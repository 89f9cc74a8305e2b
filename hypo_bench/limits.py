"""Whether a run's sizes fit the machine: its memory, estimated from its settings and spaces before it starts.

Each setting's own range is declared beside it (:mod:`hypo_bench.ranges`); what no single range can say is
how much memory their product takes on this task: the rollout (``rollout_steps`` x ``num_envs`` x the
observation and action sizes), HYPO's agent buffer (``agent_buffer_rollouts`` rollouts), the largest sampled
batch and the networks. The estimate is rough by design (a few copies of each array, float32): it is meant
to refuse a run that cannot fit by orders of magnitude (a typo's extra zeros), with the estimate and the
memory available, before a traceback from a failed allocation; it never refuses a preset.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import gymnasium as gym

from hypo_bench.config import TrainConfig
from hypo_bench.registry import HarnessError

FLOAT_BYTES = 4
HINTS = {
    "the rollout": "rollout_steps or --num-envs",
    "the agent buffer": "agent_buffer_rollouts or rollout_steps",
    "a batch": "minibatch_size, batch_size or disc_batch_size (or the hidden widths)",
    "the networks": "the hidden widths (hidden, disc_hidden)",
}
"""The settings that set each part's size (named in the refusal)."""


def space_size(space: gym.Space) -> int:
    """Numbers one observation or action holds (a Discrete action: one)."""
    if isinstance(space, gym.spaces.Discrete):
        return 1
    return int(gym.spaces.flatdim(space))


def _widths(config: Any) -> list[tuple[int, ...]]:
    return [tuple(getattr(config, name)) for name in ("hidden", "disc_hidden") if hasattr(config, name)]


def _net_params(inputs: int, widths: tuple[int, ...], outputs: int) -> int:
    sizes = [inputs, *widths, outputs]
    return sum((a + 1) * b for a, b in zip(sizes, sizes[1:], strict=False))


def estimate(config: Any, train: TrainConfig, obs_space: gym.Space, action_space: gym.Space,
             online: bool) -> dict[str, int]:
    """Bytes of each large part of a run (see the module docstring), by part name."""
    obs, act = space_size(obs_space), space_size(action_space)
    parts: dict[str, int] = {}
    if online:
        transitions = int(config.rollout_steps) * train.num_envs
        # observations twice (and their final ones), actions and per-step extras, a dozen scalars; the update's
        # torch batch is a second copy
        parts["the rollout"] = 2 * transitions * (3 * obs + 8 * act + 12) * FLOAT_BYTES
        if hasattr(config, "agent_buffer_rollouts"):
            parts["the agent buffer"] = int(config.agent_buffer_rollouts) * transitions * (obs + act) * FLOAT_BYTES
    widths = _widths(config)
    batch = max([int(getattr(config, name)) for name in ("minibatch_size", "batch_size", "disc_batch_size")
                 if hasattr(config, name)] or [1])
    activations = 2 * sum(sum(w) for w in widths) + obs + act
    parts["a batch"] = 4 * batch * activations * FLOAT_BYTES  # inputs, activations and their gradients
    # weights, gradients, two Adam moments and flat copies, for each net (actor, critic, discriminator, guider)
    parts["the networks"] = 8 * 4 * max([_net_params(obs + act, w, 2 * act + 1) for w in widths] or [0]) * FLOAT_BYTES
    return parts


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation (``MemAvailable``), None if unknown."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def _gb(n: int) -> str:
    if n >= 10**18:  # widths beyond float range make estimates no float holds
        return "over a billion GB"
    return f"{n / 1e9:,.1f} GB" if n >= 1e8 else f"{n / 1e6:,.0f} MB"


def check_fits(config: Any, train: TrainConfig, obs_space: gym.Space, action_space: gym.Space, online: bool,
               available: int | None = None) -> None:
    """Refuse (one HarnessError line) a run whose estimated memory exceeds what is available."""
    available = available_memory() if available is None else available
    if available is None:
        return
    parts = estimate(config, train, obs_space, action_space, online)
    total = sum(parts.values())
    if total <= available:
        return
    biggest = max(parts, key=parts.__getitem__)
    raise HarnessError(f"the run would need about {_gb(total)} of memory ({biggest}: {_gb(parts[biggest])}), "
                       f"more than the {_gb(available)} available; lower {HINTS[biggest]}")
