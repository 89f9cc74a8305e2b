"""Football configuration: scenario layouts and difficulty knobs, validated at construction.

Positions are in GRF's normalized units (x in [-1, 1] toward the opponent goal, y in [-0.42, 0.42],
"top" is -y); speeds and distances are in metres and m/s (54.4 m per x unit, 83.6 m per y unit).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import random
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from domains.base import RANGE, DomainError, setting

TASKS = ("breakthrough", "3v1")
BACKENDS = ("standin", "grf")
DYNAMICS = ("v1", "calibrated")
CALIBRATED_FILE = Path(__file__).with_name("calibrated.json")
"""The knobs fitted to the real GRF engine (written by benchmarks/football_calibrate.py)."""
RANDOMIZED = ("dribble_speed", "run_speed", "sprint_speed", "carrier_speed_factor", "accel_time", "defender_speed",
              "keeper_speed", "tackle_radius", "tackle_prob", "control_radius", "ball_friction", "pass_noise",
              "shot_noise", "press_distance", "chase_radius", "ball_offset", "mate_ahead", "line_shift",
              "keeper_line", "tackle_knock_speed")
"""The knobs ``randomize`` draws afresh each episode (the movement, tackling, ball and positioning ones)."""
PROBABILITIES = ("tackle_prob", "keeper_save_prob", "line_shift", "mate_width", "touch_prob")
GRF_SCENARIOS = {"breakthrough": "breakthrough", "3v1": "academy_3_vs_1_with_keeper"}
"""The GRF scenario each task runs on the grf backend (``breakthrough`` ships in domains/football/grf_scenarios)."""
MAX_PLAYERS = 11

Positions = tuple[tuple[float, float], ...]


@dataclass(frozen=True)
class Layout:
    """Start positions of one scenario (global GRF coordinates; the first player of a team is its keeper)."""

    left: Positions
    """Left team (the controlled team, attacking toward x = +1)."""
    right: Positions
    """Right team (scripted keeper and defenders)."""
    carrier: int
    """Index of the left player who starts with the ball."""


def _line(n: int, x: float, half_width: float) -> Positions:
    if n == 1:
        return ((x, 0.0),)
    return tuple((x, -half_width + 2.0 * half_width * i / (n - 1)) for i in range(n))


@dataclass(frozen=True)
class FootballConfig:
    """Everything that defines a football task: the scenario and its difficulty knobs."""

    task: str = setting("breakthrough", choices=TASKS)
    """Scenario: ``breakthrough`` (3 attackers vs a defensive line + keeper) or ``3v1`` (GRF academy)."""
    backend: str = setting("standin", choices=BACKENDS)
    """Simulator: ``standin`` (this package's fast 2D one) or ``grf`` (the real GRF engine: docker/install-grf.sh)."""
    dynamics: str = setting("v1", choices=DYNAMICS)
    """Where the mechanics' knobs start from: ``v1`` (the stand-in as first built: every result made before the
    calibration) or ``calibrated`` (fitted to the real GRF engine, domains/football/calibrated.json); a knob set
    explicitly wins either way."""
    scenario: str | None = None
    """``grf`` backend only: a GRF academy scenario (``academy_...``) to run instead of the task's own (None)."""
    max_steps: int = setting(400, low=1, high=10**6)
    """Episode length in 0.1 s steps (GRF academy: 400); the env truncates itself there."""
    sticky_actions_obs: bool = False
    """Append the 10 sticky-action bits (8 directions, sprint, dribble) to the 115 simple115v2 values."""
    agent_players: tuple[int, ...] | None = setting(None, items={"low": 0, "high": MAX_PLAYERS - 1})
    """The multi-agent view's agents: the left players (0 is the keeper) driven by agents, the others by the
    scripted teammates (GRF's ``number_of_left_players_agent_controls``, by player); None: every left player."""
    line_defenders: int = setting(4, low=1, high=MAX_PLAYERS - 1)
    """``breakthrough`` only: defenders in the line in front of the keeper (1 to 10)."""
    line_x: float = setting(0.5, low=-1, high=1)
    """``breakthrough`` only: x (GRF units) of the defensive line at kick-off."""
    attack_x: float = setting(-0.1, low=-1, high=0.95)
    """``breakthrough`` only: x (GRF units) of the ball carrier at kick-off; the two wingers start 0.05
    ahead of it at y = +-0.22. From -0.1 the goal is 60 m away (a 27 m/s shot rolls about 54 m with the
    default friction) and the first checkpoint is 6 m ahead; a random policy scores in about 0.5% of
    episodes."""
    left_positions: Positions | None = setting(None, items={"items": {"low": -1, "high": 1}})
    """Override the left team's start positions (GRF units, keeper first); None keeps the task's."""
    right_positions: Positions | None = setting(None, items={"items": {"low": -1, "high": 1}})
    """Override the right team's start positions (GRF units, keeper first); None keeps the task's."""
    dribble_speed: float = setting(3.5, low=0, low_open=True)
    """Top speed (m/s) of a ball carrier with sticky dribble on (GRF: 3.5)."""
    run_speed: float = setting(5.0, low=0, low_open=True)
    """Top running speed (m/s) of left players (GRF: 5.0)."""
    sprint_speed: float = setting(8.0, low=0, low_open=True)
    """Top sprinting speed (m/s) of left players (GRF: 8.0)."""
    carrier_speed_factor: float = setting(0.9, low=0, low_open=True)
    """Top speed of a ball carrier (not dribbling) as a fraction of its run or sprint speed."""
    accel_time: float = setting(0.25, low=0, low_open=True)
    """Time constant (s) of every player's first-order velocity response (turning, accelerating)."""
    defender_speed: float = setting(5.5, low=0)
    """Top speed (m/s) of the scripted defenders (pressing, holding the line, marking)."""
    defender_sprint_speed: float = setting(0.0, low=0)
    """Top speed (m/s) of a defender once the ball is past it (nearer its goal than it is: GRF's recovery
    sprint); 0: ``defender_speed`` always."""
    keeper_speed: float = setting(5.5, low=0)
    """Top speed (m/s) of the scripted keeper."""
    tackle_radius: float = setting(1.2, low=0)
    """Distance (m) from the carrier within which a defender or the keeper can tackle."""
    tackle_prob: float = setting(0.15, low=0, high=1)
    """Probability per step that a defender within ``tackle_radius`` takes the ball."""
    dribble_tackle_factor: float = setting(0.5, low=0)
    """Multiplier on ``tackle_prob`` while the carrier has sticky dribble on."""
    control_radius: float = setting(1.0, low=0)
    """Distance (m) from a loose ball's path within which a player gains possession."""
    mark_radius: float = setting(12.0, low=0)
    """Distance (m) from its line slot within which a defender marks an attacker without the ball."""
    line_gap: float = setting(4.0, low=0)
    """The line retreats to stay this far (m) goal-side of the ball once the ball reaches it."""
    line_shift: float = setting(0.3, low=0, high=1)
    """Fraction of the way toward the ball's y that the line's slots shift (0: fixed, 1: all on the ball)."""
    keeper_line: float = setting(3.0, low=0)
    """Distance (m) off its goal line at which the keeper holds the ball-goal line."""
    keeper_rush_radius: float = setting(14.0, low=0)
    """The keeper rushes the carrier once the ball is within this distance (m) of the goal centre."""
    keeper_reach: float = setting(1.8, low=0)
    """Distance (m) from a shot's path within which the keeper can save it."""
    keeper_save_prob: float = setting(0.9, low=0, high=1)
    """Save probability for balls at or below ``keeper_save_full_speed`` (within reach)."""
    keeper_save_full_speed: float = setting(8.0, low=0)
    """Ball speed (m/s) up to which the keeper saves with ``keeper_save_prob``."""
    keeper_save_zero_speed: float = setting(26.0, low=0)
    """Ball speed (m/s) at and above which the keeper cannot save (linear in between)."""
    ball_friction: float = setting(0.5, low=0)
    """Exponential decay rate (1/s) of a rolling ball's speed."""
    shot_speed: float = setting(27.0, low=0, low_open=True)
    """Speed (m/s) of a shot off the foot."""
    shot_noise: float = setting(0.02, low=0)
    """Standard deviation (rad) of a shot's direction error at zero distance."""
    shot_noise_per_m: float = setting(0.003, low=0)
    """Added shot direction error (rad) per metre of distance to the goal beyond ``shot_clean_distance``."""
    shot_clean_distance: float = setting(0.0, low=0)
    """Distance (m) to the goal within which a shot carries only ``shot_noise`` (no distance term)."""
    sprint_shot_noise_factor: float = setting(2.0, low=0)
    """Multiplier on the shot error when shooting while sprinting (worse ball handling)."""
    pass_noise: float = setting(0.04, low=0)
    """Standard deviation (rad) of a short pass's direction error (long x1.5, high x2)."""
    kick_delay: int = setting(0, low=0, high=30)
    """Steps from a pass or shot press to the kick (0: on the press; GRF's kick takes a few steps)."""
    kick_hold: int = setting(0, low=0, high=30)
    """Steps that pressing the same kick again on the next steps can add to ``kick_delay`` (GRF: a held press)."""
    start_loose: int = setting(0, low=0, high=30)
    """Steps after the reset in which the left team stands still and the ball is nobody's, before the carrier
    has it (GRF: about 2)."""
    ball_offset: float = setting(0.5, low=0)
    """Metres ahead of its carrier at which a carried ball sits."""
    ball_radius: float = setting(0.0, low=0)
    """Metres the observation adds to the ball's height (GRF reports the ball's centre: 0.11 on the ground)."""
    control_height: float = setting(1.8, low=0)
    """A loose ball above this height (m) cannot be controlled by a field player."""
    tackle_knock_speed: float = setting(0.0, low=0)
    """A tackle knocks the ball loose at this speed (m/s, a random direction) instead of winning it (0: won)."""
    tackle_knock_vz: float = setting(0.0, low=0)
    """Upward speed (m/s) of a ball knocked loose by a tackle."""
    press_distance: float = setting(0.0, low=0)
    """The pressing defender holds this far (m) goal-side of the carrier (0: it runs at the carrier)."""
    chase_radius: float = setting(0.0, low=0)
    """The nearest defender goes for a loose ball only within this distance (m) of it, else holds its slot (0:
    always)."""
    line_depth: float = setting(0.0, low=0)
    """The defensive line steps up to this far (m) goal-side of the ball when the ball is further away (0: it
    holds its start)."""
    keeper_depth: float = setting(0.0, low=0)
    """The keeper comes off its line to stay this far (m) from the ball on the ball-goal line, never closer to
    goal than ``keeper_line`` (0: it holds ``keeper_line``)."""
    mates_onside: bool = False
    """Scripted teammates stay ``onside_margin`` behind the second-last opponent (GRF's AI keeps onside)."""
    onside_margin: float = setting(1.0, low=0)
    """Metres behind the offside line at which ``mates_onside`` holds the teammates."""
    mate_ahead: float = setting(6.0, low=-60, high=60)
    """Scripted teammates without the ball run to this far (m) ahead of the ball (negative: behind it)."""
    mate_sprint_radius: float = setting(8.0, low=0)
    """Scripted teammates sprint to a target farther than this (m), else run (0: they always sprint)."""
    mate_width: float = setting(1.0, low=0, high=1)
    """Scripted teammates' target y as a fraction of their start y, the rest taken toward the ball's y."""
    touch_prob: float = setting(0.0, low=0, high=1)
    """Each step the controlled carrier turns (moving at 1 m/s or more, told to go more than 45 degrees off its
    velocity or to stop), the chance its touch pushes the ball off the foot (GRF's turns on the ball): nobody's
    for at least ``touch_steps``, rolling at ``touch_push`` times the carrier's velocity (0: at the foot)."""
    touch_steps: int = setting(1, low=1, high=30)
    """Steps after a touch before the toucher can take the ball again."""
    touch_push: float = setting(1.0, low=0)
    """The touched ball's velocity as a multiple of the carrier's."""
    reset_x_scale: float = setting(1.0, low=0.9, high=1.1)
    """The players start at the scenario's x times this (GRF's engine places them at 1.011 x, the ball where the
    scenario says)."""
    reset_y_scale: float = setting(1.0, low=0.9, high=1.1)
    """The players start at the scenario's y times this (GRF: 1.0163)."""
    keeper_active_at_reset: bool = False
    """The reset's observation names the keeper as the active player, as GRF's does: the first action drives the
    keeper, and the carrier plays its first step without the controller."""
    randomize: float = setting(0.0, low=0, high=0.9)
    """Domain randomization: each episode scales every knob in ``RANDOMIZED`` by its own factor drawn uniformly
    from [1 - randomize, 1 + randomize] (probabilities capped at 1; 0: the knobs as set)."""

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise DomainError(f"unknown football task {self.task!r} (valid: {', '.join(TASKS)})")
        if self.backend not in BACKENDS:
            raise DomainError(f"unknown football backend {self.backend!r} (valid: {', '.join(BACKENDS)})")
        if self.scenario is not None:
            if self.backend != "grf":
                raise DomainError(f"scenario={self.scenario!r} needs backend=grf (the stand-in runs its tasks only)")
            if not isinstance(self.scenario, str) or not self.scenario.startswith("academy_"):
                raise DomainError(f"scenario must name a GRF academy scenario (academy_...), got {self.scenario!r}")
        for name in ("mates_onside", "keeper_active_at_reset", "sticky_actions_obs"):
            if not isinstance(getattr(self, name), bool):
                raise DomainError(f"{name} must be true or false, got {getattr(self, name)!r}")
        if self.dynamics not in DYNAMICS:
            raise DomainError(f"unknown football dynamics {self.dynamics!r} (valid: {', '.join(DYNAMICS)})")
        for name, low in (("kick_delay", 0), ("kick_hold", 0), ("start_loose", 0), ("touch_steps", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= 30:
                raise DomainError(f"{name} must be an integer in [{low}, 30] (steps), got {value!r}")
        _check_number("mate_ahead", self.mate_ahead, positive=False, allow_negative=True)
        if not -60 <= self.mate_ahead <= 60:
            raise DomainError(f"mate_ahead must be in [-60, 60] (m), got {self.mate_ahead!r}")
        if not isinstance(self.max_steps, int) or self.max_steps <= 0:
            raise DomainError(f"max_steps must be a positive integer, got {self.max_steps!r}")
        if not isinstance(self.line_defenders, int) or not 1 <= self.line_defenders <= MAX_PLAYERS - 1:
            raise DomainError(
                f"line_defenders must be an integer in [1, {MAX_PLAYERS - 1}] (keeper excluded), "
                f"got {self.line_defenders!r}"
            )
        for name in ("dribble_speed", "run_speed", "sprint_speed", "shot_speed", "accel_time"):
            _check_number(name, getattr(self, name), positive=True)
        for name in (
            "defender_speed", "keeper_speed", "tackle_radius", "control_radius", "mark_radius", "line_gap",
            "keeper_line", "keeper_rush_radius", "keeper_reach", "keeper_save_full_speed",
            "keeper_save_zero_speed", "ball_friction", "shot_noise", "shot_noise_per_m", "shot_clean_distance",
            "pass_noise", "sprint_shot_noise_factor", "dribble_tackle_factor", "carrier_speed_factor",
            "ball_offset", "ball_radius", "control_height", "tackle_knock_speed", "tackle_knock_vz", "press_distance",
            "chase_radius", "line_depth", "keeper_depth", "onside_margin", "touch_push", "defender_sprint_speed",
            "mate_sprint_radius",
        ):
            _check_number(name, getattr(self, name), positive=False)
        for name in ("reset_x_scale", "reset_y_scale"):
            _check_number(name, getattr(self, name), positive=True)
            if not 0.9 <= getattr(self, name) <= 1.1:
                raise DomainError(f"{name} must be in [0.9, 1.1], got {getattr(self, name)!r}")
        _check_number("randomize", self.randomize, positive=False)
        if self.randomize > 0.9:
            raise DomainError(f"randomize must be in [0, 0.9] (a knob's relative spread), got {self.randomize!r}")
        for name in PROBABILITIES:
            value = getattr(self, name)
            _check_number(name, value, positive=False)
            if value > 1:
                raise DomainError(f"{name} must be a probability in [0, 1], got {value!r}")
        if self.carrier_speed_factor == 0:
            raise DomainError("carrier_speed_factor must be positive, got 0")
        if self.keeper_save_zero_speed <= self.keeper_save_full_speed:
            raise DomainError(
                f"keeper_save_zero_speed ({self.keeper_save_zero_speed}) must exceed "
                f"keeper_save_full_speed ({self.keeper_save_full_speed})"
            )
        _check_number("line_x", self.line_x, positive=False, allow_negative=True)
        if abs(self.line_x) > 1:
            raise DomainError(f"line_x must be inside the pitch [-1, 1], got {self.line_x!r}")
        _check_number("attack_x", self.attack_x, positive=False, allow_negative=True)
        if not -1 <= self.attack_x <= 0.95:
            raise DomainError(f"attack_x must be in [-1, 0.95] (the wingers start 0.05 ahead), got {self.attack_x!r}")
        for side in ("left_positions", "right_positions"):
            _check_positions(side, getattr(self, side))
        if self.agent_players is not None:
            if self.backend == "grf":
                raise DomainError("agent_players is the stand-in's: the grf backend's multi-agent view drives every "
                                  "left player (the multi-agent tasks run on the stand-in)")
            n_left = len(self.layout().left)
            players = self.agent_players
            if (not isinstance(players, tuple) or not players or len(set(players)) != len(players)
                    or not all(isinstance(i, int) and not isinstance(i, bool) and 0 <= i < n_left for i in players)):
                raise DomainError(f"agent_players must be distinct left-player indices in [0, {n_left - 1}] "
                                  f"(0 is the keeper), got {players!r}")

    def layout(self) -> Layout:
        """The scenario's start positions, with the overrides applied."""
        if self.task == "3v1":  # academy_3_vs_1_with_keeper (global coordinates)
            left: Positions = ((-1.0, 0.0), (0.6, 0.0), (0.7, 0.2), (0.7, -0.2))
            right: Positions = ((1.0, 0.0), (0.75, 0.0))
        else:  # breakthrough: a carrier and two wingers against a line of defenders and a keeper
            ax = self.attack_x
            left = ((-1.0, 0.0), (ax, 0.0), (ax + 0.05, -0.22), (ax + 0.05, 0.22))
            right = ((1.0, 0.0),) + _line(self.line_defenders, self.line_x, 0.24)
        if self.left_positions is not None:
            left = tuple((float(x), float(y)) for x, y in self.left_positions)
        if self.right_positions is not None:
            right = tuple((float(x), float(y)) for x, y in self.right_positions)
        return Layout(left=left, right=right, carrier=1 if len(left) > 1 else 0)

    def drawn(self, rng: random.Random) -> FootballConfig:
        """This config with the ``RANDOMIZED`` knobs scaled by one episode's draw from ``rng`` (itself if
        ``randomize`` is 0; ``randomize`` stays, so the draw's spread is on record)."""
        if not self.randomize:
            return self
        ranges = {f.name: f.metadata[RANGE] for f in dataclasses.fields(self) if f.name in RANDOMIZED}
        changes = {}
        for name in RANDOMIZED:  # a draw past a knob's declared bound is held at it (probabilities at 1)
            value = getattr(self, name) * rng.uniform(1.0 - self.randomize, 1.0 + self.randomize)
            low, high = ranges[name].get("low"), ranges[name].get("high")
            if high is not None:
                value = min(value, float(high))
            if low is not None and not ranges[name].get("low_open"):
                value = max(value, float(low))
            changes[name] = value
        return dataclasses.replace(self, **changes)

    def grf_scenario(self) -> str:
        """The GRF scenario the grf backend runs: ``scenario`` if set, else the task's own."""
        return self.scenario if self.scenario is not None else GRF_SCENARIOS[self.task]

    def replace(self, **changes: Any) -> FootballConfig:
        """A copy with some fields changed (validated again). Changing ``dynamics`` moves the knobs still at the
        old preset's values to the new one's."""
        values = dataclasses.asdict(self)
        new = changes.get("dynamics", self.dynamics)
        if new != self.dynamics:
            old, defaults = dynamics_preset(self.dynamics), {f.name: f.default for f in fields(FootballConfig)}
            moved = set(old) | set(dynamics_preset(new))
            values = {k: v for k, v in values.items() if k not in moved or v != old.get(k, defaults[k])}
        return make_config(**{**values, **changes})


def _check_number(name: str, value: Any, positive: bool, allow_negative: bool = False) -> None:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise DomainError(f"{name} must be a finite number, got {value!r}")
    if positive and value <= 0:
        raise DomainError(f"{name} must be positive, got {value!r}")
    if not allow_negative and value < 0:
        raise DomainError(f"{name} must not be negative, got {value!r}")


def _check_positions(name: str, positions: Any) -> None:
    if positions is None:
        return
    try:
        pts = [(float(x), float(y)) for x, y in positions]
    except (TypeError, ValueError) as exc:
        raise DomainError(f"{name} must be a sequence of (x, y) pairs, got {positions!r}") from exc
    if not 1 <= len(pts) <= MAX_PLAYERS:
        raise DomainError(f"{name} must hold 1 to {MAX_PLAYERS} players (keeper first), got {len(pts)}")
    for x, y in pts:
        if not (math.isfinite(x) and math.isfinite(y) and abs(x) <= 1.0 and abs(y) <= 0.42):
            raise DomainError(f"{name}: position ({x}, {y}) is outside the pitch |x| <= 1, |y| <= 0.42")


def dynamics_preset(name: str) -> dict[str, Any]:
    """The knobs a ``dynamics`` preset sets: none for ``v1`` (the field defaults), the fitted ones for
    ``calibrated``."""
    if name == "v1":
        return {}
    if name != "calibrated":
        raise DomainError(f"unknown football dynamics {name!r} (valid: {', '.join(DYNAMICS)})")
    try:
        stat = CALIBRATED_FILE.stat()
        return dict(_read_knobs(CALIBRATED_FILE, stat.st_mtime_ns, stat.st_size))
    except OSError as exc:
        raise DomainError(f"{CALIBRATED_FILE}: the calibrated knobs cannot be read ({exc})") from exc


@functools.lru_cache(maxsize=4)
def _read_knobs(path: Path, mtime_ns: int, size: int) -> dict[str, Any]:
    """The knobs of a calibration file, read once per version of the file (every env construction asks)."""
    try:
        knobs = json.loads(path.read_text())["knobs"]
    except (OSError, ValueError, KeyError) as exc:
        raise DomainError(f"{path}: the calibrated knobs cannot be read ({exc})") from exc
    known = {f.name for f in fields(FootballConfig)}
    if not isinstance(knobs, dict) or set(knobs) - known:
        raise DomainError(f"{path}: knobs must name FootballConfig fields")
    return knobs


def make_config(**config: Any) -> FootballConfig:
    """Build a :class:`FootballConfig`, turning unknown fields into one clear :class:`DomainError`. The
    ``dynamics`` preset fills the knobs not given."""
    known = {f.name for f in fields(FootballConfig)}
    unknown = sorted(set(config) - known)
    if unknown:
        raise DomainError(f"unknown football config field(s): {', '.join(unknown)}")
    config = {**dynamics_preset(config.get("dynamics", "v1")), **config}
    for side in ("left_positions", "right_positions"):
        if config.get(side) is not None:
            _check_positions(side, config[side])
            config[side] = tuple((float(x), float(y)) for x, y in config[side])
    if isinstance(config.get("agent_players"), list):  # as read from JSON
        config["agent_players"] = tuple(config["agent_players"])
    return FootballConfig(**config)


def resolve_config(config: FootballConfig | None, overrides: dict[str, Any]) -> FootballConfig:
    """A view's config: ``config`` with ``overrides`` applied, or one made from ``overrides`` alone."""
    if config is None:
        return make_config(**overrides)
    return config.replace(**overrides) if overrides else config
