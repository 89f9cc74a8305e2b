"""Hostile files, as properties (Hypothesis): checkpoints, policy files, run records (config.json,
metrics.csv, summary.json), sweep grid files and demo datasets.

Each test takes a real, small, valid file of its kind (a tiny run made once per module, the shipped
Hopper demos), makes a hostile variant (a truncation at any byte, flipped bytes, random bytes, an empty
file, a directory in its place; for JSON, CSV and TOML also well-formed records of the wrong shape, types
or values) and reads it through the command that reads it. What must hold:

* the command either accepts it or refuses it with one stderr line and exit code 2 (in-process: a
  ``HarnessError``), never a traceback;
* nothing already written is lost: every file of the folders involved hashes the same afterwards
  (except, for a command that succeeds, the files it is meant to write).

The example count comes from the Hypothesis profile (tests/conftest.py). With ``HOSTILE_TALLY=FILE`` the
tests count instead of failing (one JSON line per example: surface and outcome), which is how the
figures of docs/reliability.md were made.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io
import json
import math
import os
import shutil
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli
from hypothesis import example, given
from hypothesis import strategies as st

from hypo_bench import registry as reg
from hypo_bench.registry import HarnessError

TALLY = os.environ.get("HOSTILE_TALLY")
DEMOS = reg.DATA_DIR / "mujoco" / "hopper" / "demos"
POLICY = reg.DATA_DIR / "mujoco" / "hopper" / "expert.pt"
TINY_RUN = ["--domain", "mujoco", "--algo", "ppo", "--steps", "512", "--set", "rollout_steps=64",
            "--set", "train.eval_every=256", "--set", "train.eval_episodes=1", "--no-progress"]
RESUME_WRITES = {"summary.json", "metrics.csv", "curve.png", "checkpoints/last.pt"}
"""What a resume that succeeds is meant to (re)write; TensorBoard adds an events file too."""


# ------------------------------------------------------------------------------------------ helpers
def hashes(*roots: Path) -> dict[str, str]:
    """Every file (and folder) below ``roots``, by path: its SHA-256 (folders: "dir")."""
    out = {}
    for root in roots:
        for p in sorted([root, *root.rglob("*")]) if root.exists() else []:
            out[str(p)] = "dir" if p.is_dir() else hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def tally(surface: str, outcome: str, detail: str = "") -> None:
    if TALLY:
        with open(TALLY, "a") as fh:
            fh.write(json.dumps({"surface": surface, "outcome": outcome, "detail": detail[:200]}) + "\n")


@contextlib.contextmanager
def judged(surface: str) -> Iterator[None]:
    """Count an example's outcome; in tally mode a crash is counted, not raised."""
    try:
        yield
    except Exception as exc:  # noqa: BLE001  (an assertion, or an exception from the code under test)
        tally(surface, "crashed", f"{type(exc).__name__}: {exc}".splitlines()[0])
        if not TALLY:
            raise
    else:
        tally(surface, "ok")


