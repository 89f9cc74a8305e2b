"""The demonstration pipeline and loader, and HYPO through the real CLI."""

from __future__ import annotations

import dataclasses
import json

import gymnasium as gym
import numpy as np
import pytest
from conftest import TINY, only_run_dir, run_cli

from agents.rollout import Demonstrations
from domains.base import ReferenceScores
from hypo_bench.datasets import dataset_metadata, load_demos, write_dataset
from hypo_bench.demos import nearest_candidates, select_nearest
from hypo_bench.registry import HarnessError


def test_select_nearest_picks_the_nearest_checkpoint():
    scores = {"2048": 3.0, "4096": 19.0, "6144": 33.0, "8192": 80.0}
    assert select_nearest(scores, 25.0) == "4096"
    assert select_nearest(scores, 30.0) == "6144"
    assert select_nearest({"a": 20.0, "b": 30.0}, 25.0) == "a"  # a tie goes to the earlier one
    with pytest.raises(HarnessError):
        select_nearest({}, 25.0)


def test_nearest_candidates_by_logged_success_rate():
    logged = {2048: 0.0, 4096: 0.05, 6144: 0.3, 8192: 0.2, 10240: 0.45, 12288: 0.9, 14336: 0.3}
    assert nearest_candidates(logged, 0.3, 3) == [6144, 8192, 14336]  # 0.3, 0.3, then 0.2 (0.1 off; 0.45: 0.15)
    assert nearest_candidates(logged, 0.3, 4) == [6144, 8192, 10240, 14336]
    assert nearest_candidates(logged, 0.0, 1) == [2048]
    assert nearest_candidates({4096: 0.5, 2048: 0.5}, 0.5, 1) == [2048]  # a tie goes to the earlier step


def test_partial_expert_chosen_by_its_re_evaluated_success_rate(monkeypatch, tmp_path):
    """On a synthetic run (snapshots every 1,000 steps, logged success rates, re-evaluations that differ
    from them): the candidates are the logged rates nearest the target, the choice the re-evaluated rate
    nearest it, and the selection record holds both."""
    import argparse

    from hypo_bench import demos
    from hypo_bench.evaluation import EvalResult

    logged = {1000: 0.0, 2000: 0.1, 3000: 0.3, 4000: 0.32, 5000: 0.8, 6000: 0.95}
    re_evaluated = {1000: 0.0, 2000: 0.2, 3000: 0.6, 4000: 0.35, 5000: 0.3, 6000: 1.0}  # 5000 is no candidate
    run = tmp_path / "run"
    run.mkdir()
    header = "step,eval/dense_return,eval/success_rate\n"
    (run / "metrics.csv").write_text(header + "".join(f"{k},{10 * r},{r}\n" for k, r in logged.items()))

    class Snapshot:
        def __init__(self, step: int) -> None:
            self.step = step

    monkeypatch.setattr(demos, "_checkpoints", lambda run_dir: {k: Snapshot(k) for k in logged})
    monkeypatch.setattr(demos, "load_policy", lambda snap: snap)
    monkeypatch.setattr(demos, "greedy", lambda policy: policy)
    monkeypatch.setattr(demos, "load_checkpoint", lambda snap: {"step": snap.step})
    evaluated: list[int] = []

    def fake_evaluate(task, policy, seed, episodes, env_config=None):
        if isinstance(policy, Snapshot):
            evaluated.append(policy.step)
            rate = re_evaluated[policy.step]
            wins = round(rate * episodes)
            return EvalResult([10 * rate] * episodes, [0.0] * episodes, [True] * wins + [False] * (episodes - wins),
                              [1] * episodes)
        return EvalResult([0.0] * episodes, [0.0] * episodes, [False] * episodes, [1] * episodes)  # random

    monkeypatch.setattr(demos, "evaluate_fixed", fake_evaluate)
    setup = demos.Setup(None, None, {}, tmp_path / "data", None, {"random": 0, "expert_selection": 1,
                        "partial_selection": 2}, None, {})
    args = argparse.Namespace(expert_run=str(run), success_rate=0.3, candidates=3, candidate_episodes=20,
                              reference_episodes=5, quality=25.0)
    (chosen,) = demos.choose_from_run(setup, args)
    assert evaluated[-3:] == [2000, 3000, 4000]  # the logged rates nearest 0.3, in step order
    assert chosen.partial_step == 4000  # re-evaluated 0.35 is nearest; by the logged rate it would be 3000
    assert chosen.selection["success_rate"] == 0.3
    assert chosen.selection["partial_expert"]["success_rates"] == {"2000": 0.2, "3000": 0.6, "4000": 0.35}


