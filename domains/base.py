"""The domain contract: what every environment adapter provides.

A :class:`Domain` groups :class:`Task` objects. A task builds a plain ``gymnasium.Env`` in one of
two reward settings:

* ``reward="sparse"``: what learners train on;
* ``reward="dense"``: what the expert trains on and what evaluation scores.

Every step's ``info`` carries ``sparse_reward`` and ``dense_reward`` (whichever setting was
chosen), and the last step of an episode carries ``is_success``.

Optionally, the unwrapped env has the two methods :data:`SIM_STATE_HOOKS` names: then a training
stopped and resumed from its checkpoint continues the same episodes and gives the numbers of the
uninterrupted run; without them the harness reseeds the training envs at the resume.

This module imports nothing from ``agents`` or ``hypo_bench``: an adapter knows only its simulator.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import MISSING, dataclass, field, fields, is_dataclass
from typing import Any

import gymnasium as gym
import numpy as np

REWARD_SETTINGS = ("sparse", "dense")
GYM_NAMESPACE = "hypo_bench"


class DomainError(ValueError):
    """Bad input to a domain: unknown task, bad reward setting, out-of-range config."""


SIM_STATE_HOOKS = ("get_sim_state", "set_sim_state")
"""``get_sim_state() -> state`` (everything the next steps and resets depend on, the reset RNG included,
as plain data: dicts, lists, tuples, strings, numbers, None, numpy arrays; a checkpoint holds nothing
else) and ``set_sim_state(state)``, on the unwrapped env."""

VECTOR_SIM_STATE_HOOKS = ("get_sim_states", "set_sim_states")
"""The same for a task's own vector env (:attr:`Task.vector_entry_point`): a list with each env's state, in
its single env's ``get_sim_state`` format, so a checkpoint resumes on either."""

DATA_NEUTRAL = "hypo_bench.data_neutral"
"""Field-metadata key of an environment setting that does not change what the shipped data measures."""


RANGE = "hypo_bench.range"
"""Field-metadata key of a setting's allowed values, the same key and format as ``agents.base.RANGE`` (the two
packages may not import each other): a dict of plain values, every key optional: ``low``/``high`` (bounds,
inclusive unless ``low_open``/``high_open`` is True), ``choices`` (a tuple of the only values allowed),
``items`` (the same format for every item of a tuple setting). The harness checks every layer against it."""


def setting(default: Any = MISSING, *, low: float | None = None, high: float | None = None, low_open: bool = False,
            high_open: bool = False, choices: tuple[Any, ...] | None = None, items: dict[str, Any] | None = None,
            default_factory: Any = MISSING, data_neutral: bool = False) -> Any:
    """A dataclass field with its allowed values under :data:`RANGE` (``data_neutral``: also a
    :func:`sparse_setting`)."""
    spec = {key: value for key, value in (("low", low), ("high", high), ("choices", choices), ("items", items))
            if value is not None}
    spec.update({key: True for key, value in (("low_open", low_open), ("high_open", high_open)) if value})
    metadata: dict[str, Any] = {RANGE: spec}
    if data_neutral:
        metadata[DATA_NEUTRAL] = True
    return field(default=default, default_factory=default_factory, metadata=metadata)


def sparse_setting(default: Any, **allowed: Any) -> Any:
    """A dataclass field for an environment setting that changes only the sparse reward (or what
    ``info`` reports), not the dense return: references and demos measure the dense return, so runs
    with any value of it share the task's shipped data. ``allowed``: its range, as :func:`setting` takes it."""
    return setting(default, data_neutral=True, **allowed)


PRESET_WHEN = ("learner", "expert")


