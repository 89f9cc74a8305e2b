"""Football traces: episodes recorded step by step on either backend, and the statistics compared on them.

A trace holds, for every frame of every episode (the reset and each step after it): the left and right
players' positions, the ball (x, y, z), which team owns the ball (-1 nobody, 0 left, 1 right), GRF's
game mode and the player the policy drives; for every step, the action taken (-1: the backend's own
policy). Everything comes from the simple115v2 observation both backends compute, so one recorder
serves both. A trace file is one ``.npz`` of plain arrays (read with ``allow_pickle=False``) and a
JSON of its metadata.

:func:`statistics` turns one policy's episodes into the fidelity report's numbers (each with the
per-episode values its interval comes from); :func:`compare` puts a stand-in trace beside a real
one. The recording policies: ``random``, the ``run_at_defender`` and ``short_pass`` probes (the
carrier driven, everyone else left to the backend), ``builtin`` (nobody driven: the stand-in's
scripted players, GRF's built-in AI) and any greedy policy given as a callable.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from domains.base import DomainError
from domains.football.sim import OBS_BALL_OWNER, OBS_GAME_MODE, X_SCALE, Y_SCALE

RIGHT, SHORT_PASS, IDLE = 5, 11, 0
PASSES = (9, 10, 11)
"""GRF's long, high and short pass."""
PROBE_SCRIPTS = {
    "run_at_defender": [RIGHT] * 40,
    "short_pass": [RIGHT] * 3 + [SHORT_PASS] * 3 + [IDLE] * 14,
}
"""The carrier's actions in each probe (the episode may end earlier)."""
TEAM_POLICIES = ("builtin", *PROBE_SCRIPTS)
"""Policies recorded through the multi-agent view (everyone but the carrier left to the backend)."""
POSITION_STEPS = (10, 20, 30)
"""Steps after the reset at which the players' displacements are compared."""
NEAR_BALL = 1.0
"""Metres within which a player counts as at the ball (ownership and ball height while dribbled)."""
RELEASED = 2.0
"""Metres between the ball and its carrier at which a pass has left the foot."""
ARRAYS = ("left", "right", "ball", "owner", "mode", "driven", "action", "frame_offsets", "step_offsets",
          "goal", "end_reason", "seed")


@dataclass
class Trace:
    """Episodes of one policy on one backend (frames of all episodes concatenated)."""

    left: np.ndarray
    """(frames, left players, 2): positions in GRF units."""
    right: np.ndarray
    """(frames, right players, 2)."""
    ball: np.ndarray
    """(frames, 3): x, y (GRF units), z (the observation's height)."""
    owner: np.ndarray
    """(frames,): -1 nobody, 0 left, 1 right."""
    mode: np.ndarray
    """(frames,): GRF's game mode (0 normal)."""
    driven: np.ndarray
    """(frames,): the left player the policy drives (the active player; the carrier in a probe)."""
    action: np.ndarray
    """(steps,): the action taken at each step (-1: the backend's own policy)."""
    frame_offsets: np.ndarray
    """(episodes + 1,): episode e's frames are ``frame_offsets[e]:frame_offsets[e + 1]``."""
    step_offsets: np.ndarray
    """(episodes + 1,): episode e's actions are ``step_offsets[e]:step_offsets[e + 1]``."""
    goal: np.ndarray
    """(episodes,): the left team scored."""
    end_reason: np.ndarray
    """(episodes,): how each episode ended (goal, out_of_play, possession_change, time_limit, script)."""
    seed: np.ndarray
    """(episodes,): each episode's reset seed."""
    meta: dict[str, Any]
    """Task, backend, policy, settings, versions, the command."""

    @property
    def episodes(self) -> int:
        return len(self.goal)

    def episode(self, e: int) -> dict[str, np.ndarray]:
        """Episode ``e``'s frame arrays and actions."""
        f = slice(self.frame_offsets[e], self.frame_offsets[e + 1])
        s = slice(self.step_offsets[e], self.step_offsets[e + 1])
        return {"left": self.left[f], "right": self.right[f], "ball": self.ball[f], "owner": self.owner[f],
                "mode": self.mode[f], "driven": self.driven[f], "action": self.action[s]}

    def head(self, n: int) -> Trace:
        """The first ``n`` episodes (a shipped sample of a long trace)."""
        n = min(n, self.episodes)
        f, k = int(self.frame_offsets[n]), int(self.step_offsets[n])
        return Trace(left=self.left[:f], right=self.right[:f], ball=self.ball[:f], owner=self.owner[:f],
                     mode=self.mode[:f], driven=self.driven[:f], action=self.action[:k],
                     frame_offsets=self.frame_offsets[:n + 1], step_offsets=self.step_offsets[:n + 1],
                     goal=self.goal[:n], end_reason=self.end_reason[:n], seed=self.seed[:n],
                     meta={**self.meta, "episodes": n, "sample_of": self.episodes})

    def save(self, path: Path) -> None:
        """``path`` (.npz) and its metadata beside it (.json)."""
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path, **{k: getattr(self, k) for k in ARRAYS})
        path.with_suffix(".json").write_text(json.dumps(self.meta, indent=1) + "\n")

    @classmethod
    def load(cls, path: Path) -> Trace:
        """A trace saved by :meth:`save` (plain arrays only; a malformed file is one DomainError)."""
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in ARRAYS}
            meta = json.loads(path.with_suffix(".json").read_text())
        except (OSError, ValueError, KeyError) as exc:
            raise DomainError(f"{path}: not a football trace ({exc})") from exc
        trace = cls(**arrays, meta=meta)
        n = trace.episodes
        if not (len(trace.frame_offsets) == len(trace.step_offsets) == n + 1
                and trace.frame_offsets[-1] == len(trace.owner) == len(trace.ball)
                and trace.step_offsets[-1] == len(trace.action)
                and np.all(np.diff(trace.frame_offsets) == np.diff(trace.step_offsets) + 1)):
            raise DomainError(f"{path}: a football trace's arrays do not agree in length")
        return trace


