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
from pathlib import Path

from conftest import ROOT

FIRST_PARTY = {"hypo_bench", "domains", "agents"} | {p.stem for p in Path(__file__).parent.glob("*.py")}
OUTSIDE_TEST_EXTRA = {"gfootball": "grf"}
"""Modules the tests import only with ``importorskip`` although the test extra does not install them, and
the extra that does: the real GRF engine builds from its source against system packages
(docker/install-grf.sh), which ``pip install -e ".[test]"`` cannot do on a fresh machine; its skip is
allow-listed in tests/allowed_skips.txt."""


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
        if module in OUTSIDE_TEST_EXTRA:
            continue
        dists = {_norm(d) for d in providers.get(module, [])}
        if not dists & declared:
            missing[module] = (where, sorted(dists) or "not installed")
    assert not missing, f"tests import modules that neither the dependencies nor the test extra provide: {missing}"


def _extra_closure(optional: dict[str, list[str]], extra: str, project: str = "hypo-bench") -> set[str]:
    """The distributions an extra installs, through the project's own extras it names."""
    names, todo, seen = set(), list(optional[extra]), {extra}
    while todo:
        name, extras = _name_and_extras(todo.pop())
        if name == project:
            for sub in set(extras) - seen:
                seen.add(sub)
                todo += optional[sub]
        else:
            names.add(name)
    return names


def test_the_grf_extra_stays_out_of_all_and_test():
    # The README's two commands must work on a fresh machine, and the GRF engine needs system packages and
    # a source build: its extra is installed by docker/install-grf.sh only.
    import tomllib

    optional = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    grf = _extra_closure(optional, "grf")
    assert {"gfootball", "gym"} <= grf
    assert any(r.startswith("gfootball==2.10.2") for r in optional["grf"])
    assert any(r.startswith("gym==0.25.2") for r in optional["grf"])
    for extra in ("all", "test"):
        assert not {"gfootball", "gym"} & _extra_closure(optional, extra), extra
        assert all("grf" not in _name_and_extras(r)[1] for r in optional[extra]), extra
    assert set(OUTSIDE_TEST_EXTRA.values()) <= set(optional)
    script = (ROOT / "docker" / "install-grf.sh").read_text()
    assert "[grf]" in script and "--no-build-isolation" in script and "gfootball==$GRF_VERSION" in script


def test_the_scan_sees_the_optional_imports():
    modules = _imported_modules()
    for name in ("pettingzoo", "pymavlink", "jsbsim", "pytest", "numpy"):
        assert name in modules, name


# ------------------------------------------------------------------------------------------ the image
DOCKERFILE = ROOT / "docker" / "Dockerfile"


def _readme_main_job() -> list[str]:
    """The README's first command: `pip install torch==X && pip install -e ".[all]" && python -m ...`."""
    text = (ROOT / "README.md").read_text()
    line = next(x for x in text.splitlines() if x.startswith("pip install torch==") and "[all]" in x)
    return [part.strip() for part in line.split("&&")]


def _readme_test_command() -> list[str]:
    """The README's test command: `pip install torch==X && pip install -e ".[test]" && ruff check . && ...`."""
    text = (ROOT / "README.md").read_text()
    line = next(x for x in text.splitlines() if x.startswith("pip install torch==") and "[test]" in x)
    return [part.strip() for part in line.split("&&")]


def test_ci_runs_the_readme_test_command_in_its_order():
    # .ci/run is "the README's install and test": every step of the README's command, in order, is a
    # command of the script (which adds only quiet flags, python -m, and pytest's log and cache options).
    steps = []
    for line in (ROOT / ".ci" / "run").read_text().splitlines():
        line = line.strip()
        if line and not line.startswith(("#", "set ", "cd ", "VENV=", "python3 -m venv", "source ", "status=",
                                         "if ", "echo ", "exit", "fi")):
            steps.append(" ".join(line.removeprefix("python -m ").replace("--quiet ", "").split()))
    steps = [s for s in steps if s != "pip install --upgrade pip"]
    readme = _readme_test_command()
    assert len(steps) == len(readme), (steps, readme)
    for ci_step, readme_step in zip(steps, readme, strict=True):
        assert ci_step.startswith(readme_step.removeprefix("python -m ")), (ci_step, readme_step)


def test_dockerfile_passes_hadolint():
    import shutil
    import subprocess

    hadolint = shutil.which("hadolint") or str(Path(sys.executable).parent / "hadolint")
    proc = subprocess.run([hadolint, str(DOCKERFILE)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_dockerfile_installs_as_the_readme_does_and_runs_the_main_job():
    torch_line, project_line, main_job = _readme_main_job()
    runs = [" ".join(x.split()) for x in re.findall(r"^RUN (.*?)(?<!\\)$", DOCKERFILE.read_text().replace("\\\n", " "),
                                                    re.M)]
    pip_runs = [r for r in runs if "pip install" in r]
    torch_pin = re.search(r"torch==\S+", torch_line).group(0)
    # torch first, the same pin, from PyTorch's CPU index (PyPI's Linux wheel is the CUDA build) ...
    assert torch_pin in pip_runs[0] and "download.pytorch.org/whl/cpu" in pip_runs[0], pip_runs
    # ... then the project with the README's extras.
    assert project_line.removeprefix("pip install ") in pip_runs[1], (project_line, pip_runs)
    cmd = re.search(r"^CMD (\[.*\])$", DOCKERFILE.read_text(), re.M).group(1)
    import json

    assert " ".join(json.loads(cmd)) == main_job


def test_the_build_context_ignore_file_is_the_one_docker_reads():
    # `docker build -f docker/Dockerfile .` reads the context root's .dockerignore (or
    # docker/Dockerfile.dockerignore), never docker/.dockerignore.
    assert not (ROOT / "docker" / ".dockerignore").exists()
    ignored = (ROOT / ".dockerignore").read_text().split()
    assert {"runs/", ".git/", ".venv/"} <= set(ignored)


def test_license_is_an_spdx_expression_and_rliable_imports():
    text = (ROOT / "pyproject.toml").read_text()
    assert re.search(r'^license = "MIT"$', text, re.M)
    from rliable import library, metrics  # noqa: F401  (arch 7 with pandas 3 broke this import)


def test_every_built_in_domain_has_smoke_settings():
    """The every-domain smoke tests iterate over conftest.SMOKE_DOMAIN_ARGS: a built-in domain missing
    there would silently drop out of them."""
    from conftest import SMOKE_DOMAIN_ARGS

    from hypo_bench import registry as reg

    built_in = {name for name, dist in (
        (entry.name, entry.dist.name if entry.dist else None)
        for entry in metadata.entry_points(group=reg.DOMAIN_GROUP)) if dist == reg.PROJECT}
    assert built_in >= {"mujoco", "football", "uav", "driving"}
    assert set(SMOKE_DOMAIN_ARGS) == built_in


# ----------------------------------------------------------------------------------- the README
def test_the_readme_is_short_and_its_links_resolve():
    # The README is the five-minute read (results, history and details live in docs/ and CHANGELOG.md,
    # whose links `mkdocs build --strict` checks in CI); every relative link in it names a file that exists.
    text = (ROOT / "README.md").read_text()
    assert len(text) <= 15_000, len(text)
    links = [link for link in re.findall(r"\]\(([^)\s]+)\)", text) if "://" not in link]
    assert links
    missing = [link for link in links if not (ROOT / link.split("#")[0]).exists()]
    assert not missing, missing
