"""Config dataclasses from the command line: ``--set key=value`` overrides and field docs.

Keys are an algorithm config's field names (``learning_rate=1e-4``), the loop's with a
``train.`` prefix (``train.eval_episodes=10``) and the environment's with ``env.``
(``env.backend=kinematic``), each parsed by the type its dataclass declares (the environment's:
the task's ``config_class``). Every layer of settings goes through :func:`apply_layer`.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import textwrap
import types
import typing
from collections.abc import Mapping
from typing import Any

import numpy as np

from agents.base import setting
from domains.base import REWARD_SETTINGS
from hypo_bench.ranges import RANGE, check_setting
from hypo_bench.registry import HarnessError
from hypo_bench.seeding import SEED_MAX

NEUTRAL = "hypo_bench.neutral"
"""Field-metadata key of a loop setting that does not make a run another configuration: how it is shown,
logged or kept, and its seed (the seeds of one configuration are compared together)."""


def neutral_setting(default: Any, **allowed: Any) -> Any:
    """A dataclass field for a loop setting that does not make a run another configuration (``allowed``: its
    range, as ``agents.base.setting`` takes it)."""
    ranged = setting(default, **allowed)
    return dataclasses.field(default=default, metadata={NEUTRAL: True, RANGE: ranged.metadata[RANGE]})


def neutral_fields(cls: type) -> set[str]:
    """The fields of a config dataclass marked with :func:`neutral_setting`."""
    return {f.name for f in dataclasses.fields(cls) if f.metadata.get(NEUTRAL)}


RECIPES = ("auto", "learner", "expert")
VECTOR_ENVS = ("native", "sync")
MAX_ENVS = 1024
"""Most environments one run steps side by side (and evaluates on): they are built in one process."""
MAX_STEPS = 10**12
"""Largest budget a run takes (far beyond any preset; a typo's extra zeros are refused)."""


@dataclasses.dataclass
class TrainConfig:
    """Settings of the loop itself (the algorithm's live in its own config)."""

    total_steps: int = setting(1_000_000, low=1, high=MAX_STEPS)
    """Env steps to train for, summed over the vector envs (offline algorithms: gradient steps)."""
    num_envs: int = setting(8, low=1, high=MAX_ENVS)
    """Environments stepped side by side (one vector env, same-step autoreset)."""
    vector_env: str = neutral_setting("native", choices=VECTOR_ENVS)
    """native: the task's own vector env where it has one (equal step for step to sync); sync: SyncVectorEnv."""
    env_threads: int = neutral_setting(1, low=1, high=64)
    """Threads a task's own vector env steps its envs on (the MuJoCo tasks); the numbers are the same with any."""
    seed: int = neutral_setting(0, low=0, high=SEED_MAX)
    """The run seed: every random stream derives from it (hypo_bench.seeding)."""
    reward: str = setting("sparse", choices=REWARD_SETTINGS)
    """Reward the learner trains on: sparse (learners) or dense (the expert)."""
    recipe: str = setting("auto", choices=RECIPES)
    """On-policy settings: learner (the core sparse learners share), expert (the algorithm's own), auto (by reward)."""
    eval_every: int = setting(0, low=0)
    """Env steps between evaluations (0: budget / 50, at least one rollout)."""
    eval_episodes: int = setting(5, low=1, high=MAX_ENVS)
    """Deterministic dense-reward episodes per evaluation."""
    eval_every_early: int = setting(0, low=0)
    """Env steps between evaluations before ``eval_early_until`` (0: same as eval_every)."""
    eval_early_until: int = setting(0, low=0)
    """Until this step, evaluate every ``eval_every_early`` steps (learning curves jump early)."""
    snapshot_policies: bool = neutral_setting(False)
    """Keep a checkpoint of every evaluation under checkpoints/ (the demo pipeline uses them)."""
    torch_threads: int = neutral_setting(1, low=0, high=MAX_ENVS)
    """Torch intra-op threads (small MLPs are fastest on one)."""
    progress: bool = neutral_setting(True)
    """Show a progress bar with steps/s and the latest normalized score."""
    tensorboard: bool = neutral_setting(True)
    """Write TensorBoard event files into the run folder."""
    render_final: bool = neutral_setting(False)
    """Render one episode of the final policy into the run folder (if the domain can)."""
    env_config: dict[str, Any] = dataclasses.field(default_factory=dict)
    """Config passed to the task's environment (both training and evaluation)."""



def uses_learner_core(train: TrainConfig) -> bool:
    """Whether an online learner trains with the shared learner core (``hypo_bench.presets.LEARNER_CORE``
    with the domain's overrides): always for ``recipe=learner``, never for ``expert``, and for ``auto`` on
    the sparse reward only (``--reward dense`` alone trains the dense experts' recipe)."""
    return train.recipe == "learner" or (train.recipe == "auto" and train.reward == "sparse")


def trains_expert_recipe(train: TrainConfig) -> bool:
    """Whether the run trains the dense experts' recipe (their budget): the dense reward without the core."""
    return train.reward == "dense" and not uses_learner_core(train)


def check_train(train: TrainConfig) -> None:
    """The loop settings a run cannot start with, as one error."""
    if train.total_steps <= 0:
        raise HarnessError(f"the budget must be a positive whole number of steps, got {train.total_steps}")
    if train.num_envs <= 0:
        raise HarnessError(f"train.num_envs must be positive, got {train.num_envs}")
    if train.eval_episodes <= 0:
        raise HarnessError(f"train.eval_episodes must be positive, got {train.eval_episodes}")
    if train.recipe not in RECIPES:
        raise HarnessError(f"unknown train.recipe {train.recipe!r} (valid: {', '.join(RECIPES)})")


def config_dict(obj: Any) -> Any:
    """A dataclass config as JSON-ready data."""
    return jsonable(dataclasses.asdict(obj))


def jsonable(obj: Any) -> Any:
    """``obj`` as JSON-ready data: tuples as lists, numpy scalars as Python's, non-finite floats as None."""
    if isinstance(obj, dict):
        return {k: jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    if isinstance(obj, np.generic):
        return jsonable(obj.item())
    return obj


def field_docs(cls: type) -> dict[str, str]:
    """The doc line under each field of a dataclass (read from its source)."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        except (OSError, TypeError, SyntaxError):
            continue
        body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
        for node, following in zip(body, body[1:] + [None], strict=True):
            if (
                isinstance(node, ast.AnnAssign)
                and isinstance(node.target, ast.Name)
                and isinstance(following, ast.Expr)
                and isinstance(following.value, ast.Constant)
                and isinstance(following.value.value, str)
            ):
                docs[node.target.id] = following.value.value.strip().splitlines()[0]
    return docs


def _parse_bool(text: str) -> bool:
    low = text.strip().lower()
    if low in ("1", "true", "yes", "on"):
        return True
    if low in ("0", "false", "no", "off"):
        return False
    raise ValueError(f"not a boolean: {text!r}")


def _type_name(annotation: Any) -> str:
    return getattr(annotation, "__name__", None) or str(annotation).replace("typing.", "")


def _first_member(convert, value: Any, union: Any) -> Any:
    """``convert(value, member)`` for the first member of a union type (not None) that accepts it."""
    errors = []
    for member in typing.get_args(union):
        if member is type(None):
            continue
        try:
            return convert(value, member)
        except ValueError as exc:
            errors.append(str(exc))
    raise ValueError("; ".join(errors) or f"{value!r} is not {_type_name(union)}")


def parse_value(text: str, annotation: Any) -> Any:
    """Parse command-line ``text`` as a value of the type ``annotation``."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        if text.strip().lower() in ("none", "null") and type(None) in args:
            return None
        return _first_member(parse_value, text, annotation)
    if annotation is bool:
        return _parse_bool(text)
    if annotation is int:
        try:
            value = float(text)
        except ValueError:
            raise ValueError(f"not an integer: {text!r}") from None
        if not value.is_integer():
            raise ValueError(f"not an integer: {text!r}")
        return int(value)
    if annotation is float:
        try:
            return float(text)
        except ValueError:
            raise ValueError(f"not a number: {text!r}") from None
    if annotation is str:
        return text
    if origin is tuple:
        try:
            value = ast.literal_eval(text)
        except (ValueError, SyntaxError):
            value = [p.strip() for p in text.replace("(", "").replace(")", "").split(",") if p.strip()]
            inner = args[0] if args else str
            return tuple(parse_value(p, inner) if isinstance(p, str) else p for p in value)
        return coerce(value if isinstance(value, tuple | list) else (value,), annotation)
    if origin is dict or annotation is dict:
        try:
            value = ast.literal_eval(text)
        except (ValueError, SyntaxError):
            raise ValueError(f"not a dict: {text!r}") from None
        return coerce(value, annotation)
    if annotation is Any:
        return literal(text)
    return coerce(literal(text), annotation)


def coerce(value: Any, annotation: Any) -> Any:
    """``value`` (from JSON, a preset or a grid file) as the type ``annotation``: lists become tuples,
    whole floats ints; anything else of the wrong type raises ValueError."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if annotation is Any or annotation is object:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        return _first_member(coerce, value, annotation)
    if isinstance(value, str) and annotation is not str:
        return parse_value(value, annotation)
    if annotation is bool:
        if isinstance(value, bool | np.bool_):
            return bool(value)
        raise ValueError(f"{value!r} is not a boolean")
    if annotation is int:
        if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
            raise ValueError(f"{value!r} is not an integer")
        if not float(value).is_integer():
            raise ValueError(f"{value!r} is not an integer")
        return int(value)
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
            raise ValueError(f"{value!r} is not a number")
        return float(value)
    if annotation is str:
        if not isinstance(value, str):
            raise ValueError(f"{value!r} is not a string")
        return value
    if origin is tuple:
        if not isinstance(value, tuple | list):
            raise ValueError(f"{value!r} is not a sequence")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(coerce(v, args[0]) for v in value)
        if args:
            if len(args) != len(value):
                raise ValueError(f"{value!r} does not have {len(args)} items")
            return tuple(coerce(v, a) for v, a in zip(value, args, strict=True))
        return tuple(value)
    if origin is dict or annotation is dict:
        if not isinstance(value, dict):
            raise ValueError(f"{value!r} is not a dict")
        return dict(value)
    if isinstance(annotation, type) and not isinstance(value, annotation):
        raise ValueError(f"{value!r} is not {_type_name(annotation)}")
    return value


def literal(text: str) -> Any:
    """A Python literal if ``text`` is one, else the string itself."""
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        low = text.lower()
        if low in ("true", "false"):
            return low == "true"
        return text


def setting_changes(cls: type, values: Mapping[str, Any], layer: str) -> dict[str, Any]:
    """``values`` (text from the command line, or typed values) checked against the dataclass ``cls``
    and converted to its field types. An unknown key or a value of the wrong type raises one
    HarnessError that names the key, and the valid keys or the expected type."""
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    changes = {}
    for key, value in values.items():
        if key not in names:
            raise HarnessError(f"unknown {layer} setting {key!r} (valid: {', '.join(sorted(names))})")
        try:
            changes[key] = coerce(value, hints[key])
        except (ValueError, SyntaxError, TypeError, OverflowError) as exc:
            raise HarnessError(
                f"bad value for {layer} setting {key!r} (expected {_type_name(hints[key])}): {exc}"
            ) from exc
        flag = next((f for f in FLAGS if cls is TrainConfig and f.key == f"train.{key}"), None)
        check_setting(cls, key, changes[key], layer, f"{flag.flag}: {flag.help.split(' (')[0]}" if flag else "")
    return changes


def apply_layer(config: Any, values: Mapping[str, Any], layer: str) -> Any:
    """A copy of the dataclass ``config`` with one layer of settings applied (class defaults, then a
    domain preset, then a grid or command-line override, or a saved run's config on resume: every
    layer goes through here)."""
    if not values:
        return config
    return dataclasses.replace(config, **setting_changes(type(config), values, layer))


def from_dict(cls: type, data: Mapping[str, Any], what: str) -> Any:
    """Rebuild a config dataclass from its JSON form (``config.json``), typed as the class says."""
    return apply_layer(cls(), data, what)


def parse_pairs(pairs: list[str]) -> dict[str, str]:
    """``--set key=value`` strings -> ``{key: text}`` (keys with ``-`` read as ``_``)."""
    settings = {}
    for pair in pairs:
        if "=" not in pair:
            raise HarnessError(f"--set expects key=value, got {pair!r}")
        key, value = pair.split("=", 1)
        settings[key.strip().replace("-", "_")] = value
    return settings


def split_settings(settings: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """``{"train.X": .., "env.Y": .., "Z": ..}`` -> (algorithm, loop, environment) layers."""
    algo, train, env = {}, {}, {}
    for key, value in settings.items():
        name = key.strip().replace("-", "_")
        if name.startswith("train."):
            train[name[len("train."):]] = value
        elif name.startswith("env."):
            env[name[len("env."):]] = value
        else:
            algo[name.removeprefix("algo.")] = value
    return algo, train, env


def split_overrides(pairs: list[str]) -> tuple[dict[str, Any], dict[str, Any], dict[str, Any]]:
    """``key=value`` strings -> (algorithm, train, env) override dicts of text values."""
    return split_settings(parse_pairs(pairs))


def env_settings(task: Any, values: Mapping[str, Any], layer: str = "environment") -> dict[str, Any]:
    """Environment settings typed by the task's ``config_class`` (text values parsed, unknown keys
    rejected); without a config class, text values are read as Python literals."""
    if getattr(task, "config_class", None) is None:
        return {k: literal(v) if isinstance(v, str) else v for k, v in values.items()}
    return setting_changes(task.config_class, values, f"{layer} ({task.name})")


def describe(config: Any, origins: Mapping[str, str] | None = None) -> str:
    """A table of a config dataclass (or instance: its resolved values): name, value, doc line, and
    (with ``origins``) the layer each value that is not the class default came from."""
    cls = config if isinstance(config, type) else type(config)
    docs = field_docs(cls)
    origins = origins or {}
    lines = []
    for f in dataclasses.fields(cls):
        if not isinstance(config, type):
            default = getattr(config, f.name)
        elif f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            default = "(required)"
        layer = f"  [{origins[f.name]}]" if f.name in origins else ""
        lines.append(f"  {f.name:<24} {default!s:<14} {docs.get(f.name, '')}{layer}")
    return "\n".join(lines)


@dataclasses.dataclass(frozen=True)
class Flag:
    """A command-line flag that stands for one setting (``--seed 3`` is ``--set train.seed=3``)."""

    key: str
    """The setting it sets."""
    flag: str
    """The flag."""
    help: str
    """Its help line."""
    constant: Any = None
    """For a flag without a value (``--no-progress``): the value it sets."""
    choices: tuple[str, ...] | None = None
    """The values it accepts, if only a few."""


FLAGS = (
    Flag("train.total_steps", "--steps", "env-step budget (default: the preset for this run)"),
    Flag("train.seed", "--seed", "the run seed (default 0)"),
    Flag("train.num_envs", "--num-envs", "parallel environments (default 8)"),
    Flag("train.reward", "--reward", "reward trained on (default: sparse; dense trains an expert)",
         choices=("sparse", "dense")),
    Flag("train.progress", "--no-progress", "no progress bar", constant=False),
    Flag("train.render_final", "--render", "save an animation of the final policy into the run folder",
         constant=True),
)
"""The one table of setting flags: the parser, the recorded command and the settings layer all read it."""


def flag_dest(flag: Flag) -> str:
    return flag.flag.lstrip("-").replace("-", "_")


def flag_settings(values: Mapping[str, Any], pairs: Mapping[str, Any]) -> dict[str, Any]:
    """``--set`` pairs plus the flags given (``values``: argparse's by :func:`flag_dest`), one layer;
    a flag and a ``--set`` of the same setting must agree."""
    settings = dict(pairs)
    for flag in FLAGS:
        given = values.get(flag_dest(flag))
        if given is None or given is False:
            continue
        value = flag.constant if flag.constant is not None else str(given)
        if flag.key in settings and str(settings[flag.key]).lower() != str(value).lower():
            raise HarnessError(f"{flag.flag} {given} and --set {flag.key}={settings[flag.key]} disagree "
                               f"(they are one setting)")
        settings[flag.key] = value
    return settings


def command_words(settings: Mapping[str, Any]) -> list[str]:
    """``settings`` as command-line words: a flag where one stands for the setting, else ``--set``."""
    by_key = {flag.key: flag for flag in FLAGS}
    words: list[str] = []
    for key, value in settings.items():
        flag = by_key.get(key)
        if flag is not None and flag.constant is None:
            words += [flag.flag, _text(value)]
        elif flag is not None and value == flag.constant:
            words.append(flag.flag)
        else:
            words += ["--set", f"{key}={_text(value)}"]
    return words


def _text(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    return value if isinstance(value, str) else repr(value)