class Recorder:
    """Collects frames from simple115v2 observations; :meth:`trace` builds the :class:`Trace`."""

    def __init__(self, n_left: int, n_right: int) -> None:
        self.n_left, self.n_right = n_left, n_right
        self.frames: list[np.ndarray] = []
        self.driven: list[int] = []
        self.actions: list[int] = []
        self.frame_offsets, self.step_offsets = [0], [0]
        self.goal: list[bool] = []
        self.end_reason: list[str] = []
        self.seed: list[int] = []

    def frame(self, obs: np.ndarray, driven: int) -> None:
        self.frames.append(np.asarray(obs[:115], dtype=np.float32))
        self.driven.append(driven)

    def action(self, action: int) -> None:
        self.actions.append(action)

    def end(self, seed: int, goal: bool, reason: str) -> None:
        self.frame_offsets.append(len(self.frames))
        self.step_offsets.append(len(self.actions))
        self.goal.append(goal)
        self.end_reason.append(reason)
        self.seed.append(seed)

    def trace(self, meta: dict[str, Any]) -> Trace:
        obs = np.asarray(self.frames, dtype=np.float32).reshape(-1, 115)
        owner = np.argmax(obs[:, OBS_BALL_OWNER:OBS_BALL_OWNER + 3], axis=1).astype(np.int8) - 1
        return Trace(
            left=obs[:, 0:2 * self.n_left].reshape(-1, self.n_left, 2),
            right=obs[:, 44:44 + 2 * self.n_right].reshape(-1, self.n_right, 2),
            ball=obs[:, 88:91].copy(), owner=owner,
            mode=np.argmax(obs[:, OBS_GAME_MODE:OBS_GAME_MODE + 7], axis=1).astype(np.int8),
            driven=np.asarray(self.driven, dtype=np.int8), action=np.asarray(self.actions, dtype=np.int16),
            frame_offsets=np.asarray(self.frame_offsets, dtype=np.int64),
            step_offsets=np.asarray(self.step_offsets, dtype=np.int64),
            goal=np.asarray(self.goal, dtype=bool), end_reason=np.asarray(self.end_reason, dtype="<U20"),
            seed=np.asarray(self.seed, dtype=np.int64), meta=meta)


def _active(obs: np.ndarray) -> int:
    return int(np.argmax(obs[97:108]))


def record_single(env: Any, act: Callable[[np.ndarray, np.random.Generator], int], episodes: int,
                  seed_base: int, n_left: int, n_right: int, meta: dict[str, Any]) -> Trace:
    """``episodes`` episodes of the single-agent env (the driven player is GRF's active one)."""
    rec, rng = Recorder(n_left, n_right), np.random.default_rng(seed_base)
    for e in range(episodes):
        obs, _ = env.reset(seed=seed_base + e)
        rec.frame(obs, _active(obs))
        while True:
            action = int(act(obs, rng))
            obs, _, terminated, truncated, info = env.step(action)
            rec.action(action)
            rec.frame(obs, _active(obs))
            if terminated or truncated:
                break
        rec.end(seed_base + e, bool(info.get("is_success")), str(info.get("end_reason", "")))
    return rec.trace(meta)


