"""What the tests need is what ``pip install -e ".[test]"`` installs.

A test that cannot import an optional package skips, and a skip checks nothing: every third-party
module the tests import (``importorskip`` included) must come with the core dependencies or the
``test`` extra. (Skips themselves fail the run unless allow-listed: see conftest.py.)
"""

from __future__ import annotations

import ast
import re
import sys
from importlib import metadata

from conftest import ROOT

FIRST_PARTY = {"hypo_bench", "domains", "agents", "conftest"}


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _name_and_extras(requirement: str) -> tuple[str, list[str]]:
    m = re.match(r"\s*([A-Za-z0-9][A-Za-z0-9._-]*)\s*(?:\[([^\]]*)\])?", requirement)
    return _norm(m.group(1)), [e.strip() for e in (m.group(2) or "").split(",") if e.strip()]


def _declared() -> set[str]:
    """Distributions of the core dependencies and of the ``test`` extra (with the project's own extras
    it names, ``hypo-bench[football,...]``), read from pyproject.toml."""
    try:
        import tomllib
    except ModuleNotFoundError:  # Python 3.10: the installed metadata (resolved the same way)
        reqs = metadata.requires("hypo-bench") or []
        extras = {"test"}
        chosen = []
        for r in reqs:
            spec, _, marker = r.partition(";")
            found = re.search(r'extra\s*==\s*"([^"]+)"', marker)
            chosen.append((spec, found.group(1) if found else None))
        for spec, extra in chosen:  # the extras the test extra pulls in
            name, sub = _name_and_extras(spec)
            if extra == "test" and name == "hypo-bench":
                extras |= set(sub)
        return {_name_and_extras(spec)[0] for spec, extra in chosen if extra is None or extra in extras}
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    optional = project["optional-dependencies"]
    names, todo, seen = set(), list(project["dependencies"]) + list(optional["test"]), set()
    while todo:
        name, extras = _name_and_extras(todo.pop())
        if name == _norm(project["name"]):
            for extra in set(extras) - seen:
                seen.add(extra)
                todo += optional[extra]
        else:
            names.add(name)
    return names


def _imported_modules() -> dict[str, str]:
    """Top-level modules imported (or importorskip'ed) by the test files -> the first file doing so."""
    found: dict[str, str] = {}
    for path in sorted((ROOT / "tests").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            elif (isinstance(node, ast.Call) and getattr(node.func, "attr", None) == "importorskip"
                  and node.args and isinstance(node.args[0], ast.Constant)):
                names = [node.args[0].value]
            for name in names:
                top = name.split(".")[0]
                if top not in sys.stdlib_module_names and top not in FIRST_PARTY and not top.startswith("test_"):
                    found.setdefault(top, path.name)
    return found


def test_the_test_extra_covers_every_import_of_the_tests():
    declared = _declared()
    providers = metadata.packages_distributions()
    missing = {}
    for module, where in _imported_modules().items():
        dists = {_norm(d) for d in providers.get(module, [])}
        if not dists & declared:
            missing[module] = (where, sorted(dists) or "not installed")
    assert not missing, f"tests import modules that neither the dependencies nor the test extra provide: {missing}"


def test_the_scan_sees_the_optional_imports():
    modules = _imported_modules()
    for name in ("pettingzoo", "pymavlink", "jsbsim", "pytest", "numpy"):
        assert name in modules, name
