"""Top-down ``rgb_array`` frames drawn with numpy, and saving an episode as a GIF (or a PNG strip)."""

from __future__ import annotations

import os
from functools import lru_cache

import numpy as np

from domains.football.sim import GOAL_HALF_WIDTH, HALF_LENGTH, HALF_WIDTH, FootballSim

SCALE = 4.0
"""Pixels per metre of the default frame."""
MARGIN = 4.0
"""Metres drawn beyond the touch and goal lines."""
GRASS = (46, 125, 50)
LINE = (235, 235, 235)
LEFT_COLOR = (250, 210, 40)
ACTIVE_COLOR = (255, 255, 255)
RIGHT_COLOR = (220, 40, 40)
KEEPER_COLORS = ((40, 170, 230), (120, 40, 160))
BALL_COLOR = (255, 255, 255)


def frame_size(scale: float = SCALE) -> tuple[int, int]:
    """(height, width) in pixels of a frame drawn at ``scale`` pixels per metre."""
    return int(round(2 * (HALF_WIDTH + MARGIN) * scale)), int(round(2 * (HALF_LENGTH + MARGIN) * scale))


def _to_px(x: float, y: float, scale: float) -> tuple[int, int]:
    return int(round((x + HALF_LENGTH + MARGIN) * scale)), int(round((y + HALF_WIDTH + MARGIN) * scale))


@lru_cache(maxsize=4)
def _pitch(scale: float) -> np.ndarray:
    h, w = frame_size(scale)
    img = np.empty((h, w, 3), dtype=np.uint8)
    img[:] = GRASS
    x0, y0 = _to_px(-HALF_LENGTH, -HALF_WIDTH, scale)
    x1, y1 = _to_px(HALF_LENGTH, HALF_WIDTH, scale)
    img[y0:y1 + 1, x0] = LINE
    img[y0:y1 + 1, x1] = LINE
    img[y0, x0:x1 + 1] = LINE
    img[y1, x0:x1 + 1] = LINE
    xm, _ = _to_px(0.0, 0.0, scale)
    img[y0:y1 + 1, xm] = LINE
    # centre circle (9.15 m)
    cx, cy = _to_px(0.0, 0.0, scale)
    yy, xx = np.mgrid[0:h, 0:w]
    r = np.hypot(xx - cx, yy - cy)
    img[np.abs(r - 9.15 * scale) < 0.6] = LINE
    # penalty boxes (16.5 m deep, 40.3 m wide) and goals
    for sign in (-1.0, 1.0):
        bx0, by0 = _to_px(sign * HALF_LENGTH, -20.15, scale)
        bx1, by1 = _to_px(sign * (HALF_LENGTH - 16.5), 20.15, scale)
        lo, hi = min(bx0, bx1), max(bx0, bx1)
        img[by0, lo:hi + 1] = LINE
        img[by1, lo:hi + 1] = LINE
        img[by0:by1 + 1, bx1] = LINE
        gx0, gy0 = _to_px(sign * HALF_LENGTH, -GOAL_HALF_WIDTH, scale)
        gx1, gy1 = _to_px(sign * (HALF_LENGTH + 2.0), GOAL_HALF_WIDTH, scale)
        lo, hi = min(gx0, gx1), max(gx0, gx1)
        img[gy0:gy1 + 1, lo:hi + 1] = (200, 200, 200)
    img.setflags(write=False)
    return img


@lru_cache(maxsize=16)
def _disc(radius: int) -> tuple[np.ndarray, np.ndarray]:
    yy, xx = np.mgrid[-radius:radius + 1, -radius:radius + 1]
    mask = xx * xx + yy * yy <= radius * radius
    return yy[mask], xx[mask]


def _draw_disc(img: np.ndarray, x: float, y: float, radius: int, color: tuple[int, int, int],
               scale: float) -> None:
    px, py = _to_px(x, y, scale)
    dy, dx = _disc(radius)
    ys, xs = dy + py, dx + px
    ok = (ys >= 0) & (ys < img.shape[0]) & (xs >= 0) & (xs < img.shape[1])
    img[ys[ok], xs[ok]] = color


def render_frame(sim: FootballSim, active: int | None = None, scale: float = SCALE) -> np.ndarray:
    """A top-down RGB frame (uint8, H x W x 3) of the simulator's state; ``active`` is outlined."""
    img = _pitch(scale).copy()
    r = max(2, int(round(0.9 * scale)))
    for team, color, keeper_color in ((sim.left, LEFT_COLOR, KEEPER_COLORS[0]),
                                      (sim.right, RIGHT_COLOR, KEEPER_COLORS[1])):
        for p in team:
            if team is sim.left and p.index == active:
                _draw_disc(img, p.x, p.y, r + 2, ACTIVE_COLOR, scale)
            _draw_disc(img, p.x, p.y, r, keeper_color if p.index == 0 else color, scale)
    # ball: shadow on the ground, ball raised by its height
    br = max(1, int(round(0.5 * scale)))
    _draw_disc(img, sim.bx, sim.by, br, (20, 60, 20), scale)
    _draw_disc(img, sim.bx, sim.by - sim.bz, br, BALL_COLOR, scale)
    return img


def save_episode_animation(frames: list[np.ndarray], path: str, fps: int = 10) -> str:
    """Save frames as an animated GIF at ``path`` (PIL); without PIL, or for a ``.png`` path, a PNG strip.

    Returns the path written (``.png`` replaces the suffix when the strip fallback is used). The strip
    holds up to 8 frames evenly spaced over the episode, side by side.
    """
    if not frames:
        raise ValueError("save_episode_animation: no frames")
    frames = [np.asarray(f, dtype=np.uint8) for f in frames]
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    try:
        from PIL import Image
    except ImportError:  # pragma: no cover - PIL ships with matplotlib
        Image = None
    root, ext = os.path.splitext(path)
    if Image is not None and ext.lower() == ".gif":
        images = [Image.fromarray(f) for f in frames]
        images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
        return path
    out = root + ".png"
    idx = np.linspace(0, len(frames) - 1, num=min(8, len(frames))).round().astype(int)
    gap = np.full((frames[0].shape[0], 4, 3), 255, dtype=np.uint8)
    parts: list[np.ndarray] = []
    for i in idx:
        parts += [frames[i], gap]
    strip = np.concatenate(parts[:-1], axis=1)
    if Image is not None:
        Image.fromarray(strip).save(out)
    else:  # pragma: no cover
        import matplotlib.image

        matplotlib.image.imsave(out, strip)
    return out
