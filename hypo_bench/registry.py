"""Finds domains and algorithms through entry points, the way a third party registers theirs.

``[project.entry-points."hypo_bench.domains"]`` maps a name to a ``Domain`` (or a callable
returning one); ``[project.entry-points."hypo_bench.algorithms"]`` maps a name to an
``agents.base.Algorithm`` subclass. Built-ins are registered in this project's pyproject.toml.
"""

from __future__ import annotations

import functools
import hashlib
import json
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path
from typing import Any

from agents.base import Algorithm
from domains.base import Domain, ReferenceScores, Task

DOMAIN_GROUP = "hypo_bench.domains"
ALGORITHM_GROUP = "hypo_bench.algorithms"
DATA_DIR = Path(__file__).parent / "data"


class HarnessError(ValueError):
    """Bad input to the harness; the CLI prints it as one line and exits with code 2."""


PROJECT = "hypo-bench"
"""The distribution of the built-in domains and algorithms."""


@dataclass
class Registry:
    domains: dict[str, Domain]
    algorithms: dict[str, type[Algorithm]]
    unavailable: dict[str, str]
    """Entry points that failed to load (a missing optional extra, a broken plugin): name -> reason."""
    origins: dict[str, str] = field(default_factory=dict)
    """``"domain NAME"`` / ``"algorithm NAME"`` -> the distribution that registered it."""


def _load_group(group: str) -> tuple[dict[str, Any], dict[str, str], dict[str, str]]:
    loaded, failed, origins = {}, {}, {}
    for entry in metadata.entry_points(group=group):
        origins[entry.name] = entry.dist.name if entry.dist is not None else "?"
        try:
            loaded[entry.name] = entry.load()
        except Exception as exc:  # an adapter with a missing extra, or a broken plugin, must not break the rest
            failed[entry.name] = f"{type(exc).__name__}: {exc}"
    return loaded, failed, origins


@functools.lru_cache(maxsize=1)
def registry() -> Registry:
    """Load every registered domain and algorithm (cached)."""
    raw_domains, failed_domains, domain_origins = _load_group(DOMAIN_GROUP)
    raw_algos, failed_algos, algo_origins = _load_group(ALGORITHM_GROUP)
    if not raw_domains and not failed_domains:
        raise HarnessError("no domains are registered: install the project (pip install -e .)")
    domains: dict[str, Domain] = {}
    gym_ids: dict[str, str] = {}
    for name, value in raw_domains.items():
        try:
            domain = value() if callable(value) and not isinstance(value, Domain) else value
        except Exception as exc:
            failed_domains[name] = f"its entry point raised {type(exc).__name__}: {exc}"
            continue
        if not isinstance(domain, Domain):
            failed_domains[name] = f"entry point gave {type(domain).__name__}, not a Domain"
            continue
        ids = [task.gym_id for task in domain.tasks.values()]
        clash = sorted({i for i in ids if ids.count(i) > 1} | {i for i in ids if i in gym_ids})
        if clash:
            failed_domains[name] = f"Gymnasium id {clash[0]} is used twice (task env_name must be unique)"
            continue
        try:
            domain.register()
        except Exception as exc:
            failed_domains[name] = f"registering its tasks raised {type(exc).__name__}: {exc}"
            continue
        gym_ids.update({i: name for i in ids})
        domains[domain.name] = domain
    algorithms: dict[str, type[Algorithm]] = {}
    for name, value in raw_algos.items():
        if isinstance(value, type) and issubclass(value, Algorithm):
            algorithms[name] = value
        else:
            failed_algos[name] = "entry point is not an agents.base.Algorithm subclass"
    unavailable = {f"domain {k}": v for k, v in failed_domains.items()}
    unavailable.update({f"algorithm {k}": v for k, v in failed_algos.items()})
    origins = {f"domain {k}": v for k, v in domain_origins.items()}
    origins.update({f"algorithm {k}": v for k, v in algo_origins.items()})
    return Registry(domains, algorithms, unavailable, origins)


def advice(kind: str, name: str) -> str:
    """What to do about an entry point that failed: a built-in's missing extra, or a broken plugin."""
    origin = registry().origins.get(f"{kind} {name}")
    if origin == PROJECT:
        return f"; install its extra: pip install -e \".[{name}]\""
    return f"; the package {origin!r} that registers it is broken: fix or uninstall it"


def _lookup(kind: str, name: str, table: dict[str, Any]) -> Any:
    """``table[name]``, or one HarnessError that says why not and what is valid."""
    if name not in table:
        reason = registry().unavailable.get(f"{kind} {name}")
        if reason:
            raise HarnessError(f"{kind} {name!r} could not be loaded ({reason}){advice(kind, name)}")
        raise HarnessError(f"unknown {kind} {name!r} (valid: {', '.join(sorted(table))})")
    return table[name]


def get_domain(name: str) -> Domain:
    return _lookup("domain", name, registry().domains)


def get_task(domain: Domain, name: str | None) -> Task:
    if name is not None and name not in domain.tasks:
        raise HarnessError(
            f"unknown task {name!r} for domain {domain.name!r} (valid: {', '.join(sorted(domain.tasks))})"
        )
    return domain.task(name)


def get_algorithm(name: str) -> type[Algorithm]:
    return _lookup("algorithm", name, registry().algorithms)


VARIANT_NAME_MAX = 120
"""Characters of a variant folder's name at most (a file system takes 255 bytes a name; paths go under it)."""


def variant_name(env_config: dict[str, Any] | None) -> str | None:
    """A folder name for a data-changing environment config (``backend=kinematic``), or None. A config too
    long to name in full keeps the settings that fit and ends in a digest of all of them (``...,+3f2a...``)."""
    if not env_config:
        return None
    items = [f"{k}={env_config[k]}" for k in sorted(env_config)]
    name = ",".join(items)
    if len(name.encode()) <= VARIANT_NAME_MAX:
        return name
    digest = "+" + hashlib.sha256(name.encode()).hexdigest()[:16]
    kept: list[str] = []
    for item in items:
        if len(",".join([*kept, item, digest]).encode()) > VARIANT_NAME_MAX:
            break
        kept.append(item)
    return ",".join([*kept, digest])


def task_data_dir(domain: str, task: Task, env_config: dict[str, Any] | None = None,
                  root: Path | None = None) -> Path:
    """Where the shipped expert, partial expert, references and demos of a task live.

    Data for an environment config that changes what the data measures (e.g. the UAV's kinematic
    backend) lives in a sub-folder named after it: ``data/uav/corridor/backend=kinematic/``. Settings
    of the sparse reward only (``Task.data_variant``) share the task's data.
    """
    base = (DATA_DIR if root is None else root) / domain / task.name
    variant = variant_name(task.data_variant(env_config))
    return base / variant if variant else base


def reference_info(domain: str, task: Task, env_config: dict[str, Any] | None = None) -> dict[str, Any]:
    """The task's shipped ``references.json`` (random, expert, demo scores), or {}."""
    path = task_data_dir(domain, task, env_config) / "references.json"
    if path.is_file():
        try:
            return json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise HarnessError(f"corrupt reference file {path}: {exc}") from exc
    return {}


def references(domain: str, task: Task, env_config: dict[str, Any] | None = None) -> ReferenceScores | None:
    """Random and expert references: shipped data first, then the task's own fallback."""
    info = reference_info(domain, task, env_config)
    if "random" in info and "expert" in info:
        return ReferenceScores(random=float(info["random"]), expert=float(info["expert"]))
    return task.references
