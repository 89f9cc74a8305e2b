"""Environment adapters for hypo-bench. They import neither ``agents`` nor ``hypo_bench``.

``import domains`` registers the built-in tasks with Gymnasium under the ``hypo_bench``
namespace, so ``gymnasium.make("hypo_bench/Hopper-v0", reward="sparse")`` works.
"""

from __future__ import annotations

import importlib

from domains.base import Domain, DomainError, ReferenceScores, Task

__all__ = ["Domain", "DomainError", "ReferenceScores", "Task", "register_builtin"]

BUILTIN = ("domains.mujoco", "domains.football", "domains.uav", "domains.driving")


def register_builtin() -> list[str]:
    """Register every built-in domain whose dependencies are installed; return their names."""
    names = []
    for module_name in BUILTIN:
        try:
            module = importlib.import_module(module_name)
            module.DOMAIN.register()
        except Exception:  # noqa: BLE001 - e.g. an optional extra that is not installed;
            continue  # hypo_bench's registry reports why a domain is unavailable
        names.append(module.DOMAIN.name)
    return names


register_builtin()