def call_main(main: Callable[[list[str]], int], argv: list[str]) -> tuple[int, str]:
    """A CLI's ``main(argv)`` in-process: its exit code and stderr. A traceback (an exception leaving
    main) fails with the exception's name."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse
            code = exc.code if isinstance(exc.code, int) else 2
        except Exception as exc:  # noqa: BLE001  (the property under test: none may escape)
            raise AssertionError(f"traceback: {type(exc).__name__}: {exc}") from exc
    return code, err.getvalue()


def check_cli(main: Callable[[list[str]], int], argv: list[str]) -> int:
    """Run ``main`` and assert: exit 0, or exit 2 with exactly one stderr line (no traceback)."""
    code, err = call_main(main, argv)
    lines = [line for line in err.splitlines() if line.strip() and "note: partial" not in line]
    assert code in (0, 2), (code, err[-2000:])
    if code == 2:
        assert len(lines) == 1 and "Traceback" not in err, err[-2000:]
    return code


def refused_or(fn: Callable[[], object]) -> object | None:
    """``fn()``, or None if it raised HarnessError; any other exception is a crash."""
    try:
        return fn()
    except HarnessError as exc:
        assert "\n" not in str(exc), str(exc)
        return None
    except Exception as exc:  # noqa: BLE001
        raise AssertionError(f"traceback: {type(exc).__name__}: {exc}") from exc


@dataclasses.dataclass(frozen=True)
class Found:
    """A case a property found, kept as an explicit example: ``make(original)`` is the file's content
    (None: a directory in its place)."""

    make: Callable[[bytes], bytes | None]


DIRECTORY = Found(lambda original: None)
NOT_UTF8 = Found(lambda original: b"\xff" + original[1:])


def drawn(content, original: bytes, strategy: st.SearchStrategy):
    """The example's content: a kept case's, or one drawn from ``strategy``."""
    return content.make(original) if isinstance(content, Found) else content.draw(strategy)


def json_case(edit: Callable[[dict], object]) -> Found:
    """A kept case: the original JSON record changed by ``edit`` (which returns the new value)."""
    return Found(lambda original: dump_json(edit(json.loads(original))).encode())


def scaled(divisor: int):
    """The profile's example count over ``divisor`` (at least 5): for tests whose examples each run a command
    that builds environments and a learner (a resume) or bootstraps intervals (a report)."""
    from hypothesis import settings

    return settings(max_examples=max(5, settings.default.max_examples // divisor))


# ------------------------------------------------------------------------------------------ strategies
def hostile_bytes(original: bytes) -> st.SearchStrategy[bytes]:
    """Variants of ``original``: truncated, bytes flipped, garbage appended, random, empty."""
    n = len(original)
    truncated = st.integers(0, max(0, n - 1)).map(lambda k: original[:k])
    flipped = st.lists(st.tuples(st.integers(0, n - 1), st.integers(1, 255)), min_size=1, max_size=8).map(
        lambda flips: _flip(original, flips))
    appended = st.binary(min_size=1, max_size=64).map(lambda junk: original + junk)
    return st.one_of(truncated, flipped, appended, st.binary(max_size=512), st.just(b""))


def _flip(data: bytes, flips: list[tuple[int, int]]) -> bytes:
    out = bytearray(data)
    for i, x in flips:
        out[i] ^= x
    return bytes(out)


HOSTILE_NUMBERS = st.one_of(
    st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308, 10**30, -(10**30), 0, -1, 2**63, 0.5, True]),
    st.integers(), st.floats(allow_nan=True, allow_infinity=True))
JSON_ANY = st.recursive(
    st.one_of(st.none(), st.booleans(), HOSTILE_NUMBERS, st.text(max_size=8)),
    lambda inner: st.one_of(st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=8)


def mutated_record(record: dict) -> st.SearchStrategy[object]:
    """``record`` (a JSON object) with one path changed: a value replaced (any JSON, NaN, inf, huge), a key
    removed, a level wrapped in a list; or a JSON value of another shape altogether."""
    paths = list(_paths(record))

    def replace(args):
        path, value = args
        return _set(record, path, value)

    def remove(path):
        return _set(record, path, _REMOVE)

    def wrap(path):
        return _set(record, path, [_get(record, path)])

    return st.one_of(
        st.tuples(st.sampled_from(paths), JSON_ANY).map(replace),
        st.sampled_from(paths).map(remove),
        st.sampled_from(paths).map(wrap),
        JSON_ANY,
    )


_REMOVE = object()


def _paths(obj, prefix=()):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield (*prefix, k)
            yield from _paths(v, (*prefix, k))


def _get(obj, path):
    for k in path:
        obj = obj[k]
    return obj


def _set(obj, path, value):
    obj = json.loads(json.dumps(obj))
    parent = _get(obj, path[:-1])
    if value is _REMOVE:
        del parent[path[-1]]
    else:
        parent[path[-1]] = value
    return obj


def dump_json(value: object) -> str:
    return json.dumps(value, allow_nan=True)  # NaN and Infinity as Python's json writes and reads them


# ------------------------------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    """A finished tiny PPO run on Hopper (512 steps, checkpoint, metrics, summary)."""
    out = tmp_path_factory.mktemp("tiny_run")
    proc = run_cli(*TINY_RUN, "--out", str(out))
    assert proc.returncode == 0, proc.stderr[-3000:]
    (run,) = out.iterdir()
    return run


@pytest.fixture(scope="module")
def scratch(tmp_path_factory) -> Callable[[], Path]:
    """A fresh folder per call: one per example (a function-scoped fixture would be shared by all examples)."""
    return lambda: tmp_path_factory.mktemp("ex")


def copy_run(run: Path, where: Path) -> Path:
    dest = where / run.name
    shutil.copytree(run, dest)
    return dest


def place(path: Path, content: bytes | None) -> None:
    """Put ``content`` at ``path``; None puts a directory there instead."""
    if path.is_dir():
        shutil.rmtree(path)
    elif path.exists():
        path.unlink()
    if content is None:
        path.mkdir()
        (path / "x").write_bytes(b"")
    else:
        path.write_bytes(content)


def resume_is_safe(run: Path, surface: str, own: set[str] = frozenset()) -> None:
    """``run --resume`` of ``run``: exit 0 or one line and exit 2; a refusal changes nothing, a success
    only what a resume writes and keeps config.json and the recorded rows."""
    from hypo_bench import run as run_cli_module

    before = hashes(run)
    config_before = (run / "config.json").read_bytes() if (run / "config.json").is_file() else None
    code = check_cli(run_cli_module.main, ["--resume", str(run), "--no-progress"])
    after = hashes(run)
    if code == 2:
        assert after == before, sorted(set(before.items()) ^ set(after.items()))
    else:
        allowed = {str(run / name) for name in RESUME_WRITES | own}
        changed = {p for p in set(before) | set(after) if before.get(p) != after.get(p)}
        assert all(p in allowed or Path(p).name.startswith("events.out.tfevents") for p in changed), changed
        assert (run / "config.json").read_bytes() == config_before


# ------------------------------------------------------------------------------------------ checkpoints
@scaled(10)
@given(content=st.data())
@example(content=DIRECTORY)
def test_hostile_checkpoint_resume(tiny_run, scratch, content):
    """checkpoints/last.pt, read by ``run --resume``."""
    original = (tiny_run / "checkpoints" / "last.pt").read_bytes()
    value = drawn(content, original, st.one_of(hostile_bytes(original), st.none()))
    run = copy_run(tiny_run, scratch())
    (run / "summary.json").unlink()  # an interrupted run: what a resume is for
    place(run / "checkpoints" / "last.pt", value)
    with judged("checkpoint: run --resume"):
        resume_is_safe(run, "checkpoint")


@pytest.mark.parametrize("damage", ["rng without its inc", "physics of another size"])
def test_a_checkpoint_whose_env_states_cannot_be_put_back_is_refused_before_anything_changes(tiny_run, scratch,
                                                                                          damage):
    """Found by the property above: the envs' states were put back when the loop started, after metrics.csv
    had been cut to the checkpoint's rows, and a bad one ended the resume with a traceback."""
    from hypo_bench import run as run_cli_module
    from hypo_bench.files import load_state, save_state

    run = copy_run(tiny_run, scratch())
    (run / "summary.json").unlink()
    path = run / "checkpoints" / "last.pt"
    state = load_state(path, "checkpoint")
    sim_state = state["sim_states"][0]
    if damage == "rng without its inc":
        sim_state["rng"]["state"].pop("inc")
    else:
        sim_state["physics"] = list(sim_state["physics"])[:-1]
    save_state(state, path)
    before = hashes(run)
    code, err = call_main(run_cli_module.main, ["--resume", str(run), "--no-progress"])
    assert code == 2 and len(err.strip().splitlines()) == 1 and "corrupt checkpoint" in err, err[-2000:]
    assert hashes(run) == before


