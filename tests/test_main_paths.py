"""The main job's paths through the real CLIs, on tiny budgets, checking the numbers they write.

* ``python -m hypo_bench.run --domain uav`` (HYPO on JSBSim with the shipped demos), and the same on
  ``--domain football`` and ``--domain mujoco``;
* ``python -m hypo_bench.demos`` on football and UAV, reusing a tiny dense PPO run (``--expert-run``);
* ``python -m hypo_bench.report`` on a few tiny run folders.

A run folder is checked against what it must hold, not only for existing: the shipped references
and demos it used, one metrics row per evaluation whose normalized score is its own dense return
on the references' scale, a summary equal to the last row, and (on MuJoCo) a final dense return
that an evaluation written here, of the saved policy, reproduces.
"""

from __future__ import annotations

import csv
import json
import math
import re
import shutil

import h5py
import numpy as np
import pytest
import torch
from conftest import ROOT, TINY, only_run_dir, run_cli

from hypo_bench import presets
from hypo_bench.files import load_state
from hypo_bench.registry import get_domain
from hypo_bench.seeding import RunSeeds

DATA = ROOT / "hypo_bench" / "data"
# 2 envs x 64 steps per iteration; an evaluation (2 episodes) every 128 steps: rows at 0, 128, 256.
STEPS = 256
EVAL = [*TINY, "--set", "train.eval_every=128", "--set", "train.eval_episodes=2"]
ROW_STEPS = [0, 128, 256]
HYPO_TINY = ["--set", "guider_pretrain_steps=10", "--set", "disc_steps=1", "--set", "guider_steps=1",
             "--set", "batch_size=32"]
HYPO_COLUMNS = ("hypo/eta", "hypo/kl_coef", "disc/loss", "guider/bc_loss")


def rows_of(run_dir):
    with open(run_dir / "metrics.csv", newline="") as fh:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(fh)]


def shipped_references(domain: str, task: str, variant: str | None = None) -> dict:
    folder = DATA / domain / task / (variant or "")
    return json.loads((folder / "references.json").read_text())


def normalize(refs: dict, ret: float) -> float:
    return 100.0 * (ret - refs["random"]) / (refs["expert"] - refs["random"])


def dataset_returns(dataset_dir) -> list[float]:
    """Each episode's summed (dense) reward, read from the Minari file directly."""
    with h5py.File(dataset_dir / "data" / "main_data.hdf5", "r") as fh:
        return [float(np.sum(fh[k]["rewards"][()])) for k in sorted(fh, key=lambda k: int(k.split("_")[1]))]


def check_run_numbers(run_dir, refs: dict, steps: int = STEPS, row_steps=ROW_STEPS) -> tuple[list, dict, dict]:
    """The numbers of a finished run folder agree with the references and with each other."""
    rows = rows_of(run_dir)
    summary = json.loads((run_dir / "summary.json").read_text())
    config = json.loads((run_dir / "config.json").read_text())
    assert [int(r["step"]) for r in rows] == row_steps
    for r in rows:
        assert math.isfinite(r["eval/dense_return"]) and math.isfinite(r["eval/normalized_score"]), r
        assert r["eval/normalized_score"] == pytest.approx(normalize(refs, r["eval/dense_return"]), rel=1e-9)
        assert 0.0 <= r["eval/success_rate"] <= 1.0 and r["eval/episode_length"] >= 1
    last = rows[-1]
    assert summary["total_steps"] == steps and summary["evaluations"] == len(rows)
    assert summary["final_dense_return"] == pytest.approx(last["eval/dense_return"], rel=1e-12)
    assert summary["final_normalized_score"] == pytest.approx(last["eval/normalized_score"], rel=1e-12)
    assert summary["final_success_rate"] == pytest.approx(last["eval/success_rate"])
    tail = rows[-10:]
    assert summary["last_evaluations"] == len(tail) and "best_normalized_score" not in summary
    assert summary["last_dense_return"] == pytest.approx(np.mean([r["eval/dense_return"] for r in tail]), rel=1e-12)
    assert summary["last_normalized_score"] == pytest.approx(np.mean([r["eval/normalized_score"] for r in tail]),
                                                             rel=1e-12)
    assert summary["references"]["random"] == refs["random"] and summary["references"]["expert"] == refs["expert"]
    assert config["references"] == {"random": refs["random"], "expert": refs["expert"]}
    assert config["train"]["total_steps"] == steps
    return rows, summary, config


