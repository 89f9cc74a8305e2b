"""Hostile actions on every registered task (issue 40), property-based (the profiles of tests/conftest.py).

The policy (``domains.base.check_action``; docs/reliability.md, "Environment actions"): a Box action's NaN
components become the middle of their bounds, everything else out of bounds (infinities too) is clipped, and
the step is counted in ``info["action_clip_count"]``; an action that is not the space's shape of real numbers,
or a Discrete action that is no integer in range (a bool, a float, even a whole one), is one DomainError
naming the task, the action and the space. Valid actions step exactly as they did before the check.
"""

from __future__ import annotations

import math
from contextlib import contextmanager

import gymnasium as gym
import numpy as np
import pytest
from conftest import SMOKE_DOMAIN_ENV
from hypothesis import example, given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from domains import base
from domains.base import DomainError
from hypo_bench.registry import registry

# The Gymnasium tasks (a multi-agent task's joint env: tests/test_multiagent.py).
TASKS = [(d, t) for d, domain in sorted(registry().domains.items()) for t, task in sorted(domain.tasks.items())
         if not task.multi_agent]
NAN, INF = float("nan"), float("inf")
ACTION_CLIP_COUNT = "action_clip_count"  # the documented info key (domains.base.ACTION_CLIP_COUNT)
_ENVS: dict[tuple[str, str], gym.Env] = {}


def make(domain: str, task: str) -> gym.Env:
    return registry().domains[domain].make(task, reward="dense", **SMOKE_DOMAIN_ENV.get(domain, {}))


def env_for(domain: str, task: str) -> gym.Env:
    """One env per task for the whole module (building highway-env or MuJoCo per example is slow)."""
    if (domain, task) not in _ENVS:
        _ENVS[(domain, task)] = make(domain, task)
    return _ENVS[(domain, task)]


@pytest.fixture(scope="module", autouse=True)
def _close_envs():
    yield
    for env in _ENVS.values():
        env.close()
    _ENVS.clear()


# ------------------------------------------------------------------------------------------ strategies
_FLOAT_DTYPES = [np.float16, np.float32, np.float64]
_OTHER_DTYPES = [np.int8, np.int64, np.uint8, np.uint64, np.bool_, np.complex64]
_SPECIAL = [NAN, INF, -INF, 0.0, 1.0, -1.0, 1e30, -1e30, 1.7976931348623157e308, 0.5, -0.5, 2.0]


def _shapes(shape: tuple[int, ...]) -> st.SearchStrategy:
    n = shape[0] if shape else 1
    return st.sampled_from([shape, shape, (), (n + 1,), (max(n - 1, 0),), (1, n), (n, 1), (0,)])


def hostile_actions(space: gym.Space) -> st.SearchStrategy:
    """Anything a careless or hostile caller might pass for one action of ``space``."""
    shape = space.shape if isinstance(space, gym.spaces.Box) else ()
    n = shape[0] if shape else 1
    near = st.one_of(st.sampled_from(_SPECIAL), st.floats(-1.5, 1.5), st.floats())
    floats = st.tuples(st.sampled_from(_FLOAT_DTYPES), _shapes(shape)).flatmap(
        lambda t: hnp.arrays(t[0], t[1], elements=near.map(lambda v: _cast(v, t[0]))))
    others = hnp.arrays(st.sampled_from(_OTHER_DTYPES), _shapes(shape))
    ints = st.integers(-(10**400), 10**400) | st.integers(-3, 25)
    python = st.lists(st.one_of(near, ints, st.booleans()), min_size=n, max_size=n)
    scalars = st.one_of(ints, near, st.booleans(), ints.filter(lambda v: abs(v) < 2**63).map(np.int64),
                        st.integers(0, 30).map(np.uint8), near.map(np.float32), st.integers(0, 25).map(float))
    junk = st.sampled_from([None, "abc", "1", b"\x00", {"a": 1}, [None] * n, ["1"] * n, complex(1, 2), [[0.0] * n] * 2,
                            [0.0, [0.0]], object(), np.array("x"), np.array(None)])
    return st.one_of(floats, others, python, scalars, junk)