# ------------------------------------------------------------------------------------------ policy files
def _without_algo_name(original: bytes) -> bytes:
    from hypo_bench.files import load_state, save_state

    path = Path(os.environ.get("TMPDIR", "/tmp")) / f".policy-case-{os.getpid()}.pt"
    path.write_bytes(original)
    state = load_state(path, "policy file")
    state.pop("algo_name")
    save_state(state, path)
    data = path.read_bytes()
    path.unlink()
    return data


def _renamed_weight(original: bytes) -> bytes:
    from hypo_bench.files import load_state, save_state

    path = Path(os.environ.get("TMPDIR", "/tmp")) / f".policy-case-{os.getpid()}.pt"
    path.write_bytes(original)
    state = load_state(path, "policy file")
    actor = state["policy"]["actor"]
    actor["oet" + next(iter(actor))] = actor.pop(next(iter(actor)))
    save_state(state, path)
    data = path.read_bytes()
    path.unlink()
    return data


@given(content=st.data())
@example(content=DIRECTORY)
@example(content=Found(_without_algo_name))  # found: a flipped byte renamed the key (KeyError: 'algo_name')
@example(content=Found(_renamed_weight))  # found: torch's error, several lines, for a renamed weight
def test_hostile_policy_file(scratch, content):
    """expert.pt, read by ``demos --policies`` and ``fly --checkpoint`` (both through load_policy)."""
    from hypo_bench.fly import FlyError, load_run_policy
    from hypo_bench.policies import load_policy

    original = POLICY.read_bytes()
    value = drawn(content, original, st.one_of(hostile_bytes(original), st.none()))
    where = scratch()
    path = where / "expert.pt"
    place(path, value)
    before = hashes(where)
    with judged("policy: load_policy"):
        policy = refused_or(lambda: load_policy(path))
        if policy is not None:  # accepted: it still acts, on the task's observations
            out = policy.act(np.zeros((2, 11), np.float32), deterministic=True).actions
            assert np.asarray(out).shape == (2, 3)
    with judged("policy: fly"):
        try:
            load_run_policy(where, str(path), 11)
        except FlyError as exc:
            assert "\n" not in str(exc)
        except Exception as exc:  # noqa: BLE001
            raise AssertionError(f"traceback from fly: {type(exc).__name__}: {exc}") from exc
        assert hashes(where) == before


