"""The run folder and everything in it: the one module that creates, opens, locks and writes one.

    runs/<domain>-<task>-<algo>-s<seed>-<id>/
        config.json        the fully resolved plan (written once, when the folder is made)
        metrics.csv        one row per evaluation
        events.out.tfevents.*   TensorBoard (written by the TensorBoard callback through this folder's path)
        checkpoints/       last.pt, and step_<N>.pt per evaluation when policy snapshots are kept
        summary.json       final and last-10 scores, references, demos, budget, steps, time
        curve.png          the learning curve
        train.lock         while a process trains into the folder (its pid and host)

Everything is written from plain records (dicts, lists of rows) and atomically, so a crash leaves
the old file or the new one. ``<id>`` is a digest of what makes the run (its settings and demos), so
``sweep`` finds an interrupted run again by name; ``run`` never reuses a folder and numbers a repeat.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import math
import os
import socket
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hypo_bench.config import jsonable
from hypo_bench.files import atomic_write_bytes, atomic_write_text, load_state, save_state
from hypo_bench.registry import HarnessError

CONFIG, METRICS, SUMMARY, CURVE, CHECKPOINTS, RUN_LOCK = (
    "config.json", "metrics.csv", "summary.json", "curve.png", "checkpoints", "train.lock")
LAST_CHECKPOINT = "last.pt"
CHECKPOINT_FORMAT = 2
"""2: plain data only (hypo_bench.files); 1 pickled objects and is refused."""

LAST_EVALUATIONS = 10
"""summary.json's ``last_*`` figures average this many final evaluations."""

BASE_COLUMNS = (
    "step",
    "wall_time_s",
    "eval/sparse_return",
    "eval/dense_return",
    "eval/normalized_score",
    "eval/success_rate",
    "eval/episode_length",
    "charts/SPS",
    "charts/episodic_return",
    "charts/episodic_length",
)
"""The first columns of metrics.csv; an algorithm's declared metrics follow."""


def run_id(settings: Mapping[str, Any], demos: str | None, demo_episodes: int | None) -> str:
    """Eight hex digits naming what the caller asked for beyond domain, task, algorithm and seed."""
    payload = json.dumps([sorted((str(k), v) for k, v in settings.items()), demos, demo_episodes],
                         sort_keys=True, default=str)
    return hashlib.sha256(payload.encode()).hexdigest()[:8]


def folder_name(domain: str, task: str, algo: str, seed: int, identifier: str) -> str:
    return f"{domain}-{task}-{algo}-s{seed}-{identifier}"


def writable_out(out: str | Path) -> Path:
    """``out`` made if needed and checked writable (one error line if not)."""
    path = Path(out)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".write-test-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise HarnessError(f"output folder {str(out)!r} is not writable ({exc.strerror or exc})") from exc
    return path


