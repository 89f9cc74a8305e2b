"""A small 2D football simulator in Google Research Football's terms (plain Python floats).

Internally everything is in metres and m/s (x toward the opponent goal, y "down", as GRF's);
observations convert to GRF's normalized units (54.4 m per x unit, 83.6 m per y unit). One step
is 0.1 s. Players are points with a top speed, a first-order velocity response and a facing; the
ball rolls with exponential friction, flies under gravity when lofted, and sits just ahead of its
carrier. The left team is controlled (by GRF's 19 sticky actions, or by the scripted teammate
policy when a player's action is ``None``); the right team is scripted (keeper and defenders).

A handful of players makes plain Python faster than numpy here (see benchmarks/football_speed.py).
"""

from __future__ import annotations

import dataclasses
import math
import random
from collections.abc import Sequence

from domains.football.config import RANDOMIZED, FootballConfig

DT = 0.1
"""Seconds per env step (GRF: 10 engine steps of 10 ms)."""
X_SCALE = 54.4
"""Metres per GRF x unit."""
Y_SCALE = 83.6
"""Metres per GRF y unit."""
HALF_LENGTH = 1.0 * X_SCALE
HALF_WIDTH = 0.42 * Y_SCALE
GOAL_HALF_WIDTH = 0.044 * Y_SCALE
GOAL_HEIGHT = 2.44
GRAVITY = 9.81
AIR_DRAG = 0.1
"""Exponential decay rate (1/s) of a lofted ball's horizontal speed."""
KICKS = frozenset({9, 10, 11, 12})
"""The long, high and short pass and the shot: only the carrier kicks."""
PLAYER_MARGIN = 2.0
"""Players may stand this far (m) outside the lines."""
KICK_COOLDOWN = 3
"""Steps after a kick during which the kicker cannot regain the ball."""
TOUCH_MIN_SPEED = 1.0
"""m/s: a slower carrier turns with the ball at its foot (``touch_prob``)."""
TOUCH_COS = math.cos(math.radians(45.0))
"""A commanded direction more than 45 degrees off the carrier's velocity is a turn (``touch_prob``)."""
SLIDE_STEPS = 8
"""Steps a sliding player stays down."""
RECEIVE_RADIUS_BONUS = 0.5
"""Extra control radius (m) of a pass's intended receiver."""
MAX_CONTROL_SPEED = 30.0
"""A loose ball faster than this (m/s) cannot be controlled by a field player."""

_LIM_X = HALF_LENGTH + PLAYER_MARGIN
_LIM_Y = HALF_WIDTH + PLAYER_MARGIN

# GRF action_set_v1 ("default"), in GRF's order.
ACTION_NAMES = (
    "idle", "left", "top_left", "top", "top_right", "right", "bottom_right", "bottom", "bottom_left",
    "long_pass", "high_pass", "short_pass", "shot", "sprint", "release_direction", "release_sprint",
    "sliding", "dribble", "release_dribble",
)
(IDLE, LEFT, TOP_LEFT, TOP, TOP_RIGHT, RIGHT, BOTTOM_RIGHT, BOTTOM, BOTTOM_LEFT, LONG_PASS, HIGH_PASS,
 SHORT_PASS, SHOT, SPRINT, RELEASE_DIRECTION, RELEASE_SPRINT, SLIDING, DRIBBLE, RELEASE_DRIBBLE) = range(19)
N_ACTIONS = len(ACTION_NAMES)
_S = math.sqrt(0.5)
DIRECTIONS = ((0.0, 0.0), (-1.0, 0.0), (-_S, -_S), (0.0, -1.0), (_S, -_S), (1.0, 0.0), (_S, _S), (0.0, 1.0),
              (-_S, _S))
"""Unit vectors of the 8 sticky directions (index = action id; "top" is -y), index 0 none."""

GAME_MODES = ("normal", "kickoff", "goal_kick", "free_kick", "corner", "throw_in", "penalty")
NORMAL, KICKOFF, GOAL_KICK, FREE_KICK, CORNER, THROW_IN, PENALTY = range(7)

OBS_SIZE = 115
STICKY_SIZE = 10
# simple115v2 layout offsets
OBS_LEFT_POS, OBS_LEFT_DIR, OBS_RIGHT_POS, OBS_RIGHT_DIR = 0, 22, 44, 66
OBS_BALL_POS, OBS_BALL_DIR, OBS_BALL_OWNER, OBS_ACTIVE, OBS_GAME_MODE = 88, 91, 94, 97, 108