def check_shipped_demos(domain: str, task: str, config: dict, summary: dict, refs: dict) -> None:
    """The run learned from the task's shipped demos, and recorded their normalized score."""
    demos_dir = DATA / domain / task / "demos"
    returns = dataset_returns(demos_dir)
    demos = config["demos"]
    assert demos["path"] == str(demos_dir)
    assert demos["episodes_used"] == demos["episodes_available"] == len(returns) == refs["demo_episodes"]
    assert demos["dense_return"] == pytest.approx(np.mean(returns), rel=1e-9)
    assert demos["dense_return"] == pytest.approx(refs["demo"], rel=1e-9)
    assert demos["normalized_score"] == pytest.approx(normalize(refs, np.mean(returns)), rel=1e-9)
    assert demos["normalized_score"] == pytest.approx(refs["demo_normalized"], rel=1e-9)
    assert summary["references"]["demo_normalized"] == pytest.approx(refs["demo_normalized"], rel=1e-9)
    assert summary["demos"]["path"] == str(demos_dir)


# ------------------------------------------------------------------------------------------ run
def hypo_run(tmp_path_factory, domain: str, *extra: str):
    out = tmp_path_factory.mktemp(f"{domain}-hypo")
    proc = run_cli("--domain", domain, "--steps", str(STEPS), "--out", str(out), *EVAL, *HYPO_TINY, *extra)
    assert proc.returncode == 0, proc.stderr[-3000:]
    run_dir = only_run_dir(out)
    return run_dir, proc


@pytest.fixture(scope="module")
def mujoco_hypo(tmp_path_factory):
    return hypo_run(tmp_path_factory, "mujoco")


@pytest.mark.parametrize("domain, task", [("uav", "corridor"), ("football", "breakthrough"), ("mujoco", "hopper"),
                                          ("driving", "parking")])
def test_hypo_on_the_shipped_demos(tmp_path_factory, mujoco_hypo, domain, task):
    """``python -m hypo_bench.run --domain D``: HYPO, the default task, the shipped demos and references."""
    run_dir, proc = mujoco_hypo if domain == "mujoco" else hypo_run(tmp_path_factory, domain)
    assert run_dir.name.startswith(f"{domain}-{task}-hypo-s0-")
    refs = shipped_references(domain, task)
    rows, summary, config = check_run_numbers(run_dir, refs)
    assert summary["algo"] == config["algo"] == "hypo" and summary["reward"] == "sparse"
    assert config["train"]["env_config"] == {}  # the defaults: on UAV, the JSBSim backend
    check_shipped_demos(domain, task, config, summary, refs)
    for key in HYPO_COLUMNS:  # HYPO itself ran (its discriminator and guider updated)
        assert math.isfinite(rows[-1][key]), key
    assert math.isnan(rows[0]["hypo/eta"])  # no update before the first evaluation
    # the one-line result a user reads
    assert f"normalized score {summary['final_normalized_score']:.1f}" in proc.stdout
    assert f"demo {refs['demo_normalized']:.1f}" in proc.stdout


MUJOCO_TASKS = ("hopper", "walker2d", "halfcheetah", "ant")


@pytest.mark.parametrize("task", [t for t in MUJOCO_TASKS if t != "hopper"])
def test_hypo_on_every_mujoco_task_s_shipped_demos(tmp_path_factory, task):
    """``--domain mujoco --task T`` finds T's own shipped references and demos (not Hopper's)."""
    run_dir, _ = hypo_run(tmp_path_factory, "mujoco", "--task", task)
    assert run_dir.name.startswith(f"mujoco-{task}-hypo-s0-")
    refs = shipped_references("mujoco", task)
    rows, summary, config = check_run_numbers(run_dir, refs)
    check_shipped_demos("mujoco", task, config, summary, refs)
    for key in HYPO_COLUMNS:
        assert math.isfinite(rows[-1][key]), key


