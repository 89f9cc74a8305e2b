"""``python -m MODULE ARGS`` for the tests, without paying the interpreter's start and the imports each time.

Most CLI tests are short: a wrong name, a corrupt file, a 256-step run. Each used to start a fresh interpreter
that spent about 4 s importing torch, MuJoCo and the harness before its first line. Here one server process
per test worker imports the harness's entry modules once and then, for each call, forks a child that does
what ``python -m MODULE ARGS`` does after start-up: a fresh ``__main__`` run of the module (``runpy``, as
``-m`` uses), its own working directory, standard streams to files, a freshly seeded numpy legacy generator,
and at exit the atexit handlers and the wait for non-daemon threads.

What a fork shares that fresh interpreters would not: the hash seed (string hashing, set order). Tests that
compare two processes' numbers for equality therefore ask for fresh interpreters (``run_cli(fresh=True)``),
and ``HYPO_TEST_FRESH_PROCESSES=1`` makes every call one.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

# What the CLIs the tests call import at their top (a fork of a process that imported them starts past that).
ENTRY_MODULES = ("hypo_bench.run", "hypo_bench.demos", "hypo_bench.report", "hypo_bench.sweep")


def _child(request: dict, conn: socket.socket) -> None:
    """In the forked child: become ``python -m module args`` and never return."""
    code = 1
    try:
        conn.close()
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        for fd, path in ((1, request["stdout"]), (2, request["stderr"])):
            target = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
            os.dup2(target, fd)
            os.close(target)
        os.chdir(request["cwd"])
        sys.path[0] = os.getcwd()  # what `-m` puts first
        os.environ.clear()
        os.environ.update(request["env"])
        import numpy as np

        np.random.seed()  # (random reseeds itself at a fork; numpy's legacy generator does not)
        code = _run_module(request["module"], request["args"])
    finally:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        finally:
            os._exit(code)


def _run_module(module: str, args: list[str]) -> int:
    import atexit
    import runpy
    import threading
    import traceback

    # Run as a fresh __main__, not the server's imported copy; and as in a fresh process, the module is not yet
    # an attribute of its package (else `from package import module` would find the server's copy).
    sys.modules.pop(module, None)
    package, _, name = module.rpartition(".")
    if package and hasattr(sys.modules.get(package), name):
        delattr(sys.modules[package], name)
    sys.argv = [module, *args]  # runpy replaces argv[0] with the module's file, as `-m` does
    try:
        runpy.run_module(module, run_name="__main__", alter_sys=True)
        code = 0
    except SystemExit as stop:
        if stop.code is None:
            code = 0
        elif isinstance(stop.code, int):
            code = stop.code
        else:
            print(stop.code, file=sys.stderr)
            code = 1
    except BaseException:  # noqa: BLE001  (the interpreter prints any uncaught exception and exits 1)
        traceback.print_exc()
        code = 1
    threading._shutdown()  # the interpreter waits for non-daemon threads at exit
    atexit._run_exitfuncs()
    return code


def serve(fd: int) -> None:
    """The server's loop: one JSON request per line on the socket ``fd``; answers the child's pid, then its code."""
    import importlib

    for name in ENTRY_MODULES:
        importlib.import_module(name)
    conn = socket.socket(fileno=fd)
    reader = conn.makefile("r")
    for line in reader:
        request = json.loads(line)
        pid = os.fork()
        if pid == 0:
            _child(request, conn)
        conn.sendall((json.dumps({"pid": pid}) + "\n").encode())
        _, status = os.waitpid(pid, 0)
        conn.sendall((json.dumps({"returncode": os.waitstatus_to_exitcode(status)}) + "\n").encode())


def _lasting(env: dict[str, str]) -> dict[str, str]:
    """The environment but pytest's per-test variables (the child gets those; the server needs not restart)."""
    return {k: v for k, v in env.items() if not k.startswith("PYTEST_")}


class ForkServer:
    """The test worker's side: starts the server on first use, one call at a time."""

    def __init__(self) -> None:
        self._proc: subprocess.Popen | None = None
        self._conn: socket.socket | None = None
        self._reader = None
        self._env: dict[str, str] = {}

    def _start(self, env: dict[str, str]) -> None:
        ours, theirs = socket.socketpair()
        code = f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r}); import forkserver; " \
               f"forkserver.serve({theirs.fileno()})"
        self._proc = subprocess.Popen([sys.executable, "-c", code], pass_fds=[theirs.fileno()], env=env,
                                      stdin=subprocess.DEVNULL)
        theirs.close()
        self._conn, self._reader = ours, ours.makefile("r")
        self._env = env

    def run(self, module: str, args: list[str], cwd: str, env: dict[str, str],
            timeout: float) -> subprocess.CompletedProcess:
        if self._proc is None or self._proc.poll() is not None or _lasting(env) != _lasting(self._env):
            self.close()
            self._start(env)
        argv = [sys.executable, "-m", module, *args]
        with tempfile.TemporaryDirectory(prefix="forkserver-") as tmp:
            out, err = Path(tmp, "stdout"), Path(tmp, "stderr")
            request = {"module": module, "args": list(args), "cwd": cwd, "env": env,
                       "stdout": str(out), "stderr": str(err)}
            self._conn.settimeout(None)
            self._conn.sendall((json.dumps(request) + "\n").encode())
            pid = json.loads(self._reader.readline())["pid"]
            self._conn.settimeout(timeout)
            try:
                returncode = json.loads(self._reader.readline())["returncode"]
            except TimeoutError:
                os.kill(pid, signal.SIGKILL)
                self.close()
                raise subprocess.TimeoutExpired(argv, timeout) from None
            stdout = out.read_text(errors="replace")
            stderr = err.read_text(errors="replace")
        return subprocess.CompletedProcess(argv, returncode, stdout, stderr)

    def close(self) -> None:
        if self._conn is not None:
            self._conn.close()
            self._conn = None
        if self._proc is not None:
            try:
                self._proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._proc.kill()
            self._proc = None