@dataclass(frozen=True)
class Preset:
    """One default a run starts from, and why: a loop setting (``train.total_steps``), an algorithm
    setting (its field name), or a demo-pipeline setting (``demos.expert_seed``)."""

    key: str
    """The setting, named as on the command line (``train.X``, an algorithm field, ``demos.X``)."""
    value: Any
    """Its value."""
    reason: str
    """Why this value (one short line; measurements belong in the domain's docs page)."""
    task: str | None = None
    """Only on this task (None: every task of the domain)."""
    algo: str | None = None
    """Only for this algorithm (None: every algorithm whose config has the field)."""
    when: str | None = None
    """Only for the learners' core (``learner``) or the dense experts' recipe (``expert``); None: always."""

    def __post_init__(self) -> None:
        if self.when is not None and self.when not in PRESET_WHEN:
            raise DomainError(f"preset {self.key}: when must be one of {', '.join(PRESET_WHEN)}, not {self.when!r}")
        if not self.reason.strip():
            raise DomainError(f"preset {self.key}: give a reason")


@dataclass(frozen=True)
class ReferenceScores:
    """Dense-return references that map a return onto the 0 (random) .. 100 (expert) scale."""

    random: float
    """Mean dense return of a uniform-random policy."""
    expert: float
    """Mean dense return of the project's dense-reward expert."""

    def normalize(self, dense_return: float) -> float:
        """``100 * (R - random) / (expert - random)``; NaN if the gap is zero."""
        gap = self.expert - self.random
        if gap == 0 or not math.isfinite(gap):
            return float("nan")
        return 100.0 * (dense_return - self.random) / gap


