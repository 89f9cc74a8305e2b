"""Count what hostile input does to the UAV domain: the figures of docs/reliability.md.

    python benchmarks/hostile_inputs.py              # as many examples as the thorough profile

``--all-tasks-actions``: only actions, to every registered task (tests/test_env_hostile.py's strategy; the
UAV on its kinematic backend), counting also actions stepped although invalid, valid ones refused, clips
not counted in ``info["action_clip_count"]`` and MuJoCo simulations reset mid-episode.

Draws inputs from the strategies of tests/test_uav_hostile.py (MAVLink messages of every common-dialect
type with any field values, raw and corrupted datagrams to the served vehicle, any action to the env)
and counts, per surface, the inputs tried, the ones that raised (for the served vehicle: what would end
the server), the ones that broke a rule of the tests (a state change no valid command makes, non-finite
telemetry or observations) and handler failures caught by the vehicle. Unlike the tests it does not stop
at the first problem, so it runs on older code too (that is how the "before" column was made).
"""

from __future__ import annotations

import argparse
import json
import math
import socket
import sys
import warnings
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import numpy as np  # noqa: E402
import test_env_hostile as e  # noqa: E402
import test_uav_hostile as t  # noqa: E402
from conftest import free_port  # noqa: E402
from hypothesis import HealthCheck, Phase, given, seed, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from domains.base import DomainError  # noqa: E402


def _run(strategy, examples: int, body) -> None:
    """Call ``body`` on ``examples`` drawn values (no shrinking: body never raises)."""

    @seed(0)
    @settings(max_examples=examples, deadline=None, database=None, phases=[Phase.generate],
              suppress_health_check=list(HealthCheck))
    @given(strategy)
    def run(value):
        body(value)

    run()


def mavlink(examples: int) -> Counter:
    c: Counter = Counter()

    def body(args):
        start, messages = args
        ap = t.vehicle(start)
        for sent in messages:
            c["messages"] += 1
            c["handled types" if sent.get_type() in t.HANDLED_TYPES else "other types"] += 1
            data = t.frame(sent)
            msg = t.M.MAVLink(None).decode(bytearray(data))
            before = t.state(ap)
            try:
                replies = ap.receive_bytes(data, datagram=True)
            except Exception as exc:
                c[f"raised {type(exc).__name__}"] += 1
                return  # in the served vehicle this ended the server
            try:
                t.check_replies(msg, replies)
            except AssertionError:
                c["reply not as ArduPilot's"] += 1
            try:
                t.check_transition(before, msg, t.state(ap), ap.backend.yaw)
            except AssertionError:
                c["state changed by an invalid message"] += 1
            for _ in range(5):
                ap.advance(0.02, 1)
            try:
                t.assert_finite_telemetry(ap)
            except AssertionError:
                c["non-finite telemetry"] += 1
        c["handler failures caught"] += getattr(ap, "failures", 0)

    _run(st.tuples(st.sampled_from(sorted(t.STARTS)), st.lists(t.ANY_MESSAGE, min_size=1, max_size=6)),
         examples, body)
    return c


def served(examples: int, backend: str) -> Counter:
    c: Counter = Counter()
    holder: dict = {}

    def fresh():
        from domains.uav.serve import VehicleServer

        if "server" in holder:
            c["crashes reported and recovered (STATUSTEXT crashed)"] += holder["server"].crashes
            holder["server"].close()
        holder["server"] = VehicleServer("127.0.0.1", free_port(), backend=backend)

    fresh()
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.bind(("127.0.0.1", 0))

    def body(args):
        flying, datagrams = args
        if flying:
            try:
                t.take_off(holder["server"], client)
            except Exception as exc:
                c[f"take-off raised {type(exc).__name__}"] += 1
                fresh()
        for data in datagrams:
            server = holder["server"]
            c["datagrams"] += 1
            client.sendto(data, server.sock.getsockname())
            try:
                server._receive()
                for _ in range(3):
                    server._tick()
            except Exception as exc:
                c[f"raised {type(exc).__name__} (server ended)"] += 1
                fresh()  # count on with a new server
                continue
            try:
                t.assert_finite_telemetry(server.autopilot)
            except AssertionError:
                c["non-finite telemetry"] += 1
        server = holder["server"]
        c["handler failures caught"] += getattr(server.autopilot, "failures", 0) + getattr(server, "failures", 0)
        if hasattr(server.autopilot, "failures"):
            server.autopilot.failures = 0
            server.failures = 0

    try:
        _run(st.tuples(st.booleans(), st.lists(t.DATAGRAM, min_size=1, max_size=8)), examples, body)
    finally:
        client.close()
        c["crashes reported and recovered (STATUSTEXT crashed)"] += holder["server"].crashes
        holder["server"].close()
    return c