class RunFolder:
    """One run folder. Make a new one with :meth:`create`, find an existing one with :meth:`open`."""

    def __init__(self, path: Path | str):
        self.path = Path(path)

    def __repr__(self) -> str:
        return f"RunFolder({str(self.path)!r})"

    # ------------------------------------------------------------------ making and finding
    @classmethod
    def create(cls, out: str | Path, name: str, config: Mapping[str, Any], *, exact: bool = False) -> RunFolder:
        """A new folder ``out/name`` holding ``config`` as config.json. Never an existing folder: without
        ``exact``, a taken name gets ``-2``, ``-3``, ...; with it, a taken name is an error."""
        out = writable_out(out)
        for k in range(1, 1000):
            candidate = out / (name if k == 1 else f"{name}-{k}")
            try:
                candidate.mkdir()
            except FileExistsError:
                if exact:
                    raise HarnessError(f"run folder {candidate} already exists") from None
                continue
            except OSError as exc:
                raise HarnessError(f"cannot create a run folder in {out}: {exc.strerror or exc}") from exc
            folder = cls(candidate)
            atomic_write_text(folder.path / CONFIG, json.dumps(config, indent=2, default=str) + "\n")
            return folder
        raise HarnessError(f"cannot find a free run folder name for {name} in {out}")

    @classmethod
    def open(cls, path: str | Path) -> RunFolder:
        """An existing run folder (config.json and metrics.csv), or one error line."""
        folder = cls(path)
        if not folder.path.is_dir() or not (folder.path / CONFIG).is_file() or not (folder.path / METRICS).is_file():
            raise HarnessError(f"{path} is not a run folder ({CONFIG} and {METRICS} expected)")
        return folder

    def remove(self) -> None:
        """Delete the folder (a run that never reached its first checkpoint has nothing to keep)."""
        import shutil

        shutil.rmtree(self.path)

    # ------------------------------------------------------------------ records
    def config(self) -> dict[str, Any]:
        """config.json, checked to have the shape a resume reads (one error line if not)."""
        path = self.path / CONFIG
        try:
            record = json.loads(path.read_text())
        except (OSError, ValueError) as exc:  # ValueError: bad JSON, or bytes that are not UTF-8
            raise HarnessError(f"{path} is not a valid run config ({type(exc).__name__}: {_one_line(exc)})") from None
        problem = config_problem(record)
        if problem:
            raise HarnessError(f"{path} is not a valid run config ({problem})")
        return record

    @property
    def finished(self) -> bool:
        return (self.path / SUMMARY).is_file()

    def summary(self) -> dict[str, Any]:
        return json.loads((self.path / SUMMARY).read_text())

    def write_summary(self, summary: Mapping[str, Any]) -> None:
        atomic_write_text(self.path / SUMMARY, json.dumps(jsonable(summary), indent=2) + "\n")

    def write_file(self, name: str, data: bytes) -> Path:
        """Any other artifact (a figure, an animation), atomically."""
        atomic_write_bytes(self.path / name, data)
        return self.path / name

    # ------------------------------------------------------------------ metrics.csv
    def start_metrics(self, columns: Sequence[str]) -> None:
        with open(self.path / METRICS, "w", newline="") as fh:
            csv.DictWriter(fh, list(columns)).writeheader()

    def append_metrics(self, columns: Sequence[str], row: Mapping[str, Any]) -> None:
        with open(self.path / METRICS, "a", newline="") as fh:
            csv.DictWriter(fh, list(columns), extrasaction="ignore").writerow(row)

    def keep_metrics(self, columns: Sequence[str], keep: int) -> list[dict[str, Any]]:
        """Cut metrics.csv back to its first ``keep`` rows (those a checkpoint had seen) and return them.
        The rows are checked first (numbers; empty cells only in an algorithm's own columns), so a bad file is
        refused untouched."""
        path = self.path / METRICS
        try:
            with open(path, newline="") as fh:
                reader = csv.DictReader(fh)
                rows = list(reader)
                header = list(reader.fieldnames or [])
        except (OSError, ValueError, csv.Error) as exc:  # ValueError: bytes that are not UTF-8
            raise HarnessError(f"{path} is not a readable metrics file ({type(exc).__name__}: "
                               f"{_one_line(exc)})") from None
        if len(rows) < keep:
            raise HarnessError(f"{path} has {len(rows)} rows but the checkpoint expects {keep}")
        rows = rows[:keep]
        missing = [c for c in BASE_COLUMNS if c not in header]
        if missing:
            raise HarnessError(f"{path} lacks the column(s) {', '.join(missing[:3])}")
        for number, row in enumerate(rows, 2):
            bad = [c for c in header if row.get(c) is None or (row[c] == "" and c in BASE_COLUMNS)
                   or (row[c] != "" and isinstance(_to_number(row[c]), str))]
            if bad or None in row:
                raise HarnessError(f"{path} line {number} is malformed (" + (f"column {bad[0]}: {row.get(bad[0])!r}"
                                   if bad else "more cells than columns") + ")")
        out = io.StringIO()
        writer = csv.DictWriter(out, list(columns), extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
        atomic_write_text(path, out.getvalue())
        return [{k: _to_number(v) for k, v in row.items()} for row in rows]

    # ------------------------------------------------------------------ checkpoints
    @property
    def last_checkpoint(self) -> Path:
        return self.path / CHECKPOINTS / LAST_CHECKPOINT

    def save_checkpoint(self, state: Mapping[str, Any], snapshot_step: int | None = None) -> None:
        """``state`` as checkpoints/last.pt, and as step_<N>.pt too when ``snapshot_step`` is given."""
        folder = self.path / CHECKPOINTS
        folder.mkdir(exist_ok=True)
        record = {"format": CHECKPOINT_FORMAT, **state}
        save_state(record, folder / LAST_CHECKPOINT)
        if snapshot_step is not None:
            save_state(record, folder / f"step_{snapshot_step:09d}.pt")

    def snapshots(self) -> dict[int, Path]:
        """The policy snapshots by step."""
        return {int(p.stem.split("_")[1]): p for p in sorted((self.path / CHECKPOINTS).glob("step_*.pt"))}

    # ------------------------------------------------------------------ the lock
    @contextlib.contextmanager
    def lock(self) -> Iterator[Path]:
        """Hold the folder for this process while training: a second process training into it (a resume
        of a run still going, two sweeps over one folder) would interleave its rows with the first's."""
        path = acquire_run_lock(self.path)
        try:
            yield path
        finally:
            path.unlink(missing_ok=True)


CONFIG_SHAPE: dict[str, tuple[type, ...]] = {
    "domain": (str,), "task": (str,), "algo": (str,), "train": (dict,), "algo_config": (dict,)}
"""config.json's keys a resume cannot do without, and their JSON types."""
CONFIG_OPTIONAL: dict[str, tuple[type, ...]] = {
    "demos": (dict, type(None)), "settings": (dict, type(None)), "command": (list, type(None))}


def config_problem(record: Any) -> str | None:
    """What is wrong with the shape of a config.json record (None if nothing): the values a resume reads."""
    if not isinstance(record, dict):
        return f"a JSON {type(record).__name__}, not an object"
    for key, types in CONFIG_SHAPE.items():
        if key not in record:
            return f"no {key!r}"
        if not isinstance(record[key], types):
            return f"{key!r} is a JSON {type(record[key]).__name__}"
    for key, types in CONFIG_OPTIONAL.items():
        if not isinstance(record.get(key), types):
            return f"{key!r} is a JSON {type(record[key]).__name__}"
    return None


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split())