def _cast(value: float, dtype) -> float:
    with np.errstate(over="ignore"):  # past float16's range: inf, one more hostile value
        return dtype(value)


def _numbers(action) -> np.ndarray | None:
    """The real numbers in ``action`` (float64), or None: the test's own reading of the policy."""
    if isinstance(action, bool | np.bool_):
        return None
    try:
        values = np.asarray(action)
    except (ValueError, TypeError):
        return None
    if values.dtype.kind == "O":
        items = values.ravel().tolist()
        if values.ndim == 0 or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in items):
            return None
        try:
            return np.array([float(v) for v in items]).reshape(values.shape)
        except OverflowError:
            return None
    return values.astype(np.float64) if values.dtype.kind in "fiu" else None


def accepted(space: gym.Space, action) -> bool:
    """Whether the policy steps with ``action`` (else: one DomainError)."""
    if isinstance(space, gym.spaces.Discrete):  # Gymnasium's own test, less its bools
        return not isinstance(action, bool) and bool(space.contains(action))
    numbers = _numbers(action)
    return numbers is not None and numbers.shape == space.shape


def clipped(space: gym.Space, action) -> bool:
    """Whether an accepted action is one the env clips (and counts)."""
    if not isinstance(space, gym.spaces.Box):
        return False
    numbers = _numbers(action)
    if numbers is None:  # the UAV reads numeric strings too
        numbers = np.asarray(action, dtype=np.float64)
    numbers = numbers.reshape(space.shape)
    return bool(np.any(np.isnan(numbers)) or np.any(numbers < space.low) or np.any(numbers > space.high))


# ------------------------------------------------------------------------------------------ the property
@pytest.mark.parametrize("domain, task", TASKS)
@given(data=st.data())
@example(data=None)  # the found cases below, on every task
def test_any_action_steps_to_finite_numbers_or_is_one_domain_error(domain, task, data):
    env = env_for(domain, task)
    space = env.action_space
    if data is None:
        actions = found(space)
    else:
        actions = data.draw(st.lists(hostile_actions(space), min_size=1, max_size=6), label="actions")
    env.reset(seed=0)
    clips = 0
    for action in actions:
        try:
            obs, reward, terminated, truncated, info = env.step(action)
        except DomainError as exc:
            message = str(exc)
            assert "\n" not in message and f"{domain}/{task}" in message and str(space) in message, message
            if domain != "uav":  # the UAV reads any 3 numbers (a (1, 3) array, numeric strings) as its action
                assert not accepted(space, action), f"{action!r} refused: {message}"
            continue
        if domain != "uav":
            assert accepted(space, action), f"{action!r} was stepped with"
        assert np.all(np.isfinite(obs)) and math.isfinite(reward), (action, obs, reward)
        assert math.isfinite(info["dense_reward"]) and math.isfinite(info["sparse_reward"])
        clips += clipped(space, action)
        assert info[ACTION_CLIP_COUNT] == clips, action
        if terminated or truncated:
            env.reset(seed=0)
            clips = 0


def found(space: gym.Space) -> list:
    """Cases found by the property on the code before the check (each raised something other than
    DomainError, or reset MuJoCo's simulation), kept whatever Hypothesis draws."""
    if isinstance(space, gym.spaces.Box):
        n = space.shape[0]
        return [np.full(n, NAN, np.float32), np.array([INF, -INF] * n)[:n], [10**400] * n, np.full(n, 1e300),
                np.zeros(n + 1, np.float32), None, "abc", [[0.0] * n]]
    return [space.n, -1, 2.0, True, np.float32(1.0), 10**400, None, "1", np.array([1]), [1], 0]


# ------------------------------------------------------------------------------------------ the policy, case by case
def _kind(domain: str, task: str) -> str:
    env = make(domain, task)
    env.close()
    return "box" if isinstance(env.action_space, gym.spaces.Box) else "discrete"


