"""Football domain: GRF semantics (rewards, end conditions, observation, sticky actions), API checks."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from gymnasium.utils.env_checker import check_env  # noqa: E402
from pettingzoo.test import parallel_api_test  # noqa: E402

from domains.base import DomainError  # noqa: E402
from domains.football import DOMAIN, make_env, parallel_env, save_episode_animation  # noqa: E402
from domains.football import sim as S  # noqa: E402
from domains.football.config import make_config  # noqa: E402
from domains.football.heuristic import direction_toward, run_and_shoot  # noqa: E402
from hypo_bench.testing import check_domain, check_sim_state_hooks  # noqa: E402

# GRF's checkpoint thresholds (CheckpointRewardWrapper: 0.99 - 0.8/9 * k), to 3 decimals as documented.
GRF_THRESHOLDS = (0.990, 0.901, 0.812, 0.723, 0.634, 0.546, 0.457, 0.368, 0.279, 0.190)

# Opponents that never move or tackle: the scene only changes through the controlled player.
FROZEN = dict(defender_speed=0.0, keeper_speed=0.0, tackle_prob=0.0)
# A carrier starting at x = 0.2 (d = 0.8 from the goal): GRF's quirk pays 3 checkpoints at once.
AT_02 = dict(FROZEN, attack_x=0.2)


def expected_checkpoints(d: float) -> int:
    return sum(1 for t in GRF_THRESHOLDS if d <= t + 5e-4)


def place_carrier(env, x_norm: float, y_norm: float = 0.0):
    """Move the ball carrier (and the ball at its feet) to a GRF position."""
    sim = env.unwrapped.sim
    p = sim.owner
    p.x, p.y, p.vx, p.vy, p.fx, p.fy = x_norm * S.X_SCALE, y_norm * S.Y_SCALE, 0.0, 0.0, 1.0, 0.0
    sim._carry()
    return p


def run_until_done(env, action=S.IDLE, limit=1000):
    total = {"sparse": 0.0, "dense": 0.0}
    for _ in range(limit):
        obs, reward, terminated, truncated, info = env.step(action)
        total["sparse"] += info["sparse_reward"]
        total["dense"] += info["dense_reward"]
        if terminated or truncated:
            return obs, info, terminated, truncated, total
    raise AssertionError("episode did not end")


# ----------------------------------------------------------------------------- API and conformance
def test_domain_contract():
    assert DOMAIN.name == "football"
    assert DOMAIN.default_task == "breakthrough"
    assert set(DOMAIN.tasks) == {"breakthrough", "3v1", "breakthrough-ma", "3v1-ma"}
    for task in DOMAIN.tasks.values():
        assert task.max_episode_steps is None
        assert task.entry_point.startswith("domains.football.")
    check_domain(DOMAIN, steps=300)


@pytest.mark.parametrize("task", ["breakthrough", "3v1"])
def test_gymnasium_check_env_with_sticky_bits(task):
    env = make_env(task, reward="dense", sticky_actions_obs=True)
    assert env.observation_space.shape == (125,)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.parametrize("task", ["breakthrough", "3v1"])
def test_parallel_api(task):
    parallel_api_test(parallel_env(task, reward="dense"), num_cycles=500)


def test_gym_make_and_spaces():
    env = gym.make("hypo_bench/FootballBreakthrough-v0", reward="sparse")
    assert env.unwrapped.reward_setting == "sparse"
    assert env.action_space == gym.spaces.Discrete(19)
    assert env.observation_space.shape == (115,) and env.observation_space.dtype == np.float32
    env.close()
    assert len(S.ACTION_NAMES) == 19 and S.ACTION_NAMES[12] == "shot" and S.ACTION_NAMES[17] == "dribble"


def test_parallel_rewards_per_agent_and_scripted_missing_agents():
    env = parallel_env("breakthrough", reward="dense", **AT_02)
    obs, infos = env.reset(seed=0)
    assert env.agents == ["player_0", "player_1", "player_2", "player_3"]
    for i, agent in enumerate(env.agents):
        assert obs[agent][S.OBS_ACTIVE + i] == 1.0 and obs[agent][S.OBS_ACTIVE:S.OBS_ACTIVE + 11].sum() == 1
    _, rewards, _, _, infos = env.step({"player_1": S.IDLE})  # others scripted
    # Only the carrier (player_1) collects checkpoints: breakthrough's start pays 3 of them.
    assert rewards["player_1"] == pytest.approx(0.3)
    assert rewards["player_2"] == 0.0 and infos["player_2"]["sparse_reward"] == 0.0
    assert env.sim.left[2].vx != 0.0  # the scripted winger runs


# ----------------------------------------------------------------------------- rewards
def test_checkpoint_values_match_grf_thresholds():
    computed = [0.99 - 0.8 / 9 * k for k in range(10)]
    assert np.allclose(computed, GRF_THRESHOLDS, atol=5e-4)
    for x in (0.0, 0.2, 0.35, 0.5, 0.62, 0.75, 0.9):
        env = make_env("breakthrough", reward="dense", **FROZEN)
        env.reset(seed=0)
        place_carrier(env, x)
        _, reward, *_, info = env.step(S.IDLE)
        d = env.sim.ball_goal_distance()
        assert reward == pytest.approx(0.1 * expected_checkpoints(d)), (x, d)
        assert info["sparse_reward"] == 0.0


def test_checkpoints_paid_once_and_only_new_ones():
    env = make_env("breakthrough", reward="dense", **AT_02)
    env.reset(seed=0)
    _, first, *_ = env.step(S.IDLE)
    assert first == pytest.approx(0.3)  # GRF's quirk: the start position pays at once
    for _ in range(5):
        _, again, *_ = env.step(S.IDLE)
        assert again == 0.0
    place_carrier(env, 0.5)  # d ~ 0.5: thresholds 0.723, 0.634, 0.546 newly passed
    _, more, *_ = env.step(S.IDLE)
    assert more == pytest.approx(0.1 * (expected_checkpoints(env.sim.ball_goal_distance()) - 3))
    place_carrier(env, 0.2)  # moving back pays nothing
    _, back, *_ = env.step(S.IDLE)
    assert back == 0.0


def test_no_checkpoints_without_possession():
    env = make_env("breakthrough", reward="dense", **FROZEN)
    env.reset(seed=0)
    sim = env.sim
    sim.set_ball(0.7 * S.X_SCALE, 0.0)  # a loose ball near goal, nobody near it
    _, reward, terminated, *_ = env.step(S.IDLE)
    assert reward == 0.0 and not terminated


def test_goal_pays_one_plus_remaining_checkpoints():
    env = make_env("breakthrough", reward="dense", **AT_02)
    env.reset(seed=0)
    _, first, *_ = env.step(S.IDLE)
    sim = env.sim
    sim.right[0].y = 10.0  # keeper out of the way
    sim.set_ball(S.HALF_LENGTH - 3.0, 0.0, vx=20.0)
    obs, info, terminated, truncated, total = run_until_done(env)
    assert terminated and not truncated
    assert info["end_reason"] == "goal" and info["is_success"] is True
    assert info["sparse_reward"] == 1.0
    assert info["dense_reward"] == pytest.approx(1.0 + 0.7)  # 10 - 3 collected at the start
    assert first + total["dense"] == pytest.approx(2.0)  # GRF's maximum return
    assert obs[S.OBS_GAME_MODE + S.KICKOFF] == 1.0


def test_sparse_reward_setting_returns_scoring_only():
    env = make_env("breakthrough", reward="sparse", **AT_02)
    env.reset(seed=0)
    _, reward, *_, info = env.step(S.IDLE)
    assert reward == 0.0 and info["dense_reward"] == pytest.approx(0.3)


def test_conceding_pays_minus_one():
    env = make_env("breakthrough", reward="dense", **FROZEN)
    env.reset(seed=0)
    env.step(S.IDLE)
    sim = env.sim
    sim.left[0].y = 10.0  # our keeper out of the way
    sim.set_ball(-S.HALF_LENGTH + 3.0, 0.0, vx=-20.0)
    _, info, terminated, _, _ = run_until_done(env)
    assert terminated and info["end_reason"] == "goal"
    assert info["sparse_reward"] == -1.0 and info["dense_reward"] == -1.0  # no checkpoint penalty
    assert info["is_success"] is False


# ----------------------------------------------------------------------------- end conditions
def test_out_of_play_ends_the_episode():
    env = make_env("breakthrough", reward="dense", **FROZEN)
    env.reset(seed=0)
    env.sim.set_ball(0.0, S.HALF_WIDTH - 1.0, vy=15.0)  # over the touch line
    obs, info, terminated, truncated, _ = run_until_done(env)
    assert terminated and not truncated and info["end_reason"] == "out_of_play"
    assert info["is_success"] is False and info["sparse_reward"] == 0.0
    assert obs[S.OBS_GAME_MODE + S.THROW_IN] == 1.0
    env.reset(seed=0)
    env.sim.set_ball(S.HALF_LENGTH - 2.0, 15.0, vx=15.0)  # wide of the goal: goal kick
    obs, info, terminated, *_ = run_until_done(env)
    assert terminated and info["end_reason"] == "out_of_play" and obs[S.OBS_GAME_MODE + S.GOAL_KICK] == 1.0


def test_carrier_running_out_ends_the_episode():
    env = make_env("breakthrough", reward="dense", **FROZEN)
    env.reset(seed=0)
    place_carrier(env, 0.2, 0.40)
    _, info, terminated, *_ = run_until_done(env, action=S.BOTTOM)
    assert terminated and info["end_reason"] == "out_of_play"


def test_change_of_possession_ends_the_episode():
    env = make_env("3v1", reward="dense", tackle_prob=1.0, keeper_speed=0.0)
    env.reset(seed=0)
    sim = env.sim
    cb = sim.right[1]
    carrier = sim.owner
    cb.x, cb.y = carrier.x + 0.5, carrier.y  # next to the carrier: a sure tackle
    obs, reward, terminated, truncated, info = env.step(S.IDLE)
    assert terminated and not truncated and info["end_reason"] == "possession_change"
    assert sim.owner is cb and obs[S.OBS_BALL_OWNER + 2] == 1.0
    assert info["is_success"] is False and info["sparse_reward"] == 0.0


def test_keeper_catch_is_a_change_of_possession():
    env = make_env("breakthrough", reward="dense", keeper_save_prob=1.0, defender_speed=0.0, tackle_prob=0.0)
    env.reset(seed=0)
    sim = env.sim
    keeper = sim.right[0]
    sim.set_ball(keeper.x - 6.0, keeper.y, vx=5.0)  # a slow ball straight at the keeper
    sim.shot = True
    _, info, terminated, *_ = run_until_done(env)
    assert terminated and info["end_reason"] == "possession_change" and sim.owner is keeper


def test_loose_ball_does_not_reset_possession_memory():
    env = make_env("breakthrough", reward="dense", **FROZEN)
    env.reset(seed=0)
    sim = env.sim
    sim.set_ball(sim.right[2].x - 3.0, sim.right[2].y, vx=10.0)  # loose, rolling to a defender
    _, info, terminated, *_ = run_until_done(env)
    assert terminated and info["end_reason"] == "possession_change"


@pytest.mark.parametrize("max_steps", [400, 37])
def test_time_limit_truncates(max_steps):
    env = make_env("breakthrough", reward="dense", max_steps=max_steps, **FROZEN)
    env.reset(seed=0)
    n = 0
    while True:
        _, _, terminated, truncated, info = env.step(S.IDLE)
        n += 1
        if terminated or truncated:
            break
    assert n == max_steps and truncated and not terminated
    assert info["end_reason"] == "time_limit" and info["is_success"] is False


# ----------------------------------------------------------------------------- observation
def _check_layout(env, obs):
    sim = env.sim
    for team, pos, vel in ((sim.left, S.OBS_LEFT_POS, S.OBS_LEFT_DIR), (sim.right, S.OBS_RIGHT_POS, S.OBS_RIGHT_DIR)):
        for i in range(11):
            if i < len(team):
                p = team[i]
                np.testing.assert_allclose(obs[pos + 2 * i:pos + 2 * i + 2], [p.x / 54.4, p.y / 83.6], atol=1e-6)
                np.testing.assert_allclose(obs[vel + 2 * i:vel + 2 * i + 2],
                                           [p.vx * 0.1 / 54.4, p.vy * 0.1 / 83.6], atol=1e-6)
            else:  # absent players are -1
                assert np.all(obs[pos + 2 * i:pos + 2 * i + 2] == -1.0)
                assert np.all(obs[vel + 2 * i:vel + 2 * i + 2] == -1.0)
    np.testing.assert_allclose(obs[88:91], [sim.bx / 54.4, sim.by / 83.6, sim.bz], atol=1e-6)
    np.testing.assert_allclose(obs[91:94], [sim.bvx * 0.1 / 54.4, sim.bvy * 0.1 / 83.6, sim.bvz * 0.1], atol=1e-6)
    owner = np.zeros(3)
    owner[sim.owner_team + 1] = 1.0
    np.testing.assert_array_equal(obs[94:97], owner)
    active = np.zeros(11)
    active[env.active] = 1.0
    np.testing.assert_array_equal(obs[97:108], active)
    mode = np.zeros(7)
    mode[sim.game_mode] = 1.0
    np.testing.assert_array_equal(obs[108:115], mode)


@pytest.mark.parametrize("task", ["breakthrough", "3v1"])
def test_observation_layout_matches_state(task):
    env = make_env(task, reward="dense", sticky_actions_obs=True)
    obs, _ = env.reset(seed=3)
    _check_layout(env, obs)
    rng = np.random.default_rng(0)
    for _ in range(60):
        obs, *_, terminated, truncated, _ = env.step(int(rng.integers(19)))
        _check_layout(env, obs)
        bits = obs[115:]
        p = env.sim.left[env.active]
        expected = np.zeros(10)
        if p.direction:
            expected[p.direction - 1] = 1.0
        expected[8], expected[9] = float(p.sprint), float(p.dribble)
        np.testing.assert_array_equal(bits, expected)
        if terminated or truncated:
            obs, _ = env.reset()
    if task == "3v1":  # 4 left and 2 right players: the v2 layout pads each block to 11
        assert np.all(obs[8:22] == -1) and np.all(obs[48:66] == -1)


# ----------------------------------------------------------------------------- sticky actions
def test_sticky_direction_sprint_and_dribble():
    env = make_env("breakthrough", reward="dense", **FROZEN)
    env.reset(seed=0)
    p = env.sim.owner
    cfg = env.config
    env.step(S.RIGHT)
    for _ in range(20):  # idle keeps the sticky direction
        env.step(S.IDLE)
    assert p.direction == S.RIGHT
    assert p.vx == pytest.approx(cfg.run_speed * cfg.carrier_speed_factor, rel=1e-3) and abs(p.vy) < 1e-9
    env.step(S.SPRINT)
    for _ in range(20):
        env.step(S.IDLE)
    assert p.sprint and p.vx == pytest.approx(cfg.sprint_speed * cfg.carrier_speed_factor, rel=1e-3)
    env.step(S.DRIBBLE)
    for _ in range(20):
        env.step(S.IDLE)
    assert p.dribble and p.vx == pytest.approx(cfg.dribble_speed, rel=1e-3)
    env.step(S.RELEASE_DRIBBLE)
    env.step(S.RELEASE_SPRINT)
    env.step(S.BOTTOM_RIGHT)  # a new direction replaces the old one
    for _ in range(20):
        env.step(S.IDLE)
    assert not p.dribble and not p.sprint and p.direction == S.BOTTOM_RIGHT
    assert p.vx == pytest.approx(p.vy, rel=1e-3) and p.vy > 0  # "bottom" is +y
    env.step(S.RELEASE_DIRECTION)
    for _ in range(30):
        env.step(S.IDLE)
    assert p.direction == 0 and math.hypot(p.vx, p.vy) < 0.01


def test_short_pass_reaches_teammate_and_control_switches():
    env = make_env("breakthrough", reward="dense", pass_noise=0.0, **FROZEN)
    env.reset(seed=0)
    sim = env.sim
    sim.right = sim.right[:1]  # keeper only: nothing in the way
    sim.n_right = 1
    passer = sim.owner
    env.step(S.TOP_RIGHT)  # toward the top winger (y < 0)
    _, _, terminated, _, info = env.step(S.SHORT_PASS)
    assert sim.owner is None and sim.receiver is sim.left[2] and env.active == 2
    assert sim.left[2].direction == S.TOP_RIGHT  # the controller's sticky state follows it
    for _ in range(30):
        _, _, terminated, _, info = env.step(S.IDLE)
        if sim.owner is not None or terminated:
            break
    assert sim.owner is sim.left[2] and not terminated and passer is not sim.owner


def test_keeper_save_probability_falls_with_speed():
    cfg = make_config()
    probs = [S.keeper_save_probability(cfg, v) for v in (0.0, cfg.keeper_save_full_speed, 15.0, 20.0,
                                                         cfg.keeper_save_zero_speed, 40.0)]
    assert probs[0] == probs[1] == cfg.keeper_save_prob
    assert probs[1] > probs[2] > probs[3] > probs[4] == probs[5] == 0.0


def _shot_angle_spread(distance_m: float, trials: int = 400, **config) -> float:
    """Standard deviation (rad) of a standing shot's direction from ``distance_m`` in front of goal."""
    sim = S.FootballSim(make_config(right_positions=[(1.0, 0.0)], **config))
    angles = []
    for seed in range(trials):
        sim.reset(seed)
        p = sim.left[1]
        p.x, p.y, p.vx, p.vy, p.fx, p.fy = S.HALF_LENGTH - distance_m, 0.0, 0.0, 0.0, 1.0, 0.0
        sim.set_ball(p.x + sim.cfg.ball_offset, 0.0, owner=p)
        sim.step([None, S.SHOT, None, None])
        angles.append(math.atan2(sim.bvy, sim.bvx))
    return float(np.std(angles))