# ------------------------------------------------------------------------------------------ run records
def _config_variants(tiny_run: Path) -> st.SearchStrategy:
    original = (tiny_run / "config.json").read_bytes()
    return st.one_of(hostile_bytes(original),
                     mutated_record(json.loads(original)).map(lambda v: dump_json(v).encode()), st.none())


@scaled(10)
@given(content=st.data())
@example(content=DIRECTORY)
@example(content=NOT_UTF8)  # found: UnicodeDecodeError (report and resume)
@example(content=json_case(lambda r: [r]))  # found: AttributeError, a list where the record is (report)
@example(content=json_case(lambda r: {**r, "algo": [r["algo"]]}))  # found: unhashable type (resume)
@example(content=json_case(lambda r: {**r, "train": {**r["train"], "env_config": [1]}}))  # renormalize reads it
@example(content=json_case(lambda r: {**r, "demos": {**(r.get("demos") or {}), "path": [None]}}))  # found: TypeError
@example(content=json_case(lambda r: {**r, "demos": "x"}))  # (resume)
def test_hostile_config_json(tiny_run, scratch, content):
    """config.json, read by ``run --resume`` and ``report``."""
    from hypo_bench.report.cli import main as report_main

    value = drawn(content, (tiny_run / "config.json").read_bytes(), _config_variants(tiny_run))
    where = scratch()
    run = copy_run(tiny_run, where)
    place(run / "config.json", value)
    with judged("config.json: report"):
        before = hashes(where)
        check_cli(report_main, [str(where), "--renormalize"])
        assert hashes(where) == before
    (run / "summary.json").unlink()
    with judged("config.json: run --resume"):
        resume_is_safe(run, "config.json")


def _metrics_variants(tiny_run: Path) -> st.SearchStrategy:
    original = (tiny_run / "metrics.csv").read_bytes()
    lines = original.decode().splitlines(keepends=True)
    header, rows = lines[0], lines[1:]
    cell = st.one_of(st.sampled_from(["nan", "inf", "-inf", "1e400", "", "x", "-1", "1e30", "0x10"]),
                     st.text(max_size=5).filter(lambda s: "\n" not in s and "\r" not in s))

    def cells(args):
        row_index, col_index, value = args
        table = [line.rstrip("\r\n").split(",") for line in lines]
        r = 1 + row_index % len(rows)
        table[r][col_index % len(table[r])] = value
        return "".join(",".join(t) + "\n" for t in table).encode()

    structural = st.sampled_from([
        header.encode(),                                          # no rows
        b"".join(x.encode() for x in rows),                       # no header
        (header + rows[0].rstrip("\r\n") + ",1,2,3\n").encode(),  # a row longer than the header
        (header + ",".join(rows[0].split(",")[:3]) + "\n").encode(),  # a short row
        header.replace("step", "stp").encode() + b"".join(x.encode() for x in rows),  # a renamed column
    ])
    return st.one_of(hostile_bytes(original), st.tuples(st.integers(0, 99), st.integers(0, 99), cell).map(cells),
                     structural, st.none())