KINDS = {key: _kind(*key) for key in TASKS}


@contextmanager
def unchecked():
    """Step without the action check: the code as it was before it (the reference for valid actions)."""
    original = base.check_action
    base.check_action = lambda task, space, action: (action, False)
    try:
        yield
    finally:
        base.check_action = original


@pytest.mark.parametrize("domain, task", [(d, t) for d, t in TASKS if d != "uav"])
def test_valid_actions_step_exactly_as_without_the_check(domain, task):
    """Valid actions (the training loop's clipped float32 for a Box and int64 for a Discrete, and other valid
    forms) give bit-identical observations, rewards and flags with and without the check (the UAV's reading
    of its actions is its own and unchanged: tests/test_uav.py)."""
    checked, reference = make(domain, task), make(domain, task)
    space = checked.action_space
    space.seed(3)
    rng = np.random.default_rng(3)
    try:
        a, _ = checked.reset(seed=7)
        b, _ = reference.reset(seed=7)
        for i in range(60):
            action = space.sample()  # what the training loop passes (float32, int64), and other valid forms
            if isinstance(space, gym.spaces.Discrete):
                action = (action, int(action), np.int32(action))[i % 3]
            elif i % 3 == 1:  # float64 values float32 cannot hold
                noise = rng.uniform(-1e-3, 1e-3, space.shape)
                action = np.clip(action.astype(np.float64) + noise, space.low, space.high)
            elif i % 3 == 2:
                action = [float(v) for v in rng.uniform(space.low, space.high)]
            got = checked.step(action)
            with unchecked():
                want = reference.step(action)
            assert np.array_equal(got[0], want[0]) and got[1:4] == want[1:4], i
            assert got[4][ACTION_CLIP_COUNT] == 0
            if got[2] or got[3]:
                checked.reset(seed=i)
                reference.reset(seed=i)
    finally:
        checked.close()
        reference.close()


@pytest.mark.parametrize("task", ["hopper", "ant"])
def test_mujoco_steps_as_its_raw_v5_env(task):
    """Against the simulator itself: the same observations and dense rewards as Gymnasium's v5 env."""
    env = make("mujoco", task)
    raw = env.unwrapped._base  # noqa: SLF001 - built the same way, stepped directly below
    twin = gym.make(raw.spec.id, **(raw.spec.kwargs or {})).unwrapped
    env.action_space.seed(0)
    try:
        env.reset(seed=5)
        twin.reset(seed=5)
        for _ in range(50):
            action = env.action_space.sample()
            obs, _, terminated, _, info = env.step(action)
            want, dense, *_ = twin.step(action)
            assert np.array_equal(obs, want) and info["dense_reward"] == dense
            if terminated:
                break
    finally:
        env.close()
        twin.close()


@pytest.mark.parametrize("domain, task", [key for key in TASKS if KINDS[key] == "box"])
def test_nan_is_the_middle_and_infinity_the_bound_and_nothing_resets(domain, task):
    """A NaN or infinite component steps as the sanitized action would (no reset of the simulation)."""
    env, twin = make(domain, task), make(domain, task)
    space = env.action_space
    low, high = space.low.astype(np.float64), space.high.astype(np.float64)
    bad = np.where(np.arange(space.shape[0]) % 3 == 0, NAN, np.where(np.arange(space.shape[0]) % 3 == 1, INF, -INF))
    good = np.where(np.isnan(bad), (low + high) / 2, np.clip(bad, low, high))
    try:
        env.reset(seed=1)
        twin.reset(seed=1)
        for _ in range(5):  # mid-episode
            warm = np.full(space.shape, 0.3, dtype=space.dtype)
            env.step(warm)
            twin.step(warm)
        obs, reward, _, _, info = env.step(bad)
        want, want_reward, *_ = twin.step(good)
        assert np.array_equal(obs, want) and reward == want_reward
        assert info[ACTION_CLIP_COUNT] == 1
        if domain == "mujoco":
            assert env.unwrapped.data.time > 5.5 * env.unwrapped._base.dt  # noqa: SLF001 - not reset to 0
    finally:
        env.close()
        twin.close()