def test_shot_noise_grows_with_distance_beyond_the_clean_distance():
    cfg = dict(shot_noise=0.02, shot_noise_per_m=0.02, shot_clean_distance=12.0)
    assert _shot_angle_spread(10.0, **cfg) == pytest.approx(0.02, rel=0.15)  # inside: shot_noise only
    assert _shot_angle_spread(30.0, **cfg) == pytest.approx(0.02 + 0.02 * 18.0, rel=0.15)
    no_clean = dict(cfg, shot_clean_distance=0.0)  # the config default: the distance term from 0 m
    assert _shot_angle_spread(10.0, **no_clean) == pytest.approx(0.02 + 0.02 * 10.0, rel=0.15)


# ----------------------------------------------------------------------------- determinism, config
def _trajectory(env, seed, steps=400):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [obs]
    rewards = []
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(int(rng.integers(19)))
        out.append(obs)
        rewards.append(reward)
        if terminated or truncated:
            out.append(env.reset()[0])
    return np.array(out), rewards


def test_determinism_under_seed():
    a = _trajectory(make_env("breakthrough", reward="dense"), seed=7)
    b = _trajectory(make_env("breakthrough", reward="dense"), seed=7)
    np.testing.assert_array_equal(a[0], b[0])
    assert a[1] == b[1]
    c = _trajectory(make_env("breakthrough", reward="dense"), seed=8)
    assert a[0].shape != c[0].shape or not np.array_equal(a[0], c[0])


