"""``python -m hypo_bench.sweep``: a grid of runs on one machine (a process pool) or a Ray cluster.

    python -m hypo_bench.sweep --tasks mujoco/hopper,football --algos hypo,ppo --seeds 3 --out runs/x
    python -m hypo_bench.sweep --grid grid.toml --backend ray --address 10.0.0.5:6379
    python -m hypo_bench.sweep --preset quick

A grid is domains/tasks x algorithms x seeds x demo settings (dataset paths, episode counts) x the
values of ``--vary KEY=V1,V2`` (every combination), with ``--set KEY=VALUE`` shared by all. Every
run is planned by :func:`hypo_bench.plan.make_plan` (so a setting is typed and checked as on the
command line: the grid is validated before anything runs) and trained by
:func:`hypo_bench.plan.execute` into ``<out>/<domain>-<task>-<algo>-s<seed>-<id>``, the id
being that of its settings and demos. Started again, a sweep skips finished runs (``summary.json``),
resumes interrupted ones from their checkpoint, and retries a failed run ``--retries`` times before
reporting it (a diverged run is a result: recorded, never retried; exit 1 if a run failed, else 3 if one
diverged); ``<out>/sweep.json`` records every run's status. Backends: ``local`` (default: a
process pool of ``--workers`` processes, one torch thread per run; ``--workers 1`` runs in this
process) and ``ray`` (each run a Ray task asking ``--cpus-per-run`` CPUs; ``--address`` joins an
existing cluster, else a local Ray instance is started).
"""

from __future__ import annotations

import argparse
import concurrent.futures as futures
import json
import multiprocessing
import os
import signal
import socket
import sys
import threading
import time
import tomllib
from collections.abc import Callable
from pathlib import Path
from typing import Any

from agents.base import AlgorithmError
from domains.base import DomainError
from hypo_bench.config import parse_pairs
from hypo_bench.files import atomic_write_text
from hypo_bench.grids import GRID_KEYS, PRESETS, RunSpec, expand, validate
from hypo_bench.registry import HarnessError
from hypo_bench.rundir import RunFolder, summary_status

__all__ = ["GRID_KEYS", "PRESETS", "RunSpec", "expand", "validate", "run_one", "run_sweep", "main"]

# ------------------------------------------------------------------------------------------ one run
_active_run = threading.Event()
"""Set while this process trains a sweep's run (read by the pool workers' parent watch)."""
_orphaned = threading.Event()
"""Set by the parent watch when the sweep is gone: a run queued to this worker must not start."""


def running_marker(root: Path, name: str) -> Path:
    """The file that says run ``name`` left the queue and is training (a hidden file beside its folder)."""
    return Path(root) / f".{name}.running"


def stop_with_parent(parent_pid: int, poll_seconds: float = 1.0, grace_seconds: float = 120.0) -> None:
    """Pool-worker initializer: when the sweep process is gone, stop this worker.

    A killed sweep's workers otherwise train their runs to the end, unseen, holding the machine's
    cores. A worker in a run gets SIGTERM, which the training loop takes at its next update (the run
    resumes from its last checkpoint, saved at every evaluation, when the same sweep command is given
    again); then, or at once if idle, the worker exits, and a run the pool had already queued to it
    does not start.
    """

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(poll_seconds)
        _orphaned.set()
        if _active_run.is_set():
            os.kill(os.getpid(), signal.SIGTERM)
            deadline = time.monotonic() + grace_seconds
            while _active_run.is_set() and time.monotonic() < deadline:
                time.sleep(0.1)
        os._exit(1)

    threading.Thread(target=watch, name="stop-with-parent", daemon=True).start()