CASES = [  # (what, Box or Discrete, the action from the space, accepted?)
    ("float32 in bounds", "box", lambda s: np.zeros(s.shape, np.float32), True),
    ("float64 in bounds", "box", lambda s: np.zeros(s.shape), True),
    ("float16 in bounds", "box", lambda s: np.zeros(s.shape, np.float16), True),
    ("a list of floats", "box", lambda s: [0.0] * s.shape[0], True),
    ("int64 array", "box", lambda s: np.zeros(s.shape, np.int64), True),
    ("huge finite floats", "box", lambda s: np.full(s.shape, 1e300), True),
    ("Python ints past int64", "box", lambda s: [2**70] * s.shape[0], True),
    ("a Python int past float range", "box", lambda s: [10**400] + [0] * (s.shape[0] - 1), False),
    ("one component too many", "box", lambda s: np.zeros(s.shape[0] + 1, np.float32), False),
    ("a batch of one", "box", lambda s: np.zeros((1, *s.shape), np.float32), False),
    ("a scalar", "box", lambda s: 0.0, False),
    ("bools", "box", lambda s: np.zeros(s.shape, bool), False),
    ("numeric strings", "box", lambda s: ["0"] * s.shape[0], False),
    ("complex numbers", "box", lambda s: np.zeros(s.shape, np.complex64), False),
    ("None", "box", lambda s: None, False),
    ("a Python int", "discrete", lambda s: 1, True),
    ("np.int64", "discrete", lambda s: np.int64(s.n - 1), True),
    ("np.uint8", "discrete", lambda s: np.uint8(0), True),
    ("a 0-d int array", "discrete", lambda s: np.array(1), True),
    ("np.uint64 (not castable to int64: Gymnasium refuses it)", "discrete", lambda s: np.uint64(0), False),
    ("n (one past the end)", "discrete", lambda s: s.n, False),
    ("-1", "discrete", lambda s: -1, False),
    ("a Python int past int64", "discrete", lambda s: 10**400, False),
    ("a whole float", "discrete", lambda s: 1.0, False),
    ("np.float32", "discrete", lambda s: np.float32(1.0), False),
    ("NaN", "discrete", lambda s: NAN, False),
    ("True", "discrete", lambda s: True, False),
    ("np.bool_", "discrete", lambda s: np.bool_(True), False),
    ("a (1,) array", "discrete", lambda s: np.array([1]), False),
    ("a string", "discrete", lambda s: "1", False),
    ("None", "discrete", lambda s: None, False),
]


@pytest.mark.parametrize("what, kind, build, ok", CASES, ids=[f"{c[1]}: {c[0]}" for c in CASES])
def test_the_policy_case_by_case(what, kind, build, ok):
    # the UAV's own reading of its actions: tests/test_uav_hostile.py
    tasks = [(d, t) for (d, t), k in KINDS.items() if k == kind and d != "uav"]
    assert tasks
    for domain, task in tasks:
        env = env_for(domain, task)
        env.reset(seed=0)
        action = build(env.action_space)
        if ok:
            obs, *_, info = env.step(action)
            assert np.all(np.isfinite(obs)) and ACTION_CLIP_COUNT in info, (domain, task)
        else:
            with pytest.raises(DomainError, match=f"^{domain}/{task}: action .* the action space is "):
                env.step(action)


# ------------------------------------------------------------------------------------------ multi-agent tasks
MA_TASKS = [(d, t) for d, domain in sorted(registry().domains.items()) for t, task in sorted(domain.tasks.items())
            if task.multi_agent]


