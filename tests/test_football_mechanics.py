"""The football stand-in's calibrated mechanics against hand-computed cases, the dynamics presets, and the v1
dynamics reproducing the stand-in as it was before them, to the bit."""

from __future__ import annotations

import hashlib
import json
import math

import numpy as np
import pytest

from domains.base import DomainError
from domains.football import DOMAIN, config, parallel_env
from domains.football import sim as S
from domains.football.config import FootballConfig, make_config

FROZEN = dict(defender_speed=0.0, keeper_speed=0.0, tackle_prob=0.0)


def sim_of(**knobs) -> S.FootballSim:
    sim = S.FootballSim(make_config(task="3v1", **knobs))
    sim.reset(0)
    return sim


def step_carrier(sim: S.FootballSim, action: int) -> None:
    actions: list[int | None] = [S.IDLE] * sim.n_left
    actions[1] = action
    sim.step(actions)


@pytest.mark.parametrize("delay", [1, 3])
def test_a_pass_pressed_at_step_t_leaves_at_t_plus_the_delay(delay):
    # catches: the kick on the press (no delay), or one step early or late
    sim = sim_of(kick_delay=delay, **FROZEN)
    step_carrier(sim, S.SHORT_PASS)  # step 1: pressed
    for t in range(2, 1 + delay):
        step_carrier(sim, S.IDLE)
        assert sim.owner is sim.left[1], f"the ball left at step {t}, before 1 + {delay}"
    step_carrier(sim, S.IDLE)
    assert sim.owner is None and sim.receiver is not None and sim.steps == 1 + delay


def test_a_held_press_delays_the_kick_up_to_kick_hold():
    # three presses on consecutive steps: kicked kick_delay after the last one; a fourth beyond kick_hold is ignored
    def kicked_at(presses: list[int]) -> int:
        sim = sim_of(kick_delay=2, kick_hold=2, **FROZEN)
        for _ in range(12):
            step_carrier(sim, S.SHORT_PASS if sim.steps + 1 in presses else S.IDLE)
            if sim.owner is None:
                return sim.steps
        raise AssertionError("never kicked")

    assert kicked_at([1]) == 3
    assert kicked_at([1, 2]) == 4
    assert kicked_at([1, 2, 3]) == 5
    assert kicked_at([1, 2, 3, 4]) == 5  # at most kick_hold extra steps
    assert kicked_at([1, 3]) == 3  # not consecutive: not held


def test_a_pending_kick_is_dropped_when_the_kicker_loses_the_ball():
    sim = sim_of(kick_delay=3, **FROZEN)
    step_carrier(sim, S.SHORT_PASS)
    sim.set_ball(sim.bx, sim.by)  # the ball knocked off the kicker's foot
    sim._gain(sim.left[2])  # ... and won by a teammate
    step_carrier(sim, S.IDLE)
    step_carrier(sim, S.IDLE)
    step_carrier(sim, S.IDLE)
    assert sim.kick_player == -1 and sim.owner is sim.left[2]


def _defender_at(sim: S.FootballSim, dx: float) -> S.Player:
    carrier, defender = sim.left[1], sim.right[1]
    defender.x, defender.y, defender.vx, defender.vy = carrier.x + dx, carrier.y, 0.0, 0.0
    return defender


def test_a_tackle_happens_only_inside_its_radius_and_knocks_the_ball_loose():
    # catches: a tackle from outside tackle_radius; the tackler winning the ball when knock speed is set
    knobs = dict(defender_speed=0.0, keeper_speed=0.0, tackle_prob=1.0, tackle_radius=1.5, tackle_knock_speed=3.0,
                 tackle_knock_vz=2.0)
    sim = sim_of(**knobs)
    _defender_at(sim, 1.6)
    step_carrier(sim, S.IDLE)
    assert sim.owner is sim.left[1], "tackled from 1.6 m with a 1.5 m radius"
    sim = sim_of(**knobs)
    _defender_at(sim, 1.4)
    step_carrier(sim, S.IDLE)
    assert sim.owner is None and sim.bvz == 2.0 and sim.left[1].cooldown == S.KICK_COOLDOWN
    assert math.hypot(sim.bvx - sim.left[1].vx, sim.bvy - sim.left[1].vy) == pytest.approx(3.0)
    won = sim_of(**{**knobs, "tackle_knock_speed": 0.0})
    _defender_at(won, 1.4)
    step_carrier(won, S.IDLE)
    assert won.owner is won.right[1]