@scaled(10)
@given(content=st.data())
@example(content=DIRECTORY)
@example(content=NOT_UTF8)  # found: UnicodeDecodeError (report and resume)
@example(content=Found(lambda o: o.replace(b"step", b"stp", 1)))  # found: KeyError 'step' (report and resume)
@example(content=Found(lambda o: o.replace(b"\n512,", b"\nX,", 1)))  # found: ValueError (report), TypeError (resume)
@example(content=Found(lambda o: o.replace(b"\n512,", b"\n0x10,", 1)))  # a number to Python, not to float()
def test_hostile_metrics_csv(tiny_run, scratch, content):
    """metrics.csv, read by ``report`` and ``run --resume``."""
    from hypo_bench.report.cli import main as report_main

    value = drawn(content, (tiny_run / "metrics.csv").read_bytes(), _metrics_variants(tiny_run))
    where = scratch()
    run = copy_run(tiny_run, where)
    place(run / "metrics.csv", value)
    with judged("metrics.csv: report"):
        before = hashes(where)
        check_cli(report_main, [str(where)])
        assert hashes(where) == before
    (run / "summary.json").unlink()
    with judged("metrics.csv: run --resume"):
        resume_is_safe(run, "metrics.csv")


@scaled(10)
@given(content=st.data())
@example(content=DIRECTORY)
@example(content=NOT_UTF8)  # found: UnicodeDecodeError
@example(content=json_case(lambda r: [r]))  # found: AttributeError, a list where the record is
@example(content=json_case(lambda r: {k: v for k, v in r.items() if k != "final_normalized_score"}))  # KeyError
@example(content=json_case(lambda r: {**r, "final_success_rate": {}}))  # found: TypeError in float()
@example(content=json_case(lambda r: {**r, "total_steps": "x"}))  # found: TypeError in int()
@example(content=json_case(lambda r: {**r, "resumed_at": [[1]]}))  # found: unhashable type
def test_hostile_summary_json(tiny_run, scratch, content):
    """summary.json, read by ``report`` (a sweep only asks whether it exists)."""
    from hypo_bench.report.cli import main as report_main

    original = (tiny_run / "summary.json").read_bytes()
    strategy = st.one_of(hostile_bytes(original),
                         mutated_record(json.loads(original)).map(lambda v: dump_json(v).encode()), st.none())
    value = drawn(content, original, strategy)
    where = scratch()
    run = copy_run(tiny_run, where)
    place(run / "summary.json", value)
    before = hashes(where)
    with judged("summary.json: report"):
        check_cli(report_main, [str(where)])
        assert hashes(where) == before
    with judged("summary.json: report --renormalize --out"):
        check_cli(report_main, [str(where), "--renormalize", "--markdown", "--out", str(where / "report")])
        after = hashes(where)
        assert {p: h for p, h in after.items() if not p.startswith(str(where / "report"))} == before