@pytest.mark.parametrize(
    "config, message",
    [
        (dict(task="4v4"), "unknown football task"),
        (dict(sprint_speed=-1.0), "sprint_speed must be positive"),
        (dict(defender_speed=-0.5), "defender_speed must not be negative"),
        (dict(tackle_prob=1.5), "tackle_prob must be a probability"),
        (dict(keeper_save_prob=-0.1), "keeper_save_prob must not be negative"),
        (dict(left_positions=[(-1.0, 0.0)] * 12), "1 to 11 players"),
        (dict(right_positions=[(1.0, 0.0)] * 12), "1 to 11 players"),
        (dict(right_positions=[(1.5, 0.0)]), "outside the pitch"),
        (dict(line_defenders=11), "line_defenders"),
        (dict(attack_x=0.97), "attack_x"),
        (dict(attack_x=float("nan")), "attack_x must be a finite number"),
        (dict(max_steps=0), "max_steps"),
        (dict(kick_power=3.0), "unknown football config field"),
        (dict(keeper_save_full_speed=30.0, keeper_save_zero_speed=20.0), "must exceed"),
    ],
)
def test_bad_config_raises_domain_error(config, message):
    task = config.pop("task", "breakthrough")
    with pytest.raises(DomainError, match=message):
        make_env(task, **config)
    with pytest.raises(DomainError):
        parallel_env(task, **config)