def test_a_knocked_ball_above_the_control_height_is_nobodys():
    sim = sim_of(**FROZEN, control_height=0.3)
    sim.set_ball(sim.left[2].x, sim.left[2].y, z=0.5)
    sim.left[2].vx = sim.left[2].vy = 0.0
    sim._loose_ball(sim.bx - 0.1, sim.by)
    assert sim.owner is None
    sim.bz = 0.2
    sim._loose_ball(sim.bx - 0.1, sim.by)
    assert sim.owner is sim.left[2]


def test_ownership_during_a_dribble_and_the_ball_radius():
    # the carried ball sits ball_offset ahead, owned throughout; the observation adds ball_radius to its height
    sim = sim_of(**FROZEN, ball_offset=0.7, ball_radius=0.11)
    for _ in range(5):
        step_carrier(sim, S.RIGHT)
        p = sim.left[1]
        assert sim.owner is p and math.hypot(sim.bx - p.x, sim.by - p.y) == pytest.approx(0.7)
        obs = sim.observation_base()
        assert obs[90] == pytest.approx(0.11) and obs[95] == 1.0


def test_a_touch_leaves_the_ball_nobodys_for_touch_steps_rolling_with_the_carrier():
    # catches: a touch that keeps the owner (no flicker), a touch on a straight run, a ball that stops dead
    # instead of rolling on, the toucher taking it back before touch_steps, or never
    sim = sim_of(**FROZEN, ball_offset=0.5)
    for _ in range(6):
        step_carrier(sim, S.RIGHT)  # up to speed, still owned
    carrier = sim.left[1]
    sim.cfg = sim.cfg.replace(touch_prob=1.0, touch_steps=2, touch_push=1.2)
    for _ in range(3):
        step_carrier(sim, S.RIGHT)  # running straight on is not a turn: the ball stays at the foot
        assert sim.owner is carrier
    step_carrier(sim, S.BOTTOM)  # 90 degrees off its velocity: a turn
    assert sim.owner is None and sim.owner_team == -1 and sim.prev_owner_team == 0
    assert sim.bvx == pytest.approx(1.2 * carrier.vx * math.exp(-sim.cfg.ball_friction * S.DT)) and sim.bvx > 0
    sim.cfg = sim.cfg.replace(touch_prob=0.0)
    step_carrier(sim, S.BOTTOM)
    assert sim.owner is None  # still inside touch_steps
    step_carrier(sim, S.BOTTOM)
    assert sim.owner is carrier and not sim.terminated  # back at the foot: not a possession change


def test_the_players_start_at_the_scaled_layout_and_the_ball_ahead_of_the_carrier():
    # catches: the scale applied to one axis or team only, or the ball left at the unscaled carrier
    plain, scaled = sim_of(), sim_of(reset_x_scale=1.011, reset_y_scale=1.0163)
    for a, b in zip(plain.left + plain.right, scaled.left + scaled.right, strict=True):
        assert (b.x, b.y) == pytest.approx((a.x * 1.011, a.y * 1.0163))
    assert scaled.bx - scaled.left[1].x == pytest.approx(plain.bx - plain.left[1].x)


def test_the_ball_is_nobodys_for_the_first_start_loose_steps():
    sim = sim_of(start_loose=2)
    carrier, start = sim.left[1], (sim.left[1].x, sim.left[1].y)
    assert sim.owner is None and sim.observation_base()[94] == 1.0
    step_carrier(sim, S.RIGHT)
    assert sim.owner is None and (carrier.x, carrier.y) == start and carrier.direction == 0  # the action had no effect
    step_carrier(sim, S.RIGHT)
    assert sim.owner is carrier and sim.owner_team == 0
    step_carrier(sim, S.RIGHT)
    assert carrier.x > start[0] and not sim.terminated


def test_the_presser_holds_its_distance_goal_side():
    sim = sim_of(tackle_prob=0.0, keeper_speed=0.0, press_distance=2.0)
    carrier = sim.left[1]
    for _ in range(60):
        step_carrier(sim, S.IDLE)
    d = sim.right[1]
    assert math.hypot(d.x - carrier.x, d.y - carrier.y) == pytest.approx(2.0, abs=0.05)
    assert d.x > carrier.x  # between the carrier and the goal


