"""Every setting's declared range, checked before a run starts: generated values for every ``--set`` field of
every algorithm, of the loop and of the MuJoCo and football environments are either accepted and in range, or
refused with one HarnessError line (a property, through ``make_plan``); the cases found by hand kept as
explicit examples, through the real command line too (one stderr line, exit 2, never a traceback)."""

from __future__ import annotations

import atexit
import dataclasses
import functools
import math
import shutil
import subprocess
import sys
import tempfile
import types
import typing
from pathlib import Path

import gymnasium as gym
import pytest
from conftest import ROOT, run_cli
from hypothesis import example, given
from hypothesis import strategies as st

from hypo_bench import registry as reg
from hypo_bench.config import TrainConfig
from hypo_bench.limits import check_fits, estimate
from hypo_bench.plan import make_plan
from hypo_bench.ranges import RANGE, check_setting, field_range
from hypo_bench.registry import HarnessError

ALGOS = sorted(reg.registry().algorithms)
ENV_TASKS = [("mujoco", "hopper"), ("football", "breakthrough")]
BIG = [0, -1, 1, 2, 2**31, 2**32, 2**63, 10**8, 10**12, 10**20]
SPECIAL = [0.0, -0.0, -1.0, 1.0, 0.5, 1e8, 1e300, -1e300, 5e-324, math.nan, math.inf, -math.inf]

ints = st.one_of(st.integers(-10**6, 10**6), st.sampled_from(BIG))
floats = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.sampled_from(SPECIAL))
text = st.text(max_size=10)


def values(annotation: typing.Any, choices: tuple = ()) -> st.SearchStrategy:
    """Hostile values of a setting of type ``annotation``: typed ones (as presets, grid files and config.json
    give them) and text (as ``--set`` gives it)."""
    origin, args = typing.get_origin(annotation), typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        return st.one_of(st.none(), st.just("none"), *[values(a, choices) for a in args if a is not type(None)])
    if annotation is bool:
        return st.one_of(st.booleans(), text, ints)
    if annotation is int:
        return st.one_of(ints, floats, ints.map(str), floats.map(repr), text)
    if annotation is float:
        return st.one_of(floats, ints, floats.map(repr), text)
    if annotation is str:
        return st.one_of(st.sampled_from(choices or ("",)), text, ints)
    if origin is tuple:
        item = values(args[0]) if args and args[0] in (int, float) else st.tuples(floats, floats)
        seq = st.lists(item, max_size=4).map(tuple)
        return st.one_of(seq, seq.map(repr), text, ints)
    if origin is dict or annotation is dict:
        return st.one_of(st.dictionaries(text, st.one_of(floats, ints, text), max_size=3), text)
    return st.one_of(text, ints, floats)


def fields_of(cls: type) -> list[tuple[str, typing.Any, tuple]]:
    hints = typing.get_type_hints(cls)
    return [(f.name, hints[f.name], tuple((field_range(cls, f.name) or {}).get("choices", ())))
            for f in dataclasses.fields(cls)]


def generated(cls: type, prefix: str, skip: tuple[str, ...] = ()) -> st.SearchStrategy:
    """(key, value) pairs: a field of ``cls`` and a hostile value for it."""
    return st.sampled_from([f for f in fields_of(cls) if f[0] not in skip]).flatmap(
        lambda f: st.tuples(st.just(prefix + f[0]), values(f[1], f[2])))


@functools.cache
def multi_agent_demos() -> str:
    """A tiny 3v1-ma demo dataset made by the real pipeline (none ships), for the multi-agent demo learners."""
    root = Path(tempfile.mkdtemp(prefix="ma_demos_"))
    atexit.register(shutil.rmtree, root, True)
    proc = run_cli("--domain", "football", "--task", "3v1-ma", "--steps", "1024", "--out", str(root / "data"),
                   "--runs", str(root / "runs"), "--eval-every", "512", "--eval-every-early", "256",
                   "--eval-early-until", "512", "--candidates", "2", "--candidate-episodes", "1",
                   "--reference-episodes", "2", "--episodes", "2", module="hypo_bench.demos")
    assert proc.returncode == 0, proc.stderr[-3000:]
    return str(root / "data" / "football" / "3v1-ma" / "demos")