def test_bad_task_and_reward_through_the_domain():
    with pytest.raises(DomainError, match="unknown task"):
        DOMAIN.make("corner")
    with pytest.raises(DomainError, match="reward"):
        DOMAIN.make("breakthrough", reward="shaped")
    with pytest.raises(DomainError, match="tackle_prob"):
        DOMAIN.make("3v1", reward="dense", tackle_prob=2.0)


def test_custom_layout():
    env = make_env("breakthrough", left_positions=[(-1.0, 0.0), (0.5, 0.1)], right_positions=[(1.0, 0.0)] * 11)
    obs, _ = env.reset(seed=0)
    assert env.sim.n_left == 2 and env.sim.n_right == 11 and env.active == 1
    assert np.all(obs[4:22] == -1.0) and obs[44 + 20] == pytest.approx(1.0)


def test_task_defaults_and_presets():
    """The benchmark difficulty lives in the tasks' kwargs; the PPO and HYPO presets in the domain."""
    bt = DOMAIN.make("breakthrough").unwrapped
    assert bt.config.keeper_save_prob == 0.75
    assert bt.sim.layout.left[1] == (bt.config.attack_x, 0.0) == (-0.3, 0.0)
    assert bt.config.shot_noise_per_m == 0.02 and bt.config.shot_clean_distance == 8.0
    assert bt.sim.layout.left[2] == pytest.approx((-0.25, -0.22))
    v31 = DOMAIN.make("3v1").unwrapped
    assert v31.sim.layout.left == ((-1.0, 0.0), (0.6, 0.0), (0.7, 0.2), (0.7, -0.2))  # GRF's layout, untouched
    assert v31.config.keeper_save_prob == 1.0 and v31.config.shot_noise_per_m > make_config().shot_noise_per_m
    # the task defaults stay overridable
    assert DOMAIN.make("breakthrough", keeper_save_prob=0.5).unwrapped.config.keeper_save_prob == 0.5
    from hypo_bench.plan import make_plan

    assert make_plan("football", None, "ppo").ctx.algo_config.ent_coef > 0
    hypo = make_plan("football", None, "hypo")
    assert hypo.train.eval_episodes >= 10
    assert hypo.ctx.algo_config.eta_steps <= hypo.train.total_steps
    assert hypo.ctx.algo_config.kl_steps <= hypo.train.total_steps


