"""The tests' fork server (tests/forkserver.py) gives what a fresh ``python -m`` gives."""

from __future__ import annotations

import json

import pytest
from conftest import run_cli

PROBE = '''
import atexit, json, os, random, sys
import numpy as np
atexit.register(lambda: print("atexit ran"))
print(json.dumps({"name": __name__, "argv": sys.argv, "cwd": os.getcwd(), "path0": sys.path[0],
                  "random": random.random(), "numpy": float(np.random.random())}))
what = sys.argv[1]
if what == "raise":
    raise ValueError("raised here")
if what == "message":
    sys.exit("a message")
if what == "code":
    sys.exit(7)
'''


@pytest.fixture
def probe(tmp_path):
    (tmp_path / "probe_module.py").write_text(PROBE)
    return tmp_path


def _call(probe, what, fresh):
    proc = run_cli(what, module="probe_module", cwd=probe, fresh=fresh)
    first, *rest = proc.stdout.splitlines()
    return proc, json.loads(first), rest


@pytest.mark.parametrize("what, returncode, said", [("ok", 0, None), ("raise", 1, "ValueError: raised here"),
                                                    ("message", 1, "a message"), ("code", 7, None)])
def test_a_forked_call_is_a_fresh_one(probe, what, returncode, said):
    forked, seen, rest = _call(probe, what, fresh=False)
    fresh, seen_fresh, rest_fresh = _call(probe, what, fresh=True)
    assert forked.returncode == fresh.returncode == returncode
    assert rest == rest_fresh == ["atexit ran"]
    for key in ("name", "argv", "cwd", "path0"):
        assert seen[key] == seen_fresh[key], key
    assert seen["name"] == "__main__" and seen["argv"] == [str(probe / "probe_module.py"), what]
    if said:
        assert said in forked.stderr.splitlines()[-1] and said in fresh.stderr.splitlines()[-1]
    else:
        assert forked.stderr == fresh.stderr == ""


def test_each_forked_call_draws_fresh_random_numbers(probe):
    first, second = (_call(probe, "ok", fresh=False)[1] for _ in range(2))
    assert first["random"] != second["random"] and first["numpy"] != second["numpy"]


def test_the_clis_answers_are_the_same_forked(tmp_path):
    for args in (["--list"], ["--domain", "chess", "--out", str(tmp_path)]):
        forked, fresh = run_cli(*args), run_cli(*args, fresh=True)
        assert (forked.returncode, forked.stdout, forked.stderr) == (fresh.returncode, fresh.stdout, fresh.stderr)
