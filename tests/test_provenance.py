"""What a number was made with: versions in every run and every shipped dataset, and the
one-line note when the installed simulator differs from the one the shipped data was made with."""

from __future__ import annotations

import json
import re
import shutil
from importlib import metadata
from pathlib import Path

import pytest
from conftest import ROOT, TINY

from hypo_bench import provenance
from hypo_bench import registry as reg
from hypo_bench import run as run_cli

SHIPPED = sorted(reg.DATA_DIR.glob("**/references.json"))
NOTE = "hypo_bench.run: note:"


def _tiny_ppo_run(out: Path, *extra: str) -> dict:
    code = run_cli.main(["--domain", "mujoco", "--algo", "ppo", "--steps", "128", *TINY, "--out", str(out), *extra])
    assert code == 0
    (run_dir,) = [p for p in out.iterdir() if p.is_dir()]
    return json.loads((run_dir / "config.json").read_text())


def test_run_config_records_every_version(tmp_path, capsys):
    record = _tiny_ppo_run(tmp_path)["versions"]
    # The list, spelled out (not read from the code under test).
    for name in ("mujoco", "gymnasium", "jsbsim", "pymavlink", "numba", "torch", "numpy", "pettingzoo", "highway-env",
                 "minari"):
        assert record[name] == provenance.package_version(name), name
        if name != "highway-env":  # the test extra installs every other one: none may be missing
            assert record[name] == metadata.version(name), name
    assert record["python"] and record["machine"]
    commit = provenance.project_commit()
    assert record["project_commit"] == commit["commit"] and record["project_dirty"] == commit["dirty"]
    if (ROOT / ".git").exists():
        assert len(record["project_commit"]) == 40 and isinstance(record["project_dirty"], bool)
    # The shipped data was made with the installed (pinned) simulator: no note.
    assert NOTE not in capsys.readouterr().err


def _data_copy_with(tmp_path: Path, monkeypatch, recorded_mujoco: str | None) -> None:
    data = tmp_path / "data"
    shutil.copytree(reg.DATA_DIR / "mujoco" / "hopper", data / "mujoco" / "hopper")
    path = data / "mujoco" / "hopper" / "references.json"
    refs = json.loads(path.read_text())
    if recorded_mujoco is None:
        refs.pop("versions")
    else:
        refs["versions"]["mujoco"] = recorded_mujoco
    path.write_text(json.dumps(refs))
    monkeypatch.setattr(reg, "DATA_DIR", data)


def test_other_mujoco_version_in_the_references_is_said_in_one_line(tmp_path, monkeypatch, capsys):
    _data_copy_with(tmp_path, monkeypatch, "3.3.7")
    record = _tiny_ppo_run(tmp_path / "runs")
    installed = metadata.version("mujoco")
    notes = [line for line in capsys.readouterr().err.splitlines() if line.startswith(NOTE)]
    assert notes == [f"{NOTE} the shipped mujoco/hopper data (references) was made with mujoco 3.3.7 "
                     f"(installed {installed}): scores against it may differ"]
    assert record["version_mismatch"] == {"references": {"mujoco": ["3.3.7", installed]}}


def test_data_without_versions_is_said_too(tmp_path, monkeypatch, capsys):
    _data_copy_with(tmp_path, monkeypatch, None)
    record = _tiny_ppo_run(tmp_path / "runs")
    err = capsys.readouterr().err
    assert f"{NOTE} the shipped mujoco/hopper data (references) records no library versions" in err
    assert "versions" in record["version_mismatch"]["references"]


def test_mismatches_compares_only_what_the_record_names():
    installed = {"mujoco": "4.1.0", "jsbsim": "1.3.3", "numpy": "2.4.6"}
    assert provenance.mismatches({"mujoco": "4.1.0"}, installed) == {}
    assert provenance.mismatches({"mujoco": "3.3.7", "jsbsim": "1.3.3"}, installed) == {"mujoco": ("3.3.7", "4.1.0")}
    # Data made without a simulator is not tied to it; a record without versions is a mismatch of its own.
    assert provenance.mismatches({"jsbsim": provenance.NOT_INSTALLED}, installed) == {}
    assert provenance.mismatches(None, installed) == {"versions": ("not recorded", "")}
    assert provenance.mismatches({"numpy": "1.26.4"}, installed, packages=("mujoco",)) == {}