def _episodes(n: int, obs_dim: int = 11, act_dim: int = 3, nan: bool = False):
    rng = np.random.default_rng(0)
    eps = []
    for k in range(n):
        t = 5 + k
        obs = rng.normal(size=(t + 1, obs_dim)).astype(np.float32)
        if nan and k == 1:
            obs[2, 0] = np.nan
        eps.append({"observations": obs, "actions": rng.uniform(-1, 1, (t, act_dim)).astype(np.float32),
                    "rewards": np.full(t, 2.0), "terminations": np.r_[np.zeros(t - 1), 1].astype(bool),
                    "truncations": np.zeros(t, bool)})
    return eps


def test_minari_round_trip_with_metadata_and_no_rewards(tmp_path):
    env = gym.make("hypo_bench/Hopper-v0", reward="dense")
    path = write_dataset(tmp_path / "demos", "unit-demos-v0", _episodes(3), env, ReferenceScores(10.0, 110.0),
                         {"source_checkpoint": "step_000002048.pt", "collection_noise": 0.01})
    meta = dataset_metadata(path)
    assert meta["ref_min_score"] == 10.0 and meta["ref_max_score"] == 110.0
    assert meta["hypo_bench"]["source_checkpoint"] == "step_000002048.pt"
    assert meta["hypo_bench"]["collection_noise"] == 0.01
    demos, info = load_demos(path, env.observation_space, env.action_space)
    assert isinstance(demos, Demonstrations)
    # no rewards reach a learner: observations, actions, episode starts (and a multi-agent task's flags)
    assert {f.name for f in dataclasses.fields(demos)} == {"observations", "actions", "episode_starts", "could_act"}
    assert demos.could_act is None
    assert len(demos) == 5 + 6 + 7 and demos.num_episodes == 3
    np.testing.assert_array_equal(demos.observations[:5], _episodes(3)[0]["observations"][:5])
    assert info["dense_return"] == pytest.approx(np.mean([10.0, 12.0, 14.0]))
    first, _ = load_demos(path, env.observation_space, env.action_space, episodes=1)
    assert len(first) == 5


def test_bad_demo_datasets(tmp_path):
    env = gym.make("hypo_bench/Hopper-v0", reward="dense")
    good = write_dataset(tmp_path / "good", "g-v0", _episodes(2), env, ReferenceScores(0, 1), {})
    walker = gym.make("hypo_bench/Walker2d-v0")
    with pytest.raises(HarnessError, match="observation space"):
        load_demos(good, walker.observation_space, walker.action_space)
    with pytest.raises(HarnessError, match="demo-episodes"):
        load_demos(good, env.observation_space, env.action_space, episodes=3)
    nan = write_dataset(tmp_path / "nan", "n-v0", _episodes(2, nan=True), env, ReferenceScores(0, 1), {})
    with pytest.raises(HarnessError, match="NaN"):
        load_demos(nan, env.observation_space, env.action_space)
    corrupt = tmp_path / "corrupt" / "data"
    corrupt.mkdir(parents=True)
    (corrupt / "main_data.hdf5").write_bytes(b"not hdf5")
    (corrupt / "metadata.json").write_text("{}")
    with pytest.raises(HarnessError, match="corrupt"):
        load_demos(corrupt.parent, env.observation_space, env.action_space)
    with pytest.raises(HarnessError, match="not a Minari dataset"):
        load_demos(tmp_path, env.observation_space, env.action_space)


def test_pipeline_writes_everything(tiny_demos):
    refs = json.loads((tiny_demos / "references.json").read_text())
    for key in ("random", "expert", "demo", "demo_normalized", "partial_expert_step", "command"):
        assert key in refs
    # the expert run's own command, so the data says how to remake the run it came from
    assert refs["source_run_command"].startswith("python -m hypo_bench.run --domain mujoco --task hopper")
    assert "--reward dense" in refs["source_run_command"]
    assert (tiny_demos / "expert.pt").is_file() and (tiny_demos / "partial_expert.pt").is_file()
    meta = dataset_metadata(tiny_demos / "demos")
    assert meta["total_episodes"] == 3
    assert meta["ref_min_score"] == pytest.approx(refs["random"])
    assert meta["hypo_bench"]["collection_noise"] == 0.01
    # how many demo episodes hold the task's success event, and how often the partial expert reaches it
    assert meta["hypo_bench"]["demo_successes"] == refs["demo_successes"] and 0 <= refs["demo_successes"] <= 3
    assert 0 <= refs["partial_expert_success_rate"] <= 1


