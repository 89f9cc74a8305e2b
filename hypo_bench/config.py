"""Config dataclasses from the command line: ``--set key=value`` overrides and field docs.

Keys are an algorithm config's field names (``learning_rate=1e-4``), the loop's with a
``train.`` prefix (``train.eval_episodes=10``) and the environment's with ``env.``
(``env.backend=kinematic``; environment values are parsed as Python literals when they can be).
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import textwrap
import types
import typing
from typing import Any

from hypo_bench.registry import HarnessError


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


def parse_value(text: str, annotation: Any) -> Any:
    """Parse ``text`` as a value of the type ``annotation``."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        if text.strip().lower() in ("none", "null") and type(None) in args:
            return None
        errors = []
        for arg in args:
            if arg is type(None):
                continue
            try:
                return parse_value(text, arg)
            except ValueError as exc:
                errors.append(str(exc))
        raise ValueError("; ".join(errors))
    if annotation is bool:
        return _parse_bool(text)
    if annotation is int:
        value = float(text)
        if not value.is_integer():
            raise ValueError(f"not an integer: {text!r}")
        return int(value)
    if annotation is float:
        return float(text)
    if annotation is str:
        return text
    if origin is tuple:
        parts = [p for p in text.replace("(", "").replace(")", "").split(",") if p.strip()]
        inner = args[0] if args else str
        return tuple(parse_value(p.strip(), inner) for p in parts)
    if origin is dict or annotation is dict:
        value = ast.literal_eval(text)
        if not isinstance(value, dict):
            raise ValueError(f"not a dict: {text!r}")
        return value
    return literal(text)


def literal(text: str) -> Any:
    """A Python literal if ``text`` is one, else the string itself."""
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        low = text.lower()
        if low in ("true", "false"):
            return low == "true"
        return text


def apply_overrides(config: Any, overrides: dict[str, str], what: str) -> Any:
    """A copy of the dataclass ``config`` with ``overrides`` (text values) applied."""
    if not overrides:
        return config
    hints = typing.get_type_hints(type(config))
    names = {f.name for f in dataclasses.fields(config)}
    changes = {}
    for key, text in overrides.items():
        if key not in names:
            raise HarnessError(f"unknown {what} setting {key!r} (valid: {', '.join(sorted(names))})")
        try:
            changes[key] = parse_value(text, hints[key])
        except (ValueError, SyntaxError) as exc:
            raise HarnessError(f"bad value for {what} setting {key!r}: {exc}") from exc
    return dataclasses.replace(config, **changes)


def split_overrides(pairs: list[str]) -> tuple[dict[str, str], dict[str, str], dict[str, Any]]:
    """``key=value`` strings -> (algorithm, train, env) override dicts."""
    algo, train, env = {}, {}, {}
    for pair in pairs:
        if "=" not in pair:
            raise HarnessError(f"--set expects key=value, got {pair!r}")
        key, value = pair.split("=", 1)
        key = key.strip().replace("-", "_")
        if key.startswith("train."):
            train[key[len("train.") :]] = value
        elif key.startswith("env."):
            env[key[len("env.") :]] = literal(value)
        else:
            algo[key.removeprefix("algo.")] = value
    return algo, train, env


def describe(config: Any) -> str:
    """A table of a config dataclass (or instance: its resolved values): name, value, doc line."""
    cls = config if isinstance(config, type) else type(config)
    docs = field_docs(cls)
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
        lines.append(f"  {f.name:<24} {default!s:<14} {docs.get(f.name, '')}")
    return "\n".join(lines)