@dataclass
class Task:
    """One benchmark task of a domain: an environment in two reward settings."""

    name: str
    """Short name inside the domain (``hopper``, ``breakthrough``, ``corridor``)."""
    env_name: str
    """Gymnasium name without namespace or version: registered as ``hypo_bench/<env_name>-v0``."""
    entry_point: str | Callable[..., gym.Env]
    """What builds the env: ``"module:callable"`` or a callable taking ``reward=`` and config."""
    description: str = ""
    """One line for ``--list``."""
    max_episode_steps: int | None = None
    """Time limit Gymnasium applies (truncation); None if the env truncates itself."""
    kwargs: Mapping[str, Any] = field(default_factory=dict)
    """Default config passed to the entry point (overridable in ``make``)."""
    references: ReferenceScores | None = None
    """Fallback reference scores; the harness prefers the ones shipped with its data."""
    config_class: type | None = None
    """The dataclass of the environment's settings (typed fields, one doc line each): ``--set env.X``
    values are parsed by its types and ``--show-config`` lists it. None: values pass through untyped."""
    config_factory: Callable[..., Any] | None = None
    """Optional: builds the settings from their values where a setting expands into others (football's
    ``dynamics`` fills its knobs), so that a run's saved config holds every value the env runs with;
    None: ``config_class(**values)``."""
    vector_entry_point: str | Callable[..., gym.vector.VectorEnv] | None = None
    """Optional: builds ``num_envs`` copies of the env as one vector env (``num_envs=``, ``reward=`` and the config),
    with same-step autoreset and equal step for step to Gymnasium's ``SyncVectorEnv`` of :meth:`make`
    (Gymnasium's ``vector_entry_point``: ``gymnasium.make_vec(id, n, vectorization_mode="vector_entry_point")``);
    it may take ``threads=`` (see :meth:`make_vector`)."""
    multi_agent: bool = False
    """True: ``entry_point`` builds a PettingZoo ``ParallelEnv`` (built with :meth:`make_parallel`, never
    registered with Gymnasium), whose agents share one observation and one action space, all end their episode
    on the same step, and whose ``info`` per agent carries ``sparse_reward``, ``dense_reward`` and ``could_act``
    (False on a step that moved the agent regardless of its action); ``state()`` is the global view."""

    @property
    def gym_id(self) -> str:
        """The id under which ``gymnasium.make`` finds this task."""
        return f"{GYM_NAMESPACE}/{self.env_name}-v0"

    def config(self, **overrides: Any) -> Any:
        """The environment settings a run uses: ``config_class`` with the task's defaults and ``overrides``
        (None without a ``config_class``)."""
        if self.config_class is None:
            return None
        names = {f.name for f in fields(self.config_class)}
        values = {k: v for k, v in {**self.kwargs, **overrides}.items() if k in names}
        return (self.config_factory or self.config_class)(**values)

    def data_variant(self, env_config: Mapping[str, Any] | None) -> dict[str, Any]:
        """The part of ``env_config`` that changes what the shipped data measures (it selects a data
        variant folder); settings made with :func:`sparse_setting` are left out, and so are settings
        given their task's own value (``--set env.backend=standin`` is the task itself)."""
        if not env_config:
            return {}
        neutral: set[str] = set()
        defaults: dict[str, Any] = {}
        if self.config_class is not None and is_dataclass(self.config_class):
            for f in fields(self.config_class):
                if f.metadata.get(DATA_NEUTRAL):
                    neutral.add(f.name)
                elif f.default is not MISSING:
                    defaults[f.name] = f.default
        defaults.update(self.kwargs)
        return {k: v for k, v in env_config.items()
                if k not in neutral and not (k in defaults and _same_setting(v, defaults[k]))}

    def register(self) -> None:
        """Register with Gymnasium (idempotent; a multi-agent task is not a Gymnasium env)."""
        if self.multi_agent or self.gym_id in gym.registry:
            return
        gym.register(
            id=self.gym_id,
            entry_point=self.entry_point,
            vector_entry_point=self.vector_entry_point,
            max_episode_steps=self.max_episode_steps,
            kwargs=dict(self.kwargs),
        )

    def make(self, reward: str = "sparse", **config: Any) -> gym.Env:
        """Build the environment. ``config`` overrides the task's defaults."""
        check_reward_setting(reward)
        if self.multi_agent:
            raise DomainError(f"{self.name} is a multi-agent task (a PettingZoo ParallelEnv): build it with "
                              "make_parallel")
        self.register()
        return gym.make(self.gym_id, reward=reward, **config)

    def make_vector(self, num_envs: int, reward: str = "sparse", native: bool = True, threads: int = 1,
                    **config: Any) -> gym.vector.VectorEnv:
        """``num_envs`` copies of the env as one vector env with same-step autoreset: the task's own
        (:attr:`vector_entry_point`) if it has one and ``native``, else Gymnasium's ``SyncVectorEnv`` of
        :meth:`make`. ``threads`` > 1 is passed to the task's own vector env (it takes ``threads=``: the threads
        it may step its envs on, the numbers the same with any count); the others step on one."""
        check_reward_setting(reward)
        if self.multi_agent:
            raise DomainError(f"{self.name} is a multi-agent task (a PettingZoo ParallelEnv): build it with "
                              "make_parallel")
        self.register()
        if native and self.vector_entry_point is not None:
            extra = {"threads": threads} if threads > 1 else {}
            return gym.make_vec(self.gym_id, num_envs, vectorization_mode="vector_entry_point", reward=reward,
                                **config, **extra)
        return gym.vector.SyncVectorEnv([lambda: self.make(reward=reward, **config) for _ in range(num_envs)],
                                        autoreset_mode=gym.vector.AutoresetMode.SAME_STEP)

    def make_parallel(self, reward: str = "sparse", **config: Any) -> Any:
        """Build a multi-agent task's PettingZoo ``ParallelEnv``. ``config`` overrides the task's defaults."""
        check_reward_setting(reward)
        if not self.multi_agent:
            raise DomainError(f"{self.name} is a single-agent task (a Gymnasium env): build it with make")
        entry = self.entry_point
        if isinstance(entry, str):
            module, _, name = entry.partition(":")
            entry = getattr(importlib.import_module(module), name)
        return entry(reward=reward, **{**self.kwargs, **config})


