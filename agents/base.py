"""The algorithm contract: everything the harness expects of an algorithm, and nothing more.

An algorithm sees Gymnasium spaces and arrays only; it never touches files, environments or the
clock. A new algorithm is one module with one :class:`Algorithm` subclass, registered through the
``hypo_bench.algorithms`` entry point (README, "Adding an algorithm").

What it receives (``__init__``)
    the single-env observation and action spaces (Box or Discrete actions), its config (an
    instance of ``config_class``, a dataclass with one doc line per field), the demonstrations
    (:class:`~agents.rollout.Demonstrations`: observations and actions, no rewards) if
    ``uses_demos`` is True, else None; the step budget ``total_steps`` (schedules scale with it)
    and the run's seed.

What the loop calls
    * online algorithms (``online = True``): per step ``act(obs)`` on raw observations of all
      envs, which returns a :class:`PolicyStep` (actions, their log-probs, ``V(s)``, and named
      per-step ``extras``); ``value(obs)`` for the bootstrap at truncations and rollout ends;
      after ``rollout_steps`` steps per env, ``update(rollout)``, where ``rollout.extras[name]``
      holds each extra ``act`` returned (``[T, N, ...]``), then ``update_obs_normalizer``;
    * offline algorithms (``online = False``, e.g. BC): ``update(None)``, no environment
      interaction; each call counts ``rollout_steps`` gradient steps toward the budget;
    * ``act(obs, deterministic=True)`` during evaluation (log-probs and values may be None);
    * ``state_dict()`` / ``load_state_dict()`` for checkpoints and resume (everything, optimizers
      and RNGs included: a resumed run continues as if never stopped);
    * ``export_policy()`` for a small acting-only policy (evaluation, demo collection, ``fly``);
      the harness stores it as it is and rebuilds it with the class's ``load_policy``; it never
      reads an algorithm's own keys.

What it must declare
    ``metric_names``: every metric ``update`` returns, in ``metrics.csv`` order. The loop raises
    :class:`AlgorithmError` on a metric not declared (nothing is dropped silently).

That is all the harness needs. The shared implementations live elsewhere in ``agents``: acting with
one actor on normalized observations and the demos as tensors in :class:`agents.acting.ActorAlgorithm`,
the on-policy core and the hooks an algorithm on it overrides in :mod:`agents.ppo` (``PPOHooks``).
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar, NamedTuple, Protocol

import gymnasium as gym
import numpy as np

from agents.rollout import Demonstrations, Rollout


class AlgorithmError(ValueError):
    """Bad input to an algorithm (e.g. demonstrations that do not fit its spaces)."""


RANGE = "hypo_bench.range"
"""Field-metadata key of a setting's allowed values. ``domains.base`` writes the same key in the same format
(the two packages may not import each other): a dict of plain values, every key optional: ``low``/``high``
(bounds, inclusive unless ``low_open``/``high_open`` is True), ``choices`` (a tuple of the only values allowed),
``items`` (the same format for every item of a tuple setting). The harness checks every layer of settings
against it before a run starts (``hypo_bench.ranges``); a subclass that re-declares a field keeps its range."""


def setting(default: Any = dataclasses.MISSING, *, low: float | None = None, high: float | None = None,
            low_open: bool = False, high_open: bool = False, choices: tuple[Any, ...] | None = None,
            items: dict[str, Any] | None = None, default_factory: Any = dataclasses.MISSING) -> Any:
    """A dataclass field with its allowed values under :data:`RANGE` (``hidden: tuple[int, ...] =
    setting((64, 64), items={"low": 1})``, ``activation: str = setting("tanh", choices=("tanh", "relu"))``)."""
    spec = {key: value for key, value in (("low", low), ("high", high), ("choices", choices), ("items", items))
            if value is not None}
    spec.update({key: True for key, value in (("low_open", low_open), ("high_open", high_open)) if value})
    return dataclasses.field(default=default, default_factory=default_factory, metadata={RANGE: spec})


class AgentLayout(NamedTuple):
    """How a multi-agent task's joint observation is laid out: ``[n_agents, obs_dim + n_agents + state_dim]``,
    row ``i`` being agent ``i``'s own observation, its one-hot id, and the global state (the same in every row).
    Actions are ``[n_agents]`` (one Discrete action each)."""

    n_agents: int
    obs_dim: int
    state_dim: int

    @property
    def actor_columns(self) -> slice:
        """What a decentralized actor reads of a row: the agent's observation and its id."""
        return slice(0, self.obs_dim + self.n_agents)

    @property
    def critic_columns(self) -> slice:
        """What a centralized critic reads of a row: the agent's id and the state."""
        return slice(self.obs_dim, self.obs_dim + self.n_agents + self.state_dim)

    @property
    def row_width(self) -> int:
        return self.obs_dim + self.n_agents + self.state_dim


