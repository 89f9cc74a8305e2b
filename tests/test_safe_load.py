"""Loading a file never runs code from it: policy files and checkpoints are plain data, read with
torch's safe loader; a crafted file is refused with one line (exit 2) before it can do anything, and
a file of the old pickled format is refused the same way, saying how to convert it."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import pickle
import random
import shutil
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch
from conftest import ROOT, TINY, only_run_dir, run_cli

from hypo_bench.files import load_state, save_state, space_to_spec, spec_to_space
from hypo_bench.registry import DATA_DIR, HarnessError

HOPPER = DATA_DIR / "mujoco" / "hopper"
CONVERT = ROOT / "benchmarks" / "convert_policies.py"


class Evil:
    """Unpickling this runs ``exec``: it writes the marker file (what any code could do instead)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return exec, (f"open({str(self.marker)!r}, 'w').write('ran')",)


def write_evil(path: Path, marker: Path, like: str = "policy", raw_pickle: bool = False) -> Path:
    """A file that looks like a policy file or a checkpoint and runs code when unpickled."""
    if like == "policy":
        state = {"format": 3, "algo_name": "ppo", "policy": Evil(marker), "info": {}}
    else:
        state = {"format": 2, "algorithm": Evil(marker), "algo_name": "ppo", "global_step": 0}
    path.parent.mkdir(parents=True, exist_ok=True)
    if raw_pickle:
        path.write_bytes(pickle.dumps(state, protocol=2))
    else:
        torch.save(state, path)
    return path