def actions(examples: int, task: str, backend: str) -> Counter:
    c: Counter = Counter()
    env = t.DOMAIN.make(task, reward="dense", backend=backend)

    def body(values):
        env.reset(seed=0)
        for action in values:
            c["actions"] += 1
            try:
                obs, reward, terminated, truncated, _ = env.step(action)
            except DomainError:
                c["refused (DomainError, one line)"] += 1
                continue
            except Exception as exc:
                c[f"raised {type(exc).__name__}"] += 1
                env.reset(seed=0)
                continue
            if not (np.all(np.isfinite(obs)) and math.isfinite(reward)):
                c["non-finite observation or reward"] += 1
            if terminated or truncated:
                env.reset(seed=0)

    try:
        _run(st.lists(t.ACTIONS, min_size=1, max_size=8), examples, body)
    finally:
        env.close()
    return c


def task_actions(examples: int, domain: str, task: str) -> Counter:
    """Any action to one registered task (tests/test_env_hostile.py's strategy and rules)."""
    c: Counter = Counter()
    env = e.make(domain, task)
    space = env.action_space
    data = getattr(env.unwrapped, "data", None)  # MuJoCo's: a reset mid-episode sets its time back

    def body(values):
        env.reset(seed=0)
        clips = 0
        for action in values:
            c["actions"] += 1
            time = data.time if data is not None else None
            try:
                obs, reward, terminated, truncated, info = env.step(action)
            except DomainError:
                c["refused (DomainError, one line)"] += 1
                if e.accepted(space, action):
                    c["refused although valid"] += 1
                continue
            except Exception as exc:
                c[f"raised {type(exc).__name__}"] += 1
                env.reset(seed=0)
                clips = 0
                continue
            if not e.accepted(space, action):
                c["stepped with an invalid action"] += 1  # the UAV reads any 3 numbers (tests/test_env_hostile.py)
            try:
                clipped = e.clipped(space, action)
            except (TypeError, ValueError):  # not numbers at all
                clipped = False
            clips += clipped
            c["clipped"] += clipped
            if not (np.all(np.isfinite(obs)) and math.isfinite(reward)):
                c["non-finite observation or reward"] += 1
            if info.get(e.ACTION_CLIP_COUNT) != clips:
                c["clip count missing or wrong"] += 1
            if time is not None and data.time < time:
                c["simulation reset mid-episode"] += 1
            if terminated or truncated:
                env.reset(seed=0)
                clips = 0

    try:
        _run(st.data(), examples,
             lambda d: body(d.draw(st.lists(e.hostile_actions(space), min_size=1, max_size=6))))
    finally:
        env.close()
    return c


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    thorough = settings.get_profile("thorough").max_examples  # the tests' long profile (tests/conftest.py)
    parser.add_argument("--examples", type=int, default=thorough,
                        help=f"examples per surface, a few inputs each (default {thorough}: the thorough profile)")
    parser.add_argument("--jsbsim-examples", type=int, default=None, help="examples on JSBSim (default: --examples)")
    parser.add_argument("--all-tasks-actions", action="store_true",
                        help="only the env-action surface, on every registered task (tests/test_env_hostile.py)")
    parser.add_argument("--tasks", default=None, help="with --all-tasks-actions: only these (domain/task,...)")
    args = parser.parse_args()
    if args.all_tasks_actions:
        warnings.simplefilter("ignore")
        chosen = None if args.tasks is None else set(args.tasks.split(","))
        for d, k in e.TASKS:  # one line per task as it finishes
            if chosen is not None and f"{d}/{k}" not in chosen:
                continue
            print(json.dumps({f"env actions, {d}/{k}": dict(sorted(task_actions(args.examples, d, k).items()))}),
                  flush=True)
        return 0
    slow = args.jsbsim_examples if args.jsbsim_examples is not None else args.examples
    warnings.simplefilter("ignore")
    out = {"MAVLink messages (autopilot)": mavlink(args.examples),
           "served vehicle, kinematic": served(args.examples, "kinematic"),
           "served vehicle, jsbsim": served(slow, "jsbsim"),
           "env actions, corridor kinematic": actions(args.examples, "corridor", "kinematic"),
           "env actions, corridor-random kinematic": actions(args.examples, "corridor-random", "kinematic"),
           "env actions, corridor jsbsim": actions(slow, "corridor", "jsbsim")}
    print(json.dumps({k: dict(sorted(v.items())) for k, v in out.items()}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