def _goal_rate(env, act, episodes: int) -> float:
    goals = 0
    for k in range(episodes):
        obs, _ = env.reset(seed=k)
        while True:
            obs, _, terminated, truncated, info = env.step(act(obs))
            if terminated or truncated:
                break
        goals += info["is_success"]
    return goals / episodes


@pytest.mark.parametrize("task, ceiling, floor", [("breakthrough", 0.03, 0.5), ("3v1", 0.08, 0.3)])
def test_random_policy_rarely_scores_and_the_shipped_expert_does(task, ceiling, floor):
    """A benchmark task: the uniform-random policy scores almost never (measured: 0.6% and 2.4%),
    and scoring is possible: the shipped dense expert scores often (measured: 94% and 54%; 80% and
    52% over these 40 start states)."""
    from hypo_bench.policies import load_policy
    from hypo_bench.registry import DATA_DIR

    rng = np.random.default_rng(0)
    assert _goal_rate(DOMAIN.make(task, reward="sparse").unwrapped, lambda obs: int(rng.integers(19)), 200) <= ceiling
    expert = load_policy(DATA_DIR / "football" / task / "expert.pt")
    rate = _goal_rate(DOMAIN.make(task, reward="sparse"),
                      lambda obs: int(expert.act(np.asarray(obs)[None], deterministic=True)[0][0]), 40)
    assert rate >= floor