@pytest.mark.parametrize("domain, task", [*(("mujoco", t) for t in MUJOCO_TASKS), ("driving", "parking")])
def test_each_pipeline_task_ships_a_partial_expert_from_its_expert_run(domain, task):
    """The data the issues ask for: random below the demos below the expert; a partial expert at about 25
    normalized, an earlier checkpoint of the expert's own run (not a noised good policy), or on a task with
    a success event, one chosen by its success rate whose demos hold that event; 10 demo episodes; the
    command that remakes it."""
    refs = shipped_references(domain, task)
    assert refs["random"] < refs["demo"] < refs["expert"]
    requested_rate = refs.get("selection", {}).get("success_rate")
    if requested_rate is None:
        assert 15.0 <= refs["demo_normalized"] <= 35.0 and 15.0 <= refs["partial_expert_normalized"] <= 35.0
    else:  # parking: chosen by its parked rate (issue 37), not by the dense score
        assert abs(refs["partial_expert_success_rate"] - requested_rate) <= 0.1
        assert refs["partial_expert_success_rate"] < refs["expert_success_rate"]
        assert 1 <= refs["demo_successes"] < refs["demo_episodes"]
        assert f"--success-rate {requested_rate}" in refs["command"]
    assert refs["partial_expert_step"] < refs["expert_step"]
    assert refs["demo_episodes"] == 10 == len(dataset_returns(DATA / domain / task / "demos"))
    assert refs["command"].startswith(f"python -m hypo_bench.demos --domain {domain} --task {task}")
    assert (DATA / domain / task / "expert.pt").stat().st_size < 200_000
    # The expert trained for the domain's expert budget on this task (a preset, e.g. HalfCheetah's 5M),
    # so the data and `python -m hypo_bench.run --reward dense` agree on what an expert is.
    run_command = (refs.get("source_run_command") or "").split()
    if "--steps" in run_command:
        budget = presets.budget(get_domain(domain), task, "ppo", learner_core=False, expert=True)
        assert int(run_command[run_command.index("--steps") + 1]) == budget, run_command


def evaluate_here(policy_path, domain: str, task: str, seeds, env_config: dict | None = None):
    """Deterministic episodes of a saved policy from the given reset seeds, written here (not the
    harness's evaluation): the mean dense and sparse returns."""
    from hypo_bench.policies import load_policy

    policy = load_policy(policy_path)
    spec = get_domain(domain).task(task)
    dense, sparse = [], []
    for seed in seeds:
        env = spec.make(reward="dense", **(env_config or {}))
        obs, _ = env.reset(seed=seed)
        total = total_sparse = 0.0
        while True:
            action = policy.act(np.asarray(obs)[None], deterministic=True)[0][0]
            if hasattr(env.action_space, "low"):
                action = np.clip(action, env.action_space.low, env.action_space.high)
            else:
                action = int(action)
            obs, _, terminated, truncated, info = env.step(action)
            total += info["dense_reward"]
            total_sparse += info["sparse_reward"]
            if terminated or truncated:
                break
        env.close()
        dense.append(total)
        sparse.append(total_sparse)
    return float(np.mean(dense)), float(np.mean(sparse))


EVAL_SEED = RunSeeds(0).evaluation  # episode i of every evaluation of seed 0 starts from EVAL_SEED + i


def test_final_dense_return_is_that_of_the_saved_policy(mujoco_hypo):
    """The last evaluation, redone here on the saved policy: same start states, deterministic actions,
    the dense reward summed over each episode."""
    run_dir, _ = mujoco_hypo
    dense, sparse = evaluate_here(run_dir / "checkpoints" / "last.pt", "mujoco", "hopper", [EVAL_SEED, EVAL_SEED + 1])
    last = rows_of(run_dir)[-1]
    assert last["eval/dense_return"] == pytest.approx(dense, rel=1e-6)
    assert last["eval/sparse_return"] == pytest.approx(sparse, abs=1e-9)


# ------------------------------------------------------------------------------------------ demos
def expert_run(tmp_path_factory, domain: str, *extra: str):
    """A tiny dense PPO run with a policy snapshot at every evaluation (steps 0, 128, 256, 384)."""
    out = tmp_path_factory.mktemp(f"{domain}-expert")
    proc = run_cli("--domain", domain, "--algo", "ppo", "--reward", "dense", "--steps", "384", "--out", str(out),
                   *EVAL, "--set", "train.snapshot_policies=true", *extra)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return only_run_dir(out)


