"""Driving domain (highway-env): sparse rewards by hand, the info contract, seeding, flattening, config."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("highway_env")

from gymnasium.utils.env_checker import check_env  # noqa: E402

import hypo_bench  # noqa: E402,F401  (registers the hypo_bench/ namespace)
from domains.base import DomainError  # noqa: E402
from domains.driving import DOMAIN, GOAL_KEYS, make_env  # noqa: E402
from hypo_bench import registry as reg  # noqa: E402
from hypo_bench.config import env_settings, field_docs  # noqa: E402
from hypo_bench.testing import check_domain  # noqa: E402

HIGHWAY_ACTIONS = {"LANE_LEFT": 0, "IDLE": 1, "LANE_RIGHT": 2, "FASTER": 3, "SLOWER": 4}


def _base(env):
    return env.unwrapped.highway_env


def _run_to_end(env, action, limit: int = 1000):
    steps, infos = 0, []
    for _ in range(limit):
        obs, reward, terminated, truncated, info = env.step(action)
        steps += 1
        infos.append(info)
        if terminated or truncated:
            return steps, reward, terminated, truncated, infos
    raise AssertionError("episode did not end")


# ----------------------------------------------------------------------------------- the contract
@pytest.mark.parametrize("task", sorted(DOMAIN.tasks))
def test_gymnasium_check_env(task):
    env = DOMAIN.make(task, reward="sparse")  # (check_domain below runs it in both settings)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no checker warning, but for parking's unbounded positions and
        warnings.filterwarnings("ignore", message=".*Box observation space (minimum|maximum) value is")  # speeds
        check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_check_domain_through_the_registry():
    domain = reg.get_domain("driving")
    assert domain is DOMAIN and domain.default_task == "parking"
    assert "highway-env" in domain.simulator_packages
    check_domain(domain, steps=40)  # check_env in both settings, info keys, is_success, same seed twice


def test_registered_ids_and_public_api():
    env = hypo_bench.make("driving")
    assert env.spec.id == "hypo_bench/DrivingParking-v0" and env.unwrapped.task == "parking"
    assert gym.make("hypo_bench/DrivingHighway-v0").unwrapped.task == "highway"
    assert "driving" in hypo_bench.domains()


def test_every_setting_has_a_doc_line_and_sparse_settings_share_data():
    for task in DOMAIN.tasks.values():
        docs = field_docs(task.config_class)
        names = [f for f in task.config_class.__dataclass_fields__]
        assert all(docs.get(n) for n in names), set(names) - set(docs)
    highway = DOMAIN.task("highway")
    variant = highway.data_variant({"crash_reward": 0.0, "arrival_distance": 600.0, "success_reward": 2.0,
                                    "vehicles_count": 10})
    assert variant == {"vehicles_count": 10}


# --------------------------------------------------------------------------------- parking rewards
def _park(env) -> None:
    """Put the car on its goal spot, aligned with it, standing still."""
    base = _base(env)
    car, goal = base.vehicle, base.vehicle.goal
    car.position = np.array(goal.position, dtype=float)
    car.heading = float(goal.heading)
    car.speed = 0.0


def test_parking_success_pays_plus_one_and_terminates():
    env = DOMAIN.make("parking", reward="sparse")
    env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(np.zeros(2, np.float32))
    assert reward == 0.0 and not terminated and "is_success" not in info  # not there yet
    _park(env)
    obs, reward, terminated, truncated, info = env.step(np.zeros(2, np.float32))
    assert reward == 1.0 and info["sparse_reward"] == 1.0
    assert terminated and not truncated and info["is_success"] is True and info["crashed"] is False
    assert info["goal_distance"] < 0.12 and info["dense_reward"] == pytest.approx(-info["goal_distance"])


def test_parking_crash_pays_minus_one_and_terminates():
    env = DOMAIN.make("parking", reward="sparse", add_walls=True)
    env.reset(seed=0)
    car = _base(env).vehicle
    car.position = np.array([0.0, 21.0])  # on the top wall (walls at y = +-21 m)
    car.heading, car.speed = np.pi / 2, 2.0
    obs, reward, terminated, truncated, info = env.step(np.zeros(2, np.float32))
    assert reward == -1.0 and info["sparse_reward"] == -1.0 and info["crashed"] is True
    assert terminated and not truncated and info["is_success"] is False
    # Dense: highway-env's own (the weighted goal distance and its -5 collision term), and the goal
    # distance again for each of the 119 steps left of the 120-step limit (40 s at 3 Hz).
    assert info["dense_reward"] == pytest.approx(-info["goal_distance"] * 120 - 5.0)
    # Charged as staying put: never cheaper than the rest of the episode at that distance.
    env = DOMAIN.make("parking", reward="dense", crash_charges_time_left=False, add_walls=True)
    env.reset(seed=0)
    car = _base(env).vehicle
    car.position, car.heading, car.speed = np.array([0.0, 21.0]), np.pi / 2, 2.0
    obs, reward, terminated, truncated, info = env.step(np.zeros(2, np.float32))
    assert terminated and reward == pytest.approx(-info["goal_distance"] - 5.0)  # highway-env's as is


def test_parking_crash_and_success_settings_change_the_sparse_reward_only():
    env = DOMAIN.make("parking", reward="sparse", crash_reward=-3.0, success_reward=2.0, add_walls=True)
    env.reset(seed=0)
    _park(env)
    assert env.step(np.zeros(2, np.float32))[1] == 2.0
    env.reset(seed=0)
    car = _base(env).vehicle
    car.position, car.heading, car.speed = np.array([0.0, 21.0]), np.pi / 2, 2.0
    assert env.step(np.zeros(2, np.float32))[1] == -3.0


def test_parking_dense_reward_is_highway_envs_own_but_for_a_crash():
    from highway_env.envs.parking_env import ParkingEnv

    ours = DOMAIN.make("parking", reward="dense")
    ref = ParkingEnv(config={"duration": 40, "policy_frequency": 3, "add_walls": True})
    o1, _ = ours.reset(seed=5)
    o2, _ = ref.reset(seed=5)
    np.testing.assert_array_equal(o1, np.concatenate([o2[k] for k in GOAL_KEYS]).astype(np.float32))
    rng = np.random.default_rng(1)
    for t in range(20):
        a = rng.uniform(-1, 1, 2).astype(np.float32)
        s1, s2 = ours.step(a), ref.step(a)
        charge = s1[4]["goal_distance"] * (119 - t) if s1[4]["crashed"] else 0.0
        assert s1[1] == pytest.approx(s2[1] - charge) and s1[4]["dense_reward"] == pytest.approx(s1[1])
        assert s1[2] == s2[2]
        if s1[2]:
            break


def test_parking_time_limit_is_a_truncation_with_is_success_only_at_the_end():
    env = DOMAIN.make("parking", reward="sparse", duration=4.0)  # 4 s at 3 Hz: 12 steps
    env.reset(seed=0)
    steps, reward, terminated, truncated, infos = _run_to_end(env, np.zeros(2, np.float32))  # stands still
    assert steps == 12 and truncated and not terminated and reward == 0.0
    assert infos[-1]["is_success"] is False and all("is_success" not in i for i in infos[:-1])
    assert all({"sparse_reward", "dense_reward"} <= set(i) for i in infos)


# --------------------------------------------------------------------------------- highway rewards
def test_highway_arrival_pays_once_and_is_success_at_the_time_limit():
    env = DOMAIN.make("highway", reward="sparse", vehicles_count=0)  # an empty road: nothing to hit
    env.reset(seed=0)
    env_u = env.unwrapped
    obs, reward, terminated, truncated, info = env.step(HIGHWAY_ACTIONS["IDLE"])
    assert reward == 0.0 and 20 < info["distance"] < 30  # about 25 m/s for 1 s
    car = _base(env).vehicle
    car.position = np.array([env_u._x0 + 740.0, car.position[1]])
    obs, reward, terminated, truncated, info = env.step(HIGHWAY_ACTIONS["IDLE"])
    assert info["distance"] >= 750.0 and reward == 1.0 and not terminated and not truncated
    steps, reward, terminated, truncated, infos = _run_to_end(env, HIGHWAY_ACTIONS["IDLE"])
    assert [i["sparse_reward"] for i in infos] == [0.0] * steps  # paid once
    assert steps + 2 == 30 and truncated and not terminated and infos[-1]["is_success"] is True


def test_highway_crash_pays_minus_one_terminates_and_cancels_success():
    env = DOMAIN.make("highway", reward="sparse")
    env.reset(seed=0)
    base = _base(env)
    car = base.vehicle
    car.position = np.array([env.unwrapped._x0 + 760.0, car.position[1]])  # arrives on the first step ...
    obs, reward, terminated, truncated, info = env.step(HIGHWAY_ACTIONS["IDLE"])
    assert reward == 1.0 and not terminated
    other = next(v for v in base.road.vehicles if v is not car)
    other.position = np.array(car.position, dtype=float)  # ... then another car sits where it is
    obs, reward, terminated, truncated, info = env.step(HIGHWAY_ACTIONS["IDLE"])
    assert reward == -1.0 and info["crashed"] is True
    assert terminated and not truncated and info["is_success"] is False


def test_highway_sparse_and_dense_rewards_in_info_for_both_settings():
    runs = {}
    for setting in ("sparse", "dense"):
        env = DOMAIN.make("highway", reward=setting)
        env.reset(seed=3)
        rows = []
        for action in [3, 1, 0, 4, 2, 1, 1, 3]:
            _, reward, terminated, truncated, info = env.step(action)
            assert reward == info[f"{setting}_reward"]
            rows.append((info["sparse_reward"], info["dense_reward"], reward))
            if terminated or truncated:
                break
        runs[setting] = rows
    assert [r[:2] for r in runs["sparse"]] == [r[:2] for r in runs["dense"]]
    assert all(0.0 <= r[1] <= 1.0 for r in runs["dense"])  # highway-env's normalized reward


# ------------------------------------------------------------------------------ seeding, observation
@pytest.mark.parametrize("task", sorted(DOMAIN.tasks))
def test_same_seed_same_trajectory_including_other_vehicles(task):
    def trajectory(seed: int, steps: int = 15):
        env = DOMAIN.make(task, reward="sparse", **({"vehicles_count": 6} if task == "parking" else {}))
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(0)
        out = [obs]
        for _ in range(steps):
            a = int(rng.integers(5)) if task == "highway" else rng.uniform(-1, 1, 2).astype(np.float32)
            obs, reward, terminated, truncated, _ = env.step(a)
            out += [obs, np.array([reward])]
            out += [np.array([*v.position, v.speed, v.heading]) for v in _base(env).road.vehicles]
            if terminated or truncated:
                obs, _ = env.reset()
                out.append(obs)
        return out

    a, b = trajectory(11), trajectory(11)
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(trajectory(12, steps=0)[0], a[0])  # another seed, another start


def test_parking_observation_is_observation_achieved_desired_in_order():
    env = DOMAIN.make("parking")
    obs, _ = env.reset(seed=2)
    obs, *_ = env.step(np.array([0.5, 0.3], np.float32))
    car = _base(env).vehicle
    goal = car.goal
    scales = np.array([100, 100, 5, 5, 1, 1])
    ego = np.array([*car.position, *car.velocity, np.cos(car.heading), np.sin(car.heading)]) / scales
    spot = np.array([*goal.position, *goal.velocity, np.cos(goal.heading), np.sin(goal.heading)]) / scales
    assert obs.shape == (18,) and obs.dtype == np.float32
    np.testing.assert_allclose(obs[0:6], ego, rtol=1e-5, atol=1e-6)      # observation
    np.testing.assert_allclose(obs[6:12], ego, rtol=1e-5, atol=1e-6)     # achieved_goal
    np.testing.assert_allclose(obs[12:18], spot, rtol=1e-5, atol=1e-6)   # desired_goal
    assert not np.allclose(ego, spot)
    assert env.observation_space.contains(obs)


def test_parking_fast_observation_equals_highway_envs_and_survives_reset(monkeypatch):
    """The pandas-free goal observation gives highway-env's own numbers (every part, every step, over
    episode ends), and is in place after every reset (highway-env rebuilds its observation objects)."""
    from highway_env.envs.common.observation import KinematicsGoalObservation

    env = DOMAIN.make("parking", reward="dense")
    rng = np.random.default_rng(0)
    env.reset(seed=5)
    compared = 0
    for step in range(150):  # past the 100-step time limit: a reset in between
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        for name in ("observation_type", "observation_type_parking"):
            obs_type = getattr(_base(env), name)
            fast, slow = obs_type.observe(), KinematicsGoalObservation.observe(obs_type)
            assert list(fast) == list(slow) == list(GOAL_KEYS)
            for key in GOAL_KEYS:
                assert fast[key].dtype == slow[key].dtype and np.array_equal(fast[key], slow[key]), (step, key)
            compared += 1
        if terminated or truncated:
            env.reset(seed=6 + step)
    assert compared == 300

    import pandas as pd

    def no_pandas(*args, **kwargs):
        raise AssertionError("pandas used in a parking step")

    env.reset(seed=7)  # highway-env's reset rebuilds the observations (and observes with pandas); steps must not
    monkeypatch.setattr(pd.DataFrame, "from_records", no_pandas)
    for _ in range(5):
        env.step(np.array([0.3, -0.2], np.float32))


def test_highway_observation_is_the_kinematics_table_row_by_row():
    env = DOMAIN.make("highway")
    obs, _ = env.reset(seed=4)
    obs, *_ = env.step(HIGHWAY_ACTIONS["FASTER"])
    table = _base(env).observation_type.observe()  # 5 vehicles x (presence, x, y, vx, vy), ego first
    assert table.shape == (5, 5) and obs.shape == (25,)
    np.testing.assert_array_equal(obs, table.reshape(-1))
    np.testing.assert_array_equal(obs[0::5], table[:, 0])  # presence of each vehicle, ego first
    assert obs[0] == 1.0 and env.observation_space.contains(obs)
    assert env.observation_space.low[0] == 0.0 and env.observation_space.high[1] == 1.0


# ----------------------------------------------------------------------------------- configuration
def test_typed_fields_and_highway_config_reach_highway_env():
    env = DOMAIN.make("highway", simulation_frequency=10, policy_frequency=2, duration=5.0, vehicles_count=7,
                      highway_config={"lanes_count": 4, "collision_reward": -2})
    env.reset(seed=0)
    config = _base(env).config
    assert (config["simulation_frequency"], config["policy_frequency"], config["duration"],
            config["vehicles_count"], config["lanes_count"], config["collision_reward"]) == (10, 2, 5.0, 7, 4, -2)
    assert len(_base(env).road.network.graph["0"]["1"]) == 4  # four lanes were built
    assert len(_base(env).road.vehicles) == 1 + 7
    assert env.unwrapped.max_episode_steps == 10
    parking = DOMAIN.make("parking", highway_config={"screen_width": 300})
    parking.reset(seed=0)
    assert _base(parking).config["screen_width"] == 300
    assert _base(parking).config["add_walls"] is True and len(_base(parking).road.objects) == 1 + 4  # goal, 4 walls
    assert (_base(parking).config["policy_frequency"], _base(parking).config["duration"]) == (3, 40.0)
    open_lot = DOMAIN.make("parking", add_walls=False)
    open_lot.reset(seed=0)
    assert _base(open_lot).config["add_walls"] is False and not _base(open_lot).road.objects[1:]  # goal only


def test_highway_config_parses_from_the_command_line():
    values = env_settings(DOMAIN.task("highway"), {"highway_config": "{'lanes_count': 4}", "vehicles_count": "10"})
    assert values == {"highway_config": {"lanes_count": 4}, "vehicles_count": 10}


@pytest.mark.parametrize("config, match", [
    ({"no_such_setting": 1}, "unknown highway setting"),
    ({"simulation_frequency": 0}, "simulation_frequency must be positive"),
    ({"simulation_frequency": 5, "policy_frequency": 2}, "multiple of policy_frequency"),
    ({"duration": -1.0}, "duration must be positive"),
    ({"duration": 2.5}, "whole number of steps"),
    ({"vehicles_count": -1}, "vehicles_count must not be negative"),
    ({"vehicles_count": 2.5}, "vehicles_count must be a whole number"),
    ({"arrival_distance": 0.0}, "arrival_distance must be positive"),
    ({"crash_reward": float("nan")}, "crash_reward must be a finite number"),
    ({"highway_config": {"lanes_cnt": 4}}, "unknown highway-env config key"),
    ({"highway_config": {"vehicles_count": 4}}, "set it as env.vehicles_count"),
    ({"highway_config": {"controlled_vehicles": 2}}, "controlled_vehicles must be 1"),
    ({"highway_config": {"observation": {"type": "NoSuchObservation"}}}, "highway-env rejected"),
    ({"highway_config": ["lanes_count"]}, "highway_config must be a dict"),
])
def test_bad_settings_raise_domain_error(config, match):
    with pytest.raises(DomainError, match=match):
        DOMAIN.make("highway", **config)


def test_bad_task_reward_and_render_mode_raise_domain_error():
    with pytest.raises(DomainError, match="reward"):
        DOMAIN.make("parking", reward="shaped")
    with pytest.raises(DomainError, match="unknown task"):
        DOMAIN.task("intersection")
    with pytest.raises(DomainError, match="unknown driving task"):
        make_env(task="intersection")
    with pytest.raises(DomainError, match="render_mode"):
        make_env(task="parking", render_mode="video")
    with pytest.raises(DomainError, match="unknown parking setting"):
        DOMAIN.make("parking", arrival_distance=10.0)  # a highway setting


# ------------------------------------------------------------------------------- headless and quiet
def test_headless_without_render_mode_and_frames_with_rgb_array():
    env = DOMAIN.make("highway")
    env.reset(seed=0)
    env.step(HIGHWAY_ACTIONS["IDLE"])
    pygame = sys.modules.get("pygame")  # highway-env's renderer (not imported here: it is highway-env's dependency)
    assert env.render() is None and _base(env).viewer is None
    assert pygame is None or not pygame.display.get_init()
    env.close()
    env = DOMAIN.make("parking", render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3 and frame.mean() > 0
    env.close()


def test_building_stepping_and_rendering_print_nothing():
    code = ("from domains.driving import DOMAIN\n"
            "for task, mode in (('parking', None), ('highway', 'rgb_array')):\n"
            "    env = DOMAIN.make(task, render_mode=mode)\n"
            "    env.reset(seed=0)\n"
            "    for _ in range(3):\n"
            "        env.step(env.action_space.sample())\n"
            "    env.render()\n"
            "    env.close()\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                          env={k: v for k, v in __import__("os").environ.items()
                               if k not in ("DISPLAY", "WAYLAND_DISPLAY", "SDL_VIDEODRIVER", "PYTHONWARNINGS")})
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout == "" and proc.stderr == "", (proc.stdout, proc.stderr)


def test_parking_rewards_heading_term_crash_charge_and_success_bonus():
    # By hand: highway-env's reward -0.3 at goal distance 0.3; the car reversed against a goal facing +y
    # (cos 0, sin 1 against cos 0, sin -1): heading error 2; weight 0.5 costs 1 a step.
    from domains.driving import heading_error, make_config, parking_rewards

    obs = np.zeros(18, np.float32)
    obs[4:6], obs[16:18] = (0.0, -1.0), (0.0, 1.0)
    assert heading_error(obs) == 2.0
    cfg = make_config("parking", heading_weight=0.5, success_bonus=10.0, crash_penalty=7.0)
    assert parking_rewards(cfg, -0.3, False, False, 0.3, 50, 2.0) == (0.0, pytest.approx(-1.3), False)
    # A crash with 50 steps left: the step's cost (0.3 + 1) for each of them, the penalty, the sparse -1.
    crash = parking_rewards(cfg, -5.3, True, False, 0.3, 50, 2.0)
    assert crash == (-1.0, pytest.approx(-5.3 - 1 - 1.3 * 50 - 7), False)
    # Parked: +1 sparse, the bonus on the dense reward; a crash on the same step is no success.
    assert parking_rewards(cfg, -0.05, False, True, 0.05, 50, 0.1) == (1.0, pytest.approx(-0.05 - 0.05 + 10), True)
    assert parking_rewards(cfg, -5.05, True, True, 0.05, 0, 0.1)[2] is False
    # The defaults are the reward as it was (no heading term, no bonus).
    default = make_config("parking")
    assert parking_rewards(default, -0.3, False, True, 0.3, 50, 2.0) == (1.0, -0.3, True)