def test_hypo_smoke_through_the_cli(tmp_path, tiny_demos):
    proc = run_cli("--domain", "mujoco", "--algo", "hypo", "--steps", "256", "--demos", str(tiny_demos / "demos"),
                   "--demo-episodes", "2", "--out", str(tmp_path), "--set", "guider_pretrain_steps=10",
                   "--set", "disc_steps=1", "--set", "guider_steps=1", "--set", "batch_size=32", *TINY)
    assert proc.returncode == 0, proc.stderr[-2000:]
    run_dir = only_run_dir(tmp_path)
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["algo"] == "hypo" and summary["demos"]["episodes_used"] == 2
    header = (run_dir / "metrics.csv").read_text().splitlines()[0]
    for key in ("hypo/eta", "hypo/kl_coef", "disc/acc_demo", "guider/weight_demo"):
        assert key in header


def test_cli_bad_demo_input(tmp_path, tiny_demos):
    demos = str(tiny_demos / "demos")
    for args, needle in [
        (["--task", "walker2d", "--demos", demos], "observation space"),
        (["--demos", demos, "--demo-episodes", "50"], "demo-episodes"),
        (["--demos", str(tmp_path / "missing")], "does not exist"),
    ]:
        proc = run_cli("--domain", "mujoco", "--algo", "hypo", "--out", str(tmp_path / "o"), *args)
        assert proc.returncode == 2, proc.stderr[-2000:]
        lines = [x for x in proc.stderr.splitlines() if x.strip()]
        assert len(lines) == 1 and needle in lines[0], proc.stderr


def test_float64_observations_are_stored_as_float32_compressed_and_load_the_same(tmp_path):
    """MuJoCo observes float64; the file keeps float32, which is what every learner reads."""
    import h5py

    env = gym.make("hypo_bench/Hopper-v0", reward="dense")
    assert env.observation_space.dtype == np.float64
    episodes = _episodes(2)
    for ep in episodes:
        ep["observations"] = ep["observations"].astype(np.float64) + 1e-9  # below float32's resolution
    path = write_dataset(tmp_path / "demos", "f64-demos-v0", episodes, env, ReferenceScores(0.0, 1.0), {})
    with h5py.File(path / "data" / "main_data.hdf5", "r") as fh:
        assert fh["episode_0"]["observations"].dtype == np.float32
        # compressed (the demos ship in the wheel), and the arrays below still load bit for bit
        assert fh["episode_0"]["observations"].compression == "gzip"
        assert fh["episode_0"].attrs["total_steps"] == len(episodes[0]["actions"])
    assert json.loads(dataset_metadata(path)["observation_space"])["dtype"] == "float32"
    demos, _ = load_demos(path, env.observation_space, env.action_space)
    expected = np.concatenate([ep["observations"][:-1] for ep in episodes]).astype(np.float32)
    np.testing.assert_array_equal(demos.observations, expected)


def test_the_expert_trains_on_the_tasks_seed_preset_unless_a_seed_is_given(monkeypatch, tmp_path):
    """HalfCheetah's seed-0 expert settles on a weak gait (domains/mujoco.py), so the bare command must
    train seed 1, the shipped expert's, while the evaluation seeds keep their base (the shipped data's)."""
    from hypo_bench import demos

    trained: list[int] = []

    class Stop(Exception):
        pass

    def fake_train_expert(domain, task, steps, seed, *rest):
        trained.append(seed)
        raise Stop

    monkeypatch.setattr(demos, "train_expert", fake_train_expert)
    cases = ((["--task", "halfcheetah"], 1, 10_000), (["--task", "halfcheetah", "--seed", "0"], 0, 10_000),
             (["--task", "hopper"], 0, 10_000), (["--task", "hopper", "--seed", "2"], 2, 10_202))
    for argv, seed, seed0 in cases:
        args = demos.build_parser().parse_args(["--domain", "mujoco", *argv, "--out", str(tmp_path)])
        s = demos.setup(args)
        assert s.seeds["random"] == seed0
        with pytest.raises(Stop):
            demos.choose_from_run(s, args)
        assert trained[-1] == seed, argv


def test_the_source_run_is_recorded_relative_to_the_working_directory(tmp_path, monkeypatch):
    from pathlib import Path

    from hypo_bench.demos import _portable

    monkeypatch.chdir(tmp_path)
    assert _portable(tmp_path / "runs" / "expert") == "runs/expert"  # no machine's folder in shipped data
    assert _portable(Path("/elsewhere/run")) == "/elsewhere/run"  # outside it: kept as given