def _actor(path):
    state = load_state(path, "policy file")
    return state["policy"]["actor"]  # PPO's export, in a policy file and in a checkpoint alike


@pytest.mark.parametrize("domain, task, env_set", [
    ("football", "breakthrough", ()),
    # The kinematic backend keeps this test to seconds (untrained policies hover to the time limit); it
    # also exercises the data folder of a non-default env config.
    ("uav", "corridor", ("--set", "env.backend=kinematic")),
])
def test_demos_from_an_existing_expert_run(tmp_path_factory, domain, task, env_set):
    run_dir = expert_run(tmp_path_factory, domain, *env_set)
    snapshots = sorted(int(p.stem.split("_")[1]) for p in (run_dir / "checkpoints").glob("step_*.pt"))
    assert snapshots == [0, 128, 256, 384]
    out = tmp_path_factory.mktemp(f"{domain}-data")
    quality, episodes, noise, n_ref = 40.0, 3, 0.05, 4
    proc = run_cli("--domain", domain, "--task", task, "--expert-run", str(run_dir), "--out", str(out),
                   "--quality", str(quality), "--episodes", str(episodes), "--noise", str(noise),
                   "--candidates", "3", "--candidate-episodes", "2", "--reference-episodes", str(n_ref), *env_set,
                   module="hypo_bench.demos")
    assert proc.returncode == 0, proc.stderr[-3000:]
    variant = "backend=kinematic" if env_set else ""
    task_dir = out / domain / task / variant
    refs = json.loads((task_dir / "references.json").read_text())
    assert refs["source_run"] == str(run_dir)
    assert refs["env_config"] == ({"backend": "kinematic"} if env_set else {})
    assert "--reward dense" in refs["source_run_command"]
    assert refs["random_episodes"] == refs["expert_episodes"] == refs["partial_expert_episodes"] == n_ref

    # the expert: the best, in the selection round, of the three best-logged snapshots
    logged = {int(r["step"]): r["eval/dense_return"] for r in rows_of(run_dir)}
    top3 = sorted(logged, key=lambda s: logged[s], reverse=True)[:3]
    expert_round = {int(k): v for k, v in refs["selection"]["expert"]["dense_returns"].items()}
    assert sorted(expert_round) == sorted(top3)
    assert refs["expert_step"] == max(expert_round, key=lambda s: expert_round[s])

    # the partial expert: the candidate nearest the requested quality, on the selection round's scale
    provisional = {"random": refs["random"], "expert": expert_round[refs["expert_step"]]}
    candidates = {int(k): normalize(provisional, v)
                  for k, v in refs["selection"]["partial_expert"]["dense_returns"].items()}
    printed = {int(s): float(v) for s, v in re.findall(r"candidate step (\d+): normalized (-?[\d.]+)", proc.stderr)}
    assert len(candidates) == 3 and set(candidates) <= set(snapshots) and printed.keys() == candidates.keys()
    assert all(printed[k] == pytest.approx(candidates[k], abs=0.05) for k in candidates)
    assert refs["partial_expert_step"] == min(candidates, key=lambda k: (abs(candidates[k] - quality), k))

    # The recorded scores are those of the exported policies, evaluated here from the recorded seeds
    # (episode i from seed + i) on fresh episodes.
    env_config = refs["env_config"]
    random_seed, expert_seed, partial_seed = refs["random_seed"], refs["expert_seed"], refs["partial_expert_seed"]
    assert len({random_seed, expert_seed, partial_seed, refs["selection"]["expert"]["seed"],
                refs["selection"]["partial_expert"]["seed"]}) == 5  # no score measured on its selection episodes
    expert = evaluate_here(task_dir / "expert.pt", domain, task, range(expert_seed, expert_seed + n_ref), env_config)
    assert refs["expert"] == pytest.approx(expert[0], rel=1e-6)
    partial = evaluate_here(task_dir / "partial_expert.pt", domain, task, range(partial_seed, partial_seed + n_ref),
                            env_config)
    assert refs["partial_expert_normalized"] == pytest.approx(normalize(refs, partial[0]), rel=1e-6)
    for name, step in (("expert.pt", refs["expert_step"]), ("partial_expert.pt", refs["partial_expert_step"])):
        exported, snapshot = _actor(task_dir / name), _actor(run_dir / "checkpoints" / f"step_{step:09d}.pt")
        assert exported.keys() == snapshot.keys()
        assert all(torch.equal(exported[k], snapshot[k]) for k in exported), name

    # the dataset: the requested episodes, their return on the references' scale, the metadata
    returns = dataset_returns(task_dir / "demos")
    assert len(returns) == episodes == refs["demo_episodes"]
    assert refs["demo"] == pytest.approx(np.mean(returns), rel=1e-9)
    assert refs["demo_normalized"] == pytest.approx(normalize(refs, np.mean(returns)), rel=1e-9)
    meta = json.loads((task_dir / "demos" / "data" / "metadata.json").read_text())
    assert meta["total_episodes"] == episodes
    assert meta["ref_min_score"] == pytest.approx(refs["random"]) and meta["ref_max_score"] == pytest.approx(
        refs["expert"])
    ours = meta["hypo_bench"]
    assert ours["source_checkpoint"] == f"step_{refs['partial_expert_step']:09d}.pt"
    assert ours["quality_requested"] == quality and ours["collection_noise"] == noise and ours["episodes"] == episodes
    assert ours["partial_expert_normalized_score"] == pytest.approx(refs["partial_expert_normalized"])
    assert ours["demo_normalized_score"] == pytest.approx(refs["demo_normalized"])
    with h5py.File(task_dir / "demos" / "data" / "main_data.hdf5", "r") as fh:
        for key in fh:
            ep = fh[key]
            n = len(ep["actions"])
            assert len(ep["observations"]) == n + 1 and n >= 1
            ends = np.logical_or(ep["terminations"][()], ep["truncations"][()])
            assert ends[-1] and not ends[:-1].any(), key  # one episode per entry, ended at its last step


