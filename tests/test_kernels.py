"""numpy's BLAS kernels are pinned, so a seed gives the same numbers on every x86-64 CPU
(hypo_bench/kernels.py): the pin's rule, that the harness's processes run it, that runs record it,
and that the shipped experts give their recorded returns to every digit on this machine."""

from __future__ import annotations

import os
import platform
import subprocess
import sys

import pytest
from conftest import ROOT

from hypo_bench import kernels
from hypo_bench.provenance import versions

AVX2 = frozenset({"sse2", "avx", "avx2", "fma"})


def test_the_pin_is_haswell_on_x86_with_avx2_and_keeps_a_users_choice():
    env: dict[str, str] = {}
    assert kernels.pin_openblas_core(env, machine="x86_64", flags=AVX2) == "Haswell"
    assert env == {"OPENBLAS_CORETYPE": "Haswell"}
    env = {"OPENBLAS_CORETYPE": "Zen"}
    assert kernels.pin_openblas_core(env, machine="x86_64", flags=AVX2) == "Zen"
    assert env == {"OPENBLAS_CORETYPE": "Zen"}
    for machine, flags in (("aarch64", AVX2), ("x86_64", frozenset({"sse2", "avx"})), ("x86_64", frozenset())):
        env = {}
        assert kernels.pin_openblas_core(env, machine=machine, flags=flags) is None
        assert env == {}
    assert kernels.can_run("SkylakeX", machine="x86_64", flags=AVX2 | {"avx512f"})
    assert not kernels.can_run("SkylakeX", machine="x86_64", flags=AVX2)


def test_the_cpu_flags_and_model_are_read_from_cpuinfo(tmp_path):
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nmodel name\t: Some CPU 9000\nflags\t\t: fpu sse2 avx2 fma\n\n")
    assert kernels.cpu_flags(info) == {"fpu", "sse2", "avx2", "fma"}
    assert kernels.cpu_model(info) == "Some CPU 9000"
    assert kernels.cpu_flags(tmp_path / "missing") == frozenset()


def _expected_core() -> str | None:
    # Written out here, not read from kernels.can_run, so that a wrong rule there fails the tests below.
    pinnable = platform.machine().lower() in ("x86_64", "amd64") and {"avx2", "fma"} <= kernels.cpu_flags()
    return "Haswell" if pinnable else None


def test_a_process_that_imports_the_harness_runs_the_pinned_kernels():
    expected = _expected_core()
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"}
    code = ("import hypo_bench, os; from hypo_bench.kernels import openblas_core; "
            "print(os.environ.get('OPENBLAS_CORETYPE'), openblas_core())")
    out = subprocess.run([sys.executable, "-c", code], env=env, cwd=ROOT, capture_output=True, text=True, check=True)
    pinned, core = out.stdout.split()
    if expected is None:
        assert pinned == "None"
    else:
        assert (pinned, core) == (expected, expected)


def test_every_run_records_the_cpu_and_the_kernels():
    record = versions()
    assert record["cpu"] == kernels.cpu_model() and record["cpu"]
    assert record["openblas_core"] == kernels.openblas_core()
    if _expected_core() is not None:
        assert record["openblas_core"] == kernels.PINNED_CORE


# The kernels each expert's references.json was made under (the development machines differed: with
# AVX-512, OpenBLAS takes SkylakeX's): replayed under them, each gives its recorded score to every digit.
MADE_UNDER = {"hopper": "SkylakeX", "walker2d": "SkylakeX", "halfcheetah": "SkylakeX", "ant": "Haswell"}
REPLAY = """
import json, sys
import hypo_bench
import numpy as np
from hypo_bench.demos import evaluate_fixed
from hypo_bench.kernels import openblas_core
from hypo_bench.policies import greedy, load_policy
from hypo_bench.registry import DATA_DIR, get_domain
folder = DATA_DIR / "mujoco" / sys.argv[1]
refs = json.loads((folder / "references.json").read_text())
result = evaluate_fixed(get_domain("mujoco").tasks[sys.argv[1]], greedy(load_policy(folder / "expert.pt")),
                        refs["expert_seed"], refs["expert_episodes"], refs.get("env_config"))
print(openblas_core(), repr(float(np.mean(result.dense_returns))), repr(refs["expert"]))
"""


def _replay(task: str, core: str | None) -> tuple[str, float, float]:
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"}
    if core is not None:
        env["OPENBLAS_CORETYPE"] = core
    out = subprocess.run([sys.executable, "-c", REPLAY, task], env=env, cwd=ROOT, capture_output=True, text=True,
                         check=True).stdout.split()
    return out[0], float(out[1]), float(out[2])


# Only the kernels this CPU can run (an x86-64 CPU without AVX-512 replays Ant's alone). An expert made under
# the harness's own pin is replayed without being told it: the harness must pin it by itself (without the pin
# an AVX-512 CPU takes SkylakeX's kernels, and Ant's expert runs 4,943.88, not 4,845.57).
@pytest.mark.parametrize("task", [t for t, core in MADE_UNDER.items() if kernels.can_run(core)])
def test_a_shipped_expert_replays_its_recorded_score_under_the_kernels_it_was_made_with(task):
    told = None if MADE_UNDER[task] == _expected_core() else MADE_UNDER[task]
    core, replayed, recorded = _replay(task, told)
    assert core == MADE_UNDER[task]
    assert replayed == recorded