def plans_or_refuses(domain: str, task: str, algo: str, key: str, value: typing.Any,
                     demos: str | None = None) -> None:
    """The property: the plan resolves the setting to a finite value in its range, or refuses it with one
    HarnessError line; nothing else escapes."""
    try:
        plan = make_plan(domain, task, algo, settings={key: value}, demos=demos)
    except HarnessError as exc:
        message = str(exc)
        assert "\n" not in message and message.strip(), message
        name = key.split(".")[-1]
        assert name in message or "of memory" in message, message
        return
    if key.startswith("train."):
        config, name = plan.train, key[len("train."):]
    elif key.startswith("env."):
        config, name = plan.ctx.task.config(**plan.train.env_config), key[len("env."):]
    else:
        config, name = plan.ctx.algo_config, key
    check_setting(type(config), name, getattr(config, name), "resolved")  # in range and finite, or raises


@pytest.mark.parametrize("algo", ALGOS)
@given(pair=st.data())
def test_every_algorithm_setting_is_accepted_in_range_or_refused_in_one_line(algo, pair):
    algo_class = reg.get_algorithm(algo)
    key, value = pair.draw(generated(algo_class.config_class, ""))
    if algo_class.multi_agent:  # a task of its kind
        demos = multi_agent_demos() if algo_class.uses_demos else None
        plans_or_refuses("football", "3v1-ma", algo, key, value, demos)
    else:
        plans_or_refuses("mujoco", "hopper", algo, key, value)


@given(pair=generated(TrainConfig, "train.", skip=("env_config",)))
@example(pair=("train.seed", "-1"))
@example(pair=("train.seed", 2**32))
@example(pair=("train.num_envs", "100000"))
@example(pair=("train.total_steps", "1e30"))
@example(pair=("train.eval_episodes", 10**6))
def test_every_loop_setting_is_accepted_in_range_or_refused_in_one_line(pair):
    plans_or_refuses("mujoco", "hopper", "ppo", *pair)


@pytest.mark.parametrize("domain, task", ENV_TASKS)
@given(pair=st.data())
def test_every_environment_setting_is_accepted_in_range_or_refused_in_one_line(domain, task, pair):
    config_class = reg.get_task(reg.get_domain(domain), task).config_class
    key, value = pair.draw(generated(config_class, "env.", skip=("v5_kwargs",)))
    plans_or_refuses(domain, task, "ppo", key, value)


# The cases found by hand on the landed main: each ran (a NaN or nonsense learner), or ended in a traceback.
FOUND = [
    ("hypo", "learning_rate", "nan"), ("ppo", "learning_rate", "-1"), ("hypo", "gamma", "2"),
    ("ppo", "clip_coef", "-1"), ("hypo", "hidden", "(0,)"), ("ppo", "minibatch_size", "0"),
    ("hypo", "batch_size", "100000000"), ("train", "seed", "-1"), ("train", "num_envs", "100000"),
    ("hypo", "d_clip_low", "0.95"), ("hypo", "activation", "gelu"), ("hypo", "kl_target", "stale"),
    ("train", "reward", "shaped"), ("hypo", "rollout_steps", "100000000"), ("env", "level_size", "inf"),
    # found by the property (4,500 examples): widths whose memory estimate no float holds
    ("pofd", "disc_hidden", [2**63, 2**63, 1e300, 1.0]),
]


@pytest.mark.parametrize("layer, key, value", FOUND)
def test_the_found_cases_are_refused_before_anything_runs(layer, key, value, tmp_path):
    algo = layer if layer not in ("train", "env") else "ppo"
    setting = key if layer not in ("train", "env") else f"{layer}.{key}"
    with pytest.raises(HarnessError) as caught:
        make_plan("mujoco", "hopper", algo, settings={setting: value})
    message = str(caught.value)
    assert "\n" not in message and (key in message and "allowed" in message or "of memory" in message), message


@pytest.mark.parametrize("args, words", [
    (["--set", "learning_rate=nan"], "'learning_rate': nan (allowed: finite numbers, > 0)"),
    (["--set", "hidden=(0,)"], "'hidden': (0,) (allowed: items >= 1)"),
    (["--set", "minibatch_size=0"], "'minibatch_size': 0 (allowed: >= 1)"),
    (["--seed", "-1"], "'seed' (--seed: the run seed): -1 (allowed: in [0, 4294967295])"),
    (["--num-envs", "100000"], "'num_envs' (--num-envs: parallel environments): 100000 (allowed: in [1, 1024])"),
    (["--steps", "0"], "'total_steps' (--steps: env-step budget): 0 (allowed: in [1, 1000000000000])"),
    (["--set", "batch_size=100000000"], "of memory"),
])
def test_the_command_line_refuses_in_one_line_with_exit_2(args, words):
    done = subprocess.run([sys.executable, "-m", "hypo_bench.run", "--domain", "mujoco", "--task", "hopper",
                           "--show-config", *args], capture_output=True, text=True, cwd=ROOT, timeout=120)
    err = [line for line in done.stderr.splitlines() if line.strip()]
    assert done.returncode == 2, done.stderr
    assert len(err) == 1 and err[0].startswith("hypo_bench.run: error: ") and words in err[0], err
    assert "Traceback" not in done.stderr and not done.stdout