# ------------------------------------------------------------------------------------------ report
def only_run_dir_with(folder, needle: str):
    dirs = [p for p in folder.iterdir() if p.is_dir() and needle in p.name]
    assert len(dirs) == 1, dirs
    return dirs[0]


def test_report_table_and_plot(tmp_path, mujoco_hypo):
    runs = tmp_path / "runs"
    for seed in (0, 1):
        proc = run_cli("--domain", "mujoco", "--algo", "ppo", "--steps", str(STEPS), "--seed", str(seed),
                       "--out", str(runs), *EVAL)
        assert proc.returncode == 0, proc.stderr[-2000:]
    # A third seed with a known, distant final score (a copy of seed 1's folder): tiny runs of two seeds
    # score within a few tenths of each other, where the table's one decimal would not show the
    # standard deviation's divisor.
    seed1 = only_run_dir_with(runs, "-s1-")
    copy = runs / seed1.name.replace("-s1-", "-s2-")
    shutil.copytree(seed1, copy)
    edited = json.loads((copy / "summary.json").read_text())
    edited.update(seed=2, final_normalized_score=50.0)
    (copy / "summary.json").write_text(json.dumps(edited))
    hypo_dir, _ = mujoco_hypo
    plot = tmp_path / "curves.png"
    proc = run_cli(str(runs), str(hypo_dir), "--markdown", "--plot", str(plot), module="hypo_bench.report")
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = [x for x in proc.stdout.splitlines() if x.startswith("| mujoco/hopper")]
    table = {cells[1]: cells for cells in ([c.strip() for c in x.strip("|").split("|")] for x in lines)}
    assert sorted(table) == ["hypo", "ppo"]

    summaries = [json.loads(p.read_text()) for p in sorted(runs.glob("*/summary.json"))]
    assert sorted(s["seed"] for s in summaries) == [0, 1, 2]
    final = np.array([s["final_normalized_score"] for s in summaries])
    last = [np.mean([r["eval/normalized_score"] for r in rows_of(p.parent)][-10:])
            for p in sorted(runs.glob("*/summary.json"))]
    ppo = table["ppo"]
    assert ppo[2] == "3" and ppo[3] == f"{STEPS:,}"
    assert ppo[4] == ", ".join(f"{x:.1f}" for x in last)
    demo = shipped_references("mujoco", "hopper")["demo_normalized"]
    passed = [next((int(r["step"]) for r in rows_of(p.parent) if r["eval/normalized_score"] >= demo + 25), None)
              for p in sorted(runs.glob("*/summary.json"))]
    assert ppo[6] == f"{sum(p is not None for p in passed)} of 3 (" + ", ".join(
        "-" if p is None else f"{p / 1000:,.0f}k" for p in passed) + ")"
    assert ppo[7] == f"{final.mean():.1f} ({final.min():.1f}..{final.max():.1f})"
    assert ppo[8] == f"{np.mean([s['final_success_rate'] for s in summaries]):.2f}"
    assert ppo[9] == f"{shipped_references('mujoco', 'hopper')['demo_normalized']:.1f}"
    hypo = json.loads((hypo_dir / "summary.json").read_text())
    hypo_last = np.mean([r["eval/normalized_score"] for r in rows_of(hypo_dir)][-10:])
    assert table["hypo"][2] == "1" and table["hypo"][4] == f"{hypo_last:.1f}"
    assert table["hypo"][5] == f"{hypo_last:.1f} [{hypo_last:.1f}, {hypo_last:.1f}]"  # one run: no spread
    hypo_rows = rows_of(hypo_dir)
    past = [r["step"] for r in hypo_rows if r["eval/normalized_score"] >= hypo["references"]["demo_normalized"] + 25]
    assert table["hypo"][6] == (f"1 of 1 ({past[0] / 1000:,.0f}k)" if past else "0 of 1 (-)")

    from PIL import Image

    image = np.asarray(Image.open(plot).convert("RGB"))
    assert image.shape[0] >= 200 and image.shape[1] >= 300
    assert len(np.unique(image.reshape(-1, 3), axis=0)) > 10  # curves, bands and text, not a blank canvas
    for colour in ((31, 119, 180), (255, 127, 14)):  # matplotlib's first two line colours: the two groups' curves
        assert (np.abs(image.astype(int) - colour).sum(axis=2) < 30).sum() > 100, colour