@pytest.mark.parametrize("domain, task", MA_TASKS)
@given(data=st.data())
@example(data=None)
def test_any_agents_actions_step_or_are_one_domain_error(domain, task, data):
    """A parallel env's step takes a dict from live agents to actions, each under the single-agent policy; an
    agent left out plays the scripted teammate policy. Anything else is one DomainError naming the task."""
    env = _ENVS.get((domain, "parallel " + task)) or registry().domains[domain].tasks[task].make_parallel("dense")
    _ENVS[(domain, "parallel " + task)] = env
    agents = list(env.possible_agents)
    space = env.action_space(agents[0])
    if data is None:
        steps = [{agents[0]: space.n}, {"x": 0}, {agents[0]: True}, [0] * len(agents), {agents[0]: 1.0}, None, {}]
    else:
        names = st.sampled_from([*agents, *agents, "player_0", "x", 1, None])
        one = st.one_of(st.dictionaries(names, hostile_actions(space), max_size=len(agents) + 1),
                        st.dictionaries(st.sampled_from(agents), st.integers(0, space.n - 1)), hostile_actions(space))
        steps = data.draw(st.lists(one, min_size=1, max_size=6), label="steps")
    env.reset(seed=0)
    for actions in steps:
        valid = isinstance(actions, dict) and all(a in agents and accepted(space, v) for a, v in actions.items())
        try:
            obs, rewards, terminations, truncations, infos = env.step(actions)
        except DomainError as exc:
            message = str(exc)
            assert "\n" not in message and message.startswith(f"{domain}/"), message
            assert not valid, f"{actions!r} refused: {message}"
            continue
        assert valid, f"{actions!r} was stepped with"
        assert all(np.all(np.isfinite(o)) for o in obs.values()) and all(map(math.isfinite, rewards.values()))
        assert all(infos[a]["could_act"] is (a in actions and infos[a]["could_act"]) for a in obs)
        if not env.agents:
            env.reset(seed=0)


@pytest.mark.parametrize("domain, task", MA_TASKS)
@given(data=st.data())
@example(data=None)
def test_any_joint_action_steps_or_is_one_domain_error(domain, task, data):
    """The joint env the harness trains on takes an integer array of one in-range action per agent."""
    from hypo_bench.multiagent import make_task_env

    key = (domain, "joint " + task)
    if key not in _ENVS:
        _ENVS[key] = make_task_env(registry().domains[domain].tasks[task], "dense")
    env = _ENVS[key]
    space = env.action_space
    single = gym.spaces.Discrete(int(space.nvec[0]))
    if data is None:
        steps = [np.full(space.shape, space.nvec[0]), np.zeros(space.shape[0] + 1, np.int64), [0.0] * space.shape[0],
                 np.array([NAN] * space.shape[0]), None, "0", np.zeros((1, space.shape[0]), np.int64)]
    else:
        per_agent = st.lists(st.one_of(st.integers(-2, space.nvec[0] + 1), hostile_actions(single)),
                             min_size=space.shape[0], max_size=space.shape[0])
        arrays = st.sampled_from([np.int64, np.int8, np.uint8, np.float32]).flatmap(lambda dtype: hnp.arrays(
            dtype, _shapes(space.shape), elements=st.integers(0 if np.dtype(dtype).kind == "u" else -2, 25)))
        steps = data.draw(st.lists(st.one_of(per_agent, arrays, hostile_actions(single)), min_size=1, max_size=6))
    env.reset(seed=0)
    for action in steps:
        try:
            array = np.asarray(action)
            valid = array.dtype.kind in "iu" and array.shape == space.shape and bool(np.all(array >= 0)
                                                                                     and np.all(array < space.nvec))
        except (ValueError, TypeError, OverflowError):
            valid = False
        try:
            obs, reward, terminated, truncated, info = env.step(action)
        except DomainError as exc:
            assert "\n" not in str(exc) and str(exc).startswith(task), str(exc)
            assert not valid, f"{action!r} refused: {exc}"
            continue
        assert valid, f"{action!r} was stepped with"
        assert np.all(np.isfinite(obs)) and math.isfinite(reward)
        if terminated or truncated:
            env.reset(seed=0)