# ----------------------------------------------------------------------------- rendering, heuristic
def test_render_and_save_animation(tmp_path):
    env = make_env("3v1", render_mode="rgb_array")
    env.reset(seed=0)
    frames = [env.render()]
    for _ in range(5):
        env.step(S.RIGHT)
        frames.append(env.render())
    from PIL import Image, ImageSequence

    from domains.football import render as R

    h, w = frames[0].shape[:2]
    assert frames[0].dtype == np.uint8 and frames[0].ndim == 3 and frames[0].shape[2] == 3
    assert h >= 100 and w > h  # a pitch is wider than high
    for f in frames:
        assert f.shape == frames[0].shape
        assert len(np.unique(f.reshape(-1, 3), axis=0)) >= 4  # grass, lines, two teams, ball: not one colour
        for colour in (R.LEFT_COLOR, R.RIGHT_COLOR, R.BALL_COLOR):  # both teams and the ball are drawn
            assert (f == np.array(colour, np.uint8)).all(axis=2).sum() > 10, colour
    # the controlled player runs right: every step changes the picture
    assert all(not np.array_equal(a, b) for a, b in zip(frames, frames[1:], strict=False))
    gif = save_episode_animation(frames, str(tmp_path / "episode.gif"))
    assert gif.endswith(".gif")
    with Image.open(gif) as im:
        decoded = [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(im)]
    assert len(decoded) == len(frames) and decoded[0].shape == frames[0].shape
    # what was saved is the episode (GIF palettes may shift a colour slightly), frames still distinct
    assert all(np.mean(np.abs(d.astype(int) - f.astype(int))) < 2.0 for d, f in zip(decoded, frames, strict=True))
    assert not np.array_equal(decoded[0], decoded[-1])
    png = save_episode_animation(frames, str(tmp_path / "strip.png"))
    assert png.endswith(".png")
    strip = np.asarray(Image.open(png).convert("RGB"))
    assert strip.shape == (h, len(frames) * w + (len(frames) - 1) * 4, 3)  # the 6 frames side by side
    np.testing.assert_array_equal(strip[:, :w], frames[0])
    np.testing.assert_array_equal(strip[:, -w:], frames[-1])
    assert make_env("3v1").render() is None
    par = parallel_env("3v1", render_mode="rgb_array")
    par.reset(seed=0)
    assert par.render().shape == frames[0].shape