def test_a_loose_ball_beyond_the_chase_radius_is_not_chased():
    # a ball at rest 20 m behind the defender and 15 m to its side (the attacker it would mark is straight behind):
    # chasing (radius 0: always) takes it sideways toward the ball, a 5 m radius leaves it on its line to mark
    def sideways(radius: float) -> float:
        sim = sim_of(tackle_prob=0.0, keeper_speed=0.0, chase_radius=radius)
        d = sim.right[1]
        y0 = d.y
        sim.set_ball(d.x - 20.0, d.y + 15.0)
        for _ in range(10):
            sim.step([S.IDLE] * sim.n_left)
            sim.bvx = sim.bvy = 0.0
        return d.y - y0

    assert sideways(0.0) > 2.0 and abs(sideways(5.0)) < 1.0
    assert sideways(30.0) == sideways(0.0)  # inside the radius: chased


def test_teammates_formation_width_pulls_toward_the_ball():
    sim = sim_of(**FROZEN, mate_ahead=-5.0, mate_width=0.5)
    mate = sim.left[2]
    sim.set_ball(10.0, 0.0, owner=None)
    for _ in range(80):
        sim.step([S.IDLE, S.IDLE, None, S.IDLE])
        sim.bx, sim.by, sim.bvx, sim.bvy = 10.0, 0.0, 0.0, 0.0
    assert mate.x == pytest.approx(5.0, abs=0.1) and mate.y == pytest.approx(0.5 * mate.home_y, abs=0.1)


def _peak_speed(player: S.Player, sim: S.FootballSim, ball: tuple[float, float], steps: int = 30) -> float:
    """The player's top speed (m/s) over ``steps`` steps with the ball held at rest at ``ball``, nobody's."""
    peak = 0.0
    for _ in range(steps):
        sim.set_ball(*ball)
        sim.step([S.IDLE, S.IDLE] + [None] * (sim.n_left - 2))
        peak = max(peak, math.hypot(player.vx, player.vy))
    return peak


def test_a_defender_sprints_only_once_the_ball_is_past_it():
    # catches: the sprint everywhere (ball in front), never, or on the wrong side (x grows toward the right goal)
    def peak(sprint: float, ahead: float) -> float:
        sim = sim_of(tackle_prob=0.0, keeper_speed=0.0, defender_speed=5.0, defender_sprint_speed=sprint)
        d = sim.right[1]
        return _peak_speed(d, sim, (d.x + ahead, d.y + 15.0))

    assert peak(7.8, ahead=8.0) == pytest.approx(7.8, abs=0.05)  # the ball behind it, toward its goal
    assert peak(0.0, ahead=8.0) == pytest.approx(5.0, abs=0.05)  # off: defender_speed
    assert peak(7.8, ahead=-8.0) == pytest.approx(5.0, abs=0.05)  # the ball in front: defender_speed


def test_teammates_sprint_only_to_a_target_beyond_the_sprint_radius():
    def peak(radius: float) -> float:
        sim = sim_of(**FROZEN, mate_ahead=-20.0, mate_sprint_radius=radius)
        mate = sim.left[2]
        return _peak_speed(mate, sim, (mate.x + 5.0, 0.0))  # its target 15 m behind it

    assert peak(0.0) == pytest.approx(8.0, abs=0.05)  # sprint_speed
    assert peak(100.0) == pytest.approx(5.0, abs=0.05)  # run_speed
    assert 5.05 < peak(10.0) < 8.0  # sprints the first 5 m, then runs


def _hold_ball(sim: S.FootballSim, x: float, steps: int) -> None:
    """Step with the ball held at rest at (x, 0), nobody's; the keeper and the carrier idle, the others scripted."""
    for _ in range(steps):
        sim.set_ball(x, 0.0)
        sim.step([S.IDLE, S.IDLE] + [None] * (sim.n_left - 2))


def test_the_line_steps_up_to_line_depth_from_a_ball_far_away():
    sim = S.FootballSim(make_config(task="breakthrough", tackle_prob=0.0, keeper_speed=0.0, line_depth=15.0,
                                    line_shift=0.0, chase_radius=1.0, mark_radius=0.0))
    sim.reset(0)
    _hold_ball(sim, -20.0, 120)
    assert [q.x for q in sim.right[1:]] == pytest.approx([-5.0] * 4, abs=0.05)
    held = S.FootballSim(make_config(task="breakthrough", tackle_prob=0.0, keeper_speed=0.0, chase_radius=1.0,
                                     mark_radius=0.0, line_shift=0.0))
    held.reset(0)
    _hold_ball(held, -20.0, 120)
    assert [q.x for q in held.right[1:]] == pytest.approx([q.home_x for q in held.right[1:]], abs=0.05)