def run_one(spec_data: dict[str, Any], root: str) -> dict[str, Any]:
    """Train one run of a sweep into ``root``: skipped if finished, resumed if interrupted. Never raises:
    the outcome is returned (this runs in pool workers and Ray tasks)."""
    from hypo_bench.plan import create_folder, execute, resume_plan
    from hypo_bench.training import Diverged

    spec = RunSpec.from_dict(spec_data)
    run_dir = Path(root) / spec.name
    start = time.perf_counter()
    if _orphaned.is_set():  # the sweep is gone: the next sweep command runs what it had queued here
        os._exit(1)
    marker = running_marker(Path(root), spec.name)  # tells the sweep this run left the queue
    _active_run.set()
    try:
        if (run_dir / "summary.json").is_file():
            return {"name": spec.name, "status": summary_status(run_dir), "skipped": True, "seconds": 0.0}
        marker.touch()
        folder = RunFolder(run_dir)
        if folder.last_checkpoint.is_file():
            plan, state = resume_plan(folder, progress=False)
            execute(plan, folder, resume_state=state)
        else:
            if run_dir.exists():  # started but never reached its first checkpoint: nothing to keep
                folder.remove()
            plan = spec.plan()
            if plan.folder_name() != spec.name:
                raise HarnessError(f"run {spec.name} plans as {plan.folder_name()}")
            execute(plan, create_folder(plan, root, exact=True))
    except Diverged as exc:  # a result of its settings, not a crash: recorded, never retried
        return {"name": spec.name, "status": "diverged", "error": str(exc), "seconds": time.perf_counter() - start}
    except (HarnessError, DomainError, AlgorithmError, Exception) as exc:
        # A failed or crashed run must not take the sweep down: it is reported (and retried). Ctrl-C is
        # not caught: it stops the sweep (the run resumes from its checkpoint next time).
        return {"name": spec.name, "status": "failed", "error": f"{type(exc).__name__}: {exc}",
                "seconds": time.perf_counter() - start}
    finally:
        marker.unlink(missing_ok=True)
        _active_run.clear()
    return {"name": spec.name, "status": "done", "skipped": False, "seconds": time.perf_counter() - start}


# ------------------------------------------------------------------------------------------ the sweep
ENDED = ("done", "failed", "diverged")
"""How a run can end (diverged: its learner went non-finite, a result that is not retried)."""


class Progress:
    """One status line for the whole sweep, and ``sweep.json`` with every run's state."""

    def __init__(self, root: Path, specs: list[RunSpec], workers: int, quiet: bool = False):
        self.root, self.workers, self.quiet = root, workers, quiet
        self.status: dict[str, dict[str, Any]] = {s.name: {"status": "pending", "attempts": 0, "spec": s.to_dict()}
                                                  for s in specs}
        self.durations: list[float] = []
        self.start = time.perf_counter()

    def mark(self, name: str, **fields: Any) -> None:
        self.status[name].update(fields)
        self.write()

    def count(self, state: str) -> int:
        return sum(1 for v in self.status.values() if v["status"] == state)

    def refresh(self) -> None:
        """Queued runs a worker has started (its marker under ``.running``) become ``running``."""
        for name, v in self.status.items():
            if v["status"] == "queued" and running_marker(self.root, name).is_file():
                v["status"] = "running"

    def write(self) -> None:
        self.refresh()
        atomic_write_text(self.root / "sweep.json", json.dumps(
            {"runs": self.status, **{state: self.count(state) for state in ENDED}, "total": len(self.status)},
            indent=2, default=str) + "\n")

    def line(self) -> None:
        if self.quiet:
            return
        left = len(self.status) - sum(self.count(state) for state in ENDED)
        eta = ""
        if self.durations and left:
            eta = f", ETA {sum(self.durations) / len(self.durations) * left / max(1, self.workers) / 60:.0f} min"
        self.refresh()
        counts = ", ".join(f"{self.count(state)} {state}" for state in ("running", "queued", "failed", "diverged"))
        print(f"sweep: {self.count('done')}/{len(self.status)} done, {counts}{eta}", file=sys.stderr, flush=True)


def _ray_address_answers(address: str, timeout: float = 3.0) -> bool:
    host, _, port = address.removeprefix("ray://").rpartition(":")
    try:
        with socket.create_connection((host or "127.0.0.1", int(port)), timeout=timeout):
            return True
    except (OSError, ValueError):
        return False