def load_checkpoint(path: Path | str) -> dict[str, Any]:
    """A checkpoint written by :meth:`RunFolder.save_checkpoint`, or one HarnessError naming the problem."""
    state = load_state(path, "checkpoint")  # plain data only: never runs code from the file
    if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT or "algorithm" not in state:
        raise HarnessError(f"corrupt checkpoint {path}: not a hypo-bench checkpoint")
    return state


def acquire_run_lock(run_dir: Path) -> Path:
    """Take ``run_dir/train.lock``. A lock left by a process that is gone (killed) is taken over; one
    held by a live process, or by another host (which cannot be checked from here), is one error."""
    path = Path(run_dir) / RUN_LOCK
    me = {"pid": os.getpid(), "host": socket.gethostname()}
    for _ in range(2):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            try:
                holder = json.loads(path.read_text())
                pid, host = int(holder["pid"]), str(holder["host"])
            except (OSError, ValueError, KeyError, TypeError):
                pid, host = None, me["host"]  # unreadable: a process killed while writing it
            if pid is not None and (host != me["host"] or _process_alive(pid)):
                raise HarnessError(
                    f"{run_dir} is being trained by process {pid} on {host}: wait for it or stop it "
                    f"(if no such process runs, delete {path})") from None
            path.unlink(missing_ok=True)
            continue
        with os.fdopen(fd, "w") as fh:
            json.dump(me, fh)
        return path
    raise HarnessError(f"could not take {path}: another process took it at the same moment")


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's process
    return True


def summary_status(path: Path) -> str:
    """What a run folder's summary.json says of the run: ``diverged`` (its ``"diverged"`` record) or ``done``."""
    try:
        return "diverged" if json.loads((Path(path) / SUMMARY).read_text()).get("diverged") else "done"
    except (OSError, ValueError, AttributeError):
        return "done"


def summary_record(about: Mapping[str, Any], rows: Sequence[Mapping[str, Any]], *, total_steps: int,
                   rollout_size: int, wall_time_s: float, resumed_at: Sequence[int],
                   reseeded_at: Sequence[int]) -> dict[str, Any]:
    """summary.json from the run's description (``about``: domain, task, algo, seed, reward, online, budget,
    references, demos) and its evaluation rows. Without evaluations the scores are None."""
    tail = list(rows[-LAST_EVALUATIONS:])
    last = rows[-1] if rows else {}

    def mean(key: str) -> float | None:
        return float(np.mean([r[key] for r in tail])) if tail else None

    # The mean of the last evaluations, not the maximum: a maximum over ~50 noisy evaluations is biased
    # upward, and a single final evaluation swings.
    return {
        **{k: about[k] for k in ("domain", "task", "algo", "seed", "reward", "online", "budget")},
        "total_steps": total_steps,  # online runs stop after the rollout that reaches the budget
        "rollout_size": rollout_size,
        "wall_time_s": round(wall_time_s, 2),
        "steps_per_second": round(total_steps / wall_time_s, 1) if wall_time_s > 0 else math.nan,
        "final_dense_return": last.get("eval/dense_return"),
        "final_normalized_score": last.get("eval/normalized_score"),
        "final_success_rate": last.get("eval/success_rate"),
        "last_evaluations": len(tail),
        "last_dense_return": mean("eval/dense_return"),
        "last_normalized_score": mean("eval/normalized_score"),
        "last_success_rate": mean("eval/success_rate"),
        "references": about["references"],
        "demos": about["demos"],
        "evaluations": len(rows),
        "resumed_at": list(resumed_at),
        "reseeded_at": list(reseeded_at),
    }


def _to_number(value: str) -> float | int | str:
    try:
        f = float(value)
    except (TypeError, ValueError):
        return value
    return int(f) if f.is_integer() and "." not in value and "e" not in value.lower() else f