@pytest.mark.parametrize("refs_path", SHIPPED, ids=lambda p: str(p.parent.relative_to(reg.DATA_DIR)))
def test_every_shipped_dataset_records_the_versions_it_was_made_with(refs_path):
    domain = reg.get_domain(refs_path.relative_to(reg.DATA_DIR).parts[0])
    # The exact pins of pyproject.toml ("mujoco==4.1.0", "gymnasium[mujoco]==1.4.0", ...).
    pyproject = (ROOT / "pyproject.toml").read_text()
    pins = dict(re.findall(r'"([A-Za-z0-9_.-]+)(?:\[[^\]]*\])?==([0-9][^",;\s]*)"', pyproject))
    meta = json.loads((refs_path.parent / "demos" / "data" / "metadata.json").read_text())["hypo_bench"]
    for record in (json.loads(refs_path.read_text())["versions"], meta["versions"]):
        for name in (*domain.simulator_packages, "torch", "numpy"):
            assert record[name] not in (None, provenance.NOT_INSTALLED), (refs_path, name)
            if name in pins:  # the data was remade under the pinned simulator
                assert record[name] == pins[name], (refs_path, name)
        assert record["project_commit"], refs_path
    assert pins["mujoco"] and pins["jsbsim"]


def test_the_demo_pipeline_records_versions(tiny_demos):
    refs = json.loads((tiny_demos / "references.json").read_text())
    meta = json.loads((tiny_demos / "demos" / "data" / "metadata.json").read_text())["hypo_bench"]
    for record in (refs["versions"], meta["versions"]):
        assert record["mujoco"] == metadata.version("mujoco")
        assert record["gymnasium"] == metadata.version("gymnasium")
    # Scores measured on fresh, fixed-count episodes, with the selection round kept apart.
    assert refs["expert_episodes"] == refs["random_episodes"] == refs["partial_expert_episodes"] == 4
    assert len({refs["random_seed"], refs["expert_seed"], refs["partial_expert_seed"],
                refs["selection"]["expert"]["seed"], refs["selection"]["partial_expert"]["seed"]}) == 5
    assert str(refs["partial_expert_step"]) in refs["selection"]["partial_expert"]["dense_returns"]


def test_remaking_data_from_policies_says_what_it_was_made_with(tmp_path):
    from conftest import run_cli

    policies = tmp_path / "policies"
    shutil.copytree(reg.DATA_DIR / "mujoco" / "hopper", policies)
    refs = json.loads((policies / "references.json").read_text())
    refs["versions"]["mujoco"] = "3.3.7"
    (policies / "references.json").write_text(json.dumps(refs))
    proc = run_cli("--domain", "mujoco", "--task", "hopper", "--policies", str(policies),
                   "--out", str(tmp_path / "out"), "--reference-episodes", "2", "--episodes", "1",
                   module="hypo_bench.demos")
    assert proc.returncode == 0, proc.stderr[-2000:]
    installed = metadata.version("mujoco")
    assert (f"hypo_bench.demos: note: the data in {policies} was made with mujoco 3.3.7 (installed {installed})"
            in proc.stderr)
    remade = json.loads((tmp_path / "out" / "mujoco" / "hopper" / "references.json").read_text())
    assert remade["selection"]["remade_from_versions"]["mujoco"] == "3.3.7"
    assert remade["versions"]["mujoco"] == installed
    # The same policies: the copies are the given files, byte for byte.
    for name in ("expert.pt", "partial_expert.pt"):
        assert (tmp_path / "out" / "mujoco" / "hopper" / name).read_bytes() == (policies / name).read_bytes()
