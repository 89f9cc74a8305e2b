"""A scripted pilot that knows the course: it flies toward the next obstacle's opening.

It is a sanity check that a course is flyable by a backend (and a source of quick demos), not a
benchmark policy: it reads the course geometry, which the observation only hints at.
"""

from __future__ import annotations

import numpy as np

from domains.uav.config import UAVConfig
from domains.uav.course import Course


class ScriptedPilot:
    """Steer toward the next obstacle's passage (x, h); slow down when not lined up in time."""

    def __init__(self, course: Course, config: UAVConfig, gain: float = 1.2, lead: float = 0.4,
                 cruise: float = 2.0, tolerance: float = 0.25, cruise_h: float = 1.5) -> None:
        self.course = course
        self.config = config
        self.gain = gain
        self.lead = lead
        self.cruise = cruise
        self.tolerance = tolerance
        self.cruise_h = cruise_h

    def target(self, y: float) -> tuple[float, float, float]:
        """(x, h, y_front) of the next obstacle's passage; the centre line once all are passed."""
        r = self.config.drone_radius
        for obstacle in self.course.obstacles:
            y0, y1 = obstacle.y_range
            if y < y1 + r + 0.2:
                return (obstacle.passage[0], obstacle.passage[1], y0 - r)
        return (0.0, self.cruise_h, float("inf"))

    def velocity(self, position, velocity=(0.0, 0.0, 0.0)) -> tuple[float, float, float]:
        """Desired (v_north, v_east, v_down) for the state; ``lead`` s of current velocity damp it."""
        cfg = self.config
        x, y, h = position
        tx, th, y_front = self.target(y)
        px, ph = x + self.lead * velocity[0], h + self.lead * velocity[2]
        vx = float(np.clip(self.gain * (tx - px), -cfg.v_lateral_max, cfg.v_lateral_max))
        vh = float(np.clip(self.gain * (th - ph), -cfg.v_vertical_max, cfg.v_vertical_max))
        misalign = max(abs(tx - x), abs(th - h)) - self.tolerance
        v_max = cfg.v_forward_bias + cfg.v_forward_scale
        if misalign > 0 and y < y_front:
            needed = misalign / (0.8 * min(cfg.v_lateral_max, cfg.v_vertical_max)) + 0.6
            vy = float(np.clip((y_front - y) / needed, 0.25, min(self.cruise, v_max)))
        elif misalign > 0:
            vy = 0.25  # inside the obstacle's depth and off line: creep
        else:
            vy = min(self.cruise, v_max)
        return (vx, vy, -vh)

    def action(self, position, velocity=(0.0, 0.0, 0.0)) -> np.ndarray:
        """The env action (Box [-1, 1]^3) for the desired velocity."""
        cfg = self.config
        vn, ve, vd = self.velocity(position, velocity)
        a = np.array([vn / cfg.v_lateral_max, (ve - cfg.v_forward_bias) / cfg.v_forward_scale,
                      vd / cfg.v_vertical_max], dtype=np.float32)
        return np.clip(a, -1.0, 1.0)


def fly(env, policy: str = "scripted", episodes: int = 10, seed: int = 0) -> list[dict]:
    """Fly ``episodes`` with the scripted pilot or a ``random`` policy; per-episode summaries."""
    u = env.unwrapped
    out = []
    env.action_space.seed(seed)
    for ep in range(episodes):
        env.reset(seed=seed + ep)
        pilot = ScriptedPilot(u.course, u.config)
        sparse = dense = 0.0
        steps = 0
        while True:
            a = (pilot.action(u._position, u.backend.velocity) if policy == "scripted"
                 else env.action_space.sample())
            _, _, terminated, truncated, info = env.step(a)
            sparse += info["sparse_reward"]
            dense += info["dense_reward"]
            steps += 1
            if terminated or truncated:
                break
        out.append({"gates": info["gates_passed"], "success": info["is_success"], "sparse": sparse,
                    "dense": dense, "steps": steps, "end": info["end_reason"]})
    return out