def record_team(env: Any, policy: str, carrier: int, episodes: int, seed_base: int, n_left: int, n_right: int,
                meta: dict[str, Any]) -> Trace:
    """``episodes`` episodes of the multi-agent view: a probe drives the carrier, ``builtin`` nobody."""
    if policy not in TEAM_POLICIES:
        raise DomainError(f"unknown team policy {policy!r} (valid: {', '.join(TEAM_POLICIES)})")
    script = PROBE_SCRIPTS.get(policy, [None] * 400)
    me = f"player_{carrier}"
    rec = Recorder(n_left, n_right)
    for e in range(episodes):
        env.reset(seed=seed_base + e)
        rec.frame(env.state(), carrier)
        reason, goal = "script", False
        for action in script:
            _, _, terms, truncs, infos = env.step({} if action is None else {me: action})
            rec.action(-1 if action is None else action)
            rec.frame(env.state(), carrier)
            if terms.get(me) or truncs.get(me):
                reason, goal = str(infos[me].get("end_reason", "")), bool(infos[me].get("is_success"))
                break
        rec.end(seed_base + e, goal, reason)
    return rec.trace(meta)


def random_action(obs: np.ndarray, rng: np.random.Generator) -> int:
    """The uniform-random policy over GRF's 19 actions."""
    return int(rng.integers(19))


def record_policy(settings: dict[str, Any], name: str, episodes: int, seed_base: int, meta: dict[str, Any],
                  act: Callable[[np.ndarray, np.random.Generator], int] = random_action) -> Trace:
    """``episodes`` episodes of the football env ``settings`` build (either backend): a team policy
    (:data:`TEAM_POLICIES`) through the multi-agent view, any other through the single-agent view driven by
    ``act``."""
    from domains.football import make_env, parallel_env
    from domains.football.config import make_config

    layout = make_config(**settings).layout()
    n_left, n_right = len(layout.left), len(layout.right)
    team = name in TEAM_POLICIES
    env = parallel_env(**settings) if team else make_env(**settings)
    try:
        if team:
            return record_team(env, name, layout.carrier, episodes, seed_base, n_left, n_right, meta)
        return record_single(env, act, episodes, seed_base, n_left, n_right, meta)
    finally:
        env.close()


# ---------------------------------------------------------------------------------------------- statistics
def _metres(xy: np.ndarray) -> np.ndarray:
    return xy * np.array([X_SCALE, Y_SCALE], dtype=np.float64)


def _near_ball(ep: dict[str, np.ndarray]) -> np.ndarray:
    """Frames in which some left player is within NEAR_BALL metres of the ball (on the ground plane)."""
    gap = _metres(ep["left"].astype(np.float64) - ep["ball"][:, None, :2])
    return (np.hypot(gap[..., 0], gap[..., 1]) <= NEAR_BALL).any(axis=1)


def _pass(ep: dict[str, np.ndarray]) -> tuple[float, float] | None:
    """(steps from the first press of a pass while the left team has the ball until the ball is RELEASED
    metres from the driven player, 1.0 if the left team owns it next else 0.0); None without a press;
    (nan, 0.0) if the ball never left."""
    owner, action = ep["owner"], ep["action"]
    presses = [t for t in range(len(action)) if action[t] in PASSES and owner[t] == 0]
    if not presses:
        return None
    t0 = presses[0]
    kicker = int(ep["driven"][t0])
    gap = _metres(ep["ball"][:, :2].astype(np.float64) - ep["left"][:, kicker])
    far = np.nonzero(np.hypot(gap[:, 0], gap[:, 1])[t0 + 1:] > RELEASED)[0]
    if not len(far):
        return math.nan, 0.0
    t1 = t0 + 1 + int(far[0])
    after = owner[t1:][owner[t1:] != -1]
    return float(t1 - t0), float(len(after) > 0 and after[0] == 0)


