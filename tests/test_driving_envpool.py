"""The envpool backend of parking (``env.backend=envpool``): highway-env's dynamics and rewards step for step,
its vector env equal to Gymnasium's SyncVectorEnv of the single env, and one error line for what it cannot serve."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("envpool")
pytest.importorskip("highway_env")

from domains.base import DomainError  # noqa: E402
from domains.driving import DOMAIN, make_env  # noqa: E402
from hypo_bench.testing import check_vector_env  # noqa: E402

WALLS = {"add_walls": True}


def _start_highway_env_at(highway: object, obs: np.ndarray) -> np.ndarray:
    """Put envpool's start (the car's pose, the goal spot) into a reset highway-env parking env, whose own
    reset drew another start from its own generator; its observation from there."""
    base = highway.highway_env
    car = base.vehicle
    car.position = np.array([obs[0] * 100, obs[1] * 100])
    car.heading = math.atan2(obs[5], obs[4])
    car.speed = 0.0
    car.goal.position = np.array([obs[12] * 100, obs[13] * 100])
    car.goal.heading = math.atan2(obs[17], obs[16])
    return highway.flatten(base.observation_type.observe())


@pytest.mark.parametrize(("reward", "shaping"), [("dense", {}), ("sparse", {}),
                                               ("dense", {"heading_weight": 0.5, "success_bonus": 5.0})])
def test_envpool_steps_as_highway_env_does_through_resets(reward, shaping):
    # Six episodes, seeded and continued: random steering (reaches the 8 s time limit) and full throttle
    # (into a wall: the crash, its -1 and the dense charge for the steps left).
    pool = make_env(reward=reward, backend="envpool", duration=8, **WALLS, **shaping)
    highway = make_env(reward=reward, duration=8, **WALLS, **shaping)
    rng = np.random.default_rng(0)
    ends = []
    for episode in range(6):
        obs, info = pool.reset(seed=episode) if episode < 3 else pool.reset()
        highway.reset(seed=0)
        np.testing.assert_allclose(obs, _start_highway_env_at(highway, obs), atol=1e-6)
        for _ in range(60):
            action = np.array([1.0, 0.0], np.float32) if episode % 2 else rng.uniform(-1, 1, 2).astype(np.float32)
            got, want = pool.step(action), highway.step(action)
            np.testing.assert_allclose(got[0], want[0], atol=1e-5)
            assert got[1] == pytest.approx(want[1], rel=1e-6, abs=1e-6)
            assert got[2:4] == want[2:4]
            for key in ("sparse_reward", "crashed", "is_success"):
                assert got[4].get(key) == want[4].get(key), key
            for key in ("dense_reward", "goal_distance", "speed"):
                assert got[4][key] == pytest.approx(want[4][key], rel=1e-6, abs=1e-6), key
            if got[2] or got[3]:
                ends.append(("crash" if got[4]["crashed"] else "time limit", got[4]["sparse_reward"]))
                break
    assert ends == [("time limit", 0.0), ("crash", -1.0)] * 3


@pytest.mark.parametrize("reward", ["sparse", "dense"])
def test_the_envpool_vector_env_is_the_sync_vector_env_of_the_single_env(reward):
    # Env i of a pool seeded s is the single env seeded s + i; an ended env restarts in the same step.
    check_vector_env(DOMAIN.task("parking"), reward, steps=200, num_envs=3, backend="envpool", duration=4, **WALLS)


def test_the_training_loop_gets_the_envpool_pool():
    from domains.driving_envpool import EnvpoolParkingVectorEnv

    envs = DOMAIN.task("parking").make_vector(4, backend="envpool", **WALLS)
    assert isinstance(envs, EnvpoolParkingVectorEnv) and envs.num_envs == 4


@pytest.mark.parametrize(("settings", "says"), [
    ({"add_walls": False}, "always has walls"),
    ({"vehicles_count": 3, **WALLS}, "no parked cars"),
    ({"highway_config": {"screen_width": 300}, **WALLS}, "no other highway-env keys"),
    ({"duration": 7.5, **WALLS}, "whole seconds"),
])
def test_what_envpool_cannot_serve_is_one_error(settings, says):
    with pytest.raises(DomainError, match=says):
        make_env(backend="envpool", **settings)


def test_an_envpool_run_through_the_cli_and_a_refused_one(tmp_path):
    base = [sys.executable, "-m", "hypo_bench.run", "--domain", "driving", "--task", "parking", "--algo", "ppo",
            "--steps", "2048", "--out", str(tmp_path), "--set", "env.backend=envpool"]
    refused = subprocess.run(base + ["--set", "env.add_walls=false"], capture_output=True, text=True, timeout=300)
    assert refused.returncode == 2, refused.stderr
    assert refused.stderr.count("\n") == 1 and "always has walls" in refused.stderr
    done = subprocess.run(base + ["--set", "train.eval_episodes=2"],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]


# The shipped data of parking recorded on envpool: the default lot, and the walled 40 s lot at 5 Hz.
RECORDED_ON_ENVPOOL = ["", "policy_frequency=5"]


@pytest.mark.parametrize("variant", RECORDED_ON_ENVPOOL)
def test_the_shipped_parking_policies_replay_their_recorded_parked_rates(variant):
    # catches: an expert or references file moved to another variant's folder (the lot's defaults changed
    # once), a reference replayed under the task's current defaults instead of its recorded env_config, and
    # a change to the success test or the dense reward.
    import json

    from hypo_bench.demos import evaluate_fixed
    from hypo_bench.policies import greedy, load_policy
    from hypo_bench.registry import DATA_DIR

    folder = DATA_DIR / "driving" / "parking" / variant
    refs = json.loads((folder / "references.json").read_text())
    task = DOMAIN.task("parking")
    for name, prefix in (("expert.pt", "expert"), ("partial_expert.pt", "partial_expert")):
        result = evaluate_fixed(task, greedy(load_policy(folder / name)), refs[f"{prefix}_seed"],
                                refs[f"{prefix}_episodes"], refs["env_config"])
        assert np.mean(result.successes) == pytest.approx(refs[f"{prefix}_success_rate"], abs=1e-12), name
        if prefix == "expert":
            assert np.mean(result.dense_returns) == pytest.approx(refs["expert"], rel=1e-6)