def test_a_demo_study_writes_one_dataset_per_quality_from_one_expert_run(tmp_path_factory):
    run_dir = expert_run(tmp_path_factory, "football")
    out = tmp_path_factory.mktemp("study")
    # --out relative to the working directory, as docs/demo-study.md writes it (data/study)
    proc = run_cli("--domain", "football", "--expert-run", str(run_dir), "--out", out.name, "--qualities", "10,60",
                   "--episodes", "2", "--candidates", "4", "--candidate-episodes", "2", "--reference-episodes", "3",
                   module="hypo_bench.demos", cwd=out.parent)
    assert proc.returncode == 0, proc.stderr[-3000:]
    task_dir = out / "football" / "breakthrough"
    refs = {q: json.loads((task_dir / f"quality={q}" / "references.json").read_text()) for q in ("10", "60")}
    assert [refs[q]["selection"]["quality"] for q in ("10", "60")] == [10.0, 60.0]
    # One expert run: the same expert and references for every quality; each partial expert is the
    # candidate nearest its own quality.
    assert refs["10"]["expert_step"] == refs["60"]["expert_step"] and refs["10"]["random"] == refs["60"]["random"]
    for q, quality in (("10", 10.0), ("60", 60.0)):
        provisional = {"random": refs[q]["random"],
                       "expert": refs[q]["selection"]["expert"]["dense_returns"][str(refs[q]["expert_step"])]}
        candidates = {int(k): normalize(provisional, v)
                      for k, v in refs[q]["selection"]["partial_expert"]["dense_returns"].items()}
        assert refs[q]["partial_expert_step"] == min(candidates, key=lambda k: (abs(candidates[k] - quality), k))
        assert (task_dir / f"quality={q}" / "demos").is_dir()
        meta = json.loads((task_dir / f"quality={q}" / "demos" / "data" / "metadata.json").read_text())
        assert meta["hypo_bench"]["quality_requested"] == quality  # its own quality, not --quality's default
    proc = run_cli("--domain", "football", "--steps", "128", "--num-envs", "2", "--set", "rollout_steps=64",
                   "--set", "guider_pretrain_steps=5", "--set", "train.eval_episodes=1", "--no-progress",
                   "--demos", str(task_dir / "quality=60" / "demos"), "--demo-episodes", "1",
                   "--out", str(out / "runs"))
    assert proc.returncode == 0, proc.stderr[-2000:]