def test_a_saved_config_out_of_range_is_refused_on_resume(tmp_path):
    from hypo_bench.config import from_dict

    with pytest.raises(HarnessError, match="gamma"):
        from_dict(reg.get_algorithm("ppo").config_class, {"gamma": 2.0}, "saved ppo")


def test_every_default_and_preset_is_inside_its_declared_range():
    r = reg.registry()
    configs = [TrainConfig()] + [cls.config_class() for cls in r.algorithms.values()]
    configs += [t.config() for d in r.domains.values() for t in d.tasks.values() if t.config_class]
    for config in configs:
        for f in dataclasses.fields(config):
            check_setting(type(config), f.name, getattr(config, f.name), type(config).__name__)
    for domain in r.domains.values():  # every preset of every algorithm plans on a task of its kind
        for algo, cls in r.algorithms.items():
            # the default task (as a run without --task), or for a multi-agent algorithm the domain's multi-agent tasks
            tasks = [t.name for t in domain.tasks.values() if t.multi_agent] if cls.multi_agent else [None]
            for task in tasks:
                demos = multi_agent_demos() if cls.multi_agent and cls.uses_demos else None
                settings = {"env.backend": "kinematic"} if domain.name == "uav" else {}
                make_plan(domain.name, task, algo, settings=settings, demos=demos)


def test_ranges_are_declared_under_one_key_by_both_packages():
    import agents.base
    import domains.base
    from agents.hypo import HYPOConfig

    assert agents.base.RANGE == domains.base.RANGE == RANGE == "hypo_bench.range"
    both = agents.base.setting(1, low=0, low_open=True), domains.base.setting(1, low=0, low_open=True)
    assert both[0].metadata == both[1].metadata == {RANGE: {"low": 0, "low_open": True}}
    assert field_range(HYPOConfig, "rollout_steps") == {"low": 1}  # re-declared for its default, range kept
    assert domains.base.sparse_setting(2.0, low=0).metadata[domains.base.DATA_NEUTRAL] is True


def test_the_memory_estimate_refuses_what_cannot_fit_and_keeps_the_presets():
    from agents.hypo import HYPOConfig

    obs, act = gym.spaces.Box(-1, 1, (11,)), gym.spaces.Box(-1, 1, (3,))
    check_fits(HYPOConfig(), TrainConfig(), obs, act, online=True, available=10**9)  # a preset fits 1 GB
    huge = dataclasses.replace(HYPOConfig(), batch_size=10**8)
    assert sum(estimate(huge, TrainConfig(), obs, act, online=True).values()) > 40e9
    with pytest.raises(HarnessError, match=r"about .* GB of memory \(a batch: .*\), more than the 8.0 GB available"):
        check_fits(huge, TrainConfig(), obs, act, online=True, available=8 * 10**9)
    assert RANGE in dataclasses.fields(TrainConfig)[0].metadata


def test_the_largest_seed_derives_seeds_gymnasium_numpy_and_torch_take():
    from gymnasium.utils import seeding

    from hypo_bench.config import MAX_ENVS, MAX_STEPS
    from hypo_bench.seeding import SEED_MAX, RunSeeds

    seeds = RunSeeds(SEED_MAX)
    derived = [seeds.train_envs(MAX_STEPS) + MAX_ENVS, seeds.evaluation + MAX_ENVS, *seeds.demo_rounds().values()]
    assert max(derived) < 2**63 and min(derived) >= 0
    for seed in derived:
        seeding.np_random(seed)
    seeds.seed_globals()
    env = reg.get_task(reg.get_domain("mujoco"), "hopper").make(reward="dense")
    env.reset(seed=seeds.train_envs(MAX_STEPS))
    env.close()
    with pytest.raises(HarnessError, match="seed"):
        make_plan("mujoco", "hopper", "ppo", settings={"train.seed": SEED_MAX + 1})