def per_episode(trace: Trace, carrier: int) -> dict[str, list[float]]:
    """Each statistic's per-episode values (episodes where a statistic is undefined are left out)."""
    values: dict[str, list[float]] = {"length": [], "goal": [], "first_loss": [], "pass_delay": [],
                                      "pass_success": [], "pass_released": [], "ball_height_near": [],
                                      "nobody_owns_near": [], "owned_to_loose": []}
    groups = {"teammates": [i for i in range(1, trace.left.shape[1]) if i != carrier],
              "defenders": list(range(1, trace.right.shape[1])), "keeper": [0]}
    for t in POSITION_STEPS:
        for g in groups:
            values[f"{g}_dx_{t}"], values[f"{g}_dabsy_{t}"] = [], []
    for e in range(trace.episodes):
        ep = trace.episode(e)
        values["length"].append(float(len(ep["action"])))
        values["goal"].append(float(trace.goal[e]))
        lost = np.nonzero(ep["owner"] == 1)[0]
        if len(lost):
            values["first_loss"].append(float(lost[0]))
        p = _pass(ep)
        if p is not None:
            values["pass_released"].append(float(not math.isnan(p[0])))
            if not math.isnan(p[0]):
                values["pass_delay"].append(p[0])
                values["pass_success"].append(p[1])
        near = _near_ball(ep) & (ep["mode"] == 0)
        if near.any():
            values["ball_height_near"].append(float(ep["ball"][near, 2].mean()))
            values["nobody_owns_near"].append(float((ep["owner"][near] == -1).mean()))
        owned = (ep["owner"][:-1] == 0) & (ep["mode"][:-1] == 0)
        if owned.any():  # GRF's dribble: an owned ball is nobody's in the next frame (touches, kicks, tackles)
            values["owned_to_loose"].append(float((ep["owner"][1:][owned] == -1).mean()))
        for t in POSITION_STEPS:
            if len(ep["owner"]) <= t:
                continue
            for g, idx in groups.items():
                if not idx:
                    continue
                team = ep["left"] if g == "teammates" else ep["right"]
                d = team[t, idx].astype(np.float64) - team[0, idx]
                dy = np.abs(team[t, idx, 1].astype(np.float64)) - np.abs(team[0, idx, 1])
                values[f"{g}_dx_{t}"].append(float(d[:, 0].mean()))
                values[f"{g}_dabsy_{t}"].append(float(dy.mean()))
    return {k: v for k, v in values.items() if v}


def interval(values: list[float], binary: bool = False, z: float = 1.96) -> dict[str, float]:
    """Mean and 95% interval: Wilson's for 0/1 values, the normal approximation otherwise."""
    a = np.asarray(values, dtype=np.float64)
    n, mean = len(a), float(a.mean())
    if binary:
        centre = (mean + z * z / (2 * n)) / (1 + z * z / n)
        half = z * math.sqrt(mean * (1 - mean) / n + z * z / (4 * n * n)) / (1 + z * z / n)
        return {"mean": mean, "low": max(0.0, centre - half), "high": min(1.0, centre + half), "n": n}
    half = z * float(a.std(ddof=1)) / math.sqrt(n) if n > 1 else math.nan
    return {"mean": mean, "low": mean - half, "high": mean + half, "n": n}


BINARY = frozenset({"goal", "pass_success", "pass_released"})
RELATIVE_TOLERANCE = 0.15
"""A statistic also agrees when the stand-in is within this fraction of the real value (issue 39)."""
POSITION_FLOOR = 0.005
"""GRF units (0.27 m along x, 0.42 m across): a position change this close to the real one is reported as
``near`` even where the engine's interval is narrower (the second criterion, reported beside ``agrees``)."""


def statistics(trace: Trace, carrier: int) -> dict[str, dict[str, float]]:
    """Every statistic of one trace: mean, 95% interval, the number of episodes it is defined on."""
    return {k: interval(v, binary=k in BINARY) for k, v in per_episode(trace, carrier).items()}


def is_position_change(name: str) -> bool:
    """A players' displacement statistic (``*_dx_T``, ``*_dabsy_T``)."""
    return "_dx_" in name or "_dabsy_" in name


def agreement(standin: dict[str, float], real: dict[str, float], name: str = "") -> dict[str, bool]:
    """Whether the stand-in's mean is inside the real interval; whether it agrees (inside, or within
    RELATIVE_TOLERANCE of the real mean); and whether it is near (agrees, or is a position change within
    POSITION_FLOOR of the real mean)."""
    inside = bool(real["low"] <= standin["mean"] <= real["high"])
    agrees = bool(inside or abs(standin["mean"] - real["mean"]) <= RELATIVE_TOLERANCE * abs(real["mean"]))
    near = agrees or (is_position_change(name) and abs(standin["mean"] - real["mean"]) <= POSITION_FLOOR)
    return {"inside": inside, "agrees": agrees, "near": bool(near)}


def compare(standin: Trace, real: Trace, carrier: int) -> list[dict[str, Any]]:
    """One row per statistic defined on both traces: the stand-in's value, the real one's interval, and
    :func:`agreement`."""
    ours, theirs = statistics(standin, carrier), statistics(real, carrier)
    return [{"statistic": name, "standin": ours[name], "real": r, **agreement(ours[name], r, name)}
            for name, r in theirs.items() if name in ours]