def run_sweep(specs: list[RunSpec], root: Path, backend: str = "local", workers: int | None = None,
              retries: int = 1, address: str | None = None, cpus_per_run: float = 1.0,
              quiet: bool = False) -> dict[str, Any]:
    """Run ``specs`` into ``root``; returns the final ``sweep.json`` content."""
    root.mkdir(parents=True, exist_ok=True)
    for stale in root.glob(".*.running"):  # markers a killed sweep left behind
        stale.unlink(missing_ok=True)
    workers = workers or max(1, (os.cpu_count() or 1))
    progress = Progress(root, specs, workers, quiet)
    progress.write()
    queue = list(specs)
    attempts = {s.name: 0 for s in specs}

    def finished(spec: RunSpec, outcome: dict[str, Any]) -> bool:
        """Record an outcome; True if the run is to be tried again."""
        attempts[spec.name] += 1
        if outcome["status"] in ("done", "diverged"):
            progress.durations += [outcome["seconds"]] if not outcome.get("skipped") else []
            progress.mark(spec.name, status=outcome["status"], attempts=attempts[spec.name],
                          seconds=outcome["seconds"], skipped=outcome.get("skipped", False),
                          **({"error": outcome["error"]} if "error" in outcome else {}))
            progress.line()
            return False
        again = attempts[spec.name] <= retries
        progress.mark(spec.name, status="pending" if again else "failed", attempts=attempts[spec.name],
                      error=outcome.get("error"))
        if not quiet:
            print(f"sweep: {spec.name} failed ({outcome.get('error')})" + ("; retrying" if again else ""),
                  file=sys.stderr)
        progress.line()
        return again

    if backend == "local" and workers == 1:
        _run_here(queue, root, finished, progress)
    elif backend == "local":
        _run_pool(queue, root, finished, progress, workers)
    elif backend == "ray":
        _run_ray(queue, root, finished, progress, workers, address, cpus_per_run)
    else:
        raise HarnessError(f"unknown backend {backend!r} (valid: local, ray)")
    return json.loads((root / "sweep.json").read_text())


Finished = Callable[[RunSpec, dict[str, Any]], bool]
"""Records a run's outcome; True if the run is to be tried again."""


def _run_here(queue: list[RunSpec], root: Path, finished: Finished, progress: Progress) -> None:
    """One run after another in this process."""
    while queue:
        spec = queue.pop(0)
        progress.mark(spec.name, status="running")
        while finished(spec, run_one(spec.to_dict(), str(root))):
            progress.mark(spec.name, status="running")


def _run_pool(queue: list[RunSpec], root: Path, finished: Finished, progress: Progress, workers: int) -> None:
    """A pool of ``workers`` spawned processes (no forked torch or simulator state)."""
    context = multiprocessing.get_context("spawn")
    with futures.ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=stop_with_parent,
                                     initargs=(os.getpid(),)) as pool:
        pending = {}

        def submit(spec: RunSpec) -> None:
            try:
                pending[pool.submit(run_one, spec.to_dict(), str(root))] = spec
            except futures.process.BrokenProcessPool as exc:
                raise HarnessError(f"the process pool broke (a worker died: {exc}); run the same command "
                                   f"again to continue (finished runs are kept)") from exc
            progress.mark(spec.name, status="queued")

        for spec in queue:
            submit(spec)
        while pending:
            done, _ = futures.wait(pending, return_when=futures.FIRST_COMPLETED)
            for future in done:
                spec = pending.pop(future)
                try:
                    outcome = future.result()
                except Exception as exc:  # the worker process died
                    outcome = {"status": "failed", "error": f"{type(exc).__name__}: {exc}", "seconds": 0.0}
                if finished(spec, outcome):
                    submit(spec)


def _run_ray(queue: list[RunSpec], root: Path, finished: Finished, progress: Progress, workers: int,
             address: str | None, cpus_per_run: float) -> None:
    """Each run a Ray task on the cluster at ``address`` (none: a local Ray instance of ``workers`` CPUs)."""
    try:
        import ray
    except ImportError as exc:
        raise HarnessError("the ray backend needs Ray: pip install -e \".[sweep]\"") from exc
    if address and not _ray_address_answers(address):
        raise HarnessError(f"the Ray cluster at {address} does not answer")
    ray.init(address=address, num_cpus=None if address else workers, include_dashboard=False,
             logging_level="ERROR", log_to_driver=False)
    try:
        task = ray.remote(num_cpus=cpus_per_run)(run_one)
        pending = {}

        def submit(spec: RunSpec) -> None:
            pending[task.remote(spec.to_dict(), str(root.resolve()))] = spec
            progress.mark(spec.name, status="queued")

        for spec in queue:
            submit(spec)
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                spec = pending.pop(ref)
                try:
                    outcome = ray.get(ref)
                except Exception as exc:  # the task's worker died
                    outcome = {"status": "failed", "error": f"{type(exc).__name__}: {exc}", "seconds": 0.0}
                if finished(spec, outcome):
                    submit(spec)
    finally:
        ray.shutdown()


