"""Scripted policies for the Gymnasium view: sanity baselines (and a source of imperfect demos).

``run_and_shoot``: the active player sprints at the goal (8 sticky directions, the one closest to
the goal) and shoots inside ``shoot_distance``; without the ball it runs to the ball.
``evasive_run_and_shoot`` also steps diagonally away from a defender straight ahead.
"""

from __future__ import annotations

import math

from domains.football.env import FootballEnv
from domains.football.sim import DIRECTIONS, HALF_LENGTH, SHOT, SPRINT

_ANGLES = [math.atan2(dy, dx) for dx, dy in DIRECTIONS[1:]]


def direction_toward(dx: float, dy: float) -> int:
    """The sticky direction action (1..8) closest to the vector (dx, dy) (metres)."""
    a = math.atan2(dy, dx)
    best, best_d = 1, 1e9
    for i, b in enumerate(_ANGLES):
        d = abs((a - b + math.pi) % (2 * math.pi) - math.pi)
        if d < best_d:
            best, best_d = i + 1, d
    return best


def run_and_shoot(env: FootballEnv, shoot_distance: float = 20.0, evasive: bool = False) -> int:
    """One action of the "run at goal and shoot" heuristic for ``env``'s active player."""
    sim = env.sim
    p = sim.left[env.active]
    if sim.owner is p:
        gx, gy = HALF_LENGTH - p.x, -p.y
        if math.hypot(gx, gy) < shoot_distance:
            return SHOT
        if not p.sprint:
            return SPRINT
        if evasive:
            for q in sim.right[1:]:
                rx, ry = q.x - p.x, q.y - p.y
                d = math.hypot(rx, ry)
                if d < 8.0 and rx > 0 and abs(ry) < 4.0:
                    side = -1.0 if ry > 0 else 1.0
                    if abs(p.y + side * 5.0) > 30.0:
                        side = -side
                    return direction_toward(gx, side * max(abs(gx), 5.0))
        return direction_toward(gx, gy)
    return direction_toward(sim.bx - p.x, sim.by - p.y)