def test_the_keeper_comes_off_its_line_to_keeper_depth_from_the_ball():
    sim = S.FootballSim(make_config(task="breakthrough", tackle_prob=0.0, defender_speed=0.0, keeper_depth=60.0))
    sim.reset(0)
    _hold_ball(sim, -20.0, 120)
    assert sim.right[0].x == pytest.approx(-20.0 + 60.0, abs=0.05)  # d = 74.4 from goal: 14.4 off the line
    _hold_ball(sim, 30.0, 120)
    assert sim.right[0].x == pytest.approx(S.HALF_LENGTH - 3.0, abs=0.05)  # nearer than keeper_depth: keeper_line


def test_onside_teammates_stay_behind_the_second_last_opponent():
    sim = sim_of(**FROZEN, mates_onside=True, onside_margin=1.0, mate_ahead=20.0, mate_width=1.0)
    line = sim.right[1].x  # 3v1: the keeper is last, the defender second-last
    _hold_ball(sim, 20.0, 100)
    assert sim.left[2].x == pytest.approx(line - 1.0, abs=0.05) and sim.left[3].x == pytest.approx(line - 1.0,
                                                                                                    abs=0.05)


# ------------------------------------------------------------------------------------------- presets
def test_the_calibrated_preset_fills_the_knobs_not_given(tmp_path, monkeypatch):
    path = tmp_path / "calibrated.json"
    path.write_text(json.dumps({"knobs": {"kick_delay": 4, "press_distance": 1.5}}))
    monkeypatch.setattr(config, "CALIBRATED_FILE", path)
    cfg = make_config(task="3v1", dynamics="calibrated")
    assert (cfg.kick_delay, cfg.press_distance) == (4, 1.5)
    assert make_config(task="3v1", dynamics="calibrated", kick_delay=1).kick_delay == 1  # explicit wins
    assert make_config(task="3v1").kick_delay == 0
    back = cfg.replace(dynamics="v1")
    assert (back.kick_delay, back.press_distance) == (0, 0.0)
    assert make_config(task="3v1").replace(dynamics="calibrated").kick_delay == 4
    path.write_text(json.dumps({"knobs": {"warp_drive": 1}}))
    with pytest.raises(DomainError, match="FootballConfig fields"):
        make_config(dynamics="calibrated")
    with pytest.raises(DomainError, match="unknown football dynamics"):
        make_config(dynamics="v9")


def test_the_shipped_calibrated_knobs_are_valid():
    cfg = make_config(dynamics="calibrated")
    assert isinstance(cfg, FootballConfig)


def test_a_calibrated_runs_saved_config_holds_the_knobs_it_ran_with():
    # catches: config.json listing the field defaults (v1's knobs) beside dynamics=calibrated, so that the
    # saved config rebuilds another env than the one that ran
    import dataclasses

    from domains.football import DOMAIN
    from hypo_bench.plan import config_record, make_plan

    record = config_record(make_plan("football", "breakthrough", "ppo", settings={"env.dynamics": "calibrated"}))
    knobs = json.loads(config.CALIBRATED_FILE.read_text())["knobs"]
    task_own = DOMAIN.task("breakthrough").kwargs
    assert record["env"]["dynamics"] == "calibrated" and knobs["kick_delay"] != 0
    for key, value in knobs.items():
        expected = task_own.get(key, value)  # a task's own setting wins over the preset
        assert record["env"][key] == pytest.approx(expected), key
    saved = make_config(**{k: v for k, v in record["env"].items() if k != "dynamics"})  # rebuilt as v1 + knobs
    ran = make_config(**{**task_own, "dynamics": "calibrated"})
    assert dataclasses.replace(saved, dynamics="calibrated") == ran


# The stand-in before the calibrated mechanics (commit bfa07f6), hashed over 30 seeded random episodes of each
# task's Gymnasium view (observations and dense rewards) and 60 steps of its PettingZoo view's state.
V1_HASHES = {"breakthrough": (1856, "c2cce2a5bdaf232c23b8a9f06d68436a6161ac3edda288a7ac608a9fc05b751c"),
             "3v1": (870, "c04eeedd40e050bbe4f6cc0d347f47dcc0fa15b41b66990ba07fcb98f30909b6")}


