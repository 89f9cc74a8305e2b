"""What a number was made with: library versions, the project's commit, and mismatch checks.

Every run's ``config.json``, every shipped dataset's metadata and every ``references.json``
records :func:`versions`. Shipped data is tied to the simulator that made it: the same policy
walks other trajectories under another MuJoCo build, so a run whose installed simulator differs
from the one its demos or references were made with says so (:func:`mismatches`).
"""

from __future__ import annotations

import platform
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Any

from hypo_bench.kernels import cpu_model, openblas_core

# Distributions whose versions shape the numbers (simulators, the learning stack, the data format).
RECORDED_PACKAGES = (
    "torch", "numpy", "gymnasium", "mujoco", "jsbsim", "pymavlink", "numba", "pettingzoo",
    "highway-env", "minari", "gfootball",
)
# The ones that change trajectories: a mismatch on these is reported at run time.
SIMULATOR_PACKAGES = ("mujoco", "gymnasium", "jsbsim", "pymavlink", "numba", "pettingzoo", "highway-env")
PROJECT_ROOT = Path(__file__).resolve().parent.parent
NOT_INSTALLED = "not installed"


def package_version(name: str) -> str:
    """The installed version of distribution ``name``, or ``"not installed"``."""
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return NOT_INSTALLED


def project_commit(root: Path = PROJECT_ROOT) -> dict[str, Any]:
    """The project's git commit and whether the tree had uncommitted changes (None outside git)."""

    def git(*args: str) -> str | None:
        try:
            proc = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10)
        except (OSError, subprocess.SubprocessError):
            return None
        return proc.stdout.strip() if proc.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    if commit is None:
        return {"commit": None, "dirty": None}
    # Untracked files count: a new module changes what runs as much as an edited one.
    status = git("status", "--porcelain", "--", "hypo_bench", "domains", "agents", "pyproject.toml")
    return {"commit": commit, "dirty": bool(status) if status is not None else None}


def versions() -> dict[str, Any]:
    """Python, the machine and CPU, numpy's BLAS kernels, every package in :data:`RECORDED_PACKAGES`, the commit."""
    record: dict[str, Any] = {"python": platform.python_version(), "machine": platform.machine(),
                              "cpu": cpu_model(), "openblas_core": openblas_core()}
    record.update({name: package_version(name) for name in RECORDED_PACKAGES})
    record["hypo_bench"] = package_version("hypo-bench")
    record.update({f"project_{k}": v for k, v in project_commit().items()})
    return record


def simulators(declared: tuple[str, ...]) -> tuple[str, ...]:
    """The packages to check for a domain: the ones it declares, or every simulator if it declares none."""
    return tuple(declared) or SIMULATOR_PACKAGES


def mismatches(recorded: dict[str, Any] | None, installed: dict[str, Any] | None = None,
               packages: tuple[str, ...] = SIMULATOR_PACKAGES) -> dict[str, tuple[str, str]]:
    """``{package: (recorded, installed)}`` for the simulators whose versions differ.

    Only packages the record names are compared: data made without a simulator (football has no
    MuJoCo) is not tied to it. A record without versions (data older than this check) is one
    mismatch of its own, ``"versions"``, since nothing says what made it.
    """
    installed = installed if installed is not None else versions()
    if not recorded:
        return {"versions": ("not recorded", "")}
    out = {}
    for name in packages:
        made_with = recorded.get(name)
        if made_with is None or made_with == NOT_INSTALLED:
            continue
        if installed.get(name) != made_with:
            out[name] = (str(made_with), str(installed.get(name, NOT_INSTALLED)))
    return out


def mismatch_line(what: str, found: dict[str, tuple[str, str]]) -> str:
    """One line saying which simulator versions differ from the ones ``what`` was made with."""
    if "versions" in found:
        return f"{what} records no library versions: its numbers may not reproduce here"
    parts = ", ".join(f"{name} {made} (installed {now})" for name, (made, now) in sorted(found.items()))
    return f"{what} was made with {parts}: scores against it may differ"