# ------------------------------------------------------------------------------------------ command line
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m hypo_bench.sweep", description=__doc__.split("\n\n")[0])
    p.add_argument("--grid", type=Path, help="a grid file (TOML; keys: " + ", ".join(sorted(GRID_KEYS)) + ")")
    p.add_argument("--preset", choices=sorted(PRESETS), help="a built-in grid")
    p.add_argument("--tasks", help="comma-separated domain[/task] list")
    p.add_argument("--algos", help="comma-separated algorithms")
    p.add_argument("--seeds", help="a count (3: seeds 0-2) or a comma-separated list")
    p.add_argument("--steps", type=float, help="budget of every run (default: each domain's)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="a setting shared by every run (as for hypo_bench.run)")
    p.add_argument("--vary", action="append", default=[], metavar="KEY=V1,V2",
                   help="a setting swept over its values (every combination with the other --vary)")
    p.add_argument("--demo-episodes", help="comma-separated demo episode counts")
    p.add_argument("--out", help="results root (default: runs/sweep, or the preset's runs/<preset>)")
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--workers", type=int, help="parallel runs (default: the machine's CPUs)")
    p.add_argument("--address", help="ray: address of an existing cluster (host:port)")
    p.add_argument("--cpus-per-run", type=float, default=1.0, help="ray: CPUs each run asks for (default 1)")
    p.add_argument("--retries", type=int, default=None, help="tries after a failure before reporting it (default 1)")
    p.add_argument("--dry-run", action="store_true", help="list the runs and exit")
    return p


def grid_from_args(args: argparse.Namespace) -> dict[str, Any]:
    grid: dict[str, Any] = {}
    if args.preset:
        grid.update(json.loads(json.dumps(PRESETS[args.preset])))
    if args.grid:
        try:
            grid.update(tomllib.loads(args.grid.read_text()))
        except (OSError, ValueError) as exc:  # ValueError: bad TOML (TOMLDecodeError), or bytes that are not UTF-8
            raise HarnessError(f"cannot read grid file {args.grid}: {' '.join(str(exc).split())}") from exc
    if args.tasks:
        grid["tasks"] = [t.strip() for t in args.tasks.split(",") if t.strip()]
    if args.algos:
        grid["algos"] = [a.strip() for a in args.algos.split(",") if a.strip()]
    if args.seeds:
        try:
            grid["seeds"] = int(args.seeds) if "," not in args.seeds else [int(s) for s in args.seeds.split(",")]
        except ValueError as exc:
            raise HarnessError(f"--seeds: a count or a comma-separated list of integers, got {args.seeds!r}") from exc
    if args.steps is not None:
        grid["steps"] = int(args.steps)
    if args.demo_episodes:
        grid["demo_episodes"] = [int(n) for n in args.demo_episodes.split(",")]
    if not isinstance(grid.get("settings", {}), dict) or not isinstance(grid.get("vary", {}), dict):
        raise HarnessError("grid keys 'settings' and 'vary' must be tables (key = value)")
    grid.setdefault("settings", {}).update(parse_pairs(args.overrides))
    for pair in args.vary:
        if "=" not in pair:
            raise HarnessError(f"--vary expects KEY=V1,V2, got {pair!r}")
        key, values = pair.split("=", 1)
        grid.setdefault("vary", {})[key.strip()] = [v.strip() for v in values.split(",")]
    if args.out:
        grid["out"] = args.out
    if args.retries is not None:
        grid["retries"] = args.retries
    return grid


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        grid = grid_from_args(args)
        specs = expand(grid)
        root = Path(grid.get("out") or "runs/sweep")
        if args.dry_run:
            print("\n".join(s.name for s in specs))
            return 0
        validate(specs)
        retries = grid.get("retries", 1)
        if not isinstance(retries, int) or retries < 0:
            raise HarnessError(f"retries must be a non-negative integer, got {retries!r}")
        status = run_sweep(specs, root, args.backend, args.workers, retries, args.address, args.cpus_per_run)
    except HarnessError as exc:
        print(f"hypo_bench.sweep: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("\nhypo_bench.sweep: interrupted; run the same command again to continue", file=sys.stderr)
        return 130
    ended = {state: [name for name, v in status["runs"].items() if v["status"] == state] for state in ENDED}
    print(f"sweep: {status['done']} of {status['total']} runs done in {root}"
          + "".join(f"; {state}: {', '.join(names)}" for state, names in ended.items() if names and state != "done"))
    return 1 if ended["failed"] else 3 if ended["diverged"] else 0


if __name__ == "__main__":
    # Run by `python -m`, this file is `__main__`, and Ray's cloudpickle would copy the remote function
    # `run_one` by value with this module's globals (threading.Event cannot be pickled). The imported
    # module runs instead, so every function a worker receives pickles by reference to hypo_bench.sweep.
    from hypo_bench import sweep as _sweep

    sys.exit(_sweep.main())