def keeper_save_probability(cfg: FootballConfig, speed: float) -> float:
    """Chance that the keeper, within reach of the ball's path, saves a ball moving at ``speed`` m/s."""
    if speed <= cfg.keeper_save_full_speed:
        return cfg.keeper_save_prob
    frac = (cfg.keeper_save_zero_speed - speed) / (cfg.keeper_save_zero_speed - cfg.keeper_save_full_speed)
    return cfg.keeper_save_prob * max(0.0, frac)


class Player:
    """A point player: position (m), velocity (m/s), facing, sticky action state."""

    __slots__ = ("team", "index", "x", "y", "vx", "vy", "fx", "fy", "direction", "sprint", "dribble",
                 "down", "cooldown", "home_x", "home_y")

    def __init__(self, team: int, index: int, x: float, y: float) -> None:
        self.team = team
        self.index = index
        self.x = x
        self.y = y
        self.vx = 0.0
        self.vy = 0.0
        self.fx = 1.0 if team == 0 else -1.0
        self.fy = 0.0
        self.direction = 0
        self.sprint = False
        self.dribble = False
        self.down = 0
        self.cooldown = 0
        self.home_x = x
        self.home_y = y


class FootballSim:
    """The simulator state and one 0.1 s step. Index 0 of each team is its keeper."""

    def __init__(self, config: FootballConfig) -> None:
        self.base_cfg = config
        self.layout = config.layout()
        self.n_left = len(self.layout.left)
        self.n_right = len(self.layout.right)
        self.rng = random.Random(0)
        self._air_decay = math.exp(-AIR_DRAG * DT)
        self.left: list[Player] = []
        self.right: list[Player] = []
        self.reset(0)

    # ------------------------------------------------------------------ state
    def reset(self, seed: int) -> None:
        """Put every player at the scenario's start; the carrier has the ball."""
        self.rng.seed(seed)
        self._use(self.base_cfg.drawn(self.rng))  # randomize: the RNG's first draws after the seed
        sx, sy = X_SCALE * self.cfg.reset_x_scale, Y_SCALE * self.cfg.reset_y_scale
        self.left = [Player(0, i, x * sx, y * sy) for i, (x, y) in enumerate(self.layout.left)]
        self.right = [Player(1, i, x * sx, y * sy) for i, (x, y) in enumerate(self.layout.right)]
        carrier = self.left[self.layout.carrier]
        self.owner: Player | None = carrier
        self.owner_team = 0
        self.prev_owner_team = 0
        self.last_touch_team = 0
        self.bx = carrier.x + self.cfg.ball_offset
        self.by = carrier.y
        self.bz = 0.0
        self.bvx = self.bvy = self.bvz = 0.0
        self.receiver: Player | None = None
        self.shot = False
        self.keeper_cooldown = 0
        self.steps = 0
        self.game_mode = NORMAL
        self.scored = 0
        self.terminated = False
        self.truncated = False
        self.end_reason = ""
        if self.cfg.start_loose:
            self.owner = None
            self.owner_team = -1
        self.uncontrolled = [False] * self.n_left
        """Per left player: True where the last step moved it without regard to its action (the left team's
        wait after the reset, down after a slide, running onto a pass in flight as GRF's automatic receive)."""
        self.kick_player = -1  # a pressed kick waiting for kick_delay: who, which, first and last press, kicks at
        self.kick_action = self.kick_start = self.kick_pressed = self.kick_at = 0

    def _use(self, cfg: FootballConfig) -> None:
        """Play with ``cfg`` (this episode's knobs) and the constants derived from it."""
        self.cfg = cfg
        self._alpha = 1.0 - math.exp(-DT / cfg.accel_time)
        self._decay = math.exp(-cfg.ball_friction * DT)

    # Everything a step or reset changes, as plain data (the harness's exact resume saves it in a
    # checkpoint); the rest (config, layout, derived constants) comes from the config alone.
    _BALL_AND_MATCH = ("owner_team", "prev_owner_team", "last_touch_team", "bx", "by", "bz", "bvx", "bvy", "bvz",
                       "shot", "keeper_cooldown", "steps", "game_mode", "scored", "terminated", "truncated",
                       "end_reason", "kick_player", "kick_action", "kick_start", "kick_pressed", "kick_at")
    _FROM_CONFIG = frozenset({"base_cfg", "cfg", "layout", "n_left", "n_right", "_alpha", "_decay", "_air_decay"})
    _STEP_OUTPUTS = frozenset({"uncontrolled"})  # what the last step reports; the next step recomputes it

    def get_state(self) -> dict:
        """The match as plain data: players' slots, the ball and match fields, owner and receiver as
        ``[team, index]``, the RNG's state as lists."""
        known = self._FROM_CONFIG | self._STEP_OUTPUTS | {"left", "right", "owner", "receiver", "rng",
                                                          *self._BALL_AND_MATCH}
        unknown = sorted(set(vars(self)) - known)
        if unknown:  # a new field would be silently lost on resume
            raise RuntimeError(f"FootballSim.get_state does not save {', '.join(unknown)}")
        version, internal, gauss = self.rng.getstate()
        return {
            "players": [[[getattr(p, k) for k in Player.__slots__] for p in team] for team in (self.left, self.right)],
            "owner": None if self.owner is None else [self.owner.team, self.owner.index],
            "receiver": None if self.receiver is None else [self.receiver.team, self.receiver.index],
            "fields": {k: getattr(self, k) for k in self._BALL_AND_MATCH},
            "rng": [version, list(internal), gauss],
            "knobs": {k: getattr(self.cfg, k) for k in RANDOMIZED} if self.base_cfg.randomize else {},
        }

    def set_state(self, state: dict) -> None:
        """Put back what :meth:`get_state` returned (from a sim of the same config)."""
        missing = [k for k in self._BALL_AND_MATCH if k not in state["fields"]]
        if missing:
            raise ValueError(f"a state without {', '.join(missing)} (saved by another version of the simulator)")
        teams = []
        for side, (values, size) in enumerate(zip(state["players"], (self.n_left, self.n_right), strict=True)):
            if len(values) != size:
                raise ValueError(f"a state with {len(values)} players on team {side} does not fit {size}")
            players = []
            for slots in values:
                p = Player.__new__(Player)
                for k, v in zip(Player.__slots__, slots, strict=True):
                    setattr(p, k, v)
                players.append(p)
            teams.append(players)
        self.left, self.right = teams
        self.owner = None if state["owner"] is None else teams[state["owner"][0]][state["owner"][1]]
        self.receiver = None if state["receiver"] is None else teams[state["receiver"][0]][state["receiver"][1]]
        for k in self._BALL_AND_MATCH:
            setattr(self, k, state["fields"][k])
        version, internal, gauss = state["rng"]
        self.rng.setstate((version, tuple(internal), gauss))
        knobs = state.get("knobs", {})
        if bool(knobs) != bool(self.base_cfg.randomize) or set(knobs) - set(RANDOMIZED):
            raise ValueError("a state whose randomized knobs do not fit this config's randomize setting")
        self._use(dataclasses.replace(self.base_cfg, **knobs) if knobs else self.base_cfg)

    def set_ball(self, x: float, y: float, z: float = 0.0, vx: float = 0.0, vy: float = 0.0,
                 vz: float = 0.0, owner: Player | None = None) -> None:
        """Place the ball (metres, m/s); a loose ball unless ``owner`` is given. For tests and tools."""
        self.bx, self.by, self.bz, self.bvx, self.bvy, self.bvz = x, y, z, vx, vy, vz
        self.owner = owner
        self.owner_team = -1 if owner is None else owner.team
        self.receiver = None
        self.shot = False

    # ------------------------------------------------------------------ step
    def step(self, actions: Sequence[int | None]) -> None:
        """Advance 0.1 s. ``actions[i]`` drives left player i (``None``: the scripted teammate policy)."""
        self.steps += 1
        self.scored = 0
        self.end_reason = ""
        for team in (self.left, self.right):
            for p in team:
                if p.down:
                    p.down -= 1
                if p.cooldown:
                    p.cooldown -= 1
        if self.keeper_cooldown:
            self.keeper_cooldown -= 1

        if self.steps <= self.cfg.start_loose:
            self._start_step()
        else:
            self._play(actions)
        if not self.terminated and self.steps >= self.cfg.max_steps:
            self.truncated = True
            self.end_reason = "time_limit"

    def _play(self, actions: Sequence[int | None]) -> None:
        """The step's play: actions, movement, the ball, and the academy's ends (goal, out, possession)."""
        self.uncontrolled = [p.down > 0 for p in self.left]  # down from an earlier slide (this step's starts one)
        for i, p in enumerate(self.left):
            a = actions[i]
            if a is not None and a != IDLE:
                self._apply_action(p, a)
        if self.kick_player >= 0:
            self._pending_kick()

        owner = self.owner  # touches are the controller's: a scripted carrier stands for GRF's own AI
        turning = (owner is not None and owner.team == 0 and actions[owner.index] is not None
                   and self.cfg.touch_prob and self._turning(owner))
        self._move_left(actions)
        self._move_right()
        x0, y0 = self.bx, self.by
        if turning and self.rng.random() < self.cfg.touch_prob:
            self._touch(owner)
            self._ball_flight(x0, y0)
        elif self.owner is not None:
            self._carry()
            self._tackles()
        else:
            self._ball_flight(x0, y0)
        if not self._check_out(x0, y0):
            if self.owner_team != -1:
                if self.prev_owner_team != -1 and self.owner_team != self.prev_owner_team:
                    self.terminated = True
                    self.end_reason = "possession_change"
                self.prev_owner_team = self.owner_team

    def _start_step(self) -> None:
        """One of the first ``start_loose`` steps: the right team moves, the left team waits, then the carrier
        has the ball."""
        self.uncontrolled = [True] * self.n_left
        self._move_right()
        if self.steps == self.cfg.start_loose:
            self._gain(self.left[self.layout.carrier])

    def _apply_action(self, p: Player, a: int) -> None:
        if a <= BOTTOM_LEFT:
            p.direction = a
        elif a == SPRINT:
            p.sprint = True
        elif a == RELEASE_DIRECTION:
            p.direction = 0
        elif a == RELEASE_SPRINT:
            p.sprint = False
        elif a == DRIBBLE:
            p.dribble = True
        elif a == RELEASE_DRIBBLE:
            p.dribble = False
        elif a == SLIDING:
            if self.owner is not p and not p.down:
                p.down = SLIDE_STEPS
                p.vx = p.fx * 7.0
                p.vy = p.fy * 7.0
        elif self.owner is p and not p.down:  # passes and shot: only the carrier kicks
            if not self.cfg.kick_delay:
                self._kick(p, a)
            elif self.kick_player < 0:
                self.kick_player, self.kick_action = p.index, a
                self.kick_pressed = self.kick_start = self.steps
                self.kick_at = self.steps + self.cfg.kick_delay
            elif (self.kick_player == p.index and a == self.kick_action and self.kick_pressed == self.steps - 1
                  and self.kick_at - self.kick_start < self.cfg.kick_delay + self.cfg.kick_hold):
                # pressed again on the next step: held, so the kick comes one step later
                self.kick_pressed = self.steps
                self.kick_at += 1

    def _pending_kick(self) -> None:
        """Kick a pressed kick when its delay is over, or drop it once its kicker has lost the ball."""
        p = self.left[self.kick_player]
        if self.owner is not p or p.down:
            self.kick_player = -1
        elif self.steps >= self.kick_at:
            self.kick_player = -1
            self._kick(p, self.kick_action)

    # ------------------------------------------------------------------ kicks
    def _kick(self, p: Player, a: int) -> None:
        cfg, rng = self.cfg, self.rng
        if p.direction:
            dx, dy = DIRECTIONS[p.direction]
        else:
            dx, dy = p.fx, p.fy
        self._release(p, p)
        bx, by = self.bx, self.by
        if a == SHOT:
            keeper = self.right[0] if self.right else None
            side = -1.0 if keeper is not None and keeper.y >= 0.0 else 1.0  # the post away from the keeper
            tx, ty = HALF_LENGTH, side * 0.6 * GOAL_HALF_WIDTH
            dist = math.hypot(tx - bx, ty - by)
            sigma = cfg.shot_noise + cfg.shot_noise_per_m * max(0.0, dist - cfg.shot_clean_distance)
            if p.sprint and not p.dribble:
                sigma *= cfg.sprint_shot_noise_factor
            angle = math.atan2(ty - by, tx - bx) + rng.gauss(0.0, sigma)
            speed = cfg.shot_speed * (1.0 + rng.gauss(0.0, 0.05))
            self.bvx = speed * math.cos(angle)
            self.bvy = speed * math.sin(angle)
            self.bvz = rng.uniform(0.0, 3.0)
            self.shot = True
            return
        receiver = self._pick_receiver(p, dx, dy, a)
        if receiver is None:  # nobody to pass to: kick along the direction
            tx, ty = bx + dx * 20.0, by + dy * 20.0
            rvx = rvy = 0.0
        else:
            tx, ty, rvx, rvy = receiver.x, receiver.y, receiver.vx, receiver.vy
        noise = cfg.pass_noise * (1.0 if a == SHORT_PASS else 1.5 if a == LONG_PASS else 2.0)
        decay_rate = cfg.ball_friction
        arrive = 6.0
        vz = 0.0
        speed = 10.0
        t_est = 1.0
        # Lead the receiver by the ball's travel time. Ground: v0 = v_arrive + friction * d;
        # high: a lob whose flight time grows with d.
        for _ in range(2):
            lx, ly = tx + rvx * t_est, ty + rvy * t_est
            d = math.hypot(lx - bx, ly - by)
            if a == HIGH_PASS:
                t_est = min(max(0.5 + d / 20.0, 1.0), 2.5)
                speed = 0.85 * d / t_est
                vz = 0.5 * GRAVITY * t_est
            else:
                speed = arrive + decay_rate * d
                if a == LONG_PASS:
                    speed = min(max(speed * 1.15, 8.0), 26.0)
                    vz = 3.0
                else:
                    speed = min(max(speed, 6.0), 22.0)
                t_est = d / max(0.5 * (speed + arrive), 1.0)
        angle = math.atan2(ly - by, lx - bx) + rng.gauss(0.0, noise)
        speed *= 1.0 + rng.gauss(0.0, 0.05)
        self.bvx = speed * math.cos(angle)
        self.bvy = speed * math.sin(angle)
        self.bvz = vz
        self.receiver = receiver

    def _pick_receiver(self, p: Player, dx: float, dy: float, a: int) -> Player | None:
        weight = 1.0 / 40.0 if a == SHORT_PASS else 1.0 / 200.0 if a == LONG_PASS else 1.0 / 400.0
        best, best_score = None, -1e9
        for q in self.left:
            if q is p or q.down or (q.index == 0 and self.n_left > 2):  # outfield teammates only
                continue
            vx, vy = q.x - p.x, q.y - p.y
            d = math.hypot(vx, vy)
            if d < 1e-6:
                continue
            score = (vx * dx + vy * dy) / d - weight * d
            if score > best_score:
                best, best_score = q, score
        return best

    # ------------------------------------------------------------------ movement
    def _integrate(self, p: Player, tvx: float, tvy: float) -> None:
        a = self._alpha
        vx = p.vx + (tvx - p.vx) * a
        vy = p.vy + (tvy - p.vy) * a
        p.vx = vx
        p.vy = vy
        x = p.x + vx * DT
        y = p.y + vy * DT
        p.x = _LIM_X if x > _LIM_X else -_LIM_X if x < -_LIM_X else x
        p.y = _LIM_Y if y > _LIM_Y else -_LIM_Y if y < -_LIM_Y else y
        sp2 = vx * vx + vy * vy
        if sp2 > 0.01:
            sp = math.sqrt(sp2)
            p.fx = vx / sp
            p.fy = vy / sp

    def _seek(self, p: Player, tx: float, ty: float, speed: float) -> None:
        """Move toward a point at up to ``speed``, slowing down on arrival."""
        dx = tx - p.x
        dy = ty - p.y
        d2 = dx * dx + dy * dy
        if d2 < 1e-12:
            self._integrate(p, 0.0, 0.0)
            return
        d = math.sqrt(d2)
        s = d * 3.3333333333333335  # arrive within about 0.3 s
        k = (speed if s > speed else s) / d
        self._integrate(p, dx * k, dy * k)

    def _move_left(self, actions: Sequence[int | None]) -> None:
        cfg = self.cfg
        owner = self.owner
        for i, p in enumerate(self.left):
            if p.down:
                self._integrate(p, 0.0, 0.0)
                continue
            if p is self.receiver and owner is None:  # meets the ball by itself, as GRF's automatic receive
                self.uncontrolled[i] = True
            elif actions[i] is not None:
                if p.direction:
                    dx, dy = DIRECTIONS[p.direction]
                    if p is owner:
                        if p.dribble:
                            s = cfg.dribble_speed
                        else:
                            s = (cfg.sprint_speed if p.sprint else cfg.run_speed) * cfg.carrier_speed_factor
                    else:
                        s = cfg.sprint_speed if p.sprint else cfg.run_speed
                    self._integrate(p, dx * s, dy * s)
                else:
                    self._integrate(p, 0.0, 0.0)
                continue
            self._scripted_teammate(p)

    def _scripted_teammate(self, p: Player) -> None:
        """The teammate policy: keeper stays home; others run into space ahead of the ball or meet a pass."""
        cfg = self.cfg
        if p.index == 0:
            self._seek(p, -HALF_LENGTH + 1.0, 0.0, cfg.run_speed)
            return
        if p is self.owner:  # a scripted carrier runs at goal
            self._seek(p, HALF_LENGTH, 0.0, cfg.run_speed * cfg.carrier_speed_factor)
            return
        if p is self.receiver:  # meet the ball
            self._seek(p, self.bx + self.bvx * 0.3, self.by + self.bvy * 0.3, cfg.sprint_speed)
            return
        tx = min(self.bx + cfg.mate_ahead, HALF_LENGTH - 12.0)
        if cfg.mates_onside and self.n_right >= 2:
            line = sorted(q.x for q in self.right)[-2]  # GRF's offside line: the second-last opponent
            tx = min(tx, max(line - cfg.onside_margin, self.bx))
        w = cfg.mate_width
        ty = p.home_y if w == 1.0 else p.home_y * w + self.by * (1.0 - w)
        # keep away from the nearest opponent around the target
        best_d2, oy = 1e18, 0.0
        for q in self.right:
            d2 = (q.x - tx) ** 2 + (q.y - ty) ** 2
            if d2 < best_d2:
                best_d2, oy = d2, q.y
        if best_d2 < 36.0:
            d = math.sqrt(best_d2)
            ty += (6.0 - d) * (1.0 if ty >= oy else -1.0)
        far = (tx - p.x) ** 2 + (ty - p.y) ** 2 > cfg.mate_sprint_radius * cfg.mate_sprint_radius
        self._seek(p, tx, ty, cfg.sprint_speed if far else cfg.run_speed)

    def _move_right(self) -> None:
        cfg = self.cfg
        bx, by = self.bx, self.by
        owner = self.owner
        if not self.right:
            return
        keeper = self.right[0]
        # keeper
        if self.shot and self.bvx > 1.0 and owner is None:
            t = (keeper.x - bx) / self.bvx
            ty = by + self.bvy * t if t > 0 else by
            lim = GOAL_HALF_WIDTH + 1.0
            ty = lim if ty > lim else -lim if ty < -lim else ty
            self._seek(keeper, HALF_LENGTH - cfg.keeper_line, ty, cfg.keeper_speed * 1.2)
        else:
            gx = HALF_LENGTH
            dx, dy = bx - gx, by
            d = math.sqrt(dx * dx + dy * dy)
            if owner is not None and owner.team == 0 and d < cfg.keeper_rush_radius:
                self._seek(keeper, owner.x, owner.y, cfg.keeper_speed)
            elif d > 1e-6:
                k = min(cfg.keeper_line, d)
                if cfg.keeper_depth and d - cfg.keeper_depth > k:
                    k = d - cfg.keeper_depth  # off the line, keeper_depth from the ball
                self._seek(keeper, gx + dx / d * k, dy / d * k, cfg.keeper_speed)
            else:
                self._seek(keeper, gx - cfg.keeper_line, 0.0, cfg.keeper_speed)
        if self.n_right < 2:
            return
        # the nearest outfield defender presses
        presser = None
        best = 1e18
        for q in self.right[1:]:
            d2 = (q.x - bx) ** 2 + (q.y - by) ** 2
            if d2 < best:
                best, presser = d2, q
        if owner is None and cfg.chase_radius and best > cfg.chase_radius * cfg.chase_radius:
            presser = None  # a loose ball out of reach: everyone holds the line
        marked: list[Player] = []
        for q in self.right[1:]:
            if q.down:
                self._integrate(q, 0.0, 0.0)
                continue
            speed = cfg.defender_sprint_speed if cfg.defender_sprint_speed and bx > q.x else cfg.defender_speed
            if q is presser:
                if owner is not None and owner.team == 0 and cfg.press_distance:
                    gx, gy = HALF_LENGTH - owner.x, -owner.y  # hold goal-side of the carrier
                    g = math.sqrt(gx * gx + gy * gy) or 1.0
                    k = cfg.press_distance / g
                    self._seek(q, owner.x + owner.vx * 0.3 + gx * k, owner.y + owner.vy * 0.3 + gy * k, speed)
                elif owner is not None:
                    self._seek(q, owner.x + owner.vx * 0.3, owner.y + owner.vy * 0.3, speed)
                else:
                    self._seek(q, bx + self.bvx * 0.3, by + self.bvy * 0.3, speed)
                continue
            sx = q.home_x
            if bx + cfg.line_gap > sx:
                sx = min(bx + cfg.line_gap, HALF_LENGTH - 9.0)
            elif cfg.line_depth and bx + cfg.line_depth < sx:
                sx = bx + cfg.line_depth  # step up toward a ball far away
            sy = q.home_y + cfg.line_shift * (by - q.home_y)
            target = None
            best = cfg.mark_radius * cfg.mark_radius
            for p in self.left:
                if p.index == 0 or p is owner or p in marked:
                    continue
                d2 = (p.x - sx) ** 2 + (p.y - sy) ** 2
                if d2 < best:
                    best, target = d2, p
            if target is not None:
                marked.append(target)
                gx, gy = HALF_LENGTH - target.x, -target.y
                g = math.sqrt(gx * gx + gy * gy) or 1.0
                self._seek(q, target.x + gx / g * 2.0, target.y + gy / g * 2.0, speed)
            else:
                self._seek(q, sx, sy, speed)

    # ------------------------------------------------------------------ ball
    def _carry(self) -> None:
        p = self.owner
        assert p is not None
        offset = self.cfg.ball_offset
        self.bx = p.x + p.fx * offset
        self.by = p.y + p.fy * offset
        self.bz = 0.0
        self.bvx, self.bvy, self.bvz = p.vx, p.vy, 0.0

    def _tackles(self) -> None:
        p = self.owner
        assert p is not None
        cfg = self.cfg
        prob = cfg.tackle_prob * (cfg.dribble_tackle_factor if p.dribble else 1.0)
        r2 = cfg.tackle_radius * cfg.tackle_radius
        opponents = self.right if p.team == 0 else self.left
        for q in opponents:
            if q.down:
                continue
            if (q.x - p.x) ** 2 + (q.y - p.y) ** 2 <= r2 and self.rng.random() < prob:
                if cfg.tackle_knock_speed:
                    self._knock_loose(p, q)
                else:
                    self._gain(q)
                return

    def _knock_loose(self, carrier: Player, tackler: Player) -> None:
        """A tackle that knocks the ball off the carrier's foot: loose, in a random direction, bouncing up."""
        angle = self.rng.uniform(-math.pi, math.pi)
        speed = self.cfg.tackle_knock_speed
        self._release(carrier, tackler)
        self.bvx = carrier.vx + speed * math.cos(angle)
        self.bvy = carrier.vy + speed * math.sin(angle)
        self.bvz = self.cfg.tackle_knock_vz

    def _release(self, carrier: Player, toucher: Player) -> None:
        """The ball leaves ``carrier``'s foot (kicked, or knocked off by ``toucher``): nobody's, and not the
        carrier's again for KICK_COOLDOWN steps."""
        self.owner = None
        self.owner_team = -1
        self.last_touch_team = toucher.team
        carrier.cooldown = KICK_COOLDOWN
        self.receiver = None
        self.shot = False

    @staticmethod
    def _turning(p: Player) -> bool:
        """Whether ``p`` moves (TOUCH_MIN_SPEED or faster) and is told to go more than 45 degrees off its
        velocity (or to stop)."""
        speed = math.hypot(p.vx, p.vy)
        if speed < TOUCH_MIN_SPEED:
            return False
        dx, dy = DIRECTIONS[p.direction]
        return (dx * p.vx + dy * p.vy) < TOUCH_COS * speed * math.hypot(dx, dy) or not p.direction

    def _touch(self, carrier: Player) -> None:
        """A dribbling touch: the ball leaves the foot, rolling on with the carrier."""
        self._carry()
        self._release(carrier, carrier)
        carrier.cooldown = self.cfg.touch_steps
        push = self.cfg.touch_push
        self.bvx, self.bvy = carrier.vx * push, carrier.vy * push

    def _gain(self, p: Player) -> None:
        self.owner = p
        self.owner_team = p.team
        self.last_touch_team = p.team
        self.receiver = None
        self.shot = False
        self._carry()

    def _ball_flight(self, x0: float, y0: float) -> None:
        self.bx += self.bvx * DT
        self.by += self.bvy * DT
        if self.bz > 0.0 or self.bvz > 0.0:
            self.bz += self.bvz * DT - 0.5 * GRAVITY * DT * DT
            self.bvz -= GRAVITY * DT
            if self.bz <= 0.0:  # bounce, losing half the vertical speed; small bounces die out
                self.bz = 0.0
                self.bvz = -0.5 * self.bvz if self.bvz < -3.0 else 0.0
        # rolling friction near the ground, light air drag above
        decay = self._decay if self.bz < 0.5 else self._air_decay
        self.bvx *= decay
        self.bvy *= decay
        if self.bvx * self.bvx + self.bvy * self.bvy < 0.01:
            self.bvx = self.bvy = 0.0
        self._loose_ball(x0, y0)

    def _loose_ball(self, x0: float, y0: float) -> None:
        """Who (if anyone) reaches the ball along its path this step, in path order."""
        cfg = self.cfg
        sx, sy = self.bx - x0, self.by - y0
        seg2 = sx * sx + sy * sy
        speed = math.sqrt(self.bvx * self.bvx + self.bvy * self.bvy)
        z = self.bz
        hits: list[tuple[float, Player]] = []
        for team in (self.left, self.right):
            for p in team:
                if p.down or p.cooldown:
                    continue
                keeper = p.index == 0 and p.team == 1
                if keeper:
                    if self.keeper_cooldown or z > GOAL_HEIGHT + 0.2:
                        continue
                    radius = cfg.keeper_reach
                else:
                    if z > cfg.control_height or speed > MAX_CONTROL_SPEED:
                        continue
                    radius = cfg.control_radius + (RECEIVE_RADIUS_BONUS if p is self.receiver else 0.0)
                px, py = p.x - x0, p.y - y0
                t = (px * sx + py * sy) / seg2 if seg2 > 1e-12 else 0.0
                t = 0.0 if t < 0.0 else 1.0 if t > 1.0 else t
                ex, ey = px - t * sx, py - t * sy
                if ex * ex + ey * ey <= radius * radius:
                    hits.append((t, p))
        if not hits:
            return
        hits.sort(key=lambda h: h[0])
        for _, p in hits:
            if p.team == 1 and p.index == 0:
                if self.rng.random() < keeper_save_probability(cfg, speed):
                    self._gain(p)
                    return
                self.keeper_cooldown = 5  # beaten: the ball is past him
                continue
            self._gain(p)
            return

    def _check_out(self, x0: float, y0: float) -> bool:
        """Goal or ball out of play: set the result; True if the episode ended."""
        bx, by = self.bx, self.by
        if -HALF_LENGTH <= bx <= HALF_LENGTH and -HALF_WIDTH <= by <= HALF_WIDTH:
            return False
        if bx > HALF_LENGTH or bx < -HALF_LENGTH:
            line = HALF_LENGTH if bx > 0 else -HALF_LENGTH
            t = (line - x0) / (bx - x0) if bx != x0 else 1.0
            yc = y0 + t * (by - y0)
            if abs(yc) < GOAL_HALF_WIDTH and self.bz < GOAL_HEIGHT:
                self.scored = 1 if bx > 0 else -1
                self.game_mode = KICKOFF
                self.end_reason = "goal"
                self.terminated = True
                self.owner = None
                self.owner_team = -1
                return True
            attacking_end = (bx > 0) == (self.last_touch_team == 0)
            self.game_mode = GOAL_KICK if attacking_end else CORNER
        else:
            self.game_mode = THROW_IN
        self.end_reason = "out_of_play"
        self.terminated = True
        self.owner = None
        self.owner_team = -1
        return True

    # ------------------------------------------------------------------ observation
    def observation_base(self) -> list[float]:
        """simple115v2 values without the active-player one-hot (absent players -1)."""
        buf = [-1.0] * OBS_SIZE
        ix, iy = 1.0 / X_SCALE, 1.0 / Y_SCALE
        dix, diy = DT * ix, DT * iy
        for off_pos, off_dir, team in ((OBS_LEFT_POS, OBS_LEFT_DIR, self.left),
                                       (OBS_RIGHT_POS, OBS_RIGHT_DIR, self.right)):
            for p in team:
                j = 2 * p.index
                buf[off_pos + j] = p.x * ix
                buf[off_pos + j + 1] = p.y * iy
                buf[off_dir + j] = p.vx * dix
                buf[off_dir + j + 1] = p.vy * diy
        buf[88] = self.bx * ix
        buf[89] = self.by * iy
        buf[90] = self.bz + self.cfg.ball_radius if self.cfg.ball_radius else self.bz
        buf[91] = self.bvx * dix
        buf[92] = self.bvy * diy
        buf[93] = self.bvz * DT
        buf[94:] = [0.0] * (OBS_SIZE - 94)
        buf[95 + self.owner_team] = 1.0  # -1 -> 94 (none), 0 -> 95 (left), 1 -> 96 (right)
        buf[OBS_GAME_MODE + self.game_mode] = 1.0
        return buf

    def sticky_bits(self, p: Player) -> list[float]:
        """GRF's 10 sticky-action bits of a player: 8 directions, sprint, dribble."""
        bits = [0.0] * STICKY_SIZE
        if p.direction:
            bits[p.direction - 1] = 1.0
        if p.sprint:
            bits[8] = 1.0
        if p.dribble:
            bits[9] = 1.0
        return bits

    def nearest_left_to_ball(self) -> int:
        """Index of the left player nearest the ball (the keeper only if alone)."""
        best, idx = 1e18, 0
        for p in self.left:
            if p.index == 0 and self.n_left > 1:
                continue
            d2 = (p.x - self.bx) ** 2 + (p.y - self.by) ** 2
            if d2 < best:
                best, idx = d2, p.index
        return idx

    def ball_goal_distance(self) -> float:
        """GRF's checkpoint distance: from the ball to (1, 0) in normalized units."""
        return math.hypot(self.bx / X_SCALE - 1.0, self.by / Y_SCALE)


CHECKPOINTS = 10
CHECKPOINT_REWARD = 0.1


def checkpoint_reward(sim: FootballSim, collected: int, player: int, scored: int) -> tuple[float, int]:
    """GRF's CheckpointRewardWrapper for one controlled player: (reward, collected after)."""
    if scored == 1:
        return CHECKPOINT_REWARD * (CHECKPOINTS - collected), CHECKPOINTS
    if sim.owner_team != 0 or sim.owner is None or sim.owner.index != player:
        return 0.0, collected
    d = sim.ball_goal_distance()
    reward = 0.0
    while collected < CHECKPOINTS:
        threshold = 0.99 - 0.8 / (CHECKPOINTS - 1) * collected
        if d > threshold:
            break
        reward += CHECKPOINT_REWARD
        collected += 1
    return reward, collected