# ------------------------------------------------------------------------------------------ grid files
def toml_value(value: object) -> str:
    """``value`` written as TOML (the values the strategies make)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf") if math.isinf(value) else repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {toml_value(v)}" for k, v in value.items()) + "}"
    raise TypeError(value)


def toml_grid(grid: dict) -> str:
    return "".join(f"{json.dumps(k)} = {toml_value(v)}\n" for k, v in grid.items())


TOML_SCALAR = st.one_of(st.booleans(), st.integers(min_value=-(2**63), max_value=2**63 - 1),
                        st.sampled_from([10**18, -(10**18), 2**63 - 1, -1, 0]),
                        st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=10))
TOML_ANY = st.recursive(TOML_SCALAR, lambda inner: st.one_of(
    st.lists(inner, max_size=3), st.dictionaries(st.text(max_size=8), inner, max_size=3)), max_leaves=6)
VALID_GRID = {"tasks": ["mujoco/hopper"], "algos": ["ppo"], "seeds": [0], "steps": 512,
              "settings": {"rollout_steps": 64}}
GRID_KEY_VALUES = {
    "tasks": st.one_of(TOML_ANY, st.lists(st.sampled_from(["mujoco/hopper", "mujoco", "nope/x", "mujoco/nope", "",
                                                           "/", "mujoco/hopper/x"]), max_size=3)),
    "algos": st.one_of(TOML_ANY, st.lists(st.sampled_from(["ppo", "hypo", "bc", "", "nope"]), max_size=3)),
    "seeds": st.one_of(TOML_ANY, st.integers(-5, 5), st.sampled_from([2**62, 10**18, -(2**63)]),
                       st.lists(st.integers(min_value=-(2**63), max_value=2**63 - 1), max_size=3)),
    "steps": st.one_of(TOML_ANY, st.sampled_from([-1, 0, -512, 10**18, 2**63 - 1, 1.5, math.nan, math.inf])),
    "retries": st.one_of(TOML_ANY, st.integers(-3, 3)),
}
UNKNOWN_KEY = st.text(min_size=1, max_size=8).filter(lambda k: k not in GRID_KEY_VALUES)


def _grid_variants() -> st.SearchStrategy[bytes]:
    original = toml_grid(VALID_GRID).encode()

    def changed(args):
        key, value = args
        return toml_grid({**VALID_GRID, key: value}).encode()

    keyed = st.sampled_from(sorted(set(GRID_KEY_VALUES) | {"settings", "vary", "task_settings", "demos",
                                                           "demo_episodes", "out"})).flatmap(
        lambda k: st.tuples(st.just(k), GRID_KEY_VALUES.get(k, TOML_ANY)))
    return st.one_of(hostile_bytes(original), keyed.map(changed),
                     st.tuples(UNKNOWN_KEY, TOML_ANY).map(changed),
                     st.dictionaries(st.text(max_size=8), TOML_ANY, max_size=4).map(lambda g: toml_grid(g).encode()),
                     st.none())


@given(content=_grid_variants())
@example(content=None)
@example(content=b"\xff" + toml_grid(VALID_GRID).encode())  # found: UnicodeDecodeError
@example(content=toml_grid({**VALID_GRID, "demos": [{"a": 1}]}).encode())  # found: unhashable type (validate)
@example(content=toml_grid({**VALID_GRID, "demo_episodes": [{"a": 1}]}).encode())  # found: unhashable type
@example(content=toml_grid({**VALID_GRID, "settings": {"x": {"a": 1}}}).encode())  # found: unhashable type
@example(content=toml_grid({**VALID_GRID, "settings": [1]}).encode())  # found: AttributeError (list.update)
@example(content=toml_grid({**VALID_GRID, "seeds": 10**18}).encode())  # found: MemoryError (range of 10^18)
def test_hostile_grid_file(scratch, content):
    """``sweep --grid grid.toml``: the listing (``--dry-run``) and the checks made before anything runs."""
    from hypo_bench import grids
    from hypo_bench import sweep as sweep_module

    where = scratch()
    grid_file = where / "grid.toml"
    place(grid_file, content)
    (where / "runs").mkdir()
    (where / "runs" / "kept.txt").write_text("already here\n")
    before = hashes(where)
    with judged("grid: sweep --dry-run"):
        check_cli(sweep_module.main, ["--grid", str(grid_file), "--dry-run", "--out", str(where / "runs")])
        assert hashes(where) == before
    with judged("grid: expand, validate"):
        grid = refused_or(lambda: sweep_module.grid_from_args(
            sweep_module.build_parser().parse_args(["--grid", str(grid_file)])))
        if grid is not None:
            specs = refused_or(lambda: grids.expand(grid))
            if specs is not None and len(specs) <= 4:
                refused_or(lambda: grids.validate(specs))
        assert hashes(where) == before


# ------------------------------------------------------------------------------------------ demo datasets
def _load_demos(path: Path):
    from hypo_bench.datasets import load_demos_for_run

    domain = reg.get_domain("mujoco")
    return load_demos_for_run(domain, reg.get_task(domain, "hopper"), str(path), None)


def _edit_hdf5(path: Path, edit: str, which: int) -> None:
    """Change one thing of episode ``which`` of a Minari file in place (h5py)."""
    import h5py

    with h5py.File(path, "r+") as f:
        names = sorted(f.keys())
        ep = f[names[which % len(names)]]
        if edit == "nan_obs":
            obs = ep["observations"][()]
            obs[len(obs) // 2, 0] = np.nan
            ep["observations"][...] = obs
        elif edit == "inf_action":
            act = ep["actions"][()]
            act[0, 0] = np.inf
            ep["actions"][...] = act
        elif edit == "short_actions":
            act = ep["actions"][()]
            del ep["actions"]
            ep.create_dataset("actions", data=act[: max(0, len(act) // 2)])
        elif edit == "no_actions":
            del ep["actions"]
        elif edit == "wide_obs":
            obs = ep["observations"][()]
            del ep["observations"]
            ep.create_dataset("observations", data=np.concatenate([obs, obs], axis=1))
        elif edit == "string_actions":
            n = len(ep["actions"])
            del ep["actions"]
            ep.create_dataset("actions", data=np.array([b"x"] * n))
        elif edit == "no_episodes":
            for name in names:
                del f[name]
        elif edit == "empty_episode":
            for key in ("observations", "actions", "rewards", "terminations", "truncations"):
                data = ep[key][()]
                del ep[key]
                ep.create_dataset(key, data=data[:1] if key == "observations" else data[:0])


HDF5_EDITS = ["nan_obs", "inf_action", "short_actions", "no_actions", "wide_obs", "string_actions", "no_episodes",
              "empty_episode"]


def _demo_variants() -> st.SearchStrategy:
    meta = json.loads((DEMOS / "data" / "metadata.json").read_text())
    hdf5 = (DEMOS / "data" / "main_data.hdf5").read_bytes()
    return st.one_of(
        st.tuples(st.just("metadata"), st.one_of(hostile_bytes(json.dumps(meta).encode()),
                                                 mutated_record(meta).map(lambda v: dump_json(v).encode()),
                                                 st.none())),
        st.tuples(st.just("hdf5"), st.one_of(st.integers(0, len(hdf5) - 1).map(lambda k: hdf5[:k]),
                                             st.lists(st.tuples(st.integers(0, len(hdf5) - 1), st.integers(1, 255)),
                                                      min_size=1, max_size=8).map(lambda f: _flip(hdf5, f)),
                                             st.just(b""), st.none())),
        st.tuples(st.just("edit"), st.tuples(st.sampled_from(HDF5_EDITS), st.integers(0, 50))),
    )


@given(variant=_demo_variants())
@example(variant=("metadata", None))
@example(variant=("edit", ("wide_obs", 0)))  # found: ValueError from concatenating episodes of two widths
def test_hostile_demo_dataset(scratch, variant):
    """A demo dataset (Minari folder), read by ``run --demos`` for an algorithm that learns from demos."""
    kind, value = variant
    where = scratch()
    demos = where / "demos"
    shutil.copytree(DEMOS, demos)
    if kind == "metadata":
        place(demos / "data" / "metadata.json", value)
    elif kind == "hdf5":
        place(demos / "data" / "main_data.hdf5", value)
    else:
        _edit_hdf5(demos / "data" / "main_data.hdf5", *value)
    before = hashes(where)
    with judged("demos"):
        loaded = refused_or(lambda: _load_demos(demos))
        if loaded is not None:  # accepted: still demonstrations of the task, finite
            d, info, _ = loaded
            assert np.all(np.isfinite(d.observations)) and np.all(np.isfinite(d.actions))
            assert d.observations.shape[1:] == (11,) and d.actions.shape[1:] == (3,)
            assert len(d.observations) == len(d.actions) == info["transitions"]
        assert hashes(where) == before


# ------------------------------------------------------------------------------------------ subprocesses
@pytest.mark.parametrize("surface", ["checkpoint", "config.json", "metrics.csv"])
def test_truncated_records_subprocess(tiny_run, tmp_path, surface):
    """The real command, as a user runs it: a truncated file is one line and exit 2, nothing changes."""
    run = copy_run(tiny_run, tmp_path)
    (run / "summary.json").unlink()
    target = {"checkpoint": run / "checkpoints" / "last.pt", "config.json": run / "config.json",
              "metrics.csv": run / "metrics.csv"}[surface]
    data = target.read_bytes()
    target.write_bytes(data[: len(data) // 3] if surface != "metrics.csv" else data[:40])
    before = hashes(run)
    proc = run_cli("--resume", str(run), "--no-progress")
    assert proc.returncode == 2, proc.stderr[-3000:]
    assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert hashes(run) == before


def test_hostile_files_subprocess_report_and_sweep(tiny_run, tmp_path):
    """``report`` on a run with a summary.json of the wrong shape, ``sweep`` with a grid of wrong types."""
    run = copy_run(tiny_run, tmp_path)
    (run / "summary.json").write_text("[1, 2]")
    grid = tmp_path / "grid.toml"
    grid.write_text('tasks = ["mujoco/hopper"]\nseeds = "three"\n')
    before = hashes(tmp_path)
    for proc in (run_cli(str(tmp_path), module="hypo_bench.report"),
                 run_cli("--grid", str(grid), "--dry-run", module="hypo_bench.sweep")):
        assert proc.returncode == 2, proc.stderr[-3000:]
        assert len(proc.stderr.strip().splitlines()) == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert hashes(tmp_path) == before


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__]))
