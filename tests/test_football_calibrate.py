"""benchmarks/football_calibrate.py: the loss by hand, the knob encoding, and one generation on the shipped sample."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
SCRIPT = ROOT / "benchmarks" / "football_calibrate.py"


@pytest.fixture(scope="module")
def calibrate():
    spec = importlib.util.spec_from_file_location("football_calibrate", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_loss_by_hand(calibrate):
    real = {"random": {"length": {"mean": 100.0, "low": 90.0, "high": 110.0},  # scale max(10, 15, 1) = 15
                       "teammates_dx_10": {"mean": 0.0, "low": 0.0, "high": 0.0},  # scale: the 0.005 floor
                       "first_loss": {"mean": 50.0, "low": 45.0, "high": 55.0}}}
    ours = {"random": {"length": {"mean": 130.0}, "teammates_dx_10": {"mean": 0.01}}}
    total, agree, rows = calibrate.loss(ours, real)
    # (30 / 15)^2 = 4; (0.01 / 0.005)^2 = 4; first_loss undefined on the stand-in: the cap, 25
    assert total == pytest.approx(4.0 + 4.0 + 25.0) and (agree, rows) == (0, 3)
    ours["random"]["length"]["mean"] = 1000.0  # 60 half-widths: capped
    assert calibrate.loss(ours, real)[0] == pytest.approx(25.0 + 4.0 + 25.0)
    ours["random"]["length"]["mean"] = 105.0
    assert calibrate.loss(ours, real)[1] == 1


def test_encode_decode_round_trip_and_bounds(calibrate):
    knobs = {name: (low + high) // 2 if integer else (low + high) / 2 for name, low, high, integer in calibrate.KNOBS}
    back = calibrate.decode(calibrate.encode(knobs))
    assert back == pytest.approx(knobs, abs=1e-4)
    low = calibrate.decode(np.full(len(calibrate.KNOBS), -3.0))  # outside the cube: clipped to the bounds
    assert low == {name: lo for name, lo, _, _ in calibrate.KNOBS}
    assert not set(calibrate.MEASURED) & {name for name, *_ in calibrate.KNOBS}


def test_one_generation_on_the_shipped_sample(tmp_path):
    pytest.importorskip("cma")
    out = tmp_path / "fits" / "calibrated.json"  # a folder not made yet: the script makes it
    subprocess.run([sys.executable, str(SCRIPT), "--traces", str(ROOT / "results" / "football-traces" / "sample"),
                    "--tasks", "3v1", "--generations", "1", "--popsize", "3", "--out", str(out)],
                   check=True, capture_output=True, cwd=ROOT)
    record = json.loads(out.read_text())
    assert record["knobs"]["kick_delay"] == 4 and record["loss"] <= record["start_loss"]
    assert record["rows"] > 40 and record["search"]["optimizer"].startswith("cma ")
    from domains.football.config import FootballConfig

    FootballConfig(**{**record["knobs"], "dynamics": "calibrated"})  # every knob is a valid field value


def test_an_output_that_cannot_be_written_fails_before_the_search(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    done = subprocess.run([sys.executable, str(SCRIPT), "--traces", str(tmp_path), "--out", str(blocker / "x.json")],
                          capture_output=True, text=True, cwd=ROOT, timeout=60)
    assert done.returncode == 2 and "cannot write --out" in done.stderr.splitlines()[-1]