def snapshot(folder: Path) -> dict[str, str]:
    """Every file under ``folder`` with its content's hash."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def one_error_line(proc: subprocess.CompletedProcess, *needles: str) -> str:
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    for needle in needles:
        assert needle in lines[0], lines[0]
    return lines[0]


# ------------------------------------------------------------------ the loader itself
@pytest.mark.parametrize("raw_pickle", [False, True], ids=["torch-archive", "bare-pickle"])
def test_a_file_that_would_run_code_is_refused_unread(tmp_path, raw_pickle):
    from hypo_bench.policies import load_policy
    from hypo_bench.rundir import load_checkpoint

    marker = tmp_path / "marker"
    for like, load in (("policy", load_policy), ("checkpoint", load_checkpoint)):
        path = write_evil(tmp_path / f"{like}.pt", marker, like, raw_pickle)
        with pytest.raises(HarnessError) as err:
            load(path)
        message = str(err.value)
        assert "\n" not in message and message.startswith("refusing to load"), message
        assert "holds code or objects other than plain data" in message and "convert_policies.py" in message
        if not raw_pickle:
            assert "builtins.exec" in message  # what it would have called
        assert not marker.exists(), "the file's code ran"


def test_checkpoint_values_survive_a_safe_round_trip_exactly(tmp_path):
    random.seed(3)
    np.random.seed(4)
    torch.manual_seed(5)
    state = {
        "numpy_rng": np.random.get_state(), "python_rng": random.getstate(), "torch_rng": torch.get_rng_state(),
        "pcg64": np.random.default_rng(6).bit_generator.state,
        "obs": np.random.standard_normal((2, 11)).astype(np.float32), "ep_length": np.arange(2),
        "scalar": np.float64(0.1), "flag": np.bool_(True),
        "observation_space": gym.spaces.Box(-np.inf, np.inf, (11,), np.float64),
        "action_space": gym.spaces.Box(np.array([-1.0, 0.0], np.float32), np.array([1.0, 2.5], np.float32)),
        "discrete": gym.spaces.Discrete(19, start=1), "tuple": (1, 2.5, "x", None), "empty": [],
    }
    path = tmp_path / "state.pt"
    save_state(state, path)
    back = load_state(path, "checkpoint")
    assert back.keys() == state.keys()
    assert back["numpy_rng"][0] == state["numpy_rng"][0] and back["numpy_rng"][2:] == state["numpy_rng"][2:]
    assert back["numpy_rng"][1].dtype == np.uint32 and np.array_equal(back["numpy_rng"][1], state["numpy_rng"][1])
    assert back["python_rng"] == state["python_rng"] and back["pcg64"] == state["pcg64"]
    assert torch.equal(back["torch_rng"], state["torch_rng"])
    for key in ("obs", "ep_length"):
        assert back[key].dtype == state[key].dtype and np.array_equal(back[key], state[key])
    assert type(back["scalar"]) is np.float64 and back["scalar"] == state["scalar"]
    assert type(back["flag"]) is np.bool_ and back["flag"]
    for key in ("observation_space", "action_space", "discrete"):
        assert back[key] == state[key] and type(back[key]) is type(state[key])
        assert spec_to_space(json.loads(json.dumps(space_to_spec(state[key])))) == state[key]  # JSON-able spec
    assert back["tuple"] == state["tuple"] and back["empty"] == []
    # The restored RNGs draw what the saved ones would have.
    np.random.set_state(back["numpy_rng"])
    random.setstate(back["python_rng"])
    draws = (np.random.random(), random.random())
    np.random.set_state(state["numpy_rng"])
    random.setstate(state["python_rng"])
    assert draws == (np.random.random(), random.random())


def test_saving_anything_but_plain_data_is_an_error_naming_where(tmp_path):
    with pytest.raises(HarnessError, match=r"state\['sims'\]\[1\]: a .*Evil is not plain data"):
        save_state({"sims": [1, Evil(tmp_path / "m")]}, tmp_path / "x.pt")
    assert not (tmp_path / "x.pt").exists()


def test_a_football_state_is_plain_data_and_restores_the_match():
    from domains.football import DOMAIN

    env = DOMAIN.make("3v1", reward="dense").unwrapped
    env.reset(seed=0)
    for _ in range(15):
        env.step(5)
    state = env.get_sim_state()

    def plain(x):
        if isinstance(x, dict):
            return all(isinstance(k, str) and plain(v) for k, v in x.items())
        if isinstance(x, list | tuple):
            return all(plain(v) for v in x)
        return x is None or isinstance(x, bool | int | float | str)

    assert plain(state), state
    other = DOMAIN.make("3v1", reward="dense").unwrapped
    other.reset(seed=7)
    other.set_sim_state(state)
    assert other.get_sim_state() == state


# ------------------------------------------------------------------ the old format and its conversion
def old_format(state: dict, fmt: int) -> dict:
    """What the pickling format held: the same values, as objects."""
    return {**state, "format": fmt}


def test_an_old_format_policy_is_refused_and_converts_to_the_same_policy(tmp_path):
    from hypo_bench.policies import load_policy

    path = tmp_path / "data" / "expert.pt"
    path.parent.mkdir()
    torch.save(old_format(load_state(HOPPER / "expert.pt", "policy file"), 2), path)  # spaces as gym objects
    shutil.copy(HOPPER / "references.json", path.parent / "references.json")
    with pytest.raises(HarnessError, match="refusing to load policy file .*gymnasium.spaces.box.Box.*"
                                           "convert_policies.py"):
        load_policy(path)
    proc = subprocess.run([sys.executable, str(CONVERT), str(path.parent)], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == f"{path}: policy format 2 -> 3"
    assert load_state(path, "policy file")["format"] == 3
    converted, shipped = load_policy(path), load_policy(HOPPER / "expert.pt")
    obs = np.random.default_rng(0).standard_normal((8, 11))
    assert np.array_equal(converted.act(obs, deterministic=True).actions, shipped.act(obs, deterministic=True).actions)
    assert "convert_policies.py" in json.loads((path.parent / "references.json").read_text())["converted"]["command"]


def test_an_old_football_checkpoint_converts_its_simulator_objects():
    from domains.football import DOMAIN
    from domains.football.sim import FootballSim

    env = DOMAIN.make("breakthrough", reward="dense").unwrapped
    env.reset(seed=1)
    for _ in range(10):
        env.step(5)
    plain = env.get_sim_state()
    sim = FootballSim(env.config)
    sim.set_state(plain["sim"])
    spec = importlib.util.spec_from_file_location("convert_policies", CONVERT)
    convert = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(convert)
    assert convert._plain_sim_state({**plain, "sim": sim}) == plain  # the old state held the object


# ------------------------------------------------------------------ the CLIs
@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("safe_load_run")
    proc = run_cli("--domain", "mujoco", "--algo", "ppo", "--steps", "256", "--seed", "1", *TINY,
                   "--set", "train.eval_every=128", "--out", str(out))
    assert proc.returncode == 0, proc.stderr[-2000:]
    return only_run_dir(out)


def test_resume_refuses_a_crafted_checkpoint_and_changes_nothing(tiny_run, tmp_path):
    run_dir = tmp_path / tiny_run.name
    shutil.copytree(tiny_run, run_dir)
    (run_dir / "summary.json").unlink()
    marker = tmp_path / "marker"
    write_evil(run_dir / "checkpoints" / "last.pt", marker, "checkpoint")
    before = snapshot(run_dir)
    one_error_line(run_cli("--resume", str(run_dir), "--no-progress"), "refusing to load checkpoint",
                   "builtins.exec", "convert_policies.py")
    assert not marker.exists(), "the checkpoint's code ran"
    assert snapshot(run_dir) == before


def test_resume_refuses_an_old_format_checkpoint_until_it_is_converted(tiny_run, tmp_path):
    run_dir = tmp_path / tiny_run.name
    shutil.copytree(tiny_run, run_dir)
    (run_dir / "summary.json").unlink()
    last = run_dir / "checkpoints" / "last.pt"
    torch.save(old_format(load_state(last, "checkpoint"), 1), last)  # numpy RNG state, spaces as objects
    before = snapshot(run_dir)
    one_error_line(run_cli("--resume", str(run_dir), "--no-progress"), "refusing to load checkpoint",
                   "numpy", f"python benchmarks/convert_policies.py {last}")
    assert snapshot(run_dir) == before
    proc = subprocess.run([sys.executable, str(CONVERT), str(last)], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0 and proc.stdout.strip() == f"{last}: checkpoint format 1 -> 2", proc.stderr
    resumed = run_cli("--resume", str(run_dir), "--steps", "384", "--no-progress")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert json.loads((run_dir / "summary.json").read_text())["total_steps"] == 384


def test_fly_refuses_a_crafted_policy_file(tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    (run_dir / "config.json").write_text(json.dumps({"domain": "uav", "task": "corridor", "train": {}}))
    marker = tmp_path / "marker"
    evil = write_evil(tmp_path / "shared" / "expert.pt", marker)
    before = snapshot(tmp_path)
    for policy in (["--checkpoint", str(evil)], []):
        if not policy:  # the run's own checkpoint
            write_evil(run_dir / "checkpoints" / "last.pt", marker, "checkpoint")
            before = snapshot(tmp_path)
        proc = run_cli("--run", str(run_dir), *policy, "--connect", "udpout:127.0.0.1:9", "--timeout", "1",
                       module="hypo_bench.fly", timeout=120)
        one_error_line(proc, "hypo_bench.fly: error: cannot load the policy", "refusing to load policy file")
        assert not marker.exists(), "the policy file's code ran"
        assert snapshot(tmp_path) == before


def test_demos_refuse_crafted_policies_and_write_nothing(tmp_path):
    policies = tmp_path / "shared"
    marker = tmp_path / "marker"
    for name in ("expert.pt", "partial_expert.pt"):
        write_evil(policies / name, marker)
    shutil.copy(HOPPER / "references.json", policies / "references.json")
    before = snapshot(tmp_path)
    out = tmp_path / "out"
    proc = run_cli("--domain", "mujoco", "--task", "hopper", "--policies", str(policies), "--out", str(out),
                   "--episodes", "1", "--reference-episodes", "1", module="hypo_bench.demos", timeout=300)
    one_error_line(proc, "refusing to load policy file", str(policies / "expert.pt"))
    assert not marker.exists(), "the policy file's code ran"
    assert snapshot(tmp_path) == before, "the refused command wrote files"