def test_direction_toward_and_heuristic_runs():
    assert direction_toward(1.0, 0.0) == S.RIGHT and direction_toward(0.0, -1.0) == S.TOP
    assert direction_toward(-1.0, 1.0) == S.BOTTOM_LEFT
    env = make_env("breakthrough", reward="dense")
    env.reset(seed=0)
    done = False
    while not done:
        _, _, terminated, truncated, _ = env.step(run_and_shoot(env, evasive=True))
        done = terminated or truncated


@pytest.mark.parametrize("task", ["breakthrough", "3v1"])
def test_a_restored_sim_state_continues_the_same_episodes(task):
    """A restored state, mid-episode with checkpoints collected, gives the same steps and next
    episodes: what makes a resumed training the uninterrupted one."""
    original, fresh = DOMAIN.make(task, reward="dense"), DOMAIN.make(task, reward="dense")
    original.reset(seed=3)
    fresh.reset(seed=99)
    while original.unwrapped._collected == 0:
        _, _, terminated, truncated, _ = original.step(run_and_shoot(original.unwrapped))
        assert not (terminated or truncated), "the heuristic lost the ball before a checkpoint"
    fresh.unwrapped.active = (original.unwrapped.active + 1) % fresh.unwrapped.sim.n_left  # a state to overwrite
    rng = np.random.default_rng(0)

    def half_heuristic(env):
        # Episodes that collect checkpoints and score, and others that do not.
        return run_and_shoot(env.unwrapped) if rng.random() < 0.5 else int(rng.integers(19))

    ended = check_sim_state_hooks(original, fresh, half_heuristic, steps=2000,
                                  info_keys=("sparse_reward", "dense_reward", "active"))
    assert ended >= 3, "too few episodes ended to test the reset RNG"