@dataclass
class Domain:
    """A family of tasks on one simulator."""

    name: str
    """Short name used on the command line (``mujoco``, ``football``, ``uav``)."""
    tasks: dict[str, Task]
    """Tasks by name."""
    default_task: str
    """The task used when none is named."""
    description: str = ""
    """One line for ``--list``."""
    presets: tuple[Preset, ...] = ()
    """What this domain's runs default to (budgets, evaluation, per-algorithm settings), for a domain
    shipped outside the harness; the built-in domains' presets are the harness's table."""
    simulator_packages: tuple[str, ...] = ()
    """Distributions whose versions change this domain's trajectories (checked against shipped data)."""

    def __post_init__(self) -> None:
        if self.default_task not in self.tasks:
            raise DomainError(f"domain {self.name!r}: default task {self.default_task!r} not in tasks")
        for preset in self.presets:
            if preset.task is not None and preset.task not in self.tasks:
                raise DomainError(f"domain {self.name!r}: preset {preset.key} names unknown task {preset.task!r}")

    def task(self, name: str | None = None) -> Task:
        """The named task (the default if ``name`` is None)."""
        name = self.default_task if name is None else name
        if name not in self.tasks:
            valid = ", ".join(sorted(self.tasks))
            raise DomainError(f"unknown task {name!r} for domain {self.name!r} (valid: {valid})")
        return self.tasks[name]

    def make(self, task: str | None = None, reward: str = "sparse", **config: Any) -> gym.Env:
        """Build one task's environment."""
        return self.task(task).make(reward=reward, **config)

    def register(self) -> None:
        """Register every task with Gymnasium."""
        for task in self.tasks.values():
            task.register()


def _same_setting(value: Any, default: Any) -> bool:
    """Whether a given setting equals its default, a list read from JSON equal to a tuple default."""

    def plain(v: Any) -> Any:
        return tuple(plain(x) for x in v) if isinstance(v, (list, tuple)) else v

    try:
        return bool(plain(value) == plain(default))
    except (TypeError, ValueError):  # e.g. an array, whose == is not one truth value
        return False


def check_reward_setting(reward: str) -> None:
    """Raise :class:`DomainError` unless ``reward`` is ``sparse`` or ``dense``."""
    if reward not in REWARD_SETTINGS:
        raise DomainError(f"unknown reward setting {reward!r} (valid: {', '.join(REWARD_SETTINGS)})")


ACTION_CLIP_COUNT = "action_clip_count"
"""The ``info`` key (every step) counting this episode's steps whose Box action :func:`check_action` clipped."""


def shown(value: Any) -> str:
    """``repr(value)`` on one line, at most 80 characters (an error message names what was given)."""
    text = " ".join(repr(value).split())
    text = text if len(text) <= 80 else text[:77] + "..."
    return f"{text} ({type(value).__name__})"


def action_error(task: str, action: Any, space: gym.Space, reason: str) -> DomainError:
    """The one-line :class:`DomainError` for an action ``space`` cannot take: the task, what was given, the space."""
    return DomainError(f"{task}: action {shown(action)} {reason}; the action space is {space}")


def check_agent_names(task: str, live_agents: Sequence[str], actions: Any) -> None:
    """A parallel env's ``actions``: a mapping whose keys are live agents (else one :class:`DomainError`)."""
    if not live_agents:
        raise DomainError(f"{task}: step after the episode ended (no live agents); call reset first")
    if not isinstance(actions, Mapping):
        raise DomainError(f"{task}: actions {shown(actions)} are not a dict from agent names to actions")
    unknown = [a for a in actions if a not in live_agents]
    if unknown:
        raise DomainError(f"{task}: actions for {shown(unknown)}, not live agents (live: {', '.join(live_agents)})")


def _box_numbers(action: Any) -> np.ndarray | None:
    """``action`` as a float64 array if it holds only real numbers (no bools, strings or None), else None.
    A Python int beyond float range is no number here (float() would raise OverflowError)."""
    if isinstance(action, np.ndarray):
        array = action
    else:
        try:
            array = np.asarray(action)
        except (ValueError, TypeError, OverflowError):  # ragged nesting
            return None
    kind = array.dtype.kind
    if kind in "fiu":
        return array.astype(np.float64, copy=False)
    if kind != "O" or array.ndim == 0:
        return None
    # object dtype: Python ints past int64 (or a mix with other objects)
    values = []
    for v in array.ravel().tolist():
        if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating):
            return None
        try:
            values.append(float(v))
        except OverflowError:
            return None
    return np.asarray(values, dtype=np.float64).reshape(array.shape)


