"""numpy's BLAS kernels, pinned so that a seed gives the same numbers on every x86-64 CPU.

numpy's bundled OpenBLAS picks its kernels from the CPU when it loads: on a CPU with AVX-512 the
SkylakeX kernels, on one with AVX2 only the Haswell kernels. The two round differently, and a
policy's matrix products feed a chaotic simulator, so one seed gives other numbers on another CPU.
Haswell's are pinned because every x86-64 CPU with AVX2 and FMA runs them (SkylakeX's need AVX-512).
The measurements, and which shipped data was made with which kernels: docs/reproducibility.md
(``tests/test_kernels.py`` replays each).

OpenBLAS reads ``OPENBLAS_CORETYPE`` once, when numpy is first imported: :func:`pin_openblas_core`
runs on ``import hypo_bench`` before anything imports numpy (a process that imported numpy
first keeps the CPU's choice, and :func:`openblas_core` records which one ran). A value the user
set is kept. This module imports nothing that loads numpy.
"""

from __future__ import annotations

import ctypes
import functools
import glob
import os
import platform
from collections.abc import MutableMapping
from pathlib import Path

PINNED_CORE = "Haswell"
"""The kernels every x86-64 CPU with AVX2 and FMA can run (Intel since 2013, AMD since 2015)."""
NEEDED_FLAGS = {"Haswell": frozenset({"avx2", "fma"}), "SkylakeX": frozenset({"avx2", "fma", "avx512f"})}
"""The CPU flags each x86-64 kernel set needs (the two the project's numbers were made with)."""
UNKNOWN = "unknown"


def cpu_flags(cpuinfo: Path = Path("/proc/cpuinfo")) -> frozenset[str]:
    """The CPU's feature flags from ``/proc/cpuinfo`` (empty where there is none, as off Linux)."""
    try:
        text = cpuinfo.read_text()
    except OSError:
        return frozenset()
    for line in text.splitlines():
        if line.startswith("flags"):
            return frozenset(line.partition(":")[2].split())
    return frozenset()


def cpu_model(cpuinfo: Path = Path("/proc/cpuinfo")) -> str:
    """The CPU's model name (``platform.processor()`` where ``/proc/cpuinfo`` has none)."""
    try:
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                return line.partition(":")[2].strip()
    except OSError:
        pass
    return platform.processor() or UNKNOWN


def can_run(core: str, machine: str | None = None, flags: frozenset[str] | None = None) -> bool:
    """Whether this CPU (or the given ``machine`` and ``flags``) can run OpenBLAS's ``core`` kernels."""
    if (machine or platform.machine()).lower() not in ("x86_64", "amd64"):
        return False
    return NEEDED_FLAGS[core] <= (cpu_flags() if flags is None else flags)


def pin_openblas_core(environ: MutableMapping[str, str] = os.environ, machine: str | None = None,
                      flags: frozenset[str] | None = None) -> str | None:
    """Set ``OPENBLAS_CORETYPE`` to :data:`PINNED_CORE` on an x86-64 CPU that can run it.

    Returns the core type in force (the user's own value if one was set), or None where nothing
    is pinned (another architecture, or a CPU without AVX2 and FMA).
    """
    if environ.get("OPENBLAS_CORETYPE"):
        return environ["OPENBLAS_CORETYPE"]
    if not can_run(PINNED_CORE, machine, flags):
        return None
    environ["OPENBLAS_CORETYPE"] = PINNED_CORE
    return PINNED_CORE


@functools.cache
def openblas_core() -> str:
    """The kernels numpy's OpenBLAS runs in this process (it loads numpy), or ``"unknown"``.

    Cached: OpenBLAS chooses once, when it loads.
    """
    import numpy

    pattern = os.path.join(os.path.dirname(os.path.dirname(numpy.__file__)), "numpy.libs", "*openblas*")
    for path in glob.glob(pattern):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for symbol in ("scipy_openblas_get_corename64_", "scipy_openblas_get_corename", "openblas_get_corename"):
            function = getattr(lib, symbol, None)
            if function is not None:
                function.restype = ctypes.c_char_p
                return function().decode()
    return UNKNOWN