@pytest.mark.parametrize("task", sorted(V1_HASHES))
def test_v1_dynamics_reproduce_the_stand_in_before_calibration_to_the_bit(task):
    # catches: a new mechanic's neutral value that is not neutral (a reordered RNG draw, a float changed)
    env = DOMAIN.make(task, dynamics="v1")
    digest, rng, steps = hashlib.sha256(), np.random.default_rng(0), 0
    for episode in range(30):
        obs, _ = env.reset(seed=episode)
        digest.update(obs.tobytes())
        while True:
            obs, _, terminated, truncated, info = env.step(int(rng.integers(19)))
            steps += 1
            digest.update(obs.tobytes())
            digest.update(np.float64(info["dense_reward"]).tobytes())
            if terminated or truncated:
                break
    team = parallel_env(task=task, dynamics="v1")
    team.reset(seed=5)
    for _ in range(60):
        if not team.agents:
            team.reset()
        team.step({})
        digest.update(team.state().tobytes())
    assert (steps, digest.hexdigest()) == V1_HASHES[task]


# ---------------------------------------------------------------------------------------- randomization
def test_randomize_draws_each_episodes_knobs_inside_the_spread_and_caps_probabilities():
    # catches: one draw for the whole run (no variety between episodes), a factor outside [1 - r, 1 + r],
    # a probability scaled above 1, a draw that moves a knob not listed
    base = make_config(task="3v1", tackle_prob=0.95, randomize=0.5)
    sim = S.FootballSim(base)
    seen, tackle = [], []
    for seed in range(20):
        sim.reset(seed)
        for name in config.RANDOMIZED:
            value, set_value = getattr(sim.cfg, name), getattr(base, name)
            assert 0.5 * set_value - 1e-9 <= value <= 1.5 * set_value + 1e-9, name
            if name in config.PROBABILITIES:
                assert value <= 1.0, name
        assert sim.cfg.replace(**{k: getattr(base, k) for k in config.RANDOMIZED}) == base
        seen.append(sim.cfg.sprint_speed)
        tackle.append(sim.cfg.tackle_prob)
    assert len(set(seen)) == 20 and min(seen) < 0.8 * base.sprint_speed and max(seen) > 1.2 * base.sprint_speed
    assert 1.0 in tackle and min(tackle) < 0.95  # capped draws and uncapped ones
    sim.reset(3)
    first = sim.cfg
    sim.reset(3)
    assert sim.cfg == first  # the same seed, the same knobs
    edge = S.FootballSim(make_config(task="3v1", mate_ahead=55.0, randomize=0.9))
    for seed in range(20):  # a draw past a knob's valid range is held at its edge, not an error mid-training
        edge.reset(seed)
        assert -60.0 <= edge.cfg.mate_ahead <= 60.0


def test_randomize_zero_leaves_the_config_itself():
    base = make_config(task="3v1", dynamics="calibrated")
    sim = S.FootballSim(base)
    sim.reset(11)
    assert sim.cfg is base and sim.get_state()["knobs"] == {}


def test_a_saved_state_carries_its_episodes_drawn_knobs():
    # catches: the drawn knobs left out of the state (a resumed episode would go on with the set values)
    cfg = make_config(task="3v1", dynamics="calibrated", randomize=0.4)
    sim = S.FootballSim(cfg)
    sim.reset(5)
    for _ in range(4):
        step_carrier(sim, 5)
    state, drawn = sim.get_state(), sim.cfg
    for _ in range(15):
        step_carrier(sim, 5)
    after = (sim.bx, sim.by, [(p.x, p.y) for p in sim.left + sim.right])
    other = S.FootballSim(cfg)
    other.reset(99)
    other.set_state(state)
    assert other.cfg == drawn and other._alpha == sim._alpha
    for _ in range(15):
        step_carrier(other, 5)
    assert (other.bx, other.by, [(p.x, p.y) for p in other.left + other.right]) == after
    with pytest.raises(ValueError, match="randomized knobs"):
        S.FootballSim(make_config(task="3v1", dynamics="calibrated")).set_state(state)


def test_the_keeper_is_active_at_reset_and_the_carrier_after_the_first_step():
    # catches: the reset observation naming the carrier (GRF's names the keeper), the first action driving the
    # carrier instead of the keeper, the controller staying on the keeper after the first step
    from domains.football import make_env

    env = make_env(task="3v1", keeper_active_at_reset=True, **FROZEN)
    obs, info = env.reset(seed=0)
    active = obs[S.OBS_ACTIVE:S.OBS_ACTIVE + 11]
    assert info["active"] == 0 and active[0] == 1.0 and active.sum() == 1.0
    keeper_x = env.unwrapped.sim.left[0].x
    obs, *_ , info = env.step(5)  # right: the keeper moves, not the carrier's controller
    assert env.unwrapped.sim.left[0].x > keeper_x and info["active"] == 1 and obs[S.OBS_ACTIVE + 1] == 1.0
    plain = make_env(task="3v1", **FROZEN)
    assert plain.reset(seed=0)[1]["active"] == 1
