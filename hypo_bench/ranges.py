"""The allowed values of every setting, declared beside the setting and checked before a run starts.

A config dataclass declares each setting's range in its field's metadata under :data:`RANGE`
(``agents.base.setting`` and ``domains.base.setting`` write it; the two packages may not import each
other, so both write the same key in the same format): a dict of plain values, every key optional,

* ``low`` / ``high``: bounds, inclusive unless ``low_open`` / ``high_open`` is True;
* ``choices``: the only values allowed (a tuple);
* ``items``: the same format, for every item of a tuple setting (``hidden``'s widths: ``{"low": 1}``).

A subclass that re-declares a field to change its default keeps the range its base declared. Pairs of
settings are checked together through a config class's ``setting_constraints``
(``(("d_clip_low", "<", "d_clip_high"),)``). Numbers must be finite in every setting, nested ones included.
Every failure is one :class:`~hypo_bench.registry.HarnessError` line naming the setting, its value and what
is allowed.
"""

from __future__ import annotations

import dataclasses
import math
import operator
from collections.abc import Mapping
from typing import Any

import agents.base
import domains.base
from hypo_bench.registry import HarnessError

RANGE = "hypo_bench.range"
"""The field-metadata key of a setting's allowed values (the same as ``agents.base.RANGE`` and
``domains.base.RANGE``)."""
assert RANGE == agents.base.RANGE == domains.base.RANGE

_COMPARE = {"<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge}


def field_range(cls: type, name: str) -> dict[str, Any] | None:
    """The range declared for field ``name`` of the dataclass ``cls`` (or the nearest base that declares it)."""
    for klass in cls.__mro__:
        found = getattr(klass, "__dataclass_fields__", {}).get(name)
        if found is not None and RANGE in found.metadata:
            return dict(found.metadata[RANGE])
    return None


def allowed_text(spec: Mapping[str, Any]) -> str:
    """``spec`` in words: ``> 0``, ``in [0, 1)``, ``one of tanh, relu``, ``items >= 1``."""
    parts = []
    if "choices" in spec:
        parts.append("one of " + ", ".join(str(c) for c in spec["choices"]))
    low, high = spec.get("low"), spec.get("high")
    if low is not None and high is not None:
        parts.append(f"in {'(' if spec.get('low_open') else '['}{low}, {high}{')' if spec.get('high_open') else ']'}")
    elif low is not None:
        parts.append(f"{'>' if spec.get('low_open') else '>='} {low}")
    elif high is not None:
        parts.append(f"{'<' if spec.get('high_open') else '<='} {high}")
    if "items" in spec:
        parts.append("items " + allowed_text(spec["items"]))
    return " and ".join(parts) or "any value"


def _within(value: Any, spec: Mapping[str, Any]) -> bool:
    if "choices" in spec and value not in tuple(spec["choices"]):
        return False
    if isinstance(value, int | float) and not isinstance(value, bool):
        low, high = spec.get("low"), spec.get("high")
        if low is not None and (value <= low if spec.get("low_open") else value < low):
            return False
        if high is not None and (value >= high if spec.get("high_open") else value > high):
            return False
    if "items" in spec and isinstance(value, tuple | list):
        return all(_within(item, spec["items"]) for item in value)
    return True


def non_finite(value: Any) -> bool:
    """Whether ``value`` is, or holds (in a tuple, list or dict), a NaN or an infinity."""
    if isinstance(value, float):
        return not math.isfinite(value)
    if isinstance(value, tuple | list):
        return any(non_finite(v) for v in value)
    if isinstance(value, dict):
        return any(non_finite(v) for v in value.values())
    return False


def check_setting(cls: type, key: str, value: Any, layer: str, also: str = "") -> None:
    """Refuse a typed ``value`` of setting ``key`` of ``cls`` that is not finite or not in its declared range
    (``also``: what else names the setting, e.g. its flag)."""
    spec = field_range(cls, key) or {}
    name = f"{key!r}{f' ({also})' if also else ''}"
    if non_finite(value):
        raise HarnessError(f"bad value for {layer} setting {name}: {value!r} (allowed: finite numbers"
                           + (f", {allowed_text(spec)}" if spec else "") + ")")
    if value is None or not spec:
        return
    if not _within(value, spec):
        raise HarnessError(f"bad value for {layer} setting {name}: {value!r} (allowed: {allowed_text(spec)})")


def check_constraints(config: Any, layer: str) -> None:
    """Refuse a resolved config whose settings break one of its class's ``setting_constraints``."""
    for left, op, right in getattr(type(config), "setting_constraints", ()):
        a, b = getattr(config, left), getattr(config, right)
        if a is not None and b is not None and not _COMPARE[op](a, b):
            raise HarnessError(f"bad {layer} settings: {left}={a!r} and {right}={b!r} (allowed: {left} {op} {right})")


def declared_ranges(cls: type) -> dict[str, dict[str, Any] | None]:
    """Every field of ``cls`` with its declared range (None: no range, only the type and finiteness)."""
    return {f.name: field_range(cls, f.name) for f in dataclasses.fields(cls)}
