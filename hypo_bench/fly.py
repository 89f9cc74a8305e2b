"""``python -m hypo_bench.fly``: fly a trained UAV policy against a MAVLink vehicle.

    python -m domains.uav.serve --listen udpin:127.0.0.1:14560 &        # or any MAVLink vehicle / SITL
    python -m hypo_bench.fly --run runs/uav-corridor-hypo-s0-... --connect udpout:127.0.0.1:14560

Reads the run's ``config.json`` (task and env config: action scaling, range fan, agent step) and
its policy (``checkpoints/last.pt``, or ``--checkpoint``), waits for the vehicle's heartbeat, takes
GUIDED mode, arms, takes off to the course's start altitude, then every agent step builds the
env's observation from the vehicle's LOCAL_POSITION_NED telemetry and the course geometry, asks
the policy (deterministic) for an action and streams it as a SET_POSITION_TARGET_LOCAL_NED
velocity setpoint. Gates are reported as they are passed. The flight ends on the goal, a crash
(the vehicle's ``crashed`` STATUSTEXT or the course geometry), the floor, flying back past the
start, the task's time limit (its ``max_steps`` agent steps), ``--max-seconds`` wall seconds, or a
lost link (no telemetry for ``--timeout`` s). The last line is the report::

    flight: goal after 61 steps (15.3 s wall); gates passed 5/5

``--speedup`` is the vehicle's sim-time factor (``domains.uav.serve --speedup``): setpoints are
streamed every ``agent_dt / speedup`` wall seconds. Bad input (not a run folder, not a UAV run,
a task without a fixed course, a bad connection string, no heartbeat, a refused command) gives
one error line on stderr and exit code 2; a link lost mid-flight gives one line and exit code 1.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

EXIT_BAD_INPUT = 2
EXIT_LINK_LOST = 1


class FlyError(Exception):
    """Bad input or an unusable vehicle: one line on stderr, exit code 2."""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m hypo_bench.fly", description=__doc__.split("\n\n")[0])
    p.add_argument("--run", required=True, metavar="RUN_DIR", help="a UAV run folder (python -m hypo_bench.run)")
    p.add_argument("--connect", default="udpout:127.0.0.1:14560",
                   help="pymavlink connection string of the vehicle (default udpout:127.0.0.1:14560)")
    p.add_argument("--checkpoint", default=None, help="policy file (default RUN_DIR/checkpoints/last.pt)")
    p.add_argument("--timeout", type=float, default=5.0,
                   help="seconds to wait for a heartbeat, a command's ACK, or telemetry (default 5)")
    p.add_argument("--max-seconds", type=float, default=None, help="end the flight after this many wall seconds")
    p.add_argument("--speedup", type=float, default=1.0, help="the vehicle's sim-time factor (default 1)")
    p.add_argument("--quiet", action="store_true", help="print only the final report line")
    return p


def load_run(run_dir: Path) -> dict[str, Any]:
    """The run's config.json, checked to be a UAV run."""
    cfg_path = run_dir / "config.json"
    if not run_dir.is_dir() or not cfg_path.is_file():
        raise FlyError(f"{run_dir} is not a run folder (config.json expected)")
    try:
        record = json.loads(cfg_path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise FlyError(f"{cfg_path} is not a valid run config ({exc})") from None
    if not isinstance(record, dict) or record.get("domain") != "uav":
        domain = record.get("domain") if isinstance(record, dict) else None
        raise FlyError(f"{run_dir} is a {domain!r} run, not a uav run")
    return record


def uav_config(record: dict[str, Any]):
    from domains.base import DomainError
    from domains.uav.config import make_config

    env_config = dict((record.get("train") or {}).get("env_config") or {})
    env_config.pop("render_mode", None)
    task = record.get("task") or "corridor"
    try:
        cfg = make_config(task=task, **env_config)
    except (DomainError, TypeError) as exc:
        raise FlyError(f"bad env config in the run: {exc}") from None
    if cfg.task != "corridor":
        raise FlyError(f"task {cfg.task!r} draws its course per episode; fly needs the fixed course (corridor)")
    return cfg


def load_run_policy(run_dir: Path, checkpoint: str | None, obs_size: int):
    from hypo_bench.policies import load_policy
    from hypo_bench.registry import HarnessError

    path = Path(checkpoint) if checkpoint else run_dir / "checkpoints" / "last.pt"
    if not path.is_file():
        raise FlyError(f"no policy at {path} (has the run written a checkpoint?)")
    try:
        policy = load_policy(path)
    except (HarnessError, KeyError, TypeError, RuntimeError) as exc:
        raise FlyError(f"cannot load the policy {path}: {exc}") from None
    shape = getattr(getattr(policy, "observation_space", None), "shape", None)
    if shape is not None and tuple(shape) != (obs_size,):
        raise FlyError(f"the policy expects observations of shape {tuple(shape)}, the course gives ({obs_size},)")
    return policy


def fly(args: argparse.Namespace) -> int:
    from domains.uav.link import LinkError, MavlinkVehicleClient

    if not (args.timeout > 0 and math.isfinite(args.timeout)):
        raise FlyError(f"--timeout must be positive, got {args.timeout}")
    if not (args.speedup > 0 and math.isfinite(args.speedup)):
        raise FlyError(f"--speedup must be positive, got {args.speedup}")
    if args.max_seconds is not None and not args.max_seconds > 0:
        raise FlyError(f"--max-seconds must be positive, got {args.max_seconds}")
    run_dir = Path(args.run)
    record = load_run(run_dir)
    cfg = uav_config(record)
    say = (lambda *a: None) if args.quiet else (lambda *a: print(*a, flush=True))
    try:
        vehicle = MavlinkVehicleClient(args.connect, task=cfg.task, config=cfg, timeout=args.timeout,
                                       speedup=args.speedup)
    except LinkError as exc:
        raise FlyError(str(exc)) from None
    except Exception as exc:  # pymavlink raises assorted errors on a bad connection string
        raise FlyError(f"cannot open MAVLink connection {args.connect!r}: {exc}") from None
    with vehicle:
        policy = load_run_policy(run_dir, args.checkpoint, vehicle.builder.size)
        n_gates = len(vehicle.course.gates)
        try:
            vehicle.wait_heartbeat(args.timeout)
            say(f"vehicle: system {vehicle.target_system}, component {vehicle.target_component}")
            vehicle.set_mode("GUIDED")
            vehicle.arm()
            vehicle.takeoff(vehicle.course.start[2])
        except LinkError as exc:
            raise FlyError(str(exc)) from None
        say(f"airborne at {vehicle.position[2]:.2f} m; flying {cfg.task} ({cfg.backend} run, "
            f"{cfg.agent_dt:g} s steps, speedup {args.speedup:g})")
        start = time.monotonic()
        steps = 0
        gates = vehicle.gates_passed
        reason = None
        try:
            obs = vehicle.observation()
            while True:
                action = policy.act(np.asarray(obs, dtype=np.float32)[None], deterministic=True)[0]
                vehicle.send_action(np.asarray(action, dtype=np.float64).reshape(-1)[:3])
                obs = vehicle.step_wait(cfg.agent_dt)
                steps += 1
                while gates < vehicle.gates_passed:
                    gates += 1
                    say(f"gate {gates}/{n_gates} at {vehicle.course.gates[gates - 1]:g} m (step {steps})")
                if vehicle.done:
                    reason = vehicle.end_reason
                    break
                if steps >= cfg.max_steps:
                    reason = "time_limit"
                    break
                if args.max_seconds is not None and time.monotonic() - start >= args.max_seconds:
                    reason = "max_seconds"
                    break
        except KeyboardInterrupt:
            reason = "interrupted"
        wall = time.monotonic() - start
        if reason == "link_lost":
            print(f"hypo_bench.fly: lost the link: no telemetry for {args.timeout:g} s "
                  f"(after {steps} steps; gates passed {vehicle.gates_passed}/{n_gates})", file=sys.stderr)
            return EXIT_LINK_LOST
        if reason in ("goal", "time_limit", "max_seconds", "interrupted"):
            try:  # best effort: stop and land; a crashed vehicle has already disarmed itself
                vehicle.send_velocity(0.0, 0.0, 0.0)
                vehicle.land()
            except LinkError:
                pass
        print(f"flight: {reason} after {steps} steps ({wall:.1f} s wall); "
              f"gates passed {vehicle.gates_passed}/{n_gates}", flush=True)
    return 130 if reason == "interrupted" else 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return fly(args)
    except FlyError as exc:
        print(f"hypo_bench.fly: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