def check_action(task: str, space: gym.Space, action: Any) -> tuple[Any, bool]:
    """What an env steps with for ``action``, and whether it was clipped (the policy: docs/reliability.md).

    * Box: an array (or nested sequence) of real numbers of exactly the space's shape. NaN components
      become the middle of their bounds, the rest (infinities included) are clipped into the bounds, and
      the second value is True. A float array already inside the bounds is returned as it is (the same
      object: valid actions step exactly as without this check).
    * Discrete: what Gymnasium's ``Discrete.contains`` accepts (a Python int or a numpy integer, or a 0-d
      integer array, in ``[start, start + n)`` and castable to the space's dtype), except a Python bool;
      a float, even a whole one, is refused (as ``contains`` refuses it).
    * Anything else (wrong shape, a non-number, an int beyond float range, a Discrete action out of range)
      raises one :class:`DomainError` naming ``task``, the action and the space.

    Spaces of other types pass ``action`` through unchecked.
    """
    if isinstance(space, gym.spaces.Box):
        if type(action) is np.ndarray and action.shape == space.shape and action.dtype.kind == "f":
            if np.all(action >= space.low) and np.all(action <= space.high):  # False for any NaN
                return action, False
            numbers = action.astype(np.float64)
        else:
            numbers = _box_numbers(action)
            if numbers is None:
                raise action_error(task, action, space, "is not an array of real numbers")
            if numbers.shape != space.shape:
                raise action_error(task, action, space, f"has shape {numbers.shape}, not {space.shape}")
        low, high = space.low.astype(np.float64), space.high.astype(np.float64)
        if np.all(numbers >= low) and np.all(numbers <= high):
            return numbers, False
        nan = np.isnan(numbers)
        if nan.any():
            middle = np.where(np.isfinite(low) & np.isfinite(high), (low + high) / 2, np.clip(0.0, low, high))
            numbers = np.where(nan, middle, numbers)
        clipped = np.clip(numbers, low, high)
        if isinstance(action, np.ndarray) and action.dtype == space.dtype:
            clipped = clipped.astype(space.dtype)  # exact: the bounds are of this dtype
        return clipped, True
    if isinstance(space, gym.spaces.Discrete):
        if type(action) is int and space.start <= action < space.start + space.n:  # the common case, fast
            return action, False
        if isinstance(action, bool) or not space.contains(action):
            raise action_error(task, action, space, "is not an integer in range")
        return action, False
    return action, False


def check_action_batch(task: str, space: gym.Space, batch_space: gym.Space, actions: Any,
                       clip_counts: np.ndarray) -> np.ndarray:
    """A task's own vector env's ``actions``, one :func:`check_action` per row (as each env of Gymnasium's
    ``SyncVectorEnv`` checks its own), stacked; ``clip_counts[i]`` counts row ``i``'s clipped steps."""
    try:
        rows = list(actions)
    except TypeError:
        raise action_error(task, actions, batch_space, "is not a batch of actions") from None
    if len(rows) != len(clip_counts):
        raise action_error(task, actions, batch_space, f"holds {len(rows)} actions, not {len(clip_counts)}")
    checked = []
    for i, row in enumerate(rows):
        action, clipped = check_action(task, space, row)
        clip_counts[i] += clipped
        checked.append(action)
    return np.stack(checked)


def merged_info(values: Mapping[str, np.ndarray], mask: np.ndarray, dtypes: Mapping[str, Any]) -> dict[str, np.ndarray]:
    """Gymnasium's ``SyncVectorEnv`` merged ``info`` of the envs in ``mask``: each key's values there (zero
    elsewhere) in the single env's batched dtype (``dtypes``), and its ``_key`` mask."""
    out: dict[str, np.ndarray] = {}
    for key, value in values.items():
        out[key] = np.where(mask, value, 0).astype(dtypes[key])
        out[f"_{key}"] = mask.copy()
    return out