class PolicyStep(NamedTuple):
    """What ``act`` returns for a batch of ``N`` observations."""

    actions: np.ndarray
    """``[N, *action_shape]`` as sampled (the loop clips them to the action bounds to execute them)."""
    log_probs: np.ndarray | None
    """``log pi(a|s)`` of the sampled actions, ``[N]`` (None allowed when deterministic)."""
    values: np.ndarray | None
    """``V(s)``, ``[N]`` (None allowed when deterministic)."""
    extras: dict[str, np.ndarray]
    """Named per-step arrays ``[N, ...]`` the rollout stores for the algorithm's own update."""


class ActingPolicy(Protocol):
    """What ``Algorithm.load_policy`` returns: something that acts on raw observations."""

    def act(self, obs: np.ndarray, deterministic: bool = True) -> PolicyStep: ...


class Algorithm:
    """Base class of every registered algorithm (see the module docstring for the contract)."""

    name: ClassVar[str] = "algorithm"
    config_class: ClassVar[type]
    """The config dataclass (typed fields, one doc line each); the harness fills it from its layers."""
    uses_demos: ClassVar[bool] = False
    """True if the algorithm needs demonstrations (the harness loads the task's default set)."""
    online: ClassVar[bool] = True
    """False for offline learners (BC): the loop then calls ``update(None)`` without collecting."""
    multi_agent: ClassVar[bool] = False
    """True for algorithms of multi-agent tasks: the harness then passes ``layout`` (an :class:`AgentLayout`)
    to ``__init__`` (the exported policy keeps it), observations are joint (``[N, n_agents, row]``), actions
    ``[N, n_agents]``, and ``rollout.extras["could_act"]`` holds each agent's flag ``[T, N, n_agents]`` (False
    where the step moved the agent regardless of its action). A single-agent algorithm never sees such a task."""
    metric_names: ClassVar[tuple[str, ...]] = ()
    """Every metric ``update`` returns, in the order they appear as ``metrics.csv`` columns."""
    undefined_metrics: ClassVar[tuple[str, ...]] = ()
    """Metrics that are NaN when an update cannot measure them (explained variance of constant returns, the
    mean return of no finished episode); any other non-finite metric, or an infinite one of these, stops the
    run as diverged."""

    def __init__(
        self,
        observation_space: gym.Space,
        action_space: gym.Space,
        config: Any,
        demos: Demonstrations | None = None,
        total_steps: int = 1,
        seed: int = 0,
    ) -> None:
        self.observation_space = observation_space
        self.action_space = action_space
        self.config = config
        self.demos = demos
        self.total_steps = int(total_steps)
        self.seed = seed

    @property
    def rollout_steps(self) -> int:
        """Online: steps per env between updates. Offline: gradient steps per ``update`` call (the
        budget then counts gradient steps)."""
        return int(self.config.rollout_steps)

    # ------------------------------------------------------------------ what the loop calls
    def act(self, obs: np.ndarray, deterministic: bool = False) -> PolicyStep:
        """Actions for a batch of raw observations, with log-probs, values and per-step extras."""
        raise NotImplementedError

    def value(self, obs: np.ndarray) -> np.ndarray:
        """``V(s)`` for a batch of raw observations."""
        raise NotImplementedError

    def update(self, rollout: Rollout | None) -> dict[str, float]:
        """Learn from one rollout (``None`` for offline learners); return the declared metrics."""
        raise NotImplementedError

    def update_obs_normalizer(self, obs: np.ndarray) -> None:
        """Fold a rollout's raw observations into the normalization statistics (saved with the model)."""

    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue training exactly (nets, optimizers, RNGs, buffers), as plain
        data: tensors, numpy arrays, numbers, strings, None, lists, tuples and dicts (checkpoints hold
        nothing else and are loaded without unpickling objects)."""
        raise NotImplementedError

    def load_state_dict(self, state: dict[str, Any]) -> None:
        raise NotImplementedError

    def export_policy(self) -> dict[str, Any]:
        """The acting part only (weights, normalization statistics, the config they need): what
        ``load_policy`` rebuilds. Tensors, numbers, strings, lists and dicts only (policy files are
        loaded without unpickling objects, so anyone's can be evaluated)."""
        raise NotImplementedError

    @classmethod
    def load_policy(cls, exported: dict[str, Any], observation_space: gym.Space,
                    action_space: gym.Space) -> ActingPolicy:
        """A deterministic-capable acting policy from what ``export_policy`` returned (no demos
        needed: an algorithm that learns from demos still acts with its policy alone)."""
        raise NotImplementedError
